"""The emulator core (issue 2): determinism, sensor conventions, pushes, terrain, safety."""

from dataclasses import replace

import numpy as np
import pytest

from liptrack import wire
from liptrack.config import PushConfig, SimConfig
from simrobot.emulator import Emulator


def run(emu: Emulator, n: int, cmd=None) -> list[bytes]:
    out = []
    q0 = np.array(emu.sensors().q) if cmd is None else cmd
    for k in range(n):
        out.append(wire.encode(emu.sensors()))
        emu.set_command(q0 + 0.02 * np.sin(0.05 * k))
        emu.step()
    return out


def test_lockstep_determinism_byte_identical():
    a = run(Emulator(SimConfig(seed=3)), 300)
    b = run(Emulator(SimConfig(seed=3)), 300)
    assert a == b
    c = run(Emulator(SimConfig(seed=4)), 300)
    assert a != c  # the seed drives the noise


IDEAL = SimConfig(plant="ideal")


def test_sensor_conventions_standing():
    """On the ideal plant (exact model, noiseless): the F/T sensors carry the
    body above them, the IMU reads gravity, the truth the whole weight."""
    emu = Emulator(replace(IDEAL, noise=IDEAL.noise.scaled(0.0)))
    s = emu.sensors()
    sole_mass = emu.model.body("r_sole_link").mass[0]
    fz = s.ft_r[2] + s.ft_l[2]
    # the sensors carry everything above them: total weight minus the two soles
    assert fz == pytest.approx((43.0 - 2 * sole_mass) * 9.81, rel=0.01)
    assert s.ft_r[2] > 0 and s.ft_l[2] > 0
    assert s.accel[2] == pytest.approx(9.81, abs=0.05)
    assert np.allclose(s.gyro, 0, atol=1e-3)
    assert s.tick == 0 and s.t == 0.0
    tr = emu.truth()
    assert tr.contact_r and tr.contact_l
    assert tr.grf[2] == pytest.approx(43.0 * 9.81, rel=0.01)
    assert tr.cop is not None and abs(tr.cop[0] - tr.com[0]) < 0.01


def test_noise_and_bias_are_applied():
    """Over 400 ticks standing (the noise is drawn once per tick): the gyro's
    reading less the pelvis' true rate (it settles into its stance by a
    millirad per second)."""
    emu = Emulator(IDEAL)
    q0 = np.array(emu.sensors().q)
    g = []
    for _ in range(400):
        g.append(np.subtract(emu.sensors().gyro, emu.truth().base_angvel))
        emu.set_command(q0)
        emu.step()
    g = np.array(g)
    assert np.allclose(g.mean(axis=0), IDEAL.noise.gyro_bias_rad_s, atol=1e-3)
    assert g.std(axis=0) == pytest.approx([0.005] * 3, rel=0.2)


@pytest.mark.parametrize("plant", ["ideal", "realistic"])
def test_sensors_are_sampled_once_per_tick(plant):
    """A second read of a tick's sensors is the same sample, and reading twice
    per tick leaves every later tick's sample as one read leaves it (the noise
    and the realistic encoders' differentiation advance once per tick), so an
    in-process loop is the run the services make whatever it reads."""
    cfg = replace(SimConfig(seed=5), plant=plant)
    once, twice = Emulator(cfg), Emulator(cfg)
    q0 = np.array(once.sensors().q)
    prev = None
    for _ in range(60):
        a = wire.encode(once.sensors())
        b = wire.encode(twice.sensors())
        assert wire.encode(twice.sensors()) == b
        assert a == b
        assert a != prev  # a new sample each tick
        prev = a
        for emu in (once, twice):
            emu.set_command(q0)
            emu.step()
    s = twice.sensors()
    assert s.tick == 60 and any(v != 0.0 for v in s.dq)


def test_push_moves_the_robot_and_is_reported():
    emu = Emulator(SimConfig())
    q0 = np.array(emu.sensors().q)
    emu.schedule_push(np.array([0.0, 80.0, 0.0]), 0.1)
    ys = []
    for _ in range(60):
        tr = emu.truth()
        ys.append(tr.com[1])
        emu.set_command(q0)
        emu.step()
    assert max(ys) > 0.005  # 8 N s sideways moves the CoM
    forces = []
    emu2 = Emulator(SimConfig(pushes=(PushConfig(at_s=0.05, force_n=(10.0, 0.0, 0.0), duration_s=0.02),)))
    for _ in range(20):
        forces.append(emu2.truth().push[0])
        emu2.step()
    assert forces[10] == 10.0 and forces[9] == 0.0 and forces[14] == 0.0
    with pytest.raises(ValueError):
        emu.schedule_push(np.array([np.nan, 0, 0]), 0.1)


@pytest.mark.parametrize("terrain", ["flat", "slope:3", "rough:0.01:2"])
def test_stands_on_each_terrain(terrain):
    emu = Emulator(SimConfig(terrain=terrain))
    q0 = np.array(emu.sensors().q)
    for _ in range(400):
        emu.set_command(q0)
        emu.step()
    tr = emu.truth()
    assert tr.base_pos[2] > 0.8 and tr.contact_r and tr.contact_l
    assert emu.terrain.spec == terrain


def test_reset_and_terrain_change():
    emu = Emulator(SimConfig())
    for _ in range(10):
        emu.step()
    rc = emu.reset_count
    emu.reset(terrain="slope:2")
    assert emu.tick == 0 and emu.reset_count == rc + 1 and emu.terrain.spec == "slope:2"
    with pytest.raises(ValueError):
        emu.reset(terrain="lava")


def test_command_validation_and_clipping():
    emu = Emulator(SimConfig())
    with pytest.raises(ValueError):
        emu.set_command([0.0] * 5)
    with pytest.raises(ValueError):
        emu.set_command([np.inf] * wire.NUM_JOINTS)
    emu.set_command([10.0] * wire.NUM_JOINTS)  # far beyond every limit
    assert np.all(emu.q_ref <= emu.ctrl_hi + 1e-12)


def test_unattended_robot_falls_when_commanded_to_lean():
    """Honesty: nothing holds the robot up. Commanding the ankles far forward tips it over."""
    emu = Emulator(SimConfig())
    q = np.array(emu.sensors().q)
    q[wire.JOINT_INDEX["r_ankle_pitch"]] += 0.35
    q[wire.JOINT_INDEX["l_ankle_pitch"]] += 0.35
    for _ in range(600):
        emu.set_command(q)
        emu.step()
    assert emu.truth().base_pos[2] < 0.6
