"""The difference of two solutions of one case, station by station (compare.py's table).

At the stations x = 0.1 L, 0.25 L, 0.5 L and L (profiles interpolated linearly in x; the
u and f fields of both interpolated in xi to a common fine grid inside both grids): the
max relative difference in h and v_avg and the max absolute difference in y_com,H,
y_com,L, Delta y_com (a mixture of more species: every species' y_com) and in the
fields (a mixture of more species: every species' fraction); beside it the same profile differences maximised
over the whole chute (``*_all_x``). ``chutefem compare`` tabulates it for a FEM and a
marching run; every coupled FEM run reports it against the marching solution at its own
cells across the layer (crosscheck.py).
"""

from __future__ import annotations

import numpy as np

from ..solution import Solution

STATIONS = (0.1, 0.25, 0.5, 1.0)
RELATIVE = ("h", "v_avg")
ABSOLUTE = ("ycom_H", "ycom_L", "dycom")


def _profile_difference(k: str, xs, mine: Solution, other: Solution) -> float:
    d = np.abs(mine.profile(k, xs) - other.profile(k, xs))
    return float(np.max(d / np.abs(other.profile(k, xs)))) if k in RELATIVE else float(np.max(d))


def absolute_keys(sol: Solution) -> tuple[str, ...]:
    """The profiles compared absolutely: the binary's y_com,H, y_com,L, Delta y_com, and every species'
    y_com (ycom_<name>; a name that is already one, as the shortcut's L and H, once)."""
    names = sol.profiles.names or ()
    return tuple(dict.fromkeys(ABSOLUTE + tuple(f"ycom_{n}" for n in names)))


def compared_fields(sol: Solution) -> tuple[str, ...]:
    """The fields compared: u and the binary's f, or every species' fraction (f_<name>)."""
    if "f" in sol.fields or not sol.species_fields():
        return ("u", "f")
    return ("u", *(f"f_{n}" for n in sol.species_fields()))


def differences(fem: Solution, march: Solution, length: float) -> tuple[dict, dict]:
    """(the table at the stations, the profile differences over the whole chute)."""
    stations = np.array(STATIONS) * length
    table, whole = {}, {}
    for k in RELATIVE + absolute_keys(fem):
        if fem.profiles.column(k) is None or march.profiles.column(k) is None:
            continue
        table[k] = _profile_difference(k, stations, fem, march)
        whole[f"{k}_all_x"] = _profile_difference(k, fem.x, fem, march)
    # only where both grids have data: the marching values sit at cell centres,
    # so the end half-cells would be extrapolation, not comparison
    (a0, a1), (b0, b1) = fem.xi_range(), march.xi_range()
    xi = np.linspace(max(a0, b0), min(a1, b1), 401)
    for name in compared_fields(fem):
        if name not in fem.fields or name not in march.fields:
            continue
        for s in STATIONS:
            d = np.abs(fem.field_at(name, s * length, xi) - march.field_at(name, s * length, xi))
            table[f"{name}@{s:g}L"] = float(np.max(d))
    return table, whole
