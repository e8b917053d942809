"""Beyond one machine (issue 9): containers, loopback-only services, namespaces,
and emulator and controller on two network hosts through a router."""

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml
from helpers import Collector, Net, client, require, services, spawn, stop, wait_alive

from liptrack import wire
from liptrack.lab.run import RunOptions, free_port, run_scenario

ROOT = Path(__file__).resolve().parents[2]


def test_compose_file_is_valid():
    c = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    svc = c["services"]
    assert set(svc) == {"router", "sim", "controller", "recorder", "dashboard", "ray-head", "ray-worker", "lab"}
    assert svc["router"]["image"].startswith("eclipse/zenoh")
    for name in ("sim", "controller", "recorder", "dashboard"):
        s = svc[name]
        assert s["build"]["dockerfile"] == "docker/Dockerfile" and "router" in s["depends_on"]
        assert s["environment"]["LIPTRACK_CONNECT"] == "tcp/router:7447"
        assert s["command"][0] in ("sim", "controller", "record", "dashboard")
    # batch trials on a Ray cluster, only when asked for
    for name in ("ray-head", "ray-worker", "lab"):
        assert svc[name]["profiles"] == ["batch"] and svc[name]["build"]["dockerfile"] == "docker/Dockerfile"
    assert svc["ray-head"]["entrypoint"] == ["ray"] and "--head" in svc["ray-head"]["command"]
    assert (
        "ray-head:6379" in svc["ray-worker"]["command"] and svc["lab"]["environment"]["RAY_ADDRESS"] == "ray-head:6379"
    )
    assert "sessions:/sessions" in svc["recorder"]["volumes"] and "sessions" in c["volumes"]
    assert svc["dashboard"]["ports"] == ["127.0.0.1:8080:8080"]
    assert "LIPTRACK_TOKEN" in svc["dashboard"]["environment"]
    conf = svc["router"]["volumes"][0].split(":")[0]
    assert (ROOT / "docker" / conf).resolve().exists()
    if shutil.which("docker") and subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        r = subprocess.run(
            ["docker", "compose", "-f", str(ROOT / "docker/compose.yaml"), "config", "-q"],
            capture_output=True,
            text=True,
            env=dict(os.environ, LIPTRACK_TOKEN="x"),
        )
        assert r.returncode == 0, r.stderr


def test_dockerfile_sane():
    text = (ROOT / "docker" / "Dockerfile").read_text()
    assert re.search(r"^USER liptrack$", text, re.M)  # non-root
    assert re.search(r'^ENTRYPOINT \["liptrack"\]', text, re.M)
    copied = re.findall(r"^COPY (\S+) ", text, re.M)
    for src in copied:
        assert (ROOT / src).exists(), src
    import tomllib

    packages = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]["include"]
    for pkg in packages:  # every package pip installs is in the image
        assert pkg.rstrip("*") in copied, pkg
    if shutil.which("hadolint"):
        r = subprocess.run(["hadolint", str(ROOT / "docker/Dockerfile")], capture_output=True, text=True)
        assert r.returncode == 0, r.stdout


def _listening(pid: int) -> list[str]:
    out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True).stdout
    return [line.split()[3] for line in out.splitlines() if f"pid={pid}," in line]


@pytest.mark.integration
def test_services_listen_on_loopback_only(tmp_path):
    require(None if shutil.which("ss") else "ss (iproute2) is not installed: apt-get install -y iproute2")
    net = Net()
    port = free_port()
    procs = {
        "sim": spawn(["simrobot", *net.args]),
        "controller": spawn(["controller", *net.args]),
        "recorder": spawn(["liptrack.cli", "record", *net.args, "--out", str(tmp_path / "r.mcap")]),
        "dashboard": spawn(["dashboard", *net.args, "--port", str(port)]),
        "router": spawn(["liptrack.cli", "router", "--listen", f"tcp/127.0.0.1:{free_port()}"]),
    }
    try:
        with client(net, listen=False) as s:
            wait_alive(s, net.keys.alive_dashboard, timeout=60)
            wait_alive(s, net.keys.alive_recorder, timeout=60)
            time.sleep(1.0)
        for name, p in procs.items():
            addrs = _listening(p.pid)
            for a in addrs:
                host = a.rsplit(":", 1)[0].strip("[]")
                assert host in ("127.0.0.1", "::1"), f"{name} listens on {a}"
        assert any(_listening(p.pid) for p in procs.values())
    finally:
        for p in procs.values():
            stop(p)


