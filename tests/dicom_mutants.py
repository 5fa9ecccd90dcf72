"""A mutation fuzzer for the DICOM reader: mutants of pydicom's test files, each read by
`shadie info PATH` in a subprocess (4 GiB of address space, 30 s), and classified:

- "clean error": exit status 1, nothing on stdout, one stderr line `PATH: error: ...`;
- "read": exit status 0, nothing on stderr, and the `values A to B` line agrees with
  pydicom's pixel_array * RescaleSlope + RescaleIntercept (DoseGridScaling for an RT
  Dose) within 1e-3 of the values' scale; "read (pydicom refuses)" when pydicom cannot
  read the mutant's pixels (recorded, not a finding);
- "finding": anything else: a traceback, warnings leaking (more stderr lines), a
  MemoryError, a signal (the memory limit), a timeout, another exit status, or a
  "misread" (both read, different value ranges).

Each mutant is made deterministically from (seed, index): its kind is the index's turn
of `KINDS`, its seed file and parameters come from `random.Random(f"{seed}:{index}")`.

    python -m tests.dicom_mutants [--count N] [--seed S] [--jobs J] [--keep DIR]
                                  [--only I ...] [--verbose]

Elements are edited by a small walker of the top-level elements of explicit and implicit
VR little endian data sets (a deflated data set is inflated, edited and deflated again);
truncation and byte flips act on the file's bytes.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import random
import re
import resource
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from collections import Counter, defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pydicom

TEST_FILES = Path(pydicom.__file__).parent / "data" / "test_files"
#: the seed files, as many as exist (emri_small.dcm and SC_rgb.dcm, which pydicom 3 no
#: longer ships in test_files, are replaced by rtdose_rle.dcm and SC_rgb_small_odd.dcm)
SEED_NAMES = ("CT_small.dcm", "MR_small.dcm", "rtdose.dcm", "rtdose_rle.dcm", "JPEG2000.dcm",
              "MR_small_RLE.dcm", "image_dfl.dcm", "SC_rgb_small_odd.dcm", "liver_1frame.dcm",
              "MR_small_implicit.dcm", "emri_small.dcm", "SC_rgb.dcm")
MAX_SEEDS = 10
MEMORY_LIMIT = 4 << 30
TIMEOUT_S = 30
RELATIVE = 1e-3

KINDS = ("truncate", "byteflip", "length", "vr_swap", "deep_nesting", "pixel_length",
         "pixel_representation", "rescale_slope", "number_of_frames", "transfer_syntax",
         "bits_allocated", "rows_columns")

IMPLICIT_LE = "1.2.840.10008.1.2"
EXPLICIT_LE = "1.2.840.10008.1.2.1"
DEFLATED = "1.2.840.10008.1.2.1.99"
EXPLICIT_BE = "1.2.840.10008.1.2.2"
JPEG_BASELINE = "1.2.840.10008.1.2.4.50"
JPEG_LOSSLESS = "1.2.840.10008.1.2.4.70"
JPEG2000 = "1.2.840.10008.1.2.4.90"
RLE = "1.2.840.10008.1.2.5"

LONG_VRS = frozenset((b"OB", b"OD", b"OF", b"OL", b"OV", b"OW", b"SQ", b"SV", b"UC", b"UN",
                      b"UR", b"UT", b"UV"))
UNDEFINED = 0xFFFFFFFF
ITEM, ITEM_END, SEQUENCE_END = 0xFFFEE000, 0xFFFEE00D, 0xFFFEE0DD
PIXEL_DATA = 0x7FE00010
TAG = {"TransferSyntaxUID": 0x00020010, "MetaGroupLength": 0x00020000,
       "SOPClassUID": 0x00080016, "Modality": 0x00080060, "SeriesInstanceUID": 0x0020000E,
       "ImagePositionPatient": 0x00200032, "ImageOrientationPatient": 0x00200037,
       "SamplesPerPixel": 0x00280002, "NumberOfFrames": 0x00280008, "Rows": 0x00280010,
       "Columns": 0x00280011, "PixelSpacing": 0x00280030, "BitsAllocated": 0x00280100,
       "BitsStored": 0x00280101, "PixelRepresentation": 0x00280103,
       "RescaleIntercept": 0x00281052, "RescaleSlope": 0x00281053,
       "GridFrameOffsetVector": 0x3004000C, "DoseGridScaling": 0x3004000E,
       "PixelData": PIXEL_DATA}
VR_OF = {0x00080060: b"CS", 0x00280002: b"US", 0x00280008: b"IS", 0x00280010: b"US",
         0x00280011: b"US", 0x00280100: b"US", 0x00280103: b"US", 0x00281052: b"DS",
         0x00281053: b"DS", 0x3004000E: b"DS", 0x00020010: b"UI"}
SWAP_VRS = (b"FL", b"FD", b"US", b"SS", b"UL", b"SL", b"AT", b"DS", b"IS", b"UI", b"CS",
            b"DA", b"SQ", b"OB", b"OW", b"UN", b"UT", b"XX", b"\x00\x00")


# --- the seeds and the element walker ---------------------------------------------------


def seed_files() -> list[Path]:
    """The seed files found in pydicom's test corpus (globbed: no download)."""
    present = {Path(p).name: Path(p) for p in glob.glob(str(TEST_FILES / "*.dcm"))}
    return [present[name] for name in SEED_NAMES if name in present][:MAX_SEEDS]


