"""The bake frame: the space a bake's grid and surface samples share.

The G-buffer's space is the camera's, but a bake needs no camera. The frame is the
world translated so the baked objects' bounding-box centre is at the origin (no
rotation): every matrix is composed in float64 before the float32 rounding, so a texel
keeps the precision of an object at the origin however far from it the object sits (a
1e5-unit offset bakes as at the origin; Cycles, in float32 world space, loses it).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..scene import SceneArrays


def translation(offset) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = offset
    return m


def frame_of(world_boxes: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """World -> bake frame: a translation to the centre of the boxes' union."""
    lo = np.min([b[0] for b in world_boxes], axis=0)
    hi = np.max([b[1] for b in world_boxes], axis=0)
    return translation(-(lo + hi) / 2.0)


def in_frame(scene: SceneArrays, world_to_frame: np.ndarray) -> SceneArrays:
    """``scene`` (whose instance matrices are object -> world) re-expressed in the frame."""
    return replace(scene, instance_to_camera=world_to_frame @ scene.instance_to_camera, notes=dict(scene.notes))
