"""One DICOM file's header as slices (docs/data.md; steps 1-3 of `dicom.py`): the files
of a folder, each header read (`dicom_header` for the common classic slice, else
pydicom without its pixels), checked (transfer syntax, decoder, pixel length, rescale),
and turned into `Slice`s: a classic slice, an enhanced file's frames, an RT Dose's
planes, a SEG's segment frames. pydicom's errors and warnings become one-line
`DataError`s and warnings here. Imports numpy and pydicom only.
"""

from __future__ import annotations

import functools
import os
import struct
import threading
import warnings as _warnings
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import overload

import numpy as np

from .dataset import DataError, Options, check_memory
from .dicom_header import PastTheEnd
from .dicom_header import read_header as read_fast_header
from .files import first_bytes
from .phases import PHASE_KEYS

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


# what SimpleITK (GDCM) takes for the geometry an image lacks, and how warnings say it
ASSUMED = {"PixelSpacing": ((1.0, 1.0), "1 x 1 mm pixels"),
           "ImageOrientationPatient": ((1.0, 0.0, 0.0, 0.0, 1.0, 0.0),
                                       "the axial orientation 1\\0\\0\\0\\1\\0"),
           "ImagePositionPatient": ((0.0, 0.0, 0.0), "(0, 0, 0)")}


def pydicom_errors() -> tuple[type[BaseException], ...]:
    from pydicom.errors import BytesLengthException, InvalidDicomError

    # RecursionError (sequences nested thousands deep) is a RuntimeError; MemoryError an
    # element length pydicom tries to allocate; zlib.error a deflated stream that is not
    return (InvalidDicomError, BytesLengthException, OSError, EOFError, ValueError, TypeError,
            KeyError, AttributeError, IndexError, RuntimeError, NotImplementedError, struct.error,
            MemoryError, OverflowError, zlib.error, StopIteration)


class Caught:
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


class PixelWarnings:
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


def reason_of(err: BaseException) -> str:
    """An exception's message on one line (a decoder's several reasons joined by '; ')."""
    lines = [line.strip() for line in str(err).strip().splitlines() if line.strip()]
    text = "; ".join(lines)
    return (text[:297] + "...") if len(text) > 300 else text or type(err).__name__


def why_of(err: BaseException) -> str:
    """`reason_of`, said plainly for the errors that are not pydicom's own words."""
    if isinstance(err, RecursionError):
        return "sequences nested too deep to read"
    if isinstance(err, MemoryError):
        return "an element too large to read into memory"
    if isinstance(err, zlib.error):
        return f"its deflated data set does not inflate: {reason_of(err)}"
    return reason_of(err)


def has_preamble(path: Path) -> bool:
    """Whether bytes 128:132 of the file are b"DICM" (the DICOM Part 10 preamble)."""
    first = first_bytes(path, 132)
    return first is not None and first[128:132] == b"DICM"


@dataclass(frozen=True)
class Slice:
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
class DicomImage:
    """One image file's header: which series it belongs to and its slices."""

    path: Path
    series_uid: str
    sop_uid: str
    modality: str
    description: str
    multi_frame: bool
    slices: list[Slice]
    stored: np.dtype
    units: str
    metadata: dict
    warnings: tuple[str, ...] = ()
    series_number: int | None = None
    #: the attributes that order phases (`phases.PHASE_KEYS`) the header has
    phase: dict = field(default_factory=dict)


def folder_files(folder: Path) -> list[Path]:
    try:
        entries = sorted(e.path for e in os.scandir(folder)
                         if not e.name.startswith(".") and e.is_file())
    except OSError as err:
        raise DataError(f"{folder}: error: cannot list the folder ({reason_of(err)})") from None
    return [Path(p) for p in entries]


