"""What a movie is: its settings (`MovieSpec`), the data files its shader reads, and one
of its frames rendered. `movie.py` makes movies of it and `cluster.py` renders its frames
on Dask workers; both import this, neither the other for it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..camera import Camera
from .camera_path import CameraPath

VIDEOS = (".mp4", ".gif")


@dataclass(frozen=True)
class MovieSpec:
    shader: Path
    output: Path
    start: float = 0.0
    duration: float = 4.0
    fps: float = 10.0
    width: int = 512
    height: int = 512
    camera: CameraPath = field(default_factory=CameraPath)
    params: dict = field(default_factory=dict)     # parameter overrides
    datasets: dict = field(default_factory=dict)   # dataset path overrides
    arch: str = "cpu"
    exr: bool = False
    skip: bool = True
    #: the datasets' device memory budget in bytes (frames on demand; the same pictures)
    max_memory: int | None = None

    @property
    def count(self) -> int:
        return max(1, int(round(self.duration * self.fps)))

    def time(self, i: int) -> float:
        return self.start + i / self.fps

    def camera_at(self, i: int) -> Camera:
        return self.camera.at(i, self.count, self.time(i))

    @property
    def kind(self) -> str:
        suffix = self.output.suffix.lower()
        return suffix[1:] if suffix in VIDEOS else "folder"

    @property
    def work(self) -> Path:
        return self.output if self.kind == "folder" else self.output.with_name(
            self.output.name + ".parts")

    @property
    def frame_suffix(self) -> str:
        return ".exr" if self.exr else ".png"

    def frame_path(self, i: int) -> Path:
        return self.work / f"frame_{i:06d}{self.frame_suffix}"


def data_paths(spec: MovieSpec) -> dict[str, Path]:
    """The data files the shader reads (its declarations and the overrides), resolved."""
    from ..pipeline import compile
    from ..volumes4d.registry import resolve_path

    out = {}
    if spec.shader.name.endswith(".ti.py"):
        return {name: Path(path) for name, path in spec.datasets.items()}
    from ..binding import is_preset

    for d in compile(spec.shader).module.datasets:
        if d.kind == "tf_param" and is_preset(spec.datasets.get(d.name, d.path)):
            continue  # a preset's points: in the settings' parameters, no file
        where = Path(spec.datasets[d.name]) if d.name in spec.datasets \
            else spec.shader.parent / d.path
        try:
            out[d.name] = resolve_path(where)
        except Exception:  # noqa: BLE001 - the loader says what is missing, with its name
            out[d.name] = where
    return out


def render_frame(shader, spec: MovieSpec, i: int, stop=None) -> np.ndarray:
    """Frame i, in bounded pieces (`Shader.render_in_pieces`): `stop()` true between two
    of them raises `pieces.Stopped`."""
    return shader.render_in_pieces(spec.width, spec.height, camera=spec.camera_at(i),
                                   time=spec.time(i), params=spec.params, stop=stop).rgba
