"""Terrain specs and height maps."""

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simrobot.model import load_model
from simrobot.terrain import START_FLAT_RADIUS, grid, height_at, height_map, parse_terrain


def test_parse():
    assert parse_terrain("flat").kind == "flat"
    t = parse_terrain("slope:3")
    assert t.kind == "slope" and t.slope_deg == 3.0 and t.spec == "slope:3"
    t = parse_terrain("rough:0.01:7")
    assert t.amplitude_m == 0.01 and t.seed == 7
    for bad in ["", "lava", "slope", "slope:x", "slope:45", "rough:0.01", "rough:1:2", "rough:0.01:x", "flat:1"]:
        with pytest.raises(ValueError):
            parse_terrain(bad)


def test_slope_rises_along_x():
    h = height_map(parse_terrain("slope:3"), slope_start_m=1.0)
    xs, ys = grid()
    j = np.argmin(np.abs(ys))
    assert np.all(h[j, xs <= 1.0] == 0.0)
    i = np.argmin(np.abs(xs - 3.0))
    assert h[j, i] == pytest.approx(2.0 * math.tan(math.radians(3)), abs=1e-3)


@settings(max_examples=20, deadline=None)
@given(amp=st.floats(0.001, 0.03), seed=st.integers(0, 1000))
def test_rough_amplitude_and_flat_start(amp, seed):
    h = height_map(parse_terrain(f"rough:{amp}:{seed}"))
    xs, ys = grid()
    X, Y = np.meshgrid(xs, ys)
    assert h.max() - h.min() <= amp + 1e-9
    assert np.all(h[np.hypot(X, Y) < START_FLAT_RADIUS] == 0.0)
    assert (h.max() - h.min()) > 0.5 * amp  # really uneven
    # reproducible
    assert np.array_equal(h, height_map(parse_terrain(f"rough:{amp}:{seed}")))


@pytest.mark.parametrize("spec", ["slope:3", "rough:0.01:1"])
def test_terrain_model_matches_height_map(spec):
    """Drop a probe on the MuJoCo height field: it meets the ground at the mapped height."""
    t = parse_terrain(spec)
    m = load_model(t, slope_start_m=0.6)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    floor = m.geom("floor").id
    for x, y in [(1.5, 0.3), (2.2, -0.4)]:
        geomid = np.zeros(1, dtype=np.int32)
        dist = mujoco.mj_ray(m, d, np.array([x, y, 2.0]), np.array([0, 0, -1.0]), None, 1, -1, geomid)
        assert geomid[0] == floor
        assert 2.0 - dist == pytest.approx(height_at(t, x, y, 0.6), abs=2e-3)
