"""Terrain surfaces and their height maps (pure numpy, no MuJoCo).

The spec strings are parsed by :mod:`liptrack.terrain_spec`:

* ``flat``: the floor plane z = 0.
* ``slope:DEG``: flat up to ``slope_start_m`` along +x, then uphill along +x at
  DEG degrees (negative = downhill), as the paper's 3 degree pavement (Fig. 18).
* ``cross:DEG``: a sideways slope (rising towards +y) beyond ``slope_start_m``.
* ``rough:AMPLITUDE_M:SEED``: pavement: square tiles of random height and small
  random tilt, peak to peak at most AMPLITUDE_M (e.g. 0.01), reproducible by
  SEED; level tiles around the start so the robot starts on level ground.

In MuJoCo every terrain is made of boxes (:func:`boxes`), exact planes; the
height map (:func:`height_map`) describes the same surface for rendering.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from liptrack.terrain_spec import Terrain, parse_terrain  # noqa: F401 (re-exported for the emulator)
from simrobot.constants import FLOOR_GEOM

# Extent (m) and resolution of the terrain and of its height map: covers every built-in pattern.
GROUND_X = (-2.0, 8.0)
GROUND_Y = (-4.0, 4.0)
GROUND_CELL = 0.02
START_FLAT_RADIUS = 0.35  # m of level ground around the start on rough terrain
TILE = 0.25  # side of a paving tile on rough terrain, m
TILES_X = (-1.0, 6.0)  # extent of the paved area, m
TILES_Y = (-2.0, 2.0)
OUTSIDE_TILES_Z = -0.05  # the ground plane around the paved area, m


def grid() -> tuple[np.ndarray, np.ndarray]:
    """x (ncol) and y (nrow) coordinates of the height-map samples, m."""
    nx = int(round((GROUND_X[1] - GROUND_X[0]) / GROUND_CELL)) + 1
    ny = int(round((GROUND_Y[1] - GROUND_Y[0]) / GROUND_CELL)) + 1
    return np.linspace(*GROUND_X, nx), np.linspace(*GROUND_Y, ny)


@dataclass(frozen=True)
class Box:
    """A static box of the terrain: centre (m), half sizes (m), orientation as
    roll/pitch about the world x/y axes (rad)."""

    name: str
    pos: tuple[float, float, float]
    half: tuple[float, float, float]
    pitch: float = 0.0
    roll: float = 0.0


@dataclass(frozen=True)
class Tile:
    """A paving tile: square of side TILE centred at (cx, cy); its top surface
    is the plane z = h + sx (x - cx) + sy (y - cy) (heights m, slopes m/m)."""

    cx: float
    cy: float
    h: float
    sx: float
    sy: float


def tiles(terrain: Terrain) -> list[Tile]:
    """The paving tiles of a ``rough`` terrain (empty otherwise).

    Tiles of side :data:`TILE` over :data:`TILES_X` x :data:`TILES_Y`, each with
    a random height and a small random tilt, so that every top surface stays
    within +-amplitude/2 (peak to peak <= amplitude): pavement, with small steps
    between tiles and inclinations up to about 1 degree per cm of amplitude.
    Tiles touching the disc of :data:`START_FLAT_RADIUS` are level at z = 0.
    """
    if terrain.kind != "rough":
        return []
    rng = np.random.default_rng(terrain.seed)
    amp = terrain.amplitude_m
    half = TILE / 2
    out = []
    nx = int(round((TILES_X[1] - TILES_X[0]) / TILE))
    ny = int(round((TILES_Y[1] - TILES_Y[0]) / TILE))
    for j in range(ny):
        for i in range(nx):
            cx = TILES_X[0] + (i + 0.5) * TILE
            cy = TILES_Y[0] + (j + 0.5) * TILE
            h, sx, sy = rng.uniform(-amp / 4, amp / 4), rng.uniform(-1, 1), rng.uniform(-1, 1)
            # tilt: corners rise at most amp/4 above the centre
            scale = (amp / 4) / (half * (abs(sx) + abs(sy)) + 1e-12)
            sx, sy = sx * scale * rng.uniform(0.3, 1.0), sy * scale * rng.uniform(0.3, 1.0)
            nearest = math.hypot(max(abs(cx) - half, 0.0), max(abs(cy) - half, 0.0))
            if nearest < START_FLAT_RADIUS:
                h = sx = sy = 0.0
            out.append(Tile(cx, cy, h, sx, sy))
    return out


def boxes(terrain: Terrain, slope_start_m: float = 0.6) -> list[Box]:
    """The static boxes that make the terrain in MuJoCo (empty for ``flat``:
    the scene's plane). Boxes rather than a height field: MuJoCo's height field
    makes one contact per prism under a sole (about fifty), which stiffens and
    chatters the soft sole contact; box-box contacts behave as the plane does."""
    depth = 0.25  # half thickness of the ground boxes, m
    if terrain.kind == "slope":
        th = math.radians(terrain.slope_deg)
        x0, x1 = GROUND_X
        y_half = (GROUND_Y[1] - GROUND_Y[0]) / 2
        flat_len = (slope_start_m - x0) / 2
        out = [Box(FLOOR_GEOM, (x0 + flat_len, 0.0, -depth), (flat_len, y_half, depth))]
        L = (x1 - slope_start_m) / math.cos(th) / 2
        # top surface through (slope_start, 0), rising along +x at th
        cx = slope_start_m + L * math.cos(th) + depth * math.sin(th)
        cz = L * math.sin(th) - depth * math.cos(th)
        out.append(Box("terrain_slope", (cx, 0.0, cz), (L, y_half, depth), pitch=-th))
        return out
    if terrain.kind == "cross":
        th = math.radians(terrain.slope_deg)
        x0, x1 = GROUND_X
        y_half = (GROUND_Y[1] - GROUND_Y[0]) / 2
        flat_len = (slope_start_m - x0) / 2
        out = [Box(FLOOR_GEOM, (x0 + flat_len, 0.0, -depth), (flat_len, y_half, depth))]
        L = (x1 - slope_start_m) / 2
        # top surface through the line y = 0, z = 0, rising towards +y at th
        out.append(
            Box(
                "terrain_cross",
                (slope_start_m + L, depth * math.sin(th), -depth * math.cos(th)),
                (L, y_half / math.cos(th), depth),
                roll=th,
            )
        )
        return out
    if terrain.kind == "rough":
        out = []
        half = TILE / 2
        for k, t in enumerate(tiles(terrain)):
            pitch = -math.atan(t.sx)
            roll = math.atan(t.sy)
            # centre below the top surface's centre by depth along the tile's normal
            n = np.array([-t.sx, -t.sy, 1.0]) / math.sqrt(1 + t.sx**2 + t.sy**2)
            c = np.array([t.cx, t.cy, t.h]) - depth * n
            centre = (float(c[0]), float(c[1]), float(c[2]))
            out.append(Box(f"terrain_tile_{k}", centre, (half, half, depth), pitch, roll))
        return out
    return []


def height_map(terrain: Terrain, slope_start_m: float = 0.6) -> np.ndarray:
    """Heights (m) on :func:`grid`, shape (ny, nx), row = y, column = x."""
    xs, ys = grid()
    X, Y = np.meshgrid(xs, ys)
    if terrain.kind == "flat":
        return np.zeros_like(X)
    if terrain.kind == "slope":
        return np.maximum(X - slope_start_m, 0.0) * math.tan(math.radians(terrain.slope_deg))
    if terrain.kind == "cross":
        return np.where(X >= slope_start_m, Y * math.tan(math.radians(terrain.slope_deg)), 0.0)
    return _tile_heights(terrain, X, Y)


def _tile_heights(terrain: Terrain, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Heights of the tiles' top surfaces at points X, Y (OUTSIDE_TILES_Z off the
    paved area). A point is on the tile ``floor((x - x0) / TILE)``."""
    ts = tiles(terrain)
    nx = int(round((TILES_X[1] - TILES_X[0]) / TILE))
    ny = int(round((TILES_Y[1] - TILES_Y[0]) / TILE))
    i = np.floor((X - TILES_X[0]) / TILE).astype(int)
    j = np.floor((Y - TILES_Y[0]) / TILE).astype(int)
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    k = np.where(inside, j * nx + i, 0)
    h = np.array([t.h for t in ts])[k]
    sx = np.array([t.sx for t in ts])[k]
    sy = np.array([t.sy for t in ts])[k]
    cx = np.array([t.cx for t in ts])[k]
    cy = np.array([t.cy for t in ts])[k]
    return np.where(inside, h + sx * (X - cx) + sy * (Y - cy), OUTSIDE_TILES_Z)


def height_at(terrain: Terrain, x: float, y: float, slope_start_m: float = 0.6) -> float:
    """Terrain height at one point (m), exact."""
    if terrain.kind == "flat":
        return 0.0
    if terrain.kind == "slope":
        return max(x - slope_start_m, 0.0) * math.tan(math.radians(terrain.slope_deg))
    if terrain.kind == "cross":
        return y * math.tan(math.radians(terrain.slope_deg)) if x >= slope_start_m else 0.0
    return float(_tile_heights(terrain, np.array(x, dtype=float), np.array(y, dtype=float)))
