"""Measured foot wrenches and ZMP from the two ankle force/torque sensors.

A sensor sits between the ankle and the sole, so it also carries the sole's
weight; :func:`sole_wrench` removes it and moves the wrench to the foot point
(the sole point below the ankle). :func:`zmp_of_wrenches` combines both feet
into the ZMP on the ground plane (the ZMP is where the resultant ground
reaction has no horizontal moment).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

G = 9.81


@dataclass(frozen=True)
class FootSensorGeometry:
    """Where the F/T sensor is relative to the sole, in the sensor frame (m, kg)."""

    sole_mass: float = 0.45
    sole_com: tuple[float, float, float] = (0.02, 0.0, -0.03)
    """CoM of the part below the sensor."""
    sole_point: tuple[float, float, float] = (0.0, 0.0, -0.04)
    """The foot point (sole bottom, below the ankle)."""


def sole_wrench(
    ft: np.ndarray, rot_sensor_to_world: np.ndarray, geom: FootSensorGeometry, g: float = G
) -> tuple[np.ndarray, np.ndarray]:
    """The ground reaction on the sole, in the sensor (= sole) frame, about the foot point.

    ``ft``: [fx, fy, fz, tx, ty, tz], the wrench on the ankle by the sole (N, N m)
    about the sensor origin, sensor frame (the wire's convention). The sole is
    assumed static (its acceleration is neglected).
    Returns (force (3,), torque (3,)).
    """
    fx, fy, fz, tx, ty, tz = np.asarray(ft[:6], dtype=float).tolist()
    # the sole's weight in the sensor frame: R^T (0, 0, -m g), R's last row
    _, _, (r20, r21, r22) = np.asarray(rot_sensor_to_world, dtype=float).tolist()
    mg = -geom.sole_mass * g
    wx, wy, wz = r20 * mg, r21 * mg, r22 * mg
    gx, gy, gz = fx - wx, fy - wy, fz - wz  # the ground's force on the sole
    cx, cy, cz = geom.sole_com
    ox, oy, oz = geom.sole_point
    # about the sensor (less the weight's moment), then about the foot point
    ux, uy, uz = tx - (cy * wz - cz * wy), ty - (cz * wx - cx * wz), tz - (cx * wy - cy * wx)
    return np.array([gx, gy, gz]), np.array(
        [ux - (oy * gz - oz * gy), uy - (oz * gx - ox * gz), uz - (ox * gy - oy * gx)]
    )


def zmp_of_wrenches(
    points: list[np.ndarray],
    forces: list[np.ndarray],
    torques: list[np.ndarray],
    fz_min: float = 10.0,
) -> tuple[np.ndarray | None, float]:
    """ZMP (x, y) on the plane z = 0 of the frame the inputs are in, and the total
    vertical force (N). Each foot i: reaction ``forces[i]`` and ``torques[i]``
    about ``points[i]``. Returns (None, fz) if fz < fz_min (no reliable contact)."""
    fz = tx = ty = 0.0
    for p, f, t in zip(points, forces, torques):
        p0, p1, p2 = float(p[0]), float(p[1]), float(p[2])
        f0, f1, f2 = float(f[0]), float(f[1]), float(f[2])
        fz += f2
        # T += p x f + t (x and y: the ZMP needs no more)
        tx += p1 * f2 - p2 * f1 + float(t[0])
        ty += p2 * f0 - p0 * f2 + float(t[1])
    if fz < fz_min:
        return None, fz
    return np.array([-ty / fz, tx / fz]), fz


def foot_cop(force: np.ndarray, torque: np.ndarray, fz_min: float = 10.0) -> np.ndarray | None:
    """Centre of pressure (x, y) of one foot in its own frame (torque about the
    foot point on the sole plane), or None without contact."""
    if force[2] < fz_min:
        return None
    return np.array([-torque[1] / force[2], torque[0] / force[2]])
