"""Helpers for the back-end tests: write a shader and its .npy data, load it once.

Taichi is initialised once per test process (on the CPU); every shader here is
small (32-48^3 volumes, small images) so the suite stays fast.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

import shadie_ti


def scene_box(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """docs/rendering.md, computed independently: unit spacing, longest side 1, centred."""
    n = np.array(shape, dtype=np.float64)
    size = n / n.max()
    return 0.5 - size / 2, 0.5 + size / 2


def voxel_to_scene(u: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Continuous voxel coordinates (centres at integers) -> scene points."""
    lo, hi = scene_box(shape)
    n = np.array(shape, dtype=np.float64)
    return lo + (np.asarray(u, dtype=np.float64) + 0.5) / n * (hi - lo)


def load_shader(folder: Path, source: str, arrays: dict[str, np.ndarray] | None = None,
                name: str = "shader.py", **images: np.ndarray):
    """Write `source` and its arrays (`name.npy`) and tables (`name.png`) into `folder`."""
    from PIL import Image

    for key, array in (arrays or {}).items():
        np.save(folder / f"{key}.npy", array)
    for key, rgba in images.items():
        pixels = (np.clip(rgba, 0, 1) * 255 + 0.5).astype(np.uint8)
        Image.fromarray(pixels[None] if pixels.ndim == 2 else pixels, mode="RGBA").save(
            folder / f"{key}.png")
    path = folder / name
    path.write_text(textwrap.dedent(source), encoding="utf-8")
    return shadie_ti.load(path, arch="cpu")


def probe(shader, **params) -> np.ndarray:
    """Render one pixel looking at the box centre: what the shader returns there."""
    frame = shader.render(1, 1, view="z", params=params)
    return frame.rgba[0, 0]


def shipped_datasets(shader, folder: Path) -> dict[str, Path]:
    """Where a shipped shader's datasets (`../data/NAME`, shaders/README.md) lie in a
    sample-data `folder` (`benchmarks.sample.shipped_datasets`, as paths)."""
    from benchmarks.sample import shipped_datasets as in_folder

    return {name: Path(where) for name, where in in_folder(Path(shader), folder).items()}
