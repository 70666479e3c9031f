"""The worked example of docs/sensitivity.md: sensitivities of the default case, their check against
finite differences, and the (a, c) calibration against profiles by scanning and by chutefem calibrate.

    python postprocess/sensitivity_example.py [--part sensitivities fd calibration]
                                              [--tables docs/results] [--figures postprocess/figures]
                                              [--repeats 3]

Parts (all by default), each on cases/default.yaml as it is (coupled, r = 2, 25 deg, 125 x 50 graded):

* ``sensitivities``: the derivatives of h, v_avg and Delta y_com at the outlet with respect to
  a, b, c, r, theta and the inlet mean velocity U (6 parameters), as ``chutefem sensitivity``
  computes them (fem/sensitivity.py, in process); a bar chart; the cost of all of them, forward
  and adjoint, against the cost of the solve (medians of ``--repeats``; the linear-solve counts
  are exact). -> sensitivity_default.md, sensitivity_cost.md, sensitivity_default.png
* ``fd``: ``chutefem sensitivity cases/default.yaml --wrt material.c --wrt material.density_ratio
  --wrt chute.theta_deg`` against central differences of two ``chutefem run`` solves per
  parameter, step 1e-5 |p| (tests/test_sensitivity.py says why). -> sensitivity_fd.md
* ``calibration``: synthetic profiles of h, v_avg and Delta y_com (20 stations each) made with
  (a, c) = (0.05, 0.60), the lowest misfit of postprocess/calibrate.py's scan
  (docs/paper-figures.md), fitted from the defaults (0, 3) twice: by ``chutefem calibrate``, and
  by the scan calibrate.py does (its default grid, a in {0, 0.2, 0.4} x 8 c log-spaced in
  0.1..1.5, one FEM solve per point) scored by the same least-squares misfit; wall times of both.
  With noise as well (sigma 0.01 on every value, seeded): the fitted values and standard errors.
  -> sensitivity_calibration.md, sensitivity_calibration.png
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from chutefem import parameters as params
from chutefem.errors import ChutefemError
from chutefem.loading import load_case
from chutefem.provenance import table_note
from chutefem.runs.dispatch import quiet
from chutefem.runs.dispatch import solve as solve_case

# what the tables' figures depend on (the derivatives, differences, fits and their cost): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/parameters.py", "chutefem/runs",
)

CASE = ROOT / "cases" / "default.yaml"


def cells(case) -> str:
    """The case's mesh as the tables name it."""
    n = case.numerics
    uniform = (n.surface_grading, n.inlet_grading) == (1, 1)
    return f"{n.nx} x {n.nxi} cells" + ("" if uniform else f" graded {n.surface_grading:g}/{n.inlet_grading:g}")


SIX = ("material.a", "material.b", "material.c", "material.density_ratio", "chute.theta_deg",
       "inlet.velocity.mean")
FD_KEYS = ("material.c", "material.density_ratio", "chute.theta_deg")
FD_STEP = 1e-5
OUTLET_QUANTITIES = ("h", "v_avg", "dycom")
TRUE = {"material.a": 0.05, "material.c": 0.60}
SCAN_A = (0.0, 0.2, 0.4)  # postprocess/calibrate.py's --a default
SCAN_C = tuple(float(f"{v:.3g}") for v in np.geomspace(0.1, 1.5, 8))  # and its --c default
NOISE = 0.01
SHORT = {"material.a": "a", "material.b": "b", "material.c": "c", "material.density_ratio": "r",
         "chute.theta_deg": "θ (deg)", "inlet.velocity.mean": "U"}


def comm_self():
    from mpi4py import MPI

    return MPI.COMM_SELF


# -- sensitivities and cost ------------------------------------------------------------------

