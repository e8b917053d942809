"""Walking patterns (issue 4): generation, checks, file format, preview control."""

import numpy as np
import pytest

from controller.motion.footsteps import GaitParams, walk_plan
from controller.motion.pattern import BUILTIN, builtin
from controller.motion.pattern_check import TOL_LIPM_M, TOL_MULTIBODY_M, check_pattern
from controller.motion.pattern_io import PatternFileError, load_csv, save_csv
from controller.motion.preview import preview_gains, preview_track


@pytest.mark.parametrize("name", BUILTIN)
def test_builtin_pattern_passes_checks(name, patterns, kin):
    p = patterns[name]
    r = check_pattern(p, kin, fk_stride=5)
    assert r.ok, r.failures
    assert r.zmp_min_margin_m >= 0 and r.floor_min_z_m >= -1e-4 and r.fk_max_err < 1e-6
    assert r.lipm_max_err_m < TOL_LIPM_M and r.multibody_max_err_m < TOL_MULTIBODY_M
    assert p.dt == 0.005 and np.allclose(np.diff(p.t), 0.005)


def test_paper_parameters(patterns):
    w = patterns["walk"]
    assert w.meta["gait"]["step_length"] == 0.265 and w.meta["gait"]["step_period"] == 1.1
    assert len(w.footsteps) >= 10
    xs = [f.x for f in w.footsteps]
    assert np.allclose(np.diff(xs[:-1]), 0.265)
    t = patterns["turn"]
    assert np.degrees(t.footsteps[-1].yaw) == pytest.approx(-90.0)  # clockwise 90 degrees
    pv = patterns["pavement"]
    assert pv.meta["gait"]["step_length"] == 0.2 and pv.meta["gait"]["step_period"] == 1.2
    s = patterns["stand"]
    assert np.allclose(s.com, s.com[0], atol=1e-4) and np.all(s.support == 0)


def test_support_phases_and_swing(patterns):
    w = patterns["walk"]
    lifts, lands = w.meta["lift_t"], w.meta["land_t"]
    k = int(round((lifts[0] + lands[0]) / 2 / w.dt))
    assert w.support_name(k) == "left"  # the right foot swings first
    assert w.p_r[k, 2] > 0.03 and w.p_l[k, 2] == 0.0
    assert 0.0 < w.swing_progress(k) < 1.0
    # smooth lift-off and touch-down: no vertical velocity at either end
    i0, i1 = int(round(lifts[0] / w.dt)), int(round(lands[0] / w.dt))
    vz = np.diff(w.p_r[:, 2]) / w.dt
    assert abs(vz[i0]) < 1e-3 and abs(vz[i1 - 1]) < 5e-3


def test_swing_sole_does_not_skim_the_floor(patterns):
    """Each swing stays more than 0.5 mm above the floor until its last 6 %:
    a servo-held stance leg sags by a few tenths of a millimetre, and a sole
    that lingers just above the floor lands that early, in single support by
    the pattern (the former s^3 (1 - s)^4 profile lingered for its last 10 %)."""
    w = patterns["walk"]
    for side, p in (("right", w.p_r), ("left", w.p_l)):
        for f, t0, t1 in zip(w.footsteps, w.meta["lift_t"], w.meta["land_t"]):
            if f.side != side:
                continue
            i0, i1 = int(round(t0 / w.dt)), int(round(t1 / w.dt))
            z = p[i0:i1, 2]
            s = (np.arange(i0, i1) * w.dt - t0) / (t1 - t0)
            low = (z < 5e-4) & (s > 0.5)
            assert not low.any() or s[low].min() > 0.94, (side, t0, s[low].min())


def test_configurable_gait(kin):
    p = builtin("walk", kin, steps=3, step_length=0.1, step_period=0.9, foot_height=0.03, step_width=0.18)
    assert len(p.footsteps) == 3
    assert p.p_r[:, 2].max() == pytest.approx(0.03, abs=1e-3)
    assert abs(p.p_l[0, 1] - p.p_r[0, 1]) == pytest.approx(0.18)
    with pytest.raises(ValueError):
        GaitParams(step_period=0.1).validate()


