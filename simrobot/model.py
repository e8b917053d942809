"""Build the MuJoCo model of a scene with a given terrain (MuJoCo, no I/O beyond files)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import mujoco
import numpy as np

from . import constants as C
from .terrain import HFIELD_BASE, HFIELD_X, HFIELD_Y, Terrain, grid, height_map

_HFIELD_SCENE = """
<mujoco model="hrp4c_like terrain scene">
  <include file="{robot}"/>
  <statistic center="0 0 0.8" extent="1.6"/>
  <asset>
    <hfield name="terrain" nrow="{nrow}" ncol="{ncol}" size="{rx} {ry} {rz} {base}"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="{floor}" type="hfield" hfield="terrain" pos="{cx} {cy} {cz}"
      contype="1" conaffinity="2" friction="1.0 0.02 0.001" rgba="0.45 0.45 0.42 1"/>
  </worldbody>
</mujoco>
"""


def load_model(terrain: Terrain, scene: str | Path | None = None, slope_start_m: float = 0.6) -> mujoco.MjModel:
    """The scene model with ``terrain`` (flat: the plane of scene.xml)."""
    if terrain.kind == "flat":
        return mujoco.MjModel.from_xml_path(str(scene or C.SCENE_XML))
    h = height_map(terrain, slope_start_m)
    xs, ys = grid()
    lo, hi = float(h.min()), float(h.max())
    rz = max(hi - lo, 1e-4)
    xml = _HFIELD_SCENE.format(
        robot=C.ROBOT_XML.name,
        nrow=len(ys),
        ncol=len(xs),
        rx=(HFIELD_X[1] - HFIELD_X[0]) / 2,
        ry=(HFIELD_Y[1] - HFIELD_Y[0]) / 2,
        rz=rz,
        base=HFIELD_BASE,
        floor=C.FLOOR_GEOM,
        cx=(HFIELD_X[1] + HFIELD_X[0]) / 2,
        cy=(HFIELD_Y[1] + HFIELD_Y[0]) / 2,
        cz=lo,
    )
    assets = {C.ROBOT_XML.name: C.ROBOT_XML.read_bytes()}
    model = mujoco.MjModel.from_xml_string(xml, assets)
    adr = model.hfield_adr[model.hfield("terrain").id]
    model.hfield_data[adr : adr + h.size] = ((h - lo) / rz).astype(np.float32).ravel()
    return model


def model_hash() -> str:
    """SHA-256 of the robot MJCF (for session metadata)."""
    return hashlib.sha256(C.ROBOT_XML.read_bytes()).hexdigest()