@dataclass
class Element:
    tag: int
    start: int  # the element's first byte
    vr: bytes | None  # None in implicit VR
    length_at: int
    length_size: int  # 2 or 4
    value_at: int
    length: int  # as stored (UNDEFINED for undefined length)
    end: int  # after the element (its items and delimiter included)


def _head(data: bytes, pos: int, explicit: bool) -> Element:
    group, element = struct.unpack_from("<HH", data, pos)
    tag = group << 16 | element
    if not explicit or group == 0xFFFE:
        length = struct.unpack_from("<I", data, pos + 4)[0]
        return Element(tag, pos, None, pos + 4, 4, pos + 8, length, 0)
    vr = bytes(data[pos + 4:pos + 6])
    if vr in LONG_VRS:
        length = struct.unpack_from("<I", data, pos + 8)[0]
        return Element(tag, pos, vr, pos + 8, 4, pos + 12, length, 0)
    length = struct.unpack_from("<H", data, pos + 6)[0]
    return Element(tag, pos, vr, pos + 6, 2, pos + 8, length, 0)


def _skip_items(data: bytes, pos: int, explicit: bool) -> int:
    """Past the items of an undefined-length sequence (or pixel fragments) and its
    Sequence Delimitation Item."""
    while pos + 8 <= len(data):
        item = _head(data, pos, False)
        pos = item.value_at
        if item.tag == SEQUENCE_END:
            return pos
        if item.length != UNDEFINED:
            pos += item.length
            continue
        while pos + 8 <= len(data):  # an undefined-length item: up to its delimiter
            inner = _head(data, pos, explicit)
            if inner.tag == ITEM_END:
                pos = inner.value_at
                break
            pos = (_skip_items(data, inner.value_at, explicit) if inner.length == UNDEFINED
                   else inner.value_at + inner.length)
    return len(data)


def walk(data: bytes, pos: int, explicit: bool, stop_group: int | None = None) -> list[Element]:
    """The top-level elements from `pos` (the meta group alone: stop_group=2)."""
    out = []
    while pos + 8 <= len(data):
        el = _head(data, pos, explicit)
        if stop_group is not None and el.tag >> 16 != stop_group:
            break
        el.end = (_skip_items(data, el.value_at, explicit) if el.length == UNDEFINED
                  else el.value_at + el.length)
        out.append(el)
        pos = el.end
    return out


def encode(tag: int, vr: bytes | None, value: bytes, length: int | None = None) -> bytes:
    """One element: implicit VR when `vr` is None; `length` overrides the value's."""
    n = len(value) if length is None else length
    head = struct.pack("<HH", tag >> 16, tag & 0xFFFF)
    if vr is None:
        return head + struct.pack("<I", n) + value
    if vr in LONG_VRS:
        return head + vr + b"\0\0" + struct.pack("<I", n) + value
    return head + vr + struct.pack("<H", n & 0xFFFF) + value


def text_value(text: str, pad: bytes = b" ") -> bytes:
    raw = text.encode("ascii")
    return raw + pad if len(raw) % 2 else raw


