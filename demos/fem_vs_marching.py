# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # The FEM against the marching solver
#
# chutefem solves the model twice, by two discretisations that share no code beyond the
# constitutive laws: the finite-element solver, one Newton solve for u, f and h(x) over the
# whole chute at once, and the marching solver, which steps along x as if it were time with
# finite volumes across the layer and an adaptive step. Where both converge to the same
# numbers, neither has a bug the other lacks. This demo solves the default case with both at a
# few resolutions, measures their errors against a much finer marching solve and their
# difference from each other, and sets the errors against the time each took.
#
# The script writes its figure into `runs/demos/fem_vs_marching/`.

# %%
import os
import time
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))  # Agg as a script, the notebook's own backend when rendered
import matplotlib.pyplot as plt
import numpy as np

import chutefem

# the test suite's switch: a short chute and two coarse levels, only to check that the demo runs
SMALL = os.environ.get("CHUTEFEM_DEMO_SIZE") == "small"
CHUTE, NXI, FINE = (["chute.length=300"], [6, 12], 48) if SMALL else ([], [12, 25, 50, 100], 200)
OUT = Path("runs/demos/fem_vs_marching")
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## The reference
#
# The marching solver is second order and cheap per unknown, so a fine marching solve is the
# reference: many cells across the layer, graded strongly (30 : 1) towards the free surface,
# where the heavy fraction changes fastest, and a tight tolerance on its adaptive steps.

# %%
def timed_solve(overrides: list[str], method: str, repeats: int = 1):
    """The solution of the default case with ``overrides`` by ``method``, and the median wall
    time of ``repeats`` calls (one timing on a shared machine is noisy)."""
    case = chutefem.load_case("cases/default.yaml", [*CHUTE, *overrides])
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        sol = chutefem.solve(case, method=method)
        walls.append(time.perf_counter() - start)
    return sol, float(np.median(walls))


fine = [f"numerics.nxi={FINE}", "numerics.surface_grading=30", "numerics.rtol=1e-8"]
reference, wall = timed_solve(fine, "marching")
L = reference.case.chute.length
print(f"reference: marching, {FINE} cells across the layer, {len(reference.x)} steps along x, {wall:.1f} s")

# %% [markdown]
# ## The ladder
#
# Each level doubles the cells across the layer, nξ, graded 10 : 1 towards the free surface
# (the default). The marching solver chooses its steps along x by its own error control. The
# FEM needs cells along x too, graded 10 : 1 towards the inlet (the default): one series keeps
# the default case's proportion, nx = 2.5 nξ, the other only 32 cells along the chute.
#
# The errors are the largest over the stations 0.1 L ≤ x ≤ L: relative for h, in grain
# diameters for Δy_com; the order is log2 of the ratio of successive errors. The time is the
# median of three calls of `chutefem.solve`; the FEM's includes the marching solve it starts
# from.

# %%
stations = np.linspace(0.1, 1.0, 91) * L


def errors(sol) -> dict:
    """The largest errors of ``sol`` against the reference over the stations."""
    return {"h": np.max(np.abs(sol.profile("h", stations) / reference.profile("h", stations) - 1.0)),
            "dycom": np.max(np.abs(sol.profile("dycom", stations) - reference.profile("dycom", stations)))}


series = {"FEM, nx = 2.5 nxi": [], "FEM, nx = 32": [], "marching": []}
for nxi in NXI:
    march, march_wall = timed_solve([f"numerics.nxi={nxi}"], "marching", repeats=3)
    series["marching"].append({"level": f"{nxi}", "wall": march_wall, **errors(march)})
    for name, nx in (("FEM, nx = 2.5 nxi", round(2.5 * nxi)), ("FEM, nx = 32", 32)):
        fem, fem_wall = timed_solve([f"numerics.nx={nx}", f"numerics.nxi={nxi}"], "fem", repeats=3)
        series[name].append({"level": f"{nx}x{nxi}", "wall": fem_wall, **errors(fem)})
    h_gap = np.max(np.abs(fem.profile("h", stations) / march.profile("h", stations) - 1.0))
    dycom_gap = np.max(np.abs(fem.profile("dycom", stations) - march.profile("dycom", stations)))
    print(f"n_xi = {nxi:3d}: FEM (32 x {nxi}) - marching: {h_gap:.1e} in h, {dycom_gap:.1e} d in Delta y_com")

for name, rows in series.items():
    print(f"\n{name:<18}{'cells':>8}{'h error':>10}{'order':>7}{'Dy_com error':>14}{'order':>7}{'time / s':>10}")
    for i, row in enumerate(rows):
        order = {k: f"{np.log2(rows[i - 1][k] / row[k]):7.2f}" if i else " " * 7 for k in ("h", "dycom")}
        print(f"{'':<18}{row['level']:>8}{row['h']:>10.1e}{order['h']}{row['dycom']:>14.1e}{order['dycom']}"
              f"{row['wall']:>10.2f}")

# %% [markdown]
# Both solvers converge to the reference, and so to each other: their difference shrinks as
# their errors do. On this case the errors of both are set by the thin layer under the free
# surface, where the heavy fraction changes over a fraction of a grain diameter, so it is the
# cells across the layer that buy accuracy. Along the chute, h and the column integrals vary
# smoothly except at the inlet, where the graded cells are: 32 cells along x carry nearly the
# accuracy of 250, at a fraction of the cost. The observed orders are irregular at these
# sizes, as the free-surface layer is resolved one level at a time.
#
# ## Error against time

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
for ax, key, label in zip(axes, ("h", "dycom"), ("max relative error in h", r"max error in $\Delta y_{com}$ / d")):
    for (name, rows), style in zip(series.items(), ("o-", "^-", "s--")):
        ax.loglog([r["wall"] for r in rows], [r[key] for r in rows], style, label=name)
        for r in rows:
            ax.annotate(r["level"], (r["wall"], r[key]), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set(xlabel="wall time of the solve / s", ylabel=label)
    ax.legend()
fig.savefig(OUT / "error_time.png", dpi=110)

# %% [markdown]
# The marching solver carries one column of unknowns at a time, so its cost grows with the
# cells across the layer only; most of either time at these sizes is the fixed cost of a solve
# (set-up, the FEM's compiled forms, its marching start). The FEM holds the whole chute in one
# Newton system, and gets for it what marching cannot give: the exact Jacobian of the whole
# steady problem, from which the [sensitivities](sensitivities.md) and calibrations follow for
# one linear solve each, and a problem that runs in parallel over MPI ranks. `chutefem compare`
# and `chutefem study` run these comparisons from the command line ([Accuracy and
# cost](../accuracy-and-cost.md) has the full study, [Benchmarks](../benchmarks.md) the cost at
# equal accuracy).
