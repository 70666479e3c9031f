"""chutefem: steady 2D finite-element solver for dense granular chute flows.

The Python API (chutefem/api.py, docs/api.md)::

    import chutefem
    case = chutefem.load_case("cases/default.yaml")
    sol = chutefem.solve(case)
    sol.summary["h_outlet"]; sol.write("runs/my_run")

Layers, from the bottom up (each imports only those below it):

- ``errors``, ``model/`` (the laws, the discrete closures both solvers share, inlet
  data, prescribed flows, the frozen ChuteModel and fully developed states), ``schema``,
  ``tables`` and ``loading`` (case files: Case in), ``case_model`` (a Case into its
  ChuteModel), ``parameters`` (the case keys that are parameters of the equations) and
  ``solution`` (the result of any solver: Solution out);
- ``fem/`` and ``marching/`` (two independent discretisations, each with its
  solution strategy; neither imports the other);
- ``runs/`` (everything after the solve: dispatch to a solver, the run folder's
  writer and reader, the summary, the batch engine, compare, study, sweep);
- ``api`` (the Python API) and ``cli`` (the commands).
"""

from importlib import import_module

__version__ = "0.1.0"

# the public names and the modules that define them, imported on first use (PEP 562), so that
# `import chutefem` (and the command line's --help) stays light
PUBLIC = {"Case": "schema", "Solution": "solution", "Sensitivities": "api", "calibrate": "api", "limit": "api",
          "load_case": "api", "read_run": "api", "sensitivities": "api", "solve": "api"}
__all__ = ["__version__", *PUBLIC]


def __getattr__(name: str):
    if name in PUBLIC:
        return getattr(import_module(f".{PUBLIC[name]}", __name__), name)
    raise AttributeError(f"module 'chutefem' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
