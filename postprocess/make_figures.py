"""Run the paper's sweeps (resumable) and regenerate every figure into runs/figures/.

    python postprocess/make_figures.py [--jobs N] [--no-run] [--only NAME ...] [--out DIR]

Sweeps: cases/paper/*.yaml, one per figure or group of figures (each file names its figure
and says what differs from the paper). ``chutefem sweep`` skips finished points, so a
rerun only solves what is missing (or failed before). ``--no-run`` only plots what exists;
a figure whose runs are missing is skipped with a note, never faked.

Outputs (PNG, matplotlib Agg) in runs/figures/, named after the paper's figure labels, and
``measurements.json`` / ``measurements.md`` with the numbers the figures show (f = 0.8
onset, L_flow(theta), v_avg maxima, y_com saturation, L_seg); the same numbers go to
docs/results/paper_measurements.md (``--table FILE`` elsewhere) for docs/paper-figures.md. If ParaView's ``pvpython`` or
``pvbatch`` is installed, a field rendering of the default case is added
(postprocess/paraview_screenshot.py, under xvfb-run when there is no display).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

from chutefem.provenance import table_note
from chutefem.runs.overview import CONTOURS, f_colormap
from chutefem.runs.overview import load_run as read_folder

# what the tables' figures depend on (the paper sweeps' measurements): tests/test_results_current.py
# fails when one of these changed after the table was written ("@case": benchmarks/results_manifest.py)
MEASURES = (
    "@case", "chutefem/fem", "chutefem/marching", "chutefem/runs",
)

PAPER = ROOT / "cases" / "paper"
# sweep files in the order they are run (cheap first)
SWEEPS = [
    "rho2_theta25_29", "with_without_coupled", "with_without_segregation", "slip_theta29",
    "slip_theta29_long", "mono_theta_sweep", "rho2_theta_fT_grid", "theta29_rho_fT_grid",
    "ycom_vavg_rho", "ycom_vavg_fT", "fdf_rho_theta29", "fdf_theta_rho2", "fdf_theta31_rho2",
]
GREEN, BLUE = "#2ca02c", "#1f77b4"


# ----------------------------------------------------------------------------- data access
class Sweep:
    """The points of one sweep file and their run folders (``runs/sweeps/<name>/<point>``)."""

    def __init__(self, stem: str, runs: Path):
        from chutefem.runs.sweep import load_sweep

        spec, _, _, points = load_sweep(PAPER / f"{stem}.yaml")
        self.name, self.folder = spec.name, runs / "sweeps" / spec.name
        self.points = [(name, assignment) for name, assignment, _ in points]

    def find(self, **match) -> Path | None:
        """The run folder of the point whose grid values match (key = last part of the path)."""
        for name, assignment in self.points:
            short = {k.split(".")[-1]: v for k, v in assignment.items()}
            if all(math.isclose(float(short[k]), float(v)) for k, v in match.items()):
                folder = self.folder / name
                return folder if (folder / "summary.json").is_file() else None
        raise KeyError(f"{self.name}: no grid point with {match}")

    def summary(self, **match) -> dict | None:
        from chutefem.runs.folder import read_summary

        folder = self.find(**match)
        return read_summary(folder) if folder else None


def load_run(folder: Path | None):
    if folder is None:
        return None
    return read_folder(folder)


class Missing(Exception):
    pass


def need(*runs):
    if any(r is None for r in runs):
        raise Missing("runs missing (sweep not run or points failed)")


# ----------------------------------------------------------------------------- measurements
def first_x_reaching(fields, level: float) -> float | None:
    """First x where the f = ``level`` contour appears (linear interpolation in x).

    Above the inlet's largest f (e.g. 0.8 for a well-mixed 0.5): the first x where the
    maximum over the depth reaches ``level``; at or below the inlet's smallest f (e.g. 0.2,
    0.4): the first x where the minimum over the depth falls to ``level``; in between the
    contour is present at the inlet (x = 0).
    """
    x, f = fields["x"], fields["f"]
    if level > f[0].max():
        g = f.max(axis=1) - level
    elif level < f[0].min():
        g = level - f.min(axis=1)
    else:
        return float(x[0])
    idx = np.nonzero(g >= 0)[0]
    if idx.size == 0:
        return None
    i = idx[0]
    if i == 0:
        return float(x[0])
    return float(x[i - 1] + (0.0 - g[i - 1]) / (g[i] - g[i - 1]) * (x[i] - x[i - 1]))


def saturation_x(x, y, frac=0.95) -> float | None:
    """First x where y - y(0) reaches frac of (y(L) - y(0)), i.e. against the run's own end value."""
    dy = y - y[0]
    total = dy[-1]
    if total == 0:
        return None
    idx = np.nonzero(dy / total >= frac)[0]
    return float(x[idx[0]]) if idx.size else None