@pytest.mark.integration
def test_two_robots_one_network_no_crosstalk():
    """Two emulator+controller pairs on one Zenoh network: a subscriber to
    everything (``liptrack/**``) sees each robot's sensors and commands under
    its own keys only. Each emulator process has its own reset_count range, so
    a sensor or command of robot A carried under robot B's keys would show B's
    keys with A's reset counts."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    names = ["ra" + uuid.uuid4().hex[:6], "rb" + uuid.uuid4().hex[:6]]
    results = {}
    seen: list[tuple[str, bytes]] = []
    from liptrack.config import NetworkConfig
    from liptrack.net import open_session

    with open_session(NetworkConfig(robot=names[0], endpoint=endpoint)) as s:
        sub = s.declare_subscriber(
            f"{wire.PREFIX}/**", lambda smp: seen.append((str(smp.key_expr), smp.payload.to_bytes()))
        )

        def go(name: str) -> None:
            results[name] = run_scenario(
                RunOptions(scenario="walk", overrides={"steps": 2}, robot=name, endpoint=endpoint, keep_data=True)
            )

        th = [threading.Thread(target=go, args=(n,)) for n in names]
        for t in th:
            t.start()
        for t in th:
            t.join(timeout=400)
        sub.undeclare()
    for n in names:
        r = results[n]
        assert r.ok and not r.fell and r.steps_completed == 2, (n, r.error)
        last = r.data["tele"][-1]
        assert last.stale_sensors == 0 and last.bad_messages == 0, last
        # every duplicate the controller saw is one its own emulator republished
        # (lockstep, no command within republish_s): none came twice, or from
        # the other robot. How many there are depends on the machine's load
        # (0-3 alone, 59-101 here beside two busy processes): not asserted
        sim = r.data["sim_status"]
        assert sim is not None and last.duplicate_sensors <= sim.sensors_republished, (last, sim)
    resets: dict[str, dict[str, set[int]]] = {n: {"sensors": set(), "command": set()} for n in names}
    for key, payload in seen:
        robot = key.split("/")[1]
        assert robot in names, key  # nothing else on this network
        if key.endswith("/sim/sensors"):
            resets[robot]["sensors"].add(wire.decode(payload, wire.Sensors).reset_count)
        elif key.endswith("/ctrl/command"):
            resets[robot]["command"].add(wire.decode(payload, wire.Command).reset_count)
    a, b = names
    for n in names:
        assert resets[n]["sensors"] and resets[n]["command"], (n, resets[n])  # both robots were seen
        assert resets[n]["command"] <= resets[n]["sensors"]  # its commands answer its own emulator
    assert not (resets[a]["sensors"] & resets[b]["sensors"])  # two emulators, told apart
    assert not (resets[a]["command"] & resets[b]["sensors"]) and not (resets[b]["command"] & resets[a]["sensors"])


def _can_netns() -> str | None:
    if os.geteuid() != 0:
        return "needs root to create network namespaces"
    if shutil.which("ip") is None:
        return "needs iproute2 (ip)"
    r = subprocess.run(["ip", "netns", "add", "lt_probe"], capture_output=True)
    if r.returncode != 0:
        return f"cannot create network namespaces here: {r.stderr.decode().strip()}"
    subprocess.run(["ip", "netns", "del", "lt_probe"], capture_output=True)
    return None


OBSERVER = r"""
import sys, time, msgspec
from liptrack import wire
from liptrack.config import NetworkConfig
from liptrack.net import open_session
robot, endpoint = sys.argv[1], sys.argv[2]
k = wire.Keys(robot)
ev = []
with open_session(NetworkConfig(robot=robot, endpoint=endpoint), listen=False) as s:
    sub = s.declare_subscriber(k.events, lambda smp: ev.append(msgspec.json.decode(smp.payload.to_bytes())))
    t_end = time.monotonic() + 240
    started = False
    while time.monotonic() < t_end:
        alive = {str(r.ok.key_expr) for r in s.liveliness().get(k.alive_all, timeout=1.0) if r.ok}
        if not started and {k.alive_sim, k.alive_ctrl} <= alive:
            for r in s.get(k.ctrl_control, payload=wire.encode(wire.CtrlControlRequest(
                    op="start", pattern="walk", overrides={"steps": 2})), timeout=5):
                started = r.ok is not None
        if any(e["kind"] == "pattern_end" for e in ev):
            print("WALKED", [e["data"].get("steps") for e in ev if e["kind"] == "pattern_end"][0], flush=True)
            break
        if any(e["kind"] == "state" and e["data"].get("state") == "fallen" for e in ev):
            print("FELL", flush=True)
            break
        time.sleep(0.2)
    sub.undeclare()