def read_image_header(path: Path, force: bool = False) -> DicomImage | None:
    """The image in the file at `path`, or None for a DICOM object that is no image.
    pydicom is imported only for a file the fast reader leaves to it: its import, with
    the decoders it loads, took 0.25-0.5 s of a first scan here, in each process."""
    if not force:
        try:
            header = read_fast_header(path)  # None: pydicom reads the file, and judges it
        except PastTheEnd as err:
            raise DataError(f"{path}: error: not a readable DICOM file, perhaps truncated "
                            f"({err})") from None
        if header is not None:
            return interpret_header(header, path, force, header.size, header.pixel_offset)
    import pydicom
    from pydicom.errors import BytesLengthException

    caught = Caught()
    try:
        size = path.stat().st_size
        with caught, open(path, "rb") as f:
            ds = pydicom.dcmread(f, stop_before_pixels=True, force=force)
            pixel_offset = f.tell()  # pydicom stops in front of the Pixel Data tag
    except pydicom_errors() as err:
        raise DataError(f"{path}: error: not a readable DICOM file, perhaps truncated "
                        f"({why_of(err)})") from None
    try:
        with caught:
            image = interpret_header(ds, path, force, size, pixel_offset)
        if image is not None and caught.messages:
            image = replace(image, warnings=image.warnings + tuple(
                f"{path}: warning: pydicom: {m}" for m in dict.fromkeys(caught.messages)))
        return image
    except (BytesLengthException, struct.error, UnicodeDecodeError) as err:
        # pydicom converts values when they are first used: a value cut short fails here
        raise DataError(f"{path}: error: not a readable DICOM file, perhaps truncated "
                        f"({reason_of(err)})") from None
    except pydicom_errors() as err:  # a value of the wrong form (a VR pydicom rejects)
        raise DataError(f"{path}: error: cannot interpret the DICOM header "
                        f"({type(err).__name__}: {reason_of(err)})") from None


def _sop_class(ds, path: Path, force: bool, meta, syntax):
    """The file's SOP class UID, checked: a header without it (or without a transfer
    syntax, unless forced), or cut inside it, is a one-line error."""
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
    return sop_class


def _check_pixel_data(ds, path: Path, syntax, size: int | None, pixel_offset: int,
                      shape: tuple[int, int, int], bits: int) -> str | None:
    """The transfer syntax readable, the file long enough for its pixels (uncompressed),
    the pixel data's length as the header says, a multi-frame volume within memory; a
    warning where the pixel data is longer than its pixels."""
    columns, rows, frames = shape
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
    return longer


def interpret_header(ds, path: Path, force: bool, size: int | None, pixel_offset: int
                     ) -> DicomImage | None:
    """A header read (by pydicom or `dicom_header`) as a `DicomImage`: its slices, stored
    type, units and metadata; None for an object that is not an image."""
    meta = getattr(ds, "file_meta", None)
    syntax = meta.get("TransferSyntaxUID") if meta is not None else None
    sop_class = _sop_class(ds, path, force, meta, syntax)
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
    longer = _check_pixel_data(ds, path, syntax, size, pixel_offset, (columns, rows, frames),
                               bits)
    implicit = _implicit(ds, syntax)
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
    metadata = _image_metadata(ds, sop_class, modality, is_seg)
    number = _number(ds, "SeriesNumber", path, None)
    phase = {key: value for key in PHASE_KEYS
             if (value := _number(ds, key, path, None)) is not None}
    return DicomImage(path=path, series_uid=metadata["series_uid"],
                      sop_uid=str(ds.get("SOPInstanceUID", "") or ""), modality=modality,
                      description=metadata["series_description"],
                      multi_frame=is_dose or frames > 1
                      or "PerFrameFunctionalGroupsSequence" in ds,
                      slices=slices, stored=stored, units=units, metadata=metadata,
                      warnings=tuple(warnings),
                      series_number=int(number) if number is not None else None, phase=phase)


