"""The dashboard's write token (issue 9's security rules), over a real process
and a real Zenoh session: no serving beyond loopback without a token, and no
actions or gain changes without it."""

from __future__ import annotations

import subprocess
import sys

import pytest
from helpers import Net, client

from liptrack.lab.run import free_port


@pytest.mark.integration
def test_serving_beyond_loopback_without_a_token_is_refused():
    net = Net()
    r = subprocess.run(
        [sys.executable, "-m", "dashboard", *net.args, "--host", "0.0.0.0", "--port", str(free_port())],
        capture_output=True,
        text=True,
        timeout=120,
        env={**__import__("os").environ, "LIPTRACK_TOKEN": ""},
    )
    assert r.returncode == 2, (r.stdout, r.stderr[-1500:])
    assert "needs a write token" in r.stdout + r.stderr


@pytest.mark.integration
def test_the_write_token_is_checked_beyond_loopback_only():
    """Beyond loopback with a token: the check every action and gain change
    passes through (``_check_token``) refuses a wrong or empty token and says
    so, and lets the right one through. On loopback no token is asked."""
    from dashboard.app import Dashboard
    from liptrack.config import Config

    net = Net()
    cfg = Config()
    with client(net) as s:
        dash = Dashboard(cfg, s, "0.0.0.0", free_port(), "s3cret")
        try:
            assert dash.writes_need_token
            for wrong in ("", "guess"):
                dash.gui_token.value = wrong
                assert dash._check_token() is False
                assert "refused" in dash.gui_action_msg.content
            dash.gui_token.value = "s3cret"
            assert dash._check_token() is True
        finally:
            dash.close()
        local = Dashboard(cfg, s, "127.0.0.1", free_port(), "")
        try:
            assert not local.writes_need_token and local._check_token() is True
        finally:
            local.close()


def test_every_write_handler_checks_the_token():
    """In the dashboard's code, every GUI handler that acts on the robot or the
    controller (control, params, pushes, uploads) first calls _check_token."""
    import ast
    from pathlib import Path

    import dashboard.app as app

    tree = ast.parse(Path(app.__file__).read_text())
    wire_gui = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == "_wire_gui")
    writes = ("_control", "_sim", "_send_params", "apply_params", "apply_identified_t_p", "undo_set")
    checked = 0
    for fn in (n for n in ast.walk(wire_gui) if isinstance(n, ast.FunctionDef) and n is not wire_gui):
        calls = [c.func.attr for c in ast.walk(fn) if isinstance(c, ast.Call) and isinstance(c.func, ast.Attribute)]
        if any(c in writes for c in calls):
            assert "_check_token" in calls, f"a handler at line {fn.lineno} writes without checking the token"
            checked += 1
    assert checked >= 6  # start, upload, stop, stabilizer, push, reset, apply, undo, T_p
