"""One valid sample of every wire message type (shared by the wire, reliability and dashboard tests)."""

from __future__ import annotations

import msgspec

from liptrack import wire


def sample(t: type) -> msgspec.Struct:
    n = wire.NUM_JOINTS
    z3, z2, z4, z6 = [0.1, 0.2, 0.3], [0.1, 0.2], [1.0, 0.0, 0.0, 0.0], [1.0, 2.0, 3.0, 0.1, 0.2, 0.3]
    if t is wire.Sensors:
        return wire.Sensors(tick=5, t=0.025, q=[0.1] * n, dq=[0.0] * n, gyro=z3, accel=[0, 0, 9.81], ft_r=z6, ft_l=z6)
    if t is wire.Command:
        return wire.Command(tick=5, q_ref=[0.2] * n, reset_count=1)
    if t is wire.Truth:
        return wire.Truth(
            tick=1,
            t=0.005,
            base_pos=z3,
            base_quat=z4,
            base_linvel=z3,
            base_angvel=z3,
            com=z3,
            com_vel=z3,
            cop=z2,
            grf=z3,
            contact_r=True,
            contact_l=False,
            sole_pos_r=z3,
            sole_quat_r=z4,
            sole_pos_l=z3,
            sole_quat_l=z4,
            push=z3,
            physics_warnings=2,
            physics_errors=1,
        )
    if t is wire.SimStatus:
        return wire.SimStatus(
            tick=1,
            t=0.005,
            mode="lockstep",
            state="running",
            terrain="flat",
            dt=0.005,
            substeps=5,
            ticks_total=1,
            late_commands=0,
            stale_commands=0,
            bad_messages=0,
            watchdog_trips=0,
            reset_count=1,
            step_time_s=1e-4,
            plant="realistic",
            physics_warnings=3,
            physics_errors=1,
            sensors_sent=12,
            commands_applied=10,
            ticks_without_command=1,
            publish_lag_hist=[3, 1, 0],
            command_latency_hist=[0, 2, 1],
            overruns=0,
        )
    if t is wire.Event:
        return wire.Event(source="sim", kind="push", message="hi", data={"a": 1})
    if t is wire.SimControlRequest:
        return wire.SimControlRequest(op="push", force=z3, duration_s=0.1)
    if t is wire.SimControlReply:
        return wire.SimControlReply(ok=True, status=sample(wire.SimStatus))
    if t is wire.Telemetry:
        return wire.Telemetry(
            tick=1,
            t=0.005,
            state="standing",
            stabilizer=True,
            support="double",
            zmp_ref=z2,
            zmp_mod=z2,
            zmp_meas=None,
            com_ref=z2,
            com=z2,
            com_vel_ref=z2,
            com_vel=z2,
            capture_point=z2,
            cp_margin=-0.05,
            hull=[z2, z2, z2],
            f_ref_r=z3,
            f_ref_l=None,
            f_r=z3,
            f_l=z3,
            tau_ref_r=z3,
            tau_ref_l=None,
            tau_r=z3,
            tau_l=z3,
            alpha=0.5,
            foot_r=z2,
            foot_l=z2,
            z_ctrl=0.0,
            pelvis_roll_ctrl=0.0,
            chest_mod=z2,
            chest_rpy=z3,
            chest_rpy_ref=z3,
            pelvis_rpy=z3,
            pelvis_rpy_ref=z3,
            landing=None,
            gyro_bias=z3,
            K=z3,
            params_version=0,
            ground=[0, 0, 0, 0],
            world_from_pattern=z3,
            compute_s=1e-4,
            timing={"ik": 1e-5},
            latency_s=1e-4,
            late_ticks=0,
            stale_sensors=0,
            duplicate_sensors=0,
            bad_messages=0,
            sensor_gaps=0,
        )
    if t is wire.CtrlStatus:
        return wire.CtrlStatus(state="walking", pattern="walk")
    if t is wire.CtrlControlRequest:
        return wire.CtrlControlRequest(op="start", pattern="walk", overrides={"steps": 4})
    if t is wire.CtrlControlReply:
        return wire.CtrlControlReply(ok=False, error="no", status=sample(wire.CtrlStatus))
    if t is wire.Landing:
        return wire.Landing(side="left", pos=z2, yaw=0.1, k=200)
    if t is wire.PatternInfo:
        return wire.PatternInfo(
            tick=800,
            reset_count=3,
            name="walk",
            dt=0.005,
            n=3,
            stride=1,
            world_from_pattern=z3,
            com=[z3, z3, z3],
            zmp=[z2, z2, z2],
            support=[0, 1, 0],
            feet0=[z2, z2],
            landings=[sample(wire.Landing)],
        )
    raise AssertionError(f"no sample for {t}")
