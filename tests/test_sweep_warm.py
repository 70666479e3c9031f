"""Sweeps that reuse their neighbours (runs/batch.py): the order walks the grid, each point starts
from its nearest solved neighbour's state, falls back to the cold strategy when Newton fails from
it, and gives the cold solution to the solver's tolerance."""

import json
from concurrent.futures import Future

import numpy as np
import pytest
import yaml

from chutefem.runs import batch
from chutefem.runs.dispatch import quiet

SMALL = {"numerics.nx": 60, "numerics.nxi": 10, "chute.length": 300.0, "chute.theta_deg": 29.0}


class _Recorder:
    """A runner that solves nothing: records (job, start) and returns its point as its state."""

    def __init__(self):
        self.calls = []

    def __call__(self, job, replace, start=None):
        self.calls.append((job.point, None if start is None else start[0]["point"]))
        return {"status": "ok", "state": {"point": job.point}}


def _jobs(tmp_path, shape):
    return [batch.Job(f"p{i}-{j}", None, "fem", tmp_path / f"p{i}-{j}", (float(i), float(j)))
            for i in range(shape[0]) for j in range(shape[1])]


def test_serial_walk_starts_every_point_from_a_neighbour_one_step_away(tmp_path):
    run = _Recorder()
    records = {}
    batch.walk([(j, False) for j in _jobs(tmp_path, (3, 4))], run, batch.Serial(), 1, records, quiet)
    assert len(run.calls) == 12 and len(records) == 12
    assert run.calls[0] == ((0.0, 0.0), None)  # the first point starts cold
    for point, start in run.calls[1:]:
        assert start is not None and np.linalg.norm(np.subtract(point, start)) == 1.0
    assert all("state" not in r for r in records.values())  # states stay in the engine


class _NoWarmStartWorks(_Recorder):
    """A runner whose neighbours' states never converge (the flow scene's theta sweep)."""

    def __call__(self, job, replace, start=None):
        rec = super().__call__(job, replace, start)
        return {**rec, "warm": None if start is None else False}


def test_after_two_points_whose_neighbours_all_failed_the_rest_start_cold(tmp_path):
    run = _NoWarmStartWorks()
    batch.walk([(j, False) for j in _jobs(tmp_path, (1, 6))], run, batch.Serial(), 1, {}, quiet)
    starts = [start for _, start in run.calls]
    assert starts[0] is None and all(s is not None for s in starts[1:1 + batch.NEIGHBOUR_MISSES])
    assert all(s is None for s in starts[1 + batch.NEIGHBOUR_MISSES:])  # no more neighbours' states


def test_a_neighbour_start_that_works_keeps_them_coming(tmp_path):
    class Alternating(_Recorder):
        def __call__(self, job, replace, start=None):
            rec = super().__call__(job, replace, start)
            return {**rec, "warm": None if start is None else job.point[1] % 2 == 0}

    run = Alternating()
    batch.walk([(j, False) for j in _jobs(tmp_path, (1, 6))], run, batch.Serial(), 1, {}, quiet)
    assert all(start is not None for _, start in run.calls[1:])  # never two misses in a row


def test_the_runner_reads_whether_a_neighbour_start_converged_from_the_run_summary(tmp_path):
    def folder(kinds):
        d = tmp_path / "_".join(kinds or ["none"])
        d.mkdir()
        (d / batch.SUMMARY).write_text(json.dumps({"stages": [{"kind": k} for k in kinds]}))
        return d

    start = [{"point": (0.0, 0.0)}]
    assert batch.warm_outcome(folder(["neighbour"]), start) is True
    assert batch.warm_outcome(folder(["neighbour", "neighbour", "direct", "sequencing"]), start) is False
    assert batch.warm_outcome(folder(["direct"]), None) is None  # no states handed: nothing to count
    assert batch.warm_outcome(folder([]), start) is None           # a method without stages


