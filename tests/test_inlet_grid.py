"""Cells across the layer that carry the inlet profile's mass flux (fem/inlet_grid.py)."""

from pathlib import Path

import dolfinx_solver  # noqa: F401
import numpy as np
import pytest
from conftest import CASES
from mpi4py import MPI

from chutefem.case_model import build_model
from chutefem.fem import inlet_grid
from chutefem.fem.discretisation import Discretisation
from chutefem.fem.mesh import MeshSpec, case_grid, create_mesh
from chutefem.fem.problem import ChuteProblem
from chutefem.fem.strategy import target_grid as grid_of
from chutefem.fem.strategy import target_is_adapted
from chutefem.loading import load_case

# the stiff matrix's near-plug inlet (benchmarks/stiff_matrix.py plug_table): u = 5 above a 1 d
# linearly sheared base layer, h0 = 25
PLUG = "y,u\n0,0\n0.25,1.25\n0.5,2.5\n0.75,3.75\n1,5\n2,5\n25,5\n"
PAPER = ["numerics.nxi=50", "numerics.surface_grading=10", "numerics.inlet_grading=10"]


def target_grid(case):
    """The finest grid of ``case`` (its xi nodes adapted to the inlet where they miss its flux)."""
    return grid_of(case, build_model(case), Discretisation.of_case(case))


def plug_case(tmp_path: Path, *sets):
    table = tmp_path / "plug_u5_h25.csv"
    table.write_text(PLUG)
    return load_case(CASES / "default.yaml", ["inlet.velocity.profile=table", f"inlet.velocity.file={table}",
                                              "inlet.velocity.mean=null", *sets])


def discrete_inlet_error(case, spec) -> float:
    """The FEM's own discrete inlet column (its Dirichlet data on the mesh) against the profile."""
    pb = ChuteProblem.of_case(case, spec, MPI.COMM_SELF)
    err = pb.flux(pb.r) / pb.model.Q - 1.0
    pb.release()
    return err


def test_near_plug_inlet_column_carries_the_profile_mass_flux_to_1e4(tmp_path):
    """At the paper's resolution (50 cells graded 10 to the surface) the graded column misses
    the near-plug profile's mass flux by 0.57 %; the adapted one carries it to 1e-4."""
    case = plug_case(tmp_path, *PAPER, "numerics.nx=10")
    spec = target_grid(case)
    assert target_is_adapted(spec) and spec.nxi == 50
    assert abs(discrete_inlet_error(case, spec)) <= inlet_grid.INLET_FLUX_TARGET
    graded = case_grid(case)  # the cells numerics asks for
    assert discrete_inlet_error(case, graded) < -5e-3  # what it replaces: a different inlet


def test_adapted_cells_keep_the_surface_grading(tmp_path):
    """The surface boundary layer of f keeps most of its resolution: the top cell at most 1.3 x the
    graded one (measured 0.163 d against 0.127 d), neighbouring cells within a factor 1.6."""
    case = plug_case(tmp_path, *PAPER)
    nodes = target_grid(case).xi_nodes()
    graded = MeshSpec(1000.0, 250, 50, 10.0, 10.0).xi_nodes()
    d = np.diff(nodes)
    assert d[-1] <= 1.3 * np.diff(graded)[-1]
    assert np.all(np.maximum(d[1:] / d[:-1], d[:-1] / d[1:]) <= 1.6)
    assert nodes[0] == 0.0 and nodes[-1] == 1.0 and np.all(d > 0)


@pytest.mark.parametrize("sets", [[], ["numerics.nxi=50", "numerics.surface_grading=10"]])
def test_linear_inlet_keeps_the_graded_cells(sets):
    """A linear u and uniform f are interpolated exactly: the mesh is the one numerics asks for."""
    case = load_case(CASES / "default.yaml", sets)
    spec = target_grid(case)
    assert not target_is_adapted(spec)
    model = build_model(case)
    err = inlet_grid.flux_error(model.inlet, model.laws.phi, model.laws.ratios, Discretisation.of_case(case),
                                spec.xi_nodes())
    assert abs(err) < 1e-14


def test_resolve_inlet_false_keeps_the_graded_cells(tmp_path):
    case = plug_case(tmp_path, *PAPER, "numerics.resolve_inlet=false")
    assert not target_is_adapted(target_grid(case))


def test_mesh_rows_sit_at_the_adapted_nodes_and_coarsen_to_every_other(tmp_path):
    """The adapted grid is the case's columns with another xi node vector: the mesh's rows are
    those nodes exactly, and mesh sequencing takes every other one."""
    case = plug_case(tmp_path, *PAPER, "numerics.nx=6")
    spec = target_grid(case)
    assert np.array_equal(spec.x_nodes(), MeshSpec(1000.0, 6, 50, 10.0, 10.0).x_nodes())
    msh, _ = create_mesh(spec, MPI.COMM_SELF)
    X = msh.geometry.x[:, :2]
    rows = np.sort(X[np.abs(X[:, 0] - X[:, 0].max()) < 1e-9, 1])
    assert np.allclose(rows, spec.xi_nodes(), atol=1e-12)
    coarse = spec.coarsened(1)
    assert coarse.nxi == 25 and np.array_equal(coarse.xi_nodes(), spec.xi_nodes()[::2])
