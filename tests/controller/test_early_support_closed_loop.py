"""The early support (``early_support_n``, wired in the stabilizer) in the
closed loop: the realistic plant, in-process, the push sweep's 4-step walk
pushed forward a quarter into its second single support. The swing foot
comes down ahead before the pattern lands it; taken as a support, it catches
the walk that otherwise falls sideways a second later (docs/equations.md)."""

from __future__ import annotations

from contextlib import closing

import pytest
from pushed_walk import pushed_walk

from liptrack.lab.experiments import PUSH_DURATION
from liptrack.lab.run import _fallen

pytestmark = pytest.mark.integration

SEED = 201  # a push tuning seed
IMPULSE = 13.5  # N s forward (the bisection with the option off: 12.5 survived, 13.1 fell)


def pushed_walk_falls(gains: dict[str, float]) -> bool:
    """Whether the pushed 4-step walk falls (truth: pelvis tilt or height)."""
    with closing(pushed_walk(SEED, gains, "walking-early", (IMPULSE / PUSH_DURATION, 0.0, 0.0), 3000)) as ticks:
        for _core, truth, t in ticks:
            if _fallen((truth.tick, truth.base_pos, truth.base_quat)):
                return True
            if t is not None and t > 6.5:
                return False
    raise AssertionError("the walk did not run to its end")


def test_an_early_foot_taken_as_support_catches_a_forward_push():
    assert pushed_walk_falls({"early_support_n": 0.0}), "off, this push should fell the walk (the premise)"
    assert not pushed_walk_falls({"early_support_n": 200.0})
