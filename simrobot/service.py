"""The emulator service: serves the robot interface over Zenoh at a fixed tick.

``main(cfg, stop)`` runs until ``stop`` is set (the CLI sets it on SIGINT or
SIGTERM). Loop shape: publish sensors(k) -> wait for command(k) (lockstep) or
for the tick's deadline (realtime) -> step the physics one tick -> k+1.

Lockstep: tick k+1 is simulated only once the command answering sensors(k)
has arrived: deterministic and as fast as both processes allow. While waiting,
the sensors are republished every ``republish_s`` so a controller that starts
late (or lost a message) picks up.

Realtime: ticks on absolute wall-clock deadlines (``next += dt``). With the
realistic plant's actuation delay (pipelined) the command answering sensors(k)
is due at tick k+1's cutoff, so it has a whole tick and more to arrive; without
one, at tick k's. A command that has not arrived by its cutoff is counted late
and the previous one is reused; when it does arrive, during a later tick, it
is applied then (as a real servo amplifier keeps the newest reference it was
sent), unless a newer one came first. After ``watchdog_s`` without any command the servos hold the
last posture and the status says ``watchdog``.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from typing import Any

import zenoh

from liptrack import wire
from liptrack.config import Config
from liptrack.maths.timing_hist import TimingHist
from liptrack.net import Fifo, Latest, open_session
from liptrack.terrain_spec import parse_terrain
from simrobot.emulator import Emulator, PhysicsError, plant_delay_ticks

log = logging.getLogger("simrobot")

_PUB_SLOTS = 8
"""Realtime: the last ticks whose publish times are kept, to time their commands."""


class SimService:
    """The emulator plus its Zenoh endpoints. Use :func:`main` to run it."""

    def __init__(self, cfg: Config, session: zenoh.Session) -> None:
        self.cfg = cfg
        self.scfg = cfg.sim
        self.keys = wire.Keys(cfg.network.robot)
        self.session = session
        # a new process starts a new reset_count range, so subscribers can tell a
        # restarted emulator from the old one (its ticks start again at 0)
        boot = int.from_bytes(os.urandom(3), "little") * 1000
        nf = cfg.sim.net_faults
        from simrobot.faults import FaultyLink, NetFaults

        faults = NetFaults(nf.drop, nf.delay_s, nf.jitter_s, nf.duplicate, nf.reorder, seed=cfg.sim.seed + 1)
        delay = plant_delay_ticks(cfg.sim)
        lockstep = cfg.sim.mode == "lockstep"
        # realtime: network faults touch the sensor topic only, and nothing is resent
        self.pipelined = cfg.sim.pipeline and delay >= 1 and not (lockstep and faults.active)
        """Tick k is stepped while the controller answers it (its command acts a
        tick later): lockstep overlaps the two processes; realtime gives the
        answer a whole tick before the physics needs it."""
        self.emu = Emulator(cfg.sim, reset_count=boot, lead=1 if self.pipelined else 0)
        self.wake = threading.Event()
        # lockstep answers every tick in order: queue the commands; realtime wants the latest
        self.cmd_in: Fifo | Latest = Fifo(self.wake.set) if lockstep else Latest(self.wake.set)
        self.requests: queue.SimpleQueue[zenoh.Query] = queue.SimpleQueue()
        k = self.keys
        # DROP, never BLOCK: a dead peer must not stall the loop; lockstep recovers a
        # lost message by the emulator's republish and the controller's resend
        cc = zenoh.CongestionControl.DROP
        self.pub_sensors = session.declare_publisher(k.sensors, express=True, congestion_control=cc)
        self.pub_truth = session.declare_publisher(k.truth, express=True, congestion_control=cc)
        self.pub_status = session.declare_publisher(k.sim_status)
        self.pub_events = session.declare_publisher(k.sim_events)
        self.sub_cmd = session.declare_subscriber(k.command, self.cmd_in)
        self.queryable = session.declare_queryable(k.sim_control, self._on_query)
        self.token = session.liveliness().declare_token(k.alive_sim)
        # counters
        self.ticks_total = 0
        self.late = 0
        self.stale = 0
        self.bad = 0
        self.watchdog_trips = 0
        self.sensors_sent = 0
        """Sensor messages published (republishes included)."""
        self.sensors_republished = 0
        self.commands_applied = 0
        """Ticks whose physics ran with a fresh command answering them."""
        self.late_applied = 0
        """Realtime: commands applied a tick or more after their own tick."""
        self.applied_tick = -1
        """The tick of the command the servos follow now (-1: none since the reset)."""
        self._early: wire.Command | None = None
        """Realtime: a command that came before its tick (its predecessor late or lost)."""
        self.lead_ticks = 0
        """Pipelined: ticks stepped before any command was due (the first after a reset)."""
        self.overruns = 0
        """Realtime: deadlines missed because a tick overran its period."""
        self.realtime_report: Any = None
        self.publish_lag = TimingHist()
        """Realtime: each tick's sensors published after its deadline, s."""
        self.command_latency = TimingHist()
        """Realtime: a tick's sensors published to its command received, s."""
        self._pub_at = [(-1, 0.0)] * _PUB_SLOTS
        """Realtime: (tick k, when its sensors were published, s) in slot ``k % _PUB_SLOTS``."""
        self._truth_bytes = b""
        self.state = "waiting"
        self.last_cmd_wall = time.monotonic()
        self._last_status = 0.0
        self._sensor_bytes = b""
        self.link = FaultyLink(faults, self.pub_sensors.put) if faults.active else None

    def announce_plant(self) -> None:
        """The drawn robot, for logs (the controller never reads it)."""
        e = self.emu
        data: dict[str, object] = {"plant": self.scfg.plant, "seed": self.scfg.seed}
        if e.mismatch is not None:
            data["mismatch"] = e.mismatch.as_dict()
            data["delay_ticks"] = self.scfg.realistic.delay_ticks
            data["gyro_bias_rad_s"] = e.errors.gyro_bias.round(6).tolist()
            data["accel_bias_m_s2"] = e.errors.accel_bias.round(6).tolist()
            data["ft_offset"] = {s: v.round(4).tolist() for s, v in e.errors.ft_offset.items()}
        self.event("plant", f"plant {self.scfg.plant}, seed {self.scfg.seed}", **data)

    # ------------------------------------------------------------ callbacks
    def _on_query(self, query: zenoh.Query) -> None:
        self.requests.put(query)
        self.wake.set()

    # -------------------------------------------------------------- helpers
    def status(self) -> wire.SimStatus:
        e = self.emu
        return wire.SimStatus(
            tick=e.tick,
            t=e.tick * e.dt,
            mode=self.scfg.mode,
            state=self.state,  # type: ignore[arg-type]
            terrain=e.terrain.spec,
            dt=e.dt,
            substeps=e.substeps,
            ticks_total=self.ticks_total,
            late_commands=self.late,
            stale_commands=self.stale,
            bad_messages=self.bad,
            watchdog_trips=self.watchdog_trips,
            reset_count=e.reset_count,
            step_time_s=e.mean_step_time(),
            plant=self.scfg.plant,
            physics_warnings=e.physics_warnings,
            physics_errors=e.physics_errors,
            sensors_sent=self.sensors_sent,
            sensors_republished=self.sensors_republished,
            commands_applied=self.commands_applied,
            ticks_without_command=max(0, self.ticks_total - self.commands_applied - self.lead_ticks),
            overruns=self.overruns,
            late_applied=self.late_applied,
            publish_lag_hist=self.publish_lag.snapshot() if self.scfg.mode == "realtime" else [],
            command_latency_hist=self.command_latency.snapshot() if self.scfg.mode == "realtime" else [],
        )

    def event(self, kind: str, message: str, **data: object) -> None:
        e = self.emu
        log.info("%s: %s", kind, message)
        ev = wire.Event(source="sim", kind=kind, message=message, tick=e.tick, t=e.tick * e.dt, data=dict(data))
        self.pub_events.put(wire.encode(ev))

    def publish_sensors(self) -> None:
        """Lockstep: the sensors first (the controller is waiting for them), then the truth."""
        self._sensor_bytes = wire.encode(self.emu.sensors())
        if self.link is not None:
            self.link.send(self._sensor_bytes)
        else:
            self.pub_sensors.put(self._sensor_bytes)
        self.sensors_sent += 1
        if self.scfg.publish_truth:
            self._truth_bytes = wire.encode(self.emu.truth())
            self.pub_truth.put(self._truth_bytes)

    def maybe_status(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._last_status >= self.scfg.status_period_s:
            self._last_status = now
            self.pub_status.put(wire.encode(self.status()))

    def set_state(self, state: str) -> None:
        if state != self.state:
            prev, self.state = self.state, state
            if state == "watchdog":
                self.watchdog_trips += 1
                self.event("watchdog", f"no command for {self.scfg.watchdog_s:.3f} s: servos hold the last posture")
            elif prev == "watchdog":
                self.event("watchdog_clear", "commands resumed")
            self.maybe_status(force=True)

    def take_command(self) -> wire.Command | None:
        """The command answering the tick the physics needs next (the current
        tick, or the one before when pipelined), if it has arrived and is valid;
        a newer one waits its turn (lockstep: back in the queue; realtime: in
        ``_early``). Older ones are dropped as stale, except in realtime: there
        one newer than the command applied now is returned (a late command,
        still the controller's newest reference; the caller tells it by its
        tick)."""
        e = self.emu
        need = max(e.tick - e.lead, 0)
        while True:
            p, arrived = self.cmd_in.take_stamped()
            if p is None:
                if self._early is None or self._early.tick > need:
                    return None
                cmd, self._early = self._early, None  # realtime: its tick has come
            else:
                try:
                    cmd = wire.decode(p, wire.Command)
                except wire.WireError as ex:
                    self.bad += 1
                    log.debug("bad command: %s", ex)
                    continue
                tick, t_pub = self._pub_at[cmd.tick % _PUB_SLOTS]
                if arrived and cmd.reset_count == e.reset_count and tick == cmd.tick:
                    self.command_latency.add(arrived - t_pub)
            if cmd.reset_count != e.reset_count or cmd.tick < need:
                late = cmd.reset_count == e.reset_count and self.applied_tick < cmd.tick
                if late and isinstance(self.cmd_in, Latest):
                    return cmd
                self.stale += 1
                continue
            if cmd.tick > need:
                if isinstance(self.cmd_in, Fifo):
                    self.cmd_in.put_back(p)
                else:
                    # realtime: the one before it is late or lost; this one
                    # keeps its own tick (the servos never act ahead of time)
                    self._early = cmd
                return None
            return cmd

    def handle_requests(self) -> bool:
        """Serve pending control queries; True if the robot was reset."""
        did_reset = False
        while True:
            try:
                query = self.requests.get_nowait()
            except queue.Empty:
                return did_reset
            try:
                reply, reset = self._serve(query)
                did_reset |= reset
                query.reply(self.keys.sim_control, wire.encode(reply))
            except Exception as ex:  # never let a request kill the loop
                log.exception("control request failed")
                try:
                    query.reply(self.keys.sim_control, wire.encode(wire.SimControlReply(ok=False, error=str(ex))))
                except Exception:
                    pass
            finally:
                query.drop()

    def _serve(self, query: zenoh.Query) -> tuple[wire.SimControlReply, bool]:
        payload = query.payload.to_bytes() if query.payload is not None else b'{"op":"status"}'
        try:
            req = wire.decode(payload, wire.SimControlRequest)
        except wire.WireError as e:
            self.bad += 1
            return wire.SimControlReply(ok=False, error=str(e)), False
        e = self.emu
        if req.op == "status":
            return wire.SimControlReply(ok=True, status=self.status()), False
        if req.op == "push":
            if req.force is None or req.duration_s is None:
                return wire.SimControlReply(ok=False, error="push needs force [N] and duration_s"), False
            try:
                p = e.schedule_push(req.force, req.duration_s, req.at_s)
            except ValueError as ex:
                return wire.SimControlReply(ok=False, error=str(ex)), False
            self.event(
                "push",
                f"push {req.force} N for {req.duration_s} s at t={p.t_start:.3f} s",
                force=list(req.force),
                duration_s=req.duration_s,
                at_s=p.t_start,
            )
            return wire.SimControlReply(ok=True, status=self.status()), False
        if req.op in ("reset", "terrain"):
            terrain = req.terrain
            if req.op == "terrain" and terrain is None:
                return wire.SimControlReply(ok=False, error="terrain needs a terrain spec"), False
            if terrain is not None:
                try:
                    parse_terrain(terrain)
                except ValueError as ex:
                    return wire.SimControlReply(ok=False, error=str(ex)), False
            e.reset(terrain=terrain, seed=req.seed)
            self.event(
                "reset", f"robot reset (terrain {e.terrain.spec})", terrain=e.terrain.spec, reset_count=e.reset_count
            )
            self.announce_plant()
            self.state = "waiting"
            self.last_cmd_wall = time.monotonic()
            return wire.SimControlReply(ok=True, status=self.status()), True
        return wire.SimControlReply(ok=False, error=f"unknown op {req.op}"), False

    def step(self) -> bool:
        """Step one tick; False if the physics diverged (then the robot is reset)."""
        try:
            self.emu.step()
            self.ticks_total += 1
            return True
        except PhysicsError as ex:
            self.event("physics_error", f"{ex}; the robot is reset", physics_errors=self.emu.physics_errors)
            log.error("%s: the robot is reset", ex)
            self.emu.reset()
            self.maybe_status(force=True)
            return False

    # ----------------------------------------------------------------- loops
    def _lead_ticks(self) -> bool:
        """Pipelined, on the first command: the ticks its physics does not need
        yet (the servos hold the stand posture). False if the physics diverged."""
        while self.emu.tick < self.emu.lead:
            self.lead_ticks += 1
            if not self.step():
                return False
            self.publish_sensors()
        return True

    def run_lockstep(self, stop: threading.Event) -> None:
        """Tick k+1 is simulated once the command its physics needs has arrived:
        the one answering sensors(k), or, pipelined, sensors(k-1) (the plant's
        actuation delay makes them the same physics). While waiting, the
        latest sensors are republished every ``republish_s``."""
        self.announce_plant()
        self.publish_sensors()  # tick 0: every run starts from its answer
        self.maybe_status(force=True)
        last_pub = time.monotonic()
        while not stop.is_set():
            self.wake.wait(timeout=self.scfg.republish_s)
            self.wake.clear()
            if self.handle_requests():
                self.publish_sensors()  # reset: tick 0 again
                last_pub = time.monotonic()
                continue
            while not stop.is_set():
                cmd = self.take_command()
                now = time.monotonic()
                if cmd is None:
                    break
                self.last_cmd_wall = now
                self.set_state("running")
                if not self._lead_ticks():
                    self.publish_sensors()  # tick 0 again
                    break
                self.emu.set_command(cmd.q_ref)
                self.commands_applied += 1
                if self.step():
                    self.publish_sensors()
                else:  # diverged: the robot was reset
                    self.publish_sensors()  # tick 0 again
                last_pub = time.monotonic()
                self.maybe_status()
            now = time.monotonic()
            if now - last_pub >= self.scfg.republish_s:
                # the latest tick, same bytes (the controller answers it and, for
                # a pipelined plant, the tick before it again); its truth too,
                # for a recorder or judge that joined after it was first sent
                self.pub_sensors.put(self._sensor_bytes)
                if self._truth_bytes:
                    self.pub_truth.put(self._truth_bytes)
                self.sensors_sent += 1
                self.sensors_republished += 1
                last_pub = now
            if now - self.last_cmd_wall > self.scfg.watchdog_s:
                self.set_state("waiting")
            self.maybe_status()

    def run_realtime(self, stop: threading.Event) -> None:
        """Ticks on absolute deadlines (``next += dt``). Each tick: publish the
        sensors prepared for this deadline (sleeping, then spinning the last
        ``spin_s``); take the command this tick's physics needs as soon as it
        arrives, or at the cutoff (the next deadline minus the time a step
        takes); step the physics and prepare the next sensors in the slack
        before the next deadline. Pipelined (an actuation delay of a tick or
        more) that command is the one answering the previous tick's sensors,
        which so has a whole tick more to arrive; else the one answering the
        sensors just published. A command missing at the cutoff is counted
        late and the previous one is reused; the watchdog holds the servos
        after ``watchdog_s``."""
        from liptrack.realtime import GcPause, IoThreadsKeeper, io_priority, tick_thread

        self.announce_plant()
        sc = self.scfg
        dt = self.emu.dt
        self.realtime_report = tick_thread(sc.rt_priority, sc.rt_cpu)
        # the meeting point's Zenoh threads for each peer start as the peer connects
        io_keeper = IoThreadsKeeper(io_priority(sc.rt_priority))
        gcp = GcPause()
        self.last_cmd_wall = time.monotonic()
        self.state = "waiting"
        budget = 0.001  # s a step (physics + sensors) takes: measured below
        deadline = time.perf_counter()
        self._prepare_sensors()
        try:
            while not stop.is_set():
                t_pub = time.perf_counter()
                self._publish_prepared()
                self.publish_lag.add(t_pub - deadline)
                self._pub_at[self.emu.tick % _PUB_SLOTS] = (self.emu.tick, t_pub)
                self.maybe_status()
                next_deadline = deadline + dt
                cutoff = next_deadline - min(0.8 * dt, 1.5 * budget + 0.0003)
                # the command this tick's physics runs with: the one answering
                # the sensors just published or, pipelined, the tick before's
                # (none yet in the first tick after a reset)
                want = self.emu.tick - self.emu.lead
                cmd = None
                reset = False
                while True:
                    if self.handle_requests():
                        reset = True
                        break
                    if want < 0:
                        break
                    got = self.take_command()
                    if got is not None:
                        if got.tick == want:
                            cmd = got
                        else:
                            # an earlier tick's command, after its cutoff: the servos
                            # take it now; this tick's may still come
                            self.apply(got, late=True)
                    # pipelined, the step also waits for the answer to the sensors
                    # just sent (or the cutoff), so that it does not take the CPU
                    # while the two processes exchange them
                    if cmd is not None and (self.emu.lead == 0 or self._early is not None):
                        break
                    remaining = cutoff - time.perf_counter()
                    if remaining <= 0.0:
                        break
                    self.wake.wait(min(remaining, 0.002))
                    self.wake.clear()
                if reset:  # the robot restarted: its tick 0 now
                    self.last_cmd_wall = time.monotonic()
                    self.applied_tick = -1
                    self._early = None
                    self._prepare_sensors()
                    deadline = time.perf_counter()
                    continue
                now = time.monotonic()
                if cmd is not None:
                    self.apply(cmd, late=False)
                elif want < 0:
                    self.lead_ticks += 1
                elif self.state == "running":
                    self.late += 1  # reuse the previous command this tick
                    if now - self.last_cmd_wall > sc.watchdog_s:
                        self.set_state("watchdog")
                t0 = time.perf_counter()
                self.step()
                self._prepare_sensors()
                budget = 0.9 * budget + 0.1 * (time.perf_counter() - t0)
                gcp.idle()
                # to the next deadline: sleep, then spin the last part
                now_p = time.perf_counter()
                if next_deadline - now_p > 0.002:
                    io_keeper.maybe(now_p)
                if now_p > next_deadline + dt:
                    # overloaded: skip the missed deadlines instead of bursting
                    missed = int((now_p - next_deadline) // dt)
                    self.overruns += missed
                    next_deadline += missed * dt
                if next_deadline - now_p > sc.spin_s:
                    time.sleep(next_deadline - now_p - sc.spin_s)
                while time.perf_counter() < next_deadline:
                    pass
                deadline = next_deadline
        finally:
            gcp.close()

    def apply(self, cmd: wire.Command, late: bool) -> None:
        """Realtime: the servos follow ``cmd`` from this tick on. ``late``: it
        answers an earlier tick (newer than the one applied), counted in
        ``late_applied``; else it answers this tick (``commands_applied``)."""
        self.last_cmd_wall = time.monotonic()
        self.emu.set_command(cmd.q_ref)
        self.applied_tick = cmd.tick
        if late:
            self.late_applied += 1
        else:
            self.commands_applied += 1
        self.set_state("running")

    def _prepare_sensors(self) -> None:
        """Encode this tick's sensors (and truth) now, to publish them at the deadline."""
        self._sensor_bytes = wire.encode(self.emu.sensors())
        self._truth_bytes = wire.encode(self.emu.truth()) if self.scfg.publish_truth else b""

    def _publish_prepared(self) -> None:
        if self.link is not None:
            self.link.send(self._sensor_bytes)
        else:
            self.pub_sensors.put(self._sensor_bytes)
        self.sensors_sent += 1
        if self._truth_bytes:
            self.pub_truth.put(self._truth_bytes)

    def close(self) -> None:
        if self.link is not None:
            self.link.close()
        for h in (self.token, self.queryable, self.sub_cmd):
            try:
                h.undeclare()
            except Exception:
                pass


def main(cfg: Config, stop: threading.Event | None = None) -> int:
    """Run the emulator until ``stop`` is set. Returns a process exit code."""
    import sys

    stop = stop or threading.Event()
    # a Zenoh callback waiting for the GIL waits at most this long (the default
    # 5 ms switch interval delays a command by up to a whole tick)
    sys.setswitchinterval(0.0005)
    with open_session(cfg.network) as session:
        svc = SimService(cfg, session)
        log.info(
            "emulator up: robot %s, mode %s, terrain %s, dt %.4f s x %d substeps, keys %s",
            cfg.network.robot,
            cfg.sim.mode,
            svc.emu.terrain.spec,
            cfg.sim.dt,
            cfg.sim.substeps,
            svc.keys.ns,
        )
        try:
            if cfg.sim.mode == "lockstep":
                svc.run_lockstep(stop)
            else:
                svc.run_realtime(stop)
        finally:
            svc.maybe_status(force=True)
            svc.close()
    log.info("emulator stopped after %d ticks", svc.ticks_total)
    return 0