def _image_metadata(ds, sop_class, modality: str, is_seg: bool) -> dict:
    """What a `Dataset`'s metadata keeps of an image's header."""
    series_uid = str(ds.get("SeriesInstanceUID", "") or "")  # none: a series of its own
    segments = {}
    if is_seg:
        segments = {int(item.SegmentNumber): str(item.get("SegmentLabel", "") or "")
                    for item in ds.get("SegmentSequence", []) if "SegmentNumber" in item}
    return {"modality": modality, "series_uid": series_uid,
            "series_description": str(ds.get("SeriesDescription", "") or ""),
            "frame_of_reference_uid": str(ds.get("FrameOfReferenceUID", "") or ""),
            "patient_position": str(ds.get("PatientPosition", "") or ""),
            "sop_class": sop_class.name,
            **({"segments": segments} if is_seg else {}),
            # an RT Dose's PLAN, BEAM, FRACTION ...: doses summed differently are never
            # the phases of one 4D dose (`dicom_series.phase_order`)
            **({"dose_summation": str(ds.get("DoseSummationType", "") or "").upper(),
                "dose_type": str(ds.get("DoseType", "") or "").upper()}
               if modality.upper() == "RTDOSE" else {})}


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


def _checked_rescale(slices: list[Slice], path: Path, bits_stored: int, signed: bool,
                     photometric: str) -> list[Slice]:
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


class KnownUID(str):
    """A UID of `KNOWN_UIDS`, with what the header reading asks of pydicom's `UID`:
    importing pydicom (0.25-0.5 s here, with the decoders it loads) is left to the
    files that need it. `tests/test_dicom.py` holds each to pydicom's own."""

    name: str
    is_transfer_syntax: bool
    is_compressed = False
    is_deflated = False
    is_little_endian = True
    is_implicit_VR = False


def _known(uid: str, name: str, syntax: tuple[bool, bool] | None = None) -> KnownUID:
    """`syntax`: (little endian, implicit VR) of an uncompressed transfer syntax."""
    made = KnownUID(uid)
    made.name = name
    made.is_transfer_syntax = syntax is not None
    if syntax is not None:
        made.is_little_endian, made.is_implicit_VR = syntax
    return made


#: the uncompressed transfer syntaxes and the SOP classes of most images and RT objects
KNOWN_UIDS: dict[str, KnownUID] = {u: _known(u, *rest) for u, *rest in (
    ("1.2.840.10008.1.2", "Implicit VR Little Endian", (True, True)),
    ("1.2.840.10008.1.2.1", "Explicit VR Little Endian", (True, False)),
    ("1.2.840.10008.1.2.2", "Explicit VR Big Endian", (False, False)),
    ("1.2.840.10008.5.1.4.1.1.2", "CT Image Storage"),
    ("1.2.840.10008.5.1.4.1.1.2.1", "Enhanced CT Image Storage"),
    ("1.2.840.10008.5.1.4.1.1.4", "MR Image Storage"),
    ("1.2.840.10008.5.1.4.1.1.4.1", "Enhanced MR Image Storage"),
    ("1.2.840.10008.5.1.4.1.1.128", "Positron Emission Tomography Image Storage"),
    ("1.2.840.10008.5.1.4.1.1.20", "Nuclear Medicine Image Storage"),
    ("1.2.840.10008.5.1.4.1.1.7", "Secondary Capture Image Storage"),
    ("1.2.840.10008.5.1.4.1.1.66.4", "Segmentation Storage"),
    ("1.2.840.10008.5.1.4.1.1.481.2", "RT Dose Storage"),
    ("1.2.840.10008.5.1.4.1.1.481.3", "RT Structure Set Storage"),
    ("1.2.840.10008.5.1.4.1.1.481.5", "RT Plan Storage"),
)}
#: transfer syntaxes whose pixels need no decoder (pydicom's native reader)
NATIVE_SYNTAXES = frozenset(u for u, known in KNOWN_UIDS.items() if known.is_transfer_syntax)


