"""The Taichi side of a shader's inputs: datasets as fields, and the uniforms.

A `GpuDataset` holds a dataset's values as a field, and the facts the query
library reads at compile time (`grid_shape`, `frames`, `periodic`, `outside`,
the scene-to-voxel matrix `to_voxel`): a kernel is built for its data, and new
data means new fields, which means a new kernel anyway. `Context` is what a
generated module's `build(ctx)` receives: datasets by name, the f32 and i32
uniform fields (time and parameters) and the camera field. Changing a
parameter, the camera or the time writes these fields; it never recompiles.
"""

from __future__ import annotations

import numpy as np
import taichi as ti

from ..volumes4d.dataset import Dataset, Options
from .footer import CAMERA_SIZE


class GpuDataset:
    def __init__(self, name: str, dataset: Dataset, options: Options,
                 to_voxel: np.ndarray | None):
        self.name = name
        self.frames = dataset.frames
        self.periodic = bool(options.periodic)
        self.grid_shape = tuple(int(n) for n in dataset.grid_shape)
        values = dataset.values
        if options.prefilter and dataset.dims == 3:
            values = bspline_coefficients(values, frames=dataset.frames)
        low = dataset.value_range[0]
        self.outside = float(options.outside if options.outside is not None else low)
        if dataset.rgba:
            self.values = ti.Vector.field(4, ti.f32, shape=self.grid_shape)
        else:
            dtype = ti.f16 if values.dtype == np.float16 else ti.f32
            self.values = ti.field(dtype, shape=values.shape)
        self.values.from_numpy(np.ascontiguousarray(values))
        #: scene -> voxel coordinates, 3x4, as Python floats: a compile-time constant
        self.to_voxel = None if to_voxel is None else tuple(
            tuple(float(np.float32(v)) for v in row) for row in np.asarray(to_voxel))


def bspline_coefficients(values: np.ndarray, frames: int) -> np.ndarray:
    """Cubic B-spline coefficients, so cubic queries interpolate (`prefilter=True`).

    Computed once at load with SciPy, as `map_coordinates(order=3, mode='nearest')`
    does: the grid is extended by repeating its edge (12 voxels, beyond which the
    filter's influence is below float32 precision), filtered, and cropped back; 4D
    data frame by frame, never across time.
    """
    from scipy.ndimage import spline_filter

    pad = 12

    def one(volume: np.ndarray) -> np.ndarray:
        padded = np.pad(volume.astype(np.float64), pad, mode="edge")
        filtered = spline_filter(padded, order=3, mode="nearest")
        return filtered[(slice(pad, -pad),) * volume.ndim]

    out = np.stack([one(f) for f in values]) if frames else one(values)
    return out.astype(values.dtype)


class Context:
    def __init__(self, datasets: dict[str, GpuDataset], float_slots: int, int_slots: int):
        self.datasets = datasets
        self.uniforms = ti.field(ti.f32, shape=max(float_slots, 1))
        self.int_uniforms = ti.field(ti.i32, shape=max(int_slots, 1))
        self.camera = ti.field(ti.f32, shape=CAMERA_SIZE)
