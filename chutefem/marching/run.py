"""``run_marching``: march a case from the inlet to x = L and write its run folder.

Folder contents (written atomically, output.atomic_run_dir):

- summary.json: case, scene, method "marching", mesh, unknowns, Newton and step
  counts, wall time, plus every key of diagnostics.summarize (shared with the
  FEM solver);
- profiles.csv: one row per station (diagnostics.ColumnIntegrals);
- fields.vts: u, f, P, gd, I, eta, v_seg at the cell centres, physical (x, y).

Column integrals use the midpoint rule of the finite-volume cells, the very
quadrature with which the flux constraint is imposed, so ``flux_error`` is the
Newton residual of the constraint (~1e-12), not a quadrature mismatch.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..config import Case
from ..diagnostics import ColumnIntegrals, summarize
from ..output import atomic_run_dir, write_json
from .column import Column
from .fields import write_vts
from .problem import build_problem
from .stepper import MarchResult, Marcher


def column_integrals(col: Column, x: np.ndarray, zs: np.ndarray) -> ColumnIntegrals:
    """Per-station integrals with the cells' midpoint rule (the solver's own quadrature)."""
    g, laws = col.grid, col.laws
    u, f, rho, m, h = col._fields(zs)
    h = np.broadcast_to(h, (len(x),)).astype(float)
    U = u @ g.dxi
    if col.scene == "segregation":
        rho = np.full_like(u, col.frozen.rho_T)
    q = laws.phi * h * ((rho * u) @ g.dxi)
    if f is None:
        return ColumnIntegrals(x=x, h=h, U=U, q=q)
    return ColumnIntegrals(x=x, h=h, U=U, q=q, q_H=laws.phi * laws.r * h * ((f * u) @ g.dxi),
                           F=f @ g.dxi, X=f @ (g.xi * g.dxi))


def march(case: Case, log: Callable = print, n: int | None = None, grading: float | None = None,
          dx: float | None = "case", rtol: float | None = None):
    """Solve a case; returns (problem, MarchResult). Overrides are for convergence studies."""
    num = case.numerics
    pb = build_problem(case, n=n, grading=grading)
    m = Marcher(pb.column, pb.z0, case.chute.length, dx=num.dx if dx == "case" else dx,
                rtol=num.rtol if rtol is None else rtol, newton_tol=num.newton_rtol,
                newton_max_it=num.newton_max_it, log=log)
    return pb, m.run()


def station_arrays(case: Case, log: Callable = lambda *a, **k: None, n: int | None = None) -> dict:
    """The marching solution in memory, as the structured arrays of fields.npz (x, xi at the
    cell centres, h, u and f where the scene has them); ``n`` overrides numerics.nxi."""
    pb, res = march(case, log, n=n)
    col = pb.column
    u, f, _, _, h = col._fields(res.z)
    out = {"x": np.asarray(res.x, float), "xi": col.grid.xi,
           "h": np.broadcast_to(np.asarray(h, float), (len(res.x),)).copy(), "u": np.asarray(u, float)}
    if f is not None:
        out["f"] = np.asarray(f, float)
    return out


def summary_of(case: Case, pb, res: MarchResult, method: str = "marching") -> tuple[dict, ColumnIntegrals]:
    col = pb.column
    cols = column_integrals(col, res.x, res.z)
    f_range = None
    if col.scene != "flow":
        F = col.split(res.z)[0]["f"]
        f_range = (float(F.min()), float(F.max()))
    N = col.grid.n
    out = {
        "case": case.model_dump(mode="json"), "scene": case.scene, "method": method,
        "mesh": {"nxi": N, "surface_grading": float(col.grid.dxi[0] / col.grid.dxi[-1]), "steps": res.steps,
                 "dx_min": float(res.dx.min()), "dx_max": float(res.dx.max()),
                 "step_control": "fixed" if case.numerics.dx is not None else f"adaptive, rtol {case.numerics.rtol:g}"},
        "unknowns": int(col.size), "newton_iterations": int(res.newton_iterations),
        "rejected_steps": int(res.rejected_steps), "continuation_steps": 0,
        "wall_time_s": float(res.wall_time_s), "converged": True,
        "inlet_flux_rescale": pb.inlet_flux_rescale,
    }
    out.update(summarize(case, cols, f_range))
    return out, cols


def run_marching(case: Case, target: Path, force: bool, log: Callable = print) -> Path:
    target = Path(target)
    with atomic_run_dir(target, force) as tmp:
        t0 = time.perf_counter()
        log(f"marching {case.name}: scene {case.scene}, L = {case.chute.length:g}, nxi = {case.numerics.nxi}")
        if case.scene != "flow" and case.numerics.surface_grading == 1.0 and case.model.transport == "paper":
            log("  note: binary scenes converge in nxi at order ~2 only on cells graded toward the surface "
                "(e.g. --set numerics.surface_grading=30); uniform cells give order ~1")
        pb, res = march(case, log)
        summary, cols = summary_of(case, pb, res)
        for w in summary["warnings"]:
            log(f"  warning: {w}")
        cols.write_csv(tmp / "profiles.csv")
        write_vts(tmp / "fields.vts", pb.column, res.x, res.z, pb.kinematics)
        summary["wall_time_total_s"] = time.perf_counter() - t0
        write_json(tmp / "summary.json", summary)
        log(f"done: {res.steps} steps, {res.newton_iterations} Newton iterations, h(L) = {cols.h[-1]:.6g}, "
            f"flux error {summary['flux_error']:.2e}, {res.wall_time_s:.2f} s")
    return target
