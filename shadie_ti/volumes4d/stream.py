"""Volume values read a block of slices at a time, straight into where they are kept
(docs/data.md, "Memory").

A volume reader returns a `FrameSource` as `Dataset.values`: the shape is known from the
header, the values are read when they are streamed, a block at a time (a run of slices
of one frame: a few DICOM files, a slab of an MHA or NIfTI file), so a whole-volume
float32 copy is never made. It stands in for the array as nibabel's ArrayProxy does:
`shape`, `dtype`, `nbytes`, and `np.asarray(source)` reads everything.

Steps of `stream_into(source, sink)`:
1. each frame's blocks from the reader, in order, float32 after the format's rescale,
   or, from a DICOM series, the native slices with their rescale (`Slices`): where no
   declared option changes them, a sink that takes slices gets them as they are (steps
   2-4 are then their extremes and, for int16, the whole-number test of their rescale);
2. the declared value options (`units='normalized'`, `scale`, `offset`) on the block;
3. NaN and infinity counted, the finite range kept; NaN becomes the `outside` value at
   once when one is declared;
4. the block converted to the storage dtype (`dtype=`; int16 checked to be whole numbers
   in range) and handed to the sink: a NumPy array (`ArraySink`), or a Taichi field
   (`to_taichi.fields`);
5. values no declared option replaces (NaN without `outside=`, +-inf) are mended once the
   whole range is known: the frames that held them are read back, mended and written
   again, as `dataset.finite_values` mends a whole array.

A progress bar with MB/s shows for long reads (`progress_bytes`). Imports NumPy only;
knows nothing of shaders or Taichi.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from .dataset import (
    INT16_RANGE,
    STORAGE_DTYPES,
    DataError,
    Options,
    check_whole_numbers,
    non_finite_words,
)

#: (axis, start, values): slices start:start + n along `axis` (0 or 2) of one frame
Block = tuple[int, int, "np.ndarray | Slices"]
#: a block holds at most this many bytes as float32 (two DICOM slices of 512x512), and
#: at most 1/BLOCKS_PER_FRAME of a frame: its temporaries (the slab read, its float32
#: copy, the padded copy written) stay a few percent of the data
BLOCK_BYTES = 2 << 20
BLOCKS_PER_FRAME = 16
#: reads of at least this many bytes show a progress bar on a terminal
PROGRESS_BYTES = 256 << 20


@dataclass(frozen=True, eq=False)
class Slices:
    """A block of whole slices as a DICOM reader has them: `pixels` (n, rows, columns) in
    the file's integer type; slice k's values are `pixels[k].T * slopes[k] + intercepts[k]`
    in float32 arithmetic (the multiply left out where every slope is 1, both where the
    rescale is the identity). It stands for the float32 block (columns, rows, n) that
    `values()` makes. A sink with `write_slices` takes it as it is, and turns, rescales
    and converts it in one pass, without that block (`stream_into`)."""

    pixels: np.ndarray
    slopes: np.ndarray  # float32, one per slice
    intercepts: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        n, rows, columns = self.pixels.shape
        return columns, rows, n

    @property
    def size(self) -> int:
        return int(self.pixels.size)

    @property
    def nbytes(self) -> int:
        """Bytes of the float32 block it stands for."""
        return 4 * self.size

    @property
    def scaled(self) -> bool:
        return not bool((self.slopes == 1).all())

    @property
    def shifted(self) -> bool:
        # x + 0 would turn -0 into 0: the rescale adds only where it is not the identity
        return self.scaled or not bool((self.intercepts == 0).all())

    def values(self) -> np.ndarray:
        """The float32 (columns, rows, n) block (`turn_into`)."""
        block = np.empty(self.shape, np.float32)
        turn_into(self, block)
        return block

    def extremes(self) -> tuple[float, float]:
        """The least and the greatest of `values()`, without making it: each slice's
        extreme pixels rescaled as `values()` rescales them (the float32 rescale is
        monotonic, increasing or decreasing with the slope's sign)."""
        if not self.size:
            return 0.0, 0.0
        flat = self.pixels.reshape(len(self.pixels), -1)
        ends = np.stack([flat.min(axis=1), flat.max(axis=1)]).astype(np.float32)
        if self.scaled:
            ends = ends * self.slopes
        if self.shifted:
            ends = ends + self.intercepts
        return float(ends.min()), float(ends.max())

    def whole_numbers(self) -> bool:
        """Whether every value is a whole number however the pixels read: slopes of 1
        and whole intercepts (pixels are integers)."""
        return not self.scaled and bool((self.intercepts == np.round(self.intercepts)).all())


def _direct(block: Slices, options: Options | None, dtype: np.dtype, sink) -> bool:
    """Whether `block` goes to `sink` as it is (`Slices`): the sink takes slices, no
    declared option changes the values (any other order of float32 arithmetic would
    round differently), and for int16 storage they are whole numbers."""
    if not hasattr(sink, "write_slices"):
        return False
    if options is not None and (options.units == "normalized" or options.scale != 1.0
                                or options.offset != 0.0):
        return False
    return dtype != np.int16 or block.whole_numbers()


def slab_length(plane_voxels: int, length: int) -> int:
    """Slices per block: about `BLOCK_BYTES` of float32 or 1/`BLOCKS_PER_FRAME` of the
    frame, whichever is less; at least one."""
    return max(1, min(length // BLOCKS_PER_FRAME, BLOCK_BYTES // max(4 * plane_voxels, 1)))


@dataclass(frozen=True, eq=False)
class FrameSource:
    """Values of a 3D or 4D dataset, read when streamed.

    `shape` is (X, Y, Z) or (F, X, Y, Z), as the array would be; `blocks(frame)` yields
    the frame's blocks in any order that covers it once, float32, the format's rescale
    applied. `options` (set by `with_options`) are the declared value options still to
    apply, `dtype` the storage dtype they convert to."""

    shape: tuple[int, ...]
    blocks: Callable[[int], Iterator[Block]]
    where: str = ""
    dtype: np.dtype = np.dtype(np.float32)
    options: Options | None = None
    stored: np.dtype = np.dtype(np.float32)  # the file's type (units='normalized')
    #: the memory order of each frame `np.asarray` (`read_all`) makes: "C", or "F" (x
    #: fastest, as DICOM slices are read and as nibabel's arrays are): the blocks then
    #: go in without being turned
    order: str = "C"
    _range: list = field(default_factory=list, repr=False)  # value_range, once known

    @property
    def frames(self) -> int:
        return self.shape[0] if len(self.shape) == 4 else 0

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def itemsize(self) -> int:
        return np.dtype(self.dtype).itemsize

    @property
    def nbytes(self) -> int:
        return self.size * self.itemsize

    @property
    def grid(self) -> tuple[int, int, int]:
        return tuple(self.shape[-3:])  # type: ignore[return-value]

    def with_options(self, options: Options, stored: np.dtype, where: object) -> FrameSource:
        return replace(self, options=options, stored=np.dtype(stored),
                       dtype=STORAGE_DTYPES[options.dtype], where=str(where), _range=[])

    def __array__(self, dtype=None, copy=None):
        values, _ = read_all(self)
        return values if dtype is None else values.astype(dtype)

    def __getitem__(self, key):
        return np.asarray(self)[key]

    def __len__(self) -> int:
        return self.shape[0]

    def value_range(self) -> tuple[float, float]:
        """The finite range of the stored values, streamed without keeping them."""
        if not self._range:
            self._range.append(stream_into(self, NullSink()).value_range)
        return self._range[0]


def array_source(array: np.ndarray, where: object = "") -> FrameSource:
    """Blocks of an array in memory (a caller's, a `.npy` mapped, a SimpleITK view),
    slabs along its slowest spatial axis, each converted to float32 as it is read."""
    frames = array.ndim == 4
    grid = array.shape[-3:]
    # slabs along the axis slowest in memory: each block is then one contiguous run
    axis = int(np.argmax([abs(stride) for stride in array.strides[-3:]]))
    plane = int(np.prod(grid)) // grid[axis]
    step = slab_length(plane, grid[axis])

    def blocks(frame: int) -> Iterator[Block]:
        volume = array[frame] if frames else array
        for start in range(0, grid[axis], step):
            index = [slice(None)] * 3
            index[axis] = slice(start, start + step)
            yield axis, start, np.asarray(volume[tuple(index)], dtype=np.float32)

    return FrameSource(tuple(array.shape), blocks, str(where))


def computed_source(shape: tuple[int, ...], compute: Callable[[], np.ndarray],
                    where: object = "") -> FrameSource:
    """Values computed when first streamed (`compute()`, once: an ROI's signed distance),
    then read as `array_source` reads an array."""
    made: list[FrameSource] = []

    def blocks(frame: int) -> Iterator[Block]:
        if not made:
            made.append(array_source(compute(), where))
        return made[0].blocks(frame)

    return FrameSource(tuple(int(n) for n in shape), blocks, str(where))


def raw_source(array: np.ndarray) -> FrameSource:
    """An array as it is (a `Dataset` made by hand, values already final): streamed in its
    own dtype, no option applied, non-finite values kept."""
    source = array_source(array)
    kept = array.dtype if array.dtype in STORAGE_DTYPES.values() else np.dtype(np.float32)
    return replace(source, dtype=np.dtype(kept))


class Sink(Protocol):
    def write(self, frame: int, axis: int, start: int, block: np.ndarray) -> None:
        """Store `block` (the storage dtype) at slices start.. along `axis` of `frame`."""

    def read_frame(self, frame: int) -> np.ndarray:
        """One whole frame back, float32 (X, Y, Z): only to mend non-finite values."""


class ArraySink:
    """A NumPy array of the storage dtype: what `read_all` fills."""

    def __init__(self, shape: tuple[int, ...], dtype: np.dtype, order: str = "C"):
        if order == "F":  # each frame (X, Y, Z) with x fastest: (F, Z, Y, X) in memory
            self._slices = np.empty((int(np.prod(shape[:-3])), *shape[:-4:-1]), dtype)
            volumes = self._slices.transpose(0, 3, 2, 1)
            self.values = volumes if len(shape) == 4 else volumes[0]
        else:
            self.values = np.empty(shape, dtype)
        self._volumes = self.values if len(shape) == 4 else self.values[None]

    def write(self, frame: int, axis: int, start: int, block: np.ndarray) -> None:
        index = [slice(None)] * 3
        index[axis] = slice(start, start + block.shape[axis])
        self._volumes[frame][tuple(index)] = block

    def write_slices(self, frame: int, start: int, block: Slices) -> None:
        """`block` into place, rescaled there (float32) or in float32 first (float16,
        int16: converted as `values()` would be): slice by slice into an "F" array,
        turned a row at a time into a "C" one."""
        count = block.pixels.shape[0]
        if hasattr(self, "_slices"):
            out = self._slices[frame, start:start + count]
            if out.dtype == np.float32:
                _rescaled(block, block.pixels, np.s_[:, None, None], out)
            else:
                plane = np.empty(out.shape[1:], np.float32)
                for k in range(count):
                    _rescaled(block, block.pixels[k], k, plane)
                    out[k] = plane
            return
        turn_into(block, self._volumes[frame][:, :, start:start + count])

    def read_frame(self, frame: int) -> np.ndarray:
        return self._volumes[frame].astype(np.float32)


def turn_into(block: Slices, out: np.ndarray) -> None:
    """`block`'s values into `out`, a (columns, rows, n) view of any storage dtype: the
    pixels rescaled in float32 as they lie (n, rows, columns), each slice by its own
    slope and intercept, then copied turned and converted in one pass. A row at a time
    (each row turned, rescaled, converted) took 2.5-5.6 times as long (16 slices of
    256x192, 2 of 512x512): NumPy's converting copy is slow where neither side is
    contiguous, and this does its one conversion on contiguous pixels."""
    values = block.pixels.astype(np.float32)
    if block.scaled:
        values *= block.slopes[:, None, None]
    if block.shifted:
        values += block.intercepts[:, None, None]
    np.copyto(out, values.transpose(2, 1, 0), casting="unsafe")


def _rescaled(block: Slices, pixels: np.ndarray, which, out: np.ndarray) -> None:
    """`pixels` (of `block`, slopes and intercepts indexed by `which`) rescaled into
    `out` in float32, the operations of `Slices.values`."""
    if block.scaled:
        np.multiply(pixels, block.slopes[which], out=out, dtype=np.float32)
    else:
        np.copyto(out, pixels)
    if block.shifted:
        np.add(out, block.intercepts[which], out=out)


class NullSink:
    """Keeps nothing: for the statistics of a stream (`FrameSource.value_range`)."""

    keeps = False

    def write(self, frame: int, axis: int, start: int, block: np.ndarray) -> None:
        pass

    def write_slices(self, frame: int, start: int, block: Slices) -> None:
        pass

    def read_frame(self, frame: int) -> np.ndarray:
        raise AssertionError("a NullSink keeps no frame")


@dataclass
class Streamed:
    """What streaming found: the stored values' finite range, whether they hold NaN or
    infinity (only a raw source keeps them), and the warnings to show."""

    value_range: tuple[float, float]
    non_finite: bool = False
    warnings: list[str] = field(default_factory=list)


def read_all(source: FrameSource) -> tuple[np.ndarray, Streamed]:
    """The whole source as one array of its storage dtype, and what streaming found."""
    sink = ArraySink(source.shape, source.dtype, source.order)
    streamed = stream_into(source, sink)
    return sink.values, streamed


@dataclass
class _Tally:
    """What `stream_into` finds while the blocks pass: the finite values as read (NaN's
    fill, the warning's figures) and as stored, the non-finite ones, the frames to mend."""

    lo: float = np.inf
    hi: float = -np.inf
    stored_lo: float = np.inf
    stored_hi: float = -np.inf
    counts: list[int] = field(default_factory=lambda: [0, 0, 0])  # NaN, +inf, -inf
    overflowed: int = 0  # finite values float16 stores as +-inf
    to_mend: list[int] = field(default_factory=list)

    def finite(self, low: float, high: float) -> None:
        self.lo, self.hi = min(self.lo, low), max(self.hi, high)
        self.stored_lo, self.stored_hi = min(self.stored_lo, low), max(self.stored_hi, high)


def stream_into(source: FrameSource, sink) -> Streamed:
    """Steps 1-5 of the module docstring: every block of `source` into `sink`."""
    options = source.options
    tally = _Tally()
    fill = None if options is None or options.outside is None else np.float32(options.outside)
    bar = progress_bytes(source.nbytes, f"reading {_short(source.where)}")
    for frame in range(max(source.frames, 1)):
        for axis, start, block in source.blocks(frame):
            if isinstance(block, Slices):
                if _direct(block, options, source.dtype, sink):
                    low, high = block.extremes()  # integer pixels: finite values
                    if source.dtype != np.int16 or (INT16_RANGE[0] <= low
                                                    and high <= INT16_RANGE[1]):
                        tally.finite(low, high)
                        sink.write_slices(frame, start, block)
                        bar(block.nbytes * source.itemsize // 4)
                        continue
                block = block.values()  # (the int16 range is judged below, as for any block)
            values = block if options is None else _apply(block, options, source.stored)
            # the block's extremes are finite exactly when all its values are (NaN and
            # infinity reach min or max): one pass fewer than np.isfinite(values).all()
            low, high = (float(values.min()), float(values.max())) if values.size else (0, 0)
            whole = bool(np.isfinite(low) and np.isfinite(high))
            if whole:
                if values.size:
                    tally.finite(low, high)
            else:
                values = _non_finite(values, values is block, frame, source, fill, tally)
            converted, over = _converted(values, source.dtype, whole, low, high,
                                         source.where)
            tally.overflowed += over
            sink.write(frame, axis, start, converted)
            bar(block.nbytes * source.itemsize // 4)
    bar(None)
    return _streamed(source, sink, tally, fill)


def _non_finite(values: np.ndarray, shared: bool, frame: int, source: FrameSource, fill,
                tally: _Tally) -> np.ndarray:
    """A block with NaN or infinity: counted, NaN read as `fill` (outside=), its frame
    mended after the last block (`_streamed`); `shared`: the block is the reader's."""
    options = source.options
    finite = np.isfinite(values)
    if shared:
        values = values.copy()  # the reader's block may be a view of its data
    seen = values[finite]
    if seen.size:
        tally.lo, tally.hi = min(tally.lo, float(seen.min())), max(tally.hi, float(seen.max()))
    nan = np.isnan(values)
    tally.counts[0] += int(nan.sum())
    tally.counts[1] += int(np.isposinf(values).sum())
    tally.counts[2] += int(np.isneginf(values).sum())
    if options is not None and fill is not None:
        values[nan] = fill
    if options is not None and not np.isfinite(values).all():
        if frame not in tally.to_mend:
            tally.to_mend.append(frame)
        if source.dtype == np.int16:
            raise DataError(f"{source.where}: error: dtype='int16' stores whole "
                            f"numbers from {INT16_RANGE[0]} to {INT16_RANGE[1]}, "
                            f"but this dataset holds NaN or infinity (outside= "
                            f"sets the value NaN reads as)")
    kept = values[np.isfinite(values)]
    if kept.size:
        tally.stored_lo = min(tally.stored_lo, float(kept.min()))
        tally.stored_hi = max(tally.stored_hi, float(kept.max()))
    return values


def _streamed(source: FrameSource, sink, tally: _Tally, fill) -> Streamed:
    """After the last block: the warnings, the frames with NaN or infinity mended (the
    largest and smallest finite values in place of infinities), the stored range."""
    options = source.options
    total = source.size
    lo, hi = tally.lo, tally.hi
    found = (lo, hi) if lo <= hi else None
    warnings = []
    stored_lo, stored_hi = tally.stored_lo, tally.stored_hi
    counts = tally.counts
    if any(counts) and options is not None:
        text = non_finite_words((counts[0], counts[1], counts[2]), found, total,
                                options.outside)
        if found is None:
            raise DataError(f"{source.where}: error: {text}")
        warnings.append(f"{source.where}: warning: {text}")
        for frame in tally.to_mend if getattr(sink, "keeps", True) else ():
            volume = sink.read_frame(frame)
            volume[np.isnan(volume)] = lo if fill is None else fill
            volume[np.isposinf(volume)] = hi
            volume[np.isneginf(volume)] = lo
            sink.write(frame, 0, 0, to_storage(volume, source.dtype)[0])
        stored_lo, stored_hi = min(stored_lo, lo), max(stored_hi, hi)
    if tally.overflowed:
        warnings.append(overflow_words(source.where, tally.overflowed, total, source.dtype))
    if stored_lo > stored_hi:
        stored_lo = stored_hi = 0.0
    cast = np.dtype(source.dtype).type
    with np.errstate(over="ignore"):
        value_range = (float(cast(stored_lo)), float(cast(stored_hi)))
    return Streamed(value_range, warnings=warnings,
                    non_finite=bool(any(counts) and options is None) or tally.overflowed > 0)


def _converted(values: np.ndarray, dtype: np.dtype, whole: bool, low: float, high: float,
               where: str) -> tuple[np.ndarray, int]:
    """Step 4: the block in the storage dtype, and how many of its finite values it
    stores as infinity (float16 beyond +-65504). For int16, a block of finite values
    within range whose cast compares equal to it holds whole numbers only (the cast is
    needed anyway); any other is judged, and its message worded, by
    `check_whole_numbers`."""
    if dtype != np.int16:
        if dtype == np.float16 and max(abs(low), abs(high)) <= FLOAT16_MAX:
            return values.astype(dtype), 0  # cannot overflow: nothing to count
        return to_storage(values, dtype)
    if whole and INT16_RANGE[0] <= low and high <= INT16_RANGE[1]:
        converted = values.astype(np.int16)
        if np.array_equal(converted, values):
            return converted, 0
    check_whole_numbers(values, where)
    return values.astype(np.int16), 0


#: float16's largest finite value: beyond it (by more than half an ulp) a value is +-inf
FLOAT16_MAX = float(np.finfo(np.float16).max)


def to_storage(values: np.ndarray, dtype) -> tuple[np.ndarray, int]:
    """`values` in the storage `dtype`, and how many finite ones became infinite (float16
    holds +-65504 at most, float32 +-3.4e38): counted, never NumPy's "overflow
    encountered in cast"."""
    target = np.dtype(dtype)
    if target.kind != "f" or values.dtype.kind != "f" or \
            values.dtype.itemsize <= target.itemsize:
        return values.astype(target, copy=False), 0
    with np.errstate(over="ignore"):
        converted = values.astype(target)
    return converted, int(np.count_nonzero(np.isinf(converted) & np.isfinite(values)))


def overflow_words(where: str, count: int, total: int, dtype=np.float16) -> str:
    """The warning for finite values stored as +-inf, beyond the storage type's range."""
    largest = float(np.finfo(dtype).max)
    hint = "; dtype='float32' keeps them" if np.dtype(dtype) == np.float16 else ""
    return (f"{where}: warning: {count:,} of {total:,} values lie beyond "
            f"{np.dtype(dtype).name}'s range (+-{largest:.5g}) and are stored as +-inf "
            f"(dtype='{np.dtype(dtype).name}'){hint}")


def _apply(block: np.ndarray, options: Options, stored: np.dtype) -> np.ndarray:
    """Step 2, as `dataset.apply_value_options` does it to a whole array."""
    values = block
    if options.units == "normalized":
        divisor = {np.dtype(np.int16): 32767.0, np.dtype(np.uint8): 255.0,
                   np.dtype(np.uint16): 65535.0}.get(np.dtype(stored))
        if divisor is not None:
            values = values / np.float32(divisor)
    if options.scale != 1.0 or options.offset != 0.0:
        with np.errstate(over="ignore"):  # what overflows is infinity, counted and said
            values = values * np.float32(options.scale) + np.float32(options.offset)
    return values.astype(np.float32, copy=False)


def _short(where: str) -> str:
    return os.path.basename(where.rstrip("/")) or where


def progress_bytes(total: int, description: str) -> Callable[[int | None], None]:
    """A callback advancing a bar in bytes (with MB/s) on stderr for reads of at least
    `PROGRESS_BYTES`, on a terminal (SHADIE_PROGRESS=1 forces it at any size);
    `callback(None)` closes it."""
    forced = os.environ.get("SHADIE_PROGRESS") == "1"
    if total < PROGRESS_BYTES and not forced:
        return lambda n: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc=description, unit="B", unit_scale=True, unit_divisor=1 << 20,
               leave=False, disable=False if forced else None)

    def advance(n: int | None) -> None:
        if n is None:
            bar.close()
        else:
            bar.update(n)

    return advance


def materialize(dataset):
    """`dataset` with its values read into one array of the storage dtype (a dataset
    whose values are an array already is returned as it is), the warnings added."""
    from .dataset import is_source, with_warnings

    if not is_source(dataset.values):
        return dataset
    values, streamed = read_all(dataset.values)
    return with_warnings(replace(dataset, values=values), *streamed.warnings)


def npy_file_source(path) -> FrameSource | None:
    """A 3D or 4D `.npy` file read a slab at a time with plain reads (a memory map would
    count every page it touched in the process's memory); None for anything else
    (`.npz`, Fortran order, object arrays, a file shorter than its header says), which
    `np.load` reads and judges."""
    from numpy.lib import format as npy

    if str(path).lower().endswith(".npz"):
        return None
    try:
        with open(path, "rb") as f:
            version = npy.read_magic(f)
            header = npy.read_array_header_1_0 if version == (1, 0) else \
                npy.read_array_header_2_0
            shape, fortran, dtype = header(f)
            offset = f.tell()
        size = os.path.getsize(path)
    except (OSError, ValueError, EOFError):
        return None
    if (fortran or len(shape) not in (3, 4) or dtype.hasobject or dtype.fields is not None
            or not (np.issubdtype(dtype, np.number) or dtype.kind == "b") or 0 in shape
            or offset + int(np.prod(shape)) * dtype.itemsize > size):
        return None
    grid = shape[-3:]
    row = int(grid[1] * grid[2])  # voxels of one x-slice: contiguous in C order
    step = slab_length(row, grid[0])
    frame_bytes = int(np.prod(grid)) * dtype.itemsize

    def blocks(frame: int) -> Iterator[Block]:
        with open(path, "rb") as f:
            for start in range(0, grid[0], step):
                n = min(step, grid[0] - start)
                f.seek(offset + frame * frame_bytes + start * row * dtype.itemsize)
                slab = np.fromfile(f, dtype=dtype, count=n * row)
                if slab.size != n * row:
                    raise DataError(f"{path}: error: not a readable NumPy file (it is "
                                    f"shorter than its header says)")
                yield 0, start, slab.reshape(n, grid[1], grid[2]).astype(np.float32)

    return FrameSource(tuple(int(n) for n in shape), blocks, str(path),
                       stored=np.dtype(dtype))


def read_whole(opened: tuple) -> tuple:
    """A reader's `read` from its `open`: the (dataset, stored dtype) pair with the values
    read into one float32 array, as the format gives them."""
    dataset, stored = opened
    return materialize(dataset), stored
