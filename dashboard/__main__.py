"""``python -m dashboard``: the same as ``liptrack dashboard``."""

import sys

from controller.cli import main

sys.exit(main(["dashboard", *sys.argv[1:]]))
