"""Kinematics (issue 4): FK against MuJoCo's frames, IK round trips, joint limits, stretched knee."""

import mujoco
import numpy as np
import pytest
from helpers import require

from controller.motion.kinematics import IK_JOINTS
from controller.motion.pattern import default_stand_joints
from liptrack import wire
from liptrack.maths.rotations import rpy
from simrobot import constants as C


def test_fk_matches_mujoco_frames(kin):
    m = mujoco.MjModel.from_xml_path(str(C.SCENE_XML))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    qadr = [m.joint(n).qposadr[0] for n in wire.JOINT_NAMES]
    for _ in range(10):
        mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
        d.qpos[qadr] += rng.normal(0, 0.25, len(qadr))
        mujoco.mj_forward(m, d)
        R = d.xmat[m.body("pelvis").id].reshape(3, 3)
        F = kin.frames(kin.configuration(d.qpos[qadr], d.qpos[:3], R))
        assert np.allclose(F.p_r, d.site("r_sole").xpos, atol=1e-10)
        assert np.allclose(F.rot_l, d.site("l_sole").xmat.reshape(3, 3), atol=1e-10)
        assert np.allclose(F.p_b, d.xpos[m.body("pelvis").id], atol=1e-10)
        assert np.allclose(F.rot_c, d.xmat[m.body("chest").id].reshape(3, 3), atol=1e-10)
        assert np.allclose(F.com, d.subtree_com[0], atol=1e-10)


def random_posture(kin, rng):
    j = default_stand_joints(kin)
    j[:15] += rng.normal(0, 0.15, 15)
    j[3], j[9] = abs(j[3]) + 0.1, abs(j[9]) + 0.1
    return np.clip(j, kin.lower, kin.upper)


