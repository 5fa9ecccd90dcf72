"""The one `Dataset` type every reader returns, the declaration options, and what
every reader shares: the memory check before allocating, and the progress bar."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple, TypeVar

import numpy as np

from ..errors import DataError as DataError  # errors.py: one line, the file and the problem

T = TypeVar("T")




class _Nowhere(NamedTuple):
    """A `DataWarning`'s place: no shader line (`render` shows the header alone)."""

    file: str = ""
    line: int = 0
    col: int = 0
    end_line: int = 0
    end_col: int = 0


@dataclass(frozen=True)
class DataWarning:
    """Data that loads, and what was assumed or changed to load it (docs/rendering.md).

    Readers put the texts, `PATH: warning: ...`, in `Dataset.metadata["warnings"]`;
    `runtime.load` adds them to `Shader.warnings` as these, which have what the
    compiler's `Diagnostic` has for `render_all` (header, severity, code, span, notes),
    so the CLI prints both alike: one line here, as no shader line is shown."""

    message: str
    code: str = "data"
    severity: str = "warning"
    notes: tuple[str, ...] = ()
    span: _Nowhere = _Nowhere()

    @property
    def header(self) -> str:
        return self.message

    def to_json(self) -> dict:
        return {"code": self.code, "severity": self.severity, "message": self.message,
                "file": "", "line": 0, "col": 0, "end_line": 0, "end_col": 0, "notes": []}


def warnings_of(dataset: Dataset) -> list[str]:
    """The reader's warnings about `dataset` (`PATH: warning: ...`), oldest first."""
    return list(dataset.metadata.get("warnings", ()))


def with_warnings(dataset: Dataset, *texts: str) -> Dataset:
    """`dataset` with `texts` added to its warnings (a new metadata dict: the old one may
    be shared with another Dataset made by `replace`)."""
    if not texts:
        return dataset
    return replace(dataset, metadata={**dataset.metadata,
                                      "warnings": [*warnings_of(dataset), *texts]})


@dataclass(frozen=True)
class Dataset:
    """Values on a regular grid, with where the grid lies in patient space.

    `values` is float32 (or float16, int16 with `dtype=`), or for a volume read with
    `stream=True` a `stream.FrameSource` (shape, dtype, nbytes; read when streamed,
    `np.asarray` reads it all):
    - volumes: (X, Y, Z), 4D: (F, X, Y, Z), index axes i, j, k = scene x, y, z;
    - tables: (N,) or (N, 4) for 1D, (U, V) or (U, V, 4) for 2D (u along an
      image's columns, v along its rows from the top).
    `affine` maps voxel indices (i, j, k, 1) to patient millimetres; None for data
    without geometry (`.npy`, images), which then has unit spacing.
    """

    #: an ndarray, or a `stream.FrameSource` standing in for one (shape, dtype, nbytes,
    #: `np.asarray`): typed Any, as NumPy's stubs know no array-like that is not one
    values: Any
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
        if is_source(self.values):  # streamed, not kept: `stream.FrameSource`
            return self.values.value_range()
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
    """The dataset options of docs/language.md, as declared (all optional)."""

    scale: float = 1.0
    offset: float = 0.0
    units: str = "raw"
    outside: float | None = None
    dtype: str = "float32"
    prefilter: bool = False
    periodic: bool = True
    #: DICOM: a series' UID, number or description (a folder that holds several)
    series: str | int | None = None
    #: DICOM: the modality to read from a folder that holds several ('CT', 'RTDOSE', ...)
    modality: str | None = None
    #: an RT Structure Set's ROI, by name: its signed distance in mm (`mask`: 0/1, or
    #: 'fraction': the share of each voxel inside)
    roi: str | None = None
    mask: bool | str = False
    #: with `roi` and no image the structures reference: the grid's spacing, mm
    spacing: float | None = None
    #: DICOM SEG: the segment to read, by number or label (0/1, or the fraction, inside)
    segment: str | int | None = None
    #: the declared kind (data3d, data4d, ...), set by `read_dataset`: a folder of several
    #: series is the phases of a data4d
    kind: str = ""

    @classmethod
    def from_declaration(cls, options: dict) -> Options:
        return cls(**options)


def is_source(values: object) -> bool:
    """Whether `values` are still to be read (a `stream.FrameSource`), not an array."""
    return hasattr(values, "with_options")


