"""The controller daemon: the stabilizer closing the loop over Zenoh at 5 ms.

``main(cfg, stop)`` runs until ``stop`` is set. Each tick is
read -> update -> write: take the newest sensor message, run the
:class:`~controller.stabilizer.Stabilizer` on the pattern sample of this tick,
publish the joint command. The loop is driven by the sensor messages (one
command answers each sensor tick, with the same tick index); in realtime mode
it is also supervised on absolute deadlines (``next += dt``): ticks answered
after their deadline are counted late. Subscriber callbacks only store the
latest payload; parameter and control requests are applied at tick
boundaries; telemetry is encoded and published by a separate thread.

States::

    idle -> calibrating -> standing <-> walking
                 any -> fallen (feedback stops, command held) -> reset -> idle
                 any -> no_sensors (command held) -> back when sensors return

The controller subscribes to ``<ns>/sim/sensors`` and nothing else from the
robot: never to simulator truth.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import zenoh

from controller.motion.kinematics import Kinematics
from controller.motion.pattern import SUPPORT_NAMES, Pattern, gait_overrides
from controller.motion.pattern_info import pattern_info
from controller.motion.pattern_io import PatternFileError, builtin_cached, load_csv
from controller.motion.pattern_worker import ensure_cached
from controller.params import check_config, implied, validate_set
from controller.stabilizer import Reference, Stabilizer
from liptrack import wire
from liptrack.config import Config
from liptrack.maths.rotations import mean_yaw, yaw_of
from liptrack.memstats import process_memory
from liptrack.net import Fifo, Latest, open_session
from liptrack.params import ParamError, ParamSet, describe, get_params
from liptrack.realtime import GcPause, IoThreadsKeeper, io_priority, normal_thread, tick_thread

log = logging.getLogger("controller")


def _l(v: Any) -> Any:
    if v is None:
        return None
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple):
        return list(v)
    return v


class Core:
    """Everything of the daemon but the network: state machine, patterns,
    parameters, the stabilizer. ``step(sensors)`` returns the command and the
    telemetry of one tick. Testable without Zenoh."""

    def __init__(self, cfg: Config, kin: Kinematics | None = None) -> None:
        self.cfg = cfg
        c = cfg.controller
        self.dt = c.dt
        self.kin = kin or Kinematics()
        self.params = ParamSet(c.gains, c.thresholds, c.landing)
        self.params_version = 0
        self.stab = Stabilizer(self.kin, c.gains, c.thresholds, dt=c.dt, landing=c.landing)
        self.stand = builtin_cached("stand", self.kin, dt=c.dt, duration_s=1.0)
        self.events: list[tuple[str, str, dict[str, Any]]] = []
        self.started: list[tuple[Pattern, int, int, np.ndarray]] = []
        """Patterns started and not yet announced: (pattern, tick, reset_count, world_from_pattern)."""
        # pattern generation (seconds of CPU) must never inherit the tick's realtime priority
        self.executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pattern", initializer=normal_thread)
        # start its thread now: the first request must not wait for it
        self.executor.submit(int)
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        self.stab.reset()
        self.state = "idle"
        self.reason: str | None = None
        self.state_t0 = 0  # tick when the state began
        self.calib: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.q_hold: np.ndarray | None = None
        self.pattern: Pattern | None = None
        self.k = 0
        """The pattern sample played at this tick: ``tick - k0_tick``."""
        self.k0_tick = 0
        """The sensor tick at which the current pattern's sample 0 is played."""
        self.calibrated = False
        self.stand_ref: Reference | None = None
        self._post: tuple[str, int] | None = None
        """What :meth:`finish_step` has left to do of the last tick (None: nothing)."""
        self.queued: Future | tuple[str, Pattern] | None = None
        self.queued_name: str | None = None
        self.stop_requested = False
        self.autostarted = False
        self.world_from_pattern = np.zeros(3)  # x, y, yaw of the current pattern's frame
        self.pattern_origin_next = np.zeros(3)
        self.last_cmd: np.ndarray | None = None
        self.last_tick = -1
        self.step_tick = -1
        """The tick of the last :meth:`step` (-1: none since the reset)."""
        self.reset_count = -1
        self.ticks = 0

    def event(self, kind: str, message: str, **data: Any) -> None:
        log.info("%s: %s", kind, message)
        self.events.append((kind, message, data))

    def set_state(self, state: str, tick: int, reason: str | None = None) -> None:
        if state != self.state:
            self.event(
                "state",
                f"{self.state} -> {state}" + (f": {reason}" if reason else ""),
                state=state,
                previous=self.state,
                reason=reason,
            )
            self.state = state
            self.state_t0 = tick
        self.reason = reason

    # -------------------------------------------------------------- patterns
    def ref_of(self, p: Pattern, k: int, standing: bool = False) -> Reference:
        k = min(max(k, 0), p.n - 1)
        nxt = None if standing else p.next_foothold(k)
        return Reference(
            p.frames(k),
            p.joints[k],
            p.zmp[k],
            p.com[k],
            np.zeros(3) if standing else p.com_vel[k],
            "double" if standing else SUPPORT_NAMES[int(p.support[k])],
            None if standing else p.swing_progress(k),
            nxt,
        )

    def request_start(
        self, name: str | None, file: str | None, csv_text: str | None, overrides: dict[str, float] | None
    ) -> str:
        """Queue a pattern; it starts once standing has settled. Returns a message."""
        if self.state == "fallen":
            raise ValueError("the robot has fallen: reset first")
        if self.state == "walking":
            raise ValueError(f"already walking ({self.pattern.name if self.pattern else '?'}): stop first")
        if self.state == "no_sensors":
            raise ValueError("no sensors from the robot: is the emulator running?")
        if sum(x is not None for x in (name, file, csv_text)) != 1:
            raise ValueError("start needs exactly one of pattern, pattern_file, pattern_csv")
        if file is not None or csv_text is not None:
            if csv_text is not None:
                import tempfile

                with tempfile.NamedTemporaryFile("w", suffix=".csv", delete=False) as f:
                    f.write(csv_text)
                    path = f.name
            else:
                path = str(file)
            try:
                pat = load_csv(path)
            except PatternFileError as e:
                raise ValueError(str(e)) from None
            finally:
                if csv_text is not None:
                    Path(path).unlink(missing_ok=True)
            if abs(pat.dt - self.dt) > 1e-9:
                raise ValueError(f"pattern dt {pat.dt} s differs from the control period {self.dt} s")
            self.queued = ("file", pat.prepare())
            self.queued_name = pat.name
            return f"pattern {pat.name} ({pat.duration:.1f} s) queued"
        ov = gait_overrides(name, overrides)
        self.queued = self.executor.submit(self._generate, name, ov)
        self.queued_name = name
        return f"pattern {name} queued"

    def _generate(self, name: str, overrides: dict[str, Any]) -> Pattern:
        """Runs in the pattern thread. A pattern not in the cache is generated
        in a child process (:mod:`controller.motion.pattern_worker`), never
        beside the tick in this interpreter; then it is loaded from the cache.
        Where the cache cannot be written, it is generated here, with
        kinematics of its own (Pinocchio's data is not thread-safe, and the
        tick uses ``self.kin``)."""
        ensure_cached(name, self.dt, overrides)
        return builtin_cached(name, None, self.dt, None, True, **overrides).prepare()

    def request_stop(self) -> str:
        if self.state == "walking":
            self.stop_requested = True
            return "stopping at the next double support"
        self.queued = None
        self.queued_name = None
        return "nothing to stop" if self.state != "walking" else "stopping"

    def set_params(self, request: Any) -> None:
        new = validate_set(self.params, request)
        self.params = new
        self.params_version += 1
        self.stab.set_gains(new.gains)
        self.stab.thresholds = new.thresholds
        self.stab.landing_params = new.landing
        self.event("params", f"parameters set: {sorted(request)}", set=request, version=self.params_version)

    # ----------------------------------------------------------------- tick
    def step(self, s: wire.Sensors) -> np.ndarray:
        """One tick for a new sensor message (already validated, tick fresh):
        :meth:`step_command`, then :meth:`finish_step`."""
        cmd = self.step_command(s)
        self.finish_step()
        return cmd

    def step_command(self, s: wire.Sensors) -> np.ndarray:
        """The part of a tick the command needs: returns the joint references.
        What only follows from it (the log, the fall check, a pattern's start
        or end) is left to :meth:`finish_step`, so a service sends the command
        first; a pending finish is done here if it was not called."""
        self.finish_step()
        c = self.cfg.controller
        tick = s.tick
        q = np.asarray(s.q)
        gyro = np.asarray(s.gyro)
        accel = np.asarray(s.accel)
        ft_r = np.asarray(s.ft_r)
        ft_l = np.asarray(s.ft_l)
        self.ticks += 1
        # robot ticks since the last step: more than one where realtime missed
        # some sensors; the stabilizer's filters advance by all of them
        ticks_since = tick - self.step_tick if 0 <= self.step_tick < tick else 1
        self.step_tick = tick
        st = self.state
        n_cal = max(1, int(round(c.calibrate_s / self.dt)))
        n_ramp = max(1, int(round(c.ramp_s / self.dt)))
        if st == "idle":
            self.q_hold = q.copy()
            self.set_state("calibrating", tick)
            st = self.state
        if st == "calibrating":
            assert self.q_hold is not None
            if tick - self.state_t0 >= n_cal // 3:  # skip the first third: the hold settles
                self.calib.append((gyro, accel, q))
            ref = self.ref_of(self.stand, 0, standing=True)
            elapsed = tick - self.state_t0
            if elapsed < n_cal:
                ref.joints = self.q_hold
            else:
                if not self.calibrated:  # once, at the first tick past n_cal (realtime may skip one)
                    self.calibrated = True
                    g = np.mean([x[0] for x in self.calib], axis=0)
                    a = np.mean([x[1] for x in self.calib], axis=0)
                    span_s = (len(self.calib) - 1) * self.dt
                    b = self.stab.calibrate(g, a, self.calib[0][2], self.calib[-1][2], span_s)
                    self.event(
                        "calibrated",
                        f"gyro bias {np.round(b, 4).tolist()} rad/s (mean rate {np.round(g, 4).tolist()}, "
                        f"less the pelvis' settling {np.round(g - b, 4).tolist()})",
                        gyro_bias=b.tolist(),
                    )
                r = min(1.0, (elapsed - n_cal + 1) / n_ramp)
                r = r * r * (3 - 2 * r)
                ref.joints = (1 - r) * self.q_hold + r * self.stand.joints[0]
            cmd = self.stab.cycle(
                q, gyro, accel, ft_r, ft_l, ref, feedback=False, elapsed_ticks=ticks_since, finish=False
            )
            if elapsed >= n_cal + n_ramp:
                self.stand_ref = self.ref_of(self.stand, 0, standing=True)
                self.world_from_pattern = np.zeros(3)
                self.set_state("standing", tick)
            return self._out(cmd)
        if st == "fallen":
            cmd = self.last_cmd if self.last_cmd is not None else q.copy()
            ref = self.stand_ref or self.ref_of(self.stand, 0, standing=True)
            self.stab.cycle(q, gyro, accel, ft_r, ft_l, ref, feedback=False, elapsed_ticks=ticks_since, finish=False)
            return self._out(cmd)
        if st == "standing":
            assert self.stand_ref is not None
            cmd = self.stab.cycle(q, gyro, accel, ft_r, ft_l, self.stand_ref, elapsed_ticks=ticks_since, finish=False)
            self._post = ("standing", tick)
            return self._out(cmd)
        # walking
        assert self.pattern is not None
        p = self.pattern
        # the pattern follows the robot's clock: a sensor tick the controller
        # missed (realtime) skips its sample instead of slowing the walk down
        self.k = min(max(tick - self.k0_tick, 0), p.n - 1)
        ref = self.ref_of(p, self.k)
        cmd = self.stab.cycle(q, gyro, accel, ft_r, ft_l, ref, elapsed_ticks=ticks_since, finish=False)
        self._post = ("walking", tick)
        return self._out(cmd)

    def finish_step(self) -> None:
        """The rest of the tick :meth:`step_command` began: the stabilizer's
        log, then the fall check and the pattern's start or end, in that
        order (as one step did them); nothing if done already."""
        post, self._post = self._post, None
        self.stab.finish_log()
        if post is None:
            return
        kind, tick = post
        if kind == "standing":
            self._check_fall(tick)
            settled = (tick - self.state_t0) * self.dt >= self.cfg.controller.settle_s
            if self.state == "standing" and settled:
                self._maybe_start(tick)
        elif kind == "walking":
            assert self.pattern is not None
            p = self.pattern
            self._check_fall(tick)
            if self.state == "walking":
                end = self.k >= p.n - 1
                stop_here = (
                    self.stop_requested
                    and int(p.support[self.k]) == 0
                    and (self.k + 1 < p.n and int(p.support[self.k + 1]) == 0)
                )
                if end or stop_here:
                    self.stand_ref = self.ref_of(p, self.k, standing=True)
                    self.event(
                        "pattern_end",
                        f"{p.name} {'stopped' if stop_here and not end else 'done'} at t = {p.t[self.k]:.2f} s",
                        pattern=p.name,
                        steps=p.steps_completed(self.k),
                    )
                    self.stop_requested = False
                    self.set_state("standing", tick)

    def _maybe_start(self, tick: int) -> None:
        if self.queued is None and self.cfg.controller.autostart and not self.autostarted:
            self.autostarted = True
            self.request_start(self.cfg.controller.autostart, None, None, None)
        if self.queued is None:
            return
        if isinstance(self.queued, Future):
            if not self.queued.done() and self.cfg.controller.mode == "realtime":
                return  # realtime never waits: the walk starts once its pattern is ready
            try:
                # lockstep waits for it (wall time only), so the walk starts at the
                # same tick however long the generation takes: runs stay deterministic
                pat = self.queued.result()
            except Exception as e:
                self.event("pattern_error", f"pattern generation failed: {e}")
                self.queued = None
                self.queued_name = None
                return
        else:
            pat = self.queued[1]
        self.queued = None
        self.queued_name = None
        # chain the new pattern's frame onto where the robot stands now
        if self.stand_ref is not None and self.pattern is not None:
            fr = self.stand_ref.frames
            mid = 0.5 * (fr.p_r + fr.p_l)
            yaw = mean_yaw(yaw_of(fr.rot_r), yaw_of(fr.rot_l))
            wx, wy, wyaw = self.world_from_pattern
            cz, sz = math.cos(wyaw), math.sin(wyaw)
            self.world_from_pattern = np.array(
                [wx + cz * mid[0] - sz * mid[1], wy + sz * mid[0] + cz * mid[1], wyaw + yaw]
            )
        self.pattern = pat
        self.k = 0
        self.k0_tick = tick + 1
        self.set_state("walking", tick)
        self.event(
            "pattern_start",
            f"{pat.name}: {pat.duration:.1f} s, {len(pat.footsteps)} steps",
            pattern=pat.name,
            duration_s=pat.duration,
            steps=len(pat.footsteps),
            world_from_pattern=self.world_from_pattern.tolist(),
        )
        # the announcement (wire.PatternInfo) is built off the tick path by the
        # service; sample 0 is played at the next sensor tick
        self.started.append((pat, tick + 1, self.reset_count, self.world_from_pattern.copy()))

    def _check_fall(self, tick: int) -> None:
        why = self.stab.fall_reason()
        if why is not None:
            self.set_state("fallen", tick, why)
            self.queued = None
            self.queued_name = None

    def _out(self, cmd: np.ndarray) -> np.ndarray:
        self.last_cmd = cmd
        return cmd

    # ------------------------------------------------------------ telemetry
    def telemetry(
        self, s: wire.Sensors, compute_s: float, latency_s: float, counters: dict[str, int]
    ) -> wire.Telemetry:
        L = self.stab.log
        p = self.pattern
        gd = L.get("ground", (0.0, 0.0, 0.0, 0.0))
        return wire.Telemetry(
            tick=s.tick,
            t=s.t,
            reset_count=s.reset_count,
            state=self.state,
            reason=self.reason,
            stabilizer=bool(self.params.gains.stabilizer),
            pattern=p.name if (p is not None and self.state == "walking") else None,
            pattern_t=float(p.t[min(self.k, p.n - 1)]) if (p is not None and self.state == "walking") else 0.0,
            pattern_duration=p.duration if (p is not None and self.state == "walking") else 0.0,
            support=L.get("support", "double"),
            zmp_ref=_l(L["zmp_ref"]),
            zmp_mod=_l(L["zmp_mod"]),
            zmp_meas=_l(L["zmp_meas"]),
            com_ref=_l(L["com_ref"]),
            com=_l(L["com"]),
            com_vel_ref=_l(L["com_vel_ref"]),
            com_vel=_l(L["com_vel"]),
            capture_point=_l(L["capture_point"]),
            cp_margin=float(L["cp_margin"]),
            hull=[list(map(float, v)) for v in L["hull"]],
            f_ref_r=_l(L["f_ref_r"]),
            f_ref_l=_l(L["f_ref_l"]),
            f_r=_l(L["f_r"]),
            f_l=_l(L["f_l"]),
            tau_ref_r=_l(L["tau_ref_r"]),
            tau_ref_l=_l(L["tau_ref_l"]),
            tau_r=_l(L["tau_r"]),
            tau_l=_l(L["tau_l"]),
            alpha=L["alpha"],
            foot_r=_l(L["foot_r"]),
            foot_l=_l(L["foot_l"]),
            z_ctrl=float(L["z_ctrl"]),
            pelvis_roll_ctrl=float(L["pelvis_roll"]),
            chest_mod=_l(L["chest"]),
            chest_rpy=_l(L["chest_rpy"]),
            chest_rpy_ref=_l(L["chest_rpy_ref"]),
            pelvis_rpy=_l(L["pelvis_rpy"]),
            pelvis_rpy_ref=_l(L["pelvis_rpy_ref"]),
            landing=_l(L["landing"]),
            gyro_bias=_l(L["gyro_bias"]),
            K=_l(self.stab.K),
            params_version=self.params_version,
            ground=[float(x) for x in gd],
            world_from_pattern=self.world_from_pattern.tolist(),
            compute_s=compute_s,
            timing={
                k[2:]: float(L[k]) for k in ("t_estimation", "t_kinematics", "t_com_zmp", "t_posture_force", "t_ik")
            },
            latency_s=latency_s,
            **counters,
        )

    def status(self, sim_alive: bool) -> wire.CtrlStatus:
        p = self.pattern if self.state == "walking" else None
        return wire.CtrlStatus(
            state=self.state,
            reason=self.reason,
            stabilizer=bool(self.params.gains.stabilizer),
            pattern=p.name if p else (self.queued_name if self.queued is not None else None),
            pattern_t=float(p.t[min(self.k, p.n - 1)]) if p else 0.0,
            pattern_duration=p.duration if p else 0.0,
            tick=max(self.last_tick, 0),
            params_version=self.params_version,
            ticks_total=self.ticks,
            sim_alive=sim_alive,
            memory=process_memory(),
        )


