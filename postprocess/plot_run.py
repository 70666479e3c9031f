"""Plot one run: the f colour map over (x, y/h) with the paper's contour lines, and h, v_avg, Delta y_com.

    python postprocess/plot_run.py runs/<name>/fem [--out figure.png]

Contours as in the paper: f = 0.2 (black), 0.4 (dark grey), 0.6 (light grey), 0.8 (white).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from chutefem.runs.folder import read_run

CONTOURS = {0.2: "black", 0.4: "0.35", 0.6: "0.75", 0.8: "white"}


def f_colormap(ax, fields, title=None, colorbar=True):
    x, xi, f = fields["x"], fields["xi"], fields["f"]
    pc = ax.pcolormesh(x, xi, f.T, shading="gouraud", cmap="viridis_r", vmin=0.0, vmax=1.0, rasterized=True)
    levels = [lv for lv in CONTOURS if f.min() < lv < f.max()]
    if levels:
        ax.contour(x, xi, f.T, levels=levels, colors=[CONTOURS[lv] for lv in levels], linewidths=1.0)
    ax.set_xlabel("x / d")
    ax.set_ylabel("y / h")
    if title:
        ax.set_title(title)
    if colorbar:
        plt.colorbar(pc, ax=ax, label="$f_H$")
    return pc


def load_run(folder: Path) -> dict:
    """A run folder (chutefem's reader) as plain arrays: "fields" (x, xi, h, u, f), "prof"
    (the profiles.csv columns, NaN where the scene has none), "summary", "folder"."""
    run = read_run(folder)
    fields = {"x": run.x, "xi": run.xi, "h": run.h, **run.fields}
    nan = np.full(len(run.profiles.x), np.nan)
    prof = {k: nan if v is None else v for k, v in run.profiles.columns().items()}
    return {"fields": fields, "prof": prof, "summary": run.summary, "folder": Path(folder)}


def plot_run(folder: Path, out: Path) -> Path:
    run = load_run(folder)
    fields, prof = run["fields"], run["prof"]
    binary = "f" in fields
    fig, axes = plt.subplots(2 if binary else 1, 2, figsize=(11, 6 if binary else 3.2), squeeze=False)
    if binary:
        gs = axes[0, 0].get_gridspec()
        for a in axes[0]:
            a.remove()
        name = run["summary"]["case"]["name"]
        f_colormap(fig.add_subplot(gs[0, :]), fields, title=f"heavy fraction f ({name})")
        row = axes[1]
    else:
        row = axes[0]
    row[0].plot(prof["x"], prof["h"], "k-")
    row[0].set_xlabel("x / d")
    row[0].set_ylabel("h / d")
    row[1].plot(prof["x"], prof["v_avg"], "k-", label="$v_{avg}$")
    row[1].set_xlabel("x / d")
    row[1].set_ylabel(r"$v_{avg} / \sqrt{gd}$")
    if binary:
        ax2 = row[1].twinx()
        ax2.plot(prof["x"], prof["dycom"], "C0--", label=r"$\Delta y_{com}$")
        ax2.set_ylabel(r"$\Delta y_{com} / d$", color="C0")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    print(plot_run(a.run, a.out or a.run / "overview.png"))
