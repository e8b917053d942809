"""The early support (``early_support_n``, wired in the stabilizer) in the
closed loop: the realistic plant, in-process, the push sweep's 4-step walk
pushed forward a quarter into its second single support. The swing foot
comes down ahead before the pattern lands it; taken as a support, it catches
the walk that otherwise falls sideways a second later (docs/equations.md)."""

from __future__ import annotations

import pytest
from pushed_walk import pushed_walk_falls

from liptrack.lab.experiments import PUSH_DURATION

pytestmark = pytest.mark.integration

SEED = 201  # a push tuning seed
IMPULSE = 13.5  # N s forward (the bisection with the option off: 12.5 survived, 13.1 fell)


def falls(gains: dict[str, float | str]) -> bool:
    """Whether the pushed 4-step walk falls (truth: pelvis tilt or height)."""
    return pushed_walk_falls(SEED, gains, "walking-early", (IMPULSE / PUSH_DURATION, 0.0, 0.0))


def test_an_early_foot_taken_as_support_catches_a_forward_push():
    assert falls({"early_support_n": 0.0}), "off, this push should fell the walk (the premise)"
    assert not falls({"early_support_n": 200.0})
