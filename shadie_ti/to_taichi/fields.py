"""The Taichi side of a shader's inputs: datasets as fields, and the uniforms.

A `GpuDataset` holds a dataset's values as a field, and the facts the query
library reads at compile time (`grid_shape`, `frames`, `periodic`, `outside`,
the scene-to-voxel matrix, the layout of the stored values): a kernel is built
for its data, and new data means new fields, which means a new kernel anyway.
`Context` is what a generated module's `build(ctx)` receives: datasets by name,
the f32 and i32 uniform fields (time and parameters) and the camera field.
Changing a parameter, the camera or the time writes these fields; it never
recompiles.

All fields of one shader live in one SNode tree (`Fields`), freed together when
the shader is closed: Taichi allows 512 trees per process (and crashes past
them), and a field made after the first kernel launch is a tree of its own, so a
process that loads many shaders (the tests, the viewer's live reload) must free
them.

Volumes (3D and 4D) are stored flat, padded by `lib.PAD` edge copies on every
side (docs/compiled.md, "Lean sampling"), and may carry `BrickTable`s: the
minimum and maximum over each 8^3 brick, widened by a query's footprint, which
empty-space skipping reads. Both are built here, at load, with NumPy.
"""

from __future__ import annotations

import numpy as np
import taichi as ti

from ..volumes4d.dataset import Dataset, Options
from . import lib
from .footer import CAMERA_SIZE

#: voxels a query reads below and above its base voxel (floor of the coordinate), per
#: method: the footprint a brick's range must cover (nearest rounds up at most one)
FOOTPRINTS = {"nearest": (0, 1), "linear": (0, 1), "cubic": (-1, 2)}
#: Taichi indexes fields with 32-bit integers
MAX_ELEMENTS = 2**31 - 1


class Fields:
    """The fields of one shader in one SNode tree: declared first, filled once the tree is
    finalized (`finalize`), freed together (`destroy`)."""

    def __init__(self):
        self._builder = ti.FieldsBuilder()
        self._fills: list = []
        self._tree = None

    def scalar(self, dtype, shape: tuple[int, ...] | int):
        field = ti.field(dtype)
        self._place(field, shape)
        return field

    def vector(self, n: int, dtype, shape: tuple[int, ...] | int):
        field = ti.Vector.field(n, dtype)
        self._place(field, shape)
        return field

    def _place(self, field, shape: tuple[int, ...] | int) -> None:
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self._builder.dense(ti.axes(*range(len(shape))), shape).place(field)

    def fill(self, field, values: np.ndarray) -> None:
        """Copy `values` into `field` once the tree exists."""
        self._fills.append(lambda: field.from_numpy(np.ascontiguousarray(values)))

    def fill_with(self, run) -> None:
        """Call `run()` once the tree exists (to fill a field piece by piece)."""
        self._fills.append(run)

    def finalize(self) -> None:
        self._tree = self._builder.finalize()
        fills, self._fills = self._fills, []
        for run in fills:
            run()

    def destroy(self) -> None:
        if self._tree is not None:
            tree, self._tree = self._tree, None
            tree.destroy()


class BrickTable:
    """Per brick of `lib.BRICK`^3 voxels (per frame for 4D), the minimum and maximum of
    the voxels a query with footprint (below, above) may read for a sample whose base
    voxel lies in the brick, widened (`widen`) to hold every value an interpolation of
    them rounds to. NaN anywhere in the footprint makes the range the whole line, so a
    brick with NaN is never skipped."""

    def __init__(self, values: np.ndarray, frames: int, footprint: tuple[int, int],
                 fields: Fields):
        volumes = values if frames else values[None]
        ranges = np.stack([brick_ranges(v, footprint) for v in volumes])
        self.bricks = tuple(int(n) for n in ranges.shape[1:4])
        self.values = fields.vector(2, ti.f32, ranges[..., 0].size)
        fields.fill(self.values, ranges.reshape(-1, 2).astype(np.float32))


