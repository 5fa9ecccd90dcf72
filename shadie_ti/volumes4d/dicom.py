"""DICOM volumes (docs/data.md): series folders of classic slices (CT, MR, PET; 3D, or 4D
when a series has several temporal positions), RT Dose files, enhanced multi-frame
CT/MR files, and a single classic slice (a one-slice volume).

Both readers run one pipeline (`read_datasets` runs steps 2-8 on pydicom datasets in
memory, their pixels taken from each dataset instead of its file):

1. find the files: the regular files of the folder (not its subfolders, not hidden
   ones) whose bytes 128:132 are b"DICM"; others are skipped silently.
2. read headers only: a classic uncompressed slice by `dicom_header.read_header` (a strict
   reader of the common case, which leaves every other file to pydicom), else pydicom
   (`stop_before_pixels`): a DICM file pydicom cannot read, whose
   header stops short, or whose pixel data is shorter than its header says, is an
   error naming it; objects that are not images (RT Structure Set, RT Plan, SR, SEG,
   DICOMDIR) are skipped.
3. turn every image into slices: a classic file is one slice; an enhanced file one
   slice per frame (PerFrame/SharedFunctionalGroupsSequence: PlanePosition,
   PlaneOrientation, PixelMeasures, PixelValueTransformation, FrameContent); an RT
   Dose one slice per GridFrameOffsetVector entry, scaled by DoseGridScaling.
4. group by SeriesInstanceUID; `series='...'` picks one when a folder has several.
5. check the slices share size, orientation and pixel spacing.
6. split into frames when positions repeat: by TemporalPositionIdentifier (enhanced:
   TemporalPositionIndex), else TriggerTime, else AcquisitionNumber, the first that
   leaves each frame with one slice per position; frames ordered by that key.
7. sort each frame by position along the normal cross(row, column direction), never
   by file name; check for missing slices, uneven spacing and positions off a line,
   and that every frame lies on the grid of the first.
8. check memory for the final shape; the pixels are read as they stream (`stream.py`),
   slice by slice (several files at once, by threads), each with its own
   RescaleSlope/RescaleIntercept (or DoseGridScaling); a classic uncompressed file's
   pixels straight from the offset its header gave, without parsing it again.

Voxel [i, j, k] is column i, row j, slice k, so pixel_array[row, col] lands at
values[col, row, k]. The affine's columns: row direction * column spacing, column
direction * row spacing, the step between consecutive slice positions, and the
position of slice 0 (patient LPS millimetres).

Thresholds, chosen to pass the rounding real scanners write (positions with two
decimals) and to catch what would misplace anatomy:
- positions closer than POSITION_TOLERANCE_MM along the normal are the same position;
- a step over GAP_FACTOR x the (lower) median step is a missing slice;
- a step more than UNEVEN_RELATIVE of the median and more than UNEVEN_ABSOLUTE_MM off
  it is uneven spacing, as is any slice more than DRIFT_FRACTION of a step away from
  the uniform grid through the first and last slice;
- direction cosines may differ by ORIENTATION_TOLERANCE, pixel spacings by
  SPACING_TOLERANCE (relative), slice positions may leave the line through the first
  and last by LATERAL_FRACTION of the smallest pixel spacing.

Imports numpy and pydicom only; knows nothing of shaders or Taichi.
"""

from __future__ import annotations

import functools
import os
import struct
import threading
import warnings as _warnings
import zlib
from collections import deque
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from itertools import islice
from pathlib import Path
from typing import overload

import numpy as np

from .dataset import DataError, Dataset, Options, check_memory
from .dicom_header import PastTheEnd
from .dicom_header import read_header as read_fast_header
from .phases import PHASE_KEYS, Phase, describe, description_percent, order
from .stream import FrameSource, Slices, read_whole, slab_length

POSITION_TOLERANCE_MM = 1e-3
GAP_FACTOR = 1.5
UNEVEN_RELATIVE = 0.02
UNEVEN_ABSOLUTE_MM = 0.02
DRIFT_FRACTION = 0.1
ORIENTATION_TOLERANCE = 1e-3
SPACING_TOLERANCE = 1e-3
LATERAL_FRACTION = 0.1
SNIFF_FILES = 16  # a folder is DICOM when one of its first files is

TEMPORAL_KEYS = ("TemporalPositionIdentifier", "TemporalPositionIndex", "TriggerTime",
                 "AcquisitionNumber")
RT_DOSE_STORAGE = "1.2.840.10008.5.1.4.1.1.481.2"
SEGMENTATION_STORAGE = "1.2.840.10008.5.1.4.1.1.66.4"
IMPLICIT_VR_LE = "1.2.840.10008.1.2"
#: uncompressed little-endian transfer syntaxes, whose pixels are read straight
NATIVE_LITTLE_ENDIAN = (IMPLICIT_VR_LE, "1.2.840.10008.1.2.1")
#: threads reading pixel data (file reads and NumPy release the GIL; measured in
#: benchmarks/clinical4d.py)
READ_THREADS = max(1, min(8, os.cpu_count() or 1))
#: a block of a series holds at most 1/BLOCK_SHARE of the dataset (as float32) and
#: BLOCK_MAX_BYTES: with the few blocks in flight, a few percent of what the fields store
BLOCK_SHARE = 64
BLOCK_MAX_BYTES = 32 << 20
# what SimpleITK (GDCM) takes for the geometry an image lacks, and how warnings say it
ASSUMED = {"PixelSpacing": ((1.0, 1.0), "1 x 1 mm pixels"),
           "ImageOrientationPatient": ((1.0, 0.0, 0.0, 0.0, 1.0, 0.0),
                                       "the axial orientation 1\\0\\0\\0\\1\\0"),
           "ImagePositionPatient": ((0.0, 0.0, 0.0), "(0, 0, 0)")}


def _pydicom_errors() -> tuple[type[BaseException], ...]:
    from pydicom.errors import BytesLengthException, InvalidDicomError

    # RecursionError (sequences nested thousands deep) is a RuntimeError; MemoryError an
    # element length pydicom tries to allocate; zlib.error a deflated stream that is not
    return (InvalidDicomError, BytesLengthException, OSError, EOFError, ValueError, TypeError,
            KeyError, AttributeError, IndexError, RuntimeError, NotImplementedError, struct.error,
            MemoryError, OverflowError, zlib.error, StopIteration)


class _Caught:
    """pydicom's and NumPy's warnings while a file is read, kept (their first lines) to be
    reported as ours (`PATH: warning: pydicom: ...`, counted over a series) instead of
    reaching stderr. Used in the thread that reads headers; pixel reads in worker
    threads are guarded by the checks made before them (rescale range, lengths)."""

    def __init__(self):
        self.messages: list[str] = []

    def __enter__(self):
        self._context = _warnings.catch_warnings(record=True)
        self._caught = self._context.__enter__()
        _warnings.simplefilter("always")
        return self

    def __exit__(self, *exc):
        self._context.__exit__(*exc)
        for w in self._caught:
            text = (str(w.message).strip().splitlines() or [w.category.__name__])[0]
            self.messages.append(text[:200])
        return False


#: the list a thread's pixel reads put warnings in (`_pixel_warnings`)
_SINK = threading.local()
_HOOK = threading.Lock()
_hooked: list[bool] = []


def _hook_warnings() -> None:
    """Once per process: warnings raised in a thread that reads pixels for us go to that
    read's list, not to stderr (`warnings.catch_warnings` is not thread-safe; this is);
    every pydicom warning reaches the hook, not only the first from each line."""
    with _HOOK:
        if _hooked:
            return
        shown = _warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            sink = getattr(_SINK, "sink", None)
            if sink is None:
                return shown(message, category, filename, lineno, file, line)
            sink.append((str(message).strip().splitlines() or [category.__name__])[0][:200])
            return None

        _warnings.showwarning = show
        _warnings.filterwarnings("always", module="pydicom")
        _hooked.append(True)


class _PixelWarnings:
    """While a thread reads a block of pixels, the warnings pydicom (or NumPy) gives go,
    once each, into `said` (the dataset's warnings, which `shadie info` and
    `Shader.warnings` report after the read) as `PATH: warning: pydicom: ...`."""

    def __init__(self, said: list[str], where: Path):
        self.said, self.where = said, where
        _hook_warnings()

    def __enter__(self):
        _SINK.sink = []
        return self

    def __exit__(self, *exc):
        for message in _SINK.sink:
            text = f"{self.where}: warning: pydicom: {message}"
            if text not in self.said:
                self.said.append(text)
        _SINK.sink = None
        return False


def _reason(err: BaseException) -> str:
    """An exception's message on one line (a decoder's several reasons joined by '; ')."""
    lines = [line.strip() for line in str(err).strip().splitlines() if line.strip()]
    text = "; ".join(lines)
    return (text[:297] + "...") if len(text) > 300 else text or type(err).__name__


def _why(err: BaseException) -> str:
    """`_reason`, said plainly for the errors that are not pydicom's own words."""
    if isinstance(err, RecursionError):
        return "sequences nested too deep to read"
    if isinstance(err, MemoryError):
        return "an element too large to read into memory"
    if isinstance(err, zlib.error):
        return f"its deflated data set does not inflate: {_reason(err)}"
    return _reason(err)


def has_preamble(path: Path) -> bool:
    """Whether bytes 128:132 of the file are b"DICM" (the DICOM Part 10 preamble)."""
    try:
        with open(path, "rb") as f:
            head = f.read(132)
    except OSError:
        return False
    return head[128:132] == b"DICM"


