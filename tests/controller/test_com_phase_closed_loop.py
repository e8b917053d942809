"""Where the CoM estimator's third state and accelerometer act
(``com_imu_phase``, wired in the stabilizer) in the closed loop: the
realistic plant, in-process, the push sweep's 4-step walk pushed backward
three quarters into its second single support. There the support foot rocks
on its heel and hops; the quicker estimate of "all" makes eq. (26) answer
that harder and the walk falls sideways a second later, while "double" (the
two-state filter in single support) walks, as the defaults do
(docs/equations.md, "The CoM estimate under a push")."""

from __future__ import annotations

import pytest
from pushed_walk import pushed_walk_falls

from liptrack.lab.experiments import PUSH_DURATION

pytestmark = pytest.mark.integration

SEED = 200  # a push tuning seed
IMPULSE = 15.0  # N s backward (bisection, seed 200: "all" survived 12.5, "double" 18.1)
OPTION = {"com_dist_std": 20.0, "com_imu_std": 2.0}  # the defaults since 2026-12-22 (docs/equations.md)
OFF = {"com_dist_std": 0.0, "com_imu_std": 0.0}  # the two-state filter


def falls(gains: dict[str, float | str]) -> bool:
    """Whether the pushed 4-step walk falls (truth: pelvis tilt or height)."""
    return pushed_walk_falls(SEED, gains, "walking-late", (-IMPULSE / PUSH_DURATION, 0.0, 0.0))


def test_the_accelerometer_in_double_support_only_takes_a_late_backward_push():
    assert falls({**OPTION, "com_imu_phase": "all"}), "always on, it should fall (the premise)"
    assert not falls({**OPTION, "com_imu_phase": "double"})
    assert not falls(OFF), "the two-state filter takes it too"
