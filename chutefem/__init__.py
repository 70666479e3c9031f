"""chutefem: steady 2D finite-element solver for dense binary granular chute flows.

Layers, from the bottom up (each imports only those below it):

- ``errors``, ``model/`` (the laws, the discrete closures both solvers share, inlet
  data, prescribed flows and fully developed states), ``schema`` and ``loading``
  (case files: Case in) and ``solution`` (the result of any solver: Solution out);
- ``fem/`` and ``marching/`` (two independent discretisations, each with its
  solution strategy; neither imports the other);
- ``runs/`` (everything after the solve: dispatch to a solver, the run folder's
  writer and reader, the summary, the batch engine, compare, study, sweep);
- ``cli`` (the commands).
"""

__version__ = "0.1.0"
