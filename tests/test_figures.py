"""The ``figures`` fixture's assertions fail where they must (tests/figures.py).

Every pinned verification figure goes through these few methods, so each is checked here
against a small table of documented figures: a pin 2 % off fails, a documented zero holds only
at round-off, a bound more than 1.5x the figure it holds fails as too loose, and the tables'
cells read back what they were written with (pipes escaped, continuation rows).
"""

import pytest
from figures import Figures, check_text, format_values, read_table

TEST = "test_x.py::test_y"
TABLE = {(TEST, "e"): (1.0e-3,), (TEST, "zero"): (0.0,), (TEST, "gap"): (2.0e-4,), (TEST, "drift"): (0.1,)}


def figures(recording=False):
    return Figures(TEST, "A check", recording, TABLE)


def test_pin_holds_within_one_percent_and_fails_beyond():
    figures().pin("e", 1.009e-3)
    with pytest.raises(AssertionError, match="documented"):
        figures().pin("e", 1.02e-3)
    with pytest.raises(AssertionError):
        figures().pin("e", 0.98e-3)
    figures(recording=True).pin("e", 5.0)  # recording: the tables are being rewritten


def test_a_documented_zero_holds_only_at_round_off():
    figures().pin("zero", 1e-15)
    with pytest.raises(AssertionError):
        figures().pin("zero", 1e-9)


def test_bounds_must_hold_and_lie_within_one_and_a_half_times_the_figure():
    figures().below("gap", 2.0e-4, 3.0e-4)
    with pytest.raises(AssertionError, match="tighten"):
        figures().below("gap", 2.0e-4, 3.1e-4)
    with pytest.raises(AssertionError):
        figures().below("gap", 3.2e-4, 3.0e-4)
    figures().above("drift", 0.1, 0.07)
    with pytest.raises(AssertionError, match="tighten"):
        figures().above("drift", 0.1, 0.06)


def test_round_off_orders_and_a_figure_not_in_the_tables():
    figures().roundoff("flux", 9e-14)
    with pytest.raises(AssertionError):
        figures().roundoff("flux", 2e-13)
    figures().order("orders", [1.9, 2.1], 2.0)
    with pytest.raises(AssertionError):
        figures().order("orders", [1.8], 2.0)
    with pytest.raises(pytest.fail.Exception, match="not in docs/results"):
        figures().pin("missing", 1.0)


def test_a_table_reads_back_what_was_written(tmp_path):
    path = tmp_path / "verification_t.md"
    measured = format_values("pin", [1.23456789e-3, 2.0])
    path.write_text("Written by ...\n\n| check | figure | measured | asserted | test |\n|---|---|---|---|---|\n"
                    f"| A check | max \\|f\\| | {measured} | pinned 1 % | `{TEST}` |\n"
                    "|  | order | 2 | each 2 ± 0.15 |  |\n")
    table = read_table(path)
    assert table == {(TEST, "max |f|"): (1.2346e-3, 2.0), (TEST, "order"): (2.0,)}


def test_check_text_is_the_docstring_first_sentence():
    assert check_text("Q1 momentum (8 x 4 .. 64 x 32): orders. More.") == "Q1 momentum (8 x 4 .. 64 x 32): orders"
    assert check_text(None) == ""
