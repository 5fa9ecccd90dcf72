"""Our DICOM reading against SimpleITK over pydicom's test corpus (no tests here).

The corpus: every file under pydicom's `data/test_files` and the pydicom-data package's
`data_store/data`, recursively, plus the series folders among them (a folder with two or
more image files, or one holding a DICOMDIR). Files that are not DICOM and DICOM objects
without pixel data are left out, with the reason (`skipped`). Each entry is read by
`read_dataset` (data3d, else data4d) and by SimpleITK, and `compare` classifies it:

- "agree": same shape, spacing, origin, direction and values within the tolerances;
- "differ": both read it, and what differs is said;
- "we refuse" / "sitk refuses" / "both refuse": with the messages.

`DELIBERATE` names the entries that do not agree on purpose, each with its reason; any
other difference fails tests/test_dicom_corpus.py. The files are found by
globbing the installed packages: `pydicom.data.get_testdata_files` would try to download.

    python -m tests.dicom_corpus [NAME ...]   # one line per entry, and the counts
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import warnings
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# Tolerances of "agree". Positions and spacings are written with a few decimals and
# both readers compute in float64: a thousandth of a millimetre is far below any voxel,
# yet catches a wrong attribute (ImagerPixelSpacing for PixelSpacing, thickness for step).
SPACING_TOLERANCE_MM = 1e-3
ORIGIN_TOLERANCE_MM = 1e-3
# direction cosines are unit vectors: 1e-4 is about 0.006 degrees
DIRECTION_TOLERANCE = 1e-4
# values: we keep float32 (7 digits, so rescaled values round), SimpleITK the stored
# integers or float64: a difference is allowed up to a thousandth of the value range, and
# at least half a grey level (so one grey level off, as two lossy JPEG decoders may be,
# is a difference).
VALUE_RELATIVE_TOLERANCE = 1e-3
VALUE_ABSOLUTE_TOLERANCE = 0.5

CLASSES = ("agree", "differ", "we refuse", "sitk refuses", "both refuse")
PIXEL_TAGS = ("PixelData", "FloatPixelData", "DoubleFloatPixelData")

COLOUR_REASON = ("colour (SamplesPerPixel 3, RGB/YBR): volumes are scalar, and we refuse "
                 "it with a clear message ('colour images ... cannot be a volume')")
SEG_REASON = ("DICOM SEG: we read a segment (segment=, by number or label) as 0/1 on the "
              "geometry SimpleITK finds; SimpleITK gives the frames as 0/255")
SEG_INCONSISTENT = ("DICOM SEG with 3 PerFrameFunctionalGroupsSequence items for its 1 frame "
                    "(no NumberOfFrames): we refuse it saying so, SimpleITK reads the frame")

_COLOUR = (
    "ExplVR_BigEnd.dcm GDCMJ2K_TextGBR.dcm SC_jpeg_no_color_transform.dcm "
    "SC_jpeg_no_color_transform_2.dcm SC_rgb_dcmtk_+eb+cr.dcm SC_rgb_dcmtk_+eb+cy+n1.dcm "
    "SC_rgb_dcmtk_+eb+cy+n2.dcm SC_rgb_dcmtk_+eb+cy+np.dcm SC_rgb_dcmtk_+eb+cy+s2.dcm "
    "SC_rgb_dcmtk_+eb+cy+s4.dcm SC_rgb_gdcm_KY.dcm SC_rgb_jpeg.dcm SC_rgb_jpeg_app14_dcmd.dcm "
    "SC_rgb_jpeg_dcmd.dcm SC_rgb_jpeg_dcmtk.dcm SC_rgb_jpeg_gdcm.dcm SC_rgb_jpeg_lossy_gdcm.dcm "
    "SC_rgb_rle.dcm SC_rgb_rle_16bit.dcm SC_rgb_rle_16bit_2frame.dcm SC_rgb_rle_2frame.dcm "
    "SC_rgb_rle_32bit.dcm SC_rgb_rle_32bit_2frame.dcm SC_rgb_small_odd.dcm "
    "SC_rgb_small_odd_big_endian.dcm SC_rgb_small_odd_jpeg.dcm SC_ybr_full_422_uncompressed.dcm "
    "examples_jpeg2k.dcm examples_rgb_color.dcm examples_ybr_color.dcm "
    "SC_rgb.dcm SC_rgb_16bit.dcm SC_rgb_16bit_2frame.dcm SC_rgb_2frame.dcm SC_rgb_32bit.dcm "
    "SC_rgb_32bit_2frame.dcm SC_rgb_dcmtk_ebcr_dcmd.dcm SC_rgb_dcmtk_ebcyn1_dcmd.dcm "
    "SC_rgb_dcmtk_ebcyn2_dcmd.dcm SC_rgb_dcmtk_ebcynp_dcmd.dcm SC_rgb_dcmtk_ebcys2_dcmd.dcm "
    "SC_rgb_dcmtk_ebcys4_dcmd.dcm SC_rgb_expb.dcm SC_rgb_expb_16bit.dcm "
    "SC_rgb_expb_16bit_2frame.dcm SC_rgb_expb_2frame.dcm SC_rgb_expb_32bit.dcm "
    "SC_rgb_expb_32bit_2frame.dcm SC_rgb_gdcm2k_uncompressed.dcm SC_ybr_full_uncompressed.dcm "
    "US1_J2KI.dcm US1_J2KR.dcm US1_UNCI.dcm US1_UNCR.dcm color-pl.dcm color-px.dcm "
    "color3d_jpeg_baseline.dcm").split()

DOSE_REASON = ("RT Dose: we scale by DoseGridScaling (Gy), SimpleITK gives the stored "
               "integers (ours = 1e-6 * sitk here)")
REFUSED_SERIES_REASON = ("a folder whose slices are no regular volume (missing slices, "
                         "several orientations): we refuse it with the reason (dicom.py steps "
                         "5 and 7), SimpleITK stacks them into a misplaced volume")
BROKEN_REASON = "a deliberately broken file: both refuse it"

#: entry name -> why it does not agree, on purpose (the tests check the colour ones are
#: still refused as colour)
DELIBERATE: dict[str, str] = {
    **{name: COLOUR_REASON for name in _COLOUR},
    **{name: SEG_REASON for name in ("liver.dcm", "liver_expb.dcm")},
    **{name: SEG_INCONSISTENT for name in ("liver_1frame.dcm", "liver_expb_1frame.dcm")},
    "rtdose.dcm": DOSE_REASON,
    "rtdose_rle.dcm": DOSE_REASON,
    "rtdose_expb.dcm": DOSE_REASON + "; and SimpleITK's big-endian 32-bit values are wrong "
                                     "(2.3e7..4.3e9, not ours / 1e-6)",
    **{name: "SimpleITK (GDCM) fails an internal assertion on this one-frame RT Dose; we "
             "read it" for name in ("rtdose_1frame.dcm", "rtdose_expb_1frame.dcm",
                                    "rtdose_rle_1frame.dcm")},
    "eCT_Supplemental.dcm": "the same voxels in patient space: we order the 2 frames along "
                            "cross(row, column) (k towards -z), SimpleITK keeps file order "
                            "with a left-handed direction matrix (k towards +z)",
    "badVR.dcm": "NumberOfFrames '1A' is no number: we refuse it with that message, "
                 "SimpleITK reads it as one frame",
    **{name: BROKEN_REASON for name in (
        "MR_truncated.dcm", "JPEG2000-embedded-sequence-delimiter.dcm",
        "meta_missing_tsyntax.dcm", "nested_priv_SQ.dcm",
        "emri_small_jpeg_2k_lossless_too_short.dcm")},
    "dicomdirtests": "a folder of DICOMDIR files only: both refuse it",
    "dicomdirtests/TINY_ALPHA": "a DICOMDIR whose images lie in subfolders (and have no "
                                "pixel data): neither reader follows a DICOMDIR",
    **{f"dicomdirtests/{name}": REFUSED_SERIES_REASON
       for name in ("77654033/CT2", "98892001/CT2N", "98892003/MR2", "98892003/MR700")},
}

ONE_SLICE_REASON = ("one slice without SpacingBetweenSlices: its depth is its SliceThickness "
                    "(a slab as thick as the slice, as it is drawn), SimpleITK's 1 mm (it "
                    "has no step to measure)")
_ONE_SLICE = [
    *("J2K_pixelrep_mismatch.dcm MR_small.dcm MR_small_RLE.dcm MR_small_bigendian.dcm "
      "MR_small_expb.dcm MR_small_implicit.dcm MR_small_jp2klossless.dcm "
      "MR_small_jpeg_ls_lossless.dcm MR_small_padded.dcm examples_overlay.dcm "
      "MR-SIEMENS-DICOM-WithOverlays.dcm dicomdirtests/98892003/MR1").split(),
    *(f"dicomdirtests/{folder}/{name}" for folder, names in (
        ("77654033/CT2", "17106 17136 17166 17196"), ("98892001/CT2N", "6293 6924"),
        ("98892001/CT5N", "2062 2392 2693 3023 3353"), ("98892003/MR1", "15820 4919 5641"),
        ("98892003/MR2", "15970 4950 4981 5011 6273 6605 6935"),
        ("98892003/MR700", "4467 4528 4558 4588 4618 4648 4678"))
      for name in names.split())]
EMRI_REASON = ("an Enhanced MR without functional groups: we stack the frames "
               "SpacingBetweenSlices (1.2 mm) apart, the spacing the file states, SimpleITK "
               "1 mm apart from (0, 0, 0); the warning says both")
PALETTE_REASON = ("PALETTE COLOR: refused as colour ('colour images (PALETTE COLOR) cannot be "
                  "a volume'); SimpleITK applies the palette (3 components)")
JPEG12_REASON = ("12-bit JPEG Extended: pydicom's BSD-licensed decoders (gdcm, pillow) do not "
                 "decode 12-bit samples, so we refuse it naming each decoder's reason; "
                 "`pip install 'shadie-ti[jpeg-gpl]'` adds pylibjpeg-libjpeg (GPL-3)")
DELIBERATE.update({
    **{name: ONE_SLICE_REASON for name in _ONE_SLICE},
    **{name: EMRI_REASON for name in (
        "emri_small.dcm", "emri_small_RLE.dcm", "emri_small_big_endian.dcm",
        "emri_small_jpeg_2k_lossless.dcm", "emri_small_jpeg_ls_lossless.dcm")},
    **{name: PALETTE_REASON for name in (
        "examples_palette.dcm", "OBXXXX1A.dcm", "OBXXXX1A_2frame.dcm", "OBXXXX1A_expb.dcm",
        "OBXXXX1A_expb_2frame.dcm", "OBXXXX1A_rle.dcm", "OBXXXX1A_rle_2frame.dcm",
        "gdcm-US-ALOKA-16.dcm", "gdcm-US-ALOKA-16_big.dcm")},
    "SC_rgb_jls_lossy_line.dcm": COLOUR_REASON,
    "SC_rgb_jls_lossy_sample.dcm": COLOUR_REASON,
    "JPEG-lossy.dcm": JPEG12_REASON + " (which refuses this file too: a misplaced marker; "
                                      "GDCM in SimpleITK decodes it)",
    "JPGExtended.dcm": JPEG12_REASON + " (which reads it within 1 grey level of GDCM at 1.4 % "
                                       "of the voxels, a lossy decoder's rounding)",
})


def deliberate_class(name: str) -> str:
    """The class a deliberate entry must keep (a change of it is a regression, or a fix
    that moves the entry off the list)."""
    reason = DELIBERATE[name]
    if reason in (COLOUR_REASON, PALETTE_REASON, SEG_INCONSISTENT, REFUSED_SERIES_REASON) \
            or reason.startswith(JPEG12_REASON) or name == "badVR.dcm":
        return "we refuse"
    if reason == BROKEN_REASON or name in ("dicomdirtests", "dicomdirtests/TINY_ALPHA"):
        return "both refuse"
    if name.endswith("_1frame.dcm") and name.startswith("rtdose"):
        return "sitk refuses"
    return "differ"


# the corpus ---------------------------------------------------------------------------


def roots() -> list[Path]:
    """pydicom's test files and the pydicom-data package's files (`data_store`)."""
    import data_store
    import pydicom

    return [Path(pydicom.__file__).parent / "data" / "test_files",
            Path(data_store.__file__).parent / "data"]


def name_of(path: Path) -> str:
    """The entry's name: its path below its root ('CT_small.dcm', 'dicomdirtests/...')."""
    for root in roots():
        if path == root or root in path.parents:
            return path.relative_to(root).as_posix()
    return str(path)


