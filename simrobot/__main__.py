"""``python -m simrobot``: the same as ``liptrack sim``."""

import sys

from liptrack.cliargs import run_command
from simrobot.cli import add_parser

sys.exit(run_command([add_parser], ["sim", *sys.argv[1:]]))