def settling_x(x, y, frac=0.05) -> float | None:
    """Last x where y is farther from its end value y(L) than frac of its total excursion
    (max - min): the distance after which a (possibly non-monotone) curve stays put."""
    band = frac * (np.max(y) - np.min(y))
    if band == 0:
        return None
    out = np.nonzero(np.abs(y - y[-1]) > band)[0]
    return float(x[out[-1] + 1]) if out.size and out[-1] + 1 < len(x) else (float(x[0]) if not out.size else None)


def vavg_peak(prof) -> dict:
    x, v = prof["x"], prof["v_avg"]
    i = int(np.argmax(v))
    interior = 0 < i < len(v) - 1
    return {"x_max": float(x[i]), "v_max": float(v[i]), "v_outlet": float(v[-1]),
            "overshoot": float(v[i] - v[-1]), "interior_max": bool(interior and v[i] - v[-1] > 1e-6)}


# ----------------------------------------------------------------------------- figure helpers
def save(fig, out: Path, name: str, made: list):
    path = out / f"{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    made.append(path)
    print(f"  wrote {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")


def colormap_grid(runs2d, row_labels, col_labels, row_title, col_title, suptitle):
    nr, nc = len(row_labels), len(col_labels)
    fig, axes = plt.subplots(nr, nc, figsize=(3.2 * nc + 1.0, 1.55 * nr + 1.2), sharex=True, sharey=True,
                             squeeze=False)
    pc = None
    for i in range(nr):
        for j in range(nc):
            ax, run = axes[i, j], runs2d[i][j]
            if run is None:
                ax.text(0.5, 0.5, "missing", ha="center", va="center", transform=ax.transAxes)
                continue
            pc = f_colormap(ax, run["fields"], colorbar=False)
            ax.set_xlabel("" if i < nr - 1 else "x / d")
            ax.set_ylabel(f"{row_title} = {row_labels[i]}\ny / h" if j == 0 else "")
            if i == 0:
                ax.set_title(f"{col_title} = {col_labels[j]}", fontsize=10)
    fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout(rect=(0, 0, 0.93, 1))
    if pc is not None:
        cax = fig.add_axes((0.945, 0.15, 0.012, 0.7))
        fig.colorbar(pc, cax=cax, label="$f_H$")
    return fig


def mark_onset(ax, x0, label):
    if x0 is not None:
        ax.axvline(x0, color="red", lw=0.8, ls=":")
        ax.text(x0, 0.5, f" {label} ", color="red", fontsize=8, ha="left", va="center",
                transform=ax.get_xaxis_transform(), bbox=dict(fc="white", ec="none", alpha=0.7, pad=1))


def profiles_at(run, stations, key):
    """(x_station, y, value) for each station: nearest mesh column."""
    fl = run["fields"]
    out = []
    for xs in stations:
        i = int(np.argmin(abs(fl["x"] - xs)))
        y = fl["xi"] * fl["h"][i]
        out.append((float(fl["x"][i]), y, fl[key][i]))
    return out


