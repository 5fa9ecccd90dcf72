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
empty-space skipping reads. Both are built here, at load: the values streamed in a
block at a time (`FieldSink`; DICOM slices as read, turned by a kernel), the brick
tables by a kernel on the field (NumPy on the host frames with frames on demand).
"""

from __future__ import annotations

from collections.abc import Callable, Set

import numpy as np
import taichi as ti

from ..volumes4d.dataset import Dataset, Options, is_source
from ..volumes4d.stream import (
    FrameSource,
    Slices,
    Streamed,
    raw_source,
    stream_into,
    turn_into,
)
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
        # made at the first declaration: no kernel may run while a builder is open, and
        # volumes stream in (`allocated`) before anything is declared here
        self._builder: ti.FieldsBuilder | None = None
        self._fills: list = []
        self._tree = None
        self._early: list = []  # trees of fields made at once (`allocated`)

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
        if self._builder is None:
            self._builder = ti.FieldsBuilder()
        self._builder.dense(ti.axes(*range(len(shape))), shape).place(field)

    def fill(self, field, values: np.ndarray) -> None:
        """Copy `values` into `field` once the tree exists."""
        self._fills.append(lambda: field.from_numpy(np.ascontiguousarray(values)))

    def fill_with(self, run) -> None:
        """Call `run()` once the tree exists (to fill a field piece by piece)."""
        self._fills.append(run)

    def declared_now(self, declare):
        """`declare(fields)` on fields of their own, finalized and filled at once, freed
        with these: what is made from a streamed volume (its brick tables)."""
        own = Fields()
        made = declare(own)
        own.finalize()
        self._early.append(own)
        return made

    def allocated(self, dtype, size: int):
        """A 1D field made now, in a tree of its own, to be filled before the rest is
        declared: a volume streams into it, and its brick tables, declared after, are
        computed from it. Freed with the others (`destroy`)."""
        builder = ti.FieldsBuilder()
        field = ti.field(dtype)
        builder.dense(ti.i, size).place(field)
        self._early.append(builder.finalize())
        return field

    def finalize(self) -> None:
        if self._builder is None:
            self._builder = ti.FieldsBuilder()
        self._tree = self._builder.finalize()
        fills, self._fills = self._fills, []
        for run in fills:
            run()

    def destroy(self) -> None:
        early, self._early = self._early, []
        for tree in early:
            tree.destroy()
        if self._tree is None and self._builder is not None:
            # declared but never finalized (a load that failed): an open builder would
            # stop every later kernel of the process, so close it
            builder, self._builder = self._builder, None
            self._tree = builder.finalize()
        if self._tree is not None:
            tree, self._tree = self._tree, None
            tree.destroy()


class BrickTable:
    """Per brick of `lib.BRICK`^3 voxels (per frame for 4D), the minimum and maximum of
    the voxels a query with footprint (below, above) may read for a sample whose base
    voxel lies in the brick, widened (`widen`) to hold every value an interpolation of
    them rounds to. NaN anywhere in the footprint makes the range the whole line, so a
    brick with NaN is never skipped."""

    def __init__(self, ranges: np.ndarray, fields: Fields):
        """`ranges`: (frames, bx, by, bz, 2), each frame's `brick_ranges`."""
        self.bits = lib.BRICK_BITS
        self.bricks = tuple(int(n) for n in ranges.shape[1:4])
        self.values = fields.vector(2, ti.f32, ranges[..., 0].size)
        fields.fill(self.values, ranges.reshape(-1, 2).astype(np.float32))
        #: the same ranges over macro bricks of `lib.MACRO`^3 bricks: a march loop first
        #: tests a macro brick, and steps its bricks only where that proves nothing
        self.macro = MacroTable(ranges, fields)


