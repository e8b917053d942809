"""``python -m controller``: the same as ``liptrack controller``."""

import sys

from controller.cli import add_parser
from liptrack.cliargs import run_command

sys.exit(run_command([add_parser], ["controller", *sys.argv[1:]]))