# ----------------------------------------------------------------------------- the figures
def fig_mono(S, out, made, meas):
    mono = S["mono_theta_sweep"]
    thetas = [26.0, 27.0, 28.0, 29.0, 30.0, 31.0, 32.0]
    runs = {t: load_run(mono.find(theta_deg=t)) for t in thetas}
    r29 = runs[29.0]
    need(r29)
    # fig:rho_1.0_theta_25 -- u profiles and v_avg at 29 deg
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for xs, y, u in profiles_at(r29, [0, 100, 300, 600, 1000, 2000, 5000, 10000], "u"):
        a.plot(u, y, label=f"x = {xs:.0f}")
    a.set_xlabel(r"$v_x / \sqrt{gd}$")
    a.set_ylabel("y / d")
    a.legend(fontsize=8)
    a.set_title(r"(a) $\theta$ = 29$^\circ$, monodisperse")
    p = r29["prof"]
    b.plot(p["x"], p["v_avg"], "k-")
    b.axhline(r29["summary"]["v_inf"], color="0.6", ls="--", lw=0.8, label=r"$v_\infty$ (Bagnold)")
    if r29["summary"].get("L_flow"):
        b.axvline(r29["summary"]["L_flow"], color="r", ls=":", label=f"L_flow = {r29['summary']['L_flow']:.0f}")
    b.set_xlabel("x / d")
    b.set_ylabel(r"$v_{x,avg} / \sqrt{gd}$")
    b.legend(fontsize=8)
    b.set_title("(b)")
    fig.suptitle("fig:rho_1.0_theta_25 (model only; idealised linear inlet, mean 5, h0 = 25)", fontsize=9)
    fig.tight_layout()
    save(fig, out, "fig_rho_1.0_theta_25", made)
    # fig:long_chute_h_25d_v0_5 -- v_avg(x), h(x), L_flow(theta)
    fig = plt.figure(figsize=(12, 5))
    a = fig.add_subplot(2, 2, 1)
    b = fig.add_subplot(2, 2, 3, sharex=a)
    c = fig.add_subplot(1, 2, 2)
    lf = {}
    for t in thetas:
        r = runs[t]
        if r is None:
            continue
        a.plot(r["prof"]["x"], r["prof"]["v_avg"], label=f"{t:g}$^\\circ$")
        b.plot(r["prof"]["x"], r["prof"]["h"])
        lf[t] = r["summary"].get("L_flow")
    a.set_ylabel(r"$v_{x,avg}$")
    a.legend(fontsize=7, ncol=4)
    a.set_title("(a)", loc="left")
    b.set_ylabel("h / d")
    b.set_xlabel("x / d")
    b.set_title("(b)", loc="left")
    tt = [t for t in lf if lf[t] is not None]
    c.plot(tt, [lf[t] for t in tt], "ko-")
    c.set_xlabel(r"$\theta$ (deg)")
    c.set_ylabel(r"$L_{flow} / d$")
    c.set_title("(c)", loc="left")
    fig.suptitle("fig:long_chute_h_25d_v0_5 (h0 = 25, linear inlet with mean 5)", fontsize=9)
    fig.tight_layout()
    save(fig, out, "fig_long_chute_h_25d_v0_5", made)
    meas["L_flow_vs_theta"] = {f"{t:g}": lf[t] for t in lf}
    meas["vavg_peak_mono29"] = vavg_peak(r29["prof"])
    r25 = load_run(mono.find(theta_deg=25.0))
    if r25 is not None:
        meas["L_flow_theta25"] = r25["summary"].get("L_flow")
        meas["L_flow_theta25_reason"] = r25["summary"].get("L_flow_reason")


