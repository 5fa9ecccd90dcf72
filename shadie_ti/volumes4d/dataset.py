"""The one `Dataset` type every reader returns, and the declaration options."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


class DataError(Exception):
    """A dataset that cannot be used: one line naming the file and the problem."""


@dataclass(frozen=True)
class Dataset:
    """Values on a regular grid, with where the grid lies in patient space.

    `values` is float32 (or float16 with `dtype='float16'`):
    - volumes: (X, Y, Z), 4D: (F, X, Y, Z), index axes i, j, k = scene x, y, z;
    - tables: (N,) or (N, 4) for 1D, (U, V) or (U, V, 4) for 2D (u along an
      image's columns, v along its rows from the top).
    `affine` maps voxel indices (i, j, k, 1) to patient millimetres; None for data
    without geometry (`.npy`, images), which then has unit spacing.
    """

    values: np.ndarray
    dims: int  # spatial dimensions: 1, 2 or 3
    frames: int = 0  # number of frames of 4D data; 0 otherwise
    spacing: tuple[float, ...] = (1.0, 1.0, 1.0)
    affine: np.ndarray | None = None
    frame_times: tuple[float, ...] | None = None
    units: str = ""
    source: str = ""
    rgba: bool = False
    metadata: dict = field(default_factory=dict)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        """The spatial shape (without frames or colour channels)."""
        shape = self.values.shape
        if self.frames:
            shape = shape[1:]
        if self.rgba:
            shape = shape[:-1]
        return tuple(shape)

    @property
    def value_range(self) -> tuple[float, float]:
        finite = self.values[np.isfinite(self.values)]
        if finite.size == 0:
            return (0.0, 0.0)
        return (float(finite.min()), float(finite.max()))

    def voxel_to_patient(self) -> np.ndarray:
        """The 4x4 affine; data without geometry gets its spacing on the diagonal."""
        if self.affine is not None:
            return np.asarray(self.affine, dtype=np.float64)
        matrix = np.eye(4)
        for axis, step in enumerate(self.spacing[:3]):
            matrix[axis, axis] = step
        return matrix


@dataclass(frozen=True)
class Options:
    """The dataset options of SPEC 2, as declared (all optional)."""

    scale: float = 1.0
    offset: float = 0.0
    units: str = "raw"
    outside: float | None = None
    dtype: str = "float32"
    prefilter: bool = False
    periodic: bool = True
    series: str | None = None

    @classmethod
    def from_declaration(cls, options: dict) -> Options:
        return cls(**options)


def apply_value_options(dataset: Dataset, options: Options, stored_dtype: np.dtype
                        ) -> Dataset:
    """value = stored * scale + offset, after `units='normalized'` (int16 -> [-1, 1],
    uint8 -> [0, 1], as CUDA textures did), in the requested dtype."""
    values = dataset.values.astype(np.float32, copy=False)
    if options.units == "normalized":
        if stored_dtype == np.int16:
            values = values / 32767.0
        elif stored_dtype == np.uint8:
            values = values / 255.0
        elif stored_dtype == np.uint16:
            values = values / 65535.0
    if options.scale != 1.0 or options.offset != 0.0:
        values = values * np.float32(options.scale) + np.float32(options.offset)
    dtype = np.float16 if options.dtype == "float16" else np.float32
    return replace(dataset, values=np.ascontiguousarray(values, dtype=dtype))
