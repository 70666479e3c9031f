"""``chutefem plot``: the overview figure of run folders.

One run: the heavy fraction f over (x, y/h) with the paper's contour lines (binary
scenes; a mixture of more than two species: one colour map per species, f_<name>), and
h and v_avg (with Delta y_com) along the chute. Several runs: their h, v_avg and
Delta y_com overlaid, one line per run, above the fraction maps of each run with species.
Contours as in the paper: f = 0.2 (black), 0.4 (dark grey), 0.6 (light grey), 0.8 (white).

The figure goes to the file named (``--out``; default RUN/overview.png for one run), is
written whole or not at all (runs/folder.atomic_file), and replaces an existing file
only with ``force``. Runs are read by runs/folder.read_run: a folder that is not a
finished run is an InputError naming it (and the runs inside it, for a compare, sweep
or study folder).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from .folder import SUMMARY, atomic_file, read_run

CONTOURS = {0.2: "black", 0.4: "0.35", 0.6: "0.75", 0.8: "white"}
FORMATS = (".png", ".pdf", ".svg")
MAX_MAPS = 5  # fraction maps drawn (the overlaid profiles take any number of runs)


def load_run(folder: Path) -> dict:
    """A run folder as plain arrays: "fields" (x, xi, h, u, f), "prof" (the profiles.csv columns,
    NaN where the scene has none), "summary", "folder"."""
    folder = Path(folder)
    if folder.is_dir() and not (folder / SUMMARY).is_file():
        inside = sorted(str(p.parent) for p in folder.glob(f"*/{SUMMARY}"))[:4]
        if inside:
            raise InputError(f"{folder} is not a run folder (it has no {SUMMARY}); the runs in it are "
                             f"{', '.join(inside)}: plot those")
    run = read_run(folder)
    fields = {"x": run.x, "xi": run.xi, "h": run.h, **run.fields}
    nan = np.full(len(run.profiles.x), np.nan)
    prof = {k: nan if v is None else v for k, v in run.profiles.columns().items()}
    return {"fields": fields, "prof": prof, "summary": run.summary, "folder": folder}


def colour_maps(run: dict) -> list[tuple[str, str, str]]:
    """(field, title, colour-bar label) of each fraction map of ``run``: a binary's heavy fraction f,
    or every species' f_<name> of a mixture of more species (none in a flow scene)."""
    fields = run["fields"]
    if "f" in fields:
        return [("f", "heavy fraction f", "$f_H$")]
    return [(k, f"fraction of {k[2:]}", f"$f_{{{k[2:]}}}$") for k in fields if k.startswith("f_")]


def f_colormap(ax, fields, title=None, colorbar=True, key="f", label="$f_H$"):
    """The fraction field ``key`` over (x, xi) with the paper's contours, on ``ax``."""
    import matplotlib.pyplot as plt

    x, xi, f = fields["x"], fields["xi"], fields[key]
    pc = ax.pcolormesh(x, xi, f.T, shading="gouraud", cmap="viridis_r", vmin=0.0, vmax=1.0, rasterized=True)
    levels = [lv for lv in CONTOURS if f.min() < lv < f.max()]
    if levels:
        ax.contour(x, xi, f.T, levels=levels, colors=[CONTOURS[lv] for lv in levels], linewidths=1.0)
    ax.set_xlabel("x / d")
    ax.set_ylabel("y / h")
    if title:
        ax.set_title(title, fontsize=9)
    if colorbar:
        plt.colorbar(pc, ax=ax, label=label)
    return pc


def _target(folders: list[Path], out: Path | None, force: bool) -> Path:
    if not folders:
        raise InputError("plot needs at least one run folder")
    if out is None:
        if len(folders) > 1:
            raise InputError(f"{len(folders)} runs overlaid need --out FILE.png (one run's figure goes to "
                             "RUN/overview.png by default)")
        out = Path(folders[0]) / "overview.png"
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise InputError(f"--out {out}: the figure's file name must end in {', '.join(FORMATS)}")
    if out.is_dir():
        raise InputError(f"--out {out} is a folder; give the figure's file name (e.g. {out}/overview.png)")
    if out.exists() and not force:
        raise InputError(f"figure {out} already exists. Pass --force to replace it, or choose another --out.")
    return out


def _label(run: dict, others: list[dict]) -> str:
    s = run["summary"]
    name = f"{(s.get('case') or {}).get('name', '?')} {s.get('method', '')}".strip()
    same = sum(f"{(o['summary'].get('case') or {}).get('name')} {o['summary'].get('method')}" == name for o in others)
    return name if same <= 1 else f"{name} ({run['folder']})"


def _profiles(row, runs: list[dict]) -> None:
    """h, v_avg and (binary) Delta y_com along the chute, one line per run."""
    binary = any(colour_maps(r) for r in runs)
    keys = [("h", "h / d"), ("v_avg", r"$v_{avg} / \sqrt{gd}$")] + ([("dycom", r"$\Delta y_{com} / d$")]
                                                                     if binary else [])
    for ax, (k, label) in zip(row, keys):
        for i, r in enumerate(runs):
            ax.plot(r["prof"]["x"], r["prof"][k], f"C{i % 10}-", lw=1.2, label=_label(r, runs))
        ax.set_xlabel("x / d")
        ax.set_ylabel(label)
    if len(runs) > 1:
        row[0].legend(fontsize=7)


def plot_runs(folders: list[Path], out: Path | None = None, force: bool = False) -> Path:
    """The overview figure of ``folders`` (read first: nothing is drawn for a bad one); its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folders = [Path(f) for f in folders]
    target = _target(folders, out, force)
    runs = [load_run(f) for f in folders]
    maps = [(r, *m) for r in runs for m in colour_maps(r)][:MAX_MAPS]
    ncol = 3 if maps else 2
    fig = plt.figure(figsize=(4.0 * ncol, 2.6 * len(maps) + 3.0))
    grid = fig.add_gridspec(len(maps) + 1, ncol, height_ratios=[1.0] * len(maps) + [1.1])
    for i, (r, key, title, label) in enumerate(maps):
        f_colormap(fig.add_subplot(grid[i, :]), r["fields"], title=f"{title}: {_label(r, runs)}", key=key, label=label)
    _profiles([fig.add_subplot(grid[len(maps), j]) for j in range(ncol)], runs)
    fig.tight_layout()
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(target) as tmp:
            fig.savefig(tmp, dpi=110)
    except OSError as exc:
        raise InputError(f"cannot write the figure {target}: {exc.strerror or exc}. Choose another --out.") from None
    finally:
        plt.close(fig)
    return target
