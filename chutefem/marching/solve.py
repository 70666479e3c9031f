"""The marching solver's front: march a case from the inlet to x = L, return its Solution.

Profiles use the midpoint rule of the finite-volume cells, the very quadrature with
which the flux constraint is imposed, so ``flux_error`` is the Newton residual of the
constraint (~1e-12), not a quadrature mismatch. The nodal fields are the cell-centre
values (no value is invented at xi = 0 or 1 for the Solution); the field file fields.vtu
adds the base and surface rows from the scheme's own conditions and closures (fields.py).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..case_model import build_model
from ..model.chute import ChuteModel
from ..schema import Case
from ..solution import Profiles, Solution, SpeciesIntegrals, fraction_fields
from .column import Column
from .fields import write_vtu
from .problem import build_problem
from .stepper import Marcher, MarchResult, MarchSettings


def column_profiles(col: Column, x: np.ndarray, zs: np.ndarray, names=None) -> Profiles:
    """Per-station profiles with the cells' midpoint rule (the solver's own quadrature); ``names``: the
    species' (default: the mixture's positions, species_1, ...)."""
    g, laws = col.grid, col.laws
    u, f, rho, m, h = col.state(zs)
    h = np.broadcast_to(h, (len(x),)).astype(float)
    U = u @ g.dxi
    if col.scene == "segregation":
        rho = np.full_like(u, col.frozen.rho_T)
    q = laws.phi * h * ((rho * u) @ g.dxi)
    if f is None:
        return Profiles.from_integrals(x, h, U, q)
    ratios = (1.0, *laws.ratios)
    names = names or tuple(f"species_{i + 1}" for i in range(len(ratios)))
    return Profiles.from_integrals(x, h, U, q, SpeciesIntegrals(
        q_species=[laws.phi * r * h * ((fk * u) @ g.dxi) for r, fk in zip(laws.ratios, f)],
        f_means=[fk @ g.dxi for fk in f], xif_means=[fk @ (g.xi * g.dxi) for fk in f], names=names, ratios=ratios))


def march(case: Case, model: ChuteModel | None = None, log: Callable = print, n: int | None = None,
          grading: float | None = None, dx: float | None = "case", rtol: float | None = None,
          dx_max: float | None = None):
    """March ``case`` (its ``model``, built here when not given); returns (problem, MarchResult).
    Overrides are for convergence studies and the FEM's start (``solve``)."""
    model = model if model is not None else build_model(case)
    pb = build_problem(case, model, n=n, grading=grading)
    settings = MarchSettings.of_case(case, dx=dx, rtol=rtol, dx_max=dx_max)
    return pb, Marcher(pb.column, pb.z0, model.length, settings, log=log).run()


def solve(case: Case, model: ChuteModel, log: Callable = print, n: int | None = None, rtol: float | None = None,
          dx_max: float | None = None) -> Solution:
    """The marching Solution of ``case`` (its ``model``; ``n``: cells per column instead of numerics.nxi;
    ``rtol`` and ``dx_max``: the step control instead of numerics.rtol and L/200, as for the FEM's start)."""
    log(f"marching {case.name}: scene {case.scene}, L = {case.chute.length:g}, nxi = {n or case.numerics.nxi}")
    if case.scene != "flow" and case.numerics.surface_grading == 1.0 and case.model.transport == "paper":
        log("  note: binary scenes converge in nxi at order ~2 only on cells graded toward the surface "
            "(e.g. --set numerics.surface_grading=30); uniform cells give order ~1")
    pb, res = march(case, model, log, n=n, rtol=rtol, dx_max=dx_max)
    col = pb.column
    u, f, _, _, h = col.state(res.z)
    x = np.asarray(res.x, float)
    names = model.mixture.names if model.mixture is not None else None
    profiles = column_profiles(col, res.x, res.z, names)
    fields = {"u": np.asarray(u, float)} | ({} if f is None else fraction_fields(names, f))
    log(f"done: {res.steps} steps, {res.newton_iterations} Newton iterations, h(L) = {profiles.h[-1]:.6g}, "
        f"{res.wall_time_s:.2f} s")
    return Solution(method="marching", scene=case.scene, x=x, xi=col.grid.xi,
                    h=np.broadcast_to(np.asarray(h, float), (len(x),)).copy(), fields=fields, profiles=profiles,
                    stats=_stats(case, pb, res, case.numerics.rtol if rtol is None else rtol), case=case, model=model,
                    write_fields=lambda folder: write_vtu(folder, col, res.x, res.z, pb.kinematics, names))


def _stats(case: Case, pb, res: MarchResult, rtol: float) -> dict:
    """The march's statistics for summary.json: grid, steps, Newton iterations, wall time."""
    col, num = pb.column, case.numerics
    return {
        "mesh": {"nxi": col.grid.n, "surface_grading": float(col.grid.dxi[0] / col.grid.dxi[-1]), "steps": res.steps,
                 "dx_min": float(res.dx.min()), "dx_max": float(res.dx.max()),
                 "step_control": "fixed" if num.dx is not None else f"adaptive, rtol {rtol:g}"},
        "unknowns": int(col.size), "newton_iterations": int(res.newton_iterations),
        "rejected_steps": int(res.rejected_steps), "continuation_steps": 0,
        "wall_time_s": float(res.wall_time_s), "cpu_time_s": res.cpu_time_s,
        "inlet_flux_rescale": pb.inlet_flux_rescale,
        "surface_closure": case.surface_closure,  # docs/surface-closure.md
    }
