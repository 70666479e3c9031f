"""States of a problem as reduced vectors and as structured grids, and the starts built from them.

A *snapshot* is a state gathered as structured nodal grids: {"x", "xi", "comps": one (nx, nxi)
array per non-h component, "h"}; it can be interpolated onto any mesh of the same scene
(``guess_from``), which is how the strategy carries a state from one mesh to another, from a
neighbouring case of a sweep, or from the marching solver (``start_snapshot``).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from ..model.closures import from_top
from ..model.physics import expit, logit, mixture_density
from ..solution import Solution
from .columns import cluster_centres, nearest
from .discretisation import F_CLIP, Discretisation, species_values
from .problem import ChuteProblem


def naive_guess(pb: ChuteProblem):
    """A new reduced vector: u and f the inlet profiles extended along x (m consistent with f), h = h0."""
    red, comps, inlet, kin = pb.red, pb.components, pb.model.inlet, pb.model.kinematics
    xr = red.create_reduced_vector()
    a = xr.getArray()
    X = red.coords_own
    nonh = a[: red.nnon].reshape(-1, red.bs - red.nh)
    h0 = inlet.h0
    if "u" in comps:
        nonh[:, 0] = inlet.u(np.clip(X[:, 1], 0.0, 1.0) * h0)
    profiles, hh = (kin.f_inlet, kin.h) if kin else (inlet.fractions, h0)
    for sp, f_of in zip(pb.disc.species, profiles or ()):
        nonh[:, comps.index(sp)] = pb.disc.species_values(f_of(X[:, 1] * hh))
    if "m" in comps:
        y, wq = inlet.column_quadrature()
        fbar = [float(np.dot(wq, f(y))) / h0 for f in inlet.fractions]
        nonh[:, comps.index("m")] = mixture_density(fbar, pb.coefficients.ratios) * (1.0 - X[:, 1])
    if pb.disc.has_h:
        a[red.nnon:] = h0
    del a
    return xr


def snapshot(pb: ChuteProblem, x) -> dict:
    """The reduced state ``x`` gathered as structured nodal grids (collective: every rank gets it)."""
    red = pb.red
    out = {"x": red.xcol, "comps": []}
    if pb.disc.has_h:
        out["h"] = red.gather_columns(x)
    for c in range(red.bs - red.nh):
        d = red.gather_component(x, c)
        ix = nearest(d[:, 0], red.xcol)
        xi = cluster_centres(d[:, 1])[0]
        grid = np.full((red.xcol.size, xi.size), np.nan)
        grid[ix, nearest(d[:, 1], xi)] = d[:, 2]
        if np.isnan(grid).any():  # pragma: no cover - the mesh is structured by construction
            raise RuntimeError("solution snapshot is not a structured grid")
        out["comps"].append(grid)
        out["xi"] = xi
    return out


def guess_from(pb: ChuteProblem, snap: dict):
    """A new reduced vector: a snapshot of the same scene (any mesh) interpolated onto ``pb``'s nodes."""
    red = pb.red
    xr = red.create_reduced_vector()
    a = xr.getArray()
    X = red.coords_own.copy()
    X[:, 0] = np.clip(X[:, 0], snap["x"][0], snap["x"][-1])
    nonh = a[: red.nnon].reshape(-1, red.bs - red.nh)
    for c, grid in enumerate(snap["comps"]):
        interp = RegularGridInterpolator((snap["x"], snap["xi"]), grid, bounds_error=False, fill_value=None)
        nonh[:, c] = interp(X)
    if pb.disc.has_h:
        a[red.nnon:] = np.interp(red.xcol[red.cstart:red.cend], snap["x"], snap["h"])
    del a
    return xr


def species_columns(pb: ChuteProblem, x) -> list[np.ndarray]:
    """Views of the nodal species unknowns of the reduced vector ``x``, one per solved species."""
    red = pb.red
    block = x.getArray()[: red.nnon].reshape(-1, red.bs - red.nh)
    return [block[:, pb.components.index(sp)] for sp in pb.disc.species]


def clip_fraction(pb: ChuteProblem, x) -> None:
    """With f itself the unknown, keep every species' nodal values in [0, 1] and their sum at most 1 (a
    sum of states may leave them by round-off): each clipped, then all scaled down where they sum
    above 1 (so the reference, the remainder, is not negative)."""
    if pb.disc.species_unknown != "f":
        return
    cols = species_columns(pb, x)
    for col in cols:
        col[:] = np.clip(col, 0.0, 1.0)
    if len(cols) > 1:
        total = sum(cols[1:], cols[0].copy())
        over = np.where(total > 1.0, total, 1.0)
        for col in cols:
            col[:] = col / over


