"""Derived quantities every solver reports (docs/model.md), from its per-station profiles.

A solver hands over, for each station x_j, integrals over its own column computed
with the quadrature consistent with its discretisation (so that the flux it imposes
is the flux measured here): h(x), v_avg = int_0^1 u dxi, q = int_0^h phi rho u dy
and, for binary scenes, q_H = int_0^h phi r f u dy and the centres of mass
(solution.Profiles). From those: Delta y_com = y_com,L - y_com,H, the flux errors and
the development lengths L_flow and L_seg, with the rules of docs/model.md (null plus a
reason when the domain is too short; the reference far-field value and how it was
obtained are reported next to each length).
"""

from __future__ import annotations

import numpy as np

from ..errors import SolverError
from ..model.chute import ChuteModel
from ..model.limits import FullyDevelopedState, binary_state, fully_developed
from ..solution import Profiles, Solution

DEVELOPED = 0.95
SATURATION_WINDOW = 0.2  # last fraction of the domain inspected for saturation
SATURATION_TOL = 1e-3  # relative change there that counts as saturated
INLET_FLUX_TOLERANCE = 1e-3  # tabulated profiles' interpolants are off by ~1e-4 (fem/problem.py)


def summary_of(sol: Solution) -> dict:
    """summary.json of a converged solve: the case, the method's statistics, every result."""
    out = {"case": sol.case.model_dump(mode="json"), "scene": sol.scene, "method": sol.method, **sol.stats,
           "converged": True, **summarize(sol.model, sol.profiles, sol.f_range)}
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


def summarize(model: ChuteModel, p: Profiles, f_range: tuple[float, float] | None = None) -> dict:
    """The result keys shared by every method (summary.json), from the profiles of a solve of ``model``."""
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
    out.update(_segregation(model, p, fd, f_range))
    return out


def _length(out: dict, key: str, x, y, y_inf: float) -> None:
    """out[key] = the development length of y towards y_inf, and out[key_reason] when null."""
    out[key], reason = development_length(x, y, y_inf)
    if reason:
        out[f"{key}_reason"] = reason


def _segregation(model: ChuteModel, p: Profiles, fd: FullyDevelopedState, f_range) -> dict:
    """The keys of a binary scene: the heavy flux, y_com, and L_flow and L_seg against the far
    field each transport model can state (exact, or estimated from the outlet heavy flux)."""
    drift = p.q_H / p.q_H[0] - 1.0
    dy = p.dycom
    out = {"species_flux_drift": float(np.max(np.abs(drift))), "species_flux_outlet_change": float(drift[-1])}
    out["f_min"], out["f_max"] = (float(f_range[0]), float(f_range[1])) if f_range else (None, None)
    out.update({"ycom_H_outlet": float(p.ycom_H[-1]), "ycom_L_outlet": float(p.ycom_L[-1]),
                "dycom_inlet": float(dy[0]), "dycom_outlet": float(dy[-1])})
    if model.scene == "segregation":
        # frozen flow: the heavy flux is conserved, the far field is exact
        ref_dy, basis = fd.dycom_inf, "equilibrium of the prescribed flow (exact)"
        out["L_flow"], out["L_flow_reason"] = None, "prescribed flow: no flow development"
    elif model.transport == "conservative":
        # both fluxes are conserved: the far field is the fully developed state of the inlet fluxes
        ref_dy, basis = fd.dycom_inf, "fully developed state of the inlet fluxes (exact: conservative transport)"
        _length(out, "L_flow", p.x, p.v_avg, fd.v_inf)
        out["L_flow_basis"], out["v_inf_reference"] = basis, fd.v_inf
    else:
        ref_dy, basis = _paper_far_field(model, p, fd, out)
    out["dycom_inf_reference"], out["L_seg_basis"] = ref_dy, basis
    out["dycom_inf"] = fd.dycom_inf
    _length(out, "L_seg", p.x, dy, ref_dy)
    return out


def _paper_far_field(model: ChuteModel, p: Profiles, fd: FullyDevelopedState, out: dict) -> tuple[float, str]:
    """The paper's model conserves neither flux: the far field is the run's own saturated value
    where it has one, else the fully developed state of the outlet heavy flux (an estimate).
    Sets L_flow; returns the reference of L_seg and its basis."""
    far = binary_state(model.laws, fd.Q, float(p.q_H[-1]), model.inlet.slip)
    out["dycom_inf_outlet_flux"] = far.dycom_inf
    estimate = "fully developed state of the outlet heavy flux (estimate)"
    if saturated(p.x, p.v_avg):
        v_ref, vbasis = float(p.v_avg[-1]), "run's own saturated value"
    else:
        v_ref, vbasis = far.v_inf, estimate
    _length(out, "L_flow", p.x, p.v_avg, v_ref)
    out["L_flow_basis"], out["v_inf_reference"] = vbasis, v_ref
    dy = p.dycom
    if saturated(p.x, dy):
        return float(dy[-1]), "run's own saturated value"
    return far.dycom_inf, estimate
