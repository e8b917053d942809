"""The hrp4c_like model (issue 2): Menagerie conventions, HRP-4C-class figures, a
smoke test failing on MuJoCo warnings, and MuJoCo/Pinocchio agreement."""

import mujoco
import numpy as np
import pytest

from controller.motion.kinematics import Kinematics
from liptrack import wire
from simrobot import constants as C


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(C.SCENE_XML))


def test_joint_order_is_the_wire_order(model):
    actuated = tuple(model.actuator(i).name for i in range(model.nu))
    assert actuated == wire.JOINT_NAMES
    for n in wire.JOINT_NAMES:
        assert model.actuator(n).trntype == mujoco.mjtTrn.mjTRN_JOINT


def test_named_elements_exist(model):
    for site in [C.IMU_SITE, C.CHEST_SITE, *C.FT_SITES.values(), *C.SOLE_SITES.values()]:
        model.site(site)
    for s in [C.GYRO_SENSOR, C.ACCEL_SENSOR, *C.FORCE_SENSORS.values(), *C.TORQUE_SENSORS.values()]:
        model.sensor(s)
    for b in [C.ROOT_BODY, C.CHEST_BODY, *C.SOLE_BODIES.values(), *C.HIP_BODIES.values()]:
        model.body(b)
    model.key(C.STAND_KEYFRAME)
    model.geom(C.FLOOR_GEOM)
    assert model.jnt_type[model.joint(C.ROOT_JOINT).id] == mujoco.mjtJoint.mjJNT_FREE


def test_hrp4c_class_figures(model):
    d = mujoco.MjData(model)
    assert model.body_subtreemass[0] == pytest.approx(43.0, abs=0.5)
    # standing height with straight legs (all joints zero), feet on the floor
    mujoco.mj_resetData(model, d)
    mujoco.mj_kinematics(model, d)
    d.qpos[2] -= min(d.site_xpos[model.site(s).id][2] for s in C.SOLE_SITES.values())
    mujoco.mj_forward(model, d)
    head = model.body("head").id
    top = max(d.geom_xpos[g][2] + model.geom_size[g][0] for g in range(model.ngeom) if model.geom_bodyid[g] == head)
    assert top == pytest.approx(1.58, abs=0.03)
    # walking posture (stand keyframe): CoM near z_c = 0.87 m, knees bent
    mujoco.mj_resetDataKeyframe(model, d, model.key(C.STAND_KEYFRAME).id)
    mujoco.mj_forward(model, d)
    assert d.subtree_com[0][2] == pytest.approx(0.87, abs=0.01)
    assert d.qpos[model.joint("r_knee").qposadr[0]] > 0.3
    sole = model.geom(C.SOLE_GEOMS["r"])
    assert 2 * sole.size[0] == pytest.approx(0.22, abs=0.01) and 2 * sole.size[1] == pytest.approx(0.11, abs=0.01)
    # realistic limits: every joint limited, armature and torque limits set
    for n in wire.JOINT_NAMES:
        j = model.joint(n)
        assert j.limited and j.armature[0] > 0
        a = model.actuator(n)
        assert a.forcelimited and 5 <= a.forcerange[1] <= 250


def test_options_for_stable_contacts(model):
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.gravity[2] == pytest.approx(-9.81)
    assert model.geom(C.FLOOR_GEOM).friction[0] == pytest.approx(1.0)


def test_smoke_noisy_controls_no_warnings_no_nan(model):
    """Menagerie-style: step with noisy controls; any MuJoCo warning fails."""
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key(C.STAND_KEYFRAME).id)
    rng = np.random.default_rng(0)
    ctrl0 = d.ctrl.copy()
    for _ in range(3000):
        d.ctrl[:] = ctrl0 + rng.normal(0, 0.05, model.nu)
        mujoco.mj_step(model, d)
        assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qacc))
    assert all(d.warning[i].number == 0 for i in range(len(d.warning))), [
        (mujoco.mjtWarning(i).name, d.warning[i].number) for i in range(len(d.warning)) if d.warning[i].number
    ]


def test_stand_keyframe_stands_unaided(model):
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key(C.STAND_KEYFRAME).id)
    z0 = d.qpos[2]
    for _ in range(5000):  # 5 s of servoing the keyframe posture, nothing else
        mujoco.mj_step(model, d)
    assert d.qpos[2] == pytest.approx(z0, abs=0.01)
    assert abs(d.qpos[0]) < 0.01 and d.qpos[3] > 0.999  # upright


def test_honest_robot_free_base_no_welds(model):
    assert model.neq == 0  # no equality constraints (welds)
    root = model.body(C.ROOT_BODY)
    assert root.parentid[0] == 0 and model.body_jntnum[root.id] == 1
    assert model.jnt_type[model.body_jntadr[root.id]] == mujoco.mjtJoint.mjJNT_FREE
    # every actuator drives one robot joint: nothing pushes the body from outside
    assert all(model.actuator_trnid[i, 0] != model.joint(C.ROOT_JOINT).id for i in range(model.nu))
    # only the robot and the floor: no other bodies that could hold it up
    assert model.nbody - 1 == len([b for b in range(1, model.nbody) if model.body_rootid[b] == root.id])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mujoco_and_pinocchio_agree(model, seed):
    """Total mass, CoM and foot frames agree in random postures."""
    kin = Kinematics()
    assert kin.mass == pytest.approx(model.body_subtreemass[0], abs=1e-9)
    d = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    mujoco.mj_resetDataKeyframe(model, d, model.key(C.STAND_KEYFRAME).id)
    qadr = [model.joint(n).qposadr[0] for n in wire.JOINT_NAMES]
    d.qpos[qadr] += rng.normal(0, 0.2, len(qadr))
    quat = rng.normal(0, 1, 4)
    d.qpos[3:7] = quat / np.linalg.norm(quat)
    d.qpos[0:3] = rng.normal(0, 0.3, 3)
    mujoco.mj_forward(model, d)
    R = d.xmat[model.body(C.ROOT_BODY).id].reshape(3, 3)
    q = kin.configuration(d.qpos[qadr], d.qpos[0:3], R)
    F = kin.frames(q)
    assert np.allclose(F.com, d.subtree_com[0], atol=1e-9)
    for side, p, Rf in (("r", F.p_r, F.rot_r), ("l", F.p_l, F.rot_l)):
        site = model.site(C.SOLE_SITES[side]).id
        assert np.allclose(p, d.site_xpos[site], atol=1e-9)
        assert np.allclose(Rf, d.site_xmat[site].reshape(3, 3), atol=1e-9)
    assert np.allclose(F.rot_c, d.xmat[model.body(C.CHEST_BODY).id].reshape(3, 3), atol=1e-9)
    assert np.allclose(F.rot_b, R, atol=1e-12)
