"""Terrain specs: the grammar of ``sim.terrain``, ``--terrain`` and the
emulator's control queryable, shared by every process (pure, stdlib only).

* ``flat``: the floor plane z = 0.
* ``slope:DEG``: flat up to ``slope_start_m`` along +x, then uphill along +x at
  DEG degrees (negative = downhill), as the paper's 3 degree pavement (Fig. 18).
* ``cross:DEG``: flat up to ``slope_start_m`` along +x, then a sideways slope:
  the ground rises towards +y (the robot's left) at DEG degrees (negative:
  towards its right); along +x it stays level.
* ``rough:AMPLITUDE_M:SEED``: pavement: square tiles of random height and small
  random tilt, peak to peak at most AMPLITUDE_M (e.g. 0.01), reproducible by
  SEED.

The surfaces themselves are built by :mod:`simrobot.terrain`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Terrain:
    kind: str  # "flat", "slope", "cross", "rough"
    slope_deg: float = 0.0
    amplitude_m: float = 0.0
    seed: int = 0

    @property
    def spec(self) -> str:
        if self.kind == "flat":
            return "flat"
        if self.kind in ("slope", "cross"):
            return f"{self.kind}:{self.slope_deg:g}"
        return f"rough:{self.amplitude_m:g}:{self.seed}"


def parse_terrain(spec: str) -> Terrain:
    """Parse a terrain spec; raises ValueError with what is wrong."""
    if not isinstance(spec, str):
        raise ValueError(f"terrain must be a string, got {spec!r}")
    parts = spec.strip().split(":")
    kind = parts[0]
    try:
        if kind == "flat" and len(parts) == 1:
            return Terrain("flat")
        if kind in ("slope", "cross") and len(parts) == 2:
            deg = float(parts[1])
            if not math.isfinite(deg) or abs(deg) > 20.0:
                raise ValueError(f"{kind} must be within +-20 degrees")
            return Terrain(kind, slope_deg=deg)
        if kind == "rough" and len(parts) == 3:
            amp = float(parts[1])
            seed = int(parts[2])
            if not math.isfinite(amp) or not 0.0 <= amp <= 0.05:
                raise ValueError("rough amplitude must be in [0, 0.05] m")
            return Terrain("rough", amplitude_m=amp, seed=seed)
    except ValueError as e:
        if "must" in str(e):
            raise ValueError(f"{spec!r}: {e}") from None
        raise ValueError(f"{spec!r}: bad number ({e})") from None
    raise ValueError(f"{spec!r}: {ACCEPTED}")


ACCEPTED = "expected flat, slope:DEG, cross:DEG or rough:AMPLITUDE_M:SEED (e.g. slope:3, cross:-5, rough:0.01:7)"
"""The accepted forms, as every error names them."""