"""


@contextlib.contextmanager
def _two_hosts(subnet: str) -> Iterator[tuple[str, str, Callable[..., subprocess.Popen]]]:
    """Hosts A (``subnet.1``) and B (``subnet.2``): two Linux network namespaces
    joined by a veth pair. Yields ``(a, b, run_in)``; ``run_in(ns, *python_args)``
    starts ``python *python_args`` in a namespace. Everything started is stopped
    and the namespaces deleted at the end."""
    tag = uuid.uuid4().hex[:4]
    a, b = f"lta{tag}", f"ltb{tag}"
    va, vb = f"va{tag}", f"vb{tag}"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs: list[subprocess.Popen] = []

    def ip(*args: str) -> None:
        subprocess.run(["ip", *args], check=True, capture_output=True)

    def run_in(ns: str, *args: str) -> subprocess.Popen:
        p = subprocess.Popen(
            ["ip", "netns", "exec", ns, sys.executable, *args],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        procs.append(p)
        return p

    ip("netns", "add", a)
    ip("netns", "add", b)
    try:
        ip("link", "add", va, "type", "veth", "peer", "name", vb)
        ip("link", "set", va, "netns", a)
        ip("link", "set", vb, "netns", b)
        ip("-n", a, "addr", "add", f"{subnet}.1/24", "dev", va)
        ip("-n", b, "addr", "add", f"{subnet}.2/24", "dev", vb)
        for ns, dev in ((a, va), (b, vb)):
            ip("-n", ns, "link", "set", dev, "up")
            ip("-n", ns, "link", "set", "lo", "up")
        yield a, b, run_in
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
        subprocess.run(["ip", "netns", "del", a], capture_output=True)
        subprocess.run(["ip", "netns", "del", b], capture_output=True)


@pytest.mark.integration
def test_emulator_and_controller_on_two_hosts_through_a_router():
    require(_can_netns())
    """Two Linux network namespaces joined by a veth pair; the router and the
    emulator on host A (10.77.0.1), the controller on host B (10.77.0.2)."""
    with _two_hosts("10.77.0") as (a, b, run_in):
        router = "tcp/10.77.0.1:7447"
        robot = "nets" + uuid.uuid4().hex[:4]
        run_in(a, "-m", "liptrack.cli", "router", "--listen", router)
        time.sleep(1.0)
        common = ["--robot", robot, "--endpoint", "tcp/127.0.0.1:7447", "--connect", router, "-q"]
        run_in(a, "-m", "simrobot", *common, "--mode", "lockstep")
        run_in(b, "-m", "controller", *common, "--mode", "lockstep")
        obs = run_in(a, "-c", OBSERVER, robot, router)
        out, err = obs.communicate(timeout=300)
        assert "WALKED 2" in out, out + err[-2000:]


def settled(read, quiet_s: float = 1.5, timeout: float = 20.0) -> int:
    """The value of ``read()`` once it has not changed for ``quiet_s`` seconds."""
    value, since = read(), time.monotonic()
    t_end = since + timeout
    while time.monotonic() < t_end:
        time.sleep(0.05)
        now = read()
        if now != value:
            value, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return value
    raise AssertionError(f"still changing after {timeout} s: {value}")


OWNER = """
import sys, time
from liptrack.config import NetworkConfig
from liptrack.net import open_session
with open_session(NetworkConfig(robot=sys.argv[1], endpoint=sys.argv[2], mesh=sys.argv[3] == "1")):
    print("ready", flush=True)
    sys.stdin.read()