def part_sensitivities(args, stamp: str) -> None:
    from chutefem.fem.sensitivity import Sensitivity
    from chutefem.runs.sensitivity import solve_for_derivatives

    case = load_case(CASE)
    L = case.chute.length
    requests = [(q, L) for q in OUTLET_QUANTITIES]
    all_requests = [(q, f * L) for q in params.quantities(case) for f in (0.1, 0.25, 0.5, 1.0)]
    solve_walls, fwd_walls, adj_walls, first = [], [], [], None
    for _ in range(args.repeats):
        nw, report, wall = solve_for_derivatives(case, SIX, comm_self(), quiet)
        solve_walls.append(wall)
        solve_factorisations = nw.stats.factorisations  # the solve's own (the derivatives may add one)
        sens = Sensitivity(nw)
        fwd = sens.sensitivities(all_requests, SIX, "forward")
        fwd_walls.append(fwd.cost.wall_s)
        adj = sens.sensitivities(all_requests, SIX, "adjoint")
        adj_walls.append(adj.cost.wall_s - fwd.cost.wall_s)
        if first is None:
            first = {"report": report, "factorisations": solve_factorisations, "unknowns": nw.problem.unknowns(),
                     "fwd": fwd, "adj": adj, "values": sens.outputs(requests),
                     "outlet": sens.sensitivities(requests, SIX, "forward").derivatives}
        sens.release()
        nw.release()
    fwd, adj = first["fwd"], first["adj"]
    agree = float(np.max(np.abs(fwd.derivatives - adj.derivatives) / np.max(np.abs(fwd.derivatives), axis=0)))
    D, V = first["outlet"], first["values"]
    p = np.array([params.value(case, k) for k in SIX])
    lines = [stamp + f" Case {CASE.relative_to(ROOT)} (coupled, r = 2, θ = 25°, {cells(case)}), "
             "derivatives at the outlet x = L = 1000 d, per unit of the parameter as the case writes it "
             "(θ per degree); the last column is the change per 1 % of the parameter (a: per 0.01).", "",
             "| parameter | value | ∂h/∂p | ∂v_avg/∂p | ∂Δy_com/∂p | Δh, Δv_avg, Δy_com per 1 % |",
             "|---|---|---|---|---|---|"]
    dp = np.where(p != 0.0, 0.01 * np.abs(p), 0.01)
    for j, k in enumerate(SIX):
        per = ", ".join(f"{D[i, j] * dp[j]:+.3g}" for i in range(3))
        lines.append(f"| {k} | {p[j]:.6g} | {D[0, j]:.6g} | {D[1, j]:.6g} | {D[2, j]:.6g} | {per} |")
    lines += ["", f"Outlet values: h = {V[0]:.6g}, v_avg = {V[1]:.6g}, Δy_com = {V[2]:.6g}. Forward and adjoint "
              f"(all 20 outputs at the four stations) agree to {agree:.1e} relative."]
    (args.tables / "sensitivity_default.md").write_text("\n".join(lines) + "\n")
    # the bar chart: change of each outlet output per 1 % of each parameter
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.2))
    labels = [SHORT[k] for k in SIX]
    for i, (ax, q) in enumerate(zip(axes, ("h", "v_avg", "Δy_com"))):
        vals = D[i] * dp
        ax.barh(labels, vals, color=["C3" if v < 0 else "C0" for v in vals])
        ax.axvline(0.0, color="k", lw=0.6)
        ax.set_xscale("symlog", linthresh=1e-4)  # b, c, r move the outputs 10-1000x less than theta and a
        lim = 10 ** np.ceil(np.log10(np.max(np.abs(vals))))
        ax.set_xlim(-lim, lim)
        for y, v in enumerate(vals):
            ax.text(v, y, f" {v:+.2g} ", va="center", ha="left" if v >= 0 else "right", fontsize=7)
        ax.set_title(f"{q}(L): change per 1 % of p", fontsize=9)
        ax.tick_params(labelsize=8)
        ax.invert_yaxis()
    fig.suptitle("default case (r = 2, 25°): exact outlet sensitivities (a: per 0.01)", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.figures / "sensitivity_default.png", dpi=120)
    plt.close(fig)
    # the cost
    rep = first["report"]
    med = statistics.median
    c_f, c_a = fwd.cost, adj.cost
    cost = [stamp + f" Case {CASE.relative_to(ROOT)}, {first['unknowns']} unknowns, one rank; wall times "
            f"are medians of {args.repeats} repetitions on a shared machine (indicative), the counts exact. The "
            "solve is what `chutefem run` does (marching start, Newton); the derivatives are all 6 parameters "
            f"({', '.join(SIX)}) for all 20 outputs (5 quantities at 4 stations).", "",
            "| | wall time (s) | linear solves | GMRES iterations | LU factorisations |", "|---|---|---|---|---|",
            f"| the solve | {med(solve_walls):.2f} | {rep.newton_iterations} Newton steps | | "
            f"{first['factorisations']} |",
            f"| forward: all derivatives | {med(fwd_walls):.2f} | {c_f.solves} | {c_f.krylov_iterations} | "
            f"{c_f.factorisations} |",
            f"| adjoint: all derivatives | {med(adj_walls):.2f} | {c_a.transposed_solves} transposed | "
            f"{c_a.krylov_iterations - c_f.krylov_iterations} | {c_a.factorisations - c_f.factorisations} |",
            f"| compiling the derivative forms (once; then cached by FFCx) | {fwd.cost.compile_s:.2f} | | | |",
            "", f"Forward derivatives / solve: {med(fwd_walls) / med(solve_walls):.3f} (the mode `auto` picks: "
            "6 solves against 20)."]
    (args.tables / "sensitivity_cost.md").write_text("\n".join(cost) + "\n")
    print("\n".join(lines + [""] + cost))


