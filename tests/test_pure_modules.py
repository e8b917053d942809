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