def _skip_reason(path: Path) -> str | None:
    """Why `path` is not an image file of the corpus, or None when it is one."""
    import pydicom

    try:
        with open(path, "rb") as f:
            head = f.read(132)
    except OSError as err:
        return f"unreadable ({err})"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ds = pydicom.dcmread(path, force=False, specific_tags=["SOPClassUID", *PIXEL_TAGS])
        except Exception:  # noqa: BLE001 - pydicom's errors are of many types
            if head[128:132] != b"DICM":
                return "not DICOM (no DICM at byte 128, and pydicom refuses it)"
            return None  # a DICOM file pydicom cannot read: both readers must refuse it
    if any(tag in ds for tag in PIXEL_TAGS):
        return None
    if head[128:132] == b"DICM" and _has_pixel_tag(path):
        return None  # pydicom drops a Pixel Data element cut short: an image, truncated
    sop = ds.file_meta.get("MediaStorageSOPClassUID") if hasattr(ds, "file_meta") else None
    sop = ds.get("SOPClassUID", sop)
    return f"no PixelData ({getattr(sop, 'name', sop) or 'no SOP class'})"


def _has_pixel_tag(path: Path) -> bool:
    """Whether the bytes hold a (7FE0,0010) tag, little or big endian."""
    data = path.read_bytes()
    return b"\xe0\x7f\x10\x00" in data or b"\x7f\xe0\x00\x10" in data


