"""Planar convex-polygon geometry for support polygons (numpy only).

Polygons are (N, 2) arrays of vertices in counter-clockwise order, in metres.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np


def rectangle(center: np.ndarray, yaw: float, x_range: tuple[float, float], y_range: tuple[float, float]) -> np.ndarray:
    """The CCW corners of a rectangle [x_range] x [y_range] in a frame at
    ``center`` (x, y) turned by ``yaw`` (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    cx, cy = float(center[0]), float(center[1])
    out = []
    for x, y in (
        (x_range[0], y_range[0]),
        (x_range[1], y_range[0]),
        (x_range[1], y_range[1]),
        (x_range[0], y_range[1]),
    ):
        out.append((cx + c * x - s * y, cy + s * x + c * y))
    return np.array(out)


def convex_hull(points: np.ndarray | list) -> np.ndarray:
    """Convex hull (CCW, no collinear points) of (N, 2) points: Andrew's monotone chain."""
    return np.array(convex_hull_pts(points), dtype=float).reshape(-1, 2)


def rectangle_pts(
    cx: float, cy: float, yaw: float, x_range: tuple[float, float], y_range: tuple[float, float]
) -> list[tuple[float, float]]:
    """:func:`rectangle` as a list of (x, y) tuples (for the per-tick hot path)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return [
        (cx + c * x - s * y, cy + s * x + c * y)
        for x, y in (
            (x_range[0], y_range[0]),
            (x_range[1], y_range[0]),
            (x_range[1], y_range[1]),
            (x_range[0], y_range[1]),
        )
    ]


def convex_hull_pts(points: np.ndarray | list) -> list[tuple[float, float]]:
    """:func:`convex_hull` on and to a list of (x, y) tuples."""
    raw = points.tolist() if isinstance(points, np.ndarray) else points
    pts = sorted({(float(p[0]), float(p[1])) for p in raw})
    if len(pts) <= 2:
        return pts

    # Andrew's monotone chain: the lower hull left to right, the upper right to left
    lower, upper = _chain(pts), _chain(reversed(pts))
    return lower[:-1] + upper[:-1]


def _chain(pts: Iterable[tuple[float, float]]) -> list[tuple[float, float]]:
    """One half of the monotone chain over sorted points: each kept point turns
    left. The cross product (a - o) x (p - o) is written out (a function call
    per test cost most of the time)."""
    out: list[tuple[float, float]] = []
    for p in pts:
        px, py = p
        while len(out) >= 2:
            (ox, oy), (ax, ay) = out[-2], out[-1]
            if (ax - ox) * (py - oy) - (ay - oy) * (px - ox) > 0:
                break
            out.pop()
        out.append(p)
    return out


def _pts(poly: np.ndarray | list) -> list:
    return poly.tolist() if isinstance(poly, np.ndarray) else poly


def signed_distance(poly: np.ndarray, p: np.ndarray) -> float:
    """Distance from ``p`` to the polygon's boundary: negative inside, positive outside."""
    _, d2, inside = _closest(_pts(poly), p)
    d = math.sqrt(d2)
    return -d if inside else d


def contains(poly: np.ndarray, p: np.ndarray, margin: float = 0.0) -> bool:
    """True if ``p`` is inside the CCW convex polygon (or within ``margin`` m outside)."""
    P = _pts(poly)
    n = len(P)
    x, y = float(p[0]), float(p[1])
    for i in range(n):
        ax, ay = P[i]
        bx, by = P[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        cr = ex * (y - ay) - ey * (x - ax)
        if cr < 0:
            L = math.hypot(ex, ey)
            if L == 0 or -cr / L > margin:
                return False
    return True


def closest_point(poly: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point of the polygon (boundary or inside) closest to ``p``."""
    best, _, inside = _closest(_pts(poly), p)
    return np.array([float(p[0]), float(p[1])]) if inside else best


def _closest(P: list, p: np.ndarray) -> tuple[np.ndarray, float, bool]:
    """In one pass over the CCW polygon's edges: the boundary point closest to
    ``p``, its squared distance, and whether ``p`` is inside (as
    :func:`contains` with no margin)."""
    best = (0.0, 0.0)
    best_d2 = math.inf
    inside = True
    n = len(P)
    px, py = float(p[0]), float(p[1])
    for i in range(n):
        ax, ay = P[i]
        bx, by = P[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        if ex * (py - ay) - ey * (px - ax) < 0:
            inside = False
        L2 = ex * ex + ey * ey
        t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((px - ax) * ex + (py - ay) * ey) / L2))
        cx, cy = ax + t * ex, ay + t * ey
        d2 = (px - cx) ** 2 + (py - cy) ** 2
        if d2 < best_d2:
            best_d2 = d2
            best = (cx, cy)
    return np.array(best), best_d2, inside


def project_on_line(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, float]:
    """Foot of the perpendicular from ``p`` on line ab, and its parameter t
    (0 at a, 1 at b; unclipped)."""
    a = np.asarray(a, dtype=float)[:2]
    e = np.asarray(b, dtype=float)[:2] - a
    L2 = float(e @ e)
    t = 0.0 if L2 == 0 else float((np.asarray(p, dtype=float)[:2] - a) @ e) / L2
    return a + t * e, t