class ControllerService:
    """The :class:`Core` on Zenoh."""

    def __init__(self, cfg: Config, session: zenoh.Session, kin: Kinematics | None = None) -> None:
        self.cfg = cfg
        self.c = cfg.controller
        self.keys = wire.Keys(cfg.network.robot)
        self.session = session
        self.core = Core(cfg, kin)
        self.wake = threading.Event()
        # lockstep answers every sensor tick in order (the emulator may send the
        # next one before this one is answered); realtime wants the latest
        self.sensor_in: Fifo | Latest = Fifo(self.wake.set) if self.c.mode == "lockstep" else Latest(self.wake.set)
        self.recent_cmds: dict[int, bytes] = {}
        """The last few commands by tick, resent when their sensors are republished."""
        self.requests: queue.SimpleQueue[tuple[str, zenoh.Query]] = queue.SimpleQueue()
        k = self.keys
        # DROP, never BLOCK: a dead peer must not stall the loop; lockstep recovers a
        # lost message by the emulator's republish and the controller's resend
        cc = zenoh.CongestionControl.DROP
        self.pub_cmd = session.declare_publisher(k.command, express=True, congestion_control=cc)
        self.pub_events = session.declare_publisher(k.events)
        self.sub_sensors = session.declare_subscriber(k.sensors, self.sensor_in)
        self.q_control = session.declare_queryable(k.ctrl_control, lambda q: self._enqueue("control", q))
        self.q_params = session.declare_queryable(k.params, lambda q: self._enqueue("params", q))
        self.token = session.liveliness().declare_token(k.alive_ctrl)
        self.sim_alive = False
        self.sim_seen = False
        self.sub_alive = session.liveliness().declare_subscriber(k.alive_sim, self._on_alive, history=True)
        # telemetry off the tick path
        self.tele_q: queue.Queue[Any] = queue.Queue(maxsize=200)
        """Telemetry, pattern announcements (tuples) and None (stop), for the publishing thread."""
        self.pub_tele = session.declare_publisher(k.telemetry, express=False, congestion_control=cc)
        # the pattern's announcement (tens of kB, so fragmented) must arrive:
        # dropped, a run or a replay has no pattern to judge the walk by. BLOCK
        # (this thread, off the tick, may wait for the queue) at a lower
        # priority than the tick's messages, so it never delays them
        self.pub_pattern = session.declare_publisher(
            k.pattern, congestion_control=zenoh.CongestionControl.BLOCK, priority=zenoh.Priority.DATA_LOW
        )
        self.tele_thread = threading.Thread(target=self._tele_loop, name="telemetry", daemon=True)
        self.tele_thread.start()
        self.counters = {
            "late_ticks": 0,
            "stale_sensors": 0,
            "duplicate_sensors": 0,
            "bad_messages": 0,
            "sensor_gaps": 0,
        }
        self.last_sensor_wall = time.monotonic()
        self.tele_dropped = 0
        self.realtime_report: Any = None

    # ------------------------------------------------------------ callbacks
    def _enqueue(self, kind: str, query: zenoh.Query) -> None:
        self.requests.put((kind, query))
        self.wake.set()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        self.sim_alive = sample.kind == zenoh.SampleKind.PUT
        self.sim_seen = self.sim_seen or self.sim_alive
        self.wake.set()

    def _tele_loop(self) -> None:
        while True:
            msg = self.tele_q.get()
            if msg is None:
                return
            try:
                if isinstance(msg, tuple):  # a pattern started: announce it (large, built here)
                    self.pub_pattern.put(wire.encode(pattern_info(*msg)))
                else:
                    self.pub_tele.put(wire.encode(msg))
            except Exception:  # a closed session at shutdown
                return

    # -------------------------------------------------------------- helpers
    def publish_events(self) -> None:
        core = self.core
        while core.events:
            kind, message, data = core.events.pop(0)
            ev = wire.Event(
                source="ctrl",
                kind=kind,
                message=message,
                tick=max(core.last_tick, 0),
                t=max(core.last_tick, 0) * core.dt,
                data=data,
            )
            self.pub_events.put(wire.encode(ev))

    def handle_requests(self) -> None:
        while True:
            try:
                kind, query = self.requests.get_nowait()
            except queue.Empty:
                return
            try:
                body = query.payload.to_bytes() if query.payload is not None else b""
                if kind == "params":
                    reply = self._serve_params(body)
                else:
                    reply = wire.encode(self._serve_control(body))
                query.reply(query.key_expr, reply)
            except Exception as e:
                log.exception("request failed")
                try:
                    query.reply(query.key_expr, msgspec.json.encode({"ok": False, "error": str(e)}))
                except Exception:
                    pass
            finally:
                query.drop()
            self.publish_events()

    def _serve_params(self, body: bytes) -> bytes:
        core = self.core
        err = None
        ok = True
        if body.strip():
            if len(body) > wire.MAX_PAYLOAD_BYTES:
                req: Any = None
                err = "payload too large"
            else:
                try:
                    req = msgspec.json.decode(body)
                except msgspec.DecodeError as e:
                    req, err = None, f"not JSON: {e}"
            if err is None:
                if isinstance(req, dict) and req.get("describe") is True and len(req) == 1:
                    return msgspec.json.encode(
                        {
                            "ok": True,
                            "error": None,
                            "params": get_params(core.params),
                            "describe": describe(),
                            **implied(core.params),
                        }
                    )
                try:
                    core.set_params(req)
                except ParamError as e:
                    err = str(e)
            if err is not None:
                ok = False
                core.counters_rejected = getattr(core, "counters_rejected", 0) + 1
                core.event("params_rejected", f"parameter set rejected: {err}", request=_safe(req), error=err)
        out = {
            "ok": ok,
            "error": err,
            "params": get_params(core.params),
            "version": core.params_version,
            **implied(core.params),
        }
        return msgspec.json.encode(out)

    def _serve_control(self, body: bytes) -> wire.CtrlControlReply:
        core = self.core
        try:
            req = wire.decode(body or b'{"op":"status"}', wire.CtrlControlRequest)
        except wire.WireError as e:
            self.counters["bad_messages"] += 1
            return wire.CtrlControlReply(ok=False, error=str(e), status=core.status(self.sim_alive))
        try:
            if req.op == "start":
                msg = core.request_start(req.pattern, req.pattern_file, req.pattern_csv, req.overrides)
                core.event("start_request", msg)
            elif req.op == "stop":
                core.event("stop_request", core.request_stop())
            elif req.op == "stabilizer":
                if req.on is None:
                    raise ValueError("stabilizer needs on: true or false")
                core.set_params({"stabilizer": bool(req.on)})
            elif req.op == "reset":
                core.reset()
                core.event("reset", "controller reset: recalibrating")
        except (ValueError, ParamError) as e:
            core.event("refused", f"{req.op} refused: {e}", op=req.op)
            return wire.CtrlControlReply(ok=False, error=str(e), status=core.status(self.sim_alive))
        return wire.CtrlControlReply(ok=True, status=core.status(self.sim_alive))

    # ----------------------------------------------------------------- loop
    def run(self, stop: threading.Event) -> None:
        core = self.core
        dt = core.dt
        realtime = self.c.mode == "realtime"
        gcp = None
        if realtime:
            # the helper threads exist already (telemetry) or drop back (patterns)
            self.realtime_report = tick_thread(self.c.rt_priority, self.c.rt_cpu, self.c.lock_memory)
            gcp = GcPause()
        try:
            self._loop(stop, core, dt, realtime, gcp)
        finally:
            if gcp is not None:
                gcp.close()

    def _loop(self, stop: threading.Event, core: Core, dt: float, realtime: bool, gcp: GcPause | None) -> None:
        io_keeper = IoThreadsKeeper(io_priority(self.c.rt_priority) if realtime else 0)
        while not stop.is_set():
            if gcp is not None:
                gcp.idle()
            io_keeper.maybe(time.perf_counter())  # between ticks, as the emulator does
            if not self.sensor_in.pending():
                self.wake.wait(timeout=0.01)
                self.wake.clear()
            self.handle_requests()
            payload = self.sensor_in.take()
            now = time.monotonic()
            if payload is None:
                gone = self.sim_seen and not self.sim_alive  # liveliness: a killed emulator shows at once
                # lockstep: a lost message is republished by the emulator after 50 ms: wait longer
                timeout = self.c.sensor_timeout_s if realtime else max(self.c.sensor_timeout_s, 0.2)
                if (gone or now - self.last_sensor_wall > timeout) and core.state not in ("idle", "no_sensors"):
                    self.prev_state = core.state
                    core.set_state(
                        "no_sensors",
                        core.last_tick,
                        f"no sensors for {self.c.sensor_timeout_s * 1000:.0f} ms"
                        + ("" if self.sim_alive else " (emulator gone)"),
                    )
                self.publish_events()
                continue
            t_arrival = time.perf_counter()
            try:
                s = wire.decode(payload, wire.Sensors)
            except wire.WireError:
                self.counters["bad_messages"] += 1
                continue
            self.last_sensor_wall = now
            joined = s.reset_count != core.reset_count
            if joined:
                if core.reset_count != -1:
                    core.event("robot_reset", f"the robot restarted (reset {s.reset_count}): controller reset")
                    core.reset()
                core.reset_count = s.reset_count
                # joining a robot at tick k > 0: lockstep may wait for the command
                # of k-1 too (pipelined), so answer up to two ticks before
                core.last_tick = s.tick - 1 - min(2, s.tick) if not realtime else s.tick - 1
                self.recent_cmds.clear()
            if s.tick == core.last_tick:
                # republished: its command, or (pipelined lockstep) the one before
                # it, was lost; answer both again, in order
                self.counters["duplicate_sensors"] += 1
                for t in (s.tick - 1, s.tick):
                    again = self.recent_cmds.get(t)
                    if again is not None:
                        self.pub_cmd.put(again)
                continue
            if s.tick < core.last_tick:
                self.counters["stale_sensors"] += 1  # out of order
                continue
            skipped = s.tick - core.last_tick - 1
            if skipped > 0 and not joined:
                self.counters["sensor_gaps"] += 1
            if core.state == "no_sensors":
                core.set_state(getattr(self, "prev_state", "standing"), s.tick, None)
            core.last_tick = s.tick
            t0 = time.perf_counter()
            cmd = core.step_command(s)
            compute = time.perf_counter() - t0
            q_ref = cmd.tolist()
            if skipped > 0 and not realtime:
                # lockstep waits for the command of every tick (pipelined, of the
                # one before): answer the lost ticks with this reference
                for t in range(max(s.tick - 2, s.tick - skipped), s.tick):
                    fill = wire.encode(wire.Command(tick=t, q_ref=q_ref, reset_count=s.reset_count))
                    self.recent_cmds[t] = fill
                    self.pub_cmd.put(fill)
            cmd_bytes = wire.encode(wire.Command(tick=s.tick, q_ref=q_ref, reset_count=s.reset_count))
            self.pub_cmd.put(cmd_bytes)
            self.recent_cmds[s.tick] = cmd_bytes
            while len(self.recent_cmds) > 4:
                del self.recent_cmds[next(iter(self.recent_cmds))]
            latency = time.perf_counter() - t_arrival
            if realtime and latency > dt:
                self.counters["late_ticks"] += 1
            # the command is out: the rest of the tick (log, fall check, a
            # pattern's start or end) before the telemetry that reports it
            core.finish_step()
            if self.c.telemetry and "zmp_ref" in core.stab.log:
                # after the command: off the tick's critical path, and in this
                # thread, so no other Python thread competes for the GIL during
                # the next tick (a helper thread encoding it did, in lockstep)
                try:
                    self.pub_tele.put(wire.encode(core.telemetry(s, compute, latency, dict(self.counters))))
                except Exception:  # a closed session at shutdown
                    self.tele_dropped += 1
            while core.started:
                self.tele_q.put(core.started.pop(0))  # rare: may wait for a slot
            if core.events:
                self.publish_events()

    def close(self) -> None:
        self.tele_q.put(None)
        self.tele_thread.join(timeout=1.0)
        self.core.executor.shutdown(wait=False, cancel_futures=True)
        for h in (self.token, self.q_control, self.q_params, self.sub_sensors, self.sub_alive):
            try:
                h.undeclare()
            except Exception:
                pass


def _safe(x: Any) -> Any:
    try:
        msgspec.json.encode(x)
        return x
    except Exception:
        return repr(x)[:200]


def main(cfg: Config, stop: threading.Event | None = None, kin: Kinematics | None = None) -> int:
    """Run the controller daemon until ``stop`` is set. Returns an exit code.

    Raises :class:`~liptrack.config.ConfigError` if the configured gains do not
    give a stable closed loop (eq. 27)."""
    import sys

    check_config(cfg.controller)
    stop = stop or threading.Event()
    # a Zenoh callback waiting for the GIL waits at most this long (the default
    # 5 ms switch interval can delay the sensors by a whole tick)
    sys.setswitchinterval(0.0005)
    with open_session(cfg.network) as session:
        svc = ControllerService(cfg, session, kin)
        log.info("controller up: robot %s, mode %s, keys %s", cfg.network.robot, cfg.controller.mode, svc.keys.ns)
        try:
            svc.run(stop)
        finally:
            svc.close()
    log.info("controller stopped after %d ticks", svc.core.ticks)
    return 0
