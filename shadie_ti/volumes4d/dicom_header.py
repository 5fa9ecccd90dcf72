"""A strict, fast reader of the header of a classic, uncompressed DICOM slice: the common
file of a CT/MR/PET series (docs/data.md, "DICOM rules"), in a few tens of microseconds
where pydicom's `dcmread(stop_before_pixels=True)` takes about a millisecond.

Steps of `read_header(path)`:
1. read the head of the file (`HEAD_BYTES`, more while its elements run past it);
2. check the DICM preamble and read the file meta group (explicit VR little endian);
3. walk the data set's top-level elements in its transfer syntax (explicit or implicit
   VR little endian) up to the Pixel Data element, keeping the values of `TAGS` and
   skipping every other element, sequences of defined or undefined length included;
4. convert the kept values as pydicom converts them, strictly: numbers of the exact
   form and multiplicity DICOM allows, printable ASCII text without backslashes.

It returns a `Header` that `dicom_slices.interpret_header` reads as it reads a pydicom
dataset (`get`, `in`, attributes, `file_meta`), or None for anything it does not read
exactly as pydicom does: another transfer syntax, an RT Dose, a multi-frame or enhanced
image, a tag out of order, a value of another VR or form, a missing tag, a file cut
short. The caller then reads the file with pydicom, which decides and words any error,
so behaviour is pydicom's; only the common case is faster (tests/test_dicom.py holds
the two to the same values).

Imports the standard library only; knows nothing of shaders or Taichi.
"""

from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass

#: bytes read first; a scanner's header is a few KiB (more with private tags)
HEAD_BYTES = 16 << 10
EXPLICIT_VR_LE = "1.2.840.10008.1.2.1"
IMPLICIT_VR_LE = "1.2.840.10008.1.2"
RT_DOSE_STORAGE = "1.2.840.10008.5.1.4.1.1.481.2"
PIXEL_DATA = 0x7FE00010
#: pydicom's `stop_before_pixels` stops at the first of these (float, double, integer)
PIXEL_TAGS = (0x7FE00008, 0x7FE00009, 0x7FE00010)

# how a kept value is converted: "US" a 16-bit unsigned integer, "UL" a 32-bit one; "FL"
# a 32-bit float; "DS" a decimal string of `count` numbers (1: a single float); "IS" one
# integer string; "UI" a UID; "text" one string (CS, LO, SH)
_US, _UL, _FL, _DS, _IS, _UI, _TEXT = "US", "UL", "FL", "DS", "IS", "UI", "text"
#: keyword -> (tag, VR in the file, conversion, multiplicity)
TAGS: dict[str, tuple[int, str, str, int]] = {
    "SOPClassUID": (0x00080016, "UI", _UI, 1),
    "SOPInstanceUID": (0x00080018, "UI", _UI, 1),
    "Modality": (0x00080060, "CS", _TEXT, 1),
    "SeriesDescription": (0x0008103E, "LO", _TEXT, 1),
    "SliceThickness": (0x00180050, "DS", _DS, 1),
    "SpacingBetweenSlices": (0x00180088, "DS", _DS, 1),
    "TriggerTime": (0x00181060, "DS", _DS, 1),
    "ImagerPixelSpacing": (0x00181164, "DS", _DS, 2),
    "PatientPosition": (0x00185100, "CS", _TEXT, 1),
    "SeriesInstanceUID": (0x0020000E, "UI", _UI, 1),
    "SeriesNumber": (0x00200011, "IS", _IS, 1),
    "AcquisitionNumber": (0x00200012, "IS", _IS, 1),
    "InstanceNumber": (0x00200013, "IS", _IS, 1),
    "ImagePositionPatient": (0x00200032, "DS", _DS, 3),
    "ImageOrientationPatient": (0x00200037, "DS", _DS, 6),
    "FrameOfReferenceUID": (0x00200052, "UI", _UI, 1),
    "TemporalPositionIdentifier": (0x00200100, "IS", _IS, 1),
    "TemporalPositionIndex": (0x00209128, "UL", _UL, 1),
    "NominalPercentageOfCardiacPhase": (0x00209241, "FL", _FL, 1),
    "NominalPercentageOfRespiratoryPhase": (0x00209245, "FL", _FL, 1),
    "SamplesPerPixel": (0x00280002, "US", _US, 1),
    "PhotometricInterpretation": (0x00280004, "CS", _TEXT, 1),
    "NumberOfFrames": (0x00280008, "IS", _IS, 1),
    "Rows": (0x00280010, "US", _US, 1),
    "Columns": (0x00280011, "US", _US, 1),
    "PixelSpacing": (0x00280030, "DS", _DS, 2),
    "BitsAllocated": (0x00280100, "US", _US, 1),
    "BitsStored": (0x00280101, "US", _US, 1),
    "PixelRepresentation": (0x00280103, "US", _US, 1),
    "RescaleIntercept": (0x00281052, "DS", _DS, 1),
    "RescaleSlope": (0x00281053, "DS", _DS, 1),
}
META_TAGS: dict[str, tuple[int, str, str, int]] = {
    "MediaStorageSOPClassUID": (0x00020002, "UI", _UI, 1),
    "TransferSyntaxUID": (0x00020010, "UI", _UI, 1),
}
#: what a classic slice must have here; without one, pydicom reads the file and says
REQUIRED = ("SOPClassUID", "SeriesInstanceUID", "Rows", "Columns", "BitsAllocated")
#: tags that make the file another kind of image (RT Dose, enhanced multi-frame), which
#: pydicom reads: GridFrameOffsetVector, DoseGridScaling, the functional groups
OTHER_KINDS = frozenset((0x3004000C, 0x3004000E, 0x52009229, 0x52009230))

