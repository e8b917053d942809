"""The web dashboard (Viser): live 3D robot, ZMP/CoM and support polygon, plots
that read like the paper's figures, live gain tuning, actions, session replay.

``main(cfg, stop)`` serves it until ``stop`` is set. Viser keeps one GUI state
on the server, so every browser sees the same values and a change made in one
shows in the others.
"""

from __future__ import annotations

import hmac
import logging
import os
import threading
import time
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import viser
import zenoh

from dashboard.robot_mesh import robot_meshes, terrain_mesh
from dashboard.state import PLOTS, Live, ParamForm, Timeline, identified_t_p_of, poles_text, status_markdown
from liptrack import wire
from liptrack.config import Config
from liptrack.maths.rotations import matrix_to_quat
from liptrack.net import open_session
from liptrack.session.scene import Scene, SceneBuilder

log = logging.getLogger("dashboard")

LOOPBACK = ("127.0.0.1", "localhost", "::1")
POINT_COLORS = {
    "zmp_meas": (230, 40, 40),
    "zmp_ref": (250, 170, 40),
    "zmp_mod": (220, 40, 220),
    "com_ground": (40, 90, 250),
    "capture_point": (40, 220, 220),
}
PUSH_DIRECTIONS = {"forward": (1.0, 0.0), "backward": (-1.0, 0.0), "left": (0.0, 1.0), "right": (0.0, -1.0)}


class DashboardError(RuntimeError):
    pass


