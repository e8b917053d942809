"""Build the MuJoCo model of a scene with a given terrain (MuJoCo, no I/O beyond files)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import mujoco
import numpy as np

from liptrack.terrain_spec import Terrain
from simrobot import constants as C
from simrobot.terrain import OUTSIDE_TILES_Z, Box, boxes

_TERRAIN_SCENE = """
<mujoco model="hrp4c_like terrain scene">
  <include file="{robot}"/>
  <statistic center="0 0 0.8" extent="1.6"/>
  <default>
    <default class="terrain">
      <geom type="box" contype="1" conaffinity="2" friction="1.0 0.02 0.001" rgba="0.45 0.45 0.42 1"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
{geoms}
  </worldbody>
</mujoco>
"""


def _box_xml(b: Box) -> str:
    q = np.zeros(4)
    mujoco.mju_euler2Quat(q, np.array([b.roll, b.pitch, 0.0]), "XYZ")
    return (
        f'    <geom name="{b.name}" class="terrain" pos="{b.pos[0]:.6f} {b.pos[1]:.6f} {b.pos[2]:.6f}" '
        f'size="{b.half[0]:.6f} {b.half[1]:.6f} {b.half[2]:.6f}" '
        f'quat="{q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}"/>'
    )


def load_model(terrain: Terrain, scene: str | Path | None = None, slope_start_m: float = 0.6) -> mujoco.MjModel:
    """The scene model with ``terrain`` (flat: the plane of scene.xml).

    Other terrains are static boxes (:func:`simrobot.terrain.boxes`); a rough
    terrain also has the floor plane below its tiles, named ``floor``."""
    if terrain.kind == "flat":
        return mujoco.MjModel.from_xml_path(str(scene or C.SCENE_XML))
    geoms = [_box_xml(b) for b in boxes(terrain, slope_start_m)]
    if terrain.kind == "rough":
        plane = f'type="plane" size="0 0 0.05" pos="0 0 {OUTSIDE_TILES_Z}"'
        geoms.insert(0, f'    <geom name="{C.FLOOR_GEOM}" class="terrain" {plane}/>')
    xml = _TERRAIN_SCENE.format(robot=C.ROBOT_XML.name, geoms="\n".join(geoms))
    assets = {C.ROBOT_XML.name: C.ROBOT_XML.read_bytes()}
    return mujoco.MjModel.from_xml_string(xml, assets)


def model_hash() -> str:
    """SHA-256 of the robot MJCF (for session metadata)."""
    return hashlib.sha256(C.ROBOT_XML.read_bytes()).hexdigest()
