r"""BASELINE (``--method baseline``), not the marching solver: the paper's own algorithm, re-implemented.

Kumawat et al., Supplementary Material, Algorithm 1 (MATLAB ``pdepe``):
march in x with a fixed step dx = 1 on a fixed grid of N_y = 200 points across
[0, h]; at every station compute rho, gd, P, I and mu(I) from the current
profiles, advance momentum and species one step with pdepe, then adjust h by
increments dh0 until the flux error is below 1e-6. Reproduced here as a
performance/accuracy reference for ``--method marching``:

* per station, a method-of-lines implicit step: backward Euler in x, and in y
  the Skeel-Berzins (pdepe, m = 0) second-order discretisation on the uniform
  node grid y_i = i h/(N-1): for node i,
      (D-/2 c_{i-1/2} + D+/2 c_{i+1/2}) (w_i - w_i^old)/dx
          = F_{i+1/2} - F_{i-1/2} + D-/2 s_{i-1/2} + D+/2 s_{i+1/2},
  c, F, s at the midpoints (u and f averaged, derivatives by differences);
  momentum c = phi rho u, F = tau, s = phi rho sin(theta); species c = u,
  F = S f(1 - f) + D df/dy, s = 0; u = u_b at the base, F = 0 at the surface,
  zero species flux at both ends;
* the coefficients the algorithm computes *before* calling pdepe are lagged
  from the previous station (our reading of the algorithm: pdepe cannot
  evaluate the overburden integral inside its flux function): P(y), the
  viscosity eta = mu(I) P/|gd|, S = cos(r-1)/(6 c eta) and D = b |gd|, so the
  shear stress in the step is tau = eta_lag du/dy;
* the previous profiles are functions of y ("v_in(y) <- v(y)"): for a trial h
  they are interpolated onto the new node grid (linear; extrapolated beyond
  the old surface). No mesh-motion term: the grid is fixed during the step;
* h: from h_trial = h(x), step h by +-dh0 toward the target; when the flux
  error changes sign the increment is halved (without this a fixed increment
  cannot reach the tolerance). Each trial re-solves the implicit step.
  Tolerance: |q/Q - 1| < 1e-6 on the TOTAL mass flux. The paper's epsilon
  compares each species' flux with the previous station; the model does not
  conserve the heavy flux (docs/model.md), so that criterion cannot be met and the
  total mass flux, the only imposed one, is used instead.

Consequences, by construction: first order in dx, a lag error O(dx) in the
rheology, and flux error ~1e-6 instead of the marching solver's ~1e-12.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse.linalg import splu

from ..errors import SolverError
from ..fieldfile import FIELD_FILE, write_fields
from ..model.chute import ChuteModel
from ..model.closures import from_top
from ..schema import Case
from ..solution import Profiles, Solution, SpeciesIntegrals, fraction_fields
from .jacobian import ColouredJacobian

N_Y = 200
DX = 1.0
DH0 = 1e-2
FLUX_TOL = 1e-6
MAX_TRIALS = 400
NEWTON_TOL = 1e-10
NEWTON_MAX_IT = 30


class _Grid:
    def __init__(self, n):
        self.n = n


@dataclass
class Lagged:
    """Coefficients at the N-1 midpoints, frozen for one step."""

    eta: np.ndarray
    S: np.ndarray
    D: np.ndarray
    P: np.ndarray


class BaselineStep:
    """Residual of one backward-Euler pdepe-like step on the node grid of a trial h.

    Unknowns per node: (u, f) (coupled), (u) (flow), (f) (segregation). The
    interface matches what ColouredJacobian needs.
    """

    stencil_radius = 1
    has_h = False

    def __init__(self, scene, laws, h, ub, lag: Lagged, u_frozen=None):
        self.scene, self.laws, self.h, self.ub, self.lag = scene, laws, h, ub, lag
        self.names = {"coupled": ("u", "f"), "flow": ("u",), "segregation": ("f",)}[scene]
        self.n_nodes = N_Y
        self.grid = _Grid(N_Y)
        self.dy = h / (N_Y - 1)
        self.u_frozen = u_frozen

    @property
    def nv(self):
        return len(self.names)

    @property
    def size(self):
        return self.nv * N_Y

    def split(self, z):
        b = z.reshape(z.shape[:-1] + (N_Y, self.nv))
        return {n: b[..., i] for i, n in enumerate(self.names)}

    def residual(self, z, a0, hist):
        laws, lag, dy = self.laws, self.lag, self.dy
        v = self.split(z)
        old = self.split(hist)
        f = v.get("f")
        u = v["u"] if "u" in v else np.broadcast_to(self.u_frozen, f.shape)
        rho = laws.rho([f]) if f is not None else np.ones_like(u)
        rho_m = 0.5 * (rho[..., 1:] + rho[..., :-1])
        u_m = 0.5 * (u[..., 1:] + u[..., :-1])
        half = 0.5 * dy
        out = {}

        def lump(c_m, wdot, F, s_m):
            """Skeel-Berzins node equations (F = 0 beyond both ends; the base row is replaced for u)."""
            zero = np.zeros_like(F[..., :1])
            Fu = np.concatenate([F, zero], axis=-1)
            Fd = np.concatenate([zero, F], axis=-1)
            cz = np.zeros_like(c_m[..., :1])
            cu = np.concatenate([c_m, cz], axis=-1)
            cd = np.concatenate([cz, c_m], axis=-1)
            su = np.concatenate([s_m, cz], axis=-1)
            sd = np.concatenate([cz, s_m], axis=-1)
            return half * (cu + cd) * wdot - (Fu - Fd) - half * (su + sd)

        if "u" in v:
            tau = lag.eta * np.diff(u, axis=-1) / dy
            udot = a0 * u + old["u"]
            R = lump(laws.phi * rho_m * u_m, udot, tau, laws.phi * rho_m * laws.sin)
            R = np.concatenate([(u[..., :1] - self.ub) * 1e2, R[..., 1:]], axis=-1)
            out["u"] = R / (laws.phi * dy)
        if f is not None:
            f_m = 0.5 * (f[..., 1:] + f[..., :-1])
            F = lag.S * f_m * (1.0 - f_m) + lag.D * np.diff(f, axis=-1) / dy
            fdot = a0 * f + old["f"]
            out["f"] = lump(u_m, fdot, F, np.zeros_like(u_m)) / dy
        return np.stack([out[n] for n in self.names], axis=-1).reshape(z.shape[:-1] + (-1,))


def _lag(laws, y, u, f, ub, kin=None) -> Lagged:
    """Coefficients at the midpoints from the (interpolated) previous profiles."""
    ym = 0.5 * (y[1:] + y[:-1])
    if kin is not None:
        P, gd, eta = kin.P(ym), kin.gd(ym), kin.viscosity(ym)
        return Lagged(eta, laws.segregation_from_viscosity(laws.r - 1.0, eta), laws.diffusivity(gd), P)
    rho = laws.rho([f]) if f is not None else np.ones_like(u)
    # overburden at the nodes by the trapezoid rule, from the top; midpoints by averaging
    seg = 0.5 * (rho[1:] + rho[:-1]) * np.diff(y)
    m_nodes = np.concatenate([from_top(seg), [0.0]])
    P = laws.K * laws.phi * 0.5 * (m_nodes[1:] + m_nodes[:-1])
    rho_m = 0.5 * (rho[1:] + rho[:-1])
    gd = np.diff(u) / np.diff(y)
    eta = laws.viscosity(gd, P, rho_m)
    S = laws.segregation_coefficient(gd, P, rho_m, laws.r - 1.0)
    return Lagged(eta, S, laws.diffusivity(gd), P)


def _interp(y_new, y_old, v_old, extrapolate: bool):
    out = np.interp(y_new, y_old, v_old)
    if extrapolate:
        beyond = y_new > y_old[-1]
        slope = (v_old[-1] - v_old[-2]) / (y_old[-1] - y_old[-2])
        out[beyond] = v_old[-1] + slope * (y_new[beyond] - y_old[-1])
    return out


class BaselineMarcher:
    def __init__(self, model: ChuteModel, log: Callable = print):
        self.model, self.log = model, log
        self.laws = model.laws
        self.scene = model.scene
        self.kin = model.kinematics
        st = model.inlet
        self.ub = st.slip
        if self.scene == "segregation":
            self.h0 = self.kin.h
            y = np.linspace(0.0, self.h0, N_Y)
            self.u0, self.f0 = self.kin.u(y), self.kin.f_inlet[0](y)
            self.Q = self.kin.Q
        else:
            self.h0 = st.h0
            y = np.linspace(0.0, self.h0, N_Y)
            self.u0 = st.u(y)
            self.f0 = st.fractions[0](y) if st.fractions is not None else None
            self.Q = model.Q
        self.newton_iterations = 0
        self.trials = 0

    def flux(self, h, u, f):
        xi = np.linspace(0.0, 1.0, N_Y)
        rho = self.laws.rho([f]) if f is not None else np.ones_like(u)
        if self.scene == "segregation":
            rho = np.full_like(u, self.kin.rho_T)
        return self.laws.phi * h * np.trapezoid(rho * u, xi)

    def solve_step(self, h, y_old, u_old, f_old):
        """One implicit step on [0, h]: returns (u, f) on the new nodes."""
        y = np.linspace(0.0, h, N_Y)
        ui = _interp(y, y_old, u_old, True) if self.scene != "segregation" else self.u0
        fi = _interp(y, y_old, f_old, False) if f_old is not None else None
        lag = _lag(self.laws, y, ui, fi, self.ub, self.kin)
        step = BaselineStep(self.scene, self.laws, h, self.ub, lag, u_frozen=self.u0 if self.kin else None)
        cur = {"u": ui, "f": fi}
        z0 = np.stack([cur[n] for n in step.names], axis=-1).reshape(-1)
        a0, hist = 1.0 / DX, -z0 / DX
        jac = ColouredJacobian(step)
        z = z0.copy()
        for _ in range(NEWTON_MAX_IT):
            J, R = jac(z, a0, hist)
            if np.max(np.abs(R)) <= NEWTON_TOL:
                break
            z = z + splu(J).solve(-R)
            self.newton_iterations += 1
        else:
            raise SolverError(f"baseline: the implicit step did not converge at h = {h:.6g}")
        if not np.isfinite(z).all():
            raise SolverError(f"baseline: non-finite solution at h = {h:.6g}")
        v = step.split(z)
        return v.get("u", self.u0), v.get("f")

    def run(self):
        t0 = time.perf_counter()
        L = self.model.length
        n = max(1, math.ceil(L / DX - 1e-9))
        xs = np.linspace(0.0, L, n + 1)
        h = self.h0
        y = np.linspace(0.0, h, N_Y)
        u, f = self.u0.copy(), None if self.f0 is None else self.f0.copy()
        H, US, FS = [h], [u], [f]
        next_log = 0.1
        for k in range(1, n + 1):
            if self.scene == "segregation":
                u_new, f_new = self.solve_step(h, y, u, f)
            else:
                ht, dh, last_sign = h, DH0, 0.0
                for _ in range(MAX_TRIALS):
                    self.trials += 1
                    u_new, f_new = self.solve_step(ht, y, u, f)
                    err = self.flux(ht, u_new, f_new) / self.Q - 1.0
                    if abs(err) < FLUX_TOL:
                        break
                    sign = math.copysign(1.0, err)
                    if last_sign and sign != last_sign:
                        dh *= 0.5
                    last_sign = sign
                    ht -= sign * dh  # flux too large: thinner layer
                else:
                    raise SolverError(f"baseline: h not found within {MAX_TRIALS} trials at x = {xs[k]:.6g}")
                h = ht
            y = np.linspace(0.0, h, N_Y)
            u, f = u_new, f_new
            H.append(h)
            US.append(u)
            FS.append(f)
            if xs[k] >= next_log * L - 1e-9:
                self.log(f"  x = {xs[k]:9.4g} ({100 * xs[k] / L:3.0f} %): h = {h:.6g}, "
                         f"h trials so far {self.trials}, Newton iterations {self.newton_iterations}")
                next_log += 0.1
        self.wall = time.perf_counter() - t0
        return xs, np.array(H), np.array(US), (None if f is None else np.array(FS))


def baseline_profiles(pm: BaselineMarcher, xs, H, U, F) -> Profiles:
    """Per-station profiles by the trapezoidal rule on the node grid (the one its flux test uses)."""
    laws = pm.laws
    xi = np.linspace(0.0, 1.0, N_Y)
    Ub = np.trapezoid(U, xi, axis=1)
    q = np.array([pm.flux(h, u, f) for h, u, f in zip(H, U, F if F is not None else [None] * len(H))])
    if F is None:
        return Profiles.from_integrals(xs, H, Ub, q)
    mixture = pm.model.mixture
    return Profiles.from_integrals(xs, H, Ub, q, SpeciesIntegrals(
        q_species=[laws.phi * laws.r * H * np.trapezoid(F * U, xi, axis=1)], f_means=[np.trapezoid(F, xi, axis=1)],
        xif_means=[np.trapezoid(F * xi, xi, axis=1)], names=mixture.names, ratios=mixture.ratios))


def node_fields(pm: BaselineMarcher, H, U, F) -> dict[str, np.ndarray]:
    """u, P, gamma_dot, I, eta (f, v_seg) at the nodes of every station (base and surface
    included), for the field file (fieldfile.py)."""
    laws = pm.laws
    out = {k: [] for k in ("u", "P", "gamma_dot", "I", "eta") + (("f", "v_seg") if F is not None else ())}
    for k, (h, u) in enumerate(zip(H, U)):
        y = np.linspace(0.0, h, N_Y)
        f = F[k] if F is not None else None
        if pm.kin is not None:
            P, gd, rho = pm.kin.P(y), pm.kin.gd(y), np.full(N_Y, pm.kin.rho_T)
        else:
            rho = laws.rho([f]) if f is not None else np.ones(N_Y)
            seg = 0.5 * (rho[1:] + rho[:-1]) * np.diff(y)
            P = laws.K * laws.phi * np.concatenate([from_top(seg), [0.0]])
            gd = np.gradient(u, y)
        with np.errstate(divide="ignore", invalid="ignore"):
            out["u"].append(u)
            out["P"].append(P)
            out["gamma_dot"].append(gd)
            out["I"].append(laws.inertial_number(gd, P, rho))
            out["eta"].append(laws.viscosity(gd, P, rho))
            if f is not None:
                out["f"].append(f)
                # the heavy grains' density difference against the local mixture's (rho is frozen in a
                # segregation scene)
                out["v_seg"].append(-laws.segregation_coefficient(gd, P, rho, laws.r - laws.rho([f])))
    return {k: np.array(v) for k, v in out.items()}


def solve(case: Case, model: ChuteModel, log: Callable = print) -> Solution:
    """The baseline's Solution of ``case`` (its ``model``; the case's numerics are not used)."""
    log(f"baseline (Kumawat et al. Algorithm 1): dx = {DX:g}, N_y = {N_Y}, dh0 = {DH0:g}, "
        f"flux tolerance {FLUX_TOL:g}; the case's numerics are not used")
    pm = BaselineMarcher(model, log)
    xs, H, U, F = pm.run()
    stats = {
        "baseline": "re-implementation of the paper's Algorithm 1 (pdepe-like BE step, h by increments)",
        "mesh": {"nxi": N_Y, "steps": len(xs) - 1, "dx_min": DX, "dx_max": DX, "dh0": DH0},
        "unknowns": N_Y * (2 if case.scene == "coupled" else 1),
        "newton_iterations": pm.newton_iterations, "h_trials": pm.trials, "continuation_steps": 0,
        "wall_time_s": pm.wall,
        # no mesh motion: the profiles are re-interpolated, extrapolated beyond the old surface
        "surface_closure": case.surface_closure and "extrapolation",
    }
    log(f"done: {len(xs) - 1} stations, {pm.trials} h trials, {pm.newton_iterations} Newton iterations, "
        f"h(L) = {H[-1]:.6g}, {pm.wall:.1f} s")

    def field_file(folder: Path) -> list[str]:
        write_fields(folder / FIELD_FILE, xs, np.linspace(0.0, 1.0, N_Y), H, node_fields(pm, H, U, F))
        return [FIELD_FILE]

    fields = {"u": np.asarray(U, float)} | ({} if F is None else fraction_fields(model.mixture.names, [F]))
    return Solution(method="baseline", scene=case.scene, x=xs, xi=np.linspace(0.0, 1.0, N_Y), h=H, fields=fields,
                    profiles=baseline_profiles(pm, xs, H, U, F), stats=stats, case=case, model=model,
                    write_fields=field_file)
