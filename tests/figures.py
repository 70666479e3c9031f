"""The figures the verification pages show, and how a test holds each one.

A test hands what it measured to the ``figures`` fixture (conftest.py), one call per figure,
which asserts it in one of these ways and records it:

- ``pin``: a deterministic discretisation error, two-sided: |e / e_documented - 1| <= 1 %, with
  e_documented read from the docs/results table the page shows (never retyped), so that a
  change that moves the figure fails until the table is regenerated;
- ``order``: observed orders against theory (or a named defect's order) within 0.15;
- ``below``: a figure set by a tolerance, not by the discretisation; the limit is asserted and
  must lie within 1.5x of the documented figure (a bound that the figure has left far behind
  fails too, asking to be tightened);
- ``roundoff``: exact conservation, asserted at 1e-13 relative (or the measured round-off);
- ``above``: a figure that must exceed a limit (a mutant that is detected, a drift that exists),
  again within 1.5x of the documented figure;
- ``note``: measured and shown, not asserted (the call says why).

``python benchmarks/verification.py`` runs the tests with ``--record-figures FILE``: then ``pin``
and the 1.5x rule only record (their tables are being rewritten), every other assertion holds,
and the script writes the tables docs/results/verification_*.md from the records.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TABLES = ROOT / "docs" / "results"
TABLE_GLOB = "verification_*.md"
PIN = 0.01  # two-sided pins of discretisation errors
TIGHT = 1.5  # a tolerance-set bound lies within this factor of the figure it holds
ROUNDOFF = 1e-13  # exact conservation, relative
TOL_ORDER = 0.15  # observed orders against theory: the pre-asymptotic drift of the meshes, not round-off
COLUMNS = ("check", "figure", "measured", "asserted", "test")
REGENERATE = "python benchmarks/verification.py"


@dataclass(frozen=True)
class Record:
    """One figure as the tables show it: which test, what, the values, how asserted."""

    test: str
    check: str
    figure: str
    kind: str
    values: tuple[float, ...]
    asserted: str

    def as_json(self) -> dict:
        return asdict(self)


def format_values(kind: str, values: Iterable[float]) -> str:
    """The measured cell: pins with 5 significant digits (the 1 % pins read them back), the rest 3."""
    spec = ".5g" if kind == "pin" else ".3g"
    return ", ".join("nan" if math.isnan(v) else format(v, spec) for v in values)


def parse_values(cell: str) -> tuple[float, ...]:
    return tuple(float(v) for v in cell.split(","))


def as_values(value) -> tuple[float, ...]:
    if isinstance(value, (list, tuple)) or getattr(value, "ndim", 0) > 0:
        return tuple(float(v) for v in value)
    return (float(value),)


def escape(text: str) -> str:
    """A table cell's text: its pipes escaped (Markdown tables split on the bare ones)."""
    return text.replace("|", "\\|")


def split_row(line: str) -> list[str]:
    """The cells of a Markdown table row, unescaped."""
    inner = line.strip()[1:-1]
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", inner)]


def read_table(path: Path) -> dict[tuple[str, str], tuple[float, ...]]:
    """(test id, figure) -> values of one table; a row with an empty test cell continues the test above."""
    out: dict[tuple[str, str], tuple[float, ...]] = {}
    test = None
    for line in path.read_text().splitlines():
        cells = split_row(line) if line.startswith("|") else []
        if len(cells) != len(COLUMNS) or cells[0] == "check" or set("".join(cells)) <= set("-: "):
            continue
        test = cells[4].strip("`") or test
        out[(test, cells[1])] = parse_values(cells[2])
    return out


@functools.cache
def documented() -> dict[tuple[str, str], tuple[float, ...]]:
    """Every figure of the verification tables (read once per session)."""
    out: dict[tuple[str, str], tuple[float, ...]] = {}
    for path in sorted(TABLES.glob(TABLE_GLOB)):
        out.update(read_table(path))
    return out


def check_text(doc: str | None) -> str:
    """What a test checks: the first sentence of its docstring."""
    text = " ".join((doc or "").split("\n\n")[0].split())
    m = re.match(r"(.+?)(?<!\.)\.(?!\.)(\s|$)", text)  # a range "25 .. 200" does not end it
    return m.group(1) if m else text.rstrip(".")