@functools.lru_cache(maxsize=256)
def _uid(text: str):
    """The UID of `text`: a `KnownUID`, else pydicom's `UID`, made once (a series repeats
    the same few; each made anew costs pydicom's validation, a tenth of the fast header
    read)."""
    known = KNOWN_UIDS.get(text)
    if known is not None:
        return known
    from pydicom.uid import UID

    return UID(text)


#: transfer syntaxes found decodable, checked once per process
_DECODABLE: set[str] = set()


def _check_transfer_syntax(syntax, path: Path) -> None:
    """Before any pixel is read: a transfer syntax pydicom knows, with a decoder for
    its pixel data installed (JPEG 2000, JPEG-LS, ... need a plugin)."""
    if syntax in _DECODABLE or syntax in NATIVE_SYNTAXES:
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


def _classic_slice(ds, path: Path) -> Slice:
    """One classic image; PixelSpacing, ImageOrientationPatient and ImagePositionPatient
    it lacks take SimpleITK's defaults (`ASSUMED`), recorded in `assumed`."""
    assumed: set[str] = set()
    spacing = _pixel_spacing(ds, path, assumed)
    between = _number(ds, "SpacingBetweenSlices", path, None)
    return Slice(path=path, frame=None, rows=int(ds.Rows), columns=int(ds.Columns),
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


def stacked_slices(slices: list[Slice], step: float) -> list[Slice]:
    """`slices` in their order, the first where it is, each next `step` mm further along
    the normal of its orientation."""
    row, column = slices[0].orientation[:3], slices[0].orientation[3:]
    normal = np.cross(row, column)
    length = np.linalg.norm(normal)
    normal = normal / length if length > 0 else normal  # `check_alike` refuses it later
    return [replace(s, position=slices[0].position + k * step * normal)
            for k, s in enumerate(slices)]


def _stacked_frames(ds, path: Path, frames: int, enhanced: bool = False
                    ) -> tuple[list[Slice], str]:
    """A classic multi-frame image (MR Image Storage of 10 frames, no functional groups):
    the frames stacked from the file's ImagePositionPatient along the slice normal, as
    SimpleITK reads it, and the warning that says so."""
    first = _classic_slice(ds, path)
    step, why = _stack_step(first.between)
    slices = stacked_slices([replace(first, frame=n, instance=float(n),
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


def _segment_frames(ds, path: Path, slices: list[Slice]) -> list[Slice]:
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


def one_segment(slices: list[Slice], images: list[DicomImage], where: Path,
                 options: Options) -> list[Slice]:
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


def _fill_gaps(slices: list[Slice]) -> list[Slice]:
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


def _dose_slices(ds, path: Path, frames: int) -> list[Slice]:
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
    return [Slice(path=path, frame=n, rows=int(ds.Rows), columns=int(ds.Columns),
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


def _enhanced_slices(ds, path: Path, frames: int) -> tuple[list[Slice], str | None]:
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
        slices.append(Slice(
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
        f" (PixelSpacing {fmt(slices[0].pixel_spacing)} not used)"
    return stacked_slices(unit, 1.0), (
        f"{path}: warning: no per-frame positions (no PlanePositionSequence): {frames} frames "
        f"stacked 1 mm apart along the slice normal from (0, 0, 0), with 1 x 1 mm pixels"
        f"{stated}, as SimpleITK does")


def fmt(values) -> str:
    return "\\".join(f"{float(v):g}" for v in values)


def sop_class(path: Path, force: bool = False) -> str:
    """A DICOM file's SOPClassUID, '' where it has none or cannot be read: a probe, which
    raises nothing and lets no pydicom warning through (the reader says what is wrong)."""
    import pydicom

    try:
        with Caught():
            ds = pydicom.dcmread(path, stop_before_pixels=True, specific_tags=["SOPClassUID"],
                                 force=force)
            return str(ds.get("SOPClassUID", "") or "")
    except pydicom_errors():
        return ""