@dataclass
class Doc:
    """A DICOM Part 10 file: preamble, meta group and data set (inflated when deflated)."""

    preamble: bytes
    meta: bytes
    body: bytes
    explicit: bool
    deflated: bool
    syntax: str
    info: dict = field(default_factory=dict)  # what pydicom says of the seed

    @classmethod
    def load(cls, path: Path) -> Doc:
        data = path.read_bytes()
        meta_els = walk(data, 132, True, stop_group=2)
        meta_end = meta_els[-1].end
        syntax = ""
        for el in meta_els:
            if el.tag == TAG["TransferSyntaxUID"]:
                syntax = data[el.value_at:el.value_at + el.length].rstrip(b"\0 ").decode()
        body = data[meta_end:]
        deflated = syntax == DEFLATED
        if deflated:
            body = zlib.decompressobj(-zlib.MAX_WBITS).decompress(body)
        ds = pydicom.dcmread(path, stop_before_pixels=True)
        info = {k: ds.get(k) for k in ("Rows", "Columns", "BitsAllocated", "SamplesPerPixel",
                                       "NumberOfFrames")}
        return cls(data[:132], data[132:meta_end], body, syntax != IMPLICIT_LE, deflated,
                   syntax, info)

    def elements(self) -> list[Element]:
        return walk(self.body, 0, self.explicit)

    def meta_elements(self) -> list[Element]:
        return walk(self.meta, 0, True, stop_group=2)

    def find(self, tag: int) -> Element | None:
        return next((el for el in self.elements() if el.tag == tag), None)

    def replace(self, el: Element, new: bytes) -> None:
        self.body = self.body[:el.start] + new + self.body[el.end:]

    def insert(self, tag: int, new: bytes) -> None:
        """`new` in front of the first top-level element after `tag` (or at the end)."""
        at = next((el.start for el in self.elements() if el.tag > tag), len(self.body))
        self.body = self.body[:at] + new + self.body[at:]

    def set(self, tag: int, value: bytes, vr: bytes | None = None) -> None:
        """Element `tag`'s value (inserted when missing), its VR kept (or `vr`)."""
        el = self.find(tag)
        keep = el.vr if el is not None else VR_OF.get(tag, b"UN")
        new = encode(tag, (vr or keep) if self.explicit else None, value)
        if el is None:
            self.insert(tag, new)
        else:
            self.replace(el, new)

    def set_syntax(self, uid: str) -> None:
        els = self.meta_elements()
        el = next(e for e in els if e.tag == TAG["TransferSyntaxUID"])
        meta = self.meta[:el.start] + encode(el.tag, b"UI", text_value(uid, b"\0")) + \
            self.meta[el.end:]
        self.meta = meta
        self._fix_group_length()

    def _fix_group_length(self) -> None:
        els = self.meta_elements()
        first = els[0]
        if first.tag == TAG["MetaGroupLength"] and first.length == 4:
            rest = len(self.meta) - first.end
            self.meta = self.meta[:first.value_at] + struct.pack("<I", rest) + \
                self.meta[first.end:]

    def to_bytes(self) -> bytes:
        body = self.body
        if self.deflated:
            packer = zlib.compressobj(6, zlib.DEFLATED, -zlib.MAX_WBITS)
            body = packer.compress(body) + packer.flush()
        return self.preamble + self.meta + body

    def pixel_offset(self) -> int:
        """Where the Pixel Data element starts in the file (as written, not deflated)."""
        el = self.find(PIXEL_DATA)
        at = el.start if el is not None and not self.deflated else 0
        return 132 + len(self.meta) + at


# --- mutations -------------------------------------------------------------------------


@dataclass
class Mutant:
    index: int
    seed: int
    kind: str
    source: str  # the seed file's name
    recipe: str  # what was done, enough to make it again by hand
    data: bytes

    @property
    def ident(self) -> str:
        return f"{self.seed}:{self.index}"


def _interesting(doc: Doc, rng: random.Random, share: float = 0.6) -> Element:
    """A top-level element: one of `TAG`'s most of the time, else any."""
    els = doc.elements()
    known = [el for el in els if el.tag in TAG.values()]
    return rng.choice(known if known and rng.random() < share else els)


def _name(tag: int) -> str:
    keyword = pydicom.datadict.keyword_for_tag(tag) or "private"
    return f"({tag >> 16:04X},{tag & 0xFFFF:04X}) {keyword}"