"""


@pytest.mark.integration
@pytest.mark.parametrize("mesh", [True, False])
def test_services_on_one_host_link_directly_not_through_the_meeting_point(mesh, tmp_path):
    """network.mesh: the emulator and the controller, started after a third
    process that owns the meeting endpoint, go on ticking in lockstep while that
    process is frozen (SIGSTOP). Through the meeting point (the star, mesh off)
    every sensor and command waits for it: the loop stalls. (The owner gossips
    too: it tells each service of the others.)"""
    net = Net()
    conf = tmp_path / "liptrack.toml"
    conf.write_text(f"[network]\nmesh = {str(mesh).lower()}\n")
    net.args = [*net.args, "--config", str(conf)]
    owner = subprocess.Popen(
        [sys.executable, "-c", OWNER, net.robot, net.endpoint, "1" if mesh else "0"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert owner.stdout is not None and owner.stdout.readline().strip() == "ready"
    sim = spawn(["simrobot", *net.args, "--mode", "lockstep"])
    ctrl = spawn(["controller", *net.args, "--mode", "lockstep"])
    try:
        with services(sim, ctrl), client(net, listen=False) as s:
            # a pure client of the meeting point: it hears nothing while the owner is frozen
            wait_alive(s, net.keys.alive_ctrl, timeout=60)
            sensors = Collector(s, net.keys.sensors, wire.Sensors)

            def tick() -> int:
                last = sensors.snapshot()[-1:]
                return last[0].tick if last else -1

            t_end = time.monotonic() + 60
            while time.monotonic() < t_end and tick() < 200:
                time.sleep(0.1)
            assert tick() >= 200, "lockstep did not start"
            os.kill(owner.pid, signal.SIGSTOP)
            try:
                time.sleep(0.5)  # what was on its way has arrived
                t0 = tick()
                time.sleep(3.0)
                t1 = tick()
                # freeze the loop before the owner wakes: in lockstep the robot steps
                # only on a command, so the tick it reached while the owner was frozen
                # stays put while the client catches up (else the resumed lockstep,
                # hundreds of ticks a second, adds ticks made after the freeze)
                os.kill(ctrl.pid, signal.SIGSTOP)
            finally:
                os.kill(owner.pid, signal.SIGCONT)
            # the client hears nothing while the owner is frozen; after, the robot's
            # tick says what happened meanwhile (it republishes its latest sensors every
            # republish_s). Its link to the frozen owner slows each publish (a full
            # queue waits before it drops), so the bar is "not stalled": through the
            # owner it would be ~0
            try:
                reached = settled(lambda: max((m.tick for m in sensors.snapshot()), default=-1))
            finally:
                os.kill(ctrl.pid, signal.SIGCONT)
            gained = reached - t0
            assert t1 == t0, "the pure client heard the robot while the meeting point was frozen"
            if mesh:
                assert gained > 100, f"only {gained} ticks in 3 s with the meeting point frozen"
            else:
                assert gained < 50, f"{gained} ticks in 3 s through a frozen meeting point"
    finally:
        if owner.stdin is not None:
            owner.stdin.close()
        owner.wait(timeout=10)