class _TwoWorkers:
    """A pool of two workers whose jobs finish only when the walk waits for them (in order)."""

    def __init__(self, fn):
        self.fn, self.futures = fn, []

    def submit(self, runner, *args):
        fut = Future()
        fut.set_running_or_notify_cancel()
        self.futures.append((fut, runner, args))
        return fut

    def complete_next(self):
        fut, runner, args = self.futures.pop(0)
        fut.set_result(runner(*args))


def test_parallel_walk_seeds_far_apart_then_hands_out_neighbours(tmp_path, monkeypatch):
    run = _Recorder()
    pool = _TwoWorkers(run)
    real_wait = batch.wait

    def wait(fs, return_when):  # finish the oldest running job, then let the walk go on
        pool.complete_next()
        return real_wait(fs, return_when=return_when)

    monkeypatch.setattr(batch, "wait", wait)
    batch.walk([(j, False) for j in _jobs(tmp_path, (3, 3))], run, pool, 2, {}, quiet)
    assert len(run.calls) == 9
    (p0, s0), (p1, s1) = run.calls[:2]
    assert s0 is None and s1 is None and p1 == (2.0, 2.0)  # the second seed: the farthest point
    for point, start in run.calls[2:]:
        assert start is not None and np.linalg.norm(np.subtract(point, start)) == 1.0


def _sweep_file(tmp_path, grid):
    from conftest import CASES

    p = tmp_path / "s.yaml"
    spec = {"name": "warm", "base": str(CASES / "default.yaml"), "method": "fem",
            "grid": {**{k: [v] for k, v in SMALL.items()}, **grid}}
    p.write_text(yaml.safe_dump(spec, sort_keys=False))
    return p


def _result(folder):
    s = json.loads((folder / "summary.json").read_text())
    with np.load(folder / "fields.npz") as z:
        return s, {k: z[k] for k in z.files}


def test_warm_started_sweep_point_equals_its_cold_twin(tmp_path):
    from chutefem.runs.sweep import run_sweep

    sweep = _sweep_file(tmp_path, {"material.density_ratio": [1.5, 1.9], "inlet.concentration.value": [0.3]})
    warm = run_sweep(sweep, tmp_path / "warm")
    cold = run_sweep(sweep, tmp_path / "cold", cold=True)
    name = "nx-60__nxi-10__length-300__theta_deg-29__density_ratio-1.9__value-0.3"
    (sw, fw), (sc, fc) = _result(warm / name), _result(cold / name)
    assert [s["kind"] for s in sw["stages"]] == ["neighbour"]  # from the r = 1.5 point, at once
    assert sc["stages"][0]["kind"] != "neighbour"
    assert sw["newton_iterations"] < sc["newton_iterations"]
    for key in ("h_outlet", "v_avg_outlet", "dycom_outlet", "ycom_H_outlet"):
        assert sw[key] == pytest.approx(sc[key], rel=1e-8, abs=1e-8), key
    assert set(fw) == set(fc)
    for key in fw:
        assert np.max(np.abs(fw[key] - fc[key])) <= 1e-8 * max(1.0, np.max(np.abs(fc[key]))), key


def test_a_start_newton_cannot_use_falls_back_to_the_cold_strategy():
    from mpi4py import MPI

    from chutefem.case_model import build_model
    from chutefem.fem.solve import solve
    from chutefem.loading import load_case
    from chutefem.runs.dispatch import marching_start

    case = load_case(None, [f"{k}={v}" for k, v in SMALL.items()])
    model = build_model(case)
    cold = solve(case, model, MPI.COMM_SELF, log=quiet, start=marching_start(case, model, quiet))
    bad = {**cold.state, "comps": [np.full_like(c, np.nan) for c in cold.state["comps"]]}
    fell = solve(case, model, MPI.COMM_SELF, log=quiet, start=marching_start(case, model, quiet), warm=[bad])
    kinds = [(s["kind"], s["converged"]) for s in fell.stats["stages"]]
    assert kinds[0] == ("neighbour", False) and kinds[-1][1] is True
    assert [k for k, _ in kinds[1:]] == [s["kind"] for s in cold.stats["stages"]]
    assert np.max(np.abs(fell.h - cold.h)) == 0.0  # the same cold path: the same iterates
