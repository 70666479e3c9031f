"""Column-structured grids of the mapped domain [0, L] x [0, 1], as node vectors.

Both solvers work on cells aligned in columns: the FEM because h(x) lives on the
columns (fem/columns.py), the marching solver because its stations are columns. Such a
grid is fully described by its node coordinates in x (the columns) and in xi (the rows
across the layer), and that is what this module holds, independent of any solver:

- :class:`MeshSpec`, the built-in grids of a case: nx x nxi cells, graded
  geometrically towards the free surface (``surface_grading``: base-most over
  surface-most cell height) and towards the inlet (``inlet_grading``: outlet-most over
  inlet-most cell length);
- :class:`NodeGrid`, a grid given by its node vectors, e.g. read from a gmsh file
  (:func:`read_msh`); its mesh-sequencing levels take every 2^k-th node.

A gmsh file is accepted only if it is such a grid: quadrilaterals only, every node on
one of the columns and one of the rows, every cell spanning two neighbouring columns and
two neighbouring rows, the domain [0, L] x [0, 1]. :func:`write_msh` writes a grid in that
form, with the physical groups domain, inlet, base, outlet and surface (tags TAGS). Nodes are snapped to their column
and row (the mean of the coordinates that cluster there): gmsh's transfinite meshes
place them to ~1e-8, which no solver needs. numpy, meshio and gmsh only (no dolfinx).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError, clip
from .model.grading import geometric_sizes

TAGS = {"base": 2, "outlet": 3, "surface": 4, "inlet": 1}  # boundary tags: the files' physical groups
CLUSTER_RTOL = 1e-7  # coordinates closer than this (relative to the span) share a column or row


def graded_nodes(n: int, grading: float, growing: bool = False) -> np.ndarray:
    """n + 1 nodes on [0, 1], cells in geometric progression with largest/smallest = ``grading``,
    shrinking along the direction (``growing``: growing instead)."""
    if grading == 1.0:
        return np.linspace(0.0, 1.0, n + 1)
    sizes = geometric_sizes(n, grading)
    sizes = sizes[::-1] if growing else sizes
    nodes = np.concatenate([[0.0], np.cumsum(sizes) / sizes.sum()])
    nodes[-1] = 1.0
    return nodes


@dataclass(frozen=True)
class MeshSpec:
    """The built-in grid of a case (numerics.nx, nxi, surface_grading, inlet_grading)."""

    length: float
    nx: int
    nxi: int
    surface_grading: float = 1.0
    inlet_grading: float = 1.0

    def coarsened(self, k: int) -> MeshSpec:
        """The grid with 2^k times fewer cells per direction (mesh sequencing), same gradings."""
        return MeshSpec(self.length, max(2, -(-self.nx // 2**k)), max(2, -(-self.nxi // 2**k)),
                        self.surface_grading, self.inlet_grading)

    @property
    def label(self) -> str:
        return f"{self.nx}x{self.nxi}"

    def x_nodes(self) -> np.ndarray:
        """Column coordinates: cells growing from the inlet by ``inlet_grading`` overall."""
        return self.length * graded_nodes(self.nx, self.inlet_grading, growing=True)

    def xi_nodes(self) -> np.ndarray:
        """Row coordinates: cells shrinking towards the surface by ``surface_grading`` overall."""
        return graded_nodes(self.nxi, self.surface_grading)


@dataclass(frozen=True)
class NodeGrid:
    """A grid given by its node vectors (increasing, from 0 to L and from 0 to 1)."""

    x: tuple[float, ...]
    xi: tuple[float, ...]
    source: str = "node vectors"

    @property
    def length(self) -> float:
        return self.x[-1]

    @property
    def nx(self) -> int:
        return len(self.x) - 1

    @property
    def nxi(self) -> int:
        return len(self.xi) - 1

    @property
    def label(self) -> str:
        return f"{self.nx}x{self.nxi}"

    def x_nodes(self) -> np.ndarray:
        return np.asarray(self.x)

    def xi_nodes(self) -> np.ndarray:
        return np.asarray(self.xi)

    @property
    def surface_grading(self) -> float:
        """Base-most over surface-most cell height (to 12 digits: a uniform file gives 1)."""
        d = np.diff(self.xi)
        return float(f"{d[0] / d[-1]:.12g}")

    @property
    def inlet_grading(self) -> float:
        """Outlet-most over inlet-most cell length (to 12 digits)."""
        d = np.diff(self.x)
        return float(f"{d[-1] / d[0]:.12g}")

    def coarsened(self, k: int) -> NodeGrid:
        """Every 2^k-th node per direction, the last one kept (at least two cells)."""
        return NodeGrid(tuple(_every(self.x, 2**k)), tuple(_every(self.xi, 2**k)), self.source)


def _every(nodes, step: int) -> np.ndarray:
    n = len(nodes) - 1
    step = min(step, max(n // 2, 1))
    keep = np.unique(np.append(np.arange(0, n + 1, step), n))
    return np.asarray(nodes)[keep]


def case_grid(case) -> MeshSpec | NodeGrid:
    """The grid a case (schema.Case) is solved on: its mesh file (numerics.mesh), else the built-in one."""
    n = case.numerics
    if n.mesh is not None:
        return read_msh(n.mesh)
    return MeshSpec(case.chute.length, n.nx, n.nxi, n.surface_grading, n.inlet_grading)


# -- gmsh files ------------------------------------------------------------------------

def _clusters(values: np.ndarray, span: float) -> tuple[np.ndarray, np.ndarray]:
    """(centres, index of each value's centre): values closer than CLUSTER_RTOL * span merge; a centre
    is the median of its values (exact when they are equal, as in the files write_msh writes)."""
    order = np.argsort(values)
    v = values[order]
    starts = np.concatenate([[0], np.flatnonzero(np.diff(v) > CLUSTER_RTOL * span) + 1])
    label = np.empty(values.size, dtype=int)
    label[order] = np.repeat(np.arange(starts.size), np.diff(np.append(starts, v.size)))
    centres = np.array([np.median(v[a:b]) for a, b in zip(starts, np.append(starts[1:], v.size))])
    return centres, label


def _refuse(path: Path, why: str) -> InputError:
    return InputError(
        f"numerics.mesh = {path}: {why}. The solvers need quadrilateral cells aligned in columns "
        "(every node on one of the columns x_i and one of the rows xi_j of [0, L] x [0, 1], y = xi h(x)); "
        "meshes/README.md shows how to make one in gmsh (a transfinite surface with Recombine)."
    )


def _quads(path: Path) -> tuple[np.ndarray, np.ndarray]:
    from meshio import gmsh

    # meshio.read would print each reader's complaint and call sys.exit(1) when none reads the
    # file; its gmsh reader raises instead, so the refusal below names the file (exit 2)
    try:
        m = gmsh.read(str(path))
    except Exception as exc:
        raise _refuse(path, f"the file cannot be read as a gmsh mesh ({type(exc).__name__}: "
                            f"{clip(str(exc) or 'not in the .msh format')})") from None
    kinds = {c.type for c in m.cells}
    other2d = kinds & {"triangle", "triangle6", "quad8", "quad9", "polygon"}
    if other2d:
        raise _refuse(path, f"it has {', '.join(sorted(other2d))} cells; only 4-node quadrilaterals can form columns")
    quads = [c.data for c in m.cells if c.type == "quad"]
    if not quads:
        raise _refuse(path, f"it has no quadrilateral cells (cell types found: {', '.join(sorted(kinds)) or 'none'})")
    cells = np.concatenate(quads)
    return np.asarray(m.points, float), cells


def grid_from_quads(points: np.ndarray, cells: np.ndarray, path: Path) -> NodeGrid:
    """The NodeGrid a quadrilateral mesh is, or an InputError naming what breaks it."""
    used = np.unique(cells)
    P = points[used]
    if P.shape[1] > 2 and np.abs(P[:, 2:]).max() > 0.0:
        raise _refuse(path, "its nodes are not in the plane z = 0")
    lo, hi = P[:, :2].min(axis=0), P[:, :2].max(axis=0)
    if abs(lo[0]) > CLUSTER_RTOL * hi[0] or abs(lo[1]) > CLUSTER_RTOL or abs(hi[1] - 1.0) > CLUSTER_RTOL:
        raise _refuse(path, f"it spans x in [{lo[0]:g}, {hi[0]:g}], xi in [{lo[1]:g}, {hi[1]:g}]; "
                            "the mapped domain is x in [0, L], xi in [0, 1]")
    xs, col = _clusters(P[:, 0], hi[0] - lo[0])
    xis, row = _clusters(P[:, 1], 1.0)
    full = np.bincount(col, minlength=xs.size)
    if (full != xis.size).any():
        c = int(np.argmin(full))
        node = used[np.flatnonzero(col == c)[0]]
        raise _refuse(path, f"the column at x = {xs[c]:.6g} holds {full[c]} nodes where every column must hold "
                            f"one on each of the {xis.size} rows (e.g. node {node} at "
                            f"({points[node, 0]:.6g}, {points[node, 1]:.6g}) is off the columns of its row)")
    where = np.full(points.shape[0], -1)
    where[used] = np.arange(used.size)
    ci, rj = col[where[cells]], row[where[cells]]  # (cells, 4)
    spans = (ci.max(1) - ci.min(1) == 1) & (rj.max(1) - rj.min(1) == 1)
    corners = np.array([len(set(zip(a, b))) for a, b in zip(ci, rj)]) == 4
    bad = np.flatnonzero(~(spans & corners))
    if bad.size:
        k = int(bad[0])
        raise _refuse(path, f"cell {k} (nodes {', '.join(map(str, cells[k]))}) does not span two neighbouring "
                            "columns and two neighbouring rows")
    if cells.shape[0] != (xs.size - 1) * (xis.size - 1):
        raise _refuse(path, f"it has {cells.shape[0]} cells where {xs.size - 1} columns x {xis.size - 1} rows "
                            "need one each")
    xs[0], xis[0], xis[-1] = 0.0, 0.0, 1.0
    return NodeGrid(tuple(float(v) for v in xs), tuple(float(v) for v in xis), str(path))


def read_msh(path: Path) -> NodeGrid:
    """The column-structured grid stored in a gmsh file (exit 2 with the reason if it is not one)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"numerics.mesh = {path} is a folder; give a gmsh .msh file")
    if not path.is_file():
        raise InputError(f"numerics.mesh = {path}: no such file (a path in a case file is relative to the case "
                         "file; one given with --set is relative to the current folder)")
    st = path.stat()
    return _read_cached(path.resolve(), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=8)
