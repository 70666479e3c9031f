"""Inlet tables that a case names for its inlet profiles: two-column CSV files (y, value), and a
mixture's fractions (y and one column per species, named in the header)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def read_table(path: Path, value_name: str, lo: float, hi: float) -> np.ndarray:
    """Read a two-column CSV (y, value); header optional. Raises ValueError."""
    if not path.is_file():
        raise ValueError(f"table file {path} does not exist (paths are relative to the case file)")
    try:
        raw = np.genfromtxt(path, delimiter=",", comments="#", dtype=float, invalid_raise=True)
    except ValueError as exc:
        raise ValueError(f"table file {path} is not a two-column CSV of numbers (y,{value_name}): {exc}") from None
    if raw.ndim == 2 and raw.shape[0] >= 1 and np.isnan(raw[0]).all():
        raw = raw[1:]  # header line
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise ValueError(
            f"table file {path} must have exactly two columns (y,{value_name}); found shape {raw.shape}"
        )
    if raw.shape[0] < 2:
        raise ValueError(f"table file {path} needs at least two rows; found {raw.shape[0]}")
    if not np.isfinite(raw).all():
        bad = int(np.argwhere(~np.isfinite(raw))[0, 0]) + 1
        raise ValueError(f"table file {path} has a missing, NaN or infinite entry in data row {bad}")
    y, v = raw[:, 0], raw[:, 1]
    if not (np.diff(y) > 0).all():
        raise ValueError(f"table file {path}: y must be strictly increasing")
    if y[0] < 0:
        raise ValueError(f"table file {path}: y must be >= 0 (y is the height above the base)")
    if (v < lo).any() or (v > hi).any():
        raise ValueError(f"table file {path}: {value_name} must lie in [{lo:g}, {hi:g}]")
    return raw



def read_mixture_table(path: Path, names, tolerance: float) -> np.ndarray:
    """Read a CSV of y and one fraction column per species, the header naming them (y first, the species in
    any order); returns the rows as (y, f in the order of ``names``). Every fraction in [0, 1], every row
    summing to 1 within ``tolerance``. Raises ValueError."""
    names = list(names)
    if not path.is_file():
        raise ValueError(f"table file {path} does not exist (paths are relative to the case file)")
    try:
        with open(path) as fh:
            header = next((line for line in fh if line.strip() and not line.lstrip().startswith("#")), "")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"table file {path} cannot be read: {exc}") from None
    cols = [c.strip() for c in header.strip().split(",")]
    expected = ["y", *names]
    if sorted(cols) != sorted(expected) or cols[0] != "y":
        raise ValueError(f"table file {path} must have the header line y,{','.join(names)} (y first, then one "
                         f"column per species of material.species, in any order); found {','.join(cols)!r}")
    try:
        raw = np.genfromtxt(path, delimiter=",", comments="#", dtype=float, skip_header=1, invalid_raise=True, ndmin=2)
    except ValueError as exc:
        raise ValueError(f"table file {path} is not a CSV of numbers under its header: {exc}") from None
    if raw.shape[1] != len(cols) or raw.shape[0] < 2:
        raise ValueError(f"table file {path} needs at least two rows of {len(cols)} numbers; found shape {raw.shape}")
    if not np.isfinite(raw).all():
        bad = int(np.argwhere(~np.isfinite(raw))[0, 0]) + 1
        raise ValueError(f"table file {path} has a missing, NaN or infinite entry in data row {bad}")
    y = raw[:, 0]
    if not (np.diff(y) > 0).all() or y[0] < 0:
        raise ValueError(f"table file {path}: y must be >= 0 and strictly increasing (y is the height above the base)")
    f = raw[:, [cols.index(n) for n in names]]
    if (f < 0.0).any() or (f > 1.0).any():
        raise ValueError(f"table file {path}: every fraction must lie in [0, 1]")
    worst = int(np.argmax(np.abs(f.sum(axis=1) - 1.0)))
    if abs(f[worst].sum() - 1.0) > tolerance:
        raise ValueError(f"table file {path}: the fractions of data row {worst + 1} sum to {f[worst].sum()!r}, not 1 "
                         f"(within {tolerance:g})")
    return np.column_stack([y, f])
