"""The viewer's orbit camera and what mouse drags do to it (no Taichi, no window).

Positions are window fractions in [0, 1] with y up, as GGUI reports the cursor.
- Left-drag orbits about the box centre: across the whole window width turns the
  yaw by `ORBIT_DEGREES`, across its height the pitch by as much; dragging right
  turns the volume to the right (the camera goes left), dragging up shows its
  underside (the camera goes down). Pitch stays within +-`PITCH_LIMIT`.
- Right-drag zooms: up by the whole height brings the camera e^`ZOOM_RATE` times
  closer.
- Middle- or shift-left-drag pans: the point under the cursor stays under it (the
  pan moves by the drag times the width and height the view spans at the centre).
- `reset` restores the camera the viewer started with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..camera import DEFAULT_FOV

ORBIT_DEGREES = 180.0
PITCH_LIMIT = 89.0
ZOOM_RATE = 2.0
MIN_DISTANCE = 0.05


@dataclass(frozen=True)
class Camera:
    yaw: float = 0.0
    pitch: float = 0.0
    distance: float = 2.0  # the viewer starts at the shader's framing distance
    fov: float = DEFAULT_FOV
    pan: tuple[float, float] = (0.0, 0.0)

    def orbit(self, dx: float, dy: float) -> Camera:
        pitch = self.pitch - dy * ORBIT_DEGREES
        return replace(self, yaw=(self.yaw - dx * ORBIT_DEGREES) % 360.0,
                       pitch=max(-PITCH_LIMIT, min(PITCH_LIMIT, pitch)))

    def zoom(self, dy: float) -> Camera:
        return replace(self, distance=max(MIN_DISTANCE, self.distance * math.exp(-ZOOM_RATE * dy)))

    def panned(self, dx: float, dy: float, aspect: float) -> Camera:
        """Pan by a drag of (dx, dy) window fractions in a window of width/height `aspect`."""
        height = 2.0 * self.distance * math.tan(math.radians(self.fov) / 2.0)
        return replace(self, pan=(self.pan[0] - dx * height * aspect, self.pan[1] - dy * height))

    def render_kwargs(self) -> dict:
        return {"yaw": self.yaw, "pitch": self.pitch, "distance": self.distance, "fov": self.fov,
                "pan": self.pan}


class Drag:
    """One mouse drag: what it does ('orbit', 'zoom', 'pan') and where the cursor was."""

    def __init__(self, mode: str, at: tuple[float, float]):
        self.mode = mode
        self.last = at

    def move(self, camera: Camera, at: tuple[float, float], aspect: float) -> Camera:
        dx, dy = at[0] - self.last[0], at[1] - self.last[1]
        self.last = at
        if dx == 0 and dy == 0:
            return camera
        if self.mode == "orbit":
            return camera.orbit(dx, dy)
        if self.mode == "zoom":
            return camera.zoom(dy)
        return camera.panned(dx, dy, aspect)
