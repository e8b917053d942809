"""Terrain specs and height maps."""

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from liptrack.terrain_spec import parse_terrain
from simrobot.model import load_model
from simrobot.terrain import (
    OUTSIDE_TILES_Z,
    START_FLAT_RADIUS,
    TILE,
    TILES_X,
    TILES_Y,
    grid,
    height_at,
    height_map,
    tiles,
)


def test_parse():
    assert parse_terrain("flat").kind == "flat"
    t = parse_terrain("slope:3")
    assert t.kind == "slope" and t.slope_deg == 3.0 and t.spec == "slope:3"
    t = parse_terrain("rough:0.01:7")
    assert t.amplitude_m == 0.01 and t.seed == 7
    for bad in ["", "lava", "slope", "slope:x", "slope:45", "rough:0.01", "rough:1:2", "rough:0.01:x", "flat:1"]:
        with pytest.raises(ValueError):
            parse_terrain(bad)


@settings(max_examples=200, deadline=None)
@given(deg=st.floats(-20.0, 20.0, allow_nan=False), kind=st.sampled_from(["slope", "cross"]))
def test_parser_accepts_the_documented_slopes(deg, kind):
    """slope:DEG and cross:DEG within +-20 degrees parse, and round-trip by their spec."""
    t = parse_terrain(f"{kind}:{deg!r}")
    assert t.kind == kind and t.slope_deg == deg
    assert parse_terrain(t.spec).slope_deg == pytest.approx(deg, rel=1e-5, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(amp=st.floats(0.0, 0.05, allow_nan=False), seed=st.integers(-(2**31), 2**31))
def test_parser_accepts_the_documented_pavement(amp, seed):
    t = parse_terrain(f"rough:{amp!r}:{seed}")
    assert t.kind == "rough" and t.amplitude_m == amp and t.seed == seed


@settings(max_examples=300, deadline=None)
@given(text=st.text(max_size=20))
def test_parser_refuses_the_rest_naming_the_accepted_forms(text):
    ok = text.strip() == "flat"
    parts = text.strip().split(":")
    try:
        if parts[0] in ("slope", "cross") and len(parts) == 2:
            ok = math.isfinite(float(parts[1])) and abs(float(parts[1])) <= 20.0
        elif parts[0] == "rough" and len(parts) == 3:
            ok = 0.0 <= float(parts[1]) <= 0.05 and str(int(parts[2])) is not None
    except ValueError:
        ok = False
    if ok:
        parse_terrain(text)
        return
    with pytest.raises(ValueError) as e:
        parse_terrain(text)
    msg = str(e.value)
    assert "must be" in msg or "bad number" in msg or "flat, slope:DEG, cross:DEG or rough:AMPLITUDE_M:SEED" in msg


def test_cross_slope_rises_to_the_left_beyond_its_start():
    t = parse_terrain("cross:5")
    assert height_at(t, 0.3, 0.5) == 0.0  # the level start
    assert height_at(t, 2.0, 0.1) == pytest.approx(0.1 * math.tan(math.radians(5)))
    assert height_at(t, 2.0, -0.1) < 0 < height_at(t, 2.0, 0.1)
    assert height_at(t, 1.0, 0.1) == height_at(t, 3.0, 0.1)  # level along the walk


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
    full = height_map(parse_terrain(f"rough:{amp}:{seed}"))
    h = full
    xs, ys = grid()
    X, Y = np.meshgrid(xs, ys)
    paved = (X >= TILES_X[0]) & (X < TILES_X[1]) & (Y >= TILES_Y[0]) & (Y < TILES_Y[1])
    assert np.all(h[~paved] == OUTSIDE_TILES_Z)
    h = h[paved]
    X, Y = X[paved], Y[paved]
    assert h.max() - h.min() <= amp + 1e-9
    assert np.all(h[np.hypot(X, Y) < START_FLAT_RADIUS] == 0.0)
    assert (h.max() - h.min()) > 0.5 * amp  # really uneven
    # reproducible
    assert np.array_equal(full, height_map(parse_terrain(f"rough:{amp}:{seed}")))


@pytest.mark.parametrize("spec", ["slope:3", "cross:5", "cross:-4", "rough:0.01:1"])
def test_terrain_model_matches_height_map(spec):
    """Drop a probe on the MuJoCo height field: it meets the ground at the mapped height."""
    t = parse_terrain(spec)
    m = load_model(t, slope_start_m=0.6)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(0)
    pts = np.vstack([[(1.6, 0.3), (2.2, -0.4)], rng.uniform((0.0, -1.5), (5.0, 1.5), (60, 2))])
    # off the tiles' edges (their sides lean by up to depth * tilt, a few mm)
    off_edge = np.all(np.abs((pts - (TILES_X[0], TILES_Y[0])) % TILE - TILE / 2) < TILE / 2 - 0.01, axis=1)
    for x, y in pts[off_edge]:
        geomid = np.zeros(1, dtype=np.int32)
        dist = mujoco.mj_ray(m, d, np.array([x, y, 2.0]), np.array([0, 0, -1.0]), None, 1, -1, geomid)
        assert m.geom_bodyid[geomid[0]] == 0  # the ground, not the robot
        assert 2.0 - dist == pytest.approx(height_at(t, x, y, 0.6), abs=1e-4)


def test_rough_tiles_are_pavement():
    """Tiles: heights and tilts within the amplitude, steps between neighbours."""
    t = parse_terrain("rough:0.01:3")
    ts = tiles(t)
    assert len(ts) > 100
    tilts = [math.degrees(math.atan(math.hypot(x.sx, x.sy))) for x in ts]
    assert 0.2 < max(tilts) <= 1.5
    hs = np.array([x.h for x in ts])
    assert hs.max() - hs.min() > 0.003 and np.abs(hs).max() <= 0.0025 + 1e-12


@pytest.mark.parametrize("spec", ["slope:3", "slope:-3", "rough:0.01:1"])
def test_terrain_stands_still_without_contact_chatter(spec):
    """Standing on the terrain's level start, the sole forces are steady (a height
    field made the soft sole chatter: about fifty contacts per sole)."""
    from dataclasses import replace

    from liptrack.config import SimConfig
    from simrobot.emulator import Emulator

    cfg = SimConfig(terrain=spec)
    emu = Emulator(replace(cfg, noise=cfg.noise.scaled(0.0)))
    q = np.array(emu.sensors().q)
    fz = []
    for i in range(400):
        emu.set_command(q)
        emu.step()
        if i > 100:
            s = emu.sensors()
            fz.append(s.ft_r[2] + s.ft_l[2])
    assert np.std(fz) < 2.0 and min(fz) > 300.0


@pytest.mark.parametrize("deg", [5.0, -5.0])
def test_cross_slope_rolls_the_standing_feet_its_way(deg):
    """The robot stood on a sideways slope (its start moved onto it): the soles,
    held flat by their servos but compliant through the rubber bush and the
    soft contact, roll with the ground; to the left (+y up) for a positive DEG,
    in the truth."""
    from dataclasses import replace

    from liptrack.config import SimConfig
    from liptrack.maths.rotations import quat_to_matrix, rpy_of
    from simrobot.emulator import Emulator

    cfg = SimConfig(terrain=f"cross:{deg}", slope_start_m=-1.5, plant="ideal")
    emu = Emulator(replace(cfg, noise=cfg.noise.scaled(0.0)))
    q = np.array(emu.sensors().q)
    for _ in range(200):
        emu.set_command(q)
        emu.step()
    tr = emu.truth()
    for quat in (tr.sole_quat_r, tr.sole_quat_l):
        roll = math.degrees(rpy_of(quat_to_matrix(quat))[0])
        assert math.copysign(1.0, roll) == math.copysign(1.0, deg) and abs(roll) > 1.0, roll
    # and the left sole stands higher than the right on a slope rising to the left
    assert (tr.sole_pos_l[2] - tr.sole_pos_r[2]) * deg > 0


@pytest.mark.parametrize("deg", [-5.0, -2.0])
def test_a_sole_across_a_crease_rests_on_it_without_sinking_in(deg):
    """The realistic robot stands, its servos holding the stand posture, with a
    convex crease (a slope going down from its start) 4-5 cm ahead of its
    ankles, under the front of its soles: it stays up, no contact is more than
    1 mm deep, and no sole corner is more than 1 mm below the ground there.
    (The box sole this model had failed this: 7.1 mm deep at 5 degrees, 9.1 mm
    at 2, MuJoCo's box-box collider giving it the crease's edge contacts and
    none under the heel. On the ideal plant, whose body is the nominal one, the
    box passed, so the test stands the realistic robot.)"""
    from dataclasses import replace

    from liptrack.config import SimConfig
    from simrobot import constants as C
    from simrobot.emulator import Emulator

    t = parse_terrain(f"slope:{deg}")
    for start in (0.04, 0.05):
        cfg = SimConfig(terrain=f"slope:{deg}", slope_start_m=start)  # the realistic plant
        emu = Emulator(replace(cfg, noise=cfg.noise.scaled(0.0)))
        m, d = emu.model, emu.data
        q = np.array(emu.sensors().q)
        deepest = lowest = 0.0
        for i in range(400):
            emu.set_command(q)
            emu.step()
            if i < 100:
                continue
            deepest = min([deepest] + [c.dist for c in d.contact[: d.ncon]])
            for side in C.SIDES:
                g = m.geom(C.SOLE_GEOMS[side]).id
                R, p, h = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g], m.geom_size[g]
                for sx in (-1, 1):
                    for sy in (-1, 1):
                        corner = p + R @ np.array([sx * h[0], sy * h[1], -h[2]])
                        lowest = min(lowest, corner[2] - height_at(t, corner[0], corner[1], start))
        assert d.qpos[2] > 0.85, (start, d.qpos[2])
        assert deepest > -0.001, (start, deepest)
        assert lowest > -0.001, (start, lowest)
