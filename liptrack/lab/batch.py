"""Batch trials as Ray tasks.

A *trial* is one headless lockstep run (:func:`liptrack.lab.run.run_scenario`):
an emulator+controller pair in its own namespace on its node's loopback,
judged from the emulator's truth. Only the request (:class:`RunOptions`) and
the figures (:class:`RunResult`) travel, as the task's argument and result.

:class:`RayPool` runs them on this machine (``ray.init()``, ``workers``
trials at once) or on a Ray cluster (``address``, or ``$RAY_ADDRESS``). Ray
schedules them, retries a trial whose node or worker was lost (``max_retries``;
its result is taken once, so it is never counted twice) and moves data. A
trial that fails in liptrack's own code comes back as a result with ``ok``
False and the error, so a study goes on.
"""

from __future__ import annotations

import logging
import os
import threading
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Protocol

from liptrack.lab.run import RunOptions, RunResult

log = logging.getLogger("batch")

ADDRESS_ENV = "RAY_ADDRESS"
MAX_RETRIES = 3


class BatchError(RuntimeError):
    """Ray could not be started or reached."""


def _trial(opts: RunOptions) -> tuple[RunResult, str]:
    """The task: one run on this node. Returns the figures and the node's id."""
    import ray

    try:
        res = run_scenario_plain(opts)
    except Exception as e:  # a crash in liptrack's code: report it, the study goes on
        res = _failed(opts, f"{type(e).__name__}: {e}")
    return res, ray.get_runtime_context().get_node_id()


def run_scenario_plain(opts: RunOptions) -> RunResult:
    from liptrack.lab.run import run_scenario

    return run_scenario(opts)


def _failed(opts: RunOptions, error: str) -> RunResult:
    return RunResult(
        scenario=opts.scenario,
        stabilizer=opts.stabilizer,
        terrain=opts.terrain,
        seed=opts.seed,
        plant=str(opts.plant or "unknown"),
        fell=False,
        fall_time_s=None,
        steps_completed=0,
        distance_m=0.0,
        yaw_deg=0.0,
        com_rms_m=None,
        zmp_rms_m=None,
        zmp_mod_rms_m=None,
        foot_err_max_m=None,
        com_max_m=None,
        start_offset_m=None,
        est_com_rms_m=None,
        est_zmp_rms_m=None,
        physics_errors=0,
        ticks=0,
        late_ticks=0,
        wall_s=0.0,
        realtime_factor=0.0,
        ok=False,
        error=error,
    )


def check_reachable(address: str, timeout_s: float = 3.0) -> None:
    """A TCP connection to a Ray address (``HOST:PORT`` or ``ray://HOST:PORT``)
    opens within ``timeout_s``, else BatchError (ray.init would wait long)."""
    import socket

    if address == "auto":
        return
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise BatchError(f"Ray address {address!r}: expected HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        raise BatchError(f"cannot start or reach the Ray cluster at {address}: {e}") from None


def _plain(opts: RunOptions) -> RunOptions:
    """What may travel: no callbacks, no recording, no kept data."""
    if opts.record or opts.keep_data or opts.mode != "lockstep":
        raise ValueError("a batch trial is a plain lockstep run: no record, keep_data or realtime mode")
    return replace(opts, progress=None, stop=None)


class Pool(Protocol):
    """Where trials run: :class:`RayPool`, or anything with the same two members."""

    slots: int

    def run(self, opts: RunOptions) -> RunResult: ...


class RayPool:
    """Trials as Ray tasks, locally or on a cluster.

    ``run(opts)`` blocks until the trial is done and may be called from many
    threads (push-sweep's bisections); ``run_many`` submits a batch and returns
    the results in the order given, whatever finished first.
    """

    def __init__(self, workers: int | None = None, address: str | None = None, max_retries: int = MAX_RETRIES) -> None:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        try:
            import ray
        except ImportError as e:  # pragma: no cover - ray is a dependency
            raise BatchError(f"ray is not installed: {e}") from None
        self.ray = ray
        address = address or os.environ.get(ADDRESS_ENV) or None
        self.address = address
        self.started = False
        if workers is not None and workers < 1:
            raise ValueError("--workers must be >= 1")
        if not ray.is_initialized():
            kw: dict[str, Any] = {
                "include_dashboard": False,
                "log_to_driver": False,
                "ignore_reinit_error": True,
                "logging_level": logging.WARNING,
            }
            if address:
                check_reachable(address)
            try:
                if address:
                    ray.init(address=address, **kw)
                else:
                    ray.init(num_cpus=workers or os.cpu_count() or 1, **kw)
            except Exception as e:
                where = f"the Ray cluster at {address}" if address else "a local Ray instance"
                raise BatchError(f"cannot start or reach {where}: {e}") from None
            self.started = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = max(1, workers or cpus)
        """Trials that run at once (the cluster's CPUs, or ``workers``)."""
        self._remote = ray.remote(num_cpus=1, max_retries=max_retries)(_trial)
        self.lock = threading.Lock()
        self.done_by: Counter[str] = Counter()
        """Node id -> trials whose result came from it."""
        self.done = 0

    def run(self, opts: RunOptions) -> RunResult:
        res, node = self.ray.get(self._remote.remote(_plain(opts)))
        with self.lock:
            self.done_by[node] += 1
            self.done += 1
        return res

    def run_many(
        self, options: list[RunOptions], progress: Callable[[int, int, RunResult], None] | None = None
    ) -> list[RunResult]:
        """All of ``options``; results in their order. ``progress(done, total,
        result)`` as each one finishes."""
        refs = [self._remote.remote(_plain(o)) for o in options]
        index = {r: i for i, r in enumerate(refs)}
        out: list[RunResult | None] = [None] * len(refs)
        pending = list(refs)
        finished = 0
        while pending:
            ready, pending = self.ray.wait(pending, num_returns=1)
            for r in ready:
                res, node = self.ray.get(r)
                out[index[r]] = res
                finished += 1
                with self.lock:
                    self.done_by[node] += 1
                    self.done += 1
                if progress is not None:
                    progress(finished, len(refs), res)
        return [r for r in out if r is not None]

    def close(self) -> None:
        if self.started and self.ray.is_initialized():
            self.ray.shutdown()
        self.started = False

    def __enter__(self) -> RayPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
