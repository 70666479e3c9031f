"""The benchmarks' shared harness (benchmarks/harness.py): turns, medians, the command it runs and
its refusal of a failed run."""

from __future__ import annotations

import sys

import pytest
from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
import harness


def test_variants_take_turns_run_by_run():
    calls = []
    out = harness.interleaved(["a", "b"], 3, lambda v, i: calls.append((v, i)) or f"{v}{i}")
    assert calls == [("a", 0), ("b", 0), ("a", 1), ("b", 1), ("a", 2), ("b", 2)]
    assert out == {"a": ["a0", "a1", "a2"], "b": ["b0", "b1", "b2"]}
    assert harness.median([5.0, 1.0, 100.0]) == 5.0


def test_sources_are_this_tree_then_the_named_trees(tmp_path):
    assert harness.sources("") == [harness.Source("this tree", ROOT)]
    other = tmp_path / "old"
    assert harness.sources(f"{other},") == [harness.Source("this tree", ROOT), harness.Source("old", other)]


def test_a_command_runs_from_its_tree_and_a_failed_one_stops_the_benchmark(tmp_path):
    run = harness.chutefem(["--version"])
    assert run.wall > 0 and "chutefem" in run.stdout
    with pytest.raises(SystemExit) as stop:
        harness.chutefem(["validate", str(tmp_path / "missing.yaml")])
    assert "benchmark run failed (exit 2)" in str(stop.value) and "missing.yaml" in str(stop.value)


def test_a_benchmark_of_failures_gets_the_failed_and_the_stopped_run(tmp_path):
    failed = harness.chutefem(["validate", str(tmp_path / "missing.yaml")], check=False)
    assert failed.returncode == 2 and "missing.yaml" in failed.stderr
    stopped = harness.chutefem(["--version"], check=False, timeout=1e-3)
    assert stopped.returncode is None and stopped.wall < 5