class Dashboard:
    def __init__(self, cfg: Config, session: zenoh.Session, host: str, port: int, token: str) -> None:
        self.cfg = cfg
        self.session = session
        self.robot = cfg.network.robot
        self.keys = wire.Keys(self.robot)
        self.token = token
        self.writes_need_token = host not in LOOPBACK
        if self.writes_need_token and not token:
            raise DashboardError(
                f"serving on {host} (beyond loopback) needs a write token: set dashboard.token or $LIPTRACK_TOKEN"
            )
        self.server = viser.ViserServer(host=host, port=port, label="liptrack", verbose=False)
        self.port = self.server.get_port()
        if port != 0 and self.port != port:
            self.server.stop()
            raise DashboardError(f"port {port} is in use (Viser would have moved to {self.port}); choose --port")
        self.live = Live()
        self.live.history = self.live.history.__class__(cfg.dashboard.window_s)
        self.builder = SceneBuilder()
        self.form = ParamForm()
        self.timeline: Timeline | None = None
        self.replay_playing = False
        self.replay_t = 0.0
        self.source = "live"
        self.subs: list[Any] = []
        self._build_scene()
        self._build_gui()
        self._subscribe()
        self._refresh_params()

    # ------------------------------------------------------------- 3D scene
    def _build_scene(self) -> None:
        sc = self.server.scene
        sc.add_grid("/ground", width=8.0, height=8.0, position=(2.0, 0.0, 0.0), cell_size=0.1, section_size=1.0)
        self.terrain_handle = None
        self.terrain_spec = "flat"
        self.body_handles: dict[str, Any] = {}
        for name, bm in robot_meshes().items():
            fr = sc.add_frame(f"/robot/{name}", show_axes=False)
            for i, (v, f, rgb) in enumerate(bm.parts):
                sc.add_mesh_simple(f"/robot/{name}/g{i}", v, f, color=rgb)
            self.body_handles[name] = fr
        self.point_handles = {
            k: sc.add_icosphere(f"/markers/{k}", radius=0.015, color=c) for k, c in POINT_COLORS.items()
        }
        empty = np.zeros((1, 2, 3))
        self.poly_handle = sc.add_line_segments("/markers/support", empty, (40, 200, 40), thickness=0.006)
        self.trail_handle = sc.add_line_segments("/markers/trails", empty, (40, 90, 250), thickness=0.003)
        self.force_handle = sc.add_line_segments("/markers/forces", empty, (240, 240, 40), thickness=0.008)
        self.steps_handle = sc.add_line_segments("/markers/footsteps", empty, (150, 150, 150), thickness=0.003)

    def _set_terrain(self, spec: str) -> None:
        if spec == self.terrain_spec:
            return
        self.terrain_spec = spec
        if self.terrain_handle is not None:
            self.terrain_handle.remove()
            self.terrain_handle = None
        try:
            m = terrain_mesh(spec, self.cfg.sim.slope_start_m)
        except ValueError:
            return
        if m is not None:
            self.terrain_handle = self.server.scene.add_mesh_simple("/terrain", m[0], m[1], color=(140, 140, 130))

    def draw(self, scene: Scene, tele: wire.Telemetry | None) -> None:
        if "com_ground" in scene.points:
            self.live.trail_com.append(scene.points["com_ground"].copy())
        if "zmp_meas" in scene.points:
            self.live.trail_zmp.append(scene.points["zmp_meas"].copy())
        if not self.server.get_clients():
            # nobody watches: the scene's setters (a message each) cost a third
            # of a core at 30 Hz; a browser that connects gets the next frame
            return
        with self.server.atomic():
            for name, (p, R) in scene.bodies.items():
                h = self.body_handles.get(name)
                if h is not None:
                    h.position = p
                    h.wxyz = matrix_to_quat(R)
            for k, h in self.point_handles.items():
                p = scene.points.get(k)
                h.visible = p is not None
                if p is not None:
                    h.position = p + np.array([0, 0, 0.005])
            if len(scene.polygon) >= 2:
                P = np.array(scene.polygon) + np.array([0, 0, 0.003])
                self.poly_handle.points = np.stack([P, np.roll(P, -1, axis=0)], axis=1)
            if scene.forces:
                self.force_handle.points = np.array([[o, o + f / 1000.0] for o, f in scene.forces.values()])
            if len(self.live.trail_com) > 2:
                T = np.array(self.live.trail_com) + np.array([0, 0, 0.004])
                self.trail_handle.points = np.stack([T[:-1], T[1:]], axis=1)

    # -------------------------------------------------------------------- GUI
    def _build_gui(self) -> None:
        g = self.server.gui
        self.gui_robot = g.add_dropdown(
            "Robot", (self.robot,), initial_value=self.robot, hint="robots seen on the Zenoh network (liptrack/<robot>)"
        )
        self.gui_status = g.add_markdown("connecting...")
        self.gui_follow = g.add_checkbox("Camera follows the robot", initial_value=True)
        tabs = g.add_tab_group()
        with tabs.add_tab("Live"):
            with g.add_folder("Actions"):
                self.gui_token = g.add_text("Access token", initial_value="", visible=self.writes_need_token)
                self.gui_pattern = g.add_dropdown(
                    "Pattern", ("stand", "walk", "turn", "pavement"), initial_value="walk"
                )
                self.gui_steps = g.add_number("Steps", initial_value=10, min=1, max=50, step=1)
                self.gui_start = g.add_button("Start")
                self.gui_upload = g.add_upload_button("Upload pattern (CSV)")
                self.gui_stop = g.add_button("Stop")
                self.gui_stab = g.add_checkbox("Stabilizer on", initial_value=True)
                self.gui_push_dir = g.add_dropdown("Push direction", tuple(PUSH_DIRECTIONS), initial_value="left")
                self.gui_push_imp = g.add_slider("Push impulse [N s]", min=0.0, max=40.0, step=0.5, initial_value=6.0)
                self.gui_push = g.add_button("Push")
                self.gui_reset = g.add_button("Reset robot and controller")
                self.gui_action_msg = g.add_markdown("")
            with g.add_folder("Plots"):
                self.plots = {}
                for key, (title, series) in PLOTS.items():
                    from viser import uplot

                    data = (np.zeros(1), *[np.zeros(1) for _ in series])
                    ser = (
                        uplot.Series(label="t [s]"),
                        *[
                            uplot.Series(label=lbl, stroke=c, width=1.5)
                            for (lbl, _p), c in zip(
                                series, ("#1f77b4", "#7fb7e4", "#d62728", "#ff9f0e", "#b04ec4", "#2ca02c")
                            )
                        ],
                    )
                    self.plots[key] = g.add_uplot(data, ser, title=title, aspect=1.8)
        with tabs.add_tab("Tuning"):
            self.gui_params: dict[str, Any] = {}
            self.gui_param_box = g.add_folder("Parameters")
            self.gui_apply = g.add_button("Apply")
            self.gui_undo = g.add_button("Undo")
            self.gui_param_msg = g.add_markdown("")
            self.gui_poles = g.add_markdown("")
            with g.add_folder("Identified T_p (experiment step-response)"):
                self.gui_sr_path = g.add_text("step-response.json", initial_value="results/step-response.json")
                self.gui_sr_apply = g.add_button("Apply identified T_p")
        with tabs.add_tab("Replay"):
            files = self._session_files()
            self.gui_file = g.add_dropdown("Session", files or ("(none)",), initial_value=(files or ("(none)",))[0])
            self.gui_rescan = g.add_button("Rescan sessions/")
            self.gui_session_upload = g.add_upload_button("Upload session (.mcap)")
            self.gui_load = g.add_button("Open")
            self.gui_slider = g.add_slider("Time [s]", min=0.0, max=1.0, step=0.005, initial_value=0.0)
            self.gui_play = g.add_button("Play / pause")
            self.gui_speed = g.add_dropdown("Speed", ("0.25", "0.5", "1", "2", "4"), initial_value="1")
            self.gui_back = g.add_button("-1 tick")
            self.gui_fwd = g.add_button("+1 tick")
            self.gui_live = g.add_button("Back to live")
            self.gui_marks = g.add_markdown("")
        self._wire_gui()

    def _session_files(self) -> tuple[str, ...]:
        folder = Path(self.cfg.recorder.folder)
        if not folder.exists():
            return ()
        return tuple(sorted((str(p) for p in folder.rglob("*.mcap")), reverse=True)[:200])

    def _check_token(self) -> bool:
        if not self.writes_need_token:
            return True
        ok = hmac.compare_digest(str(self.gui_token.value), self.token)
        if not ok:
            self.gui_action_msg.content = "**refused:** a valid access token is needed for actions"
        return ok

    def _wire_gui(self) -> None:
        @self.gui_robot.on_update
        def _(_e: Any) -> None:
            if self.gui_robot.value != self.robot:
                self.switch_robot(str(self.gui_robot.value))

        @self.gui_start.on_click
        def _(_e: Any) -> None:
            if self._check_token():
                ov = {"steps": int(self.gui_steps.value)} if self.gui_pattern.value != "stand" else None
                self._control(op="start", pattern=self.gui_pattern.value, overrides=ov)

        @self.gui_upload.on_upload
        def _(_e: Any) -> None:
            if self._check_token():
                f = self.gui_upload.value
                self._control(op="start", pattern_csv=f.content.decode("utf-8", errors="replace"))

        @self.gui_stop.on_click
        def _(_e: Any) -> None:
            if self._check_token():
                self._control(op="stop")

        @self.gui_stab.on_update
        def _(_e: Any) -> None:
            if self._check_token():
                self._control(op="stabilizer", on=bool(self.gui_stab.value))

        @self.gui_push.on_click
        def _(_e: Any) -> None:
            if self._check_token():
                dx, dy = PUSH_DIRECTIONS[self.gui_push_dir.value]
                dur = 0.1
                f = float(self.gui_push_imp.value) / dur
                self._sim(wire.SimControlRequest(op="push", force=[dx * f, dy * f, 0.0], duration_s=dur))

        @self.gui_reset.on_click
        def _(_e: Any) -> None:
            if self._check_token():
                self._sim(wire.SimControlRequest(op="reset"))
                self._control(op="reset")
                self.live.trail_com.clear()
                self.live.history.clear()

        @self.gui_apply.on_click
        def _(_e: Any) -> None:
            if self._check_token():
                self.apply_params()

        @self.gui_sr_apply.on_click
        def _(_e: Any) -> None:
            if self._check_token():
                self.apply_identified_t_p(str(self.gui_sr_path.value))

        @self.gui_undo.on_click
        def _(_e: Any) -> None:
            if self._check_token():
                prev = self.form.undo_set()
                if prev:
                    self._send_params(prev, record_undo=False)

        @self.gui_rescan.on_click
        def _(_e: Any) -> None:
            self.gui_file.options = self._session_files() or ("(none)",)

        @self.gui_session_upload.on_upload
        def _(_e: Any) -> None:
            f = self.gui_session_upload.value
            d = Path(self.cfg.recorder.folder) / "uploads"
            d.mkdir(parents=True, exist_ok=True)
            p = d / Path(f.name).name
            p.write_bytes(f.content)
            self.gui_file.options = self._session_files() or ("(none)",)
            self.gui_file.value = str(p)

        @self.gui_load.on_click
        def _(_e: Any) -> None:
            self.open_session(str(self.gui_file.value))

        @self.gui_slider.on_update
        def _(_e: Any) -> None:
            if self.timeline is not None and not self.replay_playing:
                self.replay_t = float(self.gui_slider.value)
                self.show_replay_frame()

        @self.gui_play.on_click
        def _(_e: Any) -> None:
            if self.timeline is not None:
                self.replay_playing = not self.replay_playing

        @self.gui_back.on_click
        def _(_e: Any) -> None:
            self._step_replay(-1)

        @self.gui_fwd.on_click
        def _(_e: Any) -> None:
            self._step_replay(+1)

        @self.gui_live.on_click
        def _(_e: Any) -> None:
            self.source = "live"
            self.replay_playing = False

    # ------------------------------------------------------------- requests
    def _control(self, **kw: Any) -> wire.CtrlControlReply | None:
        try:
            for r in self.session.get(
                self.keys.ctrl_control, payload=wire.encode(wire.CtrlControlRequest(**kw)), timeout=5.0
            ):
                if r.ok is not None:
                    rep = wire.decode(r.ok.payload.to_bytes(), wire.CtrlControlReply)
                    self.gui_action_msg.content = (
                        f"{kw['op']}: ok" if rep.ok else f"**{kw['op']} refused:** {rep.error}"
                    )
                    return rep
        except Exception as e:
            self.gui_action_msg.content = f"**{kw.get('op')} failed:** {e}"
            return None
        self.gui_action_msg.content = "**no controller answered**"
        return None

    def _sim(self, req: wire.SimControlRequest) -> None:
        try:
            for r in self.session.get(self.keys.sim_control, payload=wire.encode(req), timeout=5.0):
                if r.ok is not None:
                    rep = wire.decode(r.ok.payload.to_bytes(), wire.SimControlReply)
                    self.gui_action_msg.content = f"{req.op}: ok" if rep.ok else f"**{req.op} refused:** {rep.error}"
                    return
        except Exception as e:
            self.gui_action_msg.content = f"**{req.op} failed:** {e}"
            return
        self.gui_action_msg.content = "**no emulator answered**"

    def _params_query(self, obj: Any | None) -> dict[str, Any] | None:
        kw = {} if obj is None else {"payload": msgspec.json.encode(obj)}
        try:
            for r in self.session.get(self.keys.params, timeout=5.0, **kw):
                if r.ok is not None:
                    return msgspec.json.decode(r.ok.payload.to_bytes())
        except Exception:
            return None
        return None

    def _refresh_params(self) -> None:
        rep = self._params_query({"describe": True})
        if rep is None:
            return
        self.form.load(rep)
        if not self.gui_params:
            self._build_param_controls()
        self._show_params()

    def _build_param_controls(self) -> None:
        g = self.server.gui
        # one group: the browser lays the panel out once, not once per control
        with self.server.atomic(), self.gui_param_box:
            for name, d in self.form.describe.items():
                v = self.form.shown(name)
                label = (f"{name} [{d['unit']}]" if d.get("unit") else name) + self.form.label_note(name)
                rng = ""
                if d.get("min") is not None:
                    rng = f" ({d['min']:g} .. {d['max']:g})"
                if d["kind"] == "bool":
                    h = g.add_checkbox(label, initial_value=bool(v), hint=d["doc"])
                elif d["kind"] == "choice":
                    h = g.add_dropdown(label, tuple(d["choices"]), initial_value=str(v), hint=d["doc"])
                elif d["kind"] in ("vec3", "poles"):
                    if v is None:
                        v = [0.0, 0.0, 0.0]
                    h = g.add_vector3(label, initial_value=tuple(float(x) for x in v), step=0.001, hint=d["doc"] + rng)
                else:
                    # fine enough for the smallest gains (foot_p_double: 2.5e-4 of at most 2e-3)
                    hi = d.get("max")
                    step = min(1e-4, hi / 1000.0) if hi is not None and 0.0 < hi < 0.1 else 1e-4
                    h = g.add_number(label, initial_value=float(v), step=step, hint=d["doc"] + rng)
                self.gui_params[name] = h

    def _show_params(self) -> None:
        for name, h in self.gui_params.items():
            v = self.form.shown(name)
            if v is None:
                continue
            h.value = tuple(v) if isinstance(v, list) else v
        self.gui_param_msg.content = self.form.message
        self.gui_poles.content = poles_text(self.form.implied)

    def edited_params(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, h in self.gui_params.items():
            v = h.value
            out[name] = list(v) if isinstance(v, tuple) else v
        return out

    def apply_params(self) -> bool:
        sent = self.form.changes(self.edited_params())
        if not sent:
            self.form.message = "nothing changed"
            self._show_params()
            return False
        return self._send_params(sent)

    def apply_identified_t_p(self, path: str) -> bool:
        """Set t_p to the T_p a step-response experiment identified (its JSON,
        on the dashboard's host); K follows unless it is set directly."""
        tp, why = identified_t_p_of(path)
        if tp is None:
            self.form.message = f"not applied: {why}"
            self._show_params()
            return False
        return self._send_params({"t_p": tp})

    def _send_params(self, sent: dict[str, Any], record_undo: bool = True) -> bool:
        rep = self._params_query(sent)
        if rep is None:
            self.form.message = "no controller answered"
            self._show_params()
            return False
        stack = list(self.form.undo_stack)
        ok = self.form.applied(sent, rep)
        if not record_undo:
            self.form.undo_stack = stack
        self._show_params()  # a rejected value returns to the value in force
        return ok

    # ---------------------------------------------------------------- replay
    def open_session(self, path: str) -> None:
        try:
            self.timeline = Timeline(path)
        except Exception as e:
            self.gui_marks.content = f"**cannot open {path}:** {e}"
            return
        self.source = "replay"
        self.replay_t = 0.0
        self.gui_slider.max = max(self.timeline.duration, 0.01)
        self.gui_slider.value = 0.0
        marks = "  \n".join(f"{t:7.2f} s  {m}" for t, m in self.timeline.marks[:40])
        self.gui_marks.content = f"**{Path(path).name}**: {self.timeline.duration:.1f} s  \n{marks}"
        self.show_replay_frame()

    def _step_replay(self, d: int) -> None:
        tl = self.timeline
        if tl is None or not tl.frames:
            return
        self.replay_playing = False
        i = min(max(tl.index_at(self.replay_t) + d, 0), len(tl.frames) - 1)
        self.replay_t = tl.frames[i]["t"]
        self.gui_slider.value = self.replay_t
        self.show_replay_frame()

    def show_replay_frame(self) -> None:
        tl = self.timeline
        if tl is None or not tl.frames:
            return
        fr = tl.frames[tl.index_at(self.replay_t)]
        b = SceneBuilder(self.builder.kin)
        for k in ("sensors", "truth", "tele"):
            if fr.get(k) is not None:
                b.update(fr[k])
        sc = b.build()
        if sc is not None:
            self.draw(sc, fr.get("tele"))
        self.replay_frame = fr

    # ------------------------------------------------------------ zenoh side
    def _subscribe(self) -> None:
        live = self.live
        k = self.keys
        dec = {
            t: msgspec.json.Decoder(t) for t in (wire.Sensors, wire.Truth, wire.Telemetry, wire.SimStatus, wire.Event)
        }

        def on(t: type, fn: Any) -> Any:
            def cb(sample: zenoh.Sample) -> None:
                try:
                    fn(dec[t].decode(sample.payload.to_bytes()))
                except (msgspec.DecodeError, msgspec.ValidationError):
                    return

            return cb

        def set_(attr: str) -> Any:
            def f(m: Any) -> None:
                setattr(live, attr, m)

            return f

        self.subs = [
            self.session.declare_subscriber(k.sensors, on(wire.Sensors, set_("sensors"))),
            self.session.declare_subscriber(k.truth, on(wire.Truth, set_("truth"))),
            self.session.declare_subscriber(k.telemetry, on(wire.Telemetry, live.on_tele)),
            self.session.declare_subscriber(k.sim_status, on(wire.SimStatus, self._on_sim_status)),
            self.session.declare_subscriber(k.events, on(wire.Event, live.events.append)),
            self.session.declare_subscriber(k.sim_events, on(wire.Event, live.events.append)),
            self.session.declare_subscriber(f"{k.ns}/recorder/events", on(wire.Event, live.events.append)),
            self.session.liveliness().declare_subscriber(k.alive_all, self._on_alive, history=True),
        ]
        self.token_alive = self.session.liveliness().declare_token(k.alive_dashboard)
        if not getattr(self, "_robots_sub", None):
            self.robots_changed = False
            self._robots_sub = self.session.liveliness().declare_subscriber(
                f"{wire.PREFIX}/*/alive/*", self._on_any_alive, history=True
            )

    def _on_alive(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        self.live.alive[name] = sample.kind == zenoh.SampleKind.PUT

    def _on_any_alive(self, sample: zenoh.Sample) -> None:
        parts = str(sample.key_expr).split("/")
        if len(parts) >= 4 and sample.kind == zenoh.SampleKind.PUT and parts[1] not in self.live.robots:
            self.live.robots.add(parts[1])
            self.robots_changed = True

    def switch_robot(self, robot: str) -> None:
        """Show another robot of the network: resubscribe under liptrack/<robot>."""
        self._undeclare()
        self.robot = robot
        self.keys = wire.Keys(robot)
        history = self.live.history.__class__(self.cfg.dashboard.window_s)
        robots = self.live.robots
        self.live = Live(history=history)
        self.live.robots = robots
        self.form = ParamForm()
        self._subscribe()
        self._refresh_params()

    # ------------------------------------------------------------------ loop
    def run(self, stop: threading.Event) -> None:
        period = 1.0 / self.cfg.dashboard.rate_hz
        next_t = time.perf_counter()
        last_plot = last_status = last_params = 0.0
        params_version = -1
        while not stop.is_set():
            now = time.perf_counter()
            live = self.live
            if self.source == "live":
                if live.sim_status is not None:
                    self._set_terrain(live.sim_status.terrain)
                self.builder.sensors, self.builder.truth, self.builder.tele = live.sensors, live.truth, live.tele
                sc = self.builder.build()
                if sc is not None:
                    self.draw(sc, live.tele)
                if self.gui_follow.value and live.truth is not None:
                    self.follow_camera(live.truth.base_pos)
                if now - last_plot > 0.25 and self.server.get_clients():
                    last_plot = now
                    with live.lock:
                        for key, h in self.plots.items():
                            h.data = live.history.series(key)
            elif self.replay_playing and self.timeline is not None:
                self.replay_t += period * float(self.gui_speed.value)
                if self.replay_t >= self.timeline.duration:
                    self.replay_t = self.timeline.duration
                    self.replay_playing = False
                self.gui_slider.value = self.replay_t
                self.show_replay_frame()
            if now - last_status > 0.5:
                last_status = now
                if self.robots_changed:
                    self.robots_changed = False
                    self.gui_robot.options = tuple(sorted(self.live.robots | {self.robot}))
                self.gui_status.content = status_markdown(live) + (
                    f"  \n**replay:** {self.replay_t:.2f} s" if self.source == "replay" else ""
                )
                te = live.tele
                if te is not None and te.params_version != params_version and now - last_params > 0.5:
                    params_version = te.params_version
                    last_params = now
                    self._refresh_params()  # a change made elsewhere shows here
            next_t += period
            d = next_t - time.perf_counter()
            if d > 0:
                stop.wait(d)
            else:
                next_t = time.perf_counter()

    def _on_sim_status(self, st: wire.SimStatus) -> None:
        live = self.live
        with live.lock:
            live.sim_status = st
            live.health.update(st, time.monotonic())

    def follow_camera(self, pos: list[float]) -> None:
        """Keep every client's camera on the robot (the "follow" toggle): the
        target moves with the pelvis, the camera keeps its offset."""
        target = np.array([pos[0], pos[1], 0.8])
        for client in self.server.get_clients().values():
            cam = client.camera
            offset = np.asarray(cam.position) - np.asarray(cam.look_at)
            with client.atomic():
                cam.look_at = tuple(target)
                cam.position = tuple(target + offset)

    def _undeclare(self) -> None:
        """Undeclare this robot's subscribers and the liveliness token (a closed
        session may refuse: ignored)."""
        for h in (*self.subs, self.token_alive):
            try:
                h.undeclare()
            except Exception:
                pass

    def close(self) -> None:
        self._undeclare()
        self.server.stop()


def main(cfg: Config, stop: threading.Event | None = None, ready: Any = None) -> int:
    """Serve the dashboard until ``stop`` is set. ``ready(url)`` is called once serving."""
    from liptrack.realtime import background

    stop = stop or threading.Event()
    d = cfg.dashboard
    background(d.nice)  # never take the ticks' CPU
    token = d.token or os.environ.get("LIPTRACK_TOKEN", "")
    with open_session(cfg.network) as session:
        try:
            dash = Dashboard(cfg, session, d.host, d.port, token)
        except DashboardError as e:
            log.error("%s", e)
            print(f"liptrack dashboard: {e}", flush=True)
            return 2
        url = f"http://{d.host if d.host not in ('0.0.0.0', '::') else '127.0.0.1'}:{dash.port}"
        log.info("dashboard on %s (robot %s)", url, cfg.network.robot)
        if ready is not None:
            ready(url)
        try:
            dash.run(stop)
        finally:
            dash.close()
    return 0
