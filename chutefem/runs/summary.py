"""Derived quantities every solver reports (docs/model.md), from its per-station profiles.

A solver hands over, for each station x_j, integrals over its own column computed
with the quadrature consistent with its discretisation (so that the flux it imposes
is the flux measured here): h(x), v_avg = int_0^1 u dxi, q = int_0^h phi rho u dy
and, in scenes with species, the solved species' fluxes q_i = int_0^h phi r_i f_i u dy
and every species' centre of mass (solution.Profiles). From those: Delta y_com (the
lightest species' y_com minus the heaviest's: the binary's y_com,L - y_com,H), the flux
errors and the development lengths L_flow and L_seg (of Delta y_com, and of every
species' y_com under ``species``), with the rules of docs/model.md (null plus a reason
when the domain is too short; the reference far-field value and how it was obtained are
reported next to each length).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import SolverError
from ..model.chute import ChuteModel
from ..model.limits import FullyDevelopedState, fully_developed, mixture_state
from ..solution import Profiles, Solution

DEVELOPED = 0.95
SATURATION_WINDOW = 0.2  # last fraction of the domain inspected for saturation
SATURATION_TOL = 1e-3  # relative change there that counts as saturated
INLET_FLUX_TOLERANCE = 1e-3  # tabulated profiles' interpolants are off by ~1e-4 (fem/problem.py)


def summary_of(sol: Solution) -> dict:
    """summary.json of a converged solve: the case, the method's statistics, every result."""
    ranges = {n: (float(f.min()), float(f.max())) for n, f in sol.species_fields().items()}
    out = {"case": sol.case.model_dump(mode="json"), "scene": sol.scene, "method": sol.method, **sol.stats,
           "converged": True, **summarize(sol.model, sol.profiles, ranges)}
    cross = sol.stats.get("marching_difference")  # the FEM's built-in cross-check (runs/crosscheck.py)
    if cross:
        out["warnings"] = out["warnings"] + list(cross.get("warnings", []))
    return out


def check_finite(name: str, values: np.ndarray, x: np.ndarray | None = None) -> None:
    """Raise a SolverError naming the field and location of the first NaN/Inf."""
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argmax(bad))
        where = f" at x = {x[i]:.4g}" if x is not None and i < len(x) else ""
        raise SolverError(f"non-finite {name}{where}: the solve diverged. Try a finer mesh or check the inlet data.")


def development_length(x, y, y_inf: float):
    """First x where y - y(0) reaches 95 % of y_inf - y(0) (linear in between).

    Returns (L, reason): L is None with a reason when not reached.
    """
    target = y[0] + DEVELOPED * (y_inf - y[0])
    span = y_inf - y[0]
    if abs(span) < 1e-12 * max(1.0, abs(y_inf)):
        return 0.0, "inlet already fully developed"
    s = (y - target) * np.sign(span)
    hit = np.nonzero(s >= 0)[0]
    if hit.size == 0:
        frac = (y[-1] - y[0]) / span
        return None, (f"domain too short: at x = L = {x[-1]:g} the change is {100 * frac:.1f} % of the "
                      f"way to the far-field value; lengthen chute.length")
    i = hit[0]
    if i == 0:
        return float(x[0]), None
    t = s[i - 1] / (s[i - 1] - s[i])
    return float(x[i - 1] + t * (x[i] - x[i - 1])), None


def saturated(x, y) -> bool:
    """y has stopped changing over the last SATURATION_WINDOW of the domain."""
    tail = x >= x[-1] - SATURATION_WINDOW * (x[-1] - x[0])
    change = abs(y[-1] - y[0])
    return change > 0 and np.ptp(y[tail]) <= SATURATION_TOL * change


