"""``liptrack record``, ``replay``, ``recover`` and ``export``: session files."""

from __future__ import annotations

import argparse
import sys

from liptrack.cliargs import add_common, config_from_args, stop_on_signals


def _record_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "record",
        help="record the robot's namespace to an MCAP session file",
        description="Subscribe to everything under liptrack/<robot> and write it to MCAP, with "
        "Foxglove 3D channels, metadata and the robot model. Stops on Ctrl-C.",
    )
    add_common(p)
    p.add_argument("--out", metavar="FILE.mcap", help="session file (default: sessions/<start time>.mcap)")
    p.set_defaults(func=_record_run)


def _record_run(args: argparse.Namespace) -> int:
    from liptrack.session.recorder import main

    cfg = config_from_args(args)
    return main(cfg, args.out, stop_on_signals())


def _recover_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "recover",
        help="rebuild a complete MCAP file from one a killed recorder left",
        description="Read every complete chunk of a truncated session file and write a complete, indexed MCAP file.",
    )
    p.add_argument("file")
    p.add_argument("--out", metavar="FILE", help="output (default: FILE with .recovered.mcap)")
    p.set_defaults(func=_recover_run)


def _recover_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from liptrack.session.recorder import SessionFileError, recover

    out = args.out or str(Path(args.file).with_suffix(".recovered.mcap"))
    try:
        counts = recover(args.file, out)
    except SessionFileError as e:
        print(f"liptrack recover: {e}", file=sys.stderr)
        return 2
    print(f"{out}: {sum(counts.values())} messages on {len(counts)} topics")
    return 0


def _replay_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="replay a session onto Zenoh, or summarise it",
        description="Republish a recorded session's messages under the same keys (or another "
        "robot namespace) with the original timing, or print its summary.",
    )
    add_common(p)
    p.add_argument("file")
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--start", type=float, help="from this many seconds into the session")
    p.add_argument("--end", type=float, help="up to this many seconds into the session")
    p.add_argument("--namespace", help="publish under liptrack/<NAMESPACE> instead of the recorded robot")
    p.add_argument("--summary", action="store_true", help="print the session's facts instead of replaying")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_replay_run)


def _replay_run(args: argparse.Namespace) -> int:
    import json

    from liptrack.session.recorder import SessionFileError
    from liptrack.session.replay import replay, summary

    try:
        if args.summary:
            d = summary(args.file)
            if args.json:
                print(json.dumps(d))
            else:
                for k, v in d.items():
                    print(f"{k}: {v}")
            return 0
        if not 0 < args.speed < 1000:
            print("liptrack replay: --speed must be in (0, 1000)", file=sys.stderr)
            return 2
        from liptrack.net import open_session

        cfg = config_from_args(args)
        stop = stop_on_signals()
        with open_session(cfg.network) as session:
            n = replay(args.file, session, args.speed, args.start, args.end, args.namespace, stop)
        print(f"replayed {n} messages")
        return 0
    except SessionFileError as e:
        print(f"liptrack replay: {e}", file=sys.stderr)
        return 2


def _export_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export one topic of a session to CSV")
    p.add_argument("file")
    p.add_argument("--topic", required=True, help="key expression, or its end such as ctrl/telemetry")
    p.add_argument("--csv", required=True, metavar="OUT")
    p.set_defaults(func=_export_run)


def _export_run(args: argparse.Namespace) -> int:
    from liptrack.session.recorder import SessionFileError
    from liptrack.session.replay import export_csv

    try:
        n = export_csv(args.file, args.topic, args.csv)
    except SessionFileError as e:
        print(f"liptrack export: {e}", file=sys.stderr)
        return 2
    print(f"{args.csv}: {n} rows")
    return 0


COMMANDS = [_record_parser, _replay_parser, _recover_parser, _export_parser]
