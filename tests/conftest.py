"""Shared fixtures. Heavy objects (kinematics, patterns) are built once per session."""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

# CI: Hypothesis derandomised (the same examples every run) and without
# deadlines (a loaded 2-core machine); elsewhere its default random profile
settings.register_profile("ci", derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
if os.environ.get("CI"):
    settings.load_profile("ci")

# patterns generated during the tests go to a private cache
os.environ.setdefault("LIPTRACK_CACHE", os.path.join(os.path.dirname(__file__), "..", ".pytest_cache", "liptrack"))


@pytest.fixture(scope="session")
def kin():
    from controller.motion.kinematics import Kinematics

    return Kinematics()


@pytest.fixture(scope="session")
def patterns(kin):
    from controller.motion.pattern_io import builtin_cached

    return {n: builtin_cached(n, kin) for n in ("stand", "walk", "turn", "pavement")}