def test_preview_control_tracks_zmp():
    g = preview_gains(0.87, 0.005)
    t = np.arange(1200) * 0.005
    ref = np.where((t > 1.0) & (t < 3.0), 0.08, 0.0)
    ref = np.convolve(ref, np.ones(40) / 40, mode="same")  # ramps of 0.2 s, like double support
    x = preview_track(ref, g)
    zmp = x @ g.C.ravel()
    assert np.max(np.abs(zmp - ref)) < 0.005
    assert x[0, 1] == pytest.approx(0.0, abs=0.01)  # starts (nearly) at rest


def test_csv_round_trip(patterns, tmp_path):
    p = patterns["turn"]
    f = tmp_path / "turn.csv"
    save_csv(p, f)
    q = load_csv(f)
    assert q.n == p.n and q.name == "turn"
    for a in ("joints", "zmp", "com", "p_r", "quat_l", "support"):
        assert np.allclose(getattr(q, a), getattr(p, a), atol=1e-7)
    assert len(q.footsteps) == len(p.footsteps)


@pytest.mark.parametrize(
    "mangle, msg",
    [
        (lambda t: t[: len(t) * 2 // 3], "truncated"),
        (lambda t: t.replace("# liptrack-pattern 1", "# something else", 1), "not a liptrack-pattern"),
        (lambda t: t.replace("# samples:", "# smpls:", 1), "samples"),
        (lambda t: t.replace(",double,", ",hovering,", 1), "support must be"),
        (lambda t: t.replace("q_r_knee", "q_r_kneee", 1), "missing columns"),
        (
            lambda t: "\n".join(
                line if i != 10 else line.replace("0.", "x.", 1) for i, line in enumerate(t.splitlines())
            ),
            "not a number",
        ),
        (lambda t: "", "not a liptrack-pattern"),
    ],
)
def test_bad_pattern_files_give_clear_errors(patterns, tmp_path, mangle, msg):
    f = tmp_path / "p.csv"
    save_csv(patterns["stand"], f)
    f.write_text(mangle(f.read_text()))
    with pytest.raises(PatternFileError) as e:
        load_csv(f)
    assert msg in str(e.value) and str(f) in str(e.value)


def test_footstep_plan_timing():
    plan = walk_plan(GaitParams(steps=4, step_period=1.0, double_support_ratio=0.2, start_s=1.0, end_s=1.5))
    assert plan.lift_t == [1.0, 2.0, 3.0, 4.0]
    assert np.allclose(np.array(plan.land_t) - np.array(plan.lift_t), 0.8)
    assert plan.steps[-1].x == plan.steps[-2].x  # closing step


def test_prepared_caches_match_their_definitions(patterns):
    """``Pattern.prepare`` (run off the tick path) fills what the first walking
    ticks read: the rotation matrices of every quaternion, and for each
    single-support sample the sample where its swing foot lands (the end of
    its run of the same support)."""
    from controller.motion.pattern import SUPPORT_DOUBLE
    from liptrack.maths.rotations import quat_to_matrix

    p = patterns["walk"]
    p._rot.clear()
    assert p.prepare() is p and {"b", "c", "r", "l", "land_index"} <= set(p._rot)
    for key in ("b", "c", "r", "l"):
        q = getattr(p, f"quat_{key}")
        for k in range(0, p.n, 97):
            np.testing.assert_allclose(p.rotations(key)[k], quat_to_matrix(q[k]), atol=1e-15)
    land = p._rot["land_index"]
    single = [k for k in range(p.n - 1) if int(p.support[k]) != SUPPORT_DOUBLE]
    assert len(single) > 100
    for k in single:
        j = int(land[k])
        assert j > k and all(p.support[k:j] == p.support[k]) and (j == p.n or p.support[j] != p.support[k])
