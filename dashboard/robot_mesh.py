"""The robot's visual geometry, from the same MJCF as the emulator (no I/O beyond the file).

Each body gets a list of meshes (vertices, faces, rgb) in its own frame, built
from its visual geoms: spheres, boxes, capsules (Viser has no capsule
primitive, so trimesh builds them), cylinders.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
import trimesh

from simrobot import constants as C


@dataclass
class BodyMesh:
    name: str
    parts: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]] = field(default_factory=list)
    """(vertices (n, 3) in the body frame, faces (m, 3), rgb 0-255)."""


def _mesh(gtype: int, size: np.ndarray) -> trimesh.Trimesh | None:
    if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=float(size[0]))
    if gtype == mujoco.mjtGeom.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * np.asarray(size[:3], dtype=float))
    if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * float(size[1]), radius=float(size[0]), count=[12, 12])
    if gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=float(size[0]), height=2 * float(size[1]), sections=16)
    return None


def robot_meshes(scene_xml: str | None = None, group: int = 2) -> dict[str, BodyMesh]:
    """Body name -> its visual meshes (geoms of ``group``), in the body frame."""
    m = mujoco.MjModel.from_xml_path(scene_xml or str(C.SCENE_XML))
    out: dict[str, BodyMesh] = {}
    for g in range(m.ngeom):
        if m.geom_group[g] != group:
            continue
        b = int(m.geom_bodyid[g])
        if b == 0:
            continue
        mesh = _mesh(int(m.geom_type[g]), m.geom_size[g])
        if mesh is None:
            continue
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.geom_quat[g])
        v = mesh.vertices @ R.reshape(3, 3).T + m.geom_pos[g]
        rgb = tuple(int(255 * c) for c in m.geom_rgba[g][:3])
        name = m.body(b).name
        out.setdefault(name, BodyMesh(name)).parts.append((v.astype(np.float32), mesh.faces.astype(np.int32), rgb))
    return out


def terrain_mesh(
    spec: str,
    slope_start_m: float = 0.6,
    extent: tuple[float, float, float, float] = (-1.0, 6.0, -3.0, 3.0),
    cell: float = 0.1,
) -> tuple[np.ndarray, np.ndarray] | None:
    """A mesh of the terrain (None for flat ground: the grid shows it)."""
    from liptrack.terrain_spec import parse_terrain
    from simrobot.terrain import height_at

    t = parse_terrain(spec)
    if t.kind == "flat":
        return None
    xs = np.arange(extent[0], extent[1] + 1e-9, cell)
    ys = np.arange(extent[2], extent[3] + 1e-9, cell)
    if t.kind == "rough":
        from simrobot.terrain import grid, height_map

        gx, gy = grid()
        h = height_map(t, slope_start_m)
        ix = np.clip(np.searchsorted(gx, xs), 0, len(gx) - 1)
        iy = np.clip(np.searchsorted(gy, ys), 0, len(gy) - 1)
        Z = h[np.ix_(iy, ix)]
    else:
        Z = np.array([[height_at(t, x, y, slope_start_m) for x in xs] for y in ys])
    X, Y = np.meshgrid(xs, ys)
    verts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1).astype(np.float32)
    nx = len(xs)
    faces = []
    for j in range(len(ys) - 1):
        for i in range(nx - 1):
            a = j * nx + i
            faces.append((a, a + 1, a + nx + 1))
            faces.append((a, a + nx + 1, a + nx))
    return verts, np.array(faces, dtype=np.int32)