@pytest.mark.parametrize("seed", range(5))
def test_ik_round_trip(kin, seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        j = random_posture(kin, rng)
        pb, Rb = rng.normal(0, 0.2, 3), rpy(*rng.normal(0, 0.3, 3))
        F = kin.frames(kin.configuration(j, pb, Rb))
        res = kin.ik(F, default_stand_joints(kin))
        assert res.converged and not res.clamped
        F2 = kin.frames(kin.configuration(res.joints, pb, Rb))
        for a, b in [(F.p_r, F2.p_r), (F.p_l, F2.p_l), (F.rot_r, F2.rot_r), (F.rot_l, F2.rot_l), (F.rot_c, F2.rot_c)]:
            assert np.allclose(a, b, atol=1e-9)
        assert np.allclose(res.joints[15:], default_stand_joints(kin)[15:])  # arms, neck untouched


def test_ik_numeric_agrees_with_analytic(kin):
    rng = np.random.default_rng(9)
    j = random_posture(kin, rng)
    F = kin.frames(kin.configuration(j, np.zeros(3), np.eye(3)))
    warm = j + rng.normal(0, 0.02, j.shape)  # warm start near the answer, as from the previous tick
    res = kin.ik_numeric(F, warm, max_iters=20, tol=1e-10)
    assert res.converged
    assert np.allclose(res.joints[IK_JOINTS], j[IK_JOINTS], atol=1e-6)


def test_ik_respects_limits_and_stretched_knee(kin):
    j = default_stand_joints(kin)
    F = kin.frames(kin.configuration(j, np.zeros(3), np.eye(3)))
    far = F.copy()
    far.p_r = F.p_r + np.array([0.0, 0.0, -0.25])  # out of reach: below a straight leg
    res = kin.ik(far, j)
    assert np.all(np.isfinite(res.joints))
    assert res.clamped
    assert np.all(res.joints >= kin.lower - 1e-12) and np.all(res.joints <= kin.upper + 1e-12)
    assert res.joints[wire.JOINT_INDEX["r_knee"]] < 0.05  # stretched, not reversed
    # just reachable, near the singularity: small target motion, small joint motion
    near = F.copy()
    near.p_r = F.p_r + np.array([0.0, 0.0, -0.05])
    j1 = kin.ik(near, j).joints
    near.p_r = near.p_r + np.array([0.0, 0.0, -1e-4])
    j2 = kin.ik(near, j1).joints
    assert np.max(np.abs(j2 - j1)) < 0.02


def test_free_flyer_quaternion_matches_pinocchio(kin):
    import pinocchio as pin

    from controller.motion.kinematics import quat_xyzw

    rng = np.random.default_rng(3)
    for _ in range(50):
        R = rpy(*rng.uniform(-3.0, 3.0, 3))
        q = quat_xyzw(R)
        ref = pin.Quaternion(R).coeffs()
        assert np.allclose(q, ref, atol=1e-12) or np.allclose(q, -ref, atol=1e-12)
        assert np.allclose(pin.Quaternion(q[3], q[0], q[1], q[2]).toRotationMatrix(), R, atol=1e-12)


def test_kinematics_per_tick_calls_hold_no_native_memory(kin):
    """The controller's steady memory growth in the soak (issue 10) was native:
    pin.Quaternion(R) leaked 80 bytes per call. Every tick's kinematics calls
    must leave malloc's in-use bytes where they were (glibc's mallinfo2)."""
    from liptrack import memstats

    if memstats._mallinfo2 is None:
        require("needs glibc's mallinfo2")
    joints = default_stand_joints(kin)
    R = rpy(0.02, -0.03, 0.1)

    def tick() -> None:
        qm = kin.configuration(joints, np.array([0.0, 0.0, 0.8]), R)
        fr = kin.frames(qm)
        kin.frame_placement(kin.f_ft_r)
        kin.ik(fr, joints, max_iters=4, tol=1e-7)

    for _ in range(500):
        tick()
    n = 10000
    m0 = memstats.process_memory()["malloc_in_use_kb"]
    for _ in range(n):
        tick()
    m1 = memstats.process_memory()["malloc_in_use_kb"]
    per_tick = (m1 - m0) * 1024.0 / n
    assert per_tick < 8.0, f"{per_tick:.1f} bytes of native memory held per tick"


def test_frames_are_the_callers_own(kin):
    """``frames`` and ``frame_placement`` hand out views of one copy of each
    pose: a later call (new joint angles, the same Pinocchio data) must not
    change what an earlier one returned, and the caller may modify it."""
    q0 = default_stand_joints(kin)
    q1 = q0.copy()
    q1[IK_JOINTS] += 0.2
    f0 = kin.frames(kin.configuration(q0))
    p_ft0, R_ft0 = kin.frame_placement(kin.f_ft_r)
    keep = [a.copy() for a in (f0.p_r, f0.rot_r, f0.p_l, f0.rot_l, f0.p_b, f0.rot_b, f0.rot_c, f0.com, p_ft0, R_ft0)]
    f1 = kin.frames(kin.configuration(q1))
    p_ft1, _ = kin.frame_placement(kin.f_ft_r)
    assert not np.allclose(f1.p_r, keep[0]) and not np.allclose(p_ft1, keep[8])  # the second pose differs
    for a, b in zip((f0.p_r, f0.rot_r, f0.p_l, f0.rot_l, f0.p_b, f0.rot_b, f0.rot_c, f0.com, p_ft0, R_ft0), keep):
        assert np.array_equal(a, b)
    f1.p_r[:] = 0.0  # writing into a result touches neither the model's data nor another result
    f1.rot_r[:] = 0.0
    assert np.array_equal(kin.frame_placement(kin.f_r)[0], kin.frames(kin.configuration(q1)).p_r)
    assert not np.allclose(kin.frames(kin.configuration(q1)).rot_r, 0.0)
    assert np.allclose(f1.rot_l @ f1.rot_l.T, np.eye(3))  # rot_l is not the zeroed rot_r's memory
