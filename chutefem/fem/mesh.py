"""The fixed mapped domain [0, L] x [0, 1] in (x, xi = y/h(x)), meshed by gmsh.

Structured transfinite quadrilaterals, cells aligned in columns, so that a
function of x alone is exact on the mesh (h(x) lives on the columns). The xi
direction may be graded geometrically towards the free surface, where the
segregation coefficient S ~ 1/P is singular and f develops its power-law
boundary layer: ``surface_grading`` is the ratio of the base-most to the
surface-most cell height. The x direction may be graded geometrically towards
the inlet, where the inlet profiles adjust in a layer much shorter than a
uniform cell (the marching solver resolves it with steps of ~1e-4 d):
``inlet_grading`` is the ratio of the outlet-most to the inlet-most cell length.

dolfinx 0.11: ``dolfinx.io.gmsh.model_to_mesh(model, comm, rank, gdim=2)``
returns a MeshData tuple; gdim must be 2 (the default 3 gives 3-component
coordinates).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import dolfinx_solver  # noqa: F401  (before dolfinx)
import gmsh
import numpy as np
from dolfinx.io import gmsh as gmshio
from mpi4py import MPI

from ..model.grading import geometric_sizes, progression_ratio

TAGS = {"base": 2, "outlet": 3, "surface": 4, "inlet": 1}


@dataclass(frozen=True)
class MeshSpec:
    length: float
    nx: int
    nxi: int
    surface_grading: float = 1.0
    inlet_grading: float = 1.0

    def coarsened(self, k: int) -> MeshSpec:
        """The mesh with 2^k times fewer cells per direction (mesh sequencing), same gradings."""
        return MeshSpec(self.length, max(2, -(-self.nx // 2**k)), max(2, -(-self.nxi // 2**k)),
                        self.surface_grading, self.inlet_grading)

    @property
    def label(self) -> str:
        return f"{self.nx}x{self.nxi}"


def _build_model(spec: MeshSpec, name: str = "chute"):
    gmsh.model.add(name)
    geo = gmsh.model.geo
    p0 = geo.addPoint(0.0, 0.0, 0.0)
    p1 = geo.addPoint(spec.length, 0.0, 0.0)
    p2 = geo.addPoint(spec.length, 1.0, 0.0)
    p3 = geo.addPoint(0.0, 1.0, 0.0)
    base, outlet, surface, inlet = geo.addLine(p0, p1), geo.addLine(p1, p2), geo.addLine(p2, p3), geo.addLine(p3, p0)
    surf = geo.addPlaneSurface([geo.addCurveLoop([base, outlet, surface, inlet])])
    geo.synchronize()
    m = gmsh.model.mesh
    if spec.inlet_grading == 1.0:
        m.setTransfiniteCurve(base, spec.nx + 1)
        m.setTransfiniteCurve(surface, spec.nx + 1)
    else:
        # cells grow by p per cell from the inlet, p^(nx-1) = inlet_grading; the base runs
        # downstream, the surface curve upstream: opposite ratios (columns stay aligned)
        p = progression_ratio(spec.nx, spec.inlet_grading, shrinking=False)
        m.setTransfiniteCurve(base, spec.nx + 1, "Progression", p)
        m.setTransfiniteCurve(surface, spec.nx + 1, "Progression", 1.0 / p)
    g = spec.surface_grading
    if g == 1.0:
        m.setTransfiniteCurve(outlet, spec.nxi + 1)
        m.setTransfiniteCurve(inlet, spec.nxi + 1)
    else:
        # geometric progression with ratio q per cell, q^(nxi-1) = 1/g; the outlet
        # curve runs up (xi increasing), the inlet curve down: opposite ratios
        q = progression_ratio(spec.nxi, g)
        m.setTransfiniteCurve(outlet, spec.nxi + 1, "Progression", q)
        m.setTransfiniteCurve(inlet, spec.nxi + 1, "Progression", 1.0 / q)
    m.setTransfiniteSurface(surf, cornerTags=[p0, p1, p2, p3])
    m.setRecombine(2, surf)
    gmsh.model.addPhysicalGroup(2, [surf], 1, name="domain")
    for key, line in (("base", base), ("outlet", outlet), ("surface", surface), ("inlet", inlet)):
        gmsh.model.addPhysicalGroup(1, [line], TAGS[key], name=key)
    m.generate(2)


def create_mesh(spec: MeshSpec, comm=MPI.COMM_WORLD):
    """(mesh, facet_tags) on ``comm``; coordinates are (x, xi)."""
    init_here = not gmsh.isInitialized()
    if init_here:
        gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        if comm.rank == 0:
            _build_model(spec)
        data = gmshio.model_to_mesh(gmsh.model if comm.rank == 0 else None, comm, 0, gdim=2)
        if comm.rank == 0:
            gmsh.model.remove()
    finally:
        if init_here:
            gmsh.finalize()
    msh = data.mesh
    msh.topology.create_connectivity(1, 2)
    return msh, data.facet_tags


def write_mesh(spec: MeshSpec, path: Path) -> Path:
    """Write the gmsh mesh (.msh) to ``path`` and a VTU copy beside it (meshio, for viewing)."""
    import meshio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        _build_model(spec)
        gmsh.write(str(path.with_suffix(".msh")))
    finally:
        gmsh.finalize()
    m = meshio.read(path.with_suffix(".msh"))
    quads = [c for c in m.cells if c.type == "quad"]
    meshio.write(path.with_suffix(".vtu"), meshio.Mesh(m.points, quads))
    return path.with_suffix(".msh")


def read_mesh(path: Path, comm=MPI.COMM_WORLD):
    """Read a mesh written by :func:`write_mesh` back into dolfinx."""
    data = gmshio.read_from_msh(str(Path(path).with_suffix(".msh")), comm, 0, gdim=2)
    msh = data.mesh
    msh.topology.create_connectivity(1, 2)
    return msh, data.facet_tags


def xi_nodes(spec: MeshSpec) -> np.ndarray:
    """Node coordinates in xi of the mesh (for tests and diagnostics)."""
    if spec.surface_grading == 1.0:
        return np.linspace(0.0, 1.0, spec.nxi + 1)
    sizes = geometric_sizes(spec.nxi, spec.surface_grading)
    return np.concatenate([[0.0], np.cumsum(sizes) / sizes.sum()])
