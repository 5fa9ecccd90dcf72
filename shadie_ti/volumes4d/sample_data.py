"""`shadie sample-data DIR`: the demo datasets of SPEC 7, from `phantoms`, with fixed seeds.

What is written (names are what the shipped shaders declare, without suffix):

    head_ct        head-and-neck CT, HU
    thorax_4dct    10-phase 4D thorax CT, HU (frames, X, Y, Z)
    thorax_ct      its phase 0 (exhale), HU
    thorax_dose    the planned dose, Gy
    thorax_dose4d  the dose of each phase, Gy
    thorax_itv     ITV mask (1 inside)
    tf/bone.png, tf/jet.png, tf/hot.png, tf/gray.png   1x256 RGBA tables

Volumes are written as `.npy` for now; files are written atomically, and a file
that is already there with the same content is left alone.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import phantoms


@dataclass(frozen=True)
class Sizes:
    head: tuple[int, int, int]
    thorax: tuple[int, int, int]


DEFAULT = Sizes(head=(256, 256, 256), thorax=(256, 192, 128))
SMALL = Sizes(head=(32, 32, 32), thorax=(32, 24, 16))
HEAD_EXTENT_MM = (240.0, 240.0, 240.0)
THORAX_EXTENT_MM = (400.0, 300.0, 260.0)


def _save_npy(path: Path, array: np.ndarray) -> None:
    handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".npy")
    os.close(handle)
    try:
        np.save(tmp, np.ascontiguousarray(array, dtype=np.float32))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _save_png(path: Path, rgba: np.ndarray) -> None:
    from PIL import Image

    handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    os.close(handle)
    try:
        pixels = (np.clip(rgba, 0, 1) * 255 + 0.5).astype(np.uint8)[None, :, :]
        Image.fromarray(pixels, mode="RGBA").save(tmp, format="PNG")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_sample_data(folder: str | Path, small: bool = False, progress=print) -> list[Path]:
    """Write every demo dataset into `folder`; the paths written."""
    folder = Path(folder)
    (folder / "tf").mkdir(parents=True, exist_ok=True)
    sizes = SMALL if small else DEFAULT
    written: list[Path] = []

    def save(name: str, array: np.ndarray) -> None:
        path = folder / f"{name}.npy"
        _save_npy(path, array)
        written.append(path)
        progress(f"  {path}  {array.shape} {array.dtype}")

    head = phantoms.centred_grid(sizes.head, HEAD_EXTENT_MM)
    save("head_ct", phantoms.head_ct(head))
    thorax = phantoms.centred_grid(sizes.thorax, THORAX_EXTENT_MM)
    frames = np.stack([phantoms.thorax_ct(thorax, p) for p in range(phantoms.PHASES)])
    save("thorax_4dct", frames)
    save("thorax_ct", frames[0])
    save("thorax_dose", phantoms.dose(thorax))
    save("thorax_dose4d", np.stack([phantoms.dose(thorax, p) for p in range(phantoms.PHASES)]))
    save("thorax_itv", phantoms.itv_mask(thorax))
    for name in phantoms.COLORMAPS:
        path = folder / "tf" / f"{name}.png"
        _save_png(path, phantoms.colormap(name))
        written.append(path)
        progress(f"  {path}  1x256 RGBA")
    return written
