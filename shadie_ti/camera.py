"""The camera of every render (`Shader.render`'s keywords, the viewer's `ui.camera.Camera`,
a movie's `offline.camera_path.CameraPath`): the orbit model and its defaults, the
framing distance, and the camera values a kernel reads (docs/rendering.md).

Imports NumPy only (the kernel's slot table, `to_taichi.footer`, when the values are
made): the viewer's camera and camera paths import this without Taichi.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .volumes4d.placement import Scene

VIEWS = ("x", "y", "z", "-x", "-y", "-z")
#: the camera distance of a render that gives none: the box framed (`framing_distance`)
DEFAULT_DISTANCE = None
DEFAULT_FOV = 40.0
#: the share of the image's width or height (whichever binds) the box fills when framed
FRAME_FILL = 0.9


def framing_distance(box_lo, box_hi, width: int, height: int, fov: float = DEFAULT_FOV,
                     fill: float = FRAME_FILL) -> float:
    """The distance from the box centre at which the camera at yaw 0, pitch 0 sees the
    box fill `fill` of the image: its near face spans that share of the width or of the
    height, whichever is reached first (docs/rendering.md)."""
    if not (0 < fov < 180):
        raise ValueError(f"the camera needs 0 < fov < 180, not fov={fov}")
    half = (np.asarray(box_hi, np.float64) - np.asarray(box_lo, np.float64)) / 2
    tan = math.tan(math.radians(fov) / 2)
    aspect = width / height
    # yaw 0 looks along +y: the near face is at depth d - half_y, spanning x across, z up
    return float(half[1] + max(half[0] / (fill * tan * aspect), half[2] / (fill * tan)))


def camera_values(width: int, height: int, *, yaw: float, pitch: float, distance: float | None,
                  fov: float, pan: Sequence[float], view: str | None, scene: Scene,
                  background: Sequence[float]) -> np.ndarray:
    """The camera field (see `to_taichi.footer.CAMERA_SLOTS`) for one frame.

    Orbit: around the box centre; yaw 0, pitch 0 looks along +y with +z up (a CT
    seen from the front); yaw turns about +z (90 looks along +x), pitch raises
    the camera (positive looks down). Axis views: rays along the axis, the image
    mapped exactly onto the box face, pixel (r, c) at face point
    ((c + 0.5) / W, (r + 0.5) / H) of the other two axes in cyclic order.
    """
    from .to_taichi.footer import CAMERA_SIZE, CAMERA_SLOTS

    values = np.zeros(CAMERA_SIZE, np.float64)
    lo, hi = scene.box_lo, scene.box_hi

    def put(name: str, vector) -> None:
        start = CAMERA_SLOTS[name]
        values[start:start + len(vector)] = vector

    put("box_lo", lo)
    put("box_hi", hi)
    if len(background) != 3:
        raise ValueError(f"background is an RGB triple, not {background!r}")
    put("background", background)
    if view is not None:
        if view not in VIEWS:
            raise ValueError(f"view must be one of {', '.join(VIEWS)}, not {view!r}")
        axis = "xyz".index(view[-1])
        sign = -1.0 if view.startswith("-") else 1.0
        u_axis, v_axis = (axis + 1) % 3, (axis + 2) % 3
        origin = lo.copy()
        origin[axis] = lo[axis] - 1.0 if sign > 0 else hi[axis] + 1.0
        direction = np.zeros(3)
        direction[axis] = sign
        du, dv = np.zeros(3), np.zeros(3)
        du[u_axis] = hi[u_axis] - lo[u_axis]
        dv[v_axis] = hi[v_axis] - lo[v_axis]
        values[CAMERA_SLOTS["mode"]] = 1.0
        put("origin", origin)
        put("direction", direction)
        put("right", du)
        put("up", dv)
        return values.astype(np.float32)
    if distance is None or not (distance > 0 and 0 < fov < 180):  # an axis view needs none
        raise ValueError(f"the camera needs distance > 0 and 0 < fov < 180, "
                         f"not distance={distance}, fov={fov}")
    y, p = math.radians(yaw), math.radians(pitch)
    forward = np.array([math.sin(y) * math.cos(p), math.cos(y) * math.cos(p), -math.sin(p)])
    right = np.array([math.cos(y), -math.sin(y), 0.0])
    up = np.cross(right, forward)
    centre = (lo + hi) / 2 + pan[0] * right + pan[1] * up
    tan = math.tan(math.radians(fov) / 2)
    put("origin", centre - distance * forward)
    put("direction", forward)
    put("right", right * tan * width / height)
    put("up", up * tan)
    return values.astype(np.float32)
