"""The monolithic finite-element solver (dolfinx 0.11) on the mapped domain (x, y/h(x)).

mesh.py (gmsh, columns), forms.py (weak forms from named terms), box.py (the
species equation as finite volumes in xi, the default for the paper transport),
quadrature.py (the custom rules of both), columns.py
(h(x) through the column extension T), newton.py (SNES on the reduced
system), problem.py (one discrete problem), strategy.py (mesh sequencing and
continuation), fields.py (ParaView output), run.py (the command).
"""
