"""Batch trials on local slots and on remote workers reached through Zenoh.

A *trial* is one headless lockstep run (:func:`liptrack.lab.run.run_scenario`):
an emulator+controller pair in its own namespace, judged from the emulator's
ground truth. :class:`TrialPool` runs trials on

* local slots: pairs started on this machine, and
* remote slots: ``liptrack worker`` processes found on the Zenoh network (a
  router, ``--connect tcp/HOST:7447``). Each worker starts its pairs on its own
  host and answers with the figures; only the request and the reply cross the
  network.

``pool.run(opts)`` blocks until a slot is free and the trial is done, so a
batch (push-sweep's bisections) submits from as many threads as it likes and
the pool decides where each trial runs. A worker that disappears (liveliness)
or does not answer loses its slots; its trial is retried elsewhere.
"""

from __future__ import annotations

import logging
import queue
import threading
import uuid
from collections import Counter
from dataclasses import dataclass
from typing import Any

from liptrack import wire
from liptrack.lab.run import RunOptions, RunResult, run_scenario

log = logging.getLogger("trials")

LOCAL = "local"
"""The name of this machine's slots in :attr:`TrialPool.done_by`."""


def request_of(opts: RunOptions, trial_id: str) -> wire.TrialRequest:
    """The wire request of a run (only what a trial may set: no recording, no
    endpoints, no callbacks: those belong to the worker's host)."""
    if opts.record or opts.param_changes or opts.keep_data or opts.mode != "lockstep" or opts.config:
        raise ValueError("a remote trial is a plain lockstep run: no record, param_changes, keep_data, mode, config")
    return wire.TrialRequest(
        id=trial_id,
        scenario=opts.scenario,  # type: ignore[arg-type]
        stabilizer=opts.stabilizer,
        terrain=opts.terrain,
        seed=opts.seed,
        duration_s=opts.duration,
        overrides={k: float(v) for k, v in opts.overrides.items()},
        pushes=[wire.Push(at_s=at, force=list(f), duration_s=d) for at, f, d in opts.pushes],
        gains=dict(opts.gains),
        plant=opts.plant,  # type: ignore[arg-type]
    )


def options_of(req: wire.TrialRequest) -> RunOptions:
    """The run a worker performs for a request."""
    return RunOptions(
        scenario=req.scenario,
        stabilizer=req.stabilizer,
        terrain=req.terrain,
        seed=req.seed,
        duration=req.duration_s,
        overrides=dict(req.overrides),
        pushes=[(p.at_s, (p.force[0], p.force[1], p.force[2]), p.duration_s) for p in req.pushes],
        gains=dict(req.gains),
        plant=req.plant,
    )


_RESULT_FIELDS = tuple(f for f in wire.TrialResult.__struct_fields__ if f != "v")


def result_of(res: RunResult) -> wire.TrialResult:
    return wire.TrialResult(**{f: getattr(res, f) for f in _RESULT_FIELDS})


def run_result_of(req: wire.TrialRequest, r: wire.TrialResult) -> RunResult:
    return RunResult(
        scenario=req.scenario,
        stabilizer=req.stabilizer,
        terrain=req.terrain,
        seed=req.seed,
        **{f: getattr(r, f) for f in _RESULT_FIELDS},
    )


@dataclass(frozen=True)
class _Slot:
    worker: str  # LOCAL or a worker's name
    generation: int = 0  # which appearance of that worker (a restarted worker gets new slots)


