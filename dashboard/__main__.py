"""``python -m dashboard``: the same as ``liptrack dashboard``."""

import sys

from dashboard.cli import add_parser
from liptrack.cliargs import run_command

sys.exit(run_command([add_parser], ["dashboard", *sys.argv[1:]]))