_BY_TAG = {tag: (keyword, vr.encode(), kind, count)
           for keyword, (tag, vr, kind, count) in TAGS.items()}
_WATCHED = frozenset(_BY_TAG) | OTHER_KINDS
_META_BY_TAG = {tag: (keyword, vr, kind, count)
                for keyword, (tag, vr, kind, count) in META_TAGS.items()}
#: VRs whose explicit length is 4 bytes (after 2 reserved), the others' is 2
_LONG_VRS = frozenset((b"OB", b"OD", b"OF", b"OL", b"OV", b"OW", b"SQ", b"SV", b"UC",
                       b"UN", b"UR", b"UT", b"UV"))
_SHORT_VRS = frozenset((b"AE", b"AS", b"AT", b"CS", b"DA", b"DS", b"DT", b"FD", b"FL",
                        b"IS", b"LO", b"LT", b"PN", b"SH", b"SL", b"SS", b"ST", b"TM",
                        b"UI", b"UL", b"US"))
_VRS = _LONG_VRS | _SHORT_VRS
_UNDEFINED = 0xFFFFFFFF
_ITEM, _ITEM_END, _SEQUENCE_END = 0xFFFEE000, 0xFFFEE00D, 0xFFFEE0DD
_DECIMAL = re.compile(rb" *[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)? *")
_INTEGER = re.compile(rb" *[+-]?[0-9]+ *")
_TEXT_BYTES = re.compile(rb"[\x21-\x5b\x5d-\x7e](?:[\x20-\x5b\x5d-\x7e]*[\x21-\x5b\x5d-\x7e])?")
_UID_BYTES = re.compile(rb"[0-9.]+")
_HEADER = struct.Struct("<HH")
_EXPLICIT_HEAD = struct.Struct("<HH2sH")
_LENGTH2 = struct.Struct("<H")
_LENGTH4 = struct.Struct("<I")
_FLOAT4 = struct.Struct("<f")


class _Unusual(Exception):
    """Something this reader leaves to pydicom."""


class _Short(Exception):
    """The elements run past the bytes read: read more of the file."""


#: sequences nested deeper than this are left to pydicom (a scanner's nest 3 or 4 deep)
MAX_DEPTH = 32


class PastTheEnd(ValueError):
    """An element's length runs past the end of the file: refused before anything that
    size is allocated (pydicom would try to read, and allocate, the whole length)."""

    def __init__(self, tag: int, length: int, offset: int, size: int):
        super().__init__(f"element ({tag >> 16:04X},{tag & 0xFFFF:04X}) at byte {offset} "
                         f"says {length} bytes, past the end of the file, {size} bytes")


@dataclass(frozen=True)
class FileMeta:
    values: dict

    def get(self, keyword: str, default=None):
        return self.values.get(keyword, default)

    def __contains__(self, keyword: str) -> bool:
        return keyword in self.values


@dataclass(frozen=True)
class Header:
    """The kept values of one file, read as a pydicom dataset's (`get`, `in`,
    attributes), where the Pixel Data element starts, and the file's size."""

    values: dict
    file_meta: FileMeta
    pixel_offset: int
    size: int

    def get(self, keyword: str, default=None):
        return self.values.get(keyword, default)

    def __contains__(self, keyword: str) -> bool:
        return keyword in self.values

    def __getattr__(self, keyword: str):
        try:
            return self.__dict__["values"][keyword]
        except KeyError:
            raise AttributeError(keyword) from None


