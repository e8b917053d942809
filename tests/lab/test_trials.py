"""Batch trials on local pairs and on `liptrack worker`s (issue 9)."""

import signal
import subprocess
import sys
import threading
import time

import pytest
from helpers import Net, children, spawn, stop

from liptrack import wire
from liptrack.lab.run import RunOptions
from liptrack.lab.trials import LOCAL, TrialPool, options_of, request_of
from liptrack.lab.worker import WorkerService
from liptrack.net import open_session


def test_request_round_trips_a_run():
    opts = RunOptions(
        scenario="walk",
        stabilizer=False,
        terrain="slope:3",
        seed=7,
        duration=6.5,
        overrides={"steps": 4},
        pushes=[(2.3, (0.0, 80.0, 0.0), 0.1)],
        gains={"k_c": 4.0},
    )
    req = request_of(opts, "id1")
    back = options_of(wire.decode(wire.encode(req), wire.TrialRequest))
    for f in ("scenario", "stabilizer", "terrain", "seed", "duration", "overrides", "pushes", "gains"):
        assert getattr(back, f) == getattr(opts, f), f
    with pytest.raises(ValueError, match="plain lockstep"):
        request_of(RunOptions(scenario="walk", record="/tmp/x.mcap"), "id2")


def test_worker_answers_a_bad_request_without_running_it():
    class FakeSession:
        def declare_queryable(self, *a, **k):
            return self

        def liveliness(self):
            return self

        def declare_token(self, *a):
            return self

        def undeclare(self):
            pass

    svc = WorkerService(FakeSession(), "wbad", 1)
    try:
        v, other = wire.SCHEMA_VERSION, wire.SCHEMA_VERSION + 1
        for body in (
            b"",
            b"{",
            b'{"v":%d,"id":"x","scenario":"fly"}' % v,
            b'{"v":%d,"id":"x","scenario":"walk"}' % other,
        ):
            rep = svc.serve(body)
            assert not rep.ok and rep.result is None and "bad request" in rep.error and rep.worker == "wbad"
        assert svc.done == 0
    finally:
        svc.close()


def test_pool_without_slots_refuses():
    with pytest.raises(RuntimeError, match="no slots"):
        TrialPool(local=0).run(RunOptions(scenario="stand", duration=1.0))


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.integration
def test_worker_killed_mid_trial_the_trial_runs_elsewhere():
    """Two trials on a pool of one local slot and one worker slot. The worker is
    SIGKILLed while its trial runs: the pool notices, runs that trial locally,
    and the worker's emulator+controller pair stops with it (no orphans)."""
    net = Net()
    worker = spawn(["liptrack.cli", "worker", "--endpoint", net.endpoint, "--name", "wkill", "--slots", "1"])
    results = {}
    try:
        with open_session(net.config) as s:
            pool = TrialPool(local=1, session=s, timeout_s=120.0)
            try:
                assert pool.wait_for_workers(1, 60.0) == 1 and pool.slots == 2
                opts = RunOptions(scenario="stand", duration=3.0, pushes=[(0.5, (0.0, 40.0, 0.0), 0.1)])

                def go(i: int) -> None:
                    results[i] = pool.run(opts)

                th = [threading.Thread(target=go, args=(i,)) for i in range(2)]
                for t in th:
                    t.start()
                    time.sleep(0.3)  # the first takes the local slot, the second the worker's
                t_end = time.monotonic() + 60
                pair: list[int] = []
                while time.monotonic() < t_end and len(pair) < 2:
                    pair = children(worker.pid)
                    time.sleep(0.2)
                assert len(pair) >= 2, "the worker did not start its pair"
                time.sleep(1.0)
                stop(worker, signal.SIGKILL)
                t_kill = time.monotonic()
                while time.monotonic() - t_kill < 10 and any(_alive(p) for p in pair):
                    time.sleep(0.1)
                assert not any(_alive(p) for p in pair), "the dead worker's pair kept running"
                for t in th:
                    t.join(timeout=180)
            finally:
                pool.close()
    finally:
        if worker.poll() is None:
            worker.kill()
    assert set(results) == {0, 1}
    for r in results.values():
        assert r.ok and not r.fell, r.error
        assert r.ticks > 400
    assert pool.retries == 1
    assert dict(pool.done_by) == {LOCAL: 2}
    assert "wkill" in pool.gone


def test_worker_cli_refuses_zero_slots():
    r = subprocess.run([sys.executable, "-m", "liptrack.cli", "worker", "--slots", "0"], capture_output=True, text=True)
    assert r.returncode == 2 and "--slots" in r.stderr and "Traceback" not in r.stderr


def test_push_sweep_cli_needs_someone_to_run_trials(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "liptrack.cli", "experiment", "push-sweep", "--out", str(tmp_path), "--workers", "0"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1 and "--remote" in r.stderr and "Traceback" not in r.stderr
