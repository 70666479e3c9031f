"""The field file of a run, one format for every method: ``fields.vtu``.

A VTK XML unstructured grid of quadrilaterals (zlib-compressed binary, written by
meshio) in physical coordinates: points (x_i, y_ij) with y = xi h(x_i), one row of
points per station across the layer, the base (y = 0) and the free surface (y = h)
included, and the fields as point data under the same short names for every method
(FIELDS; their units are in summary.json's ``field_units`` and docs/usage.md). A mixture
of more than two species has, in place of f and v_seg, f_<name> and v_seg_<name> of every
species (SPECIES_FIELDS; a binary keeps f and v_seg of its heavy species).
ParaView, VTK's vtkXMLUnstructuredGridReader, pyvista and meshio read it as it is
(tests/test_field_file.py opens it with each); meshio reads no structured grid (.vts),
hence unstructured quadrilaterals.

I and the segregation velocity are inversely proportional to a power of P, which is
zero at the free surface: they are undefined there and written as NaN (ParaView leaves
NaN out of colour ranges); every other field has its surface value. A method hands over
structured arrays (``write_fields``); how it gets its base and surface rows is its own
(fem/fields.py: its nodes; marching/fields.py: its boundary conditions and closures;
marching/baseline.py: its nodes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FIELD_FILE = "fields.vtu"
# name -> (meaning, unit in the scales of docs/model.md); the order is the file's
FIELDS = {
    "u": ("downslope velocity", "sqrt(g d)"),
    "v": ("vertical velocity v_y (conservative transport only)", "sqrt(g d)"),
    "f": ("heavy volume fraction (binary scenes; a mixture of more species: f_<name> of each)", "1"),
    "P": ("pressure", "rho_L g d"),
    "gamma_dot": ("shear rate du/dy", "sqrt(g/d)"),
    "I": ("inertial number (NaN at the free surface, where P = 0)", "1"),
    "eta": ("viscosity mu(I) P / gamma_dot", "rho_L d sqrt(g d)"),
    "v_seg": ("segregation velocity of the heavy grains (binary scenes; a mixture of more species: v_seg_<name> "
              "of each; NaN at the free surface)", "sqrt(g d)"),
    "xi": ("mapped height y/h", "1"),
}
SINGULAR_AT_SURFACE = ("I", "v_seg")
SPECIES_FIELDS = ("f", "v_seg")  # one per species in a mixture of more than two: f_<name>, v_seg_<name>


def base_name(name: str) -> str:
    """The FIELDS entry of a field name: a species' f_<name> and v_seg_<name> are f and v_seg."""
    for base in SPECIES_FIELDS:
        if name.startswith(base + "_") and name not in FIELDS:
            return base
    return name


def field_names(scene: str, transport: str, species: tuple[str, ...] = ()) -> tuple[str, ...]:
    """The fields a run's file holds: f and v_seg in binary scenes (f_<name>, v_seg_<name> of each of
    ``species``, the names of a mixture of more than two), v under conservative transport where the
    flow is solved (a segregation scene's prescribed flow has none)."""
    skip = set()
    if scene == "flow":
        skip |= set(SPECIES_FIELDS)
    if transport != "conservative" or scene == "segregation":
        skip.add("v")
    out = []
    for n in FIELDS:
        if n not in skip:
            out += [f"{n}_{s}" for s in species] if n in SPECIES_FIELDS and len(species) > 2 else [n]
    return tuple(out)


def field_units(scene: str, transport: str, species: tuple[str, ...] = ()) -> dict[str, str]:
    """summary.json's ``field_units``: the unit of each field of the file (FIELDS)."""
    return {n: FIELDS[base_name(n)][1] for n in field_names(scene, transport, species)}


def quads(nx: int, ny: int) -> np.ndarray:
    """The (nx - 1)(ny - 1) quadrilaterals of an nx x ny grid of points numbered i * ny + j,
    counter-clockwise in (x, y)."""
    i, j = (a.ravel() for a in np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij"))
    k = i * ny + j
    return np.column_stack([k, k + ny, k + ny + 1, k + 1]).astype(np.int64)


def write_fields(path: Path, x: np.ndarray, xi: np.ndarray, h: np.ndarray, fields: dict[str, np.ndarray]) -> str:
    """Write ``fields`` (name -> (len(x), len(xi)) values at the stations ``x`` and the mapped heights
    ``xi``, 0 and 1 included; names from FIELDS, a species' by its base_name) at the points
    (x, xi h(x)), in the order of FIELDS; returns the file name."""
    import meshio

    x, xi, h = (np.asarray(a, float) for a in (x, xi, h))
    if xi[0] != 0.0 or xi[-1] != 1.0:
        raise ValueError("the field file needs the base (xi = 0) and surface (xi = 1) rows")
    unknown = {n for n in fields if base_name(n) not in FIELDS}
    if unknown:
        raise ValueError(f"fields {sorted(unknown)} have no entry in fieldfile.FIELDS")
    X = np.repeat(x[:, None], xi.size, axis=1)
    Y = h[:, None] * xi[None, :]
    points = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    data = {"xi": np.broadcast_to(xi, X.shape)}
    for name, values in fields.items():
        values = np.array(values, float).reshape(X.shape)
        if base_name(name) in SINGULAR_AT_SURFACE:
            values[:, -1] = np.nan
        data[name] = values
    order = list(FIELDS)
    ordered = {n: np.ascontiguousarray(data[n]).ravel() for n in sorted(data, key=lambda n: order.index(base_name(n)))}
    mesh = meshio.Mesh(points, [("quad", quads(x.size, xi.size))], point_data=ordered)
    mesh.write(str(path), file_format="vtu", binary=True, compression="zlib")
    return Path(path).name
