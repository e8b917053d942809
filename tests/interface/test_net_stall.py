"""A subscriber process that stalls (a VM's host takes its CPU, a debugger, a
swap-in) loses nothing while the stall is shorter than the link lease: its
messages wait in the TCP buffers and arrive when it runs again. With a lease
shorter than the stall the link is closed and reopened, and everything
published meanwhile is lost (the soak's monitor lost 221 of 5,691 sensor
messages so in one CI run)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
import zenoh
from helpers import Net, client

SUBSCRIBER = r"""
import json, sys, threading
from liptrack.config import NetworkConfig
from liptrack.net import open_session
robot, endpoint, key = sys.argv[1:4]
seen = []
first = threading.Event()
def on(sample):
    seen.append(int.from_bytes(sample.payload.to_bytes()[:8], "little"))
    first.set()
with open_session(NetworkConfig(robot=robot, endpoint=endpoint), listen=False) as s:
    sub = s.declare_subscriber(key, on)
    first.wait(30)
    print("ready", flush=True)
    sys.stdin.read()
    sub.undeclare()
    print(json.dumps(seen), flush=True)
"""


@pytest.mark.integration
def test_a_subscriber_stalled_for_1_5_s_loses_no_message():
    net = Net()
    key = f"{net.keys.ns}/stall"
    stop_pub = threading.Event()
    with client(net) as s:  # owns the meeting endpoint, as the emulator does
        pub = s.declare_publisher(key, express=True, congestion_control=zenoh.CongestionControl.DROP)
        body = bytearray(2000)  # about a sensor message's size

        def publish() -> None:
            n = 0
            while not stop_pub.is_set():
                body[:8] = n.to_bytes(8, "little")
                pub.put(bytes(body))
                n += 1
                time.sleep(0.005)

        t = threading.Thread(target=publish, daemon=True)
        t.start()
        sub = subprocess.Popen(
            [sys.executable, "-c", SUBSCRIBER, net.robot, net.endpoint, key],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=dict(os.environ, PYTHONPATH=os.getcwd()),
        )
        try:
            assert sub.stdout is not None and sub.stdout.readline().strip() == "ready"
            time.sleep(0.5)
            os.kill(sub.pid, signal.SIGSTOP)
            time.sleep(1.5)
            os.kill(sub.pid, signal.SIGCONT)
            time.sleep(1.0)
            stop_pub.set()
            t.join(5)
            out, _ = sub.communicate("", timeout=30)
        finally:
            if sub.poll() is None:
                sub.kill()
            pub.undeclare()
    seen = sorted(set(json.loads(out.strip().splitlines()[-1])))
    assert len(seen) > 300, f"only {len(seen)} messages reached the subscriber"
    missing = seen[-1] - seen[0] + 1 - len(seen)
    assert missing == 0, f"{missing} of {seen[-1] - seen[0] + 1} messages lost across the stall"