def fig_default(S, out, made, meas):
    sw = S["rho2_theta25_29"]
    r25, r29 = load_run(sw.find(theta_deg=25.0)), load_run(sw.find(theta_deg=29.0))
    need(r25, r29)
    stations = [0, 100, 250, 500, 750, 1000]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for (xs, y, f), (_, _, u) in zip(profiles_at(r25, stations, "f"), profiles_at(r25, stations, "u")):
        a.plot(f, y, label=f"x = {xs:.0f}")
        b.plot(u, y, label=f"x = {xs:.0f}")
    a.set_xlabel("$f_H$")
    a.set_ylabel("y / d")
    a.legend(fontsize=8)
    a.set_title("(a)", loc="left")
    b.set_xlabel(r"$v_x / \sqrt{gd}$")
    b.set_ylabel("y / d")
    b.set_title("(b)", loc="left")
    fig.suptitle(r"fig:rho_2_theta_25: r = 2, $f_T$ = 0.5 (well mixed), $\theta$ = 25$^\circ$ (model only)", fontsize=9)
    fig.tight_layout()
    save(fig, out, "fig_rho_2_theta_25", made)

    fig, ax = plt.subplots(figsize=(10, 3.2))
    f_colormap(ax, r25["fields"],
               title=r"fig:colormaps_25 (b): continuum model, r = 2, $f_T$ = 0.5, $\theta$ = 25$^\circ$")
    fig.tight_layout()
    save(fig, out, "fig_colormaps_25", made)

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, r, t in zip(axes, (r25, r29), (25, 29)):
        p = r["prof"]
        ax.plot(p["x"], p["ycom_H"], color=GREEN, label="heavy")
        ax.plot(p["x"], p["ycom_L"], color=BLUE, label="light")
        ax.set_xlabel("x / d")
        ax.set_title(f"({'ab'[t == 29]}) $\\theta$ = {t}$^\\circ$", loc="left")
    axes[0].set_ylabel("$y_{com} / d$")
    axes[0].legend()
    fig.suptitle("fig:rho_2_theta_25_ycom: r = 2, f_T = 0.5 (model only)", fontsize=9)
    fig.tight_layout()
    save(fig, out, "fig_rho_2_theta_25_ycom", made)
    meas["default_dycom_outlet"] = {"25": r25["summary"]["dycom_outlet"], "29": r29["summary"]["dycom_outlet"]}


def fig_grids(S, out, made, meas):
    sw = S["theta29_rho_fT_grid"]
    rhos, fts = [1.1, 1.5, 1.9, 2.3, 2.7], [0.1, 0.3, 0.5, 0.7]
    runs = [[load_run(sw.find(density_ratio=r, value=f)) for f in fts] for r in rhos]
    if any(r is not None for row in runs for r in row):
        fig = colormap_grid(runs, rhos, fts, "r", "$f_T$",
                            r"fig:theta_29_rho_fl_effect: $f_H$ at $\theta$ = 29$^\circ$, 0 <= x <= 1000 d "
                            "(idealised inlet: linear, mean 5, well mixed)")
        save(fig, out, "fig_theta_29_rho_fl_effect", made)
        meas["theta29_grid_f_max"] = {f"r{r:g}_fT{f:g}": (runs[i][j]["summary"]["f_max"] if runs[i][j] else None)
                                      for i, r in enumerate(rhos) for j, f in enumerate(fts)}
    sw = S["rho2_theta_fT_grid"]
    thetas = [25.0, 29.0, 31.0]
    runs = [[load_run(sw.find(theta_deg=t, value=f)) for f in fts] for t in thetas]
    if any(r is not None for row in runs for r in row):
        fig = colormap_grid(runs, [f"{t:g}" for t in thetas], fts, r"$\theta$", "$f_T$",
                            r"fig:theta_fl_effect_rho_2: $f_H$ for r = 2, 0 <= x <= 1000 d "
                            "(idealised inlet at every angle)")
        save(fig, out, "fig_theta_fl_effect_rho_2", made)


