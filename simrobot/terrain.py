"""Terrain specs and their height maps (pure numpy, no MuJoCo).

Spec strings (config ``sim.terrain``, ``--terrain``, the control queryable):

* ``flat``: the floor plane z = 0.
* ``slope:DEG``: flat up to ``slope_start_m`` along +x, then uphill along +x at
  DEG degrees (negative = downhill), as the paper's 3 degree pavement (Fig. 18).
* ``rough:AMPLITUDE_M:SEED``: pavement-like unevenness: smooth random bumps of
  peak-to-peak height about AMPLITUDE_M (e.g. 0.01), reproducible by SEED; a
  flat patch around the start so the robot starts on level ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Height-field extent (m) and resolution: covers every built-in pattern.
HFIELD_X = (-2.0, 8.0)
HFIELD_Y = (-4.0, 4.0)
HFIELD_CELL = 0.02
HFIELD_BASE = 0.5  # thickness below z=0, m (MuJoCo's hfield "base")
START_FLAT_RADIUS = 0.35  # m of level ground around the start on rough terrain


@dataclass(frozen=True)
class Terrain:
    kind: str  # "flat", "slope", "rough"
    slope_deg: float = 0.0
    amplitude_m: float = 0.0
    seed: int = 0

    @property
    def spec(self) -> str:
        if self.kind == "flat":
            return "flat"
        if self.kind == "slope":
            return f"slope:{self.slope_deg:g}"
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
        if kind == "slope" and len(parts) == 2:
            deg = float(parts[1])
            if not math.isfinite(deg) or abs(deg) > 20.0:
                raise ValueError("slope must be within +-20 degrees")
            return Terrain("slope", slope_deg=deg)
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
    raise ValueError(f"{spec!r}: expected flat, slope:DEG or rough:AMPLITUDE_M:SEED")


def grid() -> tuple[np.ndarray, np.ndarray]:
    """x (ncol) and y (nrow) coordinates of the height-field samples, m."""
    nx = int(round((HFIELD_X[1] - HFIELD_X[0]) / HFIELD_CELL)) + 1
    ny = int(round((HFIELD_Y[1] - HFIELD_Y[0]) / HFIELD_CELL)) + 1
    return np.linspace(*HFIELD_X, nx), np.linspace(*HFIELD_Y, ny)


def height_map(terrain: Terrain, slope_start_m: float = 0.6) -> np.ndarray:
    """Heights (m) on :func:`grid`, shape (ny, nx), row = y, column = x."""
    xs, ys = grid()
    X, Y = np.meshgrid(xs, ys)
    if terrain.kind == "flat":
        return np.zeros_like(X)
    if terrain.kind == "slope":
        return np.maximum(X - slope_start_m, 0.0) * math.tan(math.radians(terrain.slope_deg))
    rng = np.random.default_rng(terrain.seed)
    # Pavement: a sum of smooth random bumps of 0.1-0.4 m wavelength.
    h = np.zeros_like(X)
    for _ in range(24):
        k = rng.uniform(2 * math.pi / 0.4, 2 * math.pi / 0.1)
        th = rng.uniform(0, 2 * math.pi)
        ph = rng.uniform(0, 2 * math.pi)
        h += np.sin(k * (X * math.cos(th) + Y * math.sin(th)) + ph)
    h -= h.mean()
    span = h.max() - h.min()
    if span > 0:
        h *= terrain.amplitude_m / span
    r = np.hypot(X, Y)
    blend = np.clip((r - START_FLAT_RADIUS) / 0.2, 0.0, 1.0)
    return h * blend


def height_at(terrain: Terrain, x: float, y: float, slope_start_m: float = 0.6) -> float:
    """Terrain height at one point (m), matching :func:`height_map` on its grid."""
    if terrain.kind == "flat":
        return 0.0
    if terrain.kind == "slope":
        return max(x - slope_start_m, 0.0) * math.tan(math.radians(terrain.slope_deg))
    xs, ys = grid()
    h = height_map(terrain, slope_start_m)
    return float(_bilinear(h, xs, ys, x, y))


def _bilinear(h: np.ndarray, xs: np.ndarray, ys: np.ndarray, x: float, y: float) -> float:
    i = np.clip(np.searchsorted(xs, x) - 1, 0, len(xs) - 2)
    j = np.clip(np.searchsorted(ys, y) - 1, 0, len(ys) - 2)
    tx = (x - xs[i]) / (xs[i + 1] - xs[i])
    ty = (y - ys[j]) / (ys[j + 1] - ys[j])
    return (
        h[j, i] * (1 - tx) * (1 - ty)
        + h[j, i + 1] * tx * (1 - ty)
        + h[j + 1, i] * (1 - tx) * ty
        + h[j + 1, i + 1] * tx * ty
    )
