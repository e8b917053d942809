"""The realistic plant (issue 16): each part does what the docs say, measured on
the emulator's own MuJoCo state (the truth) or against the controller's model."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from liptrack import wire
from liptrack.config import MismatchConfig, RealisticConfig, SimConfig
from simrobot import plant as P
from simrobot.emulator import Emulator

QUIET = SimConfig().noise.scaled(0.0)
ARM = wire.JOINT_INDEX["r_shoulder_pitch"]  # unloaded: a step there does not upset the stance


def realistic(**kw) -> SimConfig:
    rc = replace(RealisticConfig(), **kw)
    return replace(SimConfig(), plant="realistic", realistic=rc, noise=QUIET)


@pytest.mark.parametrize("delay", [0, 1, 2, 3])
def test_a_command_acts_exactly_delay_ticks_after_the_tick_it_answers(delay):
    emu = Emulator(realistic(delay_ticks=delay))
    hold = np.array(emu.sensors().q)
    j = emu.qadr[ARM]
    angles = []
    k0 = 10
    for _ in range(k0 + 8):
        s = emu.sensors()  # sensor tick k; the command below answers it
        q = hold.copy()
        if s.tick >= k0:
            q[ARM] += 0.2
        emu.set_command(q)
        emu.step()
        angles.append(emu.data.qpos[j])  # truth after the step = truth of tick k + 1
    before = angles[k0 - 1]
    moved = [abs(a - before) > 1e-3 for a in angles]
    # truth of tick k0 + delay is still the old posture; tick k0 + delay + 1 moved
    assert not any(moved[: k0 + delay]), moved
    assert moved[k0 + delay], (delay, [round(a - before, 5) for a in angles[k0 - 1 :]])


def test_ideal_plant_has_no_delay_and_the_nominal_body():
    emu = Emulator(replace(SimConfig(plant="ideal"), noise=QUIET))
    assert emu.mismatch is None
    hold = np.array(emu.sensors().q)
    q = hold.copy()
    q[ARM] += 0.2
    j = emu.qadr[ARM]
    a0 = emu.data.qpos[j]
    emu.set_command(q)
    emu.step()
    assert abs(emu.data.qpos[j] - a0) > 1e-3


def test_mismatch_changes_mass_and_trunk_com_by_the_drawn_amounts():
    """The controller keeps the nominal model (Pinocchio, robot.xml); the emulated
    body's total mass and trunk CoMs differ from it by what was drawn."""
    from controller.motion.kinematics import Kinematics

    kin = Kinematics()
    m_nominal = sum(float(Y.mass) for Y in kin.model.inertias)
    cfg = realistic(mismatch=MismatchConfig(payload_kg=1.5))
    emu = Emulator(cfg)
    mm = emu.mismatch
    assert mm is not None
    m_model = emu.model  # compiled nominal body, then edited
    nominal = Emulator(replace(SimConfig(plant="ideal"), noise=QUIET)).model
    # every body scaled by its own factor, plus the payload
    want = sum(nominal.body_mass[b] * mm.mass_scale[nominal.body(b).name] for b in range(1, nominal.nbody)) + 1.5
    assert float(m_model.body_mass.sum()) == pytest.approx(want, rel=1e-9)
    assert float(nominal.body_mass.sum()) == pytest.approx(m_nominal, rel=1e-9)  # the controller's model
    assert abs(float(m_model.body_mass.sum()) - m_nominal) > 0.05
    # the scale factors are within the configured spread, and not all 1
    f = np.array(list(mm.mass_scale.values()))
    assert np.all(np.abs(f - 1) <= cfg.realistic.mismatch.mass_max + 1e-12) and f.std() > 0.01
    # the pelvis CoM moved by the drawn offset (no payload there)
    b = nominal.body("pelvis").id
    assert np.allclose(m_model.body_ipos[b] - nominal.body_ipos[b], mm.com_offset_m["pelvis"], atol=1e-12)
    assert 0 < np.linalg.norm(mm.com_offset_m["pelvis"]) <= cfg.realistic.mismatch.trunk_com_m
    # the chest CoM: the drawn offset, then the payload's share
    c = nominal.body("chest").id
    m0 = nominal.body_mass[c] * mm.mass_scale["chest"]
    c0 = nominal.body_ipos[c] + np.array(mm.com_offset_m["chest"])
    expect = (m0 * c0 + 1.5 * np.array(mm.payload_pos_m)) / (m0 + 1.5)
    assert np.allclose(m_model.body_ipos[c], expect, atol=1e-12)


def test_mismatch_depends_on_the_seed():
    a = Emulator(replace(realistic(), seed=1)).mismatch
    b = Emulator(replace(realistic(), seed=1)).mismatch
    c = Emulator(replace(realistic(), seed=2)).mismatch
    assert a == b and a != c