def brick_ranges(volume: np.ndarray, footprint: tuple[int, int],
                 brick: int = lib.BRICK) -> np.ndarray:
    """(bx, by, bz, 2): min and max over voxels [b*brick + below, b*brick + brick - 1 +
    above] on each axis, clipped to the grid (edge values are what the clamp reads)."""
    below, above = footprint
    lo = hi = volume.astype(np.float32, copy=False)
    for axis in range(3):
        n = volume.shape[axis]
        count = -(-n // brick)
        index = np.arange(count)[:, None] * brick + np.arange(below, brick + above)[None]
        index = np.clip(index, 0, n - 1)
        lo = np.take(lo, index, axis=axis).min(axis=axis + 1)
        hi = np.take(hi, index, axis=axis).max(axis=axis + 1)
    unknown = np.isnan(lo) | np.isnan(hi)
    lo = np.where(unknown, -np.inf, lo)
    hi = np.where(unknown, np.inf, hi)
    return np.stack(widen(lo, hi), axis=-1)


def widen(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[lo, hi] widened by `lib.RANGE_SLACK` of its magnitude, rounded outwards to f32: the
    values an interpolation of voxels in [lo, hi] can round to in f32 stay inside."""
    lo64, hi64 = lo.astype(np.float64), hi.astype(np.float64)
    with np.errstate(invalid="ignore"):
        slack = lib.RANGE_SLACK * np.maximum(np.abs(lo64), np.abs(hi64))
        slack = np.where(np.isfinite(slack), slack, 0.0)
    out_lo = np.nextafter((lo64 - slack).astype(np.float32), np.float32(-np.inf))
    out_hi = np.nextafter((hi64 + slack).astype(np.float32), np.float32(np.inf))
    # an exact zero stays zero: every tap of it is 0 and so is every blend
    out_lo = np.where(lo64 == 0, np.float32(0), out_lo)
    out_hi = np.where(hi64 == 0, np.float32(0), out_hi)
    return out_lo, out_hi


class GpuDataset:
    def __init__(self, name: str, dataset: Dataset, options: Options,
                 to_voxel: np.ndarray | None, fields: Fields, tables: tuple[str, ...] = ()):
        self.name = name
        self.frames = dataset.frames
        self.periodic = bool(options.periodic)
        self.grid_shape = tuple(int(n) for n in dataset.grid_shape)
        values = dataset.values
        if options.prefilter and dataset.dims == 3:
            values = bspline_coefficients(values, frames=dataset.frames)
        low, high = dataset.value_range
        self.outside = float(options.outside if options.outside is not None else low)
        #: bounds on every value a query of this dataset returns (docs: empty-space skipping)
        lo, hi = widen(np.array([min(low, self.outside)]), np.array([max(high, self.outside)]))
        self.range_all = (float(lo[0]), float(hi[0]))
        if not np.isfinite(values).all():
            self.range_all = (-np.inf, np.inf)
        self.tables: dict[str, BrickTable] = {}
        if dataset.rgba:
            self.values = fields.vector(4, ti.f32, self.grid_shape)
            fields.fill(self.values, values)
        elif dataset.dims == 3:
            self._store_volume(values, fields)
            for method in tables:
                self.tables[method] = BrickTable(values, self.frames, FOOTPRINTS[method],
                                                 fields)
        else:
            self.values = fields.scalar(ti.f16 if values.dtype == np.float16 else ti.f32,
                                        values.shape)
            fields.fill(self.values, values)
        #: scene -> voxel coordinates, 3x4, as Python floats: a compile-time constant
        self.to_voxel = None if to_voxel is None else tuple(
            tuple(float(np.float32(v)) for v in row) for row in np.asarray(to_voxel))
        #: scene -> padded voxel coordinates (the stored layout), 3x4
        self.to_padded = None if to_voxel is None else tuple(
            row[:3] + (float(np.float32(row[3] + lib.PAD)),) for row in self.to_voxel)

    def _store_volume(self, values: np.ndarray, fields: Fields) -> None:
        """One flat field: frames, then x, y, z (z contiguous), each volume padded."""
        pad = lib.PAD
        padded_shape = tuple(n + 2 * pad for n in self.grid_shape)
        self.strides = (padded_shape[1] * padded_shape[2], padded_shape[2], 1)
        self.frame_stride = int(np.prod(padded_shape))
        total = self.frame_stride * max(self.frames, 1)
        if total > MAX_ELEMENTS:
            raise ValueError(f"{self.name}: {total} voxels with padding, more than Taichi's "
                             f"32-bit field index reaches ({MAX_ELEMENTS})")
        self.values = fields.scalar(ti.f16 if values.dtype == np.float16 else ti.f32, total)
        volumes = values if self.frames else values[None]
        width = ((0, 0),) + ((pad, pad),) * 3
        field, stride = self.values, self.frame_stride

        def fill() -> None:
            # one padded frame at a time, so the peak is one frame more than the data
            for f, volume in enumerate(volumes):
                frame = np.pad(volume[None], width, mode="edge").ravel()
                if len(volumes) == 1:
                    field.from_numpy(frame)
                else:
                    lib.copy_into(field, frame, f * stride)

        fields.fill_with(fill)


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
    def __init__(self, datasets: dict[str, GpuDataset], float_slots: int, int_slots: int,
                 fields: Fields, dataset_count: int = 0):
        self.datasets = datasets
        self.uniforms = fields.scalar(ti.f32, max(float_slots, 1))
        self.int_uniforms = fields.scalar(ti.i32, max(int_slots, 1))
        self.camera = fields.scalar(ti.f32, CAMERA_SIZE)
        #: samples evaluated and skipped by the last render (modules built to count them)
        self.counters = fields.scalar(ti.i32, 2)
        #: per dataset (in declaration order), the 4D frame the last render showed, where
        #: one frame served the whole image (NaN otherwise)
        self.frames = fields.scalar(ti.f32, max(dataset_count, 1))