def _scan() -> tuple[list[Path], list[tuple[Path, str]]]:
    files, skipped = [], []
    for root in roots():
        for path in sorted(root.rglob("*")):
            if path.is_file():
                reason = _skip_reason(path)
                (files.append(path) if reason is None else skipped.append((path, reason)))
    return files, skipped


_SCANNED: tuple[list[Path], list[tuple[Path, str]]] | None = None


def _scanned() -> tuple[list[Path], list[tuple[Path, str]]]:
    global _SCANNED
    if _SCANNED is None:
        _SCANNED = _scan()
    return _SCANNED


def series_folders() -> list[Path]:
    """Folders below the roots with two or more image files, or with a DICOMDIR."""
    files, skipped = _scanned()
    counts = Counter(path.parent for path in files)
    folders = {folder for folder, count in counts.items() if count >= 2}
    folders |= {path.parent for path, _ in skipped if path.name == "DICOMDIR"}
    return sorted(folder for folder in folders if folder not in roots())


def corpus_files() -> list[Path]:
    """Every image file of the corpus, then the series folders."""
    return [*_scanned()[0], *series_folders()]


def skipped() -> list[tuple[Path, str]]:
    """The files left out of the corpus, each with why."""
    return list(_scanned()[1])


def path_of(name: str) -> Path:
    """The corpus entry called `name` (see `name_of`), without scanning the corpus."""
    for root in roots():
        if (root / name).exists():
            return root / name
    raise KeyError(name)


