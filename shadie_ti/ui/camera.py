"""What mouse drags do to the viewer's camera (no Taichi, no window); the camera itself is
the one model of every render, `shadie_ti.camera.Camera`.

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

from ..camera import MIN_DISTANCE, ORBIT_DEGREES, PITCH_LIMIT, ZOOM_RATE, Camera

__all__ = ["MIN_DISTANCE", "ORBIT_DEGREES", "PITCH_LIMIT", "ZOOM_RATE", "Camera", "Drag"]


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
