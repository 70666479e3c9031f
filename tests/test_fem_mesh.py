"""The mapped-domain mesh: columns aligned, grading as asked, write and read back."""

import dolfinx_solver  # noqa: F401
import numpy as np
import pytest

from chutefem.fem.mesh import MeshSpec, create_mesh, read_mesh, write_mesh, xi_nodes


@pytest.mark.parametrize("grading", [1.0, 4.0])
def test_columns_aligned_and_graded(grading):
    spec = MeshSpec(100.0, 10, 8, grading)
    msh, tags = create_mesh(spec)
    X = msh.geometry.x[:, :2]
    xs = np.unique(np.round(X[:, 0], 6))
    assert xs.size == spec.nx + 1  # every node sits on one of nx+1 columns
    assert np.allclose(xs, np.linspace(0, 100, 11), atol=1e-9)
    xis = np.sort(X[np.abs(X[:, 0] - 50.0) < 1e-6, 1])  # one column (rows agree to ~1e-8)
    assert np.allclose(xis, xi_nodes(spec), atol=1e-7)
    sizes = np.diff(xis)
    assert sizes[0] / sizes[-1] == pytest.approx(grading, rel=1e-6)
    for name, tag in (("inlet", 1), ("base", 2), ("outlet", 3), ("surface", 4)):
        assert tags.find(tag).size > 0, name


def test_write_and_read_back(tmp_path):
    spec = MeshSpec(50.0, 6, 4)
    path = write_mesh(spec, tmp_path / "chute_6x4")
    assert path.exists() and path.with_suffix(".vtu").exists()
    msh, tags = read_mesh(path)
    assert msh.topology.index_map(2).size_global == 24
    assert np.isclose(msh.geometry.x[:, 0].max(), 50.0)


def test_inlet_grading_keeps_columns_aligned():
    """numerics.inlet_grading: cells grow geometrically from the inlet, the base and the surface
    rows share their x nodes (h(x) lives on the columns)."""
    spec = MeshSpec(100.0, 12, 4, 2.0, inlet_grading=20.0)
    msh, _ = create_mesh(spec)
    X = msh.geometry.x[:, :2]
    base = np.sort(X[np.abs(X[:, 1]) < 1e-9, 0])
    top = np.sort(X[np.abs(X[:, 1] - 1.0) < 1e-9, 0])
    assert np.allclose(base, top, atol=1e-8)
    assert np.unique(np.round(X[:, 0], 6)).size == spec.nx + 1
    dx = np.diff(base)
    assert dx[-1] / dx[0] == pytest.approx(20.0, rel=1e-6)
    assert np.allclose(dx[1:] / dx[:-1], dx[1] / dx[0], rtol=1e-6)  # geometric
    assert spec.coarsened(1).inlet_grading == 20.0
