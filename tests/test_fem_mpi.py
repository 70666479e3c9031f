"""The FEM solve gives the same result on 1 and 2 MPI ranks.

``mpiexec -n N python -m chutefem.cli run CASE --out DIR`` as a user runs it;
h(x), v_avg(x) and dycom(x) of profiles.csv must agree. With 2 ranks the mesh
is partitioned by dolfinx, and the nodes of a column (one x) may lie on both
ranks: that exercises the distributed column reduction T (global column
indices), the ghost updates and the gathered diagnostics. How many columns are
split is checked, not assumed (tests/mpi_partition.py: the solver's own mesh
and partition): one on the meshes cut across x, every one on the tall mesh.

The partition changes the order of the sums and of the factorisation: the
rank-to-rank differences are round-off (measured <= 4.1e-14 d, 4.2e-14 relative
in the derivatives), asserted at 1e-13.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import CASES, ROOT, mpiexec

RANKS = 1e-13  # the largest 1-vs-2-rank difference of h, v_avg, Delta y_com (absolute, in d or sqrt(g d))
# the mass flux of the default case on 100 x 10: Newton's last step leaves 7.9e-14 (not round-off); the rest <= 6e-15
FLUX_NEWTON = {"default": 1.05e-13}
SPLIT = {"default_split_columns": 21}  # columns split across the two ranks (the others: one, at the cut)

pytestmark = pytest.mark.mpi

RUNS = {
    "default": (None, ["numerics.nx=100", "numerics.nxi=10"]),
    "flow": (CASES / "flow.yaml", ["numerics.nx=100", "numerics.nxi=10"]),
    "segregation": (CASES / "segregation.yaml", ["numerics.nx=100", "numerics.nxi=10"]),
    # a tall mesh: the partitioner cuts across the layer, so EVERY column is split over both ranks
    "default_split_columns": (None, ["numerics.nx=20", "numerics.nxi=40"]),
    # two mesh levels (100 x 25, 200 x 50): solved on the finest alone from the marching start at nxi 50
    # (fem/strategy.py, Strategy.direct), which the cross-check reuses, on both rank counts
    "default_two_levels": (None, ["numerics.nx=200", "numerics.nxi=50", "chute.length=400.0"]),
}


def run_mpi(n: int, case, overrides, out: Path) -> dict:
    cmd = [mpiexec(), "-n", str(n), sys.executable, "-m", "chutefem.cli", "run"]
    cmd += [str(case)] if case is not None else []
    cmd += ["--out", str(out)]
    for o in overrides:
        cmd += ["--set", o]
    env = dict(os.environ)
    env.pop("CHUTEFEM_DEBUG", None)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
    summary = json.loads((out / "summary.json").read_text())
    prof = np.genfromtxt(out / "profiles.csv", delimiter=",", names=True)
    return {"summary": summary, "profiles": prof}


def split_columns(case, overrides) -> int:
    """How many columns of the case's FEM mesh have nodes on both of 2 ranks (tests/mpi_partition.py)."""
    cmd = [mpiexec(), "-n", "2", sys.executable, str(ROOT / "tests" / "mpi_partition.py")]
    cmd += [str(case)] if case is not None else []
    for o in overrides:
        cmd += ["--set", o]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])["split"]