class TrialPool:
    """Slots to run trials on: ``local`` pairs on this machine, plus the slots
    of every worker on ``session``'s network when ``session`` is given.

    ``timeout_s`` bounds a remote trial (request to reply, s)."""

    def __init__(self, local: int = 1, session: Any = None, timeout_s: float = 600.0) -> None:
        if local < 0:
            raise ValueError("local slots must be >= 0")
        self.session = session
        self.timeout_s = timeout_s
        self.free: queue.Queue[_Slot] = queue.Queue()
        self.lock = threading.Lock()
        self.workers: dict[str, wire.WorkerInfo] = {}
        self.gone: set[str] = set()
        self.generation: dict[str, int] = {}
        self.done_by: Counter[str] = Counter()
        self.retries = 0
        self.local = local
        for _ in range(local):
            self.free.put(_Slot(LOCAL))
        self._sub = None
        if session is not None:
            self._sub = session.liveliness().declare_subscriber(wire.WorkerKeys.alive_all, self._on_alive, history=True)

    # ------------------------------------------------------------- workers
    def _on_alive(self, sample: Any) -> None:
        import zenoh

        name = wire.WorkerKeys.name_of_alive(str(sample.key_expr))
        if sample.kind == zenoh.SampleKind.PUT:
            # the info query must not run in Zenoh's callback thread
            threading.Thread(target=self._add_worker, args=(name,), daemon=True).start()
        else:
            with self.lock:
                self.gone.add(name)
                self.workers.pop(name, None)
            log.warning("worker %s left", name)

    def _add_worker(self, name: str) -> None:
        info = None
        try:
            for r in self.session.get(wire.WorkerKeys(name).info, timeout=5.0):
                if r.ok is not None:
                    info = wire.decode(r.ok.payload.to_bytes(), wire.WorkerInfo)
        except Exception as e:  # a closed session at shutdown, a bad reply
            log.warning("worker %s: no info: %s", name, e)
            return
        if info is None:
            log.warning("worker %s did not answer its info query", name)
            return
        with self.lock:
            if name in self.workers:
                return
            self.gone.discard(name)
            self.workers[name] = info
            gen = self.generation[name] = self.generation.get(name, 0) + 1
        log.info("worker %s on %s: %d slots", name, info.host, info.slots)
        for _ in range(info.slots):
            self.free.put(_Slot(name, gen))

    def wait_for_workers(self, n: int, timeout_s: float) -> int:
        """Wait until ``n`` workers are known (or the timeout). Returns how many are."""
        import time

        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            with self.lock:
                if len(self.workers) >= n:
                    return len(self.workers)
            time.sleep(0.1)
        with self.lock:
            return len(self.workers)

    @property
    def slots(self) -> int:
        with self.lock:
            return self.local + sum(w.slots for w in self.workers.values())

    # ----------------------------------------------------------------- run
    def run(self, opts: RunOptions, attempts: int = 3) -> RunResult:
        """Run one trial on the next free slot; blocks until it is done."""
        last_err = "no slot"
        for _ in range(attempts):
            slot = self._take()
            if slot.worker == LOCAL:
                try:
                    res = run_scenario(opts)
                finally:
                    self.free.put(slot)
                with self.lock:
                    self.done_by[LOCAL] += 1
                return res
            try:
                res = self._remote(slot.worker, opts)
            except _WorkerLost as e:
                last_err = str(e)
                with self.lock:
                    self.gone.add(slot.worker)
                    self.workers.pop(slot.worker, None)
                    self.retries += 1
                log.warning("%s: retrying elsewhere", e)
                continue  # the lost worker's slot is not returned
            self.free.put(slot)
            with self.lock:
                self.done_by[slot.worker] += 1
            return res
        raise RuntimeError(f"trial failed on {attempts} slots: {last_err}")

    def _take(self) -> _Slot:
        while True:
            try:
                slot = self.free.get(timeout=1.0)
            except queue.Empty:
                if self.slots == 0:
                    raise RuntimeError("no slots: no local pairs and no workers on the network") from None
                continue
            with self.lock:
                if slot.worker != LOCAL and (
                    slot.worker in self.gone or slot.generation != self.generation.get(slot.worker)
                ):
                    continue  # a slot of a worker that left (or of its previous run): drop it
            return slot

    def _remote(self, worker: str, opts: RunOptions) -> RunResult:
        req = request_of(opts, uuid.uuid4().hex)
        try:
            replies = list(
                self.session.get(wire.WorkerKeys(worker).trial, payload=wire.encode(req), timeout=self.timeout_s)
            )
        except Exception as e:
            raise _WorkerLost(f"worker {worker}: {e}") from None
        for r in replies:
            if r.ok is None:
                continue
            try:
                rep = wire.decode(r.ok.payload.to_bytes(), wire.TrialReply)
            except wire.WireError as e:
                raise _WorkerLost(f"worker {worker}: bad reply: {e}") from None
            if rep.id != req.id:
                continue
            if rep.retry:
                raise _WorkerLost(f"worker {worker}: {rep.error}")
            if rep.result is None:
                # the worker answered but could not run it: a run error, not a lost worker
                res = run_result_of(req, wire.TrialResult(fell=False))
                res.ok, res.error = False, f"worker {worker}: {rep.error}"
                return res
            res = run_result_of(req, rep.result)
            res.ok, res.error = rep.ok, rep.error
            return res
        raise _WorkerLost(f"worker {worker} did not answer trial {req.id} within {self.timeout_s:.0f} s")

    def close(self) -> None:
        if self._sub is not None:
            try:
                self._sub.undeclare()
            except Exception:
                pass
            self._sub = None


class _WorkerLost(RuntimeError):
    pass