def read_header(path) -> Header | None:
    """Steps 1-4 for the file at `path`: its header, or None when pydicom must read it
    (for any reason, errors included: it says what is wrong)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        size = os.fstat(fd).st_size
        want = HEAD_BYTES
        while True:
            data = os.pread(fd, min(want, size), 0)
            try:
                return _parse(data, size)
            except PastTheEnd:
                raise
            except _Short:
                if len(data) >= size:
                    return None  # cut short: pydicom says where
                want *= 4
            except (_Unusual, struct.error, UnicodeDecodeError, ValueError, RecursionError):
                return None
    except OSError:
        return None
    finally:
        os.close(fd)


def _parse(data: bytes, size: int) -> Header:
    if len(data) < 132 or data[128:132] != b"DICM":
        raise _Unusual
    meta, offset = _meta_group(data, size)
    syntax = meta.get("TransferSyntaxUID")
    if syntax not in (EXPLICIT_VR_LE, IMPLICIT_VR_LE):
        raise _Unusual  # big endian, deflated, compressed: pydicom
    explicit = syntax == EXPLICIT_VR_LE
    if not explicit and bytes(data[offset + 4:offset + 6]) in _VRS:
        raise _Unusual  # implicit by its meta, explicit in its bytes: pydicom guesses
    values: dict = {}
    last = -1
    size_read = len(data)
    # the walk, inlined (a series' files have some fifty elements each)
    while True:
        if offset + 12 > size_read:
            raise _Short
        group, element, vr, length = _EXPLICIT_HEAD.unpack_from(data, offset)
        tag = group << 16 | element
        if tag <= last:
            raise _Unusual  # out of order or repeated
        last = tag
        if tag >= PIXEL_TAGS[0]:
            if tag != PIXEL_DATA:
                raise _Unusual  # float pixel data, or none
            break
        if not explicit:
            vr, length, start = None, _LENGTH4.unpack_from(data, offset + 4)[0], offset + 8
        elif vr in _SHORT_VRS:
            start = offset + 8
        elif vr in _LONG_VRS:
            length, start = _LENGTH4.unpack_from(data, offset + 8)[0], offset + 12
        else:
            raise _Unusual
        if length != _UNDEFINED and start + length > size:
            raise PastTheEnd(tag, length, offset, size)
        if tag in _WATCHED:
            if tag in OTHER_KINDS or length == _UNDEFINED:
                raise _Unusual
            end = start + length
            if end > size_read:
                raise _Short
            keyword, wanted, kind, count = _BY_TAG[tag]
            if vr is not None and vr != wanted:
                raise _Unusual
            values[keyword] = _convert(data[start:end], kind, count)
            offset = end
        elif length == _UNDEFINED:
            if vr not in (b"SQ", None):
                raise _Unusual  # UN of undefined length holds implicit VR: pydicom
            offset = _skip_sequence(data, start, explicit, size)
        else:
            offset = start + length
    if any(keyword not in values for keyword in REQUIRED):
        raise _Unusual
    frames = values.get("NumberOfFrames")
    if frames not in (None, 1) or values.get("Modality") == "RTDOSE" or \
            values["SOPClassUID"] == RT_DOSE_STORAGE:
        raise _Unusual
    return Header(values, FileMeta(meta), offset, size)


def _meta_group(data: bytes, size: int) -> tuple[dict, int]:
    """The file meta group (always explicit VR little endian): its kept values, and
    where the data set starts."""
    meta: dict = {}
    offset = 132
    while True:
        if offset + 8 > len(data):
            raise _Short
        group, element = _HEADER.unpack_from(data, offset)
        if group != 0x0002:
            break
        vr, length, start = _element_head(data, offset, True)
        if length == _UNDEFINED:
            raise _Unusual
        end = start + length
        tag = group << 16 | element
        if end > size:
            raise PastTheEnd(tag, length, offset, size)
        if tag in _META_BY_TAG:
            if end > len(data):
                raise _Short
            keyword, wanted, kind, count = _META_BY_TAG[tag]
            if vr != wanted.encode():
                raise _Unusual
            meta[keyword] = _convert(data[start:end], kind, count)
        offset = end
    if "TransferSyntaxUID" not in meta:
        raise _Unusual
    return meta, offset


def _element_head(data: bytes, offset: int, explicit: bool
                  ) -> tuple[bytes | None, int, int]:
    """(VR or None for implicit VR, value length, where the value starts)."""
    if not explicit:
        if offset + 8 > len(data):
            raise _Short
        return None, _LENGTH4.unpack_from(data, offset + 4)[0], offset + 8
    vr = bytes(data[offset + 4:offset + 6])
    if vr in _SHORT_VRS:
        return vr, _LENGTH2.unpack_from(data, offset + 6)[0], offset + 8
    if vr not in _LONG_VRS:
        raise _Unusual
    if offset + 12 > len(data):
        raise _Short
    return vr, _LENGTH4.unpack_from(data, offset + 8)[0], offset + 12


def _skip_sequence(data: bytes, offset: int, explicit: bool, size: int,
                   depth: int = 1) -> int:
    """Past a sequence of undefined length whose items start at `offset`: where the
    element after its Sequence Delimitation Item starts. Deeper than `MAX_DEPTH`:
    `_Unusual` (pydicom reads it, or says why not)."""
    if depth > MAX_DEPTH:
        raise _Unusual
    while True:
        if offset + 8 > len(data):
            raise _Short
        group, element = _HEADER.unpack_from(data, offset)
        length = _LENGTH4.unpack_from(data, offset + 4)[0]
        tag = group << 16 | element
        offset += 8
        if tag == _SEQUENCE_END:
            return offset
        if tag != _ITEM:
            raise _Unusual
        if length != _UNDEFINED:
            if offset + length > size:
                raise PastTheEnd(tag, length, offset - 8, size)
            offset += length
            continue
        while True:  # the item's elements, up to its Item Delimitation Item
            if offset + 8 > len(data):
                raise _Short
            group, element = _HEADER.unpack_from(data, offset)
            if group << 16 | element == _ITEM_END:
                offset += 8
                break
            vr, length, start = _element_head(data, offset, explicit)
            if length == _UNDEFINED:
                if vr not in (b"SQ", None):
                    raise _Unusual
                offset = _skip_sequence(data, start, explicit, size, depth + 1)
            else:
                if start + length > size:
                    raise PastTheEnd(group << 16 | element, length, offset, size)
                offset = start + length


def _convert(raw: bytes, kind: str, count: int):
    """A kept value as pydicom gives it; `_Unusual` for a form it might read otherwise."""
    if kind == _US:
        if len(raw) != 2:
            raise _Unusual
        return _LENGTH2.unpack(raw)[0]
    if kind == _UL:
        if len(raw) != 4:
            raise _Unusual
        return _LENGTH4.unpack(raw)[0]
    if kind == _FL:
        if len(raw) != 4:
            raise _Unusual
        return _FLOAT4.unpack(raw)[0]
    text = raw.rstrip(b"\0 ")
    if kind == _UI:
        if not _UID_BYTES.fullmatch(text):
            raise _Unusual
        return text.decode("ascii")
    if kind == _TEXT:
        if not text:
            return ""
        if not _TEXT_BYTES.fullmatch(text):
            raise _Unusual  # non-ASCII (a character set), a backslash, leading spaces
        return text.decode("ascii")
    parts = text.split(b"\\")
    if len(parts) != count:
        raise _Unusual
    if kind == _IS:
        if not _INTEGER.fullmatch(parts[0]):
            raise _Unusual
        return int(parts[0])
    if not all(_DECIMAL.fullmatch(part) for part in parts):
        raise _Unusual
    numbers = tuple(float(part) for part in parts)
    if any(abs(number) == float("inf") for number in numbers):
        raise _Unusual
    return numbers[0] if count == 1 else numbers


def cut_short(path) -> str | None:
    """Why the file at `path` ends before its elements do (a file cut short), or None: a
    walk of every top-level element to the end of the file (explicit or implicit VR
    little endian; None, undecided, for any other syntax), sequences of undefined length
    item by item. pydicom reads a sequence cut short as the items that are there, so an
    RT Structure Set or Plan missing its last contours or beams reads without a word:
    its readers ask this first."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError:
        return None
    size = len(data)
    try:
        meta, offset = _meta_group(data, size)
        syntax = meta.get("TransferSyntaxUID")
        if syntax not in (EXPLICIT_VR_LE, IMPLICIT_VR_LE):
            return None
        explicit = syntax == EXPLICIT_VR_LE
        while offset < size:
            if offset + 8 > size:
                raise _Short
            tag = _HEADER.unpack_from(data, offset)
            vr, length, start = _element_head(data, offset, explicit)
            if length == _UNDEFINED:
                offset = _skip_sequence(data, start, explicit, size)
            elif start + length > size:
                raise PastTheEnd(tag[0] << 16 | tag[1], length, offset, size)
            else:
                offset = start + length
    except PastTheEnd as err:
        return str(err)
    except _Short:
        return f"the file ends inside an element, {size} bytes"
    except (_Unusual, struct.error, ValueError, RecursionError):
        return None
    return None
