"""The Python API: load a case, solve it, inspect and write the result, differentiate and fit it.

    import chutefem

    case = chutefem.load_case("cases/default.yaml", ["chute.theta_deg=29"])
    sol = chutefem.solve(case)                     # the FEM; method="marching" | "baseline"
    sol.summary["h_outlet"], sol.profiles.h, sol.fields["f"]
    sol.write("runs/theta29")                      # a run folder, as `chutefem run` writes it
    sens = chutefem.sensitivities(case, ["material.c", "chute.theta_deg"])
    sens.derivative("h", "material.c")             # dh(L)/dc

Every function takes a validated :class:`~chutefem.schema.Case` and raises the errors of
chutefem.errors (InputError for a case it cannot honour, SolverError for a solve that did not
converge), each with a message that names the cause and what to do. Solves are quiet unless a
``log`` (e.g. ``print``) is given.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from .loading import load_case as _load_case_file
from .model.limits import FullyDevelopedState
from .schema import Case
from .solution import Solution


def _quiet(*args, **kwargs) -> None:
    """A log that prints nothing."""


def load_case(path: str | Path | None = None, overrides: Sequence[str] = ()) -> Case:
    """The case in the YAML file ``path`` (None: the built-in default case) with ``overrides``
    (``"key.path=value"`` strings, as ``--set`` takes them), validated in full."""
    return _load_case_file(None if path is None else Path(path), list(overrides))


def solve(case: Case, method: str = "fem", *, comm=None, log: Callable | None = None) -> Solution:
    """The converged solution of ``case`` by ``method`` (fem | marching | baseline): fields on the
    method's grid, per-column profiles, the summary (every derived result) and ``write(folder)``.
    ``comm``: the MPI communicator of the FEM (default COMM_WORLD)."""
    from .runs.dispatch import solve as solve_with

    return solve_with(case, method, log=log or _quiet, comm=comm)


def read_run(folder: str | Path) -> Solution:
    """A run folder (written by ``chutefem run`` or Solution.write) back as a Solution: its fields,
    profiles and summary (``case`` and ``model`` None: the case is ``summary["case"]`` as stored)."""
    from .runs.folder import read_run as read_folder

    return read_folder(Path(folder))


def limit(case: Case) -> FullyDevelopedState:
    """The fully developed state ``case`` tends to far downstream (model/limits.py)."""
    from .case_model import build_model
    from .model.limits import fully_developed

    return fully_developed(build_model(case))


@dataclass(frozen=True)
class Sensitivities:
    """Exact derivatives of the profiles at the stations x = 0.1 L, 0.25 L, 0.5 L and L with respect
    to case parameters: ``rows`` (quantity, x, parameter, value, derivative; the derivative per unit
    of the parameter as the case writes it, per degree for chute.theta_deg), the ``parameters``'
    values, the ``mode`` used (forward | adjoint) and its ``cost``."""

    parameters: dict
    rows: list
    mode: str
    cost: dict

    def derivative(self, quantity: str, parameter: str, x: float | None = None) -> float:
        """d quantity(x) / d parameter (x: a station; default the outlet)."""
        xs = sorted({r["x"] for r in self.rows})
        at = xs[-1] if x is None else x
        for r in self.rows:
            if r["quantity"] == quantity and r["parameter"] == parameter and abs(r["x"] - at) <= 1e-9 * xs[-1]:
                return r["derivative"]
        raise KeyError(f"no derivative of {quantity!r} at x = {at:g} with respect to {parameter!r}; stations "
                       f"{', '.join(f'{v:g}' for v in xs)}, parameters {', '.join(self.parameters)}")


def sensitivities(case: Case, wrt: Sequence[str], *, mode: str = "auto", comm=None,
                  log: Callable | None = None) -> Sensitivities:
    """Solve ``case`` by the FEM and differentiate its profiles at the stations with respect to the
    parameters ``wrt`` (chutefem/parameters.py: material.*, chute.theta_deg, the inlet data, the base
    slip), by the forward or adjoint method (``mode`` auto: fewer linear solves)."""
    from .runs.sensitivity import sensitivity

    out = sensitivity(case, list(wrt), mode, comm, log or _quiet)
    return Sensitivities(parameters=out["parameters"], rows=out["rows"], mode=out["mode"], cost=out["cost"])


def calibrate(case: Case, data: str | Path, fit: Sequence[str], *, comm=None, log: Callable | None = None,
              max_evaluations: int | None = None) -> dict:
    """Fit the parameters ``fit`` of ``case`` to measured profiles (a CSV ``data`` with the columns
    quantity,x,value[,sigma]) by bounded least squares with the exact Jacobian: the result (fitted values,
    standard errors, correlation, cost, iterations, failed solves), as calibration.json holds it."""
    from .runs.calibration import calibrate as fit_case
    from .runs.calibration import read_data

    result, state = fit_case(case, read_data(Path(data), case), list(fit), comm, log or _quiet, max_evaluations)
    state.release()
    return result
