# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Sensitivities and calibration
#
# Two of the model's constants are not given by the paper: the drag coefficient c of the
# segregation velocity and the stress anisotropy a. Which outputs does a parameter move, and
# can it be measured from profiles? This demo computes the exact derivatives of the outlet
# quantities of the default case with respect to four parameters, checks one of them against a
# finite difference of two solves, and then fits c to synthetic noisy measurements made with the
# model itself, with its standard error.
#
# The derivatives come from the converged Newton solve: one linear solve with the Jacobian the
# solver already holds per parameter (or per output, whichever is fewer), exact for the discrete
# problem ([Sensitivities and calibration](../sensitivity.md) says how). The script writes its
# figures and the synthetic data into `runs/demos/sensitivities/`.

# %%
import csv
import os
from pathlib import Path

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))  # Agg as a script, the notebook's own backend when rendered
import matplotlib.pyplot as plt
import numpy as np

import chutefem
from chutefem.parameters import with_values

# the test suite's switch: a short chute on a coarse mesh, only to check that the demo runs
SMALL = os.environ.get("CHUTEFEM_DEMO_SIZE") == "small"
SIZE = ["chute.length=300", "numerics.nx=40", "numerics.nxi=16"] if SMALL else []
OUT = Path("runs/demos/sensitivities")
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## Exact derivatives
#
# `chutefem.sensitivities` solves the case and differentiates h, v_avg and the centres of mass
# at the stations x = 0.1 L, 0.25 L, 0.5 L and L with respect to the parameters asked for: here
# the drag coefficient c, the density ratio r, the inclination θ (per degree) and the inlet's
# mean velocity U.

# %%
case = chutefem.load_case("cases/default.yaml", SIZE)
L = case.chute.length
WRT = ["material.c", "material.density_ratio", "chute.theta_deg", "inlet.velocity.mean"]
sens = chutefem.sensitivities(case, WRT)
solve, d = sens.cost["solve"], sens.cost["derivatives"]
print(f"the solve: {solve['newton_iterations']} Newton iterations, {solve['wall_s']:.1f} s")
print(f"the derivatives ({sens.mode} mode): {d['solves'] + d['transposed_solves']} linear solves, "
      f"{d['krylov_iterations']} GMRES iterations, {d['wall_s']:.2f} s (+ {d['compile_s']:.1f} s compiling "
      "their forms, once)")
print(f"{'parameter':<24}{'value':>8}{'dh/dp':>12}{'dv_avg/dp':>12}{'dDy_com/dp':>12}")
for key in WRT:
    d = [sens.derivative(q, key) for q in ("h", "v_avg", "dycom")]
    print(f"{key:<24}{sens.parameters[key]:>8.3g}" + "".join(f"{v:>12.4g}" for v in d))

# %% [markdown]
# Per unit of each parameter the numbers are hard to compare; scaled to a change of 1 % of the
# parameter they show which ones matter (the plot's scale is logarithmic away from zero). The
# inclination dominates everything: 1 % of it, a quarter of a degree, moves h(L) by almost a
# grain diameter. The inlet's mean velocity comes next. The segregation closures c and r move
# Δy_com by hundredths of a grain diameter per per cent, and h and v_avg by far less: they
# reach the flow only through the density profile, as far as segregation has got. The
# sensitivities grow along the chute as the changes accumulate.

# %%
stations = sorted({row["x"] for row in sens.rows})
fig, axes = plt.subplots(1, 3, figsize=(12, 3.4), layout="constrained")
labels = {"h": "h / d", "v_avg": r"$v_{avg} / \sqrt{gd}$", "dycom": r"$\Delta y_{com}$ / d"}
for ax, (quantity, label) in zip(axes, labels.items()):
    for key in WRT:
        per_percent = [0.01 * sens.parameters[key] * sens.derivative(quantity, key, x) for x in stations]
        ax.plot(stations, per_percent, "o-", label=key)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set(xlabel="x / d", title=f"change of {label} per 1 % of p")
axes[0].legend(fontsize=8)
fig.savefig(OUT / "sensitivities.png", dpi=110)