# reading ------------------------------------------------------------------------------


@dataclass
class Record:
    """What one reader made of an entry: geometry as SimpleITK has it (index order
    i, j, k; direction columns are the axes), values [i, j, k] (or [frame, i, j, k], or
    [i, j, k, component]) as float64; or the error."""

    shape: tuple[int, ...] = ()
    spacing: np.ndarray | None = None
    origin: np.ndarray | None = None
    direction: np.ndarray | None = None
    values: np.ndarray | None = None
    error: str | None = None
    notes: list[str] = field(default_factory=list)
    series: str | None = None  # the SeriesInstanceUID SimpleITK read from a folder


@contextlib.contextmanager
def _quiet():
    """GDCM and the JPEG decoders write to the C stderr; pydicom warns: keep it out of
    the report (the CLI's lines, pytest's captured output)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _one_line(text: str) -> str:
    lines = [line.strip() for line in str(text).strip().splitlines() if line.strip()]
    return lines[0] if lines else ""


def _short(text: str) -> str:
    """A message with the corpus paths in it shortened to entry names."""
    for root in roots():
        text = text.replace(f"{root}/", "")
    return text


def read_ours(path: Path, series: str | None = None) -> Record:
    """`read_dataset(path, 'data3d')`, or data4d when it holds frames; `series=` picks
    one series of a folder of several."""
    from shadie_ti.volumes4d import DataError, read_dataset

    options = {"series": series} if series else {}
    try:
        with _quiet():
            try:
                ds = read_dataset(path, "data3d", options)
            except DataError as err:
                if "declare it data4d" not in str(err):
                    raise
                ds = read_dataset(path, "data4d", options)
            values = np.asarray(ds.values, dtype=np.float64)
    except DataError as err:
        message = str(err)
        return Record(error=_short(message.split(": error: ", 1)[-1]),
                      notes=[] if "\n" not in message.strip() else ["message of several lines"])
    except Exception as err:  # noqa: BLE001 - anything else is a bug, and is reported
        return Record(error=f"CRASH {type(err).__name__}: {_one_line(str(err))}")
    affine = ds.voxel_to_patient()
    spacing = np.linalg.norm(affine[:3, :3], axis=0)
    return Record(shape=tuple(values.shape), spacing=spacing, origin=affine[:3, 3].copy(),
                  direction=affine[:3, :3] / spacing, values=values,
                  notes=[w.split(": warning: ", 1)[-1] for w in ds.metadata.get("warnings", ())])


def _sitk_error(err: Exception) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    for line in lines:
        for marker in ("sitk::ERROR: ", "): "):
            if marker in line and "ERROR" in line:
                return _short(line.split(marker, 1)[-1])[:160]
    return _short(lines[-1] if lines else type(err).__name__)[:160]


def read_sitk(path: Path) -> Record:
    """`sitk.ReadImage` for a file; for a folder `ImageSeriesReader` on the files of its
    first GDCM series (as SimpleITK's examples do)."""
    import SimpleITK as sitk

    notes = []
    try:
        with _quiet():
            if path.is_dir():
                ids = sitk.ImageSeriesReader.GetGDCMSeriesIDs(str(path))
                if not ids:
                    return Record(error="no DICOM series in the folder (GetGDCMSeriesIDs)")
                if len(ids) > 1:
                    notes.append(f"{len(ids)} series; SimpleITK read the first, {ids[0]}")
                reader = sitk.ImageSeriesReader()
                reader.SetFileNames(sitk.ImageSeriesReader.GetGDCMSeriesFileNames(
                    str(path), ids[0]))
                image = reader.Execute()
            else:
                image = sitk.ReadImage(str(path))
            array = sitk.GetArrayFromImage(image).astype(np.float64)
    except Exception as err:  # noqa: BLE001 - SimpleITK raises RuntimeError, mostly
        return Record(error=_sitk_error(err))
    dim = image.GetDimension()
    components = image.GetNumberOfComponentsPerPixel()
    spacing, origin = np.ones(3), np.zeros(3)
    direction = np.eye(3)
    spacing[:dim] = image.GetSpacing()[:3]
    origin[:dim] = image.GetOrigin()[:3]
    direction[:dim, :dim] = np.array(image.GetDirection()).reshape(dim, dim)[:3, :3]
    if components > 1:  # [k, j, i, c] -> [i, j, k, c]
        array = array.reshape(*array.shape[:dim][::-1], components)
        array = array.transpose(*range(dim)[::-1], dim)
        notes.append(f"{components} components per pixel")
    else:
        array = array.transpose(*range(dim)[::-1])
    while array.ndim < 3 + (components > 1):  # a 2D image: one slice
        array = array[:, :, None] if components == 1 else array[:, :, None, :]
    return Record(shape=tuple(array.shape), spacing=spacing, origin=origin,
                  direction=direction, values=array, notes=notes,
                  series=ids[0] if path.is_dir() else None)


# comparing ----------------------------------------------------------------------------


@dataclass
class Result:
    path: Path
    name: str
    cls: str
    detail: str
    ours: Record
    sitk: Record
    hints: str = ""

    def line(self) -> str:
        return f"{self.cls:<12} {self.name}: {self.detail}" + (
            f"  [{self.hints}]" if self.hints else "")


def header_hints(path: Path) -> str:
    """What the header says that explains most differences: modality, SOP class,
    transfer syntax, photometric interpretation, frames, ImagerPixelSpacing."""
    import pydicom

    if path.is_dir():
        return "series folder"
    with warnings.catch_warnings():  # pydicom converts (and warns) as values are used
        warnings.simplefilter("ignore")
        try:
            ds = pydicom.dcmread(path, stop_before_pixels=True, force=True)
        except Exception:  # noqa: BLE001
            return ""
        meta = getattr(ds, "file_meta", None)
        syntax = meta.get("TransferSyntaxUID") if meta is not None else None
        sop = ds.get("SOPClassUID")
        parts = [str(ds.get("Modality", "") or ""), getattr(sop, "name", "") or "",
                 getattr(syntax, "name", "") or "", str(ds.get("PhotometricInterpretation", ""))]
        frames = str(ds.get("NumberOfFrames", "") or "")
        if frames.isdigit() and int(frames) > 1:
            parts.append(f"{frames} frames")
        if "ImagerPixelSpacing" in ds:
            parts.append(f"ImagerPixelSpacing {list(ds.ImagerPixelSpacing)}"
                         + (f" PixelSpacing {list(ds.PixelSpacing)}" if "PixelSpacing" in ds
                            else " no PixelSpacing"))
    return ", ".join(p for p in parts if p)


def _vec(a: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in np.ravel(a)) + ")"


def _value_difference(ours: np.ndarray, theirs: np.ndarray) -> str | None:
    finite = np.isfinite(theirs)
    if not finite.any():
        return None if np.array_equal(np.isfinite(ours), finite) else "non-finite values"
    lo, hi = float(theirs[finite].min()), float(theirs[finite].max())
    tolerance = max(VALUE_RELATIVE_TOLERANCE * (hi - lo), VALUE_ABSOLUTE_TOLERANCE)
    off = np.abs(ours - theirs)
    worst = float(np.nanmax(off)) if off.size else 0.0
    if worst <= tolerance and np.array_equal(np.isfinite(ours), finite):
        return None
    bad = int(np.count_nonzero(~(off <= tolerance)))
    text = (f"values off by up to {worst:.4g} at {bad}/{off.size} voxels (tolerance "
            f"{tolerance:.3g}); ours {np.nanmin(ours):.6g}..{np.nanmax(ours):.6g}, sitk "
            f"{lo:.6g}..{hi:.6g}")
    if np.abs((lo + hi) - ours - theirs).max() <= tolerance:
        text += ", ours is sitk inverted (lo+hi-v)"
    else:
        a, b = ours.ravel(), theirs.ravel()
        if a.std() > 0 and b.std() > 0:
            slope, intercept = np.polyfit(b, a, 1)
            if np.abs(slope * b + intercept - a).max() <= tolerance:
                text += f", ours = {slope:.6g} * sitk + {intercept:.6g}"
    return text


def differences(ours: Record, theirs: Record, explain: bool = True) -> list[str]:
    """What differs between two records that both hold an image (`explain`: and whether
    it is the same image with the slices the other way round)."""
    if ours.shape != theirs.shape:
        return [f"shape ours {ours.shape}, sitk {theirs.shape}"]
    found = []
    assert ours.spacing is not None and theirs.spacing is not None
    assert ours.origin is not None and theirs.origin is not None
    assert ours.direction is not None and theirs.direction is not None
    assert ours.values is not None and theirs.values is not None
    if np.abs(ours.spacing - theirs.spacing).max() > SPACING_TOLERANCE_MM:
        found.append(f"spacing ours {_vec(ours.spacing)}, sitk {_vec(theirs.spacing)}")
    if np.abs(ours.origin - theirs.origin).max() > ORIGIN_TOLERANCE_MM:
        found.append(f"origin ours {_vec(ours.origin)}, sitk {_vec(theirs.origin)}")
    if np.abs(ours.direction - theirs.direction).max() > DIRECTION_TOLERANCE:
        found.append(f"direction (rows) ours {_vec(ours.direction)}, "
                     f"sitk {_vec(theirs.direction)}")
    values = _value_difference(ours.values, theirs.values)
    if values:
        found.append(values)
    if explain and found and len(ours.shape) == 3 and ours.shape[2] > 1:
        if not differences(_k_reversed(ours), theirs, explain=False):
            found.append("the same voxels in patient space with the slice axis k reversed "
                         f"(sitk direction det {np.linalg.det(theirs.direction):+.0f})")
    return found


def _k_reversed(record: Record) -> Record:
    """`record` indexed with k running the other way: the same voxels in space."""
    assert record.origin is not None and record.direction is not None
    assert record.spacing is not None and record.values is not None
    last = record.shape[2] - 1
    direction = record.direction.copy()
    direction[:, 2] *= -1
    return Record(shape=record.shape, spacing=record.spacing,
                  origin=record.origin + record.direction[:, 2] * record.spacing[2] * last,
                  direction=direction, values=record.values[:, :, ::-1])


def _info_problem(path: Path, ours: Record) -> str | None:
    """`shadie info` (its function, in-process) must describe what we read and refuse,
    with one line, what we refuse."""
    from shadie_ti.volumes4d import DataError
    from shadie_ti.volumes4d.info import describe

    try:
        with _quiet():
            text = describe(path)
    except DataError as err:
        if ours.error is None:
            return f"shadie info refuses what read_dataset reads: {_one_line(str(err))}"
        if "\n" in str(err).strip():
            return "shadie info: an error message of several lines"
        return None
    except Exception as err:  # noqa: BLE001
        return f"shadie info crashes: {type(err).__name__}: {_one_line(str(err))}"
    if ours.error is not None:
        return None  # info reads data4d where data3d refuses; nothing to hold against it
    shape_line = next((line for line in text.splitlines() if "  shape " in line), "")
    grid = ours.shape[1:] + (ours.shape[0],) if len(ours.shape) == 4 else ours.shape
    if " x ".join(map(str, grid[:3])) not in shape_line:
        return f"shadie info says {shape_line.strip()!r} for shape {ours.shape}"
    return None


def compare(path: Path) -> Result:
    """Read `path` both ways and classify it (`CLASSES`)."""
    ours, theirs = read_ours(path), read_sitk(path)
    if ours.error and " series here: " in ours.error and theirs.series:
        # a folder of several series: ours refuses to guess, SimpleITK reads the first;
        # compare that one, picked with series=
        ours = read_ours(path, series=theirs.series)
        picked = f"with series= SimpleITK's first, {theirs.series}"
        if ours.error:
            ours.error += f" ({picked})"
        else:
            ours.notes.insert(0, f"read {picked} (without: 'several series here')")
    name = name_of(path)
    hints = header_hints(path)
    info = _info_problem(path, ours)
    extra = [info] if info else []
    if ours.error is not None and theirs.error is not None:
        cls, detail = "both refuse", f"ours: {ours.error} | sitk: {theirs.error}"
    elif ours.error is not None:
        cls, detail = "we refuse", f"ours: {ours.error}"
    elif theirs.error is not None:
        cls, detail = "sitk refuses", f"sitk: {theirs.error}"
    else:
        found = differences(ours, theirs) + extra
        extra = []
        notes = [*ours.notes, *(f"sitk: {n}" for n in theirs.notes)]
        if found:
            cls, detail = "differ", "; ".join(found + ([f"notes: {'; '.join(notes)}"]
                                                       if notes else []))
        else:
            cls, detail = "agree", "; ".join(notes)
    if extra:
        detail += " | " + "; ".join(extra)
    return Result(path=path, name=name, cls=cls, detail=detail, ours=ours, sitk=theirs,
                  hints=hints)


def main(argv: list[str]) -> int:
    wanted = set(argv)
    results = [compare(path) for path in corpus_files()
               if not wanted or name_of(path) in wanted]
    for result in results:
        mark = " (deliberate)" if result.name in DELIBERATE else ""
        print(result.line() + mark)
    if not wanted:
        for path, reason in skipped():
            print(f"{'skipped':<12} {name_of(path)}: {reason}")
    counts = Counter(r.cls for r in results)
    print("summary: " + ", ".join(f"{counts[c]} {c}" for c in CLASSES)
          + f"; {sum(r.name in DELIBERATE for r in results)} deliberate"
          + ("" if wanted else f"; {len(skipped())} files skipped"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