def apply_value_options(dataset: Dataset, options: Options, stored_dtype: np.dtype,
                        where: object = "") -> Dataset:
    """value = stored * scale + offset, after `units='normalized'` (int16 -> [-1, 1],
    uint8 -> [0, 1], as CUDA textures did), in the requested dtype; NaN and infinite
    values replaced as `finite_values` says (`where` names the file in its warning).
    Values still to be read (a `stream.FrameSource`) get the options to apply as they
    stream, block by block."""
    if is_source(dataset.values):
        return replace(dataset, values=dataset.values.with_options(
            options, stored_dtype, where or dataset.source))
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
    values, warning = finite_values(values, options.outside, where or dataset.source)
    dtype = STORAGE_DTYPES[options.dtype]
    if dtype == np.int16:
        check_whole_numbers(values, where or dataset.source)
    dataset = replace(dataset, values=np.ascontiguousarray(values, dtype=dtype))
    return with_warnings(dataset, warning) if warning else dataset


#: the `dtype=` choices: what a voxel is stored as (docs/data.md, "Storage types")
STORAGE_DTYPES: dict[str, np.dtype] = {"float32": np.dtype(np.float32),
                                       "float16": np.dtype(np.float16),
                                       "int16": np.dtype(np.int16)}
INT16_RANGE = (-32768, 32767)


def check_whole_numbers(values: np.ndarray, where: object) -> None:
    """Raise `DataError` unless every value is a whole number int16 holds exactly (the
    values after scale, offset and the format's rescale, NaN already replaced)."""
    lo, hi = INT16_RANGE
    for slab in _slabs(values):
        bad = (slab != np.round(slab)) | (slab < lo) | (slab > hi)
        if bad.any():
            first = float(slab[bad].flat[0])
            raise DataError(f"{where}: error: dtype='int16' stores whole numbers from {lo} "
                            f"to {hi}, but this dataset holds {first:g}: use "
                            f"dtype='float32' or 'float16'")


def _slabs(values: np.ndarray):
    """`values` a slab at a time (along the first axis): the checks below then make
    temporaries of one slab, not of the whole volume."""
    return values if values.ndim > 1 else values[None]


def non_finite_counts(values: np.ndarray) -> tuple[int, int, int]:
    """How many values are NaN, +inf and -inf."""
    nan = pos = neg = 0
    for slab in _slabs(values):
        if np.isfinite(slab).all():
            continue
        nan += int(np.isnan(slab).sum())
        pos += int(np.isposinf(slab).sum())
        neg += int(np.isneginf(slab).sum())
    return nan, pos, neg


def finite_range(values: np.ndarray) -> tuple[float, float] | None:
    """The lowest and highest finite value; None when there is none."""
    lo, hi = np.inf, -np.inf
    for slab in _slabs(values):
        finite = slab[np.isfinite(slab)]
        if finite.size:
            lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
    return (lo, hi) if lo <= hi else None


def non_finite_text(values: np.ndarray, outside: float | None,
                    counts: tuple[int, int, int] | None = None) -> str | None:
    """What `finite_values` does to `values`, in words (None: nothing to do)."""
    counts = non_finite_counts(values) if counts is None else counts
    if not any(counts):
        return None
    return non_finite_words(counts, finite_range(values), int(np.prod(values.shape)), outside)


def non_finite_words(counts: tuple[int, int, int], found: tuple[float, float] | None,
                     total: int, outside: float | None) -> str:
    """`non_finite_text` from the counts (NaN, +inf, -inf), the finite range (None: no
    finite value) and the number of values (`stream.stream_into` counts as it reads)."""
    nan, pos, neg = counts
    if found is None:
        return f"all {total} values are NaN or infinite: nothing to show"
    lo, hi = found
    what = [f"{nan} NaN"] if nan else []
    what += [f"{pos} +inf"] if pos else []
    what += [f"{neg} -inf"] if neg else []
    fill = lo if outside is None else float(outside)
    becomes = [f"NaN reads as the outside value, {fill:g}"
               + (" (the lowest finite value; outside= sets another)" if outside is None
                  else "")] if nan else []
    becomes += [f"+inf as the highest finite value, {hi:g}"] if pos else []
    becomes += [f"-inf as the lowest, {lo:g}"] if neg else []
    return (f"{nan + pos + neg} of {total} values are not finite ({', '.join(what)}); "
            + ", ".join(becomes))


