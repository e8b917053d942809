"""Generate a built-in pattern into the cache in a process of its own.

Generating a walk takes seconds of CPU (8.6 s for the 10-step walk on the
development VM). Done in the controller's pattern thread it shares the GIL with
the 5 ms tick, and the tick's answers come late. :func:`generate_into_cache`
runs it in a child process instead (normal priority, its own interpreter) and
returns once the cache has it; the caller then loads it from the cache.

    python -m controller.motion.pattern_worker NAME DT '{"steps": 4}'
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from typing import Any

TIMEOUT_S = 600.0
"""A generation that takes longer than this is stopped (and reported)."""


def generate_into_cache(name: str, dt: float, overrides: dict[str, Any], timeout_s: float = TIMEOUT_S) -> None:
    """Generate the built-in pattern ``name`` (with ``overrides``) into the
    cache in a child process. Raises RuntimeError with the child's last error
    line if it fails (a bad pattern, a broken install)."""
    r = subprocess.run(
        [sys.executable, "-m", "controller.motion.pattern_worker", name, repr(float(dt)), json.dumps(overrides)],
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    if r.returncode != 0:
        lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
        raise RuntimeError(lines[-1] if lines else f"pattern worker exited with code {r.returncode}")


def ensure_cached(
    name: str, dt: float, overrides: dict[str, Any], on_generate: Callable[[], None] | None = None
) -> bool:
    """:func:`generate_into_cache` unless the cache has the pattern already
    (``on_generate`` is called first, if it has not). True if generated now."""
    from controller.motion.pattern_io import cached_path

    if cached_path(name, dt, None, **overrides).exists():
        return False
    if on_generate is not None:
        on_generate()
    generate_into_cache(name, dt, overrides)
    return True


def main(argv: list[str]) -> int:
    from controller.motion.pattern_io import builtin_cached

    name, dt, overrides = argv[0], float(argv[1]), json.loads(argv[2]) if len(argv) > 2 else {}
    builtin_cached(name, None, dt, None, True, **overrides)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
