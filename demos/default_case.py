# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # The default case
#
# A binary mixture of equal-size grains, the heavy ones twice as dense as the light ones
# (r = 2), enters a chute inclined at 25° well mixed (heavy fraction f = 0.5 at every depth),
# 25 grain diameters deep, with a linear velocity profile of mean 5 √(gd). Over the next 1000
# grain diameters the flow adjusts to the incline and the heavy grains start to sink: this demo
# solves that developing flow with the finite-element solver and looks at what it computes.
#
# Every length is in grain diameters d and every velocity in √(gd) ([The model](../model.md)).
# The script runs as it stands (`python demos/default_case.py`); it writes its figures into
# `runs/demos/default_case/`.

# %%
import os
from pathlib import Path

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))  # Agg as a script, the notebook's own backend when rendered
import matplotlib.pyplot as plt
import numpy as np

import chutefem

# the test suite's switch: a short chute on a coarse mesh, only to check that the demo runs
SMALL = os.environ.get("CHUTEFEM_DEMO_SIZE") == "small"
SIZE = ["chute.length=300", "numerics.nx=40", "numerics.nxi=16"] if SMALL else []
OUT = Path("runs/demos/default_case")
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## Load and solve
#
# `load_case` reads and validates a case file; `cases/default.yaml` holds the built-in
# defaults (the paper's r = 2 mixture at 25°, on 125 × 50 cells graded towards the free surface
# and the inlet). `solve` runs the monolithic Newton solve of the FEM, started from the
# independent marching solution, and returns a `Solution`.

# %%
case = chutefem.load_case("cases/default.yaml", SIZE)
sol = chutefem.solve(case)
s = sol.summary
print(f"{case.scene} scene, theta = {case.chute.theta_deg} deg, r = {case.material.density_ratio}, "
      f"L = {case.chute.length:g} d, {s['mesh']['nx']} x {s['mesh']['nxi']} cells, {s['unknowns']} unknowns")
print(f"Newton iterations: {s['newton_iterations']}, FEM wall time {s['wall_time_s']:.1f} s")

# %% [markdown]
# ## The key results
#
# The summary holds every derived result (the keys of `summary.json`). The mass flux the inlet
# carries is imposed at every column, and the solver measures it with the quadrature it imposes
# it with, so `flux_error` is at round-off. The heavy flux is not conserved by the paper's
# model (it drops the normal velocity): `species_flux_drift` reports by how much it moves.
#
# The development lengths L_flow and L_seg are the distances at which v_avg and Δy_com have
# covered 95 % of the way to their far-field values. At the default drag coefficient c = 3,
# segregation develops over some 25000 d, far beyond this chute: the lengths are `None` and
# the summary says why instead of extrapolating.

# %%
print(f"outlet:  h = {s['h_outlet']:.3f} d   v_avg = {s['v_avg_outlet']:.3f}   Delta y_com = {s['dycom_outlet']:.3f} d")
print(f"far field: h_inf = {s['h_inf']:.3f} d   v_inf = {s['v_inf']:.3f}   Delta y_com,inf = {s['dycom_inf']:.3f} d")
print(f"heavy fraction in [{s['f_min']:.2e}, {s['f_max']:.4f}]")
print(f"flux_error = {s['flux_error']:.1e}   species_flux_drift = {s['species_flux_drift']:+.2%}")
for length in ("L_flow", "L_seg"):
    print(f"{length} = {s[length]}" + (f": {s[length + '_reason']}" if s[length] is None else " d"))

# %% [markdown]
# ## Along the chute
#
# `sol.profiles` holds one value per mesh column: the layer height h, the depth-averaged
# velocity v_avg and the centres of mass of the two species, whose distance
# Δy_com = y_com,L − y_com,H is positive when the heavy grains lie below the light ones. The
# dashed lines are the fully developed values far downstream (`chutefem.limit`: the state the
# inlet's fluxes tend to).
#
# The inlet's linear velocity profile is not the incline's own. Over the first couple of
# hundred grain diameters the layer thins and speeds up, v_avg overshooting; then it thickens
# slowly towards its far-field depth, which at 25° is deeper and slower than the inlet. Δy_com
# first dips below zero, as heavy grains are carried up into the top layer, then grows
# steadily: at the outlet it has covered little of the way to its far-field value.

# %%
far = chutefem.limit(case)
p = sol.profiles
fig, axes = plt.subplots(1, 3, figsize=(11, 3.2), layout="constrained")
panels = [(p.h, far.h_inf, "h / d"), (p.v_avg, far.v_inf, r"$v_{avg} / \sqrt{gd}$"),
          (p.dycom, far.dycom_inf, r"$\Delta y_{com} / d$")]