def fig_slip(S, out, made, meas):
    sw = S["slip_theta29"]
    runs = [load_run(sw.find(slip_fraction=s)) for s in (0.05, 0.30)]
    longsw = S["slip_theta29_long"]
    longs = [load_run(longsw.find(slip_fraction=s)) for s in (0.05, 0.30)]
    res = {}
    for tag, rr in (("fem_L10000", runs), ("marching_L20000", longs)):
        for s, r in zip((0.05, 0.30), rr):
            if r is not None:
                res[f"{tag}_slip{s:g}"] = {f"f{lv:g}": first_x_reaching(r["fields"], lv) for lv in CONTOURS}
                res[f"{tag}_slip{s:g}"]["f_max"] = float(r["fields"]["f"].max())
    meas["slip_contour_onset"] = res
    for tag, rr, name in (("FEM, L = 10000 d", runs, "fig_theta_fl_effect_rho_2_slip"),
                          ("marching cross-check, L = 20000 d", longs, "fig_theta_fl_effect_rho_2_slip_long")):
        if all(r is None for r in rr):
            continue
        fig, axes = plt.subplots(2, 1, figsize=(10, 5.6), sharex=True)
        for ax, s, r, lab in zip(axes, (0.05, 0.30), rr, "ab"):
            if r is None:
                ax.text(0.5, 0.5, "missing", transform=ax.transAxes)
                continue
            x08 = first_x_reaching(r["fields"], 0.8)
            f_colormap(ax, r["fields"], title=f"({lab}) basal slip {100 * s:.0f} % of the inlet free-surface velocity; "
                       + (f"f = 0.8 first at x = {x08:.0f} d" if x08 is not None else "f < 0.8 everywhere"))
            mark_onset(ax, x08, "f=0.8")
        fig.suptitle(r"fig:theta_fl_effect_rho_2_slip: uniform shear 0.4, r = 2, $f_T$ = 0.5, $\theta$ = 29$^\circ$ "
                     f"({tag})", fontsize=9)
        fig.tight_layout()
        save(fig, out, name, made)


def fig_ycom_vavg(S, out, made, meas):
    a_sw, b_sw = S["ycom_vavg_rho"], S["ycom_vavg_fT"]
    ra = {r: load_run(a_sw.find(density_ratio=r)) for r in (1.1, 1.5, 2.7)}
    rb = {f: load_run(b_sw.find(value=f)) for f in (0.3, 0.5, 0.7)}
    if all(v is None for v in list(ra.values()) + list(rb.values())):
        raise Missing("ycom_vavg sweeps missing")
    ls = ["-.", "--", "-"]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    peaks, sat = {}, {}
    for col, (runs, lab) in enumerate(((ra, "r"), (rb, "$f_T$"))):
        for (k, r), style in zip(runs.items(), ls):
            if r is None:
                continue
            p = r["prof"]
            axes[0, col].plot(p["x"], p["ycom_H"], color=GREEN, ls=style, label=f"{lab} = {k:g} heavy")
            axes[0, col].plot(p["x"], p["ycom_L"], color=BLUE, ls=style, label=f"{lab} = {k:g} light")
            axes[1, col].plot(p["x"], p["v_avg"], color="k", ls=style, label=f"{lab} = {k:g}")
            key = f"r{k:g}" if col == 0 else f"r1.9_fT{k:g}"
            peaks[key] = vavg_peak(p)
            sm = r["summary"]
            sat[key] = {"L_seg_95pct_dycom": sm.get("L_seg"), "L_seg_reason": sm.get("L_seg_reason"),
                        "L_seg_basis": sm.get("L_seg_basis"),
                        "x_settle_ycom_H_5pct": settling_x(p["x"], p["ycom_H"]),
                        "x_settle_ycom_L_5pct": settling_x(p["x"], p["ycom_L"]),
                        "x_settle_dycom_5pct": settling_x(p["x"], p["dycom"]),
                        "dycom_outlet": sm.get("dycom_outlet"), "dycom_inf": sm.get("dycom_inf")}
    axes[0, 0].set_title(r"(a) $f_T$ = 0.5, $\theta$ = 29$^\circ$", loc="left")
    axes[0, 1].set_title(r"(b) r = 1.9, $\theta$ = 29$^\circ$", loc="left")
    axes[1, 0].set_title("(c)", loc="left")
    axes[1, 1].set_title("(d)", loc="left")
    for ax in axes[0]:
        ax.set_ylabel("$y_{com} / d$")
        ax.legend(fontsize=7, ncol=2)
    for ax in axes[1]:
        ax.set_ylabel(r"$v_{x,avg} / \sqrt{gd}$")
        ax.set_xlabel("x / d")
        ax.legend(fontsize=8)
    for k, r in ra.items():
        if r is not None and peaks[f"r{k:g}"]["interior_max"]:
            pk = peaks[f"r{k:g}"]
            axes[1, 0].plot(pk["x_max"], pk["v_max"], "ro", ms=4)
    fig.suptitle("fig:ycom_vavg_theory (L = 20000 d: with c = 3 segregation develops ~10x more slowly "
                 "than in the paper)",
                 fontsize=9)
    fig.tight_layout()
    save(fig, out, "fig_ycom_vavg_theory", made)
    # a zoom on the v_avg maximum
    fig, ax = plt.subplots(figsize=(7, 4))
    for (k, r), style in zip(ra.items(), ls):
        if r is not None:
            ax.plot(r["prof"]["x"], r["prof"]["v_avg"] - r["prof"]["v_avg"][-1], color="k", ls=style,
                    label=f"r = {k:g}")
    ax.axhline(0, color="0.7", lw=0.6)
    ax.set_xlim(0, 8000)
    ax.set_ylim(-0.6, 0.3)
    ax.set_xlabel("x / d")
    ax.set_ylabel(r"$v_{x,avg}(x) - v_{x,avg}(L)$")
    ax.legend()
    ax.set_title(r"fig:ycom_vavg_theory (c), zoom: the v_avg overshoot, $f_T$ = 0.5, $\theta$ = 29$^\circ$", fontsize=9)
    fig.tight_layout()
    save(fig, out, "fig_ycom_vavg_theory_vavg_zoom", made)
    meas["vavg_peak"] = peaks
    meas["ycom_saturation"] = sat