def finite_values(values: np.ndarray, outside: float | None, where: object
                  ) -> tuple[np.ndarray, str | None]:
    """`values` without NaN or infinity, and the warning saying what became of them.

    NaN marks "no value here" (a masked map's background, a failed fit): it reads as
    the dataset's `outside` value, the value of points outside the grid (default the
    lowest finite value). Left in, one NaN would spread to every interpolated sample
    near it, and with `prefilter=True` to whole lines of the volume. +inf and -inf
    read as the highest and lowest finite value. Nothing but NaN and infinity: an
    error, as there is no value to show."""
    counts = non_finite_counts(values)
    if not any(counts):
        return values, None
    found = finite_range(values)
    text = non_finite_text(values, outside, counts)
    if found is None:
        raise DataError(f"{where}: error: {text}")
    lo, hi = found
    values = np.array(values, dtype=np.float32)  # a copy: the reader's may be shared
    for slab in _slabs(values):
        slab[np.isnan(slab)] = lo if outside is None else outside
        slab[np.isposinf(slab)] = hi
        slab[np.isneginf(slab)] = lo
    return values, f"{where}: warning: {text}"


def check_not_empty(where: object, shape: tuple[int, ...]) -> None:
    """Raise `DataError` for a shape with an axis of length 0 (no value to show)."""
    if 0 in tuple(shape):
        raise DataError(f"{where}: error: an empty array of shape "
                        f"{'x'.join(map(str, shape))}: a dataset needs at least one value "
                        f"along every axis")


def available_memory() -> int:
    """Bytes of memory this process can still use: MemAvailable, or the cgroup limit."""
    candidates = []
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    candidates.append(int(line.split()[1]) * 1024)
    except OSError:
        pass
    for limit_file in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(limit_file, encoding="ascii") as f:
                text = f.read().strip()
        except OSError:
            continue
        if text.isdigit() and int(text) < 1 << 60:
            candidates.append(int(text))
    if not candidates:
        try:
            candidates.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError):
            return 1 << 62
    return min(candidates)


def format_bytes(n: float) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError


def check_memory(path: object, shape: tuple[int, ...], dtype: str = "float32",
                 available: int | None = None) -> int:
    """Raise `DataError` before allocating when `shape` in `dtype` does not fit.

    Readers call this with the shape they are about to read, before reading it. The
    estimate is the field of the chosen dtype: values stream into it a block at a time
    (`stream.py`); the message names both figures and the float16 hint.
    """
    itemsize = STORAGE_DTYPES.get(dtype, np.dtype(np.float32)).itemsize
    needed = int(np.prod(shape, dtype=np.float64)) * itemsize
    have = available_memory() if available is None else available
    if needed > have:
        hint = " (dtype='float16' keeps it in half the memory)" if dtype == "float32" else ""
        raise DataError(f"{path}: error: {'x'.join(map(str, shape))} as {dtype} needs about "
                        f"{format_bytes(needed)}, but only {format_bytes(have)} is available"
                        f"{hint}")
    return needed


def progress(items: Iterable[T], total: int, description: str) -> Iterator[T]:
    """A progress bar on stderr for long reads (many slices), silent when stderr is not
    a terminal unless SHADIE_PROGRESS=1."""
    forced = os.environ.get("SHADIE_PROGRESS") == "1"
    if total < 50 and not forced:
        yield from items
        return
    from tqdm import tqdm

    yield from tqdm(items, total=total, desc=description, unit="slice", leave=False,
                    disable=False if forced else None)


def grid_text(data: Dataset) -> str:
    """A dataset's grid in messages and summaries: '32x24x16', frames, RGBA."""
    text = "x".join(map(str, data.grid_shape))
    if data.frames:
        text += f", {data.frames} frames"
    return text + (" RGBA" if data.rgba else "")


def extent_text(data: Dataset) -> str:
    """A 3D dataset's spacing and extent in mm ('' for tables and images)."""
    if data.dims != 3:
        return ""
    spacing = " x ".join(f"{s:g}" for s in data.spacing[:3])
    extent = " x ".join(f"{n * s:g}" for n, s in zip(data.grid_shape, data.spacing[:3]))
    where = "" if data.affine is not None else " (no geometry)"
    return f"{spacing} / {extent}{where}"
