"""The Taichi side of a shader's inputs: datasets as device arrays, and the uniforms.

A `GpuDataset` holds a dataset's values as a device array, and the facts the query
library reads at compile time (`grid_shape`, `frames`, `periodic`, the
scene-to-voxel matrix, the layout of the stored values), and the ones it reads at run
time (`constants`: the outside value, the whole range): new values of the same shape
and placement are new arrays for the same kernel.
`Context` is what a generated module's `build(ctx)` receives: datasets by name,
the f32 and i32 uniforms (time and parameters) and the camera.
Changing a parameter, the camera or the time writes these arrays; it never
recompiles.

Every array is a Taichi ndarray (`DeviceArray`), which the kernels take as arguments
(`Context.arrays`, in the order of `kernel_arrays`), never a field of an SNode tree:

- a compiled kernel refers to its arguments by position, not to fields by their
  process-wide ids, so Taichi's offline cache finds a kernel again whatever the process
  made before it (another shader, a reload in the viewer, a test module), and a kernel
  compiled in another process is found too;
- freeing a shader frees its arrays and nothing else: destroying an SNode tree makes
  Taichi drop every compiled kernel of the process (`SNodeTree.destroy`), so closing one
  shader made every other one compile again;
- the library's kernels that stream a volume in (`lib.write_block`, ...) take an ndarray
  argument too, so they are compiled once per element type, not once per field.

On the CPU an ndarray's memory is the process's own, and every copy in or out of it is
NumPy's, on a view of that memory (`host_view`): no copy kernel at all. Each of
Taichi's copy kernels (`from_numpy`, `to_numpy`, `fill`) and of the library's
(`write_block`, `write_slices`, `pad_block`, `brick_extremes`, `read_block`,
`copy_into`) cost 0.1-1.1 s the first time a process launched it, even when found in
the offline cache (Taichi 1.7 caches LLVM IR: machine code is made again at each
process's first launch), against milliseconds for NumPy's copy of the sample data.

Volumes (3D and 4D) are stored flat, padded by `lib.PAD` edge copies on every
side (docs/compiled.md, "Lean sampling"), and may carry `BrickTable`s: the
minimum and maximum over each 8^3 brick, widened by a query's footprint, which
empty-space skipping reads. Both are built here, at load: the values streamed in a
block at a time (`FieldSink`; DICOM slices as read, turned by a kernel), the brick
tables by a kernel on the array (NumPy on the host frames with frames on demand, and on
the CPU, where the array is host memory: `HostSink` on its `host_view`).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Sequence, Set
from dataclasses import dataclass

import numpy as np
import taichi as ti
from taichi.lang import impl

from ..errors import DataError
from ..volumes4d.dataset import Dataset, Options, is_source
from ..volumes4d.stream import (
    FrameSource,
    Slices,
    overflow_words,
    raw_source,
    stream_into,
    to_storage,
    turn_into,
)
from . import lib, real_functions
from .arguments import FOOTPRINTS, MAX_KERNEL_ARRAYS, kernel_arrays, table_footprints
from .footer import CAMERA_SIZE
from .module_table import DatasetEntry
from .real_functions import ArrayPassing

#: Taichi indexes arrays with 32-bit integers
MAX_ELEMENTS = 2**31 - 1


class DeviceArray:
    """A Taichi ndarray that kernels take as an argument, under a name the generated code
    and the query library use (`ctx.uniforms`, `vol.values`, ...).

    From Python it is the array: `from_numpy`, `to_numpy`, `fill`, `shape`, indexing.
    While Taichi compiles a kernel that takes it, indexing it means that kernel's
    argument: the kernel's first statement binds every array it takes to its parameter
    (`Context.bind`), so the functions it calls read `vol.values[i]` as they would a
    field, and the compiled kernel holds no reference to this particular array."""

    __slots__ = ("array", "_argument")

    def __init__(self, array):
        self.array = array
        self._argument = None

    def __getitem__(self, index):
        if impl.inside_kernel():
            if self._argument is None:
                raise RuntimeError("a kernel reads a device array it does not take as an "
                                   "argument (kernel_arrays)")
            indices = index if isinstance(index, tuple) else (index,)
            return impl.subscript(None, self._argument, *indices)
        return self.array[index]

    def __setitem__(self, index, value):
        self.array[index] = value

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.array.shape)

    @property
    def n(self) -> int | None:
        """Components of a vector element (None for scalars)."""
        return getattr(self.array, "n", None)

    @property
    def dtype(self):
        return self.array.dtype

    def from_numpy(self, values: np.ndarray) -> None:
        view = host_view(self.array)
        if view is None:
            self.array.from_numpy(np.ascontiguousarray(values))
        elif np.shape(values) != view.shape:
            raise ValueError(f"cannot copy an array of shape {np.shape(values)} into one "
                             f"of shape {view.shape}")
        else:
            view[...] = values

    def to_numpy(self) -> np.ndarray:
        view = host_view(self.array)
        return self.array.to_numpy() if view is None else view.copy()

    def fill(self, value) -> None:
        view = host_view(self.array)
        if view is None:
            self.array.fill(value)
        else:
            view[...] = value


#: voxels (all frames, padded) up to which a volume is written into a CPU array by NumPy
#: (`HostSink` on its `host_view`) rather than by the library's kernels (`FieldSink`): a
#: kernel's first launch in a process costs 0.1-1.1 s, compile or cache load, and saves
#: 2.5-10 ns a voxel against NumPy (DICOM slices turned, brick tables), so beyond about
#: 10^8 voxels the kernels pay (measured: docs/data.md, "Into the device array")
HOST_COPY_VOXELS = 2**27


def host_view(array) -> np.ndarray | None:
    """A NumPy view of a Taichi ndarray's memory where that is host memory (arch=cpu),
    of the array's shape and element shape; None elsewhere. Taichi's CPU kernels have
    ended when their launch returns (`ti.sync()` is made sure of first), so the view
    reads what they wrote. It must not outlive the array: callers use it and drop it."""
    if impl.current_cfg().arch != ti.cpu:
        return None
    from taichi.lang.util import to_numpy_type

    ti.sync()
    dtype = np.dtype(to_numpy_type(array.dtype))
    shape = tuple(array.shape) + tuple(getattr(array, "element_shape", ()))
    count = math.prod(shape)
    if count == 0:
        return np.empty(shape, dtype)
    address = impl.get_runtime().prog.get_ndarray_data_ptr_as_int(array.arr)
    memory = (ctypes.c_byte * (count * dtype.itemsize)).from_address(address)
    return np.frombuffer(memory, dtype, count).reshape(shape)


class DeviceArrays:
    """Device arrays made together and freed together (`destroy`: their memory only; no
    compiled kernel is dropped, unlike an SNode tree's destruction)."""

    def __init__(self) -> None:
        self._arrays: list[DeviceArray] = []

    def scalar(self, dtype, shape: tuple[int, ...] | int) -> DeviceArray:
        return self._made(ti.ndarray(dtype, _shape(shape)))

    def vector(self, n: int, dtype, shape: tuple[int, ...] | int) -> DeviceArray:
        return self._made(ti.Vector.ndarray(n, dtype, _shape(shape)))

    def filled(self, array: DeviceArray, values: np.ndarray) -> DeviceArray:
        array.from_numpy(values)
        return array

    def _made(self, array) -> DeviceArray:
        made = DeviceArray(array)
        self._arrays.append(made)
        return made

    def destroy(self) -> None:
        """Free the arrays now: a kernel that took them last keeps no reference Taichi
        frees them by (its generated module keeps the `DeviceArray`s, not their memory)."""
        arrays, self._arrays = self._arrays, []
        for made in arrays:
            made.array = None


def _shape(shape: tuple[int, ...] | int) -> tuple[int, ...]:
    return (shape,) if isinstance(shape, int) else tuple(int(n) for n in shape)


class BrickTable:
    """Per brick of `lib.BRICK`^3 voxels (per frame for 4D), the minimum and maximum of
    the voxels a query with footprint (below, above) may read for a sample whose base
    voxel lies in the brick, widened (`widen`) to hold every value an interpolation of
    them rounds to. NaN anywhere in the footprint makes the range the whole line, so a
    brick with NaN is never skipped.

    Made for a grid (the arrays, their shape compiled in), then `fill`ed with the ranges:
    a kernel may compile between the two (`GpuDataset`, values read aside)."""

    def __init__(self, frames: int, grid: tuple[int, ...], arrays: DeviceArrays):
        self.bits = lib.BRICK_BITS
        self.bricks = tuple(-(-int(n) // lib.BRICK) for n in grid)
        self.values = arrays.vector(2, ti.f32, max(frames, 1) * math.prod(self.bricks))
        #: the same ranges over macro bricks of `lib.MACRO`^3 bricks: a march loop first
        #: tests a macro brick, and steps its bricks only where that proves nothing
        self.macro = MacroTable(frames, self.bricks, arrays)

    def fill(self, ranges: np.ndarray) -> None:
        """`ranges`: (frames, bx, by, bz, 2), each frame's `brick_ranges`."""
        assert tuple(ranges.shape[1:4]) == self.bricks, (ranges.shape, self.bricks)
        self.values.from_numpy(ranges.reshape(-1, 2).astype(np.float32))
        self.macro.fill(ranges)


class MacroTable:
    """Per macro brick (`lib.MACRO` bricks a side, per frame), the union of its bricks'
    ranges: it bounds every value a brick's range bounds."""

    def __init__(self, frames: int, bricks: tuple[int, ...], arrays: DeviceArrays):
        self.bits = lib.BRICK_BITS + lib.MACRO_BITS
        factor = 1 << lib.MACRO_BITS
        self.bricks = tuple(-(-b // factor) for b in bricks)
        self.values = arrays.vector(2, ti.f32, max(frames, 1) * math.prod(self.bricks))

    def fill(self, ranges: np.ndarray) -> None:
        self.values.from_numpy(macro_ranges(ranges).reshape(-1, 2))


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
    lo = hi = volume.astype(np.float32, copy=False)
    for axis in range(3):
        lo = _window_extreme(lo, axis, footprint, brick, np.minimum)
        hi = _window_extreme(hi, axis, footprint, brick, np.maximum)
    return finished_ranges(lo, hi)


def _window_extreme(values: np.ndarray, axis: int, footprint: tuple[int, int], brick: int,
                    extreme) -> np.ndarray:
    """`extreme` (np.minimum or np.maximum) along `axis` over each brick's window of
    `brick_ranges`: the brick's own voxels by a reshape (no copy of the values), then
    each of the few voxels the footprint adds beyond it, clipped to the grid. NaN
    propagates, as in a reduction over the window."""
    below, above = footprint
    n = values.shape[axis]
    count, full = -(-n // brick), n // brick
    moved = np.moveaxis(values, axis, 0)
    parts = []
    if full:
        parts.append(extreme.reduce(moved[:full * brick].reshape(
            (full, brick) + moved.shape[1:]), axis=1))
    if full < count:  # a last brick cut short by the grid's edge
        parts.append(extreme.reduce(moved[full * brick:], axis=0)[None])
    out = np.concatenate(parts) if len(parts) > 1 else parts[0]
    starts = np.arange(count) * brick
    for offset in [*range(below, 0), *range(brick, brick + above)]:
        extreme(out, moved[np.clip(starts + offset, 0, n - 1)], out=out)
    return np.moveaxis(out, 0, axis)


def finished_ranges(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per-brick extremes (NaN where the footprint holds NaN) as `brick_ranges` gives
    them, each range widened (`widen`); (..., 2). A footprint whose values are not all
    finite, or reach `lib.BOUND_LIMIT` in magnitude, is unknown: (NaN, NaN), which bounds
    nothing (an interpolation there may give NaN: inf - inf, an overflowing b - a)."""
    with np.errstate(invalid="ignore"):
        unknown = ~(np.maximum(np.abs(lo), np.abs(hi)) < lib.BOUND_LIMIT)  # NaN: unknown
    out = np.stack(widen(np.where(unknown, 0, lo), np.where(unknown, 0, hi)), axis=-1)
    out[unknown] = np.nan
    return out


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


@dataclass
class VolumeValues:
    """What putting a volume's values into its stored layout found (`fill_volume`): the
    readers' and the prefilter's warnings, the data's own range, the range of what is
    stored (the B-spline coefficients where prefiltered), whether a stored value is not
    finite, and the brick ranges per footprint (`table_footprints` order), each
    (frames, bx, by, bz, 2). `move_into`: where the stored layout was filled elsewhere
    (`side_read`), what puts it into a flat host array of that layout, once (freeing
    the memory it was filled in as it copies: `side_read.move_into`)."""

    warnings: list[str]
    data_range: tuple[float, float]
    value_range: tuple[float, float]
    non_finite: bool
    ranges: list[np.ndarray]
    move_into: Callable[[np.ndarray], None] | None = None


def fill_volume(name: str, source: FrameSource, sink: FieldSink, frames: int,
                prefilter: bool, footprints: Sequence[tuple[int, int]]) -> VolumeValues:
    """A volume's values streamed into `sink` (its padded flat layout), replaced by their
    B-spline coefficients with `prefilter`, and its brick ranges: everything of a volume
    that reads its values. NumPy only where `sink` is a `HostSink` (no Taichi: the side
    reader's process runs it, `side_read`)."""
    streamed = stream_into(source, sink)
    warnings = list(streamed.warnings)
    (low, high), non_finite = streamed.value_range, streamed.non_finite
    data_range = (float(low), float(high))
    if prefilter:  # the array holds coefficients: what queries read
        low, high, non_finite, words = _prefiltered(name, sink, source.dtype, frames)
        warnings += words
    ranges = [np.stack([sink.brick_ranges(frame, footprint)
                        for frame in range(max(frames, 1))]) for footprint in footprints]
    return VolumeValues(warnings, data_range, (float(low), float(high)), bool(non_finite),
                        ranges)


def _prefiltered(name: str, sink: FieldSink, dtype: np.dtype, frames: int
                 ) -> tuple[float, float, bool, list[str]]:
    """`prefilter=True`: each frame's B-spline coefficients in place of its values (read
    back, filtered, written again); the coefficients' range (they overshoot the
    data's: a box of ones in zeros has coefficients from -0.68 to 2.55), whether any
    coefficient is not finite, and the warning of those float16 or int16 cannot hold."""
    low, high, non_finite, overflowed = math.inf, -math.inf, False, 0
    for frame, volume in enumerate(sink.frames_back()):
        coefficients, over = to_storage(bspline_coefficients(volume, frames=0), dtype)
        overflowed += over + int(np.count_nonzero(np.isinf(coefficients)))  # float32's
        non_finite |= not np.isfinite(coefficients).all()
        low = min(low, float(np.min(coefficients)))
        high = max(high, float(np.max(coefficients)))
        sink.write(frame, 0, 0, coefficients)
    words = [overflow_words(f"dataset '{name}' (its B-spline coefficients, prefilter=True)",
                            overflowed, math.prod(sink.grid) * max(frames, 1), dtype)
             ] if overflowed else []
    return low, high, non_finite, words


class GpuDataset:
    """One dataset on the device: its arrays (`arrays`: values, the slots of frames on
    demand, brick tables) and the facts its queries compile in. Shaders may share one
    (`users`: a viewer's reload takes the data of the shader it replaces); the last to
    `release` it frees its arrays.

    A volume made with `later=True` has its arrays and facts but not yet its values: a
    kernel taking it may compile while they are read (`side_read`), and `arrive` puts
    them in, before any render."""

    #: what a kernel reads of it directly (the library's own kernels) compiles its 4D
    #: queries unrolled (`DatasetView.frames_in_loop` for a shader's)
    frames_in_loop = False

    def __init__(self, name: str, dataset: Dataset, options: Options,
                 to_voxel: np.ndarray | None, tables: tuple[str, ...] = (), slots: int = 0,
                 later: bool = False):
        self.name = name
        self.dataset = dataset
        self.arrays = DeviceArrays()
        #: shaders that render with it (`runtime.Shader`)
        self.users = 0
        self.frames = dataset.frames
        #: frames on demand (docs/data.md): the device holds `slots` frames, the host all
        #: of them; 0: every frame is on the device
        self.slots = slots if dataset.frames and dataset.dims == 3 and not dataset.rgba else 0
        self.periodic = bool(options.periodic)
        self.options = options
        self.grid_shape = tuple(int(n) for n in dataset.grid_shape)
        #: the values a 1D table spans: (0, 1), or a transfer function's declared range
        #: (`tf_param`, compiled in: a query maps its value onto the table)
        self.domain = tuple(float(v) for v in dataset.metadata.get("domain", (0.0, 1.0)))
        #: what streaming the values found to say (NaN read as the outside value, ...)
        self.warnings: list[str] = []
        self.tables: dict[str, BrickTable] = {}
        #: the tables in the order of `table_footprints` (the kernels' arguments)
        self.tables_by_footprint: list[BrickTable] = []
        #: scene -> voxel coordinates, 3x4, as Python floats: a compile-time constant
        self.to_voxel = None if to_voxel is None else tuple(
            tuple(float(np.float32(v)) for v in row) for row in np.asarray(to_voxel))
        #: scene -> padded voxel coordinates (the stored layout), 3x4
        self.to_padded = None if self.to_voxel is None else tuple(
            row[:3] + (float(np.float32(row[3] + lib.PAD)),) for row in self.to_voxel)
        #: a volume whose values `arrive` is still to put in (`later=True`): its source
        self._source: FrameSource | None = None
        try:
            #: the outside value and the whole range as the kernels read them
            #: (`lib.OUTSIDE`, ...): an array, not constants compiled in, so new data
            #: keep the kernel
            self.constants = self.arrays.scalar(ti.f32, 3)
            if dataset.dims == 3 and not dataset.rgba:
                # streamed into the array as read: no whole copy of the values on the way
                values = dataset.values
                source: FrameSource = values if is_source(values) else raw_source(values)
                self._allocate_volume(source.dtype)
                #: the footprints of the brick tables, in their order
                self.footprints = table_footprints(tables)
                by_footprint = {footprint: BrickTable(self.frames, self.grid_shape, self.arrays)
                                for footprint in self.footprints}
                self.tables = {method: by_footprint[FOOTPRINTS[method]] for method in tables}
                self.tables_by_footprint = list(by_footprint.values())
                self._source = source
                if not later:
                    self.arrive()
            else:
                self._store_table(dataset, options)
        except BaseException:
            self.arrays.destroy()  # what a read that failed midway had made
            raise

    @property
    def waiting(self) -> bool:
        """Whether the values are still to come (`later=True`, before `arrive`)."""
        return self._source is not None

    def arrive(self, values: VolumeValues | None = None) -> None:
        """A volume's values into its arrays: `values` filled elsewhere in the stored
        layout (`side_read`: moved in), or, without them, streamed from the source here
        (`fill_volume`); then its brick tables and constants."""
        source, self._source = self._source, None
        assert source is not None, "the values arrived already"
        try:
            if values is None:
                values = fill_volume(self.name, source, self._volume_sink(), self.frames,
                                     bool(self.options.prefilter), self.footprints)
            else:
                assert values.move_into is not None
                # straight into the array's host memory (the CPU, where a side read runs:
                # whatever its size), never through a whole host copy of its own
                target = self.host if self.slots else host_view(self.values.array)
                if target is not None:
                    values.move_into(target)
                else:  # (a device of its own: not where a side read runs)
                    from taichi.lang.util import to_numpy_type

                    flat = np.empty(self.frame_stride * max(self.frames, 1),
                                    to_numpy_type(self.values.dtype))
                    values.move_into(flat)
                    self.values.from_numpy(flat)
        except BaseException:
            self._source = source  # still waiting: `release` frees the arrays
            raise
        self.warnings = list(values.warnings)
        for table, ranges in zip(self.tables_by_footprint, values.ranges):
            table.fill(ranges)
        self._finish(values.data_range, values.value_range, values.non_finite)

    def _finish(self, data_range: tuple[float, float], value_range: tuple[float, float],
                non_finite: bool) -> None:
        """The outside value and the bounds of what a query returns, from the ranges."""
        #: the data's own range, found while streaming them in (kept: nothing reads the
        #: values again to show it)
        self.data_range = (float(data_range[0]), float(data_range[1]))
        low, high = value_range
        #: the value outside the box: by default the data's minimum (not the coefficients'),
        #: the maximum where the reader says so (an ROI's signed distance: outside the
        #: grid is outside the ROI)
        default = data_range[1] if self.dataset.metadata.get("outside") == "maximum" \
            else data_range[0]
        self.outside = float(self.options.outside if self.options.outside is not None
                             else default)
        #: bounds on every value a query of this dataset returns, the outside value
        #: included (docs/compiled.md, empty-space skipping): unknown, (NaN, NaN), where a
        #: stored value or the outside value is not finite or reaches `lib.BOUND_LIMIT`
        lo, hi = finished_ranges(np.array([min(low, self.outside)]),
                                 np.array([max(high, self.outside)]))[0]
        if non_finite or math.isnan(self.outside):
            lo = hi = np.nan
        self.range_all = (float(lo), float(hi))
        self.constants.from_numpy(np.array([self.outside, *self.range_all], np.float32))

    def stored(self) -> np.ndarray:
        """A volume's stored values as a host array (frames, x, y, z), without the padding
        (the viewer's histogram: edge copies would count twice). On the CPU a view of the
        array's own memory (Taichi's `to_numpy` is a kernel: its first launch cost a
        second with the sample's phases): use it at once, never past `release`."""
        flat = self.host if self.slots else host_view(self.values.array)
        if flat is None:
            flat = self.values.to_numpy()
        pad = lib.PAD
        shape = (max(self.frames, 1),) + tuple(n + 2 * pad for n in self.grid_shape)
        return flat.reshape(shape)[(slice(None),) + tuple(slice(pad, pad + n)
                                                          for n in self.grid_shape)]

    def compiled_facts(self, methods: Sequence[str] | None = None) -> tuple:
        """What a kernel compiles in of this dataset (its layout), with the brick tables of
        `methods` (by default all of its own): another `GpuDataset` with the same facts
        can stand in for it under the same kernel (`DatasetView`)."""
        methods = tuple(self.tables) if methods is None else tuple(methods)
        tables = tuple((self.tables[m].bricks, self.tables[m].macro.bricks) for m in methods)
        return (self.grid_shape, self.domain, self.frames, self.slots, self.periodic,
                self.to_padded,
                getattr(self, "strides", None), getattr(self, "frame_stride", None),
                self.values.dtype, self.values.n, methods, tables)

    def table_of(self, footprint: tuple[int, int]) -> BrickTable:
        """The brick table of a footprint (`arguments.FOOTPRINTS`)."""
        return self.tables_by_footprint[self.footprints.index(footprint)]

    def release(self) -> None:
        """A shader that used it is closed: the last one frees the arrays."""
        self.users -= 1
        if self.users <= 0:
            self.arrays.destroy()

    def _store_table(self, dataset: Dataset, options: Options) -> None:
        """A table (1D, 2D, RGBA) as it is (a 2D or 3D RGBA one prefiltered where
        declared), and its ranges."""
        values = dataset.values
        if options.prefilter and dataset.dims == 3:
            values = bspline_coefficients(values, frames=dataset.frames)
        low, high = dataset.value_range
        data_range = (low, high)
        non_finite = not np.isfinite(values).all()
        if not non_finite and values.size:  # the coefficients, where prefiltered
            low, high = float(np.min(values)), float(np.max(values))
        if dataset.rgba:
            self.values = self.arrays.filled(self.arrays.vector(4, ti.f32, self.grid_shape),
                                             values)
        else:
            # tables are small: int16 ones are kept as f32, which their lookups read
            if values.dtype == np.int16:
                values = values.astype(np.float32)
            self.values = self.arrays.filled(
                self.arrays.scalar(taichi_dtype(values.dtype), values.shape), values)
        self._finish(data_range, (low, high), non_finite)

    def _allocate_volume(self, dtype: np.dtype) -> None:
        """One flat array: frames, then x, y, z (z contiguous), each volume padded, in
        the storage type (and, for frames on demand, the host array of every frame)."""
        self.strides, self.frame_stride = padded_layout(self.grid_shape)
        total = self.frame_stride * max(self.frames, 1)
        if total > MAX_ELEMENTS:
            raise DataError(f"dataset '{self.name}': error: {total} voxels with padding, more "
                            f"than Taichi's 32-bit array index reaches ({MAX_ELEMENTS})")
        if self.slots:
            # frames on demand: all frames in host memory, `slots` of them in the array
            self.host = np.zeros(total, np.dtype(dtype))
            self.values = self.arrays.scalar(taichi_dtype(dtype), self.slots * self.frame_stride)
            self.slot_of = self.arrays.scalar(ti.i32, self.frames)
            #: the frame each slot holds (-1: none yet), and when each was last wanted
            self.in_slot = [-1] * self.slots
            self._used = [0] * self.slots
            self._uses = 0
            #: frames uploaded so far (renders and prefetches)
            self.uploads = 0
        else:
            self.values = self.arrays.scalar(taichi_dtype(dtype), total)
            if self.frames:  # a kernel argument of every 4D dataset, read only on demand
                self.slot_of = self.arrays.scalar(ti.i32, 1)

    def _volume_sink(self) -> FieldSink:
        """Where a volume's values go: its host array (frames on demand), the array's
        host memory through NumPy on the CPU up to `HOST_COPY_VOXELS`, else the array
        through the library's kernels (whose compile then pays)."""
        frames = max(self.frames, 1)
        if self.slots:
            return HostSink(self.host, self.grid_shape, self.strides, self.frame_stride,
                            self.frames)
        total = self.frame_stride * frames
        view = host_view(self.values.array) if total <= HOST_COPY_VOXELS else None
        if view is None:
            return FieldSink(self.values, self.grid_shape, self.strides, self.frame_stride,
                             frames)
        return HostSink(view, self.grid_shape, self.strides, self.frame_stride, frames)

    def ensure(self, wanted: set[int], keep: Set[int] = frozenset()) -> int:
        """Frames on demand: put the frames in `wanted` (at most `slots` of them) in the
        array, in the slots of the frames wanted least recently, never those of `keep`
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
            frame_values = self.host[frame * stride:(frame + 1) * stride]
            view = host_view(self.values.array)
            if view is None:
                lib.copy_into(self.values.array, frame_values, slot * stride)
            else:
                view[slot * stride:(slot + 1) * stride] = frame_values
            del view  # not past the array's life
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


class FieldSink:
    """Where `stream.stream_into` puts a volume's blocks: the padded flat array (a
    `DeviceArray` or a Taichi ndarray). Each block gets its edge copies (`lib.PAD` on each
    side of the grid) as it is written."""

    def __init__(self, field, grid: tuple[int, ...], strides: tuple[int, ...],
                 frame_stride: int, frames: int):
        self.field = field.array if isinstance(field, DeviceArray) else field
        self.grid, self.strides = grid, strides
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
        return brick_ranges(self._inner(frame), footprint)  # float32: no copy

    def read_frame(self, frame: int) -> np.ndarray:
        return self._inner(frame).astype(np.float32)

    def _inner(self, frame: int) -> np.ndarray:
        """The frame's voxels without the padding: a view of the array."""
        pad = lib.PAD
        return self._frame(frame)[tuple(slice(pad, pad + n) for n in self.grid)]

    def _frame(self, frame: int) -> np.ndarray:
        shape = tuple(n + 2 * lib.PAD for n in self.grid)
        return self.field[frame * self.frame_stride:(frame + 1) * self.frame_stride].reshape(
            shape)


def padded_layout(grid: Sequence[int]) -> tuple[tuple[int, int, int], int]:
    """A volume's stored layout, each frame padded by `lib.PAD` on every side, z
    contiguous: the strides of x, y, z and the values of one frame."""
    nx, ny, nz = (int(n) + 2 * lib.PAD for n in grid)
    return (ny * nz, nz, 1), nx * ny * nz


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
    return to_storage(out, values.dtype)[0]  # beyond the type's range: +-inf, said by callers


class DatasetView:
    """A shader's handle on one dataset on the device: what its kernels compile against
    (`_d_NAME` in a module's `build`), reading every attribute from the `GpuDataset` it
    stands for now (`target`). Shaders alive share a `GpuDataset` (the viewer's reload)
    through views of their own, and `Shader.set_data` points its view at new arrays
    without touching another shader's or rebuilding a kernel: compiled kernels take the
    arrays by position (`Context.arrays`), and the facts they compiled in are the same
    (`GpuDataset.compiled_facts`)."""

    __slots__ = ("target", "frames_in_loop")

    def __init__(self, target: GpuDataset, frames_in_loop: bool = False):
        self.target = target
        #: a 4D query reads its two frames in a loop (`load(..., quick=True)`), read when
        #: the kernel compiles (to_taichi/lib.py, `_blend`)
        self.frames_in_loop = frames_in_loop

    def __getattr__(self, name: str):
        return getattr(self.target, name)


class Context:
    """What a generated module's `build(ctx)` receives: the datasets by name, the uniforms,
    the camera and what a render reports back, each a `DeviceArray` (`arrays`)."""

    def __init__(self, datasets: dict[str, GpuDataset], float_slots: int, int_slots: int,
                 fields: DeviceArrays, declarations: Sequence[DatasetEntry] = (),
                 wanted_count: int = 0, quick: bool = False):
        #: the datasets by name, each through this shader's `DatasetView` (`quick`: its
        #: kernel reads a 4D dataset's two frames in a loop, `load(..., quick=True)`)
        self.datasets: dict[str, DatasetView] = {name: DatasetView(data, quick)
                                                 for name, data in datasets.items()}
        self.uniforms = fields.scalar(ti.f32, max(float_slots, 1))
        self.int_uniforms = fields.scalar(ti.i32, max(int_slots, 1))
        self.camera = fields.scalar(ti.f32, CAMERA_SIZE)
        #: samples evaluated and skipped by the last render (modules built to count them)
        self.counters = fields.scalar(ti.i32, 3)
        #: per dataset (in declaration order), the 4D frame the last render showed, where
        #: one frame served the whole image (NaN otherwise)
        self.frames = fields.scalar(ti.f32, max(len(declarations), 1))
        #: the frame pairs (f0, f1, w) `probe()` computed before a render, for the 4D
        #: queries whose frame depends only on T and parameters (to_taichi/resident.py),
        #: three scalars a pair
        self.wanted = fields.scalar(ti.f32, 3 * max(wanted_count, 1))
        #: the one-thread kernel that computes `wanted` (set by build() where it has it);
        #: launched with `arrays`, as the render kernel is
        self.probe: Callable[..., None] | None = None
        self._declarations = list(declarations)
        #: each dataset's declared brick tables (their methods)
        self._tables = {d.name: d.tables for d in self._declarations}
        #: the arrays as the functions compiled once take them (real_functions.py)
        self.passing = ArrayPassing([], real_functions.wanted(impl.current_cfg().arch))
        self.rebind()
        if len(self._refs) > MAX_KERNEL_ARRAYS:
            raise ValueError(f"the shader's datasets and their tables make {len(self._refs)} "
                             f"arrays, more than the {MAX_KERNEL_ARRAYS} a Taichi kernel takes "
                             f"beside its image: declare fewer datasets")

    def _array(self, what: str, name: str, footprint: int) -> DeviceArray:
        if not name:
            return getattr(self, what)
        data = self.datasets[name]
        if what == "values":
            return data.values
        if what == "constants":
            return data.constants
        if what == "slots":
            return data.slot_of
        # the declaration's `footprint`-th footprint: the dataset may have more tables
        # (`binding.uploaded` shares one made for a kernel with skipping)
        table = data.table_of(table_footprints(self._tables[name])[footprint])
        return table.values if what == "bricks" else table.macro.values

    def rebind(self) -> None:
        """The arrays of `kernel_arrays`, found again (a dataset's were replaced)."""
        self._refs = [self._array(what, name, j)
                      for _, what, name, j in kernel_arrays(self._declarations)]
        self.passing.refs = self._refs

    # What the generated code calls for a function compiled once (shared_functions.py);
    # real_functions.ArrayPassing says what each does.
    def function(self, fn):
        return self.passing.function(fn)

    def array_type(self, index: int):
        return self.passing.array_type(index)

    def enter(self, indices: tuple[int, ...], arguments: tuple) -> None:
        self.passing.enter(indices, arguments)

    def leave(self) -> None:
        self.passing.leave()

    def argument(self, index: int):
        return self.passing.argument(index)

    @property
    def arrays(self) -> list:
        """The ndarrays the kernels take after their image, in `kernel_arrays` order."""
        return [ref.array for ref in self._refs]

    def bind(self, *arguments) -> None:
        """Called by a kernel's first statement while Taichi compiles it: each array it
        takes stands for that kernel's parameter (`DeviceArray`)."""
        assert len(arguments) == len(self._refs), (len(arguments), len(self._refs))
        for ref, argument in zip(self._refs, arguments):
            ref._argument = argument