def fig_fdf(S, out, made, meas):
    a_sw, mono = S["fdf_rho_theta29"], S["mono_theta_sweep"]
    b_sws = {25.0: S["fdf_theta_rho2"], 27.0: S["fdf_theta_rho2"], 29.0: S["fdf_theta_rho2"],
             31.0: S["fdf_theta31_rho2"]}
    rhos, fts, thetas = [1.1, 1.5, 1.9, 2.3, 2.7], [0.3, 0.5, 0.7], [25.0, 27.0, 29.0, 31.0]
    marks = {0.3: "s-", 0.5: "o-", 0.7: "^-"}
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    tab_a, tab_b, reasons, est_a, est_b = {}, {}, {}, [], []
    def series(values, summary_of, key, reason_key, table, est):
        """L_seg along one axis: points reached, table entries, reasons, estimated-far-field marks."""
        xs, ys = [], []
        for v in values:
            sm = summary_of(v)
            val = sm.get("L_seg") if sm else None
            table[key(v)] = val
            if sm and val is None:
                reasons[reason_key(v)] = sm.get("L_seg_reason")
            if val is not None:
                xs.append(v)
                ys.append(val)
                if "estimate" in (sm.get("L_seg_basis") or ""):
                    est.append((v, val))
        return xs, ys

    for f in fts:  # the lambdas bind f as a default: series() calls them while f is current anyway
        a.plot(*series(rhos, lambda r, f=f: a_sw.summary(density_ratio=r, value=f),
                       lambda r, f=f: f"r{r:g}_fT{f:g}", lambda r, f=f: f"theta29_r{r:g}_fT{f:g}", tab_a, est_a),
               marks[f], label=f"$f_T$ = {f:g}")
        b.plot(*series(thetas, lambda t, f=f: b_sws[t].summary(theta_deg=t, value=f),
                       lambda t, f=f: f"theta{t:g}_fT{f:g}", lambda t, f=f: f"r2_theta{t:g}_fT{f:g}", tab_b, est_b),
               marks[f], label=f"$f_T$ = {f:g}")
    for ax, est in ((a, est_a), (b, est_b)):
        if est:
            ax.plot(*zip(*est), "o", ms=11, mfc="none", mec="0.4", ls="none",
                    label=r"$\Delta y_{com,\infty}$ estimated from the outlet heavy flux")
    stars = {}
    for t in thetas:
        sm = mono.summary(theta_deg=t)
        if sm and sm.get("L_flow") is not None:
            stars[t] = sm["L_flow"]
    if 29.0 in stars:
        a.plot([1.0], [stars[29.0]], "k*", ms=12, label="$L_{flow}$ (r = 1)")
    b.plot(list(stars), list(stars.values()), "k*", ms=12, ls="none", label="$L_{flow}$ (monodisperse)")
    a.set_xlabel("r")
    a.set_ylabel("$L_{seg} / d$")
    a.set_title(r"(a) $\theta$ = 29$^\circ$", loc="left")
    a.legend(fontsize=8)
    b.set_xlabel(r"$\theta$ (deg)")
    b.set_ylabel("$L_{seg} / d$")
    b.set_title("(b) r = 2", loc="left")
    b.legend(fontsize=8)
    for ax in (a, b):
        ax.set_ylim(bottom=0)
    fig.suptitle("fig:FDF_segregation (L = 40000 d chosen to saturate, nx = 400; c = 3, idealised inlet)", fontsize=9)
    fig.tight_layout()
    save(fig, out, "fig_FDF_segregation", made)
    meas["L_seg_vs_r_theta29"] = tab_a
    meas["L_seg_vs_theta_r2"] = tab_b
    meas["L_flow_stars"] = {f"{t:g}": v for t, v in stars.items()}
    meas["L_seg_not_reached"] = reasons
    meas["L_seg_estimated_far_field"] = {"vs_r": est_a, "vs_theta": est_b}


