r"""The discrete equations of one station: residual of a scene's column.

Finite volumes in xi (grid.py), cell-centred unknowns, per cell in this order:

* ``coupled``:     u_j, f_j, .., m_j (f, f2, ..: the solved species' fractions, every
                                    species but the lightest, whose fraction is the
                                    remainder; m_j: overburden int rho dxi' at the cell's
                                    lower face; an auxiliary unknown so that the
                                    Jacobian stays banded) + h (bordered);
* ``flow``:        u_j             (rho = 1, m = 1 - xi is known) + h;
* ``segregation``: f_j, ..         (u, P, eta, gd frozen, h fixed);
* conservative transport adds w_j = W_{j+1/2} to ``flow`` and ``coupled`` (below).

With the x-derivative of a station quantity written d(.) = a0 (.) + hist
(the BDF formula: hist holds the known past stations), the cell equations,
each divided by its cell width (and scaled to be O(du/dx)), are

momentum  phi rho_j u_j [du_j - xi_j (dh/h) (u_xi)_j] = phi rho_j sin(theta)
                                      + (tau_{j+1/2} - tau_{j-1/2}) / (h dxi_j),
          tau_{1/2} from the base node u = u_b, tau_{N+1/2} = 0 (P = 0);
species   (u_j/h) [d(h f)_j + (G_{j+1/2} - G_{j-1/2})/dxi_j] = -(Phi_{j+1/2} - Phi_{j-1/2})/(h dxi_j)
          for every solved species, G = -xi h' f the mesh-motion flux (donor cell; G = 0 at
          the base, at the surface the species' trace, ~0 unless the top is packed,
          model/closures.surface_traces), Phi the species' sum of pairwise exclusion fluxes
          (model/closures.species_fluxes), Phi_{1/2} = Phi_{N+1/2} = 0 (no total flux through
          base or surface);
          with ``surface_closure = "zero_flux"`` the bracket is instead
          h [d(f)_j - xi_j (h'/h) (f_xi)_j], f_xi upwinded (_mesh_motion_transport);
overburden m_j - m_{j+1} = rho_j dxi_j, m_{N+1} = 0;
constraint phi h sum_j rho_j u_j dxi_j = Q   (the row that determines h).

In the momentum equation the mesh-motion derivative (u_xi) is a second-order
three-point difference (grid.py: u is smooth); the species equation uses the
conservative (geometric-conservation) form above, because f has an unresolved
boundary layer under a receding surface; the face fluxes are model/closures.py's, their
Peclet integral is in fluxes.py. Every function here
accepts a leading batch axis (z of shape (..., n)) and complex values, so the
Jacobian can be assembled from a handful of batched complex-step residuals.

Conservative transport (``transport = "conservative"``, docs/model.md variant): the
mapped vertical velocity W = v - xi h' u is kept, from discrete continuity
(W at the upper face of each cell, ``w_j`` = W_{j+1/2}, an auxiliary unknown
like m so the Jacobian stays banded)::

continuity (w_j - w_{j-1}) / dxi_j + d(h u)_j = 0,  w_0 = W(0) = 0;
momentum   phi rho_j [u_j du_j + (W_j/h) (u_xi)_j] = ... (the paper's form is W = -xi h' u);
species    [d(h u f)_j + (F_{j+1/2} - F_{j-1/2})/dxi_j] / h = -(Phi_{j+1/2} - Phi_{j-1/2})/(h dxi_j),
           F = W f_face, F = 0 at the base and at the surface (kinematic condition);
constraint h sum_j u_j dxi_j = Q_V (the volume flux of the inlet column).

d(.) is the same BDF formula for every transported quantity (h u in the
continuity, h u f in the species equation), so the cell equations telescope:
d(sum h u f dxi) = -W_{N+1/2} f = 0, and W_{N+1/2} = -d(Q_V) = 0 because the
constraint holds at every station. Volume, heavy and mass fluxes are then
conserved to the Newton tolerance at every station. The surface value w_N is
still solved (its row is the continuity of the top cell) but enters no flux: it
is -d(Q_V), zero to that tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..model.closures import from_top, peclet, species_fluxes, surface_traces
from ..model.mixture import density_groups, species_fields
from ..model.physics import Laws
from .fluxes import overburden_log_integral
from .grid import XiGrid

TRANSPORTS = ("paper", "conservative")
SURFACE_CLOSURES = ("trace", "zero_flux")  # see Column._mesh_motion_transport


# -- conservative transport: the mapped vertical velocity W and its fluxes ----------

def continuity_residual(w, hu_dot, dxi):
    """(W_{j+1/2} - W_{j-1/2})/dxi_j + d(h u)_j: discrete continuity, W_{1/2} = 0 at the base.

    d(h u) is the BDF formula the species equation applies to h u f, which is what
    makes the summed species equations telescope (no discrete source of heavy grains).
    """
    below = np.concatenate([np.zeros_like(w[..., :1]), w[..., :-1]], axis=-1)
    return (w - below) / dxi + hu_dot


def w_flux_faces(w):
    """W at the N + 1 faces as the fluxes see it: 0 at the base and at the surface.

    The surface value is the kinematic condition W(1) = 0; the solved w_N equals
    -d(Q_V), zero to the Newton tolerance, and is not used, so no heavy grains
    can cross the surface through a residual.
    """
    zero = np.zeros_like(w[..., :1])
    return np.concatenate([zero, w[..., :-1], zero], axis=-1)


def vertical_advection_of_u(W_faces, uxi, h):
    """(W/h) u_xi at the centres, W_c the mean of the two faces (exact at the midpoint).

    Replaces the paper's mesh-motion term -xi (h'/h) u u_xi (its W = -xi h' u, v = 0).
    """
    Wc = 0.5 * (W_faces[..., :-1] + W_faces[..., 1:])
    return Wc / h[..., None] * uxi


def vertical_species_flux(W_faces, f):
    """F = W f_face at the interior faces (0 at base and surface), f_face central.

    Central: second order in N; it does not by itself guarantee f in [0, 1] (the
    segregation-diffusion flux does, where its cell Peclet number dominates W;
    the run reports f_min and f_max). Why central rather than donor cell: W f is small
    against the segregation flux, so both keep f in [0, 1] and converge at order 2 in N
    on the paper's cases, and central has the smaller error (docs/design-notes.md).
    """
    zero = np.zeros_like(f[..., :1])
    fc = np.concatenate([zero, 0.5 * (f[..., :-1] + f[..., 1:]), zero], axis=-1)
    return W_faces * fc


class State(NamedTuple):
    """A station's fields for any scene (f: the solved species' fractions, None in a flow; rho, m None in
    a segregation scene)."""

    u: np.ndarray
    f: tuple | None
    rho: np.ndarray | None
    m: np.ndarray | None
    h: np.ndarray


@dataclass
class Frozen:
    """Prescribed kinematics of a segregation scene, evaluated on the grid."""

    h: float
    u: np.ndarray  # cell centres
    k: np.ndarray  # interior faces: D / (h dface)
    mu: np.ndarray  # interior faces: the friction of the frozen flow
    log_integral: np.ndarray  # interior faces: int dxi/m between the centres either side
    rho_T: float = 1.0  # density at which the frozen stresses were computed


@dataclass
class Column:
    """One station's equations for a scene; ``stencil_radius`` in cells."""

    scene: str
    grid: XiGrid
    laws: Laws
    Q: float
    slip: float
    u_scale: float
    frozen: Frozen | None = None
    stencil_radius: int = 2
    transport: str = "paper"
    QV: float | None = None  # volume flux of the inlet column (conservative transport)
    surface_closure: str = "trace"  # paper transport with a free h only (mesh motion through xi = 1)
    groups: tuple | None = None  # the species by density (mixture.density_groups; default: from the laws)
    names: tuple = field(init=False)
    species: tuple = field(init=False)  # the names of the solved species' fraction fields

    def __post_init__(self):
        if self.transport not in TRANSPORTS:
            raise ValueError(f"transport {self.transport!r}: use one of {TRANSPORTS}")
        if self.surface_closure not in SURFACE_CLOSURES:
            raise ValueError(f"surface_closure {self.surface_closure!r}: use one of {SURFACE_CLOSURES}")
        self.species = species_fields(len(self.laws.ratios)) if self.scene != "flow" else ()
        if self.groups is None and self.species:
            self.groups = density_groups((1.0, *self.laws.ratios))
        # W is an unknown only where the flow is solved: a segregation scene's prescribed
        # flow is x-independent, so continuity gives W = 0 there exactly
        w = ("w",) if self.conservative and self.scene != "segregation" else ()
        fields = {"flow": ("u",), "coupled": ("u", *self.species, "m"), "segregation": self.species}
        self.names = fields[self.scene] + w

    @property
    def conservative(self) -> bool:
        return self.transport == "conservative"

    # -- layout ----------------------------------------------------------------
    @property
    def nv(self) -> int:
        return len(self.names)

    @property
    def has_h(self) -> bool:
        return self.scene != "segregation"

    @property
    def size(self) -> int:
        return self.nv * self.grid.n + (1 if self.has_h else 0)

    def split(self, z):
        """Views of the fields of z (leading batch axes kept): dict name -> (..., N), and h."""
        N, nv = self.grid.n, self.nv
        block = z[..., : N * nv].reshape(z.shape[:-1] + (N, nv))
        out = {name: block[..., i] for i, name in enumerate(self.names)}
        h = z[..., -1] if self.has_h else None
        return out, h

    def join(self, fields: dict, h=None) -> np.ndarray:
        block = np.stack([np.asarray(fields[n], float) for n in self.names], axis=-1).reshape(-1)
        return np.concatenate([block, [h]]) if self.has_h else block

    # -- pieces ----------------------------------------------------------------
    def overburden(self, f):
        """m at the lower faces of the cells for given fractions ``f`` of the solved species (the
        m-equations solved)."""
        rho = self.laws.rho([np.asarray(fk, float) for fk in f]) * self.grid.dxi
        return from_top(rho)

    def faces_of_flow(self, u, rho, m_lower, h):
        """gd, P, rho at the N faces below each cell (face 0 = base): the shear-stress inputs."""
        g = self.grid
        ub = self.slip
        du = np.concatenate([(u[..., :1] - ub), np.diff(u, axis=-1)], axis=-1)
        dist = np.concatenate([g.xi[:1], g.dface])
        gd = du / (h[..., None] * dist)
        rho_f = np.concatenate([rho[..., :1], 0.5 * (rho[..., 1:] + rho[..., :-1])], axis=-1)
        P = self.laws.K * self.laws.phi * h[..., None] * m_lower
        return gd, P, rho_f

    def state(self, z) -> State:
        """u, f, rho, m (lower faces), h for any scene, batched."""
        g, laws = self.grid, self.laws
        flds, h = self.split(z)
        if self.scene == "flow":
            u = flds["u"]
            f = None
            rho = np.ones_like(u)
            m = np.broadcast_to(1.0 - g.faces[:-1], u.shape)
        elif self.scene == "coupled":
            u, f, m = flds["u"], tuple(flds[k] for k in self.species), flds["m"]
            rho = laws.rho(f)
        else:
            f = tuple(flds[k] for k in self.species)
            u = np.broadcast_to(self.frozen.u, f[0].shape)
            rho = None
            m = None
            h = np.full(f[0].shape[:-1], self.frozen.h)
        return State(u, f, rho, m, h)

    # -- residual ----------------------------------------------------------------
    def residual(self, z, a0: float, hist: np.ndarray) -> np.ndarray:
        """Scaled residual of the station equations; hist = known part of the BDF formula."""
        g = self.grid
        st = self.state(z)
        u, f, rho, m, h = st
        hist_f, hist_h = self.split(hist[..., : self.size])
        hist_x = self._split_transported(hist[..., self.size:])  # BDF history of h f, or h u f and h u
        W = hdot = faces = None
        if self.conservative:
            W = w_flux_faces(self.split(z)[0]["w"]) if "w" in self.names else np.zeros(u.shape[:-1] + (g.n + 1,))
        if self.has_h:
            dh = a0 * h + hist_h
            hdot = (dh / h)[..., None] * g.xi  # xi h'/h at the centres
        out = {}
        if self.scene in ("flow", "coupled"):
            faces = self.faces_of_flow(u, rho, m, h)
            out["u"] = self._momentum(st, faces, a0 * u + hist_f["u"], hdot, W)
        if f is not None:
            dPhi, hscale = self._segregation_divergence(st, faces)
            traces = surface_traces(tuple(fk[..., -1] for fk in f), self.groups)
            for name, fk, dPhi_k, trace in zip(self.species, f, dPhi, traces):
                if self.conservative:
                    # d(h u f)/dx|_xi + d(W f)/dxi, divided by h like the other forms
                    huf_dot = a0 * h[..., None] * u * fk + hist_x["hu" + name]
                    Wf = vertical_species_flux(W, fk)
                    transport_f = (huf_dot + np.diff(Wf, axis=-1) / g.dxi) / hscale
                elif self.has_h:
                    transport_f = u * self._mesh_motion_transport(fk, trace, h, dh, a0, hist_f[name],
                                                                  hist_x["h" + name])
                else:
                    transport_f = u * (a0 * fk + hist_f[name])
                out[name] = (transport_f + dPhi_k / (hscale * g.dxi)) / self.u_scale
        out.update(self._auxiliary_rows(st, z, a0, hist_x))
        block = np.stack([out[n] for n in self.names], axis=-1).reshape(z.shape[:-1] + (-1,))
        if not self.has_h:
            return block
        return np.concatenate([block, self._flux_constraint(u, rho, h)[..., None]], axis=-1)

    def _auxiliary_rows(self, st: State, z, a0: float, hist_x: dict) -> dict:
        """The rows of the auxiliary unknowns: the overburden m (coupled), W (conservative)."""
        g, out = self.grid, {}
        if self.scene == "coupled":
            m_up = np.concatenate([st.m[..., 1:], np.zeros_like(st.m[..., :1])], axis=-1)
            out["m"] = (st.m - m_up) / g.dxi - st.rho
        if "w" in self.names:
            hu_dot = a0 * st.h[..., None] * st.u + hist_x["hu"]
            out["w"] = continuity_residual(self.split(z)[0]["w"], hu_dot, g.dxi) / (st.h[..., None] * self.u_scale)
        return out

    def _momentum(self, st: State, faces, du, hdot, W):
        """The momentum rows (scaled): ``faces`` = faces_of_flow, ``du`` the BDF u', ``hdot`` =
        xi h'/h at the centres (paper transport), ``W`` the mapped vertical velocity (conservative)."""
        g, laws = self.grid, self.laws
        u, rho, h = st.u, st.rho, st.h
        gd, P, rho_f = faces
        tau = laws.shear_stress(gd, P, rho_f)
        tau_up = np.concatenate([tau[..., 1:], np.zeros_like(tau[..., :1])], axis=-1)
        uxi = g.ddxi_u_batched(u, self.slip)
        div = (tau_up - tau) / (laws.phi * h[..., None] * g.dxi)
        if self.conservative:
            transport_u = u * du + vertical_advection_of_u(W, uxi, h)
        else:
            transport_u = u * (du - hdot * uxi)
        return (rho * (transport_u - laws.sin) - div) / self.u_scale

    def _segregation_divergence(self, st: State, faces):
        """(Phi_{j+1/2} - Phi_{j-1/2} per cell of every solved species, the h it is divided by): the
        species' exclusion fluxes through the interior faces (zero through base and surface); frozen
        k, mu and int dxi/m in a segregation scene."""
        g, laws = self.grid, self.laws
        f = st.f
        if self.scene == "coupled":
            gd, P, rho_f = faces
            m, rho, h = st.m, st.rho, st.h
            gd_i, P_i, rho_i = gd[..., 1:], P[..., 1:], rho_f[..., 1:]
            D = laws.diffusivity(gd_i)
            mu = laws.friction(gd_i, P_i, rho_i)
            L = overburden_log_integral(m[..., 1:], rho[..., :-1], rho[..., 1:], g.dxi[:-1], g.dxi[1:])
            k = D / (h[..., None] * g.dface)
            hscale = h[..., None]
        else:
            k, mu, L, hscale = self.frozen.k, self.frozen.mu, self.frozen.log_integral, self.frozen.h
        ratios = (1.0, *laws.ratios)
        phi = species_fluxes(tuple(fk[..., :-1] for fk in f), tuple(fk[..., 1:] for fk in f), k,
                             lambda i, j: peclet(laws, mu, L, ratios[i] - ratios[j]))
        out = []
        for phi_i in phi:
            zero = np.zeros_like(phi_i[..., :1])
            out.append(np.concatenate([phi_i, zero], axis=-1) - np.concatenate([zero, phi_i], axis=-1))
        return out, hscale

    def _flux_constraint(self, u, rho, h):
        """The row that determines h: mass flux / Q - 1 (paper), volume flux / Q_V - 1 (conservative).

        With conservative transport the heavy flux is conserved by the species
        equations, so imposing the volume flux conserves the mass flux too; the
        paper's model conserves neither, so it imposes the mass flux (docs/model.md).
        """
        if self.conservative:
            return h * np.sum(u * self.grid.dxi, axis=-1) / self.QV - 1.0
        q = self.laws.phi * h * np.sum(rho * u * self.grid.dxi, axis=-1)
        return q / self.Q - 1.0

    def _mesh_motion_transport(self, f, trace, h, dh, a0, hist_f, hist_hf):
        """f_x|_y at the centres, written by ``surface_closure`` (the one place it is decided).

        ``trace`` (default): the mesh motion in conservative (geometric-conservation) form,
            h f_x|_y = (h f)_x|_xi + d/dxi (c f),  c = -xi h',
        so moving the grid alone never changes int f dy, and a uniform f stays uniform
        exactly (discrete GCL: h' is the same BDF formula). The xi-flux c f vanishes at
        the base (xi = 0); at every interior face it takes the upwind (donor) value:
        monotone, bounded in [0, 1]. (The non-conservative three-point form
        xi h'/h f_xi does not converge in N: at the unresolved depletion front its
        product with f_xi ~ 1/dxi changes the heavy content by O(1) per refinement.)
        At the surface face c t(f_N), t the species' trace (model/closures.surface_traces, the
        binary's f_N^20): heavy grains leave at the rate -h' t(f_N). Under a receding surface the
        converged profile packs,
        1 - f ~ (1 - xi)^(1/2), and the layer itself fixes the fraction phi of the
        arriving heavy grains that leave; the top cell is a slave whose value makes
        t(f_N) = phi, so every t onto [0, 1] converges to the same solution
        (docs/surface-closure.md). Where the surface rises, f_N -> 0 and t does not matter.

        ``zero_flux``: the paper's non-conservative form f_x|_xi - xi (h'/h) f_xi with
        f_xi a first-order upwind difference between centres and no surface value at
        all: only the segregation-diffusion flux is closed at xi = 1 (zero). Where
        the surface recedes (h' < 0) it is an outflow boundary and the grains leave
        with the top cell's value; where it rises, and at the base, the difference
        toward the missing neighbour is zero (f_xi = 0 in that cell). Equivalent to
        the conservative form with t(f_N) = f_N, up to first-order differences of the
        interior forms. The BDF history of h f is then unused.
        """
        g = self.grid
        if self.surface_closure == "zero_flux":
            a = -(dh / h)[..., None] * g.xi  # advection speed in xi, > 0 where h' < 0
            step = np.diff(f, axis=-1) / g.dface
            zero = np.zeros_like(step[..., :1])
            from_below = np.concatenate([zero, step], axis=-1)
            from_above = np.concatenate([step, zero], axis=-1)
            fxi = np.where(a.real > 0, from_below, from_above)
            return a0 * f + hist_f + a * fxi
        c = -(dh[..., None] * g.faces[1:])  # interior faces and the surface
        upper = np.concatenate([f[..., 1:], trace[..., None]], axis=-1)
        lower = np.concatenate([f[..., :-1], trace[..., None]], axis=-1)
        G = c * np.where(c.real > 0, lower, upper)
        dG = G - np.concatenate([np.zeros_like(G[..., :1]), G[..., :-1]], axis=-1)
        return (a0 * h[..., None] * f + hist_hf + dG / g.dxi) / h[..., None]

    def _transported_names(self) -> tuple:
        """The N-blocks after z in ``transported``, in order: h f_k (hf, hf2, ..) or h u f_k (huf, huf2,
        ..) of every solved species, and h u."""
        if self.conservative:
            huf = tuple("hu" + k for k in self.species)
            return {"coupled": huf + ("hu",), "flow": ("hu",), "segregation": huf}[self.scene]
        return tuple("h" + k for k in self.species) if self.scene == "coupled" else ()

    def _split_transported(self, ext) -> dict:
        N = self.grid.n
        return {name: ext[..., i * N:(i + 1) * N] for i, name in enumerate(self._transported_names())}

    def transported(self, z) -> np.ndarray:
        """The station quantities whose x-derivative the equations take: z, and h f (coupled),
        or h u f and h u (conservative transport; h, u frozen in a segregation scene)."""
        names = self._transported_names()
        if not names:
            return z
        u, f, rho, m, h = self.state(z)
        h = h[..., None]
        blocks = {"hu": h * u} if "hu" in names else {}
        for k, fk in zip(self.species, f or ()):
            blocks["h" + k], blocks["hu" + k] = h * fk, h * u * fk
        return np.concatenate([z] + [blocks[n] for n in names], axis=-1)

    def constraint_gradient(self, z) -> np.ndarray:
        """Exact row d(q/Q - 1)/dz over the cell unknowns (the h entry comes from the h column)."""
        g, laws = self.grid, self.laws
        u, f, rho, m, h = self.state(z)
        zero = np.zeros_like(u)
        if self.conservative:
            grads = {"u": h * g.dxi / self.QV, "m": zero, "w": zero, **{k: zero for k in self.species}}
        else:
            grads = {"u": laws.phi * h * rho * g.dxi / self.Q}
            if self.scene == "coupled":
                for k, r in zip(self.species, laws.ratios):
                    grads[k] = laws.phi * h * (r - 1.0) * u * g.dxi / self.Q
                grads["m"] = zero
        return np.stack([grads[n] for n in self.names], axis=-1).reshape(-1)
