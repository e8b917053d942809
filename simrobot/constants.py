"""Names in the MJCF model that the code reads (mujoco_playground style).

Change a name in ``models/hrp4c_like/generate.py`` and here together; the
model smoke test checks every name below exists.
"""

from __future__ import annotations

from pathlib import Path

MODEL_DIR = Path(__file__).resolve().parent / "models" / "hrp4c_like"
ROBOT_XML = MODEL_DIR / "robot.xml"
SCENE_XML = MODEL_DIR / "scene.xml"

ROOT_BODY = "pelvis"
ROOT_JOINT = "root"
CHEST_BODY = "chest"
STAND_KEYFRAME = "stand"
FLOOR_GEOM = "floor"

IMU_SITE = "imu"
CHEST_SITE = "chest_site"
GYRO_SENSOR = "imu_gyro"
ACCEL_SENSOR = "imu_accel"
IMU_QUAT_SENSOR = "imu_quat"  # ground truth only, never on the sensor topic

SIDES = ("r", "l")
FT_SITES = {"r": "r_ft", "l": "l_ft"}
SOLE_SITES = {"r": "r_sole", "l": "l_sole"}
SOLE_GEOMS = {"r": "r_sole_geom", "l": "l_sole_geom"}  # the outline box (no collision: rails)
SOLE_BODIES = {"r": "r_sole_link", "l": "l_sole_link"}
FORCE_SENSORS = {"r": "r_ft_force", "l": "l_ft_force"}
TORQUE_SENSORS = {"r": "r_ft_torque", "l": "l_ft_torque"}
HIP_BODIES = {"r": "r_hip_roll_link", "l": "l_hip_roll_link"}

# Sole rectangle in the sole frame (site ``*_sole``, x forward), m.
SOLE_X_RANGE = (-0.09, 0.13)
SOLE_Y_RANGE = (-0.055, 0.055)