@pytest.mark.slow
@pytest.mark.parametrize("name", list(RUNS))
def test_one_and_two_ranks_agree(name, tmp_path, figures):
    """1 against 2 MPI ranks: h, v_avg, Delta y_com of every column, the columns split across the ranks."""
    case, overrides = RUNS[name]
    expected = SPLIT.get(name, 1)
    figures.within("columns split across the 2 ranks", split_columns(case, overrides), expected, expected,
                   f"= {expected}")
    one = run_mpi(1, case, overrides, tmp_path / "np1")
    two = run_mpi(2, case, overrides, tmp_path / "np2")
    assert one["summary"]["mpi_ranks"] == 1 and two["summary"]["mpi_ranks"] == 2
    p1, p2 = one["profiles"], two["profiles"]
    nx = int(next(o for o in overrides if o.startswith("numerics.nx=")).split("=")[1])
    assert p1.shape == p2.shape and p1.size == nx + 1
    np.testing.assert_allclose(p2["x"], p1["x"], rtol=0, atol=1e-9)
    diffs = {}
    keys = ["h", "v_avg"] + (["dycom"] if one["summary"]["scene"] != "flow" else [])
    for key in keys:
        a, b = p1[key], p2[key]
        assert np.isfinite(a).all() and np.isfinite(b).all()
        diffs[key] = float(np.max(np.abs(a - b)))
    figures.roundoff("max |1 rank - 2 ranks| of h, v_avg(, Delta y_com)", list(diffs.values()), RANKS,
                     "≤ 1e-13 (round-off)")
    s1, s2 = one["summary"], two["summary"]
    assert s2["unknowns"] == s1["unknowns"]
    for key in ("h_outlet", "v_avg_outlet", "flux_error"):
        assert s2[key] == pytest.approx(s1[key], rel=0, abs=RANKS), key
    fluxes = [s1["flux_error"], s2["flux_error"]]
    if name in FLUX_NEWTON:
        figures.below("mass flux at every column, 1 and 2 ranks (relative; Newton)", fluxes, FLUX_NEWTON[name])
    else:
        figures.roundoff("mass flux at every column, 1 and 2 ranks (relative)", fluxes)
    m1, m2 = s1.get("marching_difference"), s2.get("marching_difference")
    assert (m1 is None) == (m2 is None) == (s1["scene"] != "coupled")
    if m1 is not None:  # the same cross-check, whichever rank solved its marching solution
        _same_record(m1, m2, "marching_difference")


def _same_record(a, b, where: str) -> None:
    """Equal records, their numbers to the 1-vs-2-rank tolerance (differences of two solutions:
    relative 1e-9 of values that are themselves ~1e-2), whether the start was reused and its march's
    wall time aside."""
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for key in a:
            if key not in ("reused_marching_start", "marching_wall_time_s"):  # how it was had, not what
                _same_record(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, float):
        assert b == pytest.approx(a, rel=1e-9, abs=1e-12), where
    else:
        assert a == b, where


def run_mpi_command(n: int, args: list, out: Path) -> None:
    cmd = [mpiexec(), "-n", str(n), sys.executable, "-m", "chutefem.cli", *map(str, args), "--out", str(out)]
    env = dict(os.environ)
    env.pop("CHUTEFEM_DEBUG", None)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"


SENSITIVITY = {  # the 2-rank partition splits columns; forward and adjoint both run distributed
    "coupled_forward": (None, ["numerics.nx=40", "numerics.nxi=8"],
                        ["material.c", "material.density_ratio", "chute.theta_deg", "inlet.velocity.mean"], "forward"),
    "coupled_adjoint": (None, ["numerics.nx=20", "numerics.nxi=40"], ["material.b", "inlet.height"], "adjoint"),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SENSITIVITY))
def test_sensitivity_one_and_two_ranks_agree(name, tmp_path, figures):
    """`chutefem sensitivity` under mpiexec -n 1 and -n 2: the same values and derivatives, to the solves' own
    differences.

    The partition changes the order of the sums (~1e-12 relative in the state), amplified by no
    more than the conditioning of J_r."""
    case, overrides, keys, mode = SENSITIVITY[name]
    args = ["sensitivity", *([case] if case else []), "--mode", mode]
    for k in keys:
        args += ["--wrt", k]
    for o in overrides:
        args += ["--set", o]
    tables = []
    for n in (1, 2):
        run_mpi_command(n, args, tmp_path / f"np{n}")
        tables.append(np.genfromtxt(tmp_path / f"np{n}" / "sensitivity.csv", delimiter=",", names=True,
                                    dtype=None, encoding=None))
        js = json.loads((tmp_path / f"np{n}" / "sensitivity.json").read_text())
        assert js["provenance"]["mpi_ranks"] == n and js["mode"] == mode
    a, b = tables
    assert list(a["quantity"]) == list(b["quantity"]) and list(a["parameter"]) == list(b["parameter"])
    np.testing.assert_allclose(b["x"], a["x"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b["value"], a["value"], rtol=1e-9)
    worst = 0.0
    for k in keys:  # relative to each parameter's largest derivative (some derivatives cross zero)
        sel = a["parameter"] == k
        scale = np.max(np.abs(a["derivative"][sel]))
        worst = max(worst, float(np.max(np.abs(b["derivative"][sel] - a["derivative"][sel])) / scale))
    figures.roundoff("max |1 rank - 2 ranks| of the derivatives (relative to each parameter's largest)", worst)
