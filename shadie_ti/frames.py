"""Frames: `Frame` (one rendered image) and writing it, PNG (8-bit, clamped to [0, 1]) or
EXR (float32 RGBA), by suffix.

A PNG is what the screen shows: the colour over the background, opaque (RGB). An
EXR keeps everything: unclamped colour and the alpha channel (0 where rays missed
the box, the shader's alpha for float4 results, else 1), for compositing.

Every write goes to a temporary file beside the target and is renamed over it, so
an interrupted render never leaves a truncated image under the final name.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import atomic

SUFFIXES = (".png", ".exr")


def save_image(rgba: np.ndarray, path: Path) -> Path:
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"{path}: cannot write {suffix or 'files without a suffix'}; "
                         "use .png or .exr")
    return atomic.write_with(path, lambda tmp: (_write_png if suffix == ".png"
                                                else _write_exr)(rgba, tmp), suffix)


def encode_image(rgba: np.ndarray, suffix: str) -> bytes:
    """The bytes of `save_image`'s file for `rgba` (frames travel from workers like this)."""
    with tempfile.TemporaryDirectory(prefix="shadie-frame-") as folder:
        path = save_image(rgba, Path(folder) / f"frame{suffix}")
        return path.read_bytes()


def write_bytes(path: Path, data: bytes) -> Path:
    """Write `data` to `path` atomically (`atomic.py`)."""
    return atomic.write_bytes(path, data)


#: how a pixel whose colour is NaN or infinite shows in PNG, GIF, MP4 and on screen
#: (EXR and `Frame.rgba` keep the values as they are)
NOT_FINITE_RGB = (1.0, 0.0, 1.0)


def not_finite(rgba: np.ndarray) -> np.ndarray:
    """The pixels (H, W) whose colour (R, G or B) is NaN or infinite."""
    return ~np.isfinite(rgba[..., :3]).all(axis=-1)


def displayable(rgba: np.ndarray) -> np.ndarray:
    """The colour clamped to [0, 1], float32 (H, W, 3), pixels that are not finite in
    magenta (`NOT_FINITE_RGB`) so they are seen, not silently black."""
    rgb = np.clip(np.nan_to_num(rgba[..., :3], nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    rgb = rgb.astype(np.float32, copy=False)
    bad = not_finite(rgba)
    if bad.any():
        rgb = rgb.copy()
        rgb[bad] = NOT_FINITE_RGB
    return rgb


def to_8bit(rgba: np.ndarray) -> np.ndarray:
    """Clamp to [0, 1] and round to 8 bits; RGB(A) in, the same channels out. A pixel
    whose colour is not finite shows magenta (alpha, when given, as it is clamped)."""
    clean = np.clip(np.nan_to_num(rgba, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    out = (clean * 255.0 + 0.5).astype(np.uint8)
    bad = not_finite(rgba)
    if bad.any():
        out[bad, :3] = np.array(NOT_FINITE_RGB) * 255
    return out


def _write_png(rgba: np.ndarray, path: str) -> None:
    from PIL import Image

    Image.fromarray(to_8bit(rgba[..., :3]), mode="RGB").save(path, format="PNG")


def _write_exr(rgba: np.ndarray, path: str) -> None:
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGBA": np.ascontiguousarray(rgba, dtype=np.float32)}) as f:
        f.write(path)


def read_exr(path: str | Path) -> np.ndarray:
    """The RGBA pixels of an EXR written by `save_image` (for tests and tools)."""
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        return np.array(f.channels()["RGBA"].pixels, dtype=np.float32)


@dataclass
class Frame:
    """One rendered image: `rgba` is float32 (H, W, 4), row 0 at the top, unclamped."""

    rgba: np.ndarray
    metadata: dict = field(default_factory=dict)

    def save(self, path: str | Path) -> Path:
        """PNG (8-bit, clamped) or EXR (float32 RGBA), by suffix; written atomically."""
        return save_image(self.rgba, Path(path))

    def _repr_png_(self) -> bytes:
        """The frame as Jupyter shows it: the bytes of `save` to a `.png` (8-bit RGB)."""
        return encode_image(self.rgba, ".png")
