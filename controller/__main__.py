"""``python -m controller``: the same as ``liptrack controller``."""

import sys

from controller.cli import main

sys.exit(main(["controller", *sys.argv[1:]]))
