"""The field file (fields.vtu): one format for every method, read by pyvista, meshio, VTK and ParaView.

Each method's run of a small binary case writes fields.vtu: the same short field names, listed
with their units in summary.json (field_units); points on physical coordinates, one row per
station from the base (y = 0) to the free surface (y = h(x) of profiles.csv); u = u_b at the base,
P = 0 and I, v_seg NaN (undefined, P = 0) at the surface. Opened with the pyvista and meshio the
project installs and with VTK's own XML reader; ParaView (pvpython) in the last test, skipped
locally without it (a failure under CI=true)."""

import csv
import json
import shutil
import subprocess

import numpy as np
import pytest
from conftest import CASES, SMALL_RUN, cli_sets, require, run_cli

SMALL = cli_sets(SMALL_RUN)
METHODS = ("fem", "marching", "baseline")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("fields")
    for method in METHODS:
        res = run_cli("run", CASES / "default.yaml", "--method", method, *SMALL, "--out", root / method, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
    return root


def _columns(folder):
    with open(folder / "profiles.csv") as fh:
        rows = list(csv.DictReader(fh))
    return np.array([float(r["x"]) for r in rows]), np.array([float(r["h"]) for r in rows])


@pytest.mark.parametrize("method", METHODS)
def test_every_method_writes_the_same_fields_readable_by_pyvista_meshio_and_vtk(runs, method):
    import meshio
    import pyvista as pv
    import vtk

    folder = runs / method
    summary = json.loads((folder / "summary.json").read_text())
    names = ["u", "f", "P", "gamma_dot", "I", "eta", "v_seg", "xi"]
    assert list(summary["field_units"]) == names and summary["field_units"]["u"] == "sqrt(g d)"
    assert "fields.vtu" in summary["fields"] and not list(folder.glob("fields.xdmf")) + list(folder.glob("*.vts"))

    m = meshio.read(folder / "fields.vtu")
    assert list(m.point_data) == names and m.cells[0].type == "quad"
    grid = pv.read(folder / "fields.vtu")
    assert set(grid.point_data.keys()) == set(names) and grid.n_points == len(m.points)
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(folder / "fields.vtu"))
    reader.Update()
    assert reader.GetOutput().GetNumberOfPoints() == len(m.points)
    assert reader.GetOutput().GetPointData().GetArray("f").GetRange()[1] <= 1.0

    x, y = m.points[:, 0], m.points[:, 1]
    xi, d = m.point_data["xi"], m.point_data
    xs, h = _columns(folder)
    base, surface = xi == 0.0, xi == 1.0
    assert base.sum() == surface.sum() == len(np.unique(x))  # one base and one surface point per station
    assert np.all(y[base] == 0.0)
    assert np.allclose(y[surface], np.interp(x[surface], xs, h), rtol=1e-12)  # the free surface y = h(x)
    assert np.allclose(y, xi * np.interp(x, xs, h), rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(d["u"][base])) < 1e-12  # no slip in the default case: u_b = 0
    assert np.all(d["P"][surface] == 0.0) and np.all(d["P"][~surface] > 0.0)
    assert np.all(np.isnan(d["I"][surface])) and np.all(np.isnan(d["v_seg"][surface]))
    for k in ("u", "f", "P", "gamma_dot", "eta"):
        assert np.all(np.isfinite(d[k])), k
    assert np.all(np.isfinite(d["I"][~surface])) and np.all(np.isfinite(d["v_seg"][~surface]))


def test_fem_and_marching_boundary_rows_agree(tmp_path):
    """The marching file's base and surface rows (from the scheme's own conditions) against the FEM's
    nodes there, at x = L, on the default case's 50 graded cells across (L = 300 d, FEM nx = 60).
    Measured: u at the surface 8.5425 against 8.5450 (0.03 %), P at the base 19.494 against 19.509
    (0.08 %), f at the base 0.6263 against 0.6306; the first cell centre's f (0.6064), what a
    constant extension would write, is 5.6 times further from the FEM's base value."""
    import meshio

    rows = {}
    for method in ("fem", "marching"):
        res = run_cli("run", CASES / "default.yaml", "--method", method, "--set", "chute.length=300",
                      "--set", "numerics.nx=60", "--out", tmp_path / method, timeout=600)
        assert res.returncode == 0, res.stderr[-2000:]
        m = meshio.read(tmp_path / method / "fields.vtu")
        at = m.points[:, 0] == m.points[:, 0].max()
        order = np.argsort(m.point_data["xi"][at])
        rows[method] = {k: v[at][order] for k, v in m.point_data.items()}
    fem, march = rows["fem"], rows["marching"]
    assert march["u"][-1] == pytest.approx(fem["u"][-1], rel=3e-3)
    assert march["P"][0] == pytest.approx(fem["P"][0], rel=5e-3)
    assert abs(march["f"][0] - fem["f"][0]) < 0.015
    assert abs(march["f"][0] - fem["f"][0]) < 0.5 * abs(march["f"][1] - fem["f"][0])


def test_paraview_reads_every_method(runs, tmp_path):
    pv = require(shutil.which("pvpython") or shutil.which("pvbatch"), "ParaView (pvpython/pvbatch)",
                 "apt-get install paraview")
    script = tmp_path / "read.py"
    script.write_text(
        "import sys, json\nfrom paraview.simple import XMLUnstructuredGridReader\n"
        "out = {}\nfor path in sys.argv[1:]:\n"
        "    r = XMLUnstructuredGridReader(FileName=[path]); r.UpdatePipeline()\n"
        "    out[path] = {'arrays': sorted(r.PointData.keys()), 'points': r.GetDataInformation().GetNumberOfPoints(),"
        " 'I': list(r.PointData['I'].GetRange())}\n"
        "print(json.dumps(out))\n")
    files = [str(runs / m / "fields.vtu") for m in METHODS]
    res = subprocess.run([pv, str(script), *files], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    info = json.loads([ln for ln in res.stdout.splitlines() if ln.startswith("{")][-1])
    for path in files:
        assert info[path]["arrays"] == sorted(["u", "f", "P", "gamma_dot", "I", "eta", "v_seg", "xi"])
        assert 0.0 < info[path]["I"][0] < info[path]["I"][1] < 10.0  # finite: the surface's NaN is left out


@pytest.mark.mpi
def test_the_fem_field_file_under_mpi_is_the_serial_one(runs, tmp_path):
    """Two ranks gather their nodes onto rank 0's file: the same points and values to rounding
    (measured: 3e-14)."""
    import sys

    import meshio
    from conftest import ROOT, mpiexec

    out = tmp_path / "mpi"
    cmd = [mpiexec(), "-n", "2", sys.executable, "-m", "chutefem.cli", "run", str(CASES / "default.yaml"), *SMALL,
           "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-2000:]
    serial, parallel = meshio.read(runs / "fem" / "fields.vtu"), meshio.read(out / "fields.vtu")
    assert np.max(np.abs(serial.points - parallel.points)) < 1e-12
    for k, v in serial.point_data.items():
        assert np.nanmax(np.abs(v - parallel.point_data[k])) < 1e-10, k
