"""``liptrack worker``: run batch trials for other machines (issue 9).

A worker joins a Zenoh network (normally a router: ``--connect
tcp/ROUTER:7447``), declares a liveliness token under
``liptrack/_workers/alive/<name>`` and answers two queryables:

* ``liptrack/_workers/<name>/info``: a :class:`~liptrack.wire.WorkerInfo`
  (host, slots, busy);
* ``liptrack/_workers/<name>/trial``: a :class:`~liptrack.wire.TrialRequest`;
  the worker runs it as an emulator+controller pair on its own host (loopback,
  a fresh namespace) and replies with a :class:`~liptrack.wire.TrialReply`.

``slots`` trials run at once. A trial that arrives while all slots are busy
waits in the worker's queue; the dispatcher (:class:`liptrack.lab.trials.TrialPool`)
sends no more than a worker's slots, so that queue stays short.

The pairs never join the outer network: the worker removes ``$LIPTRACK_CONNECT``
from their environment, so their 200 Hz traffic stays on the worker's loopback.
"""

from __future__ import annotations

import logging
import os
import queue
import socket
import threading

import zenoh

from liptrack import __version__, wire
from liptrack.config import CONNECT_ENV, Config
from liptrack.lab.run import run_scenario
from liptrack.lab.trials import options_of, result_of
from liptrack.net import open_session

log = logging.getLogger("worker")


def default_name() -> str:
    return f"{socket.gethostname()}-{os.getpid()}".replace("/", "_").replace("*", "_")


class WorkerService:
    def __init__(self, session: zenoh.Session, name: str, slots: int) -> None:
        if slots < 1:
            raise ValueError("a worker needs at least one slot")
        self.keys = wire.WorkerKeys(name)
        self.name = name
        self.host = socket.gethostname()
        self.slots = slots
        self.busy = 0
        self.done = 0
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.jobs: queue.Queue[zenoh.Query | None] = queue.Queue()
        self.q_trial = session.declare_queryable(self.keys.trial, self._on_trial)
        self.q_info = session.declare_queryable(self.keys.info, self._on_info)
        self.token = session.liveliness().declare_token(self.keys.alive)
        self.threads = [threading.Thread(target=self._slot, name=f"slot{i}", daemon=True) for i in range(slots)]
        for t in self.threads:
            t.start()

    # ------------------------------------------------------------ callbacks
    def _on_trial(self, query: zenoh.Query) -> None:
        self.jobs.put(query)  # the run is minutes of work: never in Zenoh's thread

    def _on_info(self, query: zenoh.Query) -> None:
        with self.lock:
            info = wire.WorkerInfo(
                name=self.name,
                host=self.host,
                slots=self.slots,
                busy=self.busy,
                trials_done=self.done,
                version=__version__,
            )
        try:
            query.reply(query.key_expr, wire.encode(info))
        finally:
            query.drop()

    # ---------------------------------------------------------------- slots
    def _slot(self) -> None:
        while True:
            query = self.jobs.get()
            if query is None:
                return
            with self.lock:
                self.busy += 1
            try:
                reply = self.serve(query.payload.to_bytes() if query.payload is not None else b"")
                try:
                    query.reply(query.key_expr, wire.encode(reply))
                except Exception as e:  # the asker gave up (timeout) or the session closed
                    log.warning("trial %s: could not reply: %s", reply.id, e)
            finally:
                query.drop()
                with self.lock:
                    self.busy -= 1
                    self.done += 1

    def serve(self, body: bytes) -> wire.TrialReply:
        """Run one request (bytes of a TrialRequest); never raises."""
        try:
            req = wire.decode(body, wire.TrialRequest)
        except wire.WireError as e:
            log.warning("bad trial request: %s", e)
            return wire.TrialReply(id="", ok=False, error=f"bad request: {e}", worker=self.name, host=self.host)
        if self.stop.is_set():
            return wire.TrialReply(
                id=req.id, ok=False, error="the worker is stopping", worker=self.name, host=self.host, retry=True
            )
        opts = options_of(req)
        opts.stop = self.stop
        log.info("trial %s: %s, stabilizer %s, %d push(es)", req.id, req.scenario, req.stabilizer, len(req.pushes))
        try:
            res = run_scenario(opts)
        except Exception as e:  # a bad scenario: the run refuses before starting
            return wire.TrialReply(id=req.id, ok=False, error=str(e), worker=self.name, host=self.host)
        if self.stop.is_set():
            return wire.TrialReply(
                id=req.id, ok=False, error="the worker is stopping", worker=self.name, host=self.host, retry=True
            )
        log.info("trial %s: %s in %.1f s", req.id, "fell" if res.fell else "no fall", res.wall_s)
        return wire.TrialReply(
            id=req.id, ok=res.ok, error=res.error, worker=self.name, host=self.host, result=result_of(res)
        )

    def close(self) -> None:
        self.stop.set()  # running trials stop their pairs and answer "stopped"
        for _ in self.threads:
            self.jobs.put(None)
        for h in (self.token, self.q_trial, self.q_info):
            try:
                h.undeclare()
            except Exception:
                pass
        for t in self.threads:
            t.join(timeout=15.0)


def main(cfg: Config, name: str | None = None, slots: int = 1, stop: threading.Event | None = None) -> int:
    """Serve trials until ``stop`` is set. Returns an exit code."""
    stop = stop or threading.Event()
    os.environ.pop(CONNECT_ENV, None)  # the pairs stay on this host's loopback
    name = name or default_name()
    with open_session(cfg.network, listen=False) as session:
        svc = WorkerService(session, name, slots)
        log.info("worker %s up: %d slot(s), keys %s", name, slots, svc.keys.trial)
        print(f"liptrack worker {name}: {slots} slot(s), waiting for trials", flush=True)
        try:
            stop.wait()
        finally:
            svc.close()
    log.info("worker %s stopped after %d trials", name, svc.done)
    return 0
