"""Where the camera is at each moment of a movie (no Taichi): a `camera.Camera` per frame.

- An orbit: yaw goes from `yaw` through `orbit` degrees over the movie (frame i of n at
  yaw + orbit * i / n, so a 360-degree orbit loops without a repeated frame), at a
  constant pitch, distance and field of view.
- Keyframes (`--path FILE`): a JSON list of {"time": T, "yaw": ..., "pitch": ...,
  "distance": ..., "fov": ..., "pan": [x, y]} (any of the camera keys; missing ones
  keep the previous keyframe's value, the first's default to the orbit camera's), times
  in the shader's T, seconds, increasing. Between keyframes each number follows a cubic
  Hermite curve whose slopes are the central differences of its neighbours (a
  Catmull-Rom spline for uneven times): smooth, through every keyframe, flat at the ends.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..camera import DEFAULT_DISTANCE, DEFAULT_FOV, Camera
from ..errors import DataError

KEYS = ("yaw", "pitch", "distance", "fov", "pan_x", "pan_y")
#: (T, the camera's values in KEYS order); the distance is None in every keyframe or in none
#: (None: each frame framed, as `Shader.render` does)
Keyframe = tuple[float, tuple[float | None, ...]]


class PathError(DataError, ValueError):
    """A camera path file that cannot be used: one line naming the file and the problem."""


@dataclass(frozen=True)
class CameraPath:
    yaw: float = 0.0
    pitch: float = 0.0
    distance: float | None = DEFAULT_DISTANCE  # None: the box framed
    fov: float = DEFAULT_FOV
    orbit: float = 0.0
    keyframes: tuple[Keyframe, ...] = ()

    def at(self, i: int, count: int, time: float) -> Camera:
        """The camera of frame i of `count`, shown at shader time `time`."""
        values: tuple[float | None, ...]
        if self.keyframes:
            values = _interpolate(self.keyframes, time)
        else:
            values = (self.yaw + self.orbit * i / max(count, 1), self.pitch, self.distance,
                      self.fov, 0.0, 0.0)
        yaw, pitch, distance, fov, pan_x, pan_y = values
        assert yaw is not None and pitch is not None and fov is not None
        assert pan_x is not None and pan_y is not None
        return Camera(yaw, pitch, distance, fov, (pan_x, pan_y))

    def describe(self) -> dict:
        """What identifies the path, for a movie's settings."""
        return {"yaw": self.yaw, "pitch": self.pitch, "distance": self.distance,
                "fov": self.fov, "orbit": self.orbit,
                "keyframes": [[t, list(v)] for t, v in self.keyframes]}


def read_path(path: str | Path, start: CameraPath) -> CameraPath:
    path = Path(path)
    try:
        entries = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise PathError(f"{path}: error: cannot read the camera path: {err.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise PathError(f"{path}: error: not JSON: {err}") from None
    if not isinstance(entries, list) or not entries:
        raise PathError(f"{path}: error: a camera path is a non-empty JSON list of keyframes")
    current: list[float | None] = [start.yaw, start.pitch, start.distance, start.fov, 0.0, 0.0]
    keyframes: list[Keyframe] = []
    for n, entry in enumerate(entries, 1):
        if not isinstance(entry, dict) or "time" not in entry:
            raise PathError(f"{path}: error: keyframe {n} is not an object with a \"time\"")
        unknown = set(entry) - {"time", "yaw", "pitch", "distance", "fov", "pan"}
        if unknown:
            raise PathError(f"{path}: error: keyframe {n} has unknown keys "
                            f"{', '.join(sorted(unknown))} (known: time, yaw, pitch, "
                            "distance, fov, pan)")
        try:
            time = float(entry["time"])
            for i, key in enumerate(KEYS[:4]):
                if key in entry:
                    current[i] = float(entry[key])
            if "pan" in entry:
                current[4], current[5] = (float(v) for v in entry["pan"])
        except (TypeError, ValueError):
            raise PathError(f"{path}: error: keyframe {n} has a value that is not a number "
                            "(pan is a pair)") from None
        if keyframes and time <= keyframes[-1][0]:
            raise PathError(f"{path}: error: keyframe {n}'s time {time} does not follow "
                            f"{keyframes[-1][0]}; times must increase")
        if "distance" in entry and keyframes and keyframes[0][1][2] is None:
            raise PathError(f"{path}: error: keyframe {n} gives a distance and the first "
                            "does not; give the first one a distance too (or --distance)")
        distance, fov = current[2], current[3]
        if distance is not None and distance <= 0 or fov is None or not 0 < fov < 180:
            raise PathError(f"{path}: error: keyframe {n} needs distance > 0 and 0 < fov < 180")
        keyframes.append((time, tuple(current)))
    return CameraPath(start.yaw, start.pitch, start.distance, start.fov, 0.0, tuple(keyframes))


def _interpolate(keyframes: Sequence[Keyframe], time: float) -> tuple[float | None, ...]:
    times = [t for t, _ in keyframes]
    if time <= times[0]:
        return keyframes[0][1]
    if time >= times[-1]:
        return keyframes[-1][1]
    k = max(i for i, t in enumerate(times) if t <= time)
    t0, t1 = times[k], times[k + 1]
    p0, p1 = keyframes[k][1], keyframes[k + 1][1]
    h = t1 - t0
    s = (time - t0) / h
    h00, h10, h01, h11 = (2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2,
                          s**3 - s**2)
    return tuple(None if a is None or b is None else  # no distance: every frame framed
                 h00 * a + h10 * h * _slope(keyframes, k, j) + h01 * b
                 + h11 * h * _slope(keyframes, k + 1, j) for j, (a, b) in enumerate(zip(p0, p1)))


def _slope(keyframes: Sequence[Keyframe], k: int, j: int) -> float:
    """Central difference at keyframe k (0 at the ends: the camera eases in and out)."""
    if k == 0 or k == len(keyframes) - 1 or keyframes[k][1][j] is None:
        return 0.0
    (ta, a), (tb, b) = keyframes[k - 1], keyframes[k + 1]
    before, after = a[j], b[j]
    if before is None or after is None:
        return 0.0
    return (after - before) / (tb - ta)
