"""The vertical force damping (``vert_d``, controller/posture_force/vertical_force.py)
in the closed loop: the realistic plant, in-process, the push sweep's 4-step
walk pushed forward three quarters into its second single support. The
swing foot lands early and the body, vaulting over it, bounces on the legs
(the total vertical force between zero and twice the weight); without the
damping the walk falls, with the default it walks (docs/equations.md,
"The vertical force damping")."""

from __future__ import annotations

import pytest
from pushed_walk import pushed_walk_falls

from liptrack.lab.experiments import PUSH_DURATION

pytestmark = pytest.mark.integration

SEED = 200  # a push tuning seed
IMPULSE = 17.5  # N s forward (seed 200: 17.5 and 17.75 fall without it, 16.5-17.75 walk with it)


def falls(gains: dict[str, float | str]) -> bool:
    """Whether the pushed 4-step walk falls (truth: pelvis tilt or height)."""
    return pushed_walk_falls(SEED, gains, "walking-late", (IMPULSE / PUSH_DURATION, 0.0, 0.0))


def test_the_vertical_force_damping_takes_a_late_forward_push():
    assert falls({"vert_d": 0.0}), "without it, it should fall (the premise)"
    assert not falls({}), "the defaults (vert_d 5000 N s/m) walk"
