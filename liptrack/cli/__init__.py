"""The ``liptrack`` command: a thin dispatcher over the command families.

Each family's parser and runner lives in its own module: the services'
(``controller.cli``, ``simrobot.cli``, ``dashboard.cli``) beside their
packages, the tools' here (:mod:`.run`, :mod:`.lab`, :mod:`.session`,
:mod:`.motion`). Every subcommand has ``--help``.
"""

from __future__ import annotations

import argparse
import sys

import controller.cli
import dashboard.cli
import simrobot.cli
from liptrack.cli import lab, motion, run, session, tune
from liptrack.cliargs import AddParser, build_parser, run_command

COMMANDS: list[AddParser] = [
    run.COMMANDS[0],  # up
    simrobot.cli.add_parser,
    controller.cli.add_parser,
    *run.COMMANDS[1:2],  # run
    *lab.COMMANDS[:3],  # experiment, bench, soak
    run.COMMANDS[2],  # router
    tune.add_parser,
    *session.COMMANDS,
    dashboard.cli.add_parser,
    *motion.COMMANDS,
]
"""In ``liptrack --help`` order."""


def parser() -> argparse.ArgumentParser:
    """The whole ``liptrack`` parser (for docs and tests)."""
    return build_parser(COMMANDS)


def main(argv: list[str] | None = None) -> int:
    return run_command(COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
