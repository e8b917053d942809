"""Batch trials as Ray tasks (issue 21): a sweep on Ray gives the serial
figures, a lost node's trial is retried and counted once, `liptrack tune`
runs a study whose overlay changes the controller's parameters."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import pytest

from liptrack.lab.run import RunOptions, RunResult, run_scenario

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


class SerialPool:
    """The same trials, one after the other in this process (no Ray)."""

    slots = 1

    def run(self, opts: RunOptions) -> RunResult:
        return run_scenario(opts)


@pytest.mark.integration
def test_push_sweep_on_ray_gives_the_serial_limits(tmp_path):
    """A short push sweep (sideways, 10 N s resolution) with two Ray workers
    finds the limits a serial bisection finds with the same trials."""
    from liptrack.lab.batch import RayPool
    from liptrack.lab.experiments import bisect_impulse, push_sweep

    with RayPool(workers=2) as pool:
        figs = push_sweep(
            tmp_path,
            0,
            None,
            workers=2,
            directions=("sideways",),
            tol=10.0,
            hi=20.0,
            pool=pool,
            conditions=("standing", "walking"),
        )
        assert pool.done == sum(len(r["trials"]) for r in figs["trials"].values())
    serial = bisect_impulse("sideways", False, True, 0, SerialPool(), hi=20.0, tol=10.0)
    assert figs["trials"]["standing/sideways/on"]["max_impulse_ns"] == serial["max_impulse_ns"]
    assert figs["trials"]["standing/sideways/on"]["trials"] == serial["trials"]
    assert figs["trials"]["walking/sideways/off"]["max_impulse_ns"] == 0.0  # open loop falls unpushed


@pytest.mark.integration
def test_a_lost_node_s_trial_is_retried_and_counted_once():
    """Two Ray nodes on loopback, one trial each; the second node is removed
    while its trial runs: Ray retries it on the head, and the batch ends with
    every trial counted once."""
    import ray
    from ray.cluster_utils import Cluster

    from liptrack.lab.batch import RayPool

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    worker = cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    try:
        with RayPool(address=cluster.address) as pool:
            assert pool.slots == 2
            opts = [RunOptions(scenario="walk", seed=s, overrides={"steps": 3}) for s in (0, 1)]
            out: list[list[RunResult]] = []
            t = threading.Thread(target=lambda: out.append(pool.run_many(opts)))
            t.start()
            # wait until both trials run, one per node (each takes the node's only
            # CPU), then lose the worker node
            t_end = time.monotonic() + 60
            while time.monotonic() < t_end and ray.available_resources().get("CPU", 0.0) > 0.0:
                time.sleep(0.2)
            assert ray.available_resources().get("CPU", 0.0) == 0.0
            time.sleep(3.0)
            cluster.remove_node(worker)
            t.join(timeout=300)
            assert not t.is_alive()
            res = out[0]
            assert [r.seed for r in res] == [0, 1]  # in the order given
            assert all(r.ok and not r.fell and r.steps_completed == 3 for r in res), [r.error for r in res]
            assert pool.done == 2 and sum(pool.done_by.values()) == 2  # each counted once
            assert len(pool.done_by) == 1  # both results came from the head: the lost one was retried there
    finally:
        ray.shutdown()
        cluster.shutdown()


@pytest.mark.integration
def test_tune_runs_a_study_and_its_overlay_changes_the_params(tmp_path):
    out = tmp_path / "tune"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "liptrack",
            "tune",
            "--trials",
            "2",  # trial 0 is the defaults
            "--train-seeds",
            "0",
            "--test-seeds",
            "1",
            "--short",
            # two of the five runs per gain set: the study, the report and the
            # overlay are the same; about 100 s less on 2 cores
            "--scenarios",
            "walk,push",
            "--workers",
            "2",
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    figs = json.loads(r.stdout)
    assert figs["train_seeds"] == [0] and figs["test_seeds"] == [1] and len(figs["history"]) == 2
    assert figs["scenarios"] == ["walk", "walk + push"]
    for which in ("best", "default"):
        assert [row["scenario"] for row in figs["test"][which]["table"]] == ["walk", "walk + push"]
    assert (out / "tune-history.png").exists() and (out / "tune.md").exists()
    # the overlay loads as a config and changes the controller's parameters
    from controller.params import check_config
    from liptrack.config import load_config
    from liptrack.params import ParamSet, get_params

    cfg = load_config(out / "best-gains.toml")
    check_config(cfg.controller)
    c = cfg.controller
    tuned = get_params(ParamSet(c.gains, c.thresholds, c.landing))
    d = load_config(None).controller
    default = get_params(ParamSet(d.gains, d.thresholds, d.landing))
    for k, v in figs["best_gains"].items():
        if isinstance(v, list):  # the poles: two numbers and "omega"
            assert tuned[k][:2] == pytest.approx(v[:2], rel=1e-5) and tuned[k][2] == "omega"
        else:
            assert tuned[k] == pytest.approx(v, rel=1e-5)
    if figs["history"][0]["loss"] != min(h["loss"] for h in figs["history"]):
        assert tuned != default  # the study found better than the defaults (its trial 0)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--train-seeds", "3..1"], "empty range"),
        (["--train-seeds", "a..b"], "expected A..B"),
        (["--test-seeds", "0", "--train-seeds", "0"], "must not be training seeds"),
        (["--trials", "0"], "--trials must be >= 1"),
        (["--scenarios", "walk,jump"], "unknown 'jump'"),
        (["--ray-address", "127.0.0.1:1"], "cannot start or reach the Ray cluster"),
    ],
)
def test_tune_refuses_bad_input(tmp_path, args, message):
    r = subprocess.run(
        [sys.executable, "-m", "liptrack", "tune", "--out", str(tmp_path), *args],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert r.returncode == 2 and message in r.stderr, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
