"""The stabilizer's mathematics imports no I/O library (issue 3)."""

import subprocess
import sys

PURE = [
    "controller.rotations",
    "controller.geometry",
    "controller.damping",
    "controller.chest_posture",
    "controller.zmp_distributor",
    "controller.foot_torque",
    "controller.force_difference",
    "controller.ground_frame",
    "controller.lipm",
    "controller.tracking",
    "controller.attitude_kf",
    "controller.zmp_measure",
    "controller.com_estimator",
    "controller.wire",
    "controller.configload",
]
FORBIDDEN = ["zenoh", "mujoco", "viser", "pinocchio", "mcap"]


def test_math_modules_import_without_io_libraries():
    code = (
        "import sys\n"
        f"for m in {PURE!r}: __import__(m)\n"
        f"bad = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"pure modules pulled in: {out.stdout}"


def test_control_path_never_reads_ground_truth():
    """The daemon and every controller module it loads never name the emulator's
    ground truth (``<ns>/sim/truth``, ``wire.Truth``); only evaluation, logging
    and visualisation code (run, replay, recorder, scene, bench) reads it. The
    wire schema defines it, once."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    code = "import controller.daemon, sys; print('\\n'.join(m for m in sys.modules if m.startswith('controller')))"
    mods = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert "controller.daemon" in mods and "controller.stabilizer" in mods
    root = Path(__file__).resolve().parents[1]
    offenders = []
    for m in mods:
        if m in ("controller", "controller.wire"):
            continue
        src = (root / (m.replace(".", "/") + ".py")).read_text()
        if re.search(r"\.truth\b|\bTruth\b|sim/truth", src):
            offenders.append(m)
    assert not offenders, offenders
    wire_src = (root / "controller" / "wire.py").read_text()
    assert wire_src.count('/sim/truth"') == 1  # the key, defined once
