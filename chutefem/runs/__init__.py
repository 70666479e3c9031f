"""Everything after the solve, one layer above the solvers.

dispatch.py (a method's solver, the FEM's marching start, the run command),
folder.py (the one writer and reader of a run folder, atomic), summary.py (the
derived results of every method), batch.py (the one batch engine: resumable by
the content of the case), compare.py, study.py, sweep.py (the commands built on
them).
"""