def warm_state(pb: ChuteProblem, x) -> dict:
    """The converged state ``x`` as a start for a neighbouring case (``neighbour_guess``): its snapshot
    and the snapshot of its naive guess (the inlet data extended along x)."""
    naive = naive_guess(pb)
    state = {**snapshot(pb, x), "naive": snapshot(pb, naive)}
    naive.destroy()
    return state


def neighbour_guess(pb: ChuteProblem, warm: dict):
    """The neighbour's solution plus what changed in the data: + naive guess here - naive guess there
    (the naive guess is the inlet data extended along x, so the difference carries a change of the
    inlet concentration, velocity or height, and of r in the overburden, to every column). With f
    itself the unknown the shift is taken in logit f, so that f stays in (0, 1)."""
    xr = guess_from(pb, warm)
    if warm.get("naive") is None:
        return xr
    there, here = guess_from(pb, warm["naive"]), naive_guess(pb)
    if pb.disc.species_unknown == "f":
        for cols in zip(*(species_columns(pb, v) for v in (xr, here, there))):
            f, f_here, f_there = (np.clip(v, F_CLIP, 1.0 - F_CLIP) for v in cols)
            shifted = expit(logit(f) + logit(f_here) - logit(f_there))
            cols[0][:] = shifted - f_here + f_there  # so that the generic shift below lands on it
    xr.axpy(1.0, here)
    xr.axpy(-1.0, there)
    here.destroy()
    there.destroy()
    return xr


def start_snapshot(sol: Solution, disc: Discretisation, rho_of, slip: float) -> dict:
    """A Solution on cell-centre grids (the marching's) as a snapshot of the FEM unknowns of ``disc``
    (u, the species unknowns, m the overburden), closed at xi = 0 and 1 without extrapolating into
    P < 0: u = ``slip`` at the base, m = 0 at the surface and the column's whole integral of rho
    (``rho_of(fractions)``, the solved species') at the base, u linearly extrapolated to the surface
    and the species linearly in logit f to both ends (``extrapolated``).

    Why: a constant extension at the base left the m rows of the start a residual of rho dxi/2 per
    base cell, the largest of the start; and the depleted surface layer of f is exponential, so the
    node at xi = 1 is far below the top cell's centre value: closed in logit f, Newton contracts as
    fast from the start as from the FEM's own neighbouring state."""
    xi, comps, kinds = sol.xi, [], []
    if "u" in sol.fields and disc.scene != "segregation":
        comps.append(sol.fields["u"])
        kinds.append("u")
    fractions = [sol.fields[k] for k in sol.solved_fields()]
    if fractions:
        for f in fractions:
            comps.append(species_values(f, disc.species_unknown))
            kinds.append(disc.species_unknown)
        if disc.scene == "coupled":
            rho = rho_of(fractions)
            # overburden int_xi^1 rho: cell-centre values, midpoint sums from the top
            dxi = np.diff(np.concatenate([[0.0], 0.5 * (xi[1:] + xi[:-1]), [1.0]]))
            column = from_top(rho * dxi)
            comps.append(column - 0.5 * rho * dxi)
            kinds.append("m")
            m_base = column[:, 0]
    closed = []
    for kind, c in zip(kinds, comps):
        if kind == "m":
            lo, hi = m_base, np.zeros(c.shape[0])
        elif kind == "u":
            lo, hi = np.full(c.shape[0], slip), extrapolated(xi, c, -1, "u")
        else:
            lo, hi = extrapolated(xi, c, 0, kind), extrapolated(xi, c, -1, kind)
        closed.append(np.column_stack([lo, c, hi]))
    return {"x": sol.x, "xi": np.concatenate([[0.0], xi, [1.0]]), "comps": closed, "h": sol.h}


def extrapolated(xi: np.ndarray, c: np.ndarray, end: int, kind: str) -> np.ndarray:
    """The cell-centre values ``c`` (columns x cells, centres ``xi``) extrapolated linearly from the
    two cells at ``end`` (0: the base, -1: the surface) to that boundary; f in logit f (it stays in
    (0, 1)), g and u as they are. One cell per column: the value itself."""
    if xi.size < 2:
        return c[:, end].copy()
    a, b = (0, 1) if end == 0 else (-1, -2)
    t = ((0.0 if end == 0 else 1.0) - xi[a]) / (xi[a] - xi[b])
    if kind == "f":
        g = species_values(c[:, [a, b]], "g")
        return expit(g[:, 0] + t * (g[:, 0] - g[:, 1]))
    return c[:, a] + t * (c[:, a] - c[:, b])