def inlet_warnings(err: float) -> list[str]:
    """A method conserves the mass flux of its DISCRETE inlet column (the FEM's interpolant of
    the inlet profile; the marching column is rescaled to the profile's flux, err ~ 1e-16); when
    that column misses the profile's flux by ``err``, the run is a faithful solve of a different
    inlet. Say so instead of leaving it to a summary key."""
    if abs(err) <= INLET_FLUX_TOLERANCE:
        return []
    side = "below" if err < 0 else "above"
    return [f"the mesh's inlet column carries a mass flux {100 * abs(err):.2f} % {side} the inlet profile's "
            f"(tolerance {100 * INLET_FLUX_TOLERANCE:g} %): the cells across the layer do not resolve the inlet "
            "velocity profile, so this run solves a different inlet. Refine numerics.nxi (or move the grading to where "
            "the inlet shears), or compare with --method marching, which rescales its inlet column to the "
            "profile's flux."]


def summarize(model: ChuteModel, p: Profiles, f_ranges: dict | None = None) -> dict:
    """The result keys shared by every method (summary.json), from the profiles of a solve of ``model``;
    ``f_ranges``: every species' (min, max) fraction by name (the reference first)."""
    check_finite("h", p.h, p.x)
    check_finite("v_avg", p.v_avg, p.x)
    fd = fully_developed(model)
    out: dict = {
        "h_inlet": float(p.h[0]), "h_outlet": float(p.h[-1]),
        "v_avg_inlet": float(p.v_avg[0]), "v_avg_outlet": float(p.v_avg[-1]),
        "h_inf": fd.h_inf, "v_inf": fd.v_inf, "Q": fd.Q,
        # conservation: every column against the inlet column, which is the flux the
        # discretisation can represent (its interpolant of the inlet profiles)
        "flux_error": float(np.max(np.abs(p.q / p.q[0] - 1.0))),
        # how far that discrete inlet flux is from the profiles' exact integral
        "inlet_flux_representation_error": float(p.q[0] / fd.Q - 1.0),
        # the volume flux h v_avg: imposed by conservative transport, drifting in the paper's model
        "volume_flux_error": float(np.max(np.abs(p.h * p.v_avg / (p.h[0] * p.v_avg[0]) - 1.0))),
        "transport": model.transport,
    }
    out["warnings"] = inlet_warnings(out["inlet_flux_representation_error"])
    if model.scene == "flow":
        out.update(species_flux_drift=None, f_min=None, f_max=None)
        _length(out, "L_flow", p.x, p.v_avg, fd.v_inf)
        out["L_flow_basis"] = "Bagnold state of the inlet mass flux"
        out["L_seg"], out["L_seg_reason"] = None, "monodisperse flow: no segregation"
        return out
    out.update(_segregation(model, p, fd, f_ranges or {}))
    return out


def _length(out: dict, key: str, x, y, y_inf: float) -> None:
    """out[key] = the development length of y towards y_inf, and out[key_reason] when null."""
    out[key], reason = development_length(x, y, y_inf)
    if reason:
        out[f"{key}_reason"] = reason


def species_fluxes(p: Profiles) -> list[np.ndarray]:
    """Every species' mass flux along the chute, the reference (the rest of the total) first."""
    solved = list(p.q_species)
    rest = p.q
    for q in solved:
        rest = rest - q
    return [rest, *solved]


def _segregation(model: ChuteModel, p: Profiles, fd: FullyDevelopedState, f_ranges: dict) -> dict:
    """The keys of a scene with species: the species fluxes, y_com, and L_flow and L_seg (of Delta y_com,
    and of every species' y_com) against the far field each transport model can state (exact, or
    estimated from the outlet fluxes)."""
    drifts = [q / q[0] - 1.0 for q in p.q_species]
    dy = p.dycom
    out = {"species_flux_drift": float(max(np.max(np.abs(d)) for d in drifts))}
    solved_ranges = [f_ranges[n] for n in p.names[1:] if n in f_ranges]
    out["f_min"], out["f_max"] = ((float(min(r[0] for r in solved_ranges)), float(max(r[1] for r in solved_ranges)))
                                  if solved_ranges else (None, None))
    if p.binary:
        out["species_flux_outlet_change"] = float(drifts[0][-1])
        out.update({"ycom_H_outlet": float(p.ycom_H[-1]), "ycom_L_outlet": float(p.ycom_L[-1])})
    out.update({"dycom_inlet": float(dy[0]), "dycom_outlet": float(dy[-1])})
    if model.scene == "segregation":
        # frozen flow: the species fluxes are conserved, the far field is exact
        far, basis = fd, "equilibrium of the prescribed flow (exact)"
        out["L_flow"], out["L_flow_reason"] = None, "prescribed flow: no flow development"
    elif model.transport == "conservative":
        # every flux is conserved: the far field is the fully developed state of the inlet fluxes
        far, basis = fd, "fully developed state of the inlet fluxes (exact: conservative transport)"
        _length(out, "L_flow", p.x, p.v_avg, fd.v_inf)
        out["L_flow_basis"], out["v_inf_reference"] = basis, fd.v_inf
    else:
        far, basis = _paper_far_field(model, p, fd, out)
    ref_dy = float(dy[-1]) if far is None else far.dycom_inf
    out["dycom_inf_reference"], out["L_seg_basis"] = ref_dy, basis if far is not None else OWN_VALUE
    out["dycom_inf"] = fd.dycom_inf
    _length(out, "L_seg", p.x, dy, ref_dy)
    out["species"] = _per_species(model, p, fd, far, f_ranges)
    return out


