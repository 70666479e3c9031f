"""Grids and meshes: columns aligned, grading as asked, gmsh files written, read back and checked.

A mesh file is a column-structured grid or it is refused (exit 2, naming what breaks it); a run
on the file chutefem mesh wrote equals the run on the built-in mesh to round-off.
"""

import json

import dolfinx_solver  # noqa: F401
import gmsh
import numpy as np
import pytest
from conftest import CASES, ROOT, run_cli

from chutefem.errors import InputError
from chutefem.fem.mesh import create_mesh
from chutefem.grids import MeshSpec, NodeGrid, grid_from_quads, read_msh, tensor_cells, write_msh
from chutefem.loading import load_case


@pytest.mark.parametrize("grading", [1.0, 4.0])
def test_columns_aligned_and_graded(grading):
    spec = MeshSpec(100.0, 10, 8, grading)
    msh, tags = create_mesh(spec)
    X = msh.geometry.x[:, :2]
    xs = np.unique(X[:, 0])
    assert xs.size == spec.nx + 1  # every node sits exactly on one of nx+1 columns
    assert np.allclose(xs, np.linspace(0, 100, 11), rtol=0, atol=1e-12)
    xis = np.sort(X[X[:, 0] == 50.0, 1])
    assert np.array_equal(xis, spec.xi_nodes())
    sizes = np.diff(xis)
    assert sizes[0] / sizes[-1] == pytest.approx(grading, rel=1e-12)
    for name, tag in (("inlet", 1), ("base", 2), ("outlet", 3), ("surface", 4)):
        assert tags.find(tag).size == (spec.nxi if name in ("inlet", "outlet") else spec.nx), name


def test_inlet_grading_keeps_columns_aligned():
    """numerics.inlet_grading: cells grow geometrically from the inlet, the base and the surface
    rows share their x nodes (h(x) lives on the columns)."""
    spec = MeshSpec(100.0, 12, 4, 2.0, inlet_grading=20.0)
    msh, _ = create_mesh(spec)
    X = msh.geometry.x[:, :2]
    base, top = np.sort(X[X[:, 1] == 0.0, 0]), np.sort(X[X[:, 1] == 1.0, 0])
    assert np.array_equal(base, top) and np.unique(X[:, 0]).size == spec.nx + 1
    dx = np.diff(base)
    assert dx[-1] / dx[0] == pytest.approx(20.0, rel=1e-12)
    assert np.allclose(dx[1:] / dx[:-1], dx[1] / dx[0], rtol=1e-12)  # geometric
    assert spec.coarsened(1).inlet_grading == 20.0


def test_write_and_read_back_is_the_same_grid(tmp_path):
    spec = MeshSpec(50.0, 6, 4, 3.0, 5.0)
    grid = read_msh(write_msh(spec, tmp_path / "chute.msh"))
    assert grid.label == "6x4" and grid.length == 50.0
    assert np.allclose(grid.x_nodes(), spec.x_nodes(), rtol=0, atol=0)
    assert np.allclose(grid.xi_nodes(), spec.xi_nodes(), rtol=0, atol=0)
    assert grid.surface_grading == pytest.approx(3.0, rel=1e-12) and grid.inlet_grading == pytest.approx(5.0)


def test_node_grid_sequencing_keeps_the_ends():
    g = NodeGrid(tuple(np.linspace(0, 10, 8)), tuple(np.linspace(0, 1, 6)))  # 7 x 5 cells
    c = g.coarsened(1)
    assert c.x[0] == 0 and c.x[-1] == 10 and c.xi[-1] == 1 and c.label == "4x3"
    assert set(c.x) <= set(g.x) and set(c.xi) <= set(g.xi)
    assert g.coarsened(5).nx >= 2 and g.coarsened(5).nxi >= 2


def _tensor(nx=4, nxi=3, L=10.0):
    x, xi = np.linspace(0, L, nx + 1), np.linspace(0, 1, nxi + 1)
    X, XI = np.meshgrid(x, xi, indexing="ij")
    return np.column_stack([X.ravel(), XI.ravel(), 0 * X.ravel()]), tensor_cells(nx, nxi)


def test_a_grid_that_breaks_the_columns_is_refused_with_the_reason():
    points, cells = _tensor()
    assert grid_from_quads(points, cells, "ok.msh").label == "4x3"
    moved = points.copy()
    moved[6, 0] += 0.3  # node 6 (column 1, row 2) off its column
    with pytest.raises(InputError, match=r"column at x = .* holds 1 nodes .*node 6"):
        grid_from_quads(moved, cells, "moved.msh")
    skew = cells.copy()
    skew[0] = [0, 1, 5, 9]  # a cell that spans two columns upwards
    with pytest.raises(InputError, match="cell 0 .* does not span two neighbouring columns"):
        grid_from_quads(points, skew, "skew.msh")
    with pytest.raises(InputError, match=r"xi in \[0, 2\]"):
        grid_from_quads(points * [1, 2, 1], cells, "tall.msh")


