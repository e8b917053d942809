"""Repeated SIGINT/SIGTERM never deadlock a service's stop event."""

import os
import signal
import subprocess
import sys
import time

SCRIPT = """
import sys, time
from liptrack.cliargs import stop_on_signals
stop = stop_on_signals()
print("ready", flush=True)
while not stop.is_set():
    stop.wait(0.0005)  # the main thread takes the event's lock all the time
t_end = time.monotonic() + 1.0
while time.monotonic() < t_end:  # shutting down, as a service closing its sessions
    stop.wait(0.0005)
print("stopped", flush=True)
"""


def test_a_burst_of_signals_still_stops_the_process():
    for _ in range(3):
        p = subprocess.Popen([sys.executable, "-c", SCRIPT], stdout=subprocess.PIPE, text=True)
        assert p.stdout.readline().strip() == "ready"
        t_end = time.monotonic() + 1.0
        i = 0
        while time.monotonic() < t_end and p.poll() is None:  # a burst, as a supervisor's retries
            os.kill(p.pid, signal.SIGTERM if i % 2 else signal.SIGINT)
            i += 1
        try:
            out, _ = p.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.communicate()
            raise AssertionError("the process hung on a burst of signals (handler deadlock)") from None
        assert "stopped" in out and p.returncode == 0
