"""``python -m simrobot``: the same as ``liptrack sim``."""

import sys

from controller.cli import main

sys.exit(main(["sim", *sys.argv[1:]]))