def m_truncate(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    data = doc.to_bytes()
    head = min(doc.pixel_offset() + 16, len(data))
    at = rng.randrange(0, len(data)) if rng.random() < 0.4 else rng.randrange(0, head)
    return f"truncated to {at} of {len(data)} bytes", data[:at]


def m_byteflip(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    data = bytearray(doc.to_bytes())
    head = min(doc.pixel_offset() + 16, len(data))
    flips = []
    for _ in range(rng.randint(1, 8)):
        at = rng.randrange(128, head) if rng.random() < 0.8 else rng.randrange(0, len(data))
        mask = rng.randint(1, 255)
        data[at] ^= mask
        flips.append(f"{at}^{mask:#04x}")
    return "flipped bytes " + ", ".join(flips), bytes(data)


def m_length(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    in_meta = rng.random() < 0.1
    el = rng.choice(doc.meta_elements()) if in_meta else _interesting(doc, rng)
    choice = rng.choice(("zero", "odd", "near-4GiB", "undefined"))
    if choice == "zero":
        value = 0
    elif choice == "odd":
        value = rng.choice([1, 3, el.length + 1 if el.length % 2 == 0 else el.length + 2])
    else:
        value = 0xFFFFFFF0 if choice == "near-4GiB" else UNDEFINED
    value &= (1 << 8 * el.length_size) - 1  # a 2-byte length: 0xFFF0, 0xFFFF
    raw = struct.pack("<H" if el.length_size == 2 else "<I", value)
    where = "meta" if in_meta else "data set"
    if in_meta:
        doc.meta = doc.meta[:el.length_at] + raw + doc.meta[el.length_at + el.length_size:]
    else:
        doc.body = doc.body[:el.length_at] + raw + doc.body[el.length_at + el.length_size:]
    return (f"{where} element {_name(el.tag)} length {el.length:#x} -> {value:#x} "
            f"({choice})", doc.to_bytes())


def m_vr_swap(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    el = _interesting(doc, rng, share=0.8)
    if rng.random() < 0.3 and doc.find(TAG["Modality"]) is not None:
        el = doc.find(TAG["Modality"])
    vr = rng.choice([v for v in SWAP_VRS if v != el.vr])
    value = doc.body[el.value_at:el.end]
    length = el.length if el.length == UNDEFINED else None
    doc.replace(el, encode(el.tag, vr, value, length))
    return f"element {_name(el.tag)} VR {el.vr!r} -> {vr!r}", doc.to_bytes()


def _nest(tag: int, depth: int, explicit: bool, closed: bool) -> bytes:
    seq = encode(tag, b"SQ" if explicit else None, b"", UNDEFINED)
    item = struct.pack("<HHI", 0xFFFE, 0xE000, UNDEFINED)
    inner = encode(0x00080060, b"CS" if explicit else None, b"OT")
    ends = struct.pack("<HHI", 0xFFFE, 0xE00D, 0) + struct.pack("<HHI", 0xFFFE, 0xE0DD, 0)
    return (seq + item) * depth + inner + (ends * depth if closed else b"")


def m_deep_nesting(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    depth = rng.choice((1000, 1200, 2500, 5000, 20000, 100000))
    tag = rng.choice((0x00081140, 0x00400275, 0x00081115))  # Referenced Image/Request/Series
    closed = rng.random() < 0.75
    doc.insert(tag, _nest(tag, depth, doc.explicit, closed))
    return (f"inserted {_name(tag)} with {depth} nested undefined-length items"
            f"{'' if closed else ', never closed'}", doc.to_bytes())


def m_pixel_length(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    el = doc.find(PIXEL_DATA)
    if el is None:
        return "no PixelData: unchanged", doc.to_bytes()
    info = doc.info
    needed = (int(info["Rows"]) * int(info["Columns"]) * int(info["BitsAllocated"] or 8)
              * int(info["SamplesPerPixel"] or 1) * int(info["NumberOfFrames"] or 1) + 7) // 8
    if el.length != UNDEFINED:
        value = doc.body[el.value_at:el.end]
        factor = rng.choice(("0", "-1", "+1", "-2", "+2", "half", "double", "frame+1"))
        size = {"0": 0, "-1": needed - 1, "+1": needed + 1, "-2": needed - 2, "+2": needed + 2,
                "half": needed // 2, "double": needed * 2,
                "frame+1": needed + needed // max(int(info["NumberOfFrames"] or 1), 1)}[factor]
        size = max(size, 0)
        if size == len(value):  # padding made it agree: disagree by two bytes more
            size += 2
        filler = bytes(rng.randrange(256) for _ in range(min(max(size - len(value), 0), 64)))
        new = (value + (filler * (size // max(len(filler), 1) + 1)))[:size]
        doc.replace(el, encode(PIXEL_DATA, el.vr, new))
        return (f"PixelData {len(value)} -> {size} bytes ({factor}; Rows*Columns*Bits*"
                f"Samples*Frames/8 = {needed})", doc.to_bytes())
    # encapsulated: the fragments
    pos, items = el.value_at, []
    while pos + 8 <= el.end:
        item = _head(doc.body, pos, False)
        items.append(item)
        pos = item.value_at + (0 if item.tag == SEQUENCE_END else item.length)
    fragments = [it for it in items[1:] if it.tag == ITEM]
    what = rng.choice(("halve fragment", "drop fragments", "fragment length +1",
                       "native-size OB"))
    body = doc.body
    if what == "native-size OB" or not fragments:
        doc.replace(el, encode(PIXEL_DATA, b"OB" if doc.explicit else None,
                               bytes(needed // 2 * 2)))
    elif what == "drop fragments":
        doc.body = body[:fragments[0].start] + body[fragments[-1].value_at
                                                    + fragments[-1].length:]
    else:
        frag = max(fragments, key=lambda f: f.length)
        size = frag.length // 2 if what == "halve fragment" else frag.length + 1
        new = struct.pack("<HHI", 0xFFFE, 0xE000, size) + \
            (body[frag.value_at:frag.value_at + frag.length] + b"\0")[:size]
        doc.body = body[:frag.start] + new + body[frag.value_at + frag.length:]
    return f"encapsulated PixelData: {what} ({len(fragments)} fragments)", doc.to_bytes()


def _set_us(doc: Doc, keyword: str, values: tuple[int, ...], rng: random.Random
            ) -> tuple[str, bytes]:
    value = rng.choice(values)
    doc.set(TAG[keyword], struct.pack("<H", value))
    return f"{keyword} -> {value}", doc.to_bytes()


def m_pixel_representation(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    return _set_us(doc, "PixelRepresentation", (2, 8, 65535), rng)


def m_bits_allocated(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    return _set_us(doc, "BitsAllocated", (0, 7, 64, 0, 7, 64, 1, 32), rng)


def m_rows_columns(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    return _set_us(doc, rng.choice(("Rows", "Columns")), (0, 65535, 0, 65535, 1), rng)


def _set_text(doc: Doc, keyword: str, text: str) -> tuple[str, bytes]:
    doc.set(TAG[keyword], text_value(text))
    return f"{keyword} -> {text!r}", doc.to_bytes()


def m_rescale_slope(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    keyword = "DoseGridScaling" if doc.find(TAG["DoseGridScaling"]) is not None and \
        rng.random() < 0.5 else rng.choice(("RescaleSlope", "RescaleSlope", "RescaleIntercept"))
    return _set_text(doc, keyword, rng.choice(("1e39", "nan", "-1e39", "inf", "1e38", "0")))


def m_number_of_frames(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    return _set_text(doc, "NumberOfFrames", rng.choice(("1.5", "-1", "99999999", "0", "2")))


def m_transfer_syntax(doc: Doc, rng: random.Random) -> tuple[str, bytes]:
    compressed = doc.syntax not in (IMPLICIT_LE, EXPLICIT_LE, DEFLATED, EXPLICIT_BE)
    options = [IMPLICIT_LE if doc.explicit else EXPLICIT_LE]  # explicit <-> implicit
    if doc.syntax != DEFLATED:
        options.append(DEFLATED)
    else:
        options.append(EXPLICIT_LE)  # the deflated bytes read as plain
    if not compressed:
        options += [JPEG_BASELINE, JPEG2000, RLE]
    else:
        options += [EXPLICIT_LE, IMPLICIT_LE]
    options += [EXPLICIT_BE, JPEG_LOSSLESS, "1.2.3.4", ""]
    uid = rng.choice(options)
    doc.set_syntax(uid)
    return f"TransferSyntaxUID {doc.syntax} -> {uid!r}", doc.to_bytes()


MUTATIONS = {"truncate": m_truncate, "byteflip": m_byteflip, "length": m_length,
             "vr_swap": m_vr_swap, "deep_nesting": m_deep_nesting,
             "pixel_length": m_pixel_length, "pixel_representation": m_pixel_representation,
             "rescale_slope": m_rescale_slope, "number_of_frames": m_number_of_frames,
             "transfer_syntax": m_transfer_syntax, "bits_allocated": m_bits_allocated,
             "rows_columns": m_rows_columns}
assert tuple(MUTATIONS) == KINDS

_DOCS: dict[Path, Doc] = {}


def mutant(index: int, seed: int = 0) -> Mutant:
    """Mutant `index` of run `seed`: deterministic."""
    rng = random.Random(f"{seed}:{index}")
    kind = KINDS[index % len(KINDS)]
    seeds = seed_files()
    if kind == "vr_swap":
        seeds = [p for p in seeds if _doc(p).explicit]
    path = rng.choice(seeds)
    doc = _doc(path)
    doc = Doc(doc.preamble, doc.meta, doc.body, doc.explicit, doc.deflated, doc.syntax,
              doc.info)
    recipe, data = MUTATIONS[kind](doc, rng)
    return Mutant(index, seed, kind, path.name, recipe, data)


def _doc(path: Path) -> Doc:
    if path not in _DOCS:
        _DOCS[path] = Doc.load(path)
    return _DOCS[path]


# --- running and classifying -----------------------------------------------------------


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def _shadie() -> list[str]:
    script = Path(sys.executable).parent / "shadie"
    return [str(script)] if script.exists() else [sys.executable, "-m", "shadie_ti"]


def sandboxed(command: list[str]) -> subprocess.CompletedProcess | None:
    """`command` under the memory limit and the timeout; None when it timed out."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    try:
        return subprocess.run(command, capture_output=True, text=True, errors="replace",
                              timeout=TIMEOUT_S, preexec_fn=_limit_memory, env=env,
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return None


@dataclass
class Result:
    mutant: Mutant
    klass: str  # "clean error", "read", "read (pydicom refuses)", "finding"
    cause: str = ""  # a finding's: its group
    detail: str = ""  # the last traceback lines in shadie_ti, a message


_FRAME = re.compile(r'File "([^"]*shadie_ti/[^"]*)", line (\d+), in (\S+)')


def traceback_summary(stderr: str) -> tuple[str, str]:
    """(the exception line, the last 3 frames in shadie_ti as file:line function)."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    last = lines[-1].strip() if lines else ""
    frames = [f"{m.group(1).split('shadie_ti/', 1)[1]}:{m.group(2)} {m.group(3)}"
              for m in _FRAME.finditer(stderr)]
    return last, " <- ".join(reversed(frames[-3:]))


_VALUES = re.compile(r"^\s*values\s+(\S+) to (\S+)", re.M)


def pydicom_range(path: str) -> dict:
    """What pydicom reads (in this process): its rescaled pixel range, or its error."""
    import warnings

    import numpy as np

    warnings.simplefilter("ignore")
    np.seterr(all="ignore")
    try:
        ds = pydicom.dcmread(path)
        pixels = np.asarray(ds.pixel_array, dtype=np.float64)
        if "DoseGridScaling" in ds or ds.get("Modality") == "RTDOSE":  # RT Dose: no rescale
            pixels = pixels * _value(ds, "DoseGridScaling", 1.0)
        else:
            pixels = pixels * _value(ds, "RescaleSlope", 1.0) + \
                _value(ds, "RescaleIntercept", 0.0)
        if pixels.size == 0:
            return {"ok": False, "error": "empty pixel_array"}
        frames = ds.get("NumberOfFrames")
        return {"ok": True, "min": float(np.min(pixels)), "max": float(np.max(pixels)),
                "shape": list(pixels.shape), "frames": str(frames) if frames else None}
    except Exception as err:  # noqa: BLE001 - any refusal is recorded
        return {"ok": False, "error": f"{type(err).__name__}: {str(err)[:160]}"}


def _value(ds, keyword: str, default: float) -> float:
    value = ds.get(keyword)
    return default if value is None or value == "" else float(value)


def _agree(a: float, b: float, scale: float) -> bool:
    if a != a or b != b:  # NaN
        return a != a and b != b
    if a == b:
        return True
    return abs(a - b) <= RELATIVE * scale


def classify(m: Mutant, path: str) -> Result:
    done = sandboxed([*_shadie(), "info", path])
    if done is None:
        return Result(m, "finding", "timeout", f"over {TIMEOUT_S} s")
    err_lines = done.stderr.splitlines()
    if "Traceback" in done.stderr:
        last, frames = traceback_summary(done.stderr)
        kind, _, message = last.partition(":")
        return Result(m, "finding", f"traceback {kind}:{_shape([message])}", frames)
    if "MemoryError" in done.stderr:  # caught and worded, but an allocation > the limit
        return Result(m, "finding", "MemoryError caught (a clean message, but it tried to "
                      f"allocate over {MEMORY_LIMIT >> 30} GiB)", done.stderr.strip()[-200:])
    if done.returncode < 0:
        return Result(m, "finding", f"killed by signal {-done.returncode}",
                      (err_lines[-1] if err_lines else "")[:160])
    warned = warning_summary(done.stderr)
    if done.returncode == 1:
        if done.stdout or len(err_lines) != 1 or not err_lines[0].startswith(f"{path}: error: "):
            cause = f"warning leaked (exit 1): {warned}" if warned else \
                "stdout on error" if done.stdout else f"unclean stderr: {_shape(err_lines)}"
            return Result(m, "finding", cause, " | ".join(err_lines[-1:])[:300])
        return Result(m, "clean error", detail=err_lines[0][len(path) + 9:][:160])
    if done.returncode != 0:
        return Result(m, "finding", f"exit status {done.returncode}",
                      " | ".join(err_lines[-2:])[:300])
    if done.stderr.strip():
        return Result(m, "finding", f"warning leaked (exit 0): {warned}" if warned else
                      f"stderr on success: {_shape(err_lines)}",
                      " | ".join(err_lines[:3])[:300])
    found = _VALUES.search(done.stdout)
    if found is None:
        return Result(m, "finding", "no values line", done.stdout[-200:])
    lo, hi = float(found.group(1)), float(found.group(2))
    theirs = sandboxed([sys.executable, str(Path(__file__).resolve()), "--pydicom", path])
    if theirs is None or theirs.returncode != 0:
        why = "timeout" if theirs is None else f"status {theirs.returncode}"
        return Result(m, "read (pydicom refuses)", detail=f"pydicom's read: {why}")
    report = json.loads(theirs.stdout.strip().splitlines()[-1])
    if not report["ok"]:
        return Result(m, "read (pydicom refuses)", detail=report["error"])
    plo, phi = report["min"], report["max"]
    scale = max(abs(v) for v in (lo, hi, plo, phi, 1e-30) if v == v and abs(v) != float("inf"))
    if not (_agree(lo, plo, scale) and _agree(hi, phi, scale)):
        shape = report["shape"]
        declared = int(float(report["frames"] or 1))
        extra = len(shape) == 3 and declared == 1 and shape[0] > 1 or \
            len(shape) == 3 and shape[0] > declared > 1
        if extra and "more than its pixels" in done.stdout:
            # the header disagrees with the pixel data's length, and `shadie info` says so
            # (pydicom guesses extra frames): a warned read, not a silent one
            return Result(m, "read", detail=f"{lo:g} to {hi:g}, the excess pixel data warned of")
        cause = "misread: pixel data longer than Rows*Columns*Frames, the excess ignored " \
            "silently (pydicom returns extra frames)" if extra else "misread: value range"
        return Result(m, "finding", cause,
                      f"shadie {lo:g} to {hi:g}, pydicom {plo:g} to {phi:g} "
                      f"(pixel_array {shape}, NumberOfFrames {report['frames']})")
    return Result(m, "read", detail=f"{lo:g} to {hi:g}")


_WARNING = re.compile(r"^(\S+?):(\d+): (\w+Warning): (.*)$", re.M)


def warning_summary(stderr: str) -> str:
    """The first warning printed on stderr, as `Category (file:line): message start`."""
    found = _WARNING.search(stderr)
    if found is None:
        return ""
    where = found.group(1).split("site-packages/", 1)[-1].split("shadie_ti/", 1)[-1]
    message = re.sub(r"\d+", "N", re.sub(r"'[^']*'|\([^)]*\)", "..", found.group(4)))
    return f"{found.group(3)} {where}:{found.group(2)}: {message[:64]}"


def _shape(lines: list[str]) -> str:
    """The first stderr line with paths and numbers taken out, to group findings."""
    line = re.sub(r"/\S*/m\d+_\d+_\w+\.dcm", "PATH", lines[0] if lines else "(none)")
    return re.sub(r"\d+", "N", line)[:90]


def run_one(m: Mutant, folder: Path) -> Result:
    path = folder / f"m{m.seed}_{m.index:04d}_{m.kind}.dcm"
    path.write_bytes(m.data)
    try:
        return classify(m, str(path))
    finally:
        if not os.environ.get("DICOM_FUZZ_KEEP"):
            path.unlink(missing_ok=True)


def run(indices: list[int], seed: int, jobs: int, folder: Path, verbose: bool = False,
        out=sys.stdout) -> list[Result]:
    results: list[Result] = []
    with ThreadPoolExecutor(jobs) as pool:
        futures = [pool.submit(lambda i: run_one(mutant(i, seed), folder), i) for i in indices]
        for future in futures:
            r = future.result()
            results.append(r)
            if r.klass == "finding" or verbose:
                print(f"{r.klass.upper() if r.klass == 'finding' else r.klass}  "
                      f"{r.mutant.ident}  {r.mutant.source} {r.mutant.kind}: "
                      f"{r.mutant.recipe}  => {r.cause or r.detail}"
                      + (f"  [{r.detail}]" if r.cause and r.detail else ""), file=out,
                      flush=True)
    return results


def summary(results: list[Result]) -> str:
    lines = [f"{len(results)} mutants"]
    classes = Counter(r.klass for r in results)
    lines.append("by class: " + ", ".join(f"{k} {n}" for k, n in classes.most_common()))
    lines.append(f"{'kind':<22}" + "".join(f"{k:>12}" for k in
                                            ("clean error", "read", "pydicom-ref", "finding")))
    by_kind: dict[str, Counter] = defaultdict(Counter)
    for r in results:
        by_kind[r.mutant.kind][r.klass] += 1
    for kind in KINDS:
        c = by_kind.get(kind, Counter())
        lines.append(f"{kind:<22}" + "".join(f"{c[k]:>12}" for k in
                                             ("clean error", "read", "read (pydicom refuses)",
                                              "finding")))
    groups: dict[str, list[Result]] = defaultdict(list)
    for r in results:
        if r.klass == "finding":
            groups[r.cause].append(r)
    if groups:
        lines.append("findings by cause:")
    for cause, rs in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        kinds = Counter(r.mutant.kind for r in rs)
        ex = rs[0]
        lines.append(f"  {len(rs):>4}  {cause}")
        lines.append(f"        kinds: {', '.join(f'{k} {n}' for k, n in kinds.most_common())}")
        lines.append(f"        e.g. {ex.mutant.ident} {ex.mutant.source} {ex.mutant.kind}: "
                     f"{ex.mutant.recipe}")
        if ex.detail:
            lines.append(f"        {ex.detail}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.dicom_mutants",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--only", type=int, nargs="+", metavar="I",
                        help="only these mutant indices")
    parser.add_argument("--keep", metavar="DIR", help="write the mutants here and keep them")
    parser.add_argument("--verbose", action="store_true", help="a line per mutant")
    parser.add_argument("--out", metavar="MD", type=Path,
                        help="also write the summary here, with the date, the CPU and the "
                             "commit (benchmarks/results/dicom_mutants.md, which the docs "
                             "quote)")
    parser.add_argument("--pydicom", metavar="PATH", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.pydicom:
        print(json.dumps(pydicom_range(args.pydicom)))
        return 0
    indices = args.only or list(range(args.count))
    started = time.monotonic()
    if args.keep:
        os.environ["DICOM_FUZZ_KEEP"] = "1"
        folder = Path(args.keep).resolve()
        folder.mkdir(parents=True, exist_ok=True)
        results = run(indices, args.seed, args.jobs, folder, args.verbose)
    else:
        with tempfile.TemporaryDirectory(prefix="dicom_mutants_") as tmp:
            results = run(indices, args.seed, args.jobs, Path(tmp).resolve(), args.verbose)
    print(summary(results))
    if args.out:
        from benchmarks.provenance import stamp

        command = "python -m tests.dicom_mutants " + " ".join(argv if argv is not None
                                                              else sys.argv[1:])
        minutes, seconds = divmod(round(time.monotonic() - started), 60)
        text = (f"# DICOM mutants through `shadie info`\n\n{stamp(command)} It took "
                f"{minutes} min {seconds} s.\n\n```\n{summary(results)}\n```\n")
        args.out.write_text(text, encoding="utf-8")
    return 1 if any(r.klass == "finding" for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
