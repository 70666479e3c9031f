"""ParaView (Debian's pvpython / pvbatch) renders a run's fields.vtu.

Without ParaView, or without a display and xvfb-run for its on-screen build, the test skips
locally and fails under CI=true (.ci/run installs Debian's paraview and xvfb)."""

import json
import os
import shutil
import subprocess

import pytest
from conftest import ROOT, require, run_cli


def _command(script_args):
    pv = require(shutil.which("pvpython") or shutil.which("pvbatch"), "ParaView (pvpython/pvbatch)",
                 "apt-get install paraview")
    cmd = [pv, str(ROOT / "postprocess" / "paraview_screenshot.py"), *map(str, script_args)]
    if not os.environ.get("DISPLAY"):
        xvfb = require(shutil.which("xvfb-run"), "a display (DISPLAY) or xvfb-run for ParaView's on-screen build",
                       "apt-get install xvfb")
        cmd = [xvfb, "-a", "-s", "-screen 0 1920x1080x24", *cmd]
    return cmd


def test_paraview_screenshot_of_f(tmp_path):
    _command([])  # the tools first: no solve when they are missing
    run = tmp_path / "run"
    res = run_cli("run", ROOT / "cases" / "default.yaml", "--out", run, "--set", "chute.length=1000",
                  "--set", "numerics.nx=40", "--set", "numerics.nxi=8", timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    png = tmp_path / "shot.png"
    for _ in range(3):  # under xvfb-run, ParaView 5.11 sometimes aborts creating its X window (~1 in 8)
        res = subprocess.run(_command([run, "--out", png]), capture_output=True, text=True, timeout=600)
        if res.returncode == 0 or "CreateAWindow" not in res.stderr:
            break
    assert res.returncode == 0, res.stderr[-3000:]
    info = json.loads([ln for ln in res.stdout.splitlines() if ln.startswith("{")][-1])
    assert info["array"] == "f"
    assert {"u", "f", "P", "gamma_dot", "I", "eta", "v_seg", "xi"} == set(info["arrays"])
    xmin, xmax, ymin, ymax = info["bounds"]
    assert (xmin, xmax) == pytest.approx((0.0, 1000.0))
    assert ymin == pytest.approx(0.0, abs=1e-9) and 20.0 < ymax < 26.0  # physical y = xi h(x), not xi
    assert 0.0 < info["range"][0] < 0.5 < info["range"][1] < 1.0
    import matplotlib.image as mpimg

    img = mpimg.imread(png)[..., :3]
    coloured = (img.max(axis=-1) - img.min(axis=-1)) > 0.15  # viridis pixels, not white/grey/black
    assert coloured.mean() > 0.05, "the rendering shows no coloured field"
