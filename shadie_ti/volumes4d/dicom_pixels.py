"""DICOM pixels (docs/data.md; step 8 of `dicom.py`): each slice's values, from the
offset its header gave (classic uncompressed) or through pydicom's decoders (after a
check of the codestream), rescaled, streamed into the volume in blocks of slices read by
threads (`pixel_source`). Imports numpy and pydicom only.
"""

from __future__ import annotations

import os
import struct
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .dataset import DataError
from .dicom_slices import PixelWarnings, Slice, pydicom_errors, reason_of, why_of
from .stream import FrameSource, Slices, slab_length

#: threads reading pixel data (file reads and NumPy release the GIL; measured in
#: benchmarks/clinical4d.py)
READ_THREADS = max(1, min(8, os.cpu_count() or 1))


#: a block of a series holds at most 1/BLOCK_SHARE of the dataset (as float32) and
#: BLOCK_MAX_BYTES: with the few blocks in flight, a few percent of what the fields store
BLOCK_SHARE = 64


BLOCK_MAX_BYTES = 32 << 20


def _pixel_array(path: Path, force: bool) -> np.ndarray:
    import pydicom
    from pydicom import uid

    try:
        ds = pydicom.dcmread(path, force=force)
        if force and "TransferSyntaxUID" not in ds.file_meta:
            implicit, little = ds.original_encoding
            ds.file_meta.TransferSyntaxUID = (
                uid.ImplicitVRLittleEndian if implicit else
                uid.ExplicitVRLittleEndian if little else uid.ExplicitVRBigEndian)
        syntax = ds.file_meta.get("TransferSyntaxUID")
        if syntax is not None and syntax.is_compressed:
            _check_codestream(ds, syntax, path)
        if syntax == uid.RLELossless and hasattr(ds, "pixel_array_options"):
            # pydicom's own RLE decoder: pylibjpeg-rle's panics on corrupt segments, and
            # a panic prints to stderr before it can be caught
            ds.pixel_array_options(decoding_plugin="pydicom")
        return ds.pixel_array
    except pydicom_errors() as err:
        raise DataError(f"{path}: error: cannot read the pixel data ({why_of(err)})") from None
    except BaseException as err:  # a Rust decoder's panic (pyo3) is no Exception
        if type(err).__name__ != "PanicException":
            raise
        raise DataError(f"{path}: error: cannot read the pixel data (the decoder failed: "
                        f"{reason_of(err)})") from None


#: how the first fragment of each compressed syntax starts: JPEG (and JPEG-LS) with
#: start-of-image, JPEG 2000 with a codestream's SOC and SIZ markers or a JP2 signature box
_CODESTREAM_STARTS = {"JPEG": (b"\xff\xd8",),
                      "JPEG 2000": (b"\xff\x4f\xff\x51", b"\x00\x00\x00\x0cjP  ")}


def _check_codestream(ds, syntax, path: Path) -> None:
    """The first fragment starts as its transfer syntax's codestream does, checked before
    a C decoder is given it (which would print to stderr of data it cannot read)."""
    from pydicom.encaps import generate_fragments

    family = "JPEG 2000" if "2000" in syntax.name else "JPEG" if "JPEG" in syntax.name \
        else None
    if family is None or "PixelData" not in ds:
        return
    try:  # the first item is the Basic Offset Table (often empty), then the fragments
        items = generate_fragments(ds.PixelData)
        next(items, b"")
        first = next(items, b"")
    except (ValueError, TypeError, StopIteration):
        first = b""
    if not first.startswith(_CODESTREAM_STARTS[family]):
        raise DataError(f"{path}: error: cannot read the pixel data (its transfer syntax is "
                        f"{syntax.name}, and its first fragment does not start as a "
                        f"{family} codestream)")


def _memory_pixels(ds, label: Path) -> np.ndarray:
    try:
        return ds.pixel_array
    except pydicom_errors() as err:
        raise DataError(f"{label}: error: cannot read the pixel data ({reason_of(err)})") from None


def _raw_pixels(s: Slice, out: np.ndarray | None = None) -> np.ndarray | None:
    """A classic file's native pixels read straight from where its header said they lie
    (into `out`, rows x columns of its dtype, when given); None when the bytes there are
    not what was expected (pydicom then reads the file and says what is wrong)."""
    offset, explicit, dtype = s.raw  # type: ignore[misc]
    head_bytes = 12 if explicit else 8
    nbytes = s.rows * s.columns * np.dtype(dtype).itemsize
    pixels = np.empty((s.rows, s.columns), dtype) if out is None else out
    try:
        fd = os.open(s.path, os.O_RDONLY)
    except OSError:
        return None
    try:
        head = os.pread(fd, head_bytes, offset)
        if len(head) < head_bytes or struct.unpack("<HH", head[:4]) != (0x7FE0, 0x0010):
            return None
        length = struct.unpack("<I", head[8:12] if explicit else head[4:8])[0]
        if length == 0xFFFFFFFF:
            return None
        if length < nbytes:  # the header's check said so already, unless the file changed
            return None
        # a plain read into the array: no copy, and the GIL is released while it runs
        buffer = memoryview(pixels).cast("B")  # type: ignore[arg-type]
        if os.preadv(fd, [buffer], offset + head_bytes) != nbytes:
            return None
    except OSError:
        return None
    finally:
        os.close(fd)
    return pixels


