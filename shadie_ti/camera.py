"""The camera of every render: one model, `Camera` (an orbit about the box centre, or an
axis view), used by `Shader.render(camera=...)` (or its keywords, the same fields), the
viewer (whose mouse drags are `Camera.orbit`, `zoom` and `panned`) and a movie's
`offline.camera_path.CameraPath` (a `Camera` per frame); its defaults, the framing
distance, and the camera values a kernel reads (docs/rendering.md).

Imports NumPy only (the kernel's slot table, `to_taichi.footer`, when the values are
made): the viewer's camera and camera paths import this without Taichi.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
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
#: a drag across the whole window turns the orbit this many degrees (`Camera.orbit`)
ORBIT_DEGREES = 180.0
#: the pitch stays within +- this
PITCH_LIMIT = 89.0
#: a zoom by the whole window height brings the camera e^ZOOM_RATE times closer
ZOOM_RATE = 2.0
MIN_DISTANCE = 0.05


@dataclass(frozen=True)
class Camera:
    """Where a render looks from: yaw and pitch in degrees about the box centre (yaw 0,
    pitch 0 looks along +y with +z up), `distance` from the centre (None: the box framed,
    `framing_distance`), the vertical field of view, a `pan` of the centre across the
    view (scene units, right and up), or an axis `view` ('x', '-z', ...) in place of
    the orbit. `render_kwargs()` are `Shader.render`'s keywords of the same names."""

    yaw: float = 0.0
    pitch: float = 0.0
    distance: float | None = DEFAULT_DISTANCE
    fov: float = DEFAULT_FOV
    pan: tuple[float, float] = (0.0, 0.0)
    view: str | None = None

    def render_kwargs(self) -> dict:
        return {"yaw": self.yaw, "pitch": self.pitch, "distance": self.distance,
                "fov": self.fov, "pan": self.pan, "view": self.view}

    def orbit(self, dx: float, dy: float) -> Camera:
        """Turned by a drag of (dx, dy) window fractions: right turns the volume right
        (the camera goes left), up shows its underside; the pitch within the limit."""
        pitch = self.pitch - dy * ORBIT_DEGREES
        return replace(self, yaw=(self.yaw - dx * ORBIT_DEGREES) % 360.0,
                       pitch=max(-PITCH_LIMIT, min(PITCH_LIMIT, pitch)))

    def zoom(self, dy: float) -> Camera:
        """Closer by e^(ZOOM_RATE * dy) (a framed camera needs its distance first)."""
        assert self.distance is not None, "zoom a camera with a distance"
        return replace(self, distance=max(MIN_DISTANCE,
                                          self.distance * math.exp(-ZOOM_RATE * dy)))

    def panned(self, dx: float, dy: float, aspect: float) -> Camera:
        """Panned by a drag of (dx, dy) window fractions in a window of width/height
        `aspect`: the point under the cursor stays under it."""
        assert self.distance is not None, "pan a camera with a distance"
        height = 2.0 * self.distance * math.tan(math.radians(self.fov) / 2.0)
        return replace(self, pan=(self.pan[0] - dx * height * aspect,
                                  self.pan[1] - dy * height))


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