# -- finite differences ----------------------------------------------------------------------

def part_fd(args, stamp: str) -> None:
    from chutefem.runs.sensitivity import sensitivity, station_requests

    case = load_case(CASE)
    res = sensitivity(case, FD_KEYS, "auto", comm_self(), quiet)
    requests = station_requests(case)

    def profiles(c):
        sol = solve_case(c, "fem", log=quiet, comm=comm_self())
        return {(q, x): float(sol.profile(q, np.array([x]))[0]) for q, x in requests}

    fd = {}
    for k in FD_KEYS:
        p = params.value(case, k)
        e = FD_STEP * abs(p)
        plus, minus = profiles(params.with_values(case, {k: p + e})), profiles(params.with_values(case, {k: p - e}))
        fd.update({(q, x, k): (plus[(q, x)] - minus[(q, x)]) / (2 * e) for q, x in requests})
    lines = [stamp + " `chutefem sensitivity cases/default.yaml --wrt material.c --wrt material.density_ratio "
             "--wrt chute.theta_deg` (in process), against central differences (o(p + e) - o(p - e)) / 2e of "
             f"two `chutefem run` solves, e = {FD_STEP:g} |p|.", "",
             "| quantity | x | parameter | value | derivative | finite difference | relative difference |",
             "|---|---|---|---|---|---|---|"]
    worst = 0.0
    for r in res["rows"]:
        f = fd[(r["quantity"], r["x"], r["parameter"])]
        rel = abs(r["derivative"] - f) / abs(f) if f != 0 else float("nan")
        worst = max(worst, rel)
        lines.append(f"| {r['quantity']} | {r['x']:g} | {r['parameter']} | {r['value']:.8g} | {r['derivative']:.8g} "
                     f"| {f:.8g} | {rel:.1e} |")
    d = res["cost"]["derivatives"]
    lines += ["", f"Largest relative difference: {worst:.1e}. The derivatives: {res['mode']} mode, {d['solves']} "
              f"linear solves, {d['krylov_iterations']} GMRES iterations, {d['factorisations']} factorisations, "
              f"{d['wall_s']:.2f} s; the solve {res['cost']['solve']['wall_s']:.2f} s."]
    (args.tables / "sensitivity_fd.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


# -- calibration -----------------------------------------------------------------------------

def synthetic(case, values, noise=None, seed=20261216):
    sol = solve_case(params.with_values(case, values), "fem", log=quiet, comm=comm_self())
    xs = np.linspace(case.chute.length / 20, case.chute.length, 20)
    rng = np.random.default_rng(seed)
    rows = []
    for q in OUTLET_QUANTITIES:
        v = sol.profile(q, xs)
        if noise is not None:
            v = v + noise * rng.standard_normal(v.size)
        rows += [(q, float(x), float(y)) for x, y in zip(xs, v)]
    return rows


def write_data(path: Path, rows, sigma=None) -> Path:
    head = "quantity,x,value" + ("" if sigma is None else ",sigma")
    path.write_text("\n".join([head] + [f"{q},{x!r},{v!r}" + ("" if sigma is None else f",{sigma!r}")
                                        for q, x, v in rows]) + "\n")
    return path


def scan(case, rows):
    """calibrate.py's way: one solve per grid point, the best misfit wins."""
    t0 = time.perf_counter()
    best, failed, n = None, [], 0
    for a in SCAN_A:
        for c in SCAN_C:
            n += 1
            try:
                sol = solve_case(params.with_values(case, {"material.a": a, "material.c": c}), "fem", log=quiet,
                                 comm=comm_self())
            except ChutefemError as exc:
                failed.append((a, c, str(exc).split(".")[0]))
                continue
            model = np.array([sol.profile(q, np.array([x]))[0] for q, x, _ in rows])
            cost = 0.5 * float(np.sum((model - np.array([v for _, _, v in rows])) ** 2))
            if best is None or cost < best[2]:
                best = (a, c, cost)
    return best, failed, n, time.perf_counter() - t0


def part_calibration(args, stamp: str) -> None:
    from chutefem.runs.calibration import run_calibration

    case = load_case(CASE)
    work = Path(tempfile.mkdtemp(prefix="chutefem_calibration_"))
    try:
        clean = synthetic(case, TRUE)
        t0 = time.perf_counter()
        _, fit = run_calibration(case, write_data(work / "clean.csv", clean), tuple(TRUE), work / "clean", log=quiet,
                                 comm=comm_self())
        fit_wall = time.perf_counter() - t0
        shutil.copy(work / "clean" / "calibration.png", args.figures / "sensitivity_calibration.png")
        noisy = synthetic(case, TRUE, NOISE)
        _, nfit = run_calibration(case, write_data(work / "noisy.csv", noisy, NOISE), tuple(TRUE), work / "noisy",
                                  log=quiet, comm=comm_self())
        best, failed, n_scan, scan_wall = scan(case, clean)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    a_true, c_true = TRUE["material.a"], TRUE["material.c"]
    fa, fc = fit["fitted"]["material.a"], fit["fitted"]["material.c"]
    lines = [stamp + f" Case {CASE.relative_to(ROOT)} ({cells(case)}); data: h, v_avg and Δy_com at 20 stations "
             f"each, from a solve at (a, c) = ({a_true:g}, {c_true:g}); start (a, c) = (0, 3). Wall times on a shared "
             "machine (indicative); the solve counts are exact.", "",
             "| method | solves | wall time (s) | fitted a | fitted c | relative error a, c | misfit (cost) |",
             "|---|---|---|---|---|---|---|",
             f"| `chutefem calibrate` (least squares, exact Jacobian) | {fit['solves']} ({fit['newton_iterations']} "
             f"Newton steps, {fit['iterations']} iterations) | {fit_wall:.1f} | {fa:.10g} | {fc:.10g} | "
             f"{abs(fa / a_true - 1):.1e}, {abs(fc / c_true - 1):.1e} | {fit['cost']:.1e} |"]
    if best is not None:
        lines.append(f"| scan of calibrate.py's grid ({len(SCAN_A)} x {len(SCAN_C)}) | {n_scan} ({len(failed)} failed) "
                     f"| {scan_wall:.1f} | {best[0]:g} | {best[1]:g} | {abs(best[0] / a_true - 1):.1e}, "
                     f"{abs(best[1] / c_true - 1):.1e} | {best[2]:.3g} |")
        lines += ["", f"Grid: a in {{{', '.join(f'{v:g}' for v in SCAN_A)}}}, c in "
                  f"{{{', '.join(f'{v:g}' for v in SCAN_C)}}}. The initial misfit is {fit['initial_cost']:.3g}."]
    na, nc = nfit["fitted"]["material.a"], nfit["fitted"]["material.c"]
    sa, sc = nfit["stderr"]["material.a"], nfit["stderr"]["material.c"]
    lines += ["", f"With noise (σ = {NOISE:g} on every value, the sigma column given): a = {na:.5f} ± {sa:.5f}, "
              f"c = {nc:.5f} ± {sc:.5f} ({(na - a_true) / sa:+.2f} and {(nc - c_true) / sc:+.2f} standard errors "
              f"from the truth), reduced χ² = {nfit['chi2_reduced']:.3f}, {nfit['solves']} solves, correlation "
              f"{nfit['correlation'][0][1]:+.3f}."]
    if failed:
        lines += ["", "Scan points that did not solve: " + "; ".join(f"(a, c) = ({a:g}, {c:g}): {why}"
                                                                     for a, c, why in failed) + "."]
    (args.tables / "sensitivity_calibration.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", nargs="+", choices=["sensitivities", "fd", "calibration"],
                    default=["sensitivities", "fd", "calibration"])
    ap.add_argument("--tables", type=Path, default=ROOT / "docs" / "results")
    ap.add_argument("--figures", type=Path, default=HERE / "figures")
    ap.add_argument("--repeats", type=int, default=3, help="repetitions for the median wall times of the cost table")
    args = ap.parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    stamp = table_note([sys.argv[0], *argv], ROOT)  # the tables' provenance: the tree as the runs start
    args.tables.mkdir(parents=True, exist_ok=True)
    args.figures.mkdir(parents=True, exist_ok=True)
    parts = {"sensitivities": part_sensitivities, "fd": part_fd, "calibration": part_calibration}
    for name in args.part:
        parts[name](args, stamp)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