def _ww(r):
    if r is None:
        return None
    sm, p = r["summary"], r["prof"]
    i500 = int(np.argmin(abs(p["x"] - 500.0)))
    return {"dycom_outlet": sm["dycom_outlet"], "h_outlet": sm["h_outlet"],
            "dycom_over_h_outlet": sm["dycom_outlet"] / sm["h_outlet"], "dycom_x500": float(p["dycom"][i500]),
            "f_max": sm["f_max"], "x_f0.8": first_x_reaching(r["fields"], 0.8)}


def fig_with_without(S, out, made, meas):
    co, se = S["with_without_coupled"], S["with_without_segregation"]
    res = {}
    for t, name in ((25.0, "fig_with_without_evolution_theta25"), (31.0, "fig_with_without_evolution")):
        rc, rs = load_run(co.find(theta_deg=t)), load_run(se.find(theta_deg=t))
        if rc is None and rs is None:
            continue
        fig, axes = plt.subplots(2, 1, figsize=(10, 5.6), sharex=True)
        for ax, r, lab in zip(axes, (rc, rs), ("(a) with intercoupling (coupled u, f, h)",
                                              "(b) without: f on the fully developed flow")):
            if r is None:
                ax.text(0.5, 0.5, "missing", transform=ax.transAxes)
                continue
            dycom = r["summary"]["dycom_outlet"]
            f_colormap(ax, r["fields"], title=f"{lab}; " + r"$\Delta y_{com}(L)$ = " + f"{dycom:.2f} d")
        fig.suptitle(f"{name.removeprefix('fig_')}: r = 2, $f_T$ = 0.5, $\\theta$ = {t:g}$^\\circ$, L = 1000 d",
                     fontsize=9)
        fig.tight_layout()
        save(fig, out, name, made)
        res[f"{t:g}"] = {
            "coupled": _ww(rc), "fully_developed": _ww(rs),
        }
        if rc and rs:  # max |f_coupled - f_fd| on the common (x, xi) grid
            fc, fs = rc["fields"]["f"], rs["fields"]["f"]
            if fc.shape == fs.shape:
                diff = np.abs(fc - fs)
                x = rc["fields"]["x"]
                res[f"{t:g}"]["max_abs_df"] = float(diff.max())
                if (x > 500).any():
                    res[f"{t:g}"]["max_abs_df_x_gt_500"] = float(diff[x > 500].max())
    meas["with_without"] = res