# %% [markdown]
# ## Checked against a finite difference
#
# The derivative of the outlet Δy_com with respect to θ, against the central difference of two
# independent solves at θ ± δ. With δ = 10⁻⁵ θ the truncation error of the difference and the
# noise of the two solves are both about 10⁻⁷ relative, so the two should agree to that.

# %%
theta = case.chute.theta_deg
delta = 1e-5 * theta
up = chutefem.solve(with_values(case, {"chute.theta_deg": theta + delta}))
down = chutefem.solve(with_values(case, {"chute.theta_deg": theta - delta}))
fd = (up.summary["dycom_outlet"] - down.summary["dycom_outlet"]) / (2 * delta)
exact = sens.derivative("dycom", "chute.theta_deg")
print(f"dDy_com(L)/dtheta: exact {exact:.8g}, central difference {fd:.8g} per degree; "
      f"relative difference {abs(fd / exact - 1):.1e}")

# %% [markdown]
# ## Fitting c to measured profiles
#
# The data: Δy_com and h at 20 stations along the chute, made by the model itself with
# c = 1 (the "truth"), plus Gaussian noise of standard deviation 0.05 d on Δy_com and 0.01 d
# on h, written in the CSV layout `chutefem calibrate` reads (`quantity,x,value,sigma`).

# %%
C_TRUE, NOISE = 1.0, {"dycom": 0.05, "h": 0.01}
truth = chutefem.solve(with_values(case, {"material.c": C_TRUE}))
x_data = np.linspace(0.05, 1.0, 20) * L
rng = np.random.default_rng(seed=2)
rows = [(q, x, v + rng.normal(0.0, sigma), sigma) for q, sigma in NOISE.items()
        for x, v in zip(x_data, truth.profile(q, x_data))]
data = OUT / "data.csv"
with open(data, "w", newline="") as table:
    csv.writer(table).writerows([("quantity", "x", "value", "sigma"), *rows])
print(f"{len(rows)} data points in {data}")

# %% [markdown]
# `chutefem.calibrate` fits c by bounded least squares (scipy's trust-region reflective
# method), starting from the case's c = 3, with the exact derivatives as the Jacobian: every
# evaluation is a Newton solve warm-started from the last one. The standard error comes from the
# Gauss–Newton covariance scaled by the data's sigma: the truth should lie within one standard
# error of the fit about two times in three, within two 19 times in 20.

# %%
fit = chutefem.calibrate(case, data, ["material.c"])
c_fit, c_err = fit["fitted"]["material.c"], fit["stderr"]["material.c"]
print(f"c = {c_fit:.4f} +- {c_err:.4f} (truth {C_TRUE}, {abs(c_fit - C_TRUE) / c_err:.2f} standard errors away); "
      f"from c = {fit['initial']['material.c']:g}")
print(f"reduced chi^2 {fit['chi2_reduced']:.2f}, {fit['evaluations']} evaluations, {fit['newton_iterations']} Newton "
      f"iterations, {fit['wall_time_s']:.1f} s, converged: {fit['converged']}")

# %% [markdown]
# The data against the model before and after the fit: at c = 3 the grains segregate about
# three times more slowly than the data say; the fitted model runs through the points.

# %%
fitted = chutefem.solve(with_values(case, {"material.c": c_fit}))
initial = chutefem.solve(case)
fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), layout="constrained")
for ax, quantity in zip(axes, ("dycom", "h")):
    points = [(x, v, s) for q, x, v, s in rows if q == quantity]
    ax.errorbar(*zip(*points), fmt="k.", label="data")
    ax.plot(initial.profiles.x, initial.profile(quantity), "C1--", label=f"c = {case.material.c:g} (initial)")
    ax.plot(fitted.profiles.x, fitted.profile(quantity), "C0-", label=f"c = {c_fit:.3f} (fitted)")
    ax.set(xlabel="x / d", ylabel=labels[quantity])
axes[0].legend()
fig.savefig(OUT / "calibration.png", dpi=110)
