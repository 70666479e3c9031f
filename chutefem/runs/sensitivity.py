"""``chutefem sensitivity``: exact derivatives of the profiles at the stations with respect to case parameters.

The case is solved by the FEM (as ``chutefem run`` does, its parameters held as fields), then
fem/sensitivity.py differentiates the discrete solution: forward or adjoint, whichever needs
fewer linear solves. Written into DIR (default runs/<name>/sensitivity/), complete or absent
(runs/folder.py):

* ``sensitivity.csv``: ``quantity,x,parameter,value,derivative``, one row per quantity (h, v_avg
  and, in binary scenes, ycom_H, ycom_L, dycom), station x = 0.1 L, 0.25 L, 0.5 L, L and
  parameter; the derivative per unit of the parameter as the case writes it (per degree for
  chute.theta_deg);
* ``sensitivity.json``: the same rows, the parameters' values, the mode and the cost (the solve's
  and the derivatives': linear solves, GMRES iterations, factorisations, wall times).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from .. import parameters as params
from ..case_model import build_model
from ..provenance import provenance
from ..schema import Case
from .dispatch import marching_start, quiet
from .folder import check_target, collective_run_dir, default_run_dir, write_json, write_text

STATIONS = (0.1, 0.25, 0.5, 1.0)  # fractions of the chute length
CSV_HEADER = "quantity,x,parameter,value,derivative"
MODES = ("auto", "forward", "adjoint")


def station_requests(case: Case) -> list[tuple[str, float]]:
    """(quantity, x) for every quantity of the scene at every station."""
    L = case.chute.length
    return [(q, f * L) for q in params.quantities(case) for f in STATIONS]


def solve_for_derivatives(case: Case, keys: tuple[str, ...], comm, log: Callable = print):
    """(converged solver, its problem holding ``keys`` as fields; solve report; solve wall time): the FEM
    strategy with the marching start, as ``chutefem run``."""
    from ..fem.solve import converged_solver

    model = build_model(case)
    t0 = time.perf_counter()
    start = marching_start(case, model, log) if comm.rank == 0 else None
    nw, report = converged_solver(case, model, comm, log=log, start=start, parameters=keys)
    return nw, report, time.perf_counter() - t0


def sensitivity(case: Case, keys, mode: str = "auto", comm=None, log: Callable = print) -> dict:
    """Solve ``case`` and differentiate the station outputs with respect to ``keys``: a dict with
    ``rows`` (quantity, x, parameter, value, derivative), ``parameters`` and ``cost``."""
    from mpi4py import MPI

    from ..errors import InputError
    from ..fem.sensitivity import Sensitivity

    if mode not in MODES:
        raise InputError(f"--mode {mode!r} is not known; use one of {', '.join(MODES)}")
    comm = comm if comm is not None else MPI.COMM_WORLD
    keys = params.check_all(case, keys)
    nw, report, solve_wall = solve_for_derivatives(case, keys, comm, log)
    try:
        sens = Sensitivity(nw)
        requests = station_requests(case)
        res = sens.sensitivities(requests, keys, mode)
        sens.release()
    finally:
        nw.release()
    rows = [{"quantity": q, "x": x, "parameter": k, "value": float(res.values[i]),
             "derivative": float(res.derivatives[i, j])}
            for i, (q, x) in enumerate(requests) for j, k in enumerate(keys)]
    cost = res.cost.as_dict()
    return {
        "case": case.model_dump(mode="json"), "scene": case.scene,
        "parameters": {k: params.value(case, k) for k in keys},
        "units": {k: ("per degree" if k == "chute.theta_deg" else "per unit of the case value") for k in keys},
        "mode": res.cost.mode,
        "cost": {"solve": {"wall_s": solve_wall, "newton_iterations": report.newton_iterations,
                           "stages": len(report.stages), "unknowns": nw.problem.unknowns()},
                 "derivatives": cost,
                 "derivatives_over_solve": cost["wall_s"] / solve_wall if solve_wall > 0 else None},
        "rows": rows,
    }


def csv_text(rows: list[dict]) -> str:
    lines = [CSV_HEADER] + [f"{r['quantity']},{r['x']!r},{r['parameter']},{r['value']!r},{r['derivative']!r}"
                            for r in rows]
    return "\n".join(lines) + "\n"


def run_sensitivity(case: Case, keys, out_dir: Path | None = None, force: bool = False, mode: str = "auto",
                    log: Callable = print, comm=None) -> tuple[Path, dict]:
    """``chutefem sensitivity``: solve, differentiate, write DIR/sensitivity.{csv,json}."""
    from mpi4py import MPI

    started = time.perf_counter()
    comm = comm if comm is not None else MPI.COMM_WORLD
    say = log if comm.rank == 0 else quiet
    params.check_all(case, keys)  # before any solve or folder
    target = Path(out_dir) if out_dir is not None else default_run_dir(case.name, "sensitivity")
    check_target(target, force, comm)
    result = sensitivity(case, keys, mode, comm, say)
    result["provenance"] = provenance(comm.size)
    result["wall_time_total_s"] = time.perf_counter() - started
    with collective_run_dir(target, force, comm) as tmp:
        if comm.rank == 0:
            write_text(tmp / "sensitivity.csv", csv_text(result["rows"]))
            write_json(tmp / "sensitivity.json", result)
    return target, result