def _slice_values(s: Slice, force: bool, loaded: dict) -> np.ndarray:
    """One slice as float32 (columns, rows) with its own rescale: pixel_array[row, col]
    lands at [col, row]. A multi-frame file is decoded once (`loaded`) for its frames."""
    if s.empty:
        return np.zeros((s.columns, s.rows), np.float32)
    if s.frame is not None:
        if s.path not in loaded:
            loaded.clear()
            loaded[s.path] = (_pixel_array(s.path, force) if s.dataset is None
                              else _memory_pixels(s.dataset, s.path))
        pixels = loaded[s.path].reshape(-1, *loaded[s.path].shape[-2:])[s.frame]
    elif s.dataset is not None:
        pixels = _memory_pixels(s.dataset, s.path)
    else:
        pixels = _raw_pixels(s) if s.raw is not None else None
        if pixels is None:
            pixels = _pixel_array(s.path, force)
    if pixels.shape != (s.rows, s.columns):
        raise DataError(f"{s.path}: error: pixel data of shape {pixels.shape} for "
                        f"{s.columns}x{s.rows} pixels")
    return pixels.T.astype(np.float32) * np.float32(s.slope) + np.float32(s.intercept)


def pixel_source(frames: list[list[Slice]], shape: tuple[int, ...], where: Path,
                  force: bool, said: list[str] | None = None) -> FrameSource:
    """Step 8: the pixels as a source, a block of consecutive slices at a time. The
    blocks of a series are made by `READ_THREADS` threads, in order, a few ahead; the
    warnings a decoder gives go into `said` (`PixelWarnings`)."""
    grid = shape[-3:]
    step = _block_slices(grid, max(len(frames), 1))
    loaded: dict = {}
    single_file = len({s.path for frame in frames for s in frame}) == 1
    told = said if said is not None else []

    def read(run: list[Slice]):
        with PixelWarnings(told, where):
            return _block(run, grid, force, loaded)

    def blocks(frame: int):
        runs = [frames[frame][k:k + step] for k in range(0, grid[2], step)]
        if single_file or READ_THREADS == 1:
            made = (read(run) for run in runs)
        else:
            pool = ThreadPoolExecutor(READ_THREADS)
            made = _ordered(pool, read, runs, READ_THREADS + 1)
        try:
            for k, block in zip(range(0, grid[2], step), made):
                yield 2, k, block
        finally:
            if not (single_file or READ_THREADS == 1):
                pool.shutdown(cancel_futures=True)

    return FrameSource(tuple(shape), blocks, str(where), order="F")


def _block_slices(grid: tuple[int, ...], frames: int) -> int:
    """Slices per block: `slab_length`'s, or more for a 4D series, up to 1/BLOCK_SHARE of
    the whole dataset as float32 and BLOCK_MAX_BYTES. Each block's slices lie a frame's
    depth apart in the (frame, i, j, k) layout, so a run of k written is a block long:
    runs of 2 slices (512x512) cost about 13 ns a voxel to write, runs of 24 about 2.5."""
    plane = grid[0] * grid[1]
    share = min(4 * frames * plane * grid[2] // BLOCK_SHARE, BLOCK_MAX_BYTES) // (4 * plane)
    return max(slab_length(plane, grid[2]), min(share, grid[2]))


def _ordered(pool, work, items, ahead: int):
    """`map(work, items)` on `pool`, in order, with at most `ahead` items in flight."""
    pending: deque = deque()
    for item in items:
        pending.append(pool.submit(work, item))
        if len(pending) >= ahead:
            yield pending.popleft().result()
    while pending:
        yield pending.popleft().result()


def _block(run: list[Slice], grid: tuple[int, ...], force: bool, loaded: dict
           ) -> np.ndarray | Slices:
    """Consecutive slices as one block (columns, rows, len(run)), each with its own
    rescale. Native pixels of one type are read into one stack, handed on as they are
    (`stream.Slices`: the sink turns and rescales them); anything else (compressed,
    multi-frame, in memory, not where its header said) is read a slice at a time into a
    float32 block, the arithmetic that of `Slices.values`."""
    slopes = np.array([s.slope for s in run], np.float32)
    intercepts = np.array([s.intercept for s in run], np.float32)
    dtypes = {s.raw[2] for s in run if s.raw is not None}
    if len(dtypes) == 1 and all(s.raw is not None for s in run):
        stack = np.empty((len(run), grid[1], grid[0]), dtypes.pop())
        if all(_raw_pixels(s, stack[k]) is not None for k, s in enumerate(run)):
            return Slices(stack, slopes, intercepts)
    block = np.empty((grid[0], grid[1], len(run)), np.float32)
    for k, s in enumerate(run):
        block[:, :, k] = _slice_values(s, force, loaded)
    return block