class Figures:
    """The ``figures`` fixture of one test (see the module docstring)."""

    def __init__(self, test: str, check: str, recording: bool, table: dict):
        self.test, self.check, self.recording, self.table = test, check, recording, table
        self.records: list[Record] = []

    def _add(self, kind: str, name: str, value, asserted: str) -> tuple[float, ...]:
        values = as_values(value)
        self.records.append(Record(self.test, self.check, name, kind, values, asserted))
        return values

    def documented(self, name: str) -> tuple[float, ...]:
        try:
            return self.table[(self.test, name)]
        except KeyError:
            pytest.fail(f"figure {name!r} of {self.test} is not in docs/results/{TABLE_GLOB}: run {REGENERATE} "
                        "(its --only option names the section) and commit the table", pytrace=False)

    def pin(self, name: str, value, rel: float = PIN) -> None:
        """A discretisation error (or a figure it determines) at the documented one within ``rel``."""
        values = self._add("pin", name, value, f"pinned {100 * rel:g} %")
        if self.recording:
            return
        doc = self.documented(name)
        assert len(doc) == len(values), (name, doc, values)
        # a documented zero (a difference that vanishes, e.g. of a prescribed flow) holds at round-off
        off = [abs(v / d - 1.0) if d != 0 else (0.0 if abs(v) <= ROUNDOFF else math.inf) for v, d in zip(values, doc)]
        assert max(off) <= rel, (f"{name}: measured {format_values('pin', values)}, documented "
                                 f"{format_values('pin', doc)} ({max(off):.2%} off): if the change is meant, "
                                 f"rerun {REGENERATE}")

    def order(self, name: str, values, theory: float, tol: float = TOL_ORDER, asserted: str | None = None) -> None:
        """Observed orders, each within ``tol`` of ``theory``."""
        values = self._add("order", name, values, asserted or f"each {theory:g} ± {tol:g}")
        assert all(abs(v - theory) <= tol for v in values), (name, values, theory, tol)

    def below(self, name: str, value, limit: float, asserted: str | None = None) -> None:
        """A tolerance-set figure: at most ``limit``, which lies within 1.5x of the documented figure."""
        values = self._add("below", name, value, asserted or f"≤ {limit:.2g}")
        assert max(values) <= limit, (name, values, limit)
        if not self.recording:
            doc = max(self.documented(name))
            assert limit <= TIGHT * doc, (f"{name}: the bound {limit:.3g} is more than {TIGHT}x the documented "
                                          f"figure {doc:.3g}: tighten it")

    def roundoff(self, name: str, value, limit: float = ROUNDOFF, asserted: str | None = None) -> None:
        """Exact conservation: at most ``limit`` (relative), round-off."""
        values = self._add("roundoff", name, value, asserted or f"≤ {limit:.0e} (round-off)")
        assert max(values) <= limit, (name, values, limit)

    def above(self, name: str, value, limit: float, asserted: str | None = None) -> None:
        """A figure that must exceed ``limit`` (the check can fail; the effect is there), which lies
        within 1.5x below the documented figure."""
        values = self._add("above", name, value, asserted or f"> {limit:.2g}")
        assert min(values) > limit, (name, values, limit)
        if not self.recording:
            doc = min(self.documented(name))
            assert limit >= doc / TIGHT, (f"{name}: the bound {limit:.3g} is more than {TIGHT}x below the "
                                          f"documented figure {doc:.3g}: tighten it")

    def within(self, name: str, value, low: float, high: float, asserted: str | None = None) -> None:
        """A figure in [low, high] (a statistic with a known spread, a physical range)."""
        values = self._add("within", name, value, asserted or f"in [{low:g}, {high:g}]")
        assert all(low <= v <= high for v in values), (name, values, low, high)

    def note(self, name: str, value, why: str) -> None:
        """Measured and shown, not asserted; ``why`` says why (the table's asserted cell)."""
        self._add("note", name, value, f"not asserted: {why}")