class MacroTable:
    """Per macro brick (`lib.MACRO` bricks a side, per frame), the union of its bricks'
    ranges: it bounds every value a brick's range bounds."""

    def __init__(self, ranges: np.ndarray, fields: Fields):
        self.bits = lib.BRICK_BITS + lib.MACRO_BITS
        self.values_np = macro_ranges(ranges)
        self.bricks = tuple(int(n) for n in self.values_np.shape[1:4])
        self.values = fields.vector(2, ti.f32, self.values_np[..., 0].size)
        fields.fill(self.values, self.values_np.reshape(-1, 2))


def macro_ranges(ranges: np.ndarray, factor: int = 1 << lib.MACRO_BITS) -> np.ndarray:
    """(F, bx, by, bz, 2) brick ranges -> (F, mx, my, mz, 2): min of the minima and max
    of the maxima over each group of `factor`^3 bricks (fewer at the far edges)."""
    frames, *bricks, _ = ranges.shape
    macro = [-(-b // factor) for b in bricks]
    lo = np.full([frames] + [m * factor for m in macro], np.inf, np.float32)
    hi = np.full_like(lo, -np.inf)
    lo[:, :bricks[0], :bricks[1], :bricks[2]] = ranges[..., 0]
    hi[:, :bricks[0], :bricks[1], :bricks[2]] = ranges[..., 1]
    shape = [frames] + [x for m in macro for x in (m, factor)]
    lo = lo.reshape(shape).min(axis=(2, 4, 6))
    hi = hi.reshape(shape).max(axis=(2, 4, 6))
    return np.stack([lo, hi], axis=-1).astype(np.float32)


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
    return finished_ranges(lo, hi)


def finished_ranges(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per-brick extremes (NaN where the footprint holds NaN) as `brick_ranges` gives
    them: NaN made the whole line, each range widened (`widen`); (..., 2)."""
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
                 to_voxel: np.ndarray | None, fields: Fields, tables: tuple[str, ...] = (),
                 slots: int = 0):
        self.name = name
        self.frames = dataset.frames
        #: frames on demand (docs/data.md): the device holds `slots` frames, the host all
        #: of them; 0: every frame is on the device
        self.slots = slots if dataset.frames and dataset.dims == 3 and not dataset.rgba else 0
        self.periodic = bool(options.periodic)
        self.grid_shape = tuple(int(n) for n in dataset.grid_shape)
        values = dataset.values
        #: what streaming the values found to say (NaN read as the outside value, ...)
        self.warnings: list[str] = []
        self.tables: dict[str, BrickTable] = {}
        if dataset.dims == 3 and not dataset.rgba:
            # streamed into the field as read: no whole copy of the values on the way
            source: FrameSource = values if is_source(values) else raw_source(values)
            streamed = self._store_volume(source, fields)
            self.warnings = streamed.warnings
            (low, high), non_finite = streamed.value_range, streamed.non_finite
            if options.prefilter:
                non_finite = self._prefilter(source.dtype)
            by_footprint: dict[tuple[int, int], BrickTable] = {}
            for method in tables:
                # ranges per frame, by a kernel on the field; each table in a tree of its
                # own, made at once: the next table's kernels run before it is declared
                # (no kernel runs while a tree is being declared); methods of one
                # footprint (nearest, linear) share a table
                footprint = FOOTPRINTS[method]
                if footprint not in by_footprint:
                    ranges = np.stack([self._sink.brick_ranges(frame, footprint)
                                       for frame in range(max(self.frames, 1))])
                    by_footprint[footprint] = fields.declared_now(
                        lambda own, r=ranges: BrickTable(r, own))
                self.tables[method] = by_footprint[footprint]
        else:
            if options.prefilter and dataset.dims == 3:
                values = bspline_coefficients(values, frames=dataset.frames)
            low, high = dataset.value_range
            non_finite = not np.isfinite(values).all()
        self.outside = float(options.outside if options.outside is not None else low)
        #: bounds on every value a query of this dataset returns (docs: empty-space skipping)
        lo, hi = widen(np.array([min(low, self.outside)]), np.array([max(high, self.outside)]))
        self.range_all = (float(lo[0]), float(hi[0]))
        if non_finite:
            self.range_all = (-np.inf, np.inf)
        self._pending = (dataset, values, tuple(tables))
        #: scene -> voxel coordinates, 3x4, as Python floats: a compile-time constant
        self.to_voxel = None if to_voxel is None else tuple(
            tuple(float(np.float32(v)) for v in row) for row in np.asarray(to_voxel))
        #: scene -> padded voxel coordinates (the stored layout), 3x4
        self.to_padded = None if self.to_voxel is None else tuple(
            row[:3] + (float(np.float32(row[3] + lib.PAD)),) for row in self.to_voxel)

    def declare(self, fields: Fields) -> None:
        """Declare a table's field (1D, 2D, RGBA). A volume's field and brick tables were
        made, and filled, when it was read (`__init__`), each in a tree of its own: Taichi
        launches no kernel while a tree is being declared, so every volume of a shader
        streams in before any table is declared here (`runtime.Shader`)."""
        dataset, values, tables = self._pending
        del self._pending  # the values: not kept here
        if dataset.rgba:
            self.values = fields.vector(4, ti.f32, self.grid_shape)
            fields.fill(self.values, values)
        elif dataset.dims != 3:
            # tables are small: int16 ones are kept as f32, which their lookups read
            if values.dtype == np.int16:
                values = values.astype(np.float32)
            self.values = fields.scalar(taichi_dtype(values.dtype), values.shape)
            fields.fill(self.values, values)

    def _store_volume(self, source: FrameSource, fields: Fields) -> Streamed:
        """One flat field: frames, then x, y, z (z contiguous), each volume padded. The
        field is made at once (`Fields.allocated`) and the values stream into it, a block
        at a time, converted to its type as they arrive."""
        pad = lib.PAD
        padded_shape = tuple(n + 2 * pad for n in self.grid_shape)
        self.strides = (padded_shape[1] * padded_shape[2], padded_shape[2], 1)
        self.frame_stride = int(np.prod(padded_shape))
        total = self.frame_stride * max(self.frames, 1)
        if total > MAX_ELEMENTS:
            raise ValueError(f"{self.name}: {total} voxels with padding, more than Taichi's "
                             f"32-bit field index reaches ({MAX_ELEMENTS})")
        self._sink: FieldSink
        if self.slots:
            # frames on demand: all frames in host memory, `slots` of them in the field
            self.host = np.zeros(total, np.dtype(source.dtype))
            self.values = fields.allocated(taichi_dtype(source.dtype),
                                           self.slots * self.frame_stride)
            self.slot_of = fields.allocated(ti.i32, self.frames)
            #: the frame each slot holds (-1: none yet), and when each was last wanted
            self.in_slot = [-1] * self.slots
            self._used = [0] * self.slots
            self._uses = 0
            #: frames uploaded so far (renders and prefetches)
            self.uploads = 0
            self._sink = HostSink(self.host, self.grid_shape, self.strides, self.frame_stride,
                                  self.frames)
        else:
            self.values = fields.allocated(taichi_dtype(source.dtype), total)
            self._sink = FieldSink(self.values, self.grid_shape, self.strides,
                                   self.frame_stride, max(self.frames, 1))
        return stream_into(source, self._sink)

    def ensure(self, wanted: set[int], keep: Set[int] = frozenset()) -> int:
        """Frames on demand: put the frames in `wanted` (at most `slots` of them) in the
        field, in the slots of the frames wanted least recently, never those of `keep`
        (a prefetch keeps the frames on show); how many were uploaded."""
        assert self.slots and len(wanted | keep) <= self.slots, (wanted, keep, self.slots)
        self._uses += 1
        uploaded = 0
        for frame in sorted(wanted):
            if frame in self.in_slot:
                self._used[self.in_slot.index(frame)] = self._uses
                continue
            free = [k for k in range(self.slots) if self.in_slot[k] not in wanted | keep]
            slot = min(free, key=lambda k: self._used[k])
            stride = self.frame_stride
            lib.copy_into(self.values, self.host[frame * stride:(frame + 1) * stride],
                          slot * stride)
            self.in_slot[slot], self._used[slot] = frame, self._uses
            uploaded += 1
        self.uploads += uploaded
        if uploaded:
            slot_of = np.zeros(self.frames, np.int32)
            for slot, frame in enumerate(self.in_slot):
                if frame >= 0:
                    slot_of[frame] = slot
            self.slot_of.from_numpy(slot_of)
        return uploaded

    def _prefilter(self, dtype: np.dtype) -> bool:
        """`prefilter=True`: each frame's B-spline coefficients in place of its values (read
        back, filtered, written again); whether any coefficient is not finite."""
        non_finite = False
        for frame, volume in enumerate(self._sink.frames_back()):
            coefficients = bspline_coefficients(volume, frames=0).astype(dtype)
            non_finite |= not np.isfinite(coefficients).all()
            self._sink.write(frame, 0, 0, coefficients)
        return non_finite


class FieldSink:
    """Where `stream.stream_into` puts a volume's blocks: the padded flat field. Each block
    gets its edge copies (`lib.PAD` on each side of the grid) as it is written."""

    def __init__(self, field, grid: tuple[int, ...], strides: tuple[int, ...],
                 frame_stride: int, frames: int):
        self.field, self.grid, self.strides = field, grid, strides
        self.frame_stride, self.frames = frame_stride, frames

    def padded(self, axis: int, start: int, block: np.ndarray
               ) -> tuple[np.ndarray, list[int]]:
        """The block with the edge copies it gets (on the grid's sides it touches), and
        the padded coordinates of its first voxel."""
        pad = lib.PAD
        end = start + block.shape[axis]
        widths = [(pad, pad)] * 3
        widths[axis] = (pad if start == 0 else 0, pad if end == self.grid[axis] else 0)
        corner = [0, 0, 0]
        corner[axis] = start + pad - widths[axis][0]
        return np.pad(block, widths, mode="edge"), corner

    def write(self, frame: int, axis: int, start: int, block: np.ndarray) -> None:
        # f32 for the copy kernel, exact for float16 and int16 values
        padded, corner = self.padded(axis, start, block.astype(np.float32, copy=False))
        offset = frame * self.frame_stride + sum(c * s for c, s in zip(corner, self.strides))
        lib.write_block(self.field, np.ascontiguousarray(padded), offset, self.strides[0],
                        self.strides[1])

    def write_slices(self, frame: int, start: int, block: Slices) -> None:
        """Slices as read (`stream.Slices`), turned, rescaled and converted by the kernel
        as they go into the field, then their edge copies."""
        offset = frame * self.frame_stride
        inner = offset + lib.PAD * sum(self.strides) + start
        lib.write_slices(self.field, np.ascontiguousarray(block.pixels), block.slopes,
                         block.intercepts, inner, self.strides[0], self.strides[1])
        lib.pad_block(self.field, offset, self.strides[0], self.strides[1], *self.grid,
                      start, start + block.pixels.shape[0])

    def brick_ranges(self, frame: int, footprint: tuple[int, int]) -> np.ndarray:
        """`brick_ranges` of one frame, computed on the field (`lib.brick_extremes`)."""
        extremes = np.empty([-(-n // lib.BRICK) for n in self.grid] + [2], np.float32)
        inner = frame * self.frame_stride + lib.PAD * sum(self.strides)
        lib.brick_extremes(self.field, extremes, inner, self.strides[0], self.strides[1],
                           *self.grid, *footprint)
        return finished_ranges(extremes[..., 0], extremes[..., 1])

    def read_frame(self, frame: int) -> np.ndarray:
        out = np.empty(self.grid, np.float32)
        offset = frame * self.frame_stride + lib.PAD * sum(self.strides)
        lib.read_block(self.field, out, offset, self.strides[0], self.strides[1])
        return out

    def frames_back(self):
        """Each frame read back in turn (float32, unpadded), one in memory at a time."""
        return (self.read_frame(frame) for frame in range(self.frames))


class HostSink(FieldSink):
    """`FieldSink` into a flat host array of the same layout (frames on demand: the frames
    stay in host memory, and go to the field when a render wants them)."""

    def write(self, frame: int, axis: int, start: int, block: np.ndarray) -> None:
        padded, corner = self.padded(axis, start, block)
        view = self._frame(frame)
        view[tuple(slice(c, c + n) for c, n in zip(corner, padded.shape))] = padded

    def write_slices(self, frame: int, start: int, block: Slices) -> None:
        """Slices as read, turned into the host frame (`stream.turn_into`), then the edge
        copies of the slices written, as `np.pad(mode='edge')` makes them."""
        pad, (nx, ny, nz) = lib.PAD, self.grid
        view = self._frame(frame)
        zs = slice(pad + start, pad + start + block.pixels.shape[0])
        turn_into(block, view[pad:pad + nx, pad:pad + ny, zs])
        view[:pad, pad:pad + ny, zs] = view[pad:pad + 1, pad:pad + ny, zs]
        view[pad + nx:, pad:pad + ny, zs] = view[pad + nx - 1:pad + nx, pad:pad + ny, zs]
        view[:, :pad, zs] = view[:, pad:pad + 1, zs]
        view[:, pad + ny:, zs] = view[:, pad + ny - 1:pad + ny, zs]
        if zs.start == pad:
            view[:, :, :pad] = view[:, :, pad:pad + 1]
        if zs.stop == pad + nz:
            view[:, :, pad + nz:] = view[:, :, pad + nz - 1:pad + nz]

    def brick_ranges(self, frame: int, footprint: tuple[int, int]) -> np.ndarray:
        return brick_ranges(self.read_frame(frame), footprint)

    def read_frame(self, frame: int) -> np.ndarray:
        pad = lib.PAD
        inner = self._frame(frame)[tuple(slice(pad, pad + n) for n in self.grid)]
        return inner.astype(np.float32)

    def _frame(self, frame: int) -> np.ndarray:
        shape = tuple(n + 2 * lib.PAD for n in self.grid)
        return self.field[frame * self.frame_stride:(frame + 1) * self.frame_stride].reshape(
            shape)


def taichi_dtype(dtype: np.dtype):
    """The field type of stored values: f32, f16 (`dtype='float16'`), i16 (`'int16'`);
    queries read each as f32 (`lib._fetch`)."""
    return {np.dtype(np.float16): ti.f16, np.dtype(np.int16): ti.i16}.get(np.dtype(dtype),
                                                                          ti.f32)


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
                 fields: Fields, dataset_count: int = 0, wanted_count: int = 0):
        self.datasets = datasets
        self.uniforms = fields.scalar(ti.f32, max(float_slots, 1))
        self.int_uniforms = fields.scalar(ti.i32, max(int_slots, 1))
        self.camera = fields.scalar(ti.f32, CAMERA_SIZE)
        #: samples evaluated and skipped by the last render (modules built to count them)
        self.counters = fields.scalar(ti.i32, 2)
        #: per dataset (in declaration order), the 4D frame the last render showed, where
        #: one frame served the whole image (NaN otherwise)
        self.frames = fields.scalar(ti.f32, max(dataset_count, 1))
        #: the frame pairs (f0, f1, w) `probe()` computed before a render, for the 4D
        #: queries whose frame depends only on T and parameters (to_taichi/resident.py)
        #: (scalars, three a pair: a vector field in a tree that a failed load destroys
        #: unfinalized would stop every later kernel of the process)
        self.wanted = fields.scalar(ti.f32, 3 * max(wanted_count, 1))
        self.probe: Callable[[], None] | None = None  # set by build() where it has them