@dataclass(frozen=True)
class _Slice:
    """One 2D image: a classic file, or one frame of a multi-frame file."""

    path: Path
    frame: int | None  # frame of a multi-frame file (0-based); None for a classic file
    rows: int
    columns: int
    orientation: np.ndarray  # (6,) ImageOrientationPatient
    position: np.ndarray  # (3,) ImagePositionPatient, mm
    pixel_spacing: tuple[float, float]  # (between rows, between columns), mm
    thickness: float | None
    slope: float
    intercept: float
    temporal: dict[str, float] = field(default_factory=dict)
    #: the geometry attributes the image lacks, whose SimpleITK defaults it was given
    #: (`ASSUMED`); "per-frame positions" for frames stacked as SimpleITK stacks them
    assumed: frozenset[str] = frozenset()
    instance: float | None = None  # InstanceNumber: the order of slices without positions
    between: float | None = None  # SpacingBetweenSlices
    #: the pydicom dataset itself, for datasets given in memory (`read_datasets`); the
    #: pixels of a file are read from `path`
    dataset: object = field(default=None, compare=False, repr=False)
    #: where a classic file's native pixels lie: (offset of the Pixel Data element,
    #: explicit VR, dtype), so they are read without parsing the header again; None
    #: for anything else (compressed, big endian, multi-frame), which pydicom decodes
    raw: tuple[int, bool, str] | None = None
    #: a DICOM SEG frame's ReferencedSegmentNumber (None for any other image)
    segment: int | None = None
    #: a slice a segmentation leaves out (no voxel of the segment there): zeros
    empty: bool = False

    @property
    def name(self) -> str:
        return self.path.name if self.frame is None else f"{self.path.name} frame {self.frame + 1}"


@dataclass(frozen=True)
class _Image:
    """One image file's header: which series it belongs to and its slices."""

    path: Path
    series_uid: str
    sop_uid: str
    modality: str
    description: str
    multi_frame: bool
    slices: list[_Slice]
    stored: np.dtype
    units: str
    metadata: dict
    warnings: tuple[str, ...] = ()
    series_number: int | None = None
    #: the attributes that order phases (`phases.PHASE_KEYS`) the header has
    phase: dict = field(default_factory=dict)


# 1-2. files and headers ---------------------------------------------------------------


def _folder_files(folder: Path) -> list[Path]:
    try:
        entries = sorted(e.path for e in os.scandir(folder)
                         if not e.name.startswith(".") and e.is_file())
    except OSError as err:
        raise DataError(f"{folder}: error: cannot list the folder ({_reason(err)})") from None
    return [Path(p) for p in entries]


def _read_header(path: Path, force: bool = False) -> _Image | None:
    """The image in the file at `path`, or None for a DICOM object that is no image."""
    import pydicom
    from pydicom.errors import BytesLengthException

    if not force:
        try:
            header = read_fast_header(path)  # None: pydicom reads the file, and judges it
        except PastTheEnd as err:
            raise DataError(f"{path}: error: not a readable DICOM file, perhaps truncated "
                            f"({err})") from None
        if header is not None:
            return _interpret_header(header, path, force, header.size, header.pixel_offset)
    caught = _Caught()
    try:
        size = path.stat().st_size
        with caught, open(path, "rb") as f:
            ds = pydicom.dcmread(f, stop_before_pixels=True, force=force)
            pixel_offset = f.tell()  # pydicom stops in front of the Pixel Data tag
    except _pydicom_errors() as err:
        raise DataError(f"{path}: error: not a readable DICOM file, perhaps truncated "
                        f"({_why(err)})") from None
    try:
        with caught:
            image = _interpret_header(ds, path, force, size, pixel_offset)
        if image is not None and caught.messages:
            image = replace(image, warnings=image.warnings + tuple(
                f"{path}: warning: pydicom: {m}" for m in dict.fromkeys(caught.messages)))
        return image
    except (BytesLengthException, struct.error, UnicodeDecodeError) as err:
        # pydicom converts values when they are first used: a value cut short fails here
        raise DataError(f"{path}: error: not a readable DICOM file, perhaps truncated "
                        f"({_reason(err)})") from None
    except _pydicom_errors() as err:  # a value of the wrong form (a VR pydicom rejects)
        raise DataError(f"{path}: error: cannot interpret the DICOM header "
                        f"({type(err).__name__}: {_reason(err)})") from None


