# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # A sweep and its regime plot
#
# How far down the chute do the grains segregate, and how deep is the layer, as the
# inclination θ and the density ratio r change? This demo solves the default case on a grid of
# (θ, r) on a chute long enough for segregation to develop, and draws the outlet segregation
# Δy_com, the segregation length L_seg and the outlet height h over the grid, inside the window
# of inclinations where a steady flow exists at all.
#
# `chutefem sweep` does the same from a sweep file, resumably and in parallel; here the loop is
# written out with the Python API. The script writes its figures and a table of the grid into
# `runs/demos/sweep/`.

# %%
import csv
import math
import os
from pathlib import Path

import matplotlib
import matplotlib.patheffects

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))  # Agg as a script, the notebook's own backend when rendered
import matplotlib.pyplot as plt
import numpy as np

import chutefem
from chutefem.errors import InputError

# the test suite's switch: a 2 x 2 grid on a short chute and a coarse mesh, only to check that the demo runs
SMALL = os.environ.get("CHUTEFEM_DEMO_SIZE") == "small"
THETAS = [24.0, 32.0] if SMALL else [21.0, 23.0, 25.0, 27.0, 29.0, 31.0, 33.0, 35.0]
RATIOS = [1.5, 3.0] if SMALL else [1.5, 2.0, 3.0]
CHUTE = ["chute.length=2000", "numerics.nx=40", "numerics.nxi=12"] if SMALL else \
        ["chute.length=20000", "numerics.nx=200", "numerics.nxi=25"]
OUT = Path("runs/demos/sweep")
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## The flowing window
#
# A steady flow needs the friction the layer can mobilise to balance gravity: with the µ(I)
# law, µ_s < µ* = tan θ / (1 − a tan θ) < µ_m. Below the window the layer stops; above it, it
# accelerates without bound. The window follows from the material alone:

# %%
base = chutefem.load_case("cases/default.yaml", CHUTE)
m = base.material


def inclination(mu: float) -> float:
    """The inclination in degrees at which mu* = mu (tan theta = mu / (1 + a mu))."""
    return math.degrees(math.atan(mu / (1.0 + m.a * mu)))


window = (inclination(m.mu_s), inclination(m.mu_m))
print(f"mu_s = {m.mu_s:.4f}, mu_m = {m.mu_m:.4f}, a = {m.a:g}: "
      f"steady flow for {window[0]:.2f} < theta < {window[1]:.2f} deg")

# %% [markdown]
# chutefem refuses a case outside the window before any solve, with an `InputError`
# (`NoSteadyFlowError`) that says which side it is on and what to change:

# %%
refused = [19.0, 39.0]
for theta in refused:
    try:
        chutefem.solve(chutefem.load_case("cases/default.yaml", [*CHUTE, f"chute.theta_deg={theta}"]))
    except InputError as err:
        print(f"theta = {theta:g}: {type(err).__name__}: {err}\n")

# %% [markdown]
# ## The sweep
#
# Every point is the default case with two overrides, solved from scratch by the FEM. On the
# long chute the cells along x are 100 d long, enough for development lengths of thousands of
# grain diameters; across the layer the 25 cells are graded towards the free surface.

# %%
results = {}
for theta in THETAS:
    for r in RATIOS:
        case = chutefem.load_case("cases/default.yaml", [*CHUTE, f"chute.theta_deg={theta}",
                                                        f"material.density_ratio={r}"])
        s = chutefem.solve(case).summary
        results[theta, r] = s
        print(f"theta = {theta:4.1f}  r = {r:3.1f}:  h(L) = {s['h_outlet']:6.2f}  "
              f"Delta y_com(L) = {s['dycom_outlet']:6.2f}  L_flow = {s['L_flow'] or math.nan:6.0f}  "
              f"L_seg = {s['L_seg'] or math.nan:6.0f}  ({s['newton_iterations']} Newton its, {s['wall_time_s']:.1f} s)")

with open(OUT / "sweep.csv", "w", newline="") as table:
    keys = ["h_outlet", "v_avg_outlet", "dycom_outlet", "dycom_inf_reference", "L_flow", "L_seg"]
    writer = csv.writer(table)
    writer.writerow(["theta_deg", "density_ratio", *keys])
    writer.writerows([theta, r, *(s[k] for k in keys)] for (theta, r), s in results.items())

# %% [markdown]
# A length the chute does not reach is `None` (the summary's `L_seg_reason` says how far it
# got), printed as `nan` and left blank in the plots below.
#
# ## The regime plot
#
# Each panel colours the (θ, r) grid by one outlet quantity; the grey bands are the
# inclinations without a steady flow, and the crosses mark the inclinations chutefem refused
# there (the window depends on µ_s, µ_m and a, not on r).

# %%
def grid_of(key: str, scale: float = 1.0) -> np.ndarray:
    """results[theta, r][key] * scale over (r, theta), NaN where None."""
    return np.array([[np.nan if results[t, r][key] is None else scale * results[t, r][key] for t in THETAS]
                     for r in RATIOS])


step = THETAS[1] - THETAS[0]
theta_edges = np.append(np.asarray(THETAS) - step / 2, THETAS[-1] + step / 2)
rows = np.arange(len(RATIOS) + 1) - 0.5  # one row per density ratio
panels = [("dycom_outlet", 1.0, r"$\Delta y_{com}(L)$ / d", "viridis"),
          ("L_seg", 1e-3, r"$L_{seg}$ / $10^3$ d", "magma_r"), ("h_outlet", 1.0, "h(L) / d", "cividis")]
fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), layout="constrained", sharey=True)
for ax, (key, scale, label, cmap) in zip(axes, panels):
    values = grid_of(key, scale)
    pc = ax.pcolormesh(theta_edges, rows, values, cmap=cmap)
    for i, j in np.ndindex(values.shape):
        text = "" if np.isnan(values[i, j]) else f"{values[i, j]:.1f}"
        ax.text(THETAS[j], i, text, ha="center", va="center", fontsize=8, color="white",
                path_effects=[matplotlib.patheffects.withStroke(linewidth=2, foreground="black")])
    ax.axvspan(min(refused) - 1, window[0], color="0.85")
    ax.axvspan(window[1], max(refused) + 1, color="0.85")
    ax.plot(np.repeat(refused, len(RATIOS)), np.tile(range(len(RATIOS)), len(refused)), "kx", ms=7)
    ax.set(xlim=(min(refused) - 1, max(refused) + 1), xlabel=r"$\theta$ / deg", title=label)
    fig.colorbar(pc, ax=ax, orientation="horizontal", shrink=0.8)
axes[0].set(yticks=range(len(RATIOS)), yticklabels=[f"{r:g}" for r in RATIOS], ylabel="density ratio r")
fig.savefig(OUT / "regime.png", dpi=110)

# %% [markdown]
# What the maps say:
#
# - **The height** is set by the inclination far more than by the density ratio: the layer
#   that enters 25 d deep thickens to two or three times that just inside the lower edge of the
#   window, where friction nearly balances gravity and the flow is slow, and thins to less
#   than a third of it near the upper edge.
# - **Segregation** grows with the density ratio, as the segregation velocity ∝ (r − 1) does,
#   and the distance Δy_com(L) follows the depth of the layer.
# - **Its length** L_seg falls with θ over the middle of the window, as the faster shear sorts
#   the grains faster, and with r (except at 21°). Blank cells are lengths beyond the 20000 d
#   of the chute: at small r and low θ, and at the upper edge.
#
# ## What L_seg is measured against
#
# L_seg is the distance at which Δy_com has covered 95 % of the way to a reference: the run's
# own value where Δy_com saturates on the chute, else the far-field Δy_com of the heavy flux
# that reaches the outlet (the paper's model does not conserve the heavy flux: [The
# model](../model.md)). For the points where L_seg is not reached, Δy_com(L) beside that
# reference and beside h(L)/2, the Δy_com of complete separation:

# %%
print(f"{'theta':>6}{'r':>5}{'Delta y_com(L)':>16}{'reference':>11}{'h(L)/2':>8}")
for (theta, r), s in results.items():
    if s["L_seg"] is None:
        print(f"{theta:6.1f}{r:5.1f}{s['dycom_outlet']:16.2f}{s['dycom_inf_reference']:11.2f}{s['h_outlet'] / 2:8.2f}")

# %% [markdown]
# At low θ and small r the chute is simply too short. At the upper edge the reference is as
# large as complete separation of the outlet's layer or larger: the layer there is almost
# completely separated (below) while L_seg counts as not reached.
#
# ## Read along the inclination
#
# Complete separation, every heavy grain below every light one, puts the two centres of mass
# h/2 apart whatever the proportions, so 2 Δy_com/h is the degree of segregation: 0 well
# mixed, 1 fully separated.
# The development lengths side by side show the order of events: over most of the window
# L_flow is a tenth of L_seg or less, so the flow develops first and the grains sort themselves
# out on an almost developed flow; at 21° the two are comparable.
#
# L_flow is missing or large around 25°: there the inlet's mean velocity 5 √(gd) is within a
# few per cent of the far-field one, v_avg first overshoots and then creeps towards it as the
# grains segregate (the density profile changes the rheology), and 95 % of so small a change
# takes most of the chute or more.

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
for colour, r in zip(("C0", "C1", "C2"), RATIOS):
    s = [results[t, r] for t in THETAS]
    axes[0].plot(THETAS, [v["L_seg"] or np.nan for v in s], "o-", color=colour, label=f"L_seg, r = {r:g}")
    axes[0].plot(THETAS, [v["L_flow"] or np.nan for v in s], "^:", color=colour, label=f"L_flow, r = {r:g}")
    axes[1].plot(THETAS, [2 * v["dycom_outlet"] / v["h_outlet"] for v in s], "o-", color=colour, label=f"r = {r:g}")
axes[0].set(ylabel="length / d", yscale="log", ylim=(300, 2e5), title="development lengths")
axes[1].set(ylabel=r"$2\,\Delta y_{com}(L) / h(L)$", ylim=(0, 1.05), title="degree of segregation at the outlet")
for ax in axes:
    ax.axvspan(window[1], max(THETAS) + 1.5, color="0.85")
    ax.set(xlim=(min(THETAS) - 1.5, max(THETAS) + 1.5), xlabel=r"$\theta$ / deg")
    ax.legend(fontsize=7, ncol=3 if ax is axes[0] else 1, loc="upper center" if ax is axes[0] else "lower right")
fig.savefig(OUT / "lengths.png", dpi=110)