def paraview_shot(S, out, made, meas):
    exe = shutil.which("pvpython") or shutil.which("pvbatch")
    if exe is None:
        print("  ParaView (pvpython/pvbatch) not installed: no field rendering")
        return
    shots = [(S["rho2_theta25_29"].find(theta_deg=25.0), "paraview_f_rho2_theta25.png", []),
             (S["mono_theta_sweep"].find(theta_deg=29.0), "paraview_u_mono_theta29.png", ["--size", "1600", "420"])]
    for folder, name, extra in shots:
        if folder is None:
            print(f"  {name}: run missing")
            continue
        png = out / name
        cmd = [exe, str(HERE / "paraview_screenshot.py"), str(folder), "--out", str(png), *extra]
        if not os.environ.get("DISPLAY") and shutil.which("xvfb-run"):
            cmd = ["xvfb-run", "-a", "-s", "-screen 0 1920x1080x24"] + cmd
        for _attempt in range(3):  # under xvfb-run ParaView 5.11 sometimes aborts creating its X window
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
            if res.returncode == 0 and png.is_file():
                break
        if res.returncode == 0 and png.is_file():
            made.append(png)
            print(f"  wrote {png}")
            record = json.loads([ln for ln in res.stdout.splitlines() if ln.startswith("{")][-1])
            record["png"] = name  # the file's name: a committed table carries no machine path
            meas.setdefault("paraview", {})[name] = record
        else:
            print(f"  ParaView screenshot failed (exit {res.returncode}): {res.stderr[-500:]}")


FIGURES = {"mono": fig_mono, "default": fig_default, "grids": fig_grids, "slip": fig_slip,
           "ycom_vavg": fig_ycom_vavg, "fdf": fig_fdf, "with_without": fig_with_without,
           "paraview": paraview_shot}


def run_sweeps(jobs: int) -> dict:
    status = {}
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    for stem in SWEEPS:
        print(f"sweep {stem} (-j {jobs})", flush=True)
        sweep = [sys.executable, "-m", "chutefem.cli", "sweep", str(PAPER / f"{stem}.yaml"), "-j", str(jobs),
                 "--reuse"]  # the points already solved for this very case are kept
        res = subprocess.run(sweep, cwd=ROOT, env=env)
        status[stem] = res.returncode
        if res.returncode:
            print(f"  sweep {stem} exited {res.returncode}: some points failed (see its results.csv); continuing")
    return status


def write_measurements(out: Path, meas: dict, table: Path, command: list[str]):
    (out / "measurements.json").write_text(json.dumps(meas, indent=2, default=float))
    body = []
    for k, v in meas.items():
        body += [f"### {k}", "", "```", json.dumps(v, indent=2, default=float), "```", ""]
    (out / "measurements.md").write_text("\n".join(["# Measurements from the sweeps (default constants, c = 3)", "",
                                                    *body]))
    table.parent.mkdir(parents=True, exist_ok=True)
    note = table_note(command, ROOT) + " The numbers the figures show (default constants, c = 3; distances in d)."
    table.write_text("\n".join([note, "", *body]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", "-j", type=int, default=1, help="parallel processes per sweep (default 1)")
    ap.add_argument("--no-run", action="store_true", help="only plot the runs that exist")
    ap.add_argument("--only", nargs="*", choices=sorted(FIGURES), help="figure groups to draw (default: all)")
    ap.add_argument("--runs", type=Path, default=ROOT / "runs", help="runs root (default: runs/)")
    ap.add_argument("--out", type=Path, default=None, help="figure folder (default: <runs>/figures)")
    ap.add_argument("--table", type=Path, default=ROOT / "docs" / "results" / "paper_measurements.md")
    a = ap.parse_args(argv)
    if not a.no_run:  # the sweeps run in the repository root: runs/sweeps/<name>/
        run_sweeps(a.jobs)
    out = a.out or a.runs / "figures"
    out.mkdir(parents=True, exist_ok=True)
    S = {stem: Sweep(stem, a.runs) for stem in SWEEPS}
    made, meas, skipped = [], {}, {}
    if a.only and (out / "measurements.json").is_file():  # a partial redraw keeps the other numbers
        meas = json.loads((out / "measurements.json").read_text())
        meas.pop("skipped", None)
    for key in a.only or list(FIGURES):
        print(f"figure group {key}")
        try:
            FIGURES[key](S, out, made, meas)
        except Missing as exc:
            skipped[key] = str(exc)
            print(f"  skipped: {exc}")
    meas["skipped"] = skipped
    write_measurements(out, meas, a.table, [sys.argv[0], *(sys.argv[1:] if argv is None else argv)])
    print(f"{len(made)} figures in {out}; measurements in {out / 'measurements.md'}")
    return 0 if not skipped else 3


if __name__ == "__main__":
    sys.exit(main())