def _interpret_header(ds, path: Path, force: bool, size: int | None, pixel_offset: int
                      ) -> _Image | None:
    meta = getattr(ds, "file_meta", None)
    syntax = meta.get("TransferSyntaxUID") if meta is not None else None
    sop_class = ds.get("SOPClassUID")
    if sop_class is None and meta is not None:  # a DICOMDIR names its class in the meta only
        sop_class = meta.get("MediaStorageSOPClassUID")
    if sop_class is None or (syntax is None and not force):
        missing = "SOPClassUID" if sop_class is None else "TransferSyntaxUID"
        raise DataError(f"{path}: error: not a readable DICOM file, perhaps truncated (its "
                        f"header has no {missing})")
    sop_class = _uid(str(sop_class))
    declared = str(meta.get("MediaStorageSOPClassUID", "")) if meta is not None else ""
    if declared != sop_class and declared.startswith(sop_class):  # cut inside the UID
        raise DataError(f"{path}: error: not a readable DICOM file, perhaps truncated (its "
                        f"SOPClassUID stops at {sop_class!r})")
    is_dose = sop_class == RT_DOSE_STORAGE or ds.get("Modality") == "RTDOSE"
    is_seg = sop_class == SEGMENTATION_STORAGE
    if not (is_dose or is_seg or "Image Storage" in sop_class.name
            or ("Rows" in ds and "ImagePositionPatient" in ds)):
        return None
    for keyword in ("Rows", "Columns", "BitsAllocated"):
        if ds.get(keyword) in (None, ""):
            raise DataError(f"{path}: error: truncated or incomplete DICOM image: no {keyword}")
    rows, columns = _integer(ds, "Rows", path, 0), _integer(ds, "Columns", path, 0)
    frames = _integer(ds, "NumberOfFrames", path, default=1)
    samples = _integer(ds, "SamplesPerPixel", path, default=1)
    bits = _integer(ds, "BitsAllocated", path, 0)
    if min(rows, columns, frames) < 1 or bits not in (1, 8, 16, 32):
        raise DataError(f"{path}: error: an image of {columns}x{rows} pixels, {frames} frames, "
                        f"{bits} bits allocated")
    photometric = str(ds.get("PhotometricInterpretation", "") or "").strip().upper()
    if samples != 1 or photometric in ("PALETTE COLOR", "RGB") or photometric.startswith("YBR"):
        what = f"{samples} samples per pixel" if samples != 1 else photometric
        raise DataError(f"{path}: error: colour images ({what}) cannot be a volume")
    if syntax is not None:
        _check_transfer_syntax(_uid(str(syntax)), path)
    implicit = _implicit(ds, syntax)
    if size is not None and syntax is not None and not _uid(str(syntax)).is_compressed \
            and not _uid(str(syntax)).is_deflated:  # a deflated file's offsets are not its own
        needed = (rows * columns * frames * bits + 7) // 8
        tag_bytes = 8 if implicit else 12
        if pixel_offset + tag_bytes + needed > size:
            raise DataError(f"{path}: error: truncated DICOM file: {size} bytes, but its "
                            f"{columns}x{rows}x{frames} pixels need "
                            f"{needed} after a {pixel_offset}-byte header")
    longer = None
    if size is not None and syntax is not None and not _uid(str(syntax)).is_deflated:
        longer = _check_pixel_length(path, pixel_offset, size, implicit,
                                     _uid(str(syntax)).is_little_endian,
                                     None if _uid(str(syntax)).is_compressed else
                                     (rows * columns * frames * bits + 7) // 8)
    if frames > 1:  # before a slice is made per frame (NumberOfFrames 99999999)
        check_memory(path, (columns, rows, frames), "float32")
    representation = _integer(ds, "PixelRepresentation", path, default=0)
    if representation not in (0, 1):
        raise DataError(f"{path}: error: PixelRepresentation {representation}: DICOM allows 0 "
                        f"(unsigned) or 1 (signed)")
    signed = representation == 1
    bits_stored = _integer(ds, "BitsStored", path, default=bits)
    if not 1 <= bits_stored <= bits:
        raise DataError(f"{path}: error: BitsStored {bits_stored} with {bits} bits allocated")
    stored = np.dtype(f"{'i' if signed else 'u'}{max(bits // 8, 1)}")
    modality = str(ds.get("Modality", "") or "")
    warnings: list[str] = [longer] if longer else []
    if is_dose:
        slices = _dose_slices(ds, path, frames)
        units = {"GY": "Gy", "RELATIVE": "relative"}.get(str(ds.get("DoseUnits", "")).upper(), "")
    elif "PerFrameFunctionalGroupsSequence" in ds:
        slices, warning = _enhanced_slices(ds, path, frames)
        warnings += [warning] if warning else []
        units = "HU" if modality == "CT" else ""
        if is_seg:
            slices, units = _segment_frames(ds, path, slices), ""
    elif frames > 1:
        slices, warning = _stacked_frames(ds, path, frames, "Enhanced" in sop_class.name)
        warnings.append(warning)
        units = "HU" if modality == "CT" else ""
    else:
        slices = [_classic_slice(ds, path)]
        units = "HU" if modality == "CT" else ""
        if size is not None and str(syntax) in NATIVE_LITTLE_ENDIAN and not force and \
                bits_stored == bits and bits in (8, 16, 32):
            kind = f"<{'i' if signed else 'u'}"
            slices = [replace(slices[0], raw=(pixel_offset, not implicit, f"{kind}{bits // 8}"))]
    slices = _checked_rescale(slices, path, bits_stored, signed, photometric)
    series_uid = str(ds.get("SeriesInstanceUID", "") or "")  # none: a series of its own
    if is_seg:
        segments = {int(item.SegmentNumber): str(item.get("SegmentLabel", "") or "")
                    for item in ds.get("SegmentSequence", []) if "SegmentNumber" in item}
    metadata = {"modality": modality, "series_uid": series_uid,
                "series_description": str(ds.get("SeriesDescription", "") or ""),
                "frame_of_reference_uid": str(ds.get("FrameOfReferenceUID", "") or ""),
                "patient_position": str(ds.get("PatientPosition", "") or ""),
                "sop_class": sop_class.name,
                **({"segments": segments} if is_seg else {})}
    number = _number(ds, "SeriesNumber", path, None)
    phase = {key: value for key in PHASE_KEYS
             if (value := _number(ds, key, path, None)) is not None}
    return _Image(path=path, series_uid=series_uid,
                  sop_uid=str(ds.get("SOPInstanceUID", "") or ""), modality=modality,
                  description=metadata["series_description"],
                  multi_frame=is_dose or frames > 1 or "PerFrameFunctionalGroupsSequence" in ds,
                  slices=slices, stored=stored, units=units, metadata=metadata,
                  warnings=tuple(warnings),
                  series_number=int(number) if number is not None else None, phase=phase)


def _check_pixel_length(path: Path, offset: int, size: int, implicit: bool, little: bool,
                        needed: int | None) -> str | None:
    """The Pixel Data element's own length, read before pydicom reads (and allocates) it:
    past the end of the file, or (native pixels, `needed` bytes) too short for the
    pixels, is an error; longer than its pixels and a pad byte, a warning (returned)."""
    try:
        with open(path, "rb") as f:
            f.seek(offset)
            head = f.read(12)
    except OSError:
        return None
    if len(head) < 8:
        return None
    order = "<" if little else ">"
    if struct.unpack(order + "HH", head[:4]) != (0x7FE0, 0x0010):
        return None  # no Pixel Data element here (float pixel data, or none): pydicom says
    if implicit:
        length, start = struct.unpack(order + "I", head[4:8])[0], offset + 8
    elif head[4:6] in (b"OB", b"OW", b"OD", b"OF", b"OL", b"OV", b"UN") and len(head) == 12:
        length, start = struct.unpack(order + "I", head[8:12])[0], offset + 12
    else:
        return None
    if length == 0xFFFFFFFF:
        return None  # encapsulated: its fragments are pydicom's to read
    if start + length > size:
        raise DataError(f"{path}: error: not a readable DICOM file, perhaps truncated (its "
                        f"Pixel Data says {length} bytes, past the end of the file, {size} "
                        f"bytes)")
    if needed is not None and length < needed:
        raise DataError(f"{path}: error: its Pixel Data holds {length} bytes, and its pixels "
                        f"(Rows x Columns x NumberOfFrames x BitsAllocated) need {needed}")
    if needed is not None and length > needed + 1:  # a padded file, or a header that lies
        return (f"{path}: warning: its Pixel Data holds {length} bytes, more than its pixels "
                f"(Rows x Columns x NumberOfFrames x BitsAllocated) need, {needed}: the first "
                f"{needed} read")
    return None


def _implicit(ds, syntax) -> bool:
    """Whether the data set is in implicit VR: as pydicom found it (a file whose meta says
    explicit may be implicit, and pydicom reads it so), else as its transfer syntax says."""
    found = getattr(ds, "original_encoding", None)
    if found is not None and found[0] is not None:
        return bool(found[0])
    return syntax is not None and _uid(str(syntax)).is_implicit_VR


#: the largest float32
FLOAT32_MAX = float(np.finfo(np.float32).max)


def _checked_rescale(slices: list[_Slice], path: Path, bits_stored: int, signed: bool,
                     photometric: str) -> list[_Slice]:
    """The slices' rescale, refused where a stored value would leave float32 (a slope of
    1e39 is finite, and inf once in float32); MONOCHROME1 (the lowest value white) is
    inverted as SimpleITK and viewers invert it, stored value v read as lo + hi - v over
    the stored range [lo, hi], folded into the rescale: slope' = -slope, intercept' =
    slope (lo + hi) + intercept."""
    lo, hi = (-(2 ** (bits_stored - 1)), 2 ** (bits_stored - 1) - 1) if signed else \
        (0, 2 ** bits_stored - 1)
    for s in slices:
        reach = abs(s.slope) * max(abs(lo), abs(hi)) + abs(s.intercept)
        if not reach < FLOAT32_MAX:
            raise DataError(f"{path}: error: RescaleSlope {s.slope:g} and RescaleIntercept "
                            f"{s.intercept:g} take its {bits_stored}-bit values beyond float32 "
                            f"(about 3.4e38)")
    if photometric != "MONOCHROME1":
        return slices
    return [replace(s, slope=-s.slope, intercept=s.slope * (lo + hi) + s.intercept)
            for s in slices]


@functools.lru_cache(maxsize=256)
def _uid(text: str):
    """pydicom's UID of `text`, made once: a series repeats the same few (each made
    anew costs pydicom's validation, a tenth of the fast header read)."""
    from pydicom.uid import UID

    return UID(text)


#: transfer syntaxes found decodable, checked once per process
_DECODABLE: set[str] = set()


def _check_transfer_syntax(syntax, path: Path) -> None:
    """Before any pixel is read: a transfer syntax pydicom knows, with a decoder for
    its pixel data installed (JPEG 2000, JPEG-LS, ... need a plugin)."""
    if syntax in _DECODABLE:
        return
    _check_decoder(syntax, path)
    _DECODABLE.add(str(syntax))


def _check_decoder(syntax, path: Path) -> None:
    if not syntax.is_transfer_syntax:
        raise DataError(f"{path}: error: unknown transfer syntax {syntax}: pydicom cannot "
                        f"decode its pixel data")
    try:
        from pydicom.pixels import get_decoder
    except ImportError:  # pydicom 2: the pixel read will say
        return
    try:
        decoder = get_decoder(syntax)
    except NotImplementedError:
        raise DataError(f"{path}: error: pixel data in {syntax.name} ({syntax}), which "
                        f"pydicom cannot decode") from None
    if not decoder.is_available:
        needs = "; ".join(decoder.missing_dependencies) or "no plugin"
        raise DataError(f"{path}: error: pixel data in {syntax.name} ({syntax}), and no "
                        f"decoder for it is installed ({needs})")


def _integer(ds, keyword: str, path: Path, default: int) -> int:
    value = ds.get(keyword)
    if value is None or value == "":
        return default
    try:  # the text as written: pydicom's IS makes 1 of "1.5"
        number = float(str(getattr(value, "original_string", None) or value).strip())
    except (TypeError, ValueError):
        number = float("nan")
    if not number.is_integer():
        raise DataError(f"{path}: error: {keyword} {str(value)!r} is not a whole number")
    return int(number)


def _numbers(ds, keyword: str, count: int, path: Path, where: str = "") -> np.ndarray:
    value = ds.get(keyword) if ds is not None else None
    if value is None or value == "":
        raise DataError(f"{path}: error: no {keyword}{where} (needed to place the image)")
    items = value if isinstance(value, Sequence) and not isinstance(value, str) else [value]
    try:
        numbers = np.array([float(v) for v in items], dtype=np.float64)
    except (TypeError, ValueError):
        numbers = np.array([])
    if numbers.size != count or not np.all(np.isfinite(numbers)):
        raise DataError(f"{path}: error: {keyword}{where} {value!r} is not {count} numbers")
    return numbers


@overload
def _number(ds, keyword: str, path: Path, default: float) -> float: ...
@overload
def _number(ds, keyword: str, path: Path, default: None) -> float | None: ...
def _number(ds, keyword: str, path: Path, default: float | None) -> float | None:
    value = ds.get(keyword) if ds is not None else None
    if value is None or value == "":
        return default
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not np.isfinite(number):
        raise DataError(f"{path}: error: {keyword} {value!r} is not a number")
    return number


def _temporal(ds, path: Path) -> dict[str, float]:
    keys = {}
    for keyword in ("TemporalPositionIdentifier", "TriggerTime", "AcquisitionNumber"):
        number = _number(ds, keyword, path, None)
        if number is not None:
            keys[keyword] = number
    return keys


# 3. slices of each kind of file -------------------------------------------------------


def _classic_slice(ds, path: Path) -> _Slice:
    """One classic image; PixelSpacing, ImageOrientationPatient and ImagePositionPatient
    it lacks take SimpleITK's defaults (`ASSUMED`), recorded in `assumed`."""
    assumed: set[str] = set()
    spacing = _pixel_spacing(ds, path, assumed)
    between = _number(ds, "SpacingBetweenSlices", path, None)
    return _Slice(path=path, frame=None, rows=int(ds.Rows), columns=int(ds.Columns),
                  orientation=_numbers_or_assumed(ds, "ImageOrientationPatient", 6, path,
                                                  assumed),
                  position=_numbers_or_assumed(ds, "ImagePositionPatient", 3, path, assumed),
                  pixel_spacing=(float(spacing[0]), float(spacing[1])),
                  thickness=between or _number(ds, "SliceThickness", path, None),
                  slope=_number(ds, "RescaleSlope", path, 1.0),
                  intercept=_number(ds, "RescaleIntercept", path, 0.0),
                  temporal=_temporal(ds, path), assumed=frozenset(assumed),
                  instance=_lenient_number(ds.get("InstanceNumber")), between=between)


def _pixel_spacing(ds, path: Path, assumed: set[str]) -> np.ndarray:
    """PixelSpacing; without it (or where it is 0, as some CR files write it), as
    SimpleITK (GDCM) takes it: ImagerPixelSpacing (the spacing at the detector, CR/DX)
    where the file has it, else 1 x 1 mm; `assumed` records which, for the warning."""
    if ds.get("PixelSpacing") not in (None, ""):
        spacing = _numbers(ds, "PixelSpacing", 2, path)
        if (spacing > 0).all():
            return spacing
        assumed.add("zero PixelSpacing")
    assumed.add("PixelSpacing")
    if ds.get("ImagerPixelSpacing") not in (None, ""):
        imager = _numbers(ds, "ImagerPixelSpacing", 2, path)
        if (imager > 0).all():
            assumed.add("ImagerPixelSpacing")
            return imager
    return np.array(ASSUMED["PixelSpacing"][0], dtype=np.float64)


def _numbers_or_assumed(ds, keyword: str, count: int, path: Path, assumed: set[str],
                        where: str = "") -> np.ndarray:
    """`_numbers`, or SimpleITK's default when the attribute is absent or empty (one of
    the wrong form is still an error)."""
    if ds is None or ds.get(keyword) in (None, ""):
        assumed.add(keyword)
        return np.array(ASSUMED[keyword][0], dtype=np.float64)
    return _numbers(ds, keyword, count, path, where)


def _lenient_number(value) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if np.isfinite(number) else None


def _stack_step(between: float | None) -> tuple[float, str]:
    """The step between the frames of a classic multi-frame image, which have no
    positions of their own, as SimpleITK (GDCM) takes it, and where it came from.
    (Files of a series without positions, and enhanced frames without them, SimpleITK
    stacks 1 mm apart whatever SpacingBetweenSlices says.)"""
    if between is not None and between > 0:
        return between, "SpacingBetweenSlices"
    return 1.0, "no SpacingBetweenSlices"


def _stacked(slices: list[_Slice], step: float) -> list[_Slice]:
    """`slices` in their order, the first where it is, each next `step` mm further along
    the normal of its orientation."""
    row, column = slices[0].orientation[:3], slices[0].orientation[3:]
    normal = np.cross(row, column)
    length = np.linalg.norm(normal)
    normal = normal / length if length > 0 else normal  # `_check_alike` refuses it later
    return [replace(s, position=slices[0].position + k * step * normal)
            for k, s in enumerate(slices)]


def _stacked_frames(ds, path: Path, frames: int, enhanced: bool = False
                    ) -> tuple[list[_Slice], str]:
    """A classic multi-frame image (MR Image Storage of 10 frames, no functional groups):
    the frames stacked from the file's ImagePositionPatient along the slice normal, as
    SimpleITK reads it, and the warning that says so."""
    first = _classic_slice(ds, path)
    step, why = _stack_step(first.between)
    slices = _stacked([replace(first, frame=n, instance=float(n),
                               assumed=first.assumed | {"per-frame positions"})
                       for n in range(frames)], step)
    start = "(0, 0, 0)" if "ImagePositionPatient" in first.assumed else "ImagePositionPatient"
    if enhanced and why == "SpacingBetweenSlices":  # tests/dicom_corpus.py: emri_small
        said = (f"({why}) along the slice normal from {start}; SimpleITK stacks the frames "
                f"of an enhanced image without functional groups 1 mm apart from (0, 0, 0)")
    else:
        said = f"({why}) along the slice normal from {start}, as SimpleITK does"
    return slices, f"{path}: warning: no per-frame positions: {frames} frames stacked " \
                   f"{step:g} mm apart {said}"


def _segment_frames(ds, path: Path, slices: list[_Slice]) -> list[_Slice]:
    """A DICOM SEG's frames, each with the segment it belongs to (its
    SegmentIdentificationSequence) and the value it holds: 0/1 for a BINARY
    segmentation, the fraction (stored / MaximumFractionalValue) for a FRACTIONAL one."""
    shared_seq = ds.get("SharedFunctionalGroupsSequence")
    shared = shared_seq[0] if shared_seq is not None and len(shared_seq) > 0 else None
    fractional = str(ds.get("SegmentationType", "BINARY")).upper() == "FRACTIONAL"
    scale = 1.0
    if fractional:
        scale = 1.0 / _integer(ds, "MaximumFractionalValue", path, default=255)
    found = []
    for s, groups in zip(slices, ds.PerFrameFunctionalGroupsSequence):
        item = _functional_group(groups, shared, "SegmentIdentificationSequence")
        number = _integer(item, "ReferencedSegmentNumber", path, default=-1) \
            if item is not None else -1
        if number < 0:
            raise DataError(f"{path}: error: frame {(s.frame or 0) + 1} of the segmentation "
                            f"names no segment (no SegmentIdentificationSequence)")
        found.append(replace(s, segment=number, slope=scale, intercept=0.0))
    return found


def _one_segment(slices: list[_Slice], images: list[_Image], where: Path,
                 options: Options) -> list[_Slice]:
    """The frames of the segment `segment=` names (its number or label, any case), or of
    the only one; an error listing the segments otherwise."""
    segments: dict[int, str] = {}
    for image in images:
        segments.update(image.metadata.get("segments", {}))
    present = sorted({s.segment for s in slices if s.segment is not None})
    listed = ", ".join(f"{n} {segments.get(n, '')!r}" for n in present)
    wanted = options.segment
    if wanted is None:
        if len(present) != 1:
            raise DataError(f"{where}: error: {len(present)} segments here: {listed}; choose "
                            f"one with segment= (its number or label)")
        chosen = present[0]
    else:
        text = str(wanted).strip()
        by_label = [n for n in present if segments.get(n, "").casefold() == text.casefold()]
        by_number = [n for n in present if text.isdigit() and n == int(text)]
        matches = by_label or by_number
        if len(matches) != 1:
            why = "no segment" if not matches else f"{len(matches)} segments are"
            raise DataError(f"{where}: error: {why} {wanted!r} here (segments: {listed})")
        chosen = matches[0]
    return _fill_gaps([s for s in slices if s.segment == chosen])


def _fill_gaps(slices: list[_Slice]) -> list[_Slice]:
    """A segment's frames with the slices a segmentation leaves out (it writes no frame
    where the segment has no voxel) put back as empty ones, a slice step apart: the step
    its PixelMeasuresSequence states (SpacingBetweenSlices, else SliceThickness), else
    the smallest between its frames."""
    if len(slices) < 2:
        return slices
    first = slices[0]
    normal = np.cross(first.orientation[:3], first.orientation[3:])
    along = np.array([float(np.dot(s.position, normal)) for s in slices])
    ordered = [slices[i] for i in np.argsort(along)]
    along = np.sort(along)
    gaps = np.diff(along)
    step = first.between or first.thickness or float(gaps[gaps > 1e-3].min(initial=0.0))
    if not step > 0:
        return slices
    filled = [ordered[0]]
    for s, gap in zip(ordered[1:], gaps):
        missing = int(round(gap / step)) - 1
        if missing > 0 and abs(gap / step - round(gap / step)) < 0.02:
            previous = filled[-1]
            filled += [replace(previous, frame=None, empty=True, raw=None,
                               position=previous.position + normal * step * (m + 1))
                       for m in range(missing)]
        filled.append(s)
    return filled


def _dose_slices(ds, path: Path, frames: int) -> list[_Slice]:
    """GridFrameOffsetVector: offsets along the normal from ImagePositionPatient, or
    (first entry equal to its z, axial grids only) absolute z positions."""
    orientation = _numbers(ds, "ImageOrientationPatient", 6, path)
    origin = _numbers(ds, "ImagePositionPatient", 3, path)
    spacing = _numbers(ds, "PixelSpacing", 2, path)
    scaling = _number(ds, "DoseGridScaling", path, None)
    if scaling is None:
        raise DataError(f"{path}: error: an RT Dose without DoseGridScaling")
    if frames == 1 and "GridFrameOffsetVector" not in ds:
        offsets = np.zeros(1)
    else:
        vector = ds.GridFrameOffsetVector
        offsets = _numbers(ds, "GridFrameOffsetVector",
                           len(vector) if isinstance(vector, Sequence) else 1, path)
        if offsets.size < frames:
            raise DataError(f"{path}: error: GridFrameOffsetVector has {offsets.size} entries "
                            f"for {frames} frames")
    # the slice step of a one-frame dose still comes from the vector when it has more
    step = float(np.abs(np.diff(offsets)).min()) if offsets.size > 1 else None
    offsets = offsets[:frames]
    axial = np.allclose(orientation, [1, 0, 0, 0, 1, 0], atol=ORIENTATION_TOLERANCE)
    if offsets[0] != 0 and axial and abs(offsets[0] - origin[2]) < POSITION_TOLERANCE_MM:
        offsets = offsets - origin[2]
    normal = np.cross(orientation[:3], orientation[3:])
    return [_Slice(path=path, frame=n, rows=int(ds.Rows), columns=int(ds.Columns),
                   orientation=orientation, position=origin + normal * offset,
                   pixel_spacing=(float(spacing[0]), float(spacing[1])),
                   thickness=step or _number(ds, "SliceThickness", path, None),
                   slope=scaling, intercept=0.0)
            for n, offset in enumerate(offsets)]


def _functional_group(per_frame, shared, sequence: str):
    """The first item of `sequence` in this frame's functional groups, else the shared."""
    for groups in (per_frame, shared):
        items = groups.get(sequence) if groups is not None else None
        if items:
            return items[0]
    return None


def _enhanced_slices(ds, path: Path, frames: int) -> tuple[list[_Slice], str | None]:
    """One slice per frame from the functional groups, and a warning when no frame has a
    PlanePositionSequence: then they are stacked as SimpleITK stacks them."""
    per_frame = ds.PerFrameFunctionalGroupsSequence
    if len(per_frame) != frames:
        raise DataError(f"{path}: error: PerFrameFunctionalGroupsSequence has {len(per_frame)} "
                        f"items for {frames} frames")
    shared_seq = ds.get("SharedFunctionalGroupsSequence")
    shared = shared_seq[0] if shared_seq is not None and len(shared_seq) > 0 else None
    slices = []
    unplaced = all(_functional_group(groups, shared, "PlanePositionSequence") is None
                   for groups in per_frame)
    for n, groups in enumerate(per_frame):
        where = f" of frame {n + 1}"
        measures = _functional_group(groups, shared, "PixelMeasuresSequence")
        plane = _functional_group(groups, shared, "PlaneOrientationSequence")
        position = _functional_group(groups, shared, "PlanePositionSequence")
        assumed: set[str] = {"per-frame positions"} if unplaced else set()
        rescale = _functional_group(groups, shared, "PixelValueTransformationSequence")
        content = _functional_group(groups, shared, "FrameContentSequence")
        cardiac = _functional_group(groups, shared, "CardiacSynchronizationSequence")
        spacing = _numbers_or_assumed(measures, "PixelSpacing", 2, path, assumed, where)
        temporal = {}
        index = _number(content, "TemporalPositionIndex", path, None)
        if index is not None:
            temporal["TemporalPositionIndex"] = index
        trigger = _number(cardiac, "NominalCardiacTriggerDelayTime", path, None)
        if trigger is not None:
            temporal["TriggerTime"] = trigger
        slices.append(_Slice(
            path=path, frame=n, rows=int(ds.Rows), columns=int(ds.Columns),
            orientation=_numbers_or_assumed(plane, "ImageOrientationPatient", 6, path, assumed,
                                            where),
            position=np.zeros(3) if unplaced else _numbers(position, "ImagePositionPatient",
                                                           3, path, where),
            pixel_spacing=(float(spacing[0]), float(spacing[1])),
            thickness=_number(measures, "SpacingBetweenSlices", path, None)
            or _number(measures, "SliceThickness", path, None),
            assumed=frozenset(assumed),
            between=_number(measures, "SpacingBetweenSlices", path, None),
            slope=_number(rescale if rescale is not None else ds, "RescaleSlope", path, 1.0),
            intercept=_number(rescale if rescale is not None else ds, "RescaleIntercept", path,
                              0.0),
            temporal=temporal))
    if not unplaced:
        return slices, None
    # SimpleITK (GDCM) then takes no spacing from the PixelMeasuresSequence either
    unit = [replace(s, pixel_spacing=(1.0, 1.0), assumed=s.assumed - {"PixelSpacing"})
            for s in slices]  # the warning below says it
    stated = "" if "PixelSpacing" in slices[0].assumed else \
        f" (PixelSpacing {_fmt(slices[0].pixel_spacing)} not used)"
    return _stacked(unit, 1.0), (
        f"{path}: warning: no per-frame positions (no PlanePositionSequence): {frames} frames "
        f"stacked 1 mm apart along the slice normal from (0, 0, 0), with 1 x 1 mm pixels"
        f"{stated}, as SimpleITK does")


# 4. series ----------------------------------------------------------------------------


def _units(images: list[_Image]) -> list[list[_Image]]:
    """The volumes a folder's images make, in the order of their SeriesNumber: a series
    of classic slices is one, a multi-frame file (an RT Dose, an enhanced CT) one each."""
    by_uid: dict[str, list[_Image]] = {}
    for image in images:
        by_uid.setdefault(image.series_uid, []).append(image)
    units: list[list[_Image]] = []
    for group in by_uid.values():
        if any(image.multi_frame for image in group):
            units += [[image] for image in sorted(group, key=lambda i: i.path.name)]
        else:
            units.append(group)
    return sorted(units, key=lambda u: (u[0].series_number is None, u[0].series_number or 0,
                                        u[0].series_uid, u[0].path.name))


def _unit_label(unit: list[_Image]) -> str:
    """A volume as a DICOM browser lists it: modality, description, series number, its
    slices or frames, and its phase where its header names one."""
    head = unit[0]
    parts = [head.modality or "?"]
    if head.description:
        parts.append(f"'{head.description}'")
    if head.series_number is not None:
        parts.append(f"series {head.series_number}")
    count = sum(len(image.slices) for image in unit)
    parts.append(f"{count} {'frames' if head.multi_frame else 'slices'}"
                 + (f" in {head.path.name}" if head.multi_frame else ""))
    for key in PHASE_KEYS:
        if key in head.phase:
            parts.append(f"{key} {describe(key, head.phase[key])}")
            break
    named = 2 if head.description else 1
    return ", ".join([" ".join(parts[:named])] + parts[named:])


def _by_series(units: list[list[_Image]]) -> list[list[list[_Image]]]:
    """The volumes grouped by SeriesInstanceUID, in order of first appearance (an RT Dose
    per phase is one file each, all of one series)."""
    groups: dict[str, list[list[_Image]]] = {}
    for unit in units:
        groups.setdefault(unit[0].series_uid, []).append(unit)
    return list(groups.values())


def _series_label(group: list[list[_Image]]) -> str:
    """One series as a DICOM browser lists it: `_unit_label` for one volume; for several
    (one file per phase) how many, of what, over which phases."""
    if len(group) == 1:
        return f"{_unit_label(group[0])} ({group[0][0].series_uid})"
    head = group[0][0]
    parts = [f"{head.modality or '?'}" + (f" '{head.description}'" if head.description
                                           else "")]
    if head.series_number is not None:
        parts.append(f"series {head.series_number}")
    each = {sum(len(image.slices) for image in unit) for unit in group}
    what = "frames" if head.multi_frame else "slices"
    parts.append(f"{len(group)} files of {'/'.join(str(n) for n in sorted(each))} {what}")
    for key in PHASE_KEYS:
        values = [u[0].phase[key] for u in group if key in u[0].phase]
        if len(values) == len(group):
            parts.append(f"{key} {describe(key, min(values))} to {describe(key, max(values))}")
            break
    return ", ".join(parts) + f" ({head.series_uid})"


def _listing(units: list[list[_Image]]) -> str:
    return "; ".join(_series_label(group) for group in _by_series(units))


def _matches(unit: list[_Image], series: str | int) -> bool:
    head = unit[0]
    text = str(series).strip()
    return (text == head.series_uid
            or (head.series_number is not None and text == str(head.series_number))
            or (bool(head.description) and text.casefold() == head.description.casefold())
            or (head.multi_frame and text == head.path.name))


def _choose(images: list[_Image], where: Path, options: Options) -> list[list[_Image]]:
    """Step 4: the volume (or, for data4d, the phases) a declaration reads from a folder's
    images: `modality=` keeps that modality's, `series=` the one its UID, number,
    description (or an RT Dose's file name) names; else the one image volume (an RT Dose
    beside a CT is not an image series: `modality='RTDOSE'` reads it); data4d takes
    every volume as a phase, in the order `phases.order` finds. Anything else is an
    error listing what is here, as a DICOM browser would."""
    units = _units(images)
    everything = _listing(units)
    if options.modality:
        wanted = options.modality.strip().upper()
        units = [u for u in units if (u[0].modality or "").upper() == wanted]
        if not units:
            raise DataError(f"{where}: error: no {wanted} here; what is here: {everything}")
    if options.series is not None:
        chosen = [u for u in units if _matches(u, options.series)]
        if not chosen:
            raise DataError(f"{where}: error: no series {options.series!r} here (by "
                            f"SeriesInstanceUID, SeriesNumber or SeriesDescription); what "
                            f"is here: {_listing(units)}")
        if len(chosen) > 1 and options.kind != "data4d":
            if len(_by_series(chosen)) == 1:  # one file per phase: name the file
                raise DataError(f"{where}: error: series {options.series!r} is "
                                f"{len(chosen)} volumes: {_listing(chosen)}; read them as "
                                f"the phases of one data4d, or name one file (its path)")
            raise DataError(f"{where}: error: {len(_by_series(chosen))} series are "
                            f"{options.series!r}: {_listing(chosen)}; name one by its "
                            f"SeriesInstanceUID")
        units = chosen
    if len(units) > 1 and not options.modality:
        images_only = [u for u in units if (u[0].modality or "").upper() != "RTDOSE"]
        if images_only:
            units = images_only
    if len(units) == 1 or options.kind == "data4d":
        return units
    hint = ", or read them as the phases of one data4d" if _phases_alike(units) else ""
    raise DataError(f"{where}: error: {len(_by_series(units))} series here: {_listing(units)}; "
                    f"choose one "
                    f"with series= (its number, description or UID){hint}")


def _phases_alike(units: list[list[_Image]]) -> bool:
    """The volumes share a frame of reference and a slice count: phases of one 4D scan."""
    heads = [u[0] for u in units]
    references = {h.metadata.get("frame_of_reference_uid") for h in heads}
    counts = {sum(len(i.slices) for i in u) for u in units}
    return len(references) == 1 and "" not in references and len(counts) == 1


def _counted(warnings: list[str], where: Path) -> list[str]:
    """The warnings once each; pydicom's, said of several files, once with the count."""
    kept: dict[str, None] = {}
    by_pydicom: dict[str, list[str]] = {}
    for warning in warnings:
        path, said, message = warning.partition(": warning: pydicom: ")
        if said:
            by_pydicom.setdefault(message, []).append(path)
        else:
            kept[warning] = None
    for message, paths in by_pydicom.items():
        files = list(dict.fromkeys(paths))
        kept[f"{files[0]}: warning: pydicom: {message}" if len(files) == 1 else
             f"{where}: warning: pydicom: {message} ({len(files)} files)"] = None
    return list(kept)


def _has_phase(unit: list[_Image]) -> bool:
    head = unit[0]
    return any(key in head.phase for key in PHASE_KEYS) or \
        description_percent(head.description) is not None


def _only_phases(units: list[list[_Image]]) -> tuple[list[list[_Image]], list[list[_Image]]]:
    """Where some volumes name their phase (an attribute, a percentage in the description)
    and others do not, the phases are the former: an average or MIP CT beside the phases
    of a 4D CT, a planned dose beside the dose per phase. The volumes kept and those left
    out (a warning names them)."""
    phased = [u for u in units if _has_phase(u)]
    if len(phased) < 2 or len(phased) == len(units):
        return units, []
    return phased, [u for u in units if not _has_phase(u)]


def _phase_order(units: list[list[_Image]]) -> tuple[list[list[_Image]], list[dict]]:
    """The phases in order (`phases.order`), and what `shadie info` lists of each."""
    found = [Phase(name=u[0].path.name if u[0].multi_frame else _unit_label(u),
                   description=u[0].description, attributes=u[0].phase,
                   number=u[0].series_number) for u in units]
    ranked, key, values = order(found)
    phases = [{"label": _unit_label(units[i]), "key": key, "value": value}
              for i, value in zip(ranked, values)]
    return [units[i] for i in ranked], phases


# 5-7. geometry -------------------------------------------------------------------------


def _assume_geometry(slices: list[_Slice], where: Path) -> tuple[list[_Slice], list[str]]:
    """Step 5a: the geometry slices lack, as SimpleITK assumes it (`ASSUMED`), with a
    warning for each assumption. All the slices lack it or none: a series of which some
    files have a position (or spacing, orientation) and some not is an error. Files
    without ImagePositionPatient are stacked in InstanceNumber order (then by file
    name), as GDCM sorts them, from (0, 0, 0) along the slice normal."""
    warnings = []
    for keyword in ASSUMED:
        lacking = [s for s in slices if keyword in s.assumed]
        having = next((s for s in slices if keyword not in s.assumed), None)
        if not lacking:
            continue
        if having is not None:
            raise DataError(f"{where}: error: no {keyword} in {lacking[0].name}, which "
                            f"{having.name} has (a series is placed by all its files or none)")
        if keyword == "ImagePositionPatient":
            if any("per-frame positions" in s.assumed for s in slices):
                continue  # frames of one file, stacked already (its own warning)
            if len(slices) > 1:
                ordered = sorted(slices, key=lambda s: (s.instance is None, s.instance or 0.0,
                                                        s.name))
                slices = _stacked(ordered, 1.0)
                order = "InstanceNumber" if all(s.instance is not None for s in ordered) \
                    else "file name"
                warnings.append(f"{where}: warning: no ImagePositionPatient: {len(slices)} "
                                f"slices stacked 1 mm apart along the slice normal from "
                                f"(0, 0, 0), in {order} order, as SimpleITK does")
                continue
        files = f" in {len(lacking)} files" if len(lacking) > 1 and \
            lacking[0].frame is None else ""
        what = f"no {keyword}"
        taken = f"{ASSUMED[keyword][1]} assumed"
        if keyword == "PixelSpacing":
            if "zero PixelSpacing" in lacking[0].assumed:
                what = "PixelSpacing 0"
            if "ImagerPixelSpacing" in lacking[0].assumed:
                imager = " x ".join(f"{v:g}" for v in lacking[0].pixel_spacing)
                taken = f"ImagerPixelSpacing {imager} mm used (the spacing at the detector)"
        warnings.append(f"{where}: warning: {what}{files}: {taken}, as SimpleITK does")
    return slices, warnings


def _check_alike(slices: list[_Slice], where: Path) -> np.ndarray:
    """Same size, orientation and pixel spacing everywhere; the unit row, column and
    normal directions as a 3x3 matrix of columns."""
    first = slices[0]
    for other in slices[1:]:
        if (other.rows, other.columns) != (first.rows, first.columns):
            raise DataError(f"{where}: error: slices of different sizes: {first.name} is "
                            f"{first.columns}x{first.rows} and {other.name} is "
                            f"{other.columns}x{other.rows} (columns x rows)")
        if np.abs(other.orientation - first.orientation).max() > ORIENTATION_TOLERANCE:
            raise DataError(f"{where}: error: slices of different orientations: {first.name} "
                            f"has ImageOrientationPatient {_fmt(first.orientation)} and "
                            f"{other.name} {_fmt(other.orientation)}")
        if not np.allclose(other.pixel_spacing, first.pixel_spacing, rtol=SPACING_TOLERANCE,
                           atol=0):
            raise DataError(f"{where}: error: slices of different pixel spacings: {first.name} "
                            f"has {_fmt(first.pixel_spacing)} mm and {other.name} "
                            f"{_fmt(other.pixel_spacing)} mm")
    row, column = first.orientation[:3], first.orientation[3:]
    if (abs(np.linalg.norm(row) - 1) > ORIENTATION_TOLERANCE
            or abs(np.linalg.norm(column) - 1) > ORIENTATION_TOLERANCE
            or abs(row @ column) > ORIENTATION_TOLERANCE):
        raise DataError(f"{where}: error: ImageOrientationPatient {_fmt(first.orientation)} of "
                        f"{first.name} is not two orthogonal unit vectors")
    if min(first.pixel_spacing) <= 0:
        raise DataError(f"{where}: error: PixelSpacing {_fmt(first.pixel_spacing)} of "
                        f"{first.name} is not positive")
    row, column = row / np.linalg.norm(row), column / np.linalg.norm(column)
    return np.column_stack([row, column, np.cross(row, column)])


def _fmt(values) -> str:
    return "\\".join(f"{float(v):g}" for v in values)


def _split_frames(slices: list[_Slice], normal: np.ndarray, where: Path
                  ) -> tuple[list[list[_Slice]], str | None]:
    """The slices as frames of one position each, and the key that told them apart: the
    first key that makes as many frames as the most slices found at one position."""
    repeats = _most_at_one_position(slices, normal)
    if repeats == 1:
        return [slices], None
    for key in TEMPORAL_KEYS:
        if not all(key in s.temporal for s in slices):
            continue
        groups: dict[float, list[_Slice]] = {}
        for s in slices:
            groups.setdefault(s.temporal[key], []).append(s)
        if len(groups) == repeats and all(_most_at_one_position(group, normal) == 1
                                          for group in groups.values()):
            return [groups[value] for value in sorted(groups)], key
    positions = sorted(slices, key=lambda s: float(s.position @ normal))
    a, b = next((a, b) for a, b in zip(positions, positions[1:])
                if abs(float((b.position - a.position) @ normal)) < POSITION_TOLERANCE_MM)
    raise DataError(f"{where}: error: {a.name} and {b.name} are both at "
                    f"{float(a.position @ normal):.2f} mm along the slice normal, and no "
                    f"TemporalPositionIdentifier, TriggerTime or AcquisitionNumber tells "
                    f"them apart as frames")


def _most_at_one_position(slices: list[_Slice], normal: np.ndarray) -> int:
    positions = np.sort([float(s.position @ normal) for s in slices])
    starts = np.flatnonzero(np.diff(positions) >= POSITION_TOLERANCE_MM) + 1
    return int(np.diff([0, *starts, len(positions)]).max())


def _sort_and_check(slices: list[_Slice], normal: np.ndarray, where: Path) -> list[_Slice]:
    """The slices in order along the normal, after the spacing checks."""
    ordered = sorted(slices, key=lambda s: float(s.position @ normal))
    if len(ordered) < 2:
        return ordered
    along = np.array([float(s.position @ normal) for s in ordered])
    steps = np.diff(along)
    # the lower median: with an even count of steps, half of them may be gaps
    median = float(np.sort(steps)[(len(steps) - 1) // 2])
    for n, step in enumerate(steps):
        a, b = ordered[n], ordered[n + 1]
        if step > GAP_FACTOR * median:
            missing = max(int(round(step / median)) - 1, 1)
            gap = f"nothing at {along[n] + median:.2f} mm" if missing == 1 else \
                f"{missing} slices missing from {along[n] + median:.2f} to " \
                f"{along[n + 1] - median:.2f} mm"
            raise DataError(
                f"{where}: error: missing slice{'s' if missing > 1 else ''}: {gap} along the "
                f"slice normal, between {a.name} ({along[n]:.2f} mm) and {b.name} "
                f"({along[n + 1]:.2f} mm); the spacing elsewhere is {median:.4g} mm")
        if abs(step - median) > max(UNEVEN_RELATIVE * median, UNEVEN_ABSOLUTE_MM):
            raise DataError(f"{where}: error: uneven slice spacing: {step:.4g} mm between "
                            f"{a.name} and {b.name}, {median:.4g} mm elsewhere (median)")
    uniform = along[0] + np.arange(len(along)) * (along[-1] - along[0]) / (len(along) - 1)
    drift = np.abs(along - uniform)
    if drift.max() > DRIFT_FRACTION * median:
        worst = int(drift.argmax())
        raise DataError(f"{where}: error: uneven slice spacing: {ordered[worst].name} is "
                        f"{drift[worst]:.3g} mm off a uniform grid of {median:.4g} mm steps")
    first, last = ordered[0].position, ordered[-1].position
    line = first + np.arange(len(ordered))[:, None] * (last - first) / (len(ordered) - 1)
    off = np.linalg.norm(np.array([s.position for s in ordered]) - line, axis=1)
    if off.max() > LATERAL_FRACTION * min(ordered[0].pixel_spacing) + UNEVEN_ABSOLUTE_MM:
        worst = int(off.argmax())
        raise DataError(f"{where}: error: slice positions are not on one line: "
                        f"{ordered[worst].name} is {off[worst]:.3g} mm off the line from "
                        f"{ordered[0].name} to {ordered[-1].name}")
    return ordered


def _frame_label(key: str | None, frame: list[_Slice], number: int) -> str:
    if key is None:
        return f"frame {number + 1}"
    value = frame[0].temporal[key]
    return f"frame {number + 1} ({key} {value:g}{' ms' if key == 'TriggerTime' else ''})"


def _check_same_grid(frames: list[list[_Slice]], labels: list[str], where: Path,
                     what: str = "frames") -> None:
    """Every frame (or phase: `what`) on the grid of the first, as many slices at the same
    positions; else an error naming both by their `labels`."""
    reference = np.array([s.position for s in frames[0]])
    tolerance = LATERAL_FRACTION * min(frames[0][0].pixel_spacing) + UNEVEN_ABSOLUTE_MM
    for frame, label in zip(frames[1:], labels[1:]):
        if len(frame) != len(frames[0]):
            raise DataError(f"{where}: error: {what} on different grids: {label} has "
                            f"{len(frame)} slices, {labels[0]} has {len(frames[0])}")
        off = np.linalg.norm(np.array([s.position for s in frame]) - reference, axis=1)
        if off.max() > tolerance:
            k = int(off.argmax())
            raise DataError(f"{where}: error: {what} on different grids: slice {k} of {label} "
                            f"({frame[k].name}) is {off[k]:.3g} mm from slice {k} of "
                            f"{labels[0]} ({frames[0][k].name})")


def _affine(ordered: list[_Slice], directions: np.ndarray) -> np.ndarray:
    first = ordered[0]
    affine = np.eye(4)
    affine[:3, 0] = directions[:, 0] * first.pixel_spacing[1]
    affine[:3, 1] = directions[:, 1] * first.pixel_spacing[0]
    if len(ordered) > 1:
        affine[:3, 2] = (ordered[-1].position - first.position) / (len(ordered) - 1)
    else:
        affine[:3, 2] = directions[:, 2] * (first.thickness or 1.0)
    affine[:3, 3] = first.position
    return affine


def _frame_times(frames: list[list[_Slice]]) -> tuple[float, ...] | None:
    if len(frames) < 2 or not all("TriggerTime" in s.temporal for f in frames for s in f):
        return None
    return tuple(min(s.temporal["TriggerTime"] for s in frame) / 1000.0 for frame in frames)


# 8. pixels -----------------------------------------------------------------------------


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
    except _pydicom_errors() as err:
        raise DataError(f"{path}: error: cannot read the pixel data ({_why(err)})") from None
    except BaseException as err:  # a Rust decoder's panic (pyo3) is no Exception
        if type(err).__name__ != "PanicException":
            raise
        raise DataError(f"{path}: error: cannot read the pixel data (the decoder failed: "
                        f"{_reason(err)})") from None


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
    except _pydicom_errors() as err:
        raise DataError(f"{label}: error: cannot read the pixel data ({_reason(err)})") from None


def _raw_pixels(s: _Slice, out: np.ndarray | None = None) -> np.ndarray | None:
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


def _slice_values(s: _Slice, force: bool, loaded: dict) -> np.ndarray:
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


def _pixel_source(frames: list[list[_Slice]], shape: tuple[int, ...], where: Path,
                  force: bool, said: list[str] | None = None) -> FrameSource:
    """Step 8: the pixels as a source, a block of consecutive slices at a time. The
    blocks of a series are made by `READ_THREADS` threads, in order, a few ahead; the
    warnings a decoder gives go into `said` (`_PixelWarnings`)."""
    grid = shape[-3:]
    step = _block_slices(grid, max(len(frames), 1))
    loaded: dict = {}
    single_file = len({s.path for frame in frames for s in frame}) == 1
    told = said if said is not None else []

    def read(run: list[_Slice]):
        with _PixelWarnings(told, where):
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


def _block(run: list[_Slice], grid: tuple[int, ...], force: bool, loaded: dict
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


def _assemble(images: list[_Image], where: Path, options: Options, kind: str,
              force: bool = False) -> tuple[Dataset, np.dtype]:
    """Steps 4-8: one Dataset from the image headers found at `where`."""
    units = _choose(images, where, options)
    phases: list[dict] = []
    left_out: list[list[_Image]] = []
    if len(units) > 1:
        units, left_out = _only_phases(units)
        units, phases = _phase_order(units)
    images = [image for unit in units for image in unit]
    seen: dict[str, Path] = {}
    for image in images:
        if image.sop_uid and image.sop_uid in seen:
            raise DataError(f"{where}: error: the same image twice: {seen[image.sop_uid].name} "
                            f"and {image.path.name} (SOPInstanceUID {image.sop_uid})")
        seen[image.sop_uid] = image.path
    slices = [s for image in images for s in image.slices]
    if any(s.segment is not None for s in slices):
        slices = _one_segment(slices, images, where, options)
    elif options.segment is not None:
        raise DataError(f"{where}: error: segment={options.segment!r} applies to a DICOM SEG, "
                        f"and this is {images[0].modality or 'an image'}")
    slices, warnings = _assume_geometry(slices, where)
    warnings = _counted([w for image in images for w in image.warnings] + warnings, where)
    if left_out:
        warnings.append(f"{where}: warning: not a phase (no phase attribute, no percentage "
                        f"in its description), left out of the 4D: {_listing(left_out)}")
    directions = _check_alike(slices, where)
    if phases:  # a volume per phase: each its own frame
        frames = [_sort_and_check([s for image in unit for s in image.slices],
                                  directions[:, 2], where) for unit in units]
        key = phases[0]["key"]
        _check_same_grid(frames, [p["label"] for p in phases], where, "phases")
    else:
        frames, key = _split_frames(slices, directions[:, 2], where)
        frames = [_sort_and_check(frame, directions[:, 2], where) for frame in frames]
        _check_same_grid(frames, [_frame_label(key, f, n) for n, f in enumerate(frames)],
                         where)
    first = frames[0][0]
    grid = (first.columns, first.rows, len(frames[0]))
    shape = (len(frames), *grid) if len(frames) > 1 else grid
    check_memory(where, shape, options.dtype)
    values = _pixel_source(frames, shape, where, force, warnings)
    affine = _affine(frames[0], directions)
    head = images[0]
    count = f"{len(frames)} frames of {grid[2]} slices" if len(frames) > 1 else \
        f"{grid[2]} slice{'s' if grid[2] != 1 else ''}"
    source = f"DICOM {head.modality or 'image'} {kind} {head.series_uid} ({count}) in {where}"
    metadata = dict(head.metadata, temporal_key=key, files=len(images), phase=head.phase,
                    series_number=head.series_number)
    if phases:
        metadata["phases"] = phases
    metadata["warnings"] = warnings  # the same list: a decoder's warnings join it later
    dataset = Dataset(values=values, dims=3, frames=len(frames) if len(frames) > 1 else 0,
                      spacing=tuple(float(v) for v in np.linalg.norm(affine[:3, :3], axis=0)),
                      affine=affine, frame_times=_frame_times(frames), units=head.units,
                      source=source, metadata=metadata)
    stored = np.result_type(*{image.stored for image in images})
    return dataset, stored


# readers -------------------------------------------------------------------------------


class DicomSeriesReader:
    """A folder of DICOM files (one series, or `series=` to pick one), or one classic
    single-frame DICOM file as a one-slice volume."""

    name = "DICOM series"
    suffixes: tuple[str, ...] = ()

    def sniff(self, path: Path) -> bool:
        if path.is_dir():
            try:
                with os.scandir(path) as entries:
                    files = (e.path for e in entries if e.is_file() and not e.name.startswith("."))
                    return any(has_preamble(Path(p)) for p in islice(files, SNIFF_FILES))
            except OSError:
                return False
        if not (path.is_file() and has_preamble(path)):
            return False
        import pydicom

        try:  # whatever pydicom raises or warns: the file reader will say what is wrong
            with _Caught():
                ds = pydicom.dcmread(path, stop_before_pixels=True, specific_tags=[
                    "SOPClassUID", "Modality", "NumberOfFrames", "Rows"])
                frames = int(ds.get("NumberOfFrames") or 1)
                return ("Rows" in ds and frames == 1 and ds.get("Modality") != "RTDOSE"
                        and str(ds.get("SOPClassUID", "")) != RT_DOSE_STORAGE)
        except Exception:  # noqa: BLE001 - a sniff answers yes or no, never raises
            return False

    def read(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        return read_whole(self.open(path, options))

    def open(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        if path.is_file():
            return _read_file(path, options)
        images, others, skipped = _folder_images(path)
        if options.roi is not None:
            return _read_roi(_structure_set_of(others, path, options.roi), images, path,
                             options)
        if not images:
            if others:
                raise DataError(f"{path}: error: no DICOM images here, only {len(others)} other "
                                f"DICOM object{'s' if len(others) > 1 else ''} "
                                f"({', '.join(_sop_name(f) for f in others[:3])})")
            raise DataError(f"{path}: error: no DICOM files here ({skipped} file"
                            f"{'s' if skipped != 1 else ''}, none with the DICM preamble)")
        return _assemble(images, path, options, "series")


def _folder_images(folder: Path) -> tuple[list[_Image], list[Path], int]:
    """Steps 1-2 for a folder: its images' headers, its other DICOM objects (RT Structure
    Sets, RT Plans, ...), and how many files are not DICOM."""
    files = _folder_files(folder)
    if not files:
        raise DataError(f"{folder}: error: the folder is empty")
    images, others, skipped = [], [], 0
    for file in files:
        if not has_preamble(file):
            skipped += 1
            continue
        image = _read_header(file)
        if image is None:
            others.append(file)
        else:
            images.append(image)
    return images, others, skipped


def _structure_set_of(others: list[Path], folder: Path, roi: str) -> Path:
    """The RT Structure Set of a folder that holds `roi` (one of several may)."""
    from . import rtstruct

    found = [f for f in others if sop_class(f) == rtstruct.RT_STRUCTURE_SET_STORAGE]
    if not found:
        raise DataError(f"{folder}: error: roi={roi!r} needs an RT Structure Set, and this "
                        f"folder holds none")
    if len(found) == 1:
        return found[0]
    having = []
    for path in found:
        try:
            rtstruct.read(path).find(roi)
            having.append(path)
        except rtstruct.StructureError:
            continue
    if len(having) != 1:
        names = ", ".join(p.name for p in (having or found))
        raise DataError(f"{folder}: error: {len(having) or 'none'} of its {len(found)} RT "
                        f"Structure Sets hold ROI {roi!r} ({names}); give the file")
    return having[0]


def sop_class(path: Path, force: bool = False) -> str:
    """A DICOM file's SOPClassUID, '' where it has none or cannot be read: a probe, which
    raises nothing and lets no pydicom warning through (the reader says what is wrong)."""
    import pydicom

    try:
        with _Caught():
            ds = pydicom.dcmread(path, stop_before_pixels=True, specific_tags=["SOPClassUID"],
                                 force=force)
            return str(ds.get("SOPClassUID", "") or "")
    except _pydicom_errors():
        return ""


def _read_roi(structure_path: Path, images: list[_Image], folder: Path, options: Options
              ) -> tuple[Dataset, np.dtype]:
    """`roi=`: the ROI of the structure set as a signed distance in mm (negative inside)
    or, with `mask=True`, 0/1, on the grid of the images its contours were drawn on (in
    `folder`), or on one of its own at `spacing=` mm (rtstruct.py)."""
    from . import rtstruct

    assert options.roi is not None
    try:
        structures = rtstruct.read(structure_path)
        roi = structures.find(options.roi)
        affine, shape, on = structure_grid(structures, folder, images)
        if affine is not None:
            on = f"on the grid of {on}"
        elif options.spacing is not None:
            affine, shape = rtstruct.own_grid([roi], float(options.spacing), structure_path)
            on = f"on a grid of its own, {options.spacing:g} mm"
        else:
            named = (f"series {structures.series_uid}" if structures.series_uid
                     else "no image series")
            raise DataError(f"{structure_path}: error: its contours were drawn on {named}, "
                            f"which is not in {folder}; put the structure set beside its "
                            f"images, or give spacing= (mm) for a grid of its own")
        assert affine is not None
        mask = rtstruct.rasterise(roi, affine, shape, structure_path)
        spacing = tuple(float(v) for v in np.linalg.norm(affine[:3, :3], axis=0))
        if options.mask:
            values, what, units = mask.astype(np.float32), "0/1 mask", ""
        else:
            values = rtstruct.signed_distance(mask, spacing, structure_path, roi.name)  # type: ignore[arg-type]
            what, units = "signed distance, mm, negative inside", "mm"
    except rtstruct.StructureError as err:
        raise DataError(str(err)) from None
    source = (f"RT Structure Set {structure_path.name} ROI {roi.number} '{roi.name}' ({what}) "
              f"{on}")
    metadata = {"modality": "RTSTRUCT", "roi": roi.name, "roi_number": roi.number,
                "roi_type": roi.kind, "volume_cc": rtstruct.volume_cc(mask, affine),
                "frame_of_reference_uid": structures.frame_of_reference}
    if not options.mask:  # beyond the grid is outside the ROI: the largest distance
        metadata["outside"] = "maximum"
    return Dataset(values=values, dims=3, spacing=spacing, affine=affine,
                   units=units, source=source, metadata=metadata), np.dtype(np.float32)


def structure_grid(structures, folder: Path, images: list[_Image] | None = None):
    """The grid of the image series a structure set's contours were drawn on, found among
    the `images` of `folder` (read when not given): (affine, shape, its description), or
    (None, None, what it names) when the series is not there."""
    if images is None:
        images = _folder_images(folder)[0]
    series_uid = _drawn_on(structures, images)
    referenced = [i for i in images if i.series_uid == series_uid]
    if not referenced:
        return None, None, (f"series {structures.series_uid} (not in {folder})"
                            if structures.series_uid else "no image series it names")
    grid, _ = _assemble(referenced, folder, Options(series=series_uid, kind="data3d"),
                        "series")
    if grid.frames:
        raise DataError(f"{structures.path}: error: the structure set's image series "
                        f"{series_uid} has {grid.frames} frames; ROIs are 3D")
    unit = [u for u in _units(referenced) if u[0].series_uid == series_uid][0]
    return grid.affine, grid.grid_shape, _unit_label(unit)


def _drawn_on(structures, images: list[_Image]) -> str:
    """The SeriesInstanceUID of the images a structure set was drawn on: the series it
    names (RTReferencedSeriesSequence); else the series holding the images its contours
    name (ContourImageSequence); else the one CT, MR or PT series of its frame of
    reference in the folder. '' when none of these finds one."""
    present = {i.series_uid for i in images}
    if structures.series_uid in present:
        return structures.series_uid
    named = {i.series_uid for i in images if i.sop_uid in structures.image_sops}
    if len(named) == 1:
        return named.pop()
    alike = {i.series_uid for i in images if structures.frame_of_reference
             and i.metadata.get("frame_of_reference_uid") == structures.frame_of_reference
             and (i.modality or "").upper() in ("CT", "MR", "PT")}
    return alike.pop() if len(alike) == 1 else ""


def _sop_name(path: Path, force: bool = False) -> str:
    from pydicom.uid import UID

    found = sop_class(path, force)
    if not found:
        return path.name
    printable = "".join(c if c.isprintable() else "?" for c in UID(found).name)
    return f"{path.name}: {printable[:64]}{'...' if len(printable) > 64 else ''}"


def _read_file(path: Path, options: Options) -> tuple[Dataset, np.dtype]:
    if options.roi is not None:  # an RT Structure Set: its images beside it
        images, _, _ = _folder_images(path.parent)
        return _read_roi(path, images, path.parent, options)
    force = not has_preamble(path)
    image = _read_header(path, force=force)
    if image is None:
        raise DataError(f"{path}: error: this DICOM file holds no image ({_sop_name(path, force)})")
    return _assemble([image], path, options, "file", force=force)


class DicomFileReader:
    """One DICOM file: an RT Dose, an enhanced multi-frame CT/MR, or a classic slice."""

    name = "DICOM file"
    suffixes = (".dcm",)

    def sniff(self, path: Path) -> bool:
        return path.is_file() and (path.suffix.lower() in self.suffixes or has_preamble(path))

    def read(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        return read_whole(self.open(path, options))

    def open(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        return _read_file(path, options)


def read_datasets(datasets: Sequence, where: str, options: Options
                  ) -> tuple[Dataset, np.dtype]:
    """Pydicom datasets in memory (with their pixels, as `pydicom.dcmread` gives them):
    a series, or one RT Dose or multi-frame image, through steps 2-8 as a folder's files
    go. Item n is named `<where> item n` in messages; objects that are not images are
    skipped, as in a folder."""
    label = where.replace("/", "_")  # a message name, never a path on disk
    images, others = [], 0
    for n, ds in enumerate(datasets):
        item = Path(f"{label} item {n}")
        meta = getattr(ds, "file_meta", None)
        if meta is None or "TransferSyntaxUID" not in meta:
            raise DataError(f"{item}: error: no file_meta.TransferSyntaxUID, which pydicom "
                            f"needs to decode the pixels (datasets read with pydicom.dcmread "
                            f"have it)")
        try:
            image = _interpret_header(ds, item, False, None, 0)
        except _pydicom_errors() + (UnicodeDecodeError,) as err:
            raise DataError(f"{item}: error: not a readable DICOM dataset ({_reason(err)})"
                            ) from None
        if image is None:
            others += 1
            continue
        slices = [replace(s, dataset=ds) for s in image.slices]
        images.append(replace(image, slices=slices))
    if not images:
        raise DataError(f"{label}: error: no DICOM images among the {len(datasets)} "
                        f"dataset{'s' if len(datasets) != 1 else ''}"
                        f"{f' ({others} other objects)' if others else ''}")
    return _assemble(images, Path(label), options, "series")
