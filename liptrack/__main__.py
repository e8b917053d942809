"""``python -m liptrack``: the same as the ``liptrack`` command."""

import sys

from liptrack.cli import main

sys.exit(main())