def _unstructured(path):
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.occ.addRectangle(0, 0, 0, 200, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    return path


@pytest.mark.parametrize("kind", ["triangles", "length", "nx", "missing"])
def test_cli_refuses_a_bad_mesh_before_any_solve(tmp_path, kind):
    num = load_case(CASES / "flow.yaml").numerics  # the case names nx, nxi: a good mesh repeats them
    good = write_msh(MeshSpec(200.0, num.nx, num.nxi), tmp_path / "good.msh")
    sets = {"triangles": [f"numerics.mesh={_unstructured(tmp_path / 'tri.msh')}"],
            "length": [f"numerics.mesh={good}", "chute.length=300"],
            "nx": [f"numerics.mesh={good}", "numerics.nx=20"],
            "missing": [f"numerics.mesh={tmp_path / 'none.msh'}"]}[kind]
    expect = {"triangles": "triangle cells", "length": "spans x in [0, 200] but chute.length = 300",
              "nx": "numerics.nx = 20 but the mesh file", "missing": "no such file"}[kind]
    args = [a for s in sets for a in ("--set", s)]
    for cmd in (["validate", CASES / "flow.yaml"], ["run", CASES / "flow.yaml", "--out", tmp_path / "o"]):
        res = run_cli(*cmd, "--set", "chute.length=200", *args)
        msg = " ".join(res.stderr.split())
        assert res.returncode == 2 and expect in msg and "Traceback" not in msg, msg
    assert not (tmp_path / "o").exists()


def test_a_run_on_the_written_mesh_equals_the_built_in_run(tmp_path):
    """The issue's check, at CI size: chutefem mesh writes the case's mesh, numerics.mesh reads it;
    both methods give the built-in runs' outlet values to round-off (graded in x and xi)."""
    small = ["--set", "chute.length=300", "--set", "numerics.nx=60", "--set", "numerics.nxi=12",
             "--set", "numerics.surface_grading=5", "--set", "numerics.inlet_grading=5"]
    case = CASES / "default.yaml"
    msh = tmp_path / "m.msh"
    res = run_cli("mesh", case, *small, "--out", msh)
    assert res.returncode == 0 and msh.is_file(), res.stderr
    assert run_cli("mesh", case, *small, "--out", msh).returncode == 2  # never overwritten silently
    for method in ("fem", "marching"):
        a, b = tmp_path / f"{method}-built-in", tmp_path / f"{method}-file"
        assert run_cli("run", case, *small, "--method", method, "--out", a).returncode == 0
        res = run_cli("run", case, *small, "--set", f"numerics.mesh={msh}", "--method", method, "--out", b)
        assert res.returncode == 0, res.stderr
        sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
        for key in ("h_outlet", "v_avg_outlet", "dycom_outlet"):
            assert sb[key] == pytest.approx(sa[key], rel=1e-12, abs=0), (method, key)
        assert sb["case"]["numerics"]["mesh"] == str(msh) and sb["mesh"]["nxi"] == 12


def test_the_gmsh_examples_make_column_structured_meshes(tmp_path):
    """meshes/graded_chute.geo (gmsh) and meshes/refined_band.py (node vectors) give grids the
    solvers accept, with the gradings they state."""
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(ROOT / "meshes" / "graded_chute.geo"))
        gmsh.model.mesh.generate(2)
        gmsh.write(str(tmp_path / "g.msh"))
    finally:
        gmsh.finalize()
    g = read_msh(tmp_path / "g.msh")
    assert g.label == "250x50" and g.length == 1000.0
    assert g.surface_grading == pytest.approx(10.0, rel=1e-6) and g.inlet_grading == pytest.approx(10.0, rel=1e-6)
    import subprocess
    import sys

    res = subprocess.run([sys.executable, ROOT / "meshes" / "refined_band.py", tmp_path / "r.msh"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    r = read_msh(tmp_path / "r.msh")
    dx = np.diff(r.x_nodes())
    assert r.label == "250x50" and dx[: 10].min() / dx[(r.x_nodes()[1:] > 150) & (r.x_nodes()[1:] < 250)].max() \
        == pytest.approx(4.0, rel=0.05)