for ax, (values, limit, label) in zip(axes, panels):
    ax.plot(p.x, values, "k-", label="FEM")
    ax.axhline(limit, color="C0", ls="--", label="fully developed")
    ax.set_xlabel("x / d")
    ax.set_ylabel(label)
axes[2].legend(loc="center right")
fig.savefig(OUT / "profiles.png", dpi=110)

# %% [markdown]
# ## The heavy fraction in the layer
#
# `sol.fields["f"]` is the nodal heavy fraction on the solver's grid (x, ξ), with ξ = y / h(x)
# the height scaled by the local depth. Mapped back to the physical height y = ξ h(x) (top
# panel), the layer is about 40 times longer than it is thick, so the plot stretches y. The
# contour lines are the paper's: f = 0.2 black, 0.4 dark grey, 0.6 light grey, 0.8 white.
#
# The segregation velocity is inversely proportional to the pressure, which vanishes at the
# free surface, so the sharpest changes are in the top grain diameter or two. The bottom panel
# shows that layer against the depth below the surface, h − y: where the layer thins, over the
# first couple of hundred grain diameters, heavy grains are carried up into it; further down,
# light grains take over the very top while a heavy-rich band forms beneath them.

# %%
STRETCH = 8  # y drawn 8 times larger than x in the top panel
X = np.repeat(sol.x[:, None], len(sol.xi), axis=1)
Y = sol.xi[None, :] * sol.h[:, None]
f = sol.fields["f"]
levels, colours = [0.2, 0.4, 0.6, 0.8], ["black", "0.35", "0.75", "white"]
fig, axes = plt.subplots(2, 1, figsize=(11, 5.5), layout="constrained")
for ax, height in [(axes[0], Y), (axes[1], sol.h[:, None] - Y)]:
    pc = ax.pcolormesh(X, height, f, shading="gouraud", cmap="viridis_r", vmin=0, vmax=1, rasterized=True)
    ax.contour(X, height, f, levels=levels, colors=colours, linewidths=1.0)
    ax.set_xlim(0, case.chute.length)
axes[0].plot(sol.x, sol.h, "k-", lw=0.8)
axes[0].set_aspect(STRETCH)
axes[0].set(title=f"heavy fraction f, y stretched {STRETCH}x", ylabel="y / d")
axes[1].set(ylim=(2.0, 0.0), title="the top 2 d", xlabel="x / d", ylabel="depth h - y / d")
fig.colorbar(pc, ax=axes, label="f", shrink=0.8)
fig.savefig(OUT / "f_field.png", dpi=110)

# %% [markdown]
# ## The fully developed limit
#
# Far downstream every x-derivative vanishes and the state is known exactly: a uniform inertial
# number I* set by the inclination, and a heavy fraction in equilibrium between segregation
# (downwards) and diffusion (upwards) at every depth. `chutefem.limit` computes it by shooting
# from the fluxes; the outlet profiles of the solution are compared with it below. The velocity
# profile is close to its developed shape; the concentration has barely started towards its
# equilibrium, heavy-rich at the base and free of heavy grains near the surface.

# %%
print(f"I* = {far.I_star:.4f}, u at the surface {far.u_surface:.3f}, f at the base {far.f_base:.4f}")
xi = np.linspace(0.0, 1.0, 201)
y_out = xi * sol.h[-1]
fig, axes = plt.subplots(1, 2, figsize=(8, 3.5), layout="constrained", sharey=True)
axes[0].plot(sol.field_at("u", case.chute.length, xi), y_out, "k-", label=f"FEM at x = {case.chute.length:g} d")
axes[0].plot(far.profiles["u"], far.profiles["y"], "C0--", label="fully developed")
axes[1].plot(sol.field_at("f", case.chute.length, xi), y_out, "k-")
axes[1].plot(far.profiles["f"], far.profiles["y"], "C0--")
axes[0].set_xlabel(r"u / $\sqrt{gd}$")
axes[1].set_xlabel("f")
axes[0].set_ylabel("y / d")
axes[0].legend()
fig.savefig(OUT / "outlet_profiles.png", dpi=110)

# %% [markdown]
# ## Where to go from here
#
# `sol.write("runs/my_run")` writes the run folder that `chutefem run` writes (summary.json,
# profiles.csv, the fields for ParaView); [the Python API](../api.md) lists everything a
# `Solution` holds. The other demos [sweep the inclination and the density ratio](sweep.md),
# [differentiate and fit the model](sensitivities.md), and [set the FEM against the marching
# solver](fem_vs_marching.md).