def _read_cached(path: Path, mtime_ns: int, size: int) -> NodeGrid:
    points, cells = _quads(path)
    return grid_from_quads(points, cells, path)


def tensor_cells(nx: int, nxi: int) -> np.ndarray:
    """Quadrilaterals of the (nx + 1) x (nxi + 1) tensor grid (node i*(nxi+1) + j at (x_i, xi_j)),
    vertices in dolfinx's tensor order: (i, j), (i+1, j), (i, j+1), (i+1, j+1)."""
    i, j = (a.ravel() for a in np.meshgrid(np.arange(nx), np.arange(nxi), indexing="ij"))
    k = i * (nxi + 1) + j
    return np.column_stack([k, k + nxi + 1, k + 1, k + nxi + 2]).astype(np.int64)


def write_msh(grid: MeshSpec | NodeGrid, path: Path) -> Path:
    """Write ``grid`` as a gmsh file (quadrilaterals, boundary lines, physical groups domain, inlet,
    base, outlet, surface with the tags TAGS); the nodes exactly as the solver uses them."""
    import gmsh

    x, xi = grid.x_nodes(), grid.xi_nodes()
    nx, nxi = x.size - 1, xi.size - 1
    X, XI = np.meshgrid(x, xi, indexing="ij")
    node = lambda i, j: i * (nxi + 1) + j + 1
    sides = {"base": [(node(i, 0), node(i + 1, 0)) for i in range(nx)],
             "outlet": [(node(nx, j), node(nx, j + 1)) for j in range(nxi)],
             "surface": [(node(i + 1, nxi), node(i, nxi)) for i in range(nx - 1, -1, -1)],
             "inlet": [(node(0, j + 1), node(0, j)) for j in range(nxi - 1, -1, -1)]}
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("chute")
        surf = gmsh.model.addDiscreteEntity(2)
        coords = np.column_stack([X.ravel(), XI.ravel(), np.zeros(X.size)]).ravel()
        gmsh.model.mesh.addNodes(2, surf, np.arange(1, X.size + 1), coords)
        quads = tensor_cells(nx, nxi)[:, [0, 1, 3, 2]] + 1  # gmsh's counter-clockwise order
        gmsh.model.mesh.addElementsByType(surf, 3, [], quads.ravel())
        gmsh.model.addPhysicalGroup(2, [surf], 1, name="domain")
        for name, lines in sides.items():
            curve = gmsh.model.addDiscreteEntity(1)
            gmsh.model.mesh.addElementsByType(curve, 1, [], np.array(lines).ravel())
            gmsh.model.addPhysicalGroup(1, [curve], TAGS[name], name=name)
        gmsh.option.setNumber("Mesh.Binary", 1)  # the nodes bit for bit (ASCII keeps 16 digits)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    return Path(path)