def test_realistic_sensors_drift_are_quantised_and_offset():
    cfg = replace(SimConfig(), plant="realistic", noise=QUIET)
    emu = Emulator(cfg)
    s0 = emu.sensors()
    # encoders: whole multiples of 2 pi / 2^17
    lsb = 2 * np.pi / (1 << 17)
    q = np.array(s0.q)
    assert np.allclose(q / lsb, np.round(q / lsb), atol=1e-6)
    # gyro at rest reads the drawn turn-on bias (configured constant bias + drawn)
    g = np.array(s0.gyro)
    assert np.allclose(g, np.array(cfg.noise.gyro_bias_rad_s) + emu.errors.gyro_bias, atol=2e-4)
    b0 = emu.errors.gyro_bias.copy()
    ft0 = emu.errors.ft_offset["r"].copy()
    hold = q
    for _ in range(2000):  # 10 s
        emu.set_command(hold)
        emu.step()
    # the random walks moved (10 s at 2e-4 rad/s/sqrt(s): about 6e-4 rad/s)
    assert 1e-5 < np.linalg.norm(emu.errors.gyro_bias - b0) < 5e-3
    assert np.linalg.norm(emu.errors.ft_offset["r"][:3] - ft0[:3]) > 1e-3
    # the F/T sensors read the (filtered, delayed) wrench plus their current offsets
    s = emu.sensors()
    raw = emu.pipe_ft.read()
    assert np.allclose(np.array(s.ft_r) + raw[:6], emu.errors.ft_offset["r"], atol=1e-9)
    assert np.allclose(np.array(s.ft_l) + raw[6:], emu.errors.ft_offset["l"], atol=1e-9)
    assert np.linalg.norm(emu.errors.ft_offset["r"][:3]) > 0.1  # a few newtons, drawn


@pytest.mark.parametrize("force_drift", [0.05, 0.0])
def test_sensor_drift_is_the_walks_drawn_one_by_one(force_drift):
    """SensorErrors.drift draws all its random walks at once: the same numbers
    as one normal draw per walk, in the documented order (gyro, then each
    side's force and torque), with a walk of zero size left out of the draw."""
    from liptrack.config import SensorModelConfig

    cfg = replace(SensorModelConfig(), ft_force_drift_n=force_drift)
    e = P.SensorErrors.draw(cfg, np.random.default_rng(1))
    gyro, ft = e.gyro_bias.copy(), {k: v.copy() for k, v in e.ft_offset.items()}
    rng, ref = np.random.default_rng(2), np.random.default_rng(2)
    dt = 0.005
    for _ in range(50):
        e.drift(dt, rng)
        r = dt**0.5
        gyro += ref.normal(0.0, cfg.gyro_bias_walk_rad_s * r, 3)
        for side in ("r", "l"):
            if cfg.ft_force_drift_n > 0:
                ft[side][:3] += ref.normal(0.0, cfg.ft_force_drift_n * r, 3)
            ft[side][3:] += ref.normal(0.0, cfg.ft_torque_drift_nm * r, 3)
    assert e.gyro_bias.tolist() == gyro.tolist()
    for side in ("r", "l"):
        assert e.ft_offset[side].tolist() == ft[side].tolist()
    assert rng.normal() == ref.normal()  # and it drew as many numbers


def test_sensor_pipe_latency_and_bandwidth():
    p = P.SensorPipe(1, 0.001, bandwidth_hz=0.0, latency_s=0.002)
    p.reset(np.zeros(1))
    out = []
    for k in range(6):
        p.sample(np.array([1.0 if k >= 1 else 0.0]))
        out.append(float(p.read()[0]))
    assert out == [0.0, 0.0, 0.0, 1.0, 1.0, 1.0]  # the step read two samples late
    f = P.SensorPipe(1, 0.001, bandwidth_hz=100.0, latency_s=0.0)
    f.reset(np.zeros(1))
    for _ in range(int(1 / (2 * np.pi * 100) / 0.001 + 0.5)):  # about one time constant
        f.sample(np.ones(1))
    assert 0.5 < float(f.read()[0]) < 0.8  # 1 - e^-1 = 0.63


def test_torque_speed_line():
    lim = P.TorqueSpeedLimits(np.array([100.0] * 4), np.array([6.0] * 4)).at(np.array([0.0, 3.0, -6.0, 9.0]))
    assert lim[:, 1].tolist() == [100.0, 50.0, 100.0, 0.0] and lim[:, 0].tolist() == [-100.0, -100.0, 0.0, -100.0]


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-50.0, 50.0),  # dq, rad/s
            st.floats(1.0, 300.0),  # tau_max, N m
            st.floats(0.5, 20.0),  # omega0, rad/s
        ),
        min_size=1,
        max_size=8,
    )
)
def test_torque_speed_limits_follow_the_motor_line(rows):
    """Each joint's limits as the docstring defines them, written out per case."""
    dq, tau, w0 = (np.array(c) for c in zip(*rows, strict=True))
    lim = P.TorqueSpeedLimits(tau, w0).at(dq)
    for (d, t, w), (lo, hi) in zip(rows, lim, strict=True):
        drive = t * max(0.0, 1.0 - abs(d) / w)  # in the direction of motion
        assert hi == pytest.approx(drive if d > 0 else t, rel=1e-12, abs=1e-12)
        assert lo == pytest.approx(-drive if d < 0 else -t, rel=1e-12, abs=1e-12)


def test_joint_speed_bounded_by_the_motor():
    """An arm joint commanded far away: on the realistic plant it never exceeds
    its no-load speed; on the ideal plant the same command drives it faster."""
    peaks = {}
    for plant in ("realistic", "ideal"):
        cfg = replace(SimConfig(plant=plant), noise=QUIET)
        if plant == "realistic":
            cfg = replace(cfg, realistic=replace(cfg.realistic, delay_ticks=0))
        emu = Emulator(cfg)
        q = np.array(emu.sensors().q)
        q[ARM] -= 1.5
        v = []
        for _ in range(120):
            emu.set_command(q)
            emu.step()
            v.append(abs(emu.data.qvel[emu.vadr[ARM]]))
        peaks[plant] = max(v)
    limit = RealisticConfig().actuators.arm_speed_rad_s
    assert peaks["realistic"] <= limit * 1.02
    assert peaks["ideal"] > limit * 1.2, peaks
