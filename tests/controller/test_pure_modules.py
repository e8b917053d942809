"""The stabilizer's mathematics imports no I/O library (issue 3)."""

import subprocess
import sys

PURE = [
    "liptrack.maths.rotations",
    "liptrack.maths.geometry",
    "controller.posture_force.damping",
    "controller.posture_force.chest_posture",
    "controller.posture_force.zmp_distributor",
    "controller.posture_force.foot_torque",
    "controller.posture_force.force_difference",
    "controller.estimation.ground_frame",
    "controller.com_zmp.lipm",
    "controller.com_zmp.tracking",
    "controller.estimation.attitude_kf",
    "controller.estimation.zmp_measure",
    "controller.estimation.com_estimator",
    "liptrack.wire",
    "liptrack.configload",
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

    code = (
        "import controller.daemon, sys\n"
        "for n, m in sorted(sys.modules.items()):\n"
        "    if n.split('.')[0] in ('controller', 'liptrack') and getattr(m, '__file__', None):\n"
        "        print(n, m.__file__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    mods = dict(line.split(" ", 1) for line in out.splitlines())
    assert "controller.daemon" in mods and "controller.stabilizer" in mods
    offenders = []
    for m, path in mods.items():
        if m == "liptrack.wire":
            continue
        if re.search(r"\.truth\b|\bTruth\b|sim/truth", Path(path).read_text()):
            offenders.append(m)
    assert not offenders, offenders
    root = Path(__file__).resolve().parents[2]
    wire_src = (root / "liptrack" / "wire.py").read_text()
    assert wire_src.count('/sim/truth"') == 1  # the key, defined once
