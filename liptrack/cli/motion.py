"""``liptrack gains`` and ``liptrack pattern``: the paper's maths and walking patterns, offline."""

from __future__ import annotations

import argparse
import sys


def _gains_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "gains",
        help="LIPM tracking gains K by pole placement (eqs. 25-27)",
        description="Compute the state feedback K = [k1, k2, k3] of eq. (26) that places the poles of "
        "A - B K (eq. 27) for the LIPM with ZMP delay (eq. 25). 'omega' stands for -omega_c = "
        "-sqrt(g/z_c), the pendulum's stable pole.",
    )
    p.add_argument("--zc", type=float, default=0.87, help="CoM height z_c, m (default 0.87)")
    p.add_argument("--tp", type=float, default=0.05, help="ZMP delay T_p, s (default 0.05)")
    p.add_argument(
        "--tp-from",
        metavar="STEP_RESPONSE_JSON",
        help="use the T_p identified by `liptrack experiment step-response` (DIR/step-response.json)",
    )
    p.add_argument("--poles", default="-13,-3,omega", help="three poles, e.g. -13,-3,omega or -3+2j,-3-2j,-10")
    p.add_argument("--g", type=float, default=9.81, help="gravity, m/s^2")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_gains_run)


def _gains_run(args: argparse.Namespace) -> int:
    import json
    import math

    from controller.com_zmp.lipm import omega
    from controller.com_zmp.tracking import GainError, closed_loop_poles, parse_poles, tracking_gains

    try:
        if args.tp_from:
            try:
                sr = json.loads(open(args.tp_from).read())
            except (OSError, ValueError) as e:
                raise GainError(f"--tp-from {args.tp_from}: {e}") from None
            if not isinstance(sr, dict) or "identified_T_p_s" not in sr:
                raise GainError(f"--tp-from {args.tp_from}: not a step-response.json (no identified_T_p_s)")
            if sr["identified_T_p_s"] is None:
                raise GainError(f"--tp-from {args.tp_from}: {sr.get('identified_from', 'nothing identified')}")
            args.tp = float(sr["identified_T_p_s"])
        if not (math.isfinite(args.zc) and args.zc > 0):
            raise GainError(f"--zc must be a positive number of metres, got {args.zc}")
        if not (math.isfinite(args.tp) and args.tp > 0):
            raise GainError(f"--tp must be a positive number of seconds, got {args.tp}")
        poles = parse_poles(args.poles, args.zc, args.g)
        K = tracking_gains(args.zc, args.tp, poles, args.g)
    except GainError as e:
        print(f"liptrack gains: {e}", file=sys.stderr)
        return 2
    cl = closed_loop_poles(K, args.zc, args.tp, args.g)

    def cj(z: complex) -> float | list[float]:
        return float(z.real) if abs(z.imag) < 1e-12 else [float(z.real), float(z.imag)]

    out = {
        "K": [float(k) for k in K],
        "poles": [cj(p) for p in poles],
        "closed_loop_poles": [cj(p) for p in cl],
        "omega_c": omega(args.zc, args.g),
        "z_c": args.zc,
        "T_p": args.tp,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"z_c = {args.zc} m, T_p = {args.tp} s, omega_c = {out['omega_c']:.4f} rad/s")
        print("poles: " + ", ".join(str(p) for p in out["poles"]))
        print(f"K = [{K[0]:.6g}, {K[1]:.6g}, {K[2]:.6g}]")
    return 0


def _pattern_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pattern",
        help="generate, save and check walking patterns",
        description="Generate a built-in walking pattern (stand, walk, turn, pavement) and write "
        "it in the liptrack-pattern CSV format, or check a pattern file.",
    )
    p.add_argument("name", nargs="?", help="built-in pattern: stand, walk, turn, pavement")
    p.add_argument("--out", metavar="FILE", help="write the pattern here (CSV)")
    p.add_argument("--check", metavar="FILE", help="check this pattern file instead")
    for opt, typ, hlp in (
        ("steps", int, "number of steps"),
        ("step-length", float, "m"),
        ("step-period", float, "s"),
        ("double-support-ratio", float, "0..1"),
        ("step-width", float, "m"),
        ("foot-height", float, "m"),
        ("turn-deg", float, "deg"),
    ):
        p.add_argument(f"--{opt}", type=typ, help=hlp)
    p.add_argument("--duration", type=float, help="stand: length, s")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_pattern_run)


def _pattern_run(args: argparse.Namespace) -> int:
    import json

    from controller.motion.kinematics import Kinematics
    from controller.motion.pattern import BUILTIN
    from controller.motion.pattern_check import check_pattern
    from controller.motion.pattern_io import PatternFileError, builtin_cached, load_csv, save_csv

    kin = Kinematics()
    if args.check:
        try:
            pat = load_csv(args.check)
        except PatternFileError as e:
            print(f"liptrack pattern: {e}", file=sys.stderr)
            return 2
    else:
        if args.name not in BUILTIN:
            print(f"liptrack pattern: give a built-in name ({', '.join(BUILTIN)}) or --check FILE", file=sys.stderr)
            return 2
        ov = {
            k: getattr(args, k)
            for k in (
                "steps",
                "step_length",
                "step_period",
                "double_support_ratio",
                "step_width",
                "foot_height",
                "turn_deg",
            )
            if getattr(args, k) is not None
        }
        try:
            pat = builtin_cached(args.name, kin, duration_s=args.duration, **ov)
        except ValueError as e:
            print(f"liptrack pattern: {e}", file=sys.stderr)
            return 2
        if args.out:
            save_csv(pat, args.out)
    rep = check_pattern(pat, kin)
    d = rep.as_dict()
    d["duration_s"] = pat.duration
    d["steps"] = len(pat.footsteps)
    if args.out:
        d["file"] = args.out
    if args.json:
        print(json.dumps(d))
    else:
        print(
            f"{pat.name}: {pat.n} samples ({pat.duration:.2f} s), {len(pat.footsteps)} steps"
            + (f", written to {args.out}" if args.out else "")
        )
        print(f"  ZMP margin in the support polygon: {rep.zmp_min_margin_m * 1000:.1f} mm (min)")
        print(f"  LIPM equation error: max {rep.lipm_max_err_m * 1000:.1f} mm, rms {rep.lipm_rms_err_m * 1000:.1f} mm")
        print(
            f"  whole-body ZMP error: max {rep.multibody_max_err_m * 1000:.1f} mm, "
            f"rms {rep.multibody_rms_err_m * 1000:.1f} mm"
        )
        print(f"  lowest sole corner: {rep.floor_min_z_m * 1000:.2f} mm; FK error {rep.fk_max_err:.1e}")
        print("  OK" if rep.ok else "  FAILED: " + "; ".join(rep.failures))
    return 0 if rep.ok else 1


COMMANDS = [_pattern_parser, _gains_parser]
