"""Inlet tables: two-column CSV files (y, value) that a case names for its inlet profiles."""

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