OWN_VALUE = "run's own saturated value"
OUTLET_ESTIMATE = "fully developed state of the outlet species fluxes (estimate)"


def _paper_far_field(model: ChuteModel, p: Profiles, fd: FullyDevelopedState, out: dict):
    """The paper's model conserves no species flux: the far field is the run's own saturated value
    where it has one, else the fully developed state of the outlet species fluxes (an estimate).
    Sets L_flow; returns (that state, the basis of L_seg's reference), the state None when Delta
    y_com saturates (its own value is the reference)."""
    far = mixture_state(model.laws, fd.Q, [float(q[-1]) for q in p.q_species], model.inlet.slip)
    far = dataclasses.replace(far, names=model.mixture.names)
    out["dycom_inf_outlet_flux"] = far.dycom_inf
    if saturated(p.x, p.v_avg):
        v_ref, vbasis = float(p.v_avg[-1]), OWN_VALUE
    else:
        v_ref, vbasis = far.v_inf, OUTLET_ESTIMATE.replace("species fluxes", "heavy flux") if p.binary else \
            OUTLET_ESTIMATE
    _length(out, "L_flow", p.x, p.v_avg, v_ref)
    out["L_flow_basis"], out["v_inf_reference"] = vbasis, v_ref
    if saturated(p.x, p.dycom):
        return None, OWN_VALUE
    return far, (OUTLET_ESTIMATE.replace("species fluxes", "heavy flux") if p.binary else OUTLET_ESTIMATE)


def _per_species(model: ChuteModel, p: Profiles, fd: FullyDevelopedState, far, f_ranges: dict) -> dict:
    """Every species' entry of summary.json's ``species``: its density ratio, outlet y_com, flux drift, range
    of f, and L_seg by the 95 % rule on its y_com (against the far field's, or the run's own saturated
    value, by the rule of Delta y_com)."""
    fluxes = species_fluxes(p)
    out = {}
    for i, name in enumerate(p.names):
        yc, q = p.ycom[i], fluxes[i]
        entry = {"density_ratio": p.ratios[i], "ycom_inlet": float(yc[0]), "ycom_outlet": float(yc[-1]),
                 "flux_drift": float(np.max(np.abs(q / q[0] - 1.0))) if q[0] != 0.0 else None,
                 "flux_outlet_change": float(q[-1] / q[0] - 1.0) if q[0] != 0.0 else None}
        if name in f_ranges:
            entry["f_min"], entry["f_max"] = (float(v) for v in f_ranges[name])
        state = far if far is not None else fd
        own = model.scene == "coupled" and model.transport == "paper" and (far is None or saturated(p.x, yc))
        reference = float(yc[-1]) if own else state.ycom_inf[i]
        entry["ycom_inf"] = fd.ycom_inf[i]
        entry["ycom_inf_reference"] = reference
        if reference is None or not np.isfinite(yc).all():
            entry["L_seg"], entry["L_seg_reason"] = None, "the species is not carried to the far field"
        else:
            _length(entry, "L_seg", p.x, yc, reference)
        out[name] = entry
    return out
