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

The steps live in four rooms: `dicom_slices.py` (1-3, with the thresholds above),
`dicom_series.py` (4-7), `dicom_pixels.py` (8), and this module, which runs them
(`DicomSeriesReader`, `DicomFileReader`, `read_datasets`) and reads RT Structure Sets
on the grid of their CT (`roi=`). Imports numpy and pydicom only; knows nothing of
shaders or Taichi.
"""

from __future__ import annotations

import contextlib
import functools
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from itertools import islice
from pathlib import Path

import numpy as np

from ..forking import ChildLost, Forked, fork_safe
from .dataset import DataError, Dataset, Options, check_memory
from .dicom_pixels import pixel_source
from .dicom_series import (
    assume_geometry,
    check_alike,
    check_same_grid,
    choose_units,
    counted_warnings,
    frame_label,
    only_phases,
    phase_order,
    series_units,
    slice_affine,
    sort_and_check,
    split_frames,
    times_of_frames,
    unit_label,
    units_listing,
)
from .dicom_slices import (
    RT_DOSE_STORAGE,
    SNIFF_FILES,
    Caught,
    DicomImage,
    folder_files,
    has_preamble,
    interpret_header,
    one_segment,
    pydicom_errors,
    read_image_header,
    reason_of,
    sop_class,
)
from .stream import FrameSource, computed_source, read_whole


def _assemble(images: list[DicomImage], where: Path, options: Options, kind: str,
              force: bool = False) -> tuple[Dataset, np.dtype]:
    """Steps 4-8: one Dataset from the image headers found at `where`."""
    units = choose_units(images, where, options)
    phases: list[dict] = []
    left_out: list[list[DicomImage]] = []
    if len(units) > 1:
        units, left_out = only_phases(units)
        units, phases = phase_order(units, where)
    images = [image for unit in units for image in unit]
    seen: dict[str, Path] = {}
    for image in images:
        if image.sop_uid and image.sop_uid in seen:
            raise DataError(f"{where}: error: the same image twice: {seen[image.sop_uid].name} "
                            f"and {image.path.name} (SOPInstanceUID {image.sop_uid})")
        seen[image.sop_uid] = image.path
    slices = [s for image in images for s in image.slices]
    if any(s.segment is not None for s in slices):
        slices = one_segment(slices, images, where, options)
    elif options.segment is not None:
        raise DataError(f"{where}: error: segment={options.segment!r} applies to a DICOM SEG, "
                        f"and this is {images[0].modality or 'an image'}")
    slices, warnings = assume_geometry(slices, where)
    warnings = counted_warnings([w for image in images for w in image.warnings] + warnings, where)
    if left_out:
        warnings.append(f"{where}: warning: not a phase (no phase attribute, no percentage "
                        f"in its description), left out of the 4D: {units_listing(left_out)}")
    directions = check_alike(slices, where)
    if phases:  # a volume per phase: each its own frame
        frames = [sort_and_check([s for image in unit for s in image.slices],
                                  directions[:, 2], where) for unit in units]
        key = phases[0]["key"]
        check_same_grid(frames, [p["label"] for p in phases], where, "phases")
    else:
        frames, key = split_frames(slices, directions[:, 2], where)
        frames = [sort_and_check(frame, directions[:, 2], where) for frame in frames]
        check_same_grid(frames, [frame_label(key, f, n) for n, f in enumerate(frames)],
                         where)
    first = frames[0][0]
    grid = (first.columns, first.rows, len(frames[0]))
    shape = (len(frames), *grid) if len(frames) > 1 else grid
    check_memory(where, shape, options.dtype)
    values = pixel_source(frames, shape, where, force, warnings)
    affine = slice_affine(frames[0], directions)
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
                      affine=affine, frame_times=times_of_frames(frames), units=head.units,
                      source=source, metadata=metadata)
    stored = np.result_type(*{image.stored for image in images})
    return dataset, stored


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
            with Caught():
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
        images, others, skipped = folder_images(path)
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


#: inside `shared_folder_scans`: per folder, what `folder_images` found and the files'
#: fingerprint (`_fingerprint`) it found it in; None outside
_SCANS: dict[Path, tuple[tuple, tuple[list[DicomImage], list[Path], int]]] | None = None


@contextlib.contextmanager
def shared_folder_scans():
    """Within it, the datasets read from one folder share its scan (steps 1-2): a shader
    reading the CT, the dose and an ROI of one planning export reads each header once, not
    three times (1,293 files: about 0.6-1 s a scan). A scan is reused only while every
    file's name, size, modification time and inode are as they were; it is forgotten
    when the block ends, so a later read sees the folder as it is then."""
    global _SCANS
    outer = _SCANS
    if outer is None:
        _SCANS = {}
    try:
        yield
    finally:
        if outer is None:
            _SCANS = None


def folder_images(folder: Path) -> tuple[list[DicomImage], list[Path], int]:
    """Steps 1-2 for a folder: its images' headers, its other DICOM objects (RT Structure
    Sets, RT Plans, ...), and how many files are not DICOM (within `shared_folder_scans`,
    a scan of the same files made before)."""
    files = folder_files(folder)
    if not files:
        raise DataError(f"{folder}: error: the folder is empty")
    indexed = len(files) >= INDEX_FILES
    if _SCANS is None and not indexed:
        return _scan(files)
    key = Path(os.path.realpath(folder))
    fingerprint = _fingerprint(files)
    known = _SCANS.get(key) if _SCANS is not None else None
    if known is not None and fingerprint is not None and known[0] == fingerprint:
        found = known[1]
    elif indexed and fingerprint is not None:
        found = _indexed_scan(folder, files, fingerprint)
    else:
        found = _scan(files)
    if _SCANS is not None and fingerprint is not None:
        _SCANS[key] = (fingerprint, found)
    return list(found[0]), list(found[1]), found[2]


#: a folder of at least this many files keeps an index of its headers in the cache
#: folder (`caches.cache_dir()/dicom-headers`), so a later process reads none of them
#: again while no file changed: a 4D CT's 1,293 headers take about 1 s to read
INDEX_FILES = 64
#: indexes kept (the least recently written go first)
INDEX_KEEP = 32
#: bumped when what an index holds changes; the package version and the source of the
#: modules that read headers (`_reader_digest`) are part of the key too
INDEX_FORMAT = 1


@functools.lru_cache(maxsize=1)
def _reader_digest() -> str:
    """A digest of the modules that turn a file into a `DicomImage`: an index made by
    other code (a development tree between versions) is not read."""
    import hashlib

    from . import dicom_header, dicom_slices

    digest = hashlib.sha256()
    for module in (dicom_header, dicom_slices):
        digest.update(Path(module.__file__ or "").read_bytes())
    return digest.hexdigest()


def _indexed_scan(folder: Path, files: list[Path], fingerprint: tuple
                  ) -> tuple[list[DicomImage], list[Path], int]:
    """`_scan` of a large folder through its index: the index's scan if it was made from
    files of the same names, sizes, modification times and inodes by this version, with
    the folder named the same way (the headers hold the files' paths as given: a relative
    folder from the same working folder), else a scan, then written as the index
    (atomically). An index that cannot be read is made again; one that cannot be written
    is left out."""
    import hashlib
    import pickle

    from .. import atomic
    from ..caches import cache_dir
    from ..version import __version__

    named = (os.path.realpath(folder), str(folder),
             "" if os.path.isabs(folder) else os.getcwd())
    where = cache_dir() / "dicom-headers"
    path = where / f"{hashlib.sha256(repr(named).encode()).hexdigest()[:24]}.pickle"
    key = (INDEX_FORMAT, __version__, _reader_digest(), named, fingerprint)
    try:
        with open(path, "rb") as handle:
            saved_key, found = pickle.load(handle)
        if saved_key == key:
            return found
    except Exception:  # noqa: BLE001 - absent, torn or from elsewhere: scan again
        pass
    found = _scan(files)
    try:
        atomic.write_bytes(path, pickle.dumps((key, found), protocol=pickle.HIGHEST_PROTOCOL))
        kept = sorted(where.glob("*.pickle"), key=lambda p: p.stat().st_mtime, reverse=True)
        for old in kept[INDEX_KEEP:]:
            old.unlink(missing_ok=True)
    except OSError:
        pass
    return found


def _fingerprint(files: list[Path]) -> tuple | None:
    """The files' names, sizes, modification times and inodes (None if one cannot be
    read)."""
    try:
        return tuple((f.name, st.st_size, st.st_mtime_ns, st.st_ino)
                     for f in files for st in (os.stat(f),))
    except OSError:
        return None


#: a folder of at least this many files has its headers read by two processes, where a
#: fork is safe (`forking.fork_safe`: a first load, before Taichi starts): this one from
#: the first file on, a forked child from the last one back, each taking the next file
#: until they meet (a 4D CT's 1,293 headers: 0.6-1.1 s alone)
SPLIT_FILES = 256


def _scan(files: list[Path]) -> tuple[list[DicomImage], list[Path], int]:
    """Steps 1-2 for these files, in their order: the images' headers, the other DICOM
    objects, how many files are not DICOM. A large folder is read by two processes,
    where that is safe: this one takes files from the front and a forked child from the
    back, one at a time, until they meet, so neither waits for the other when one's
    files are slower (a folder's RT Dose and structure set files go to pydicom, whose
    import alone takes 0.25-0.5 s, and sort last). An error is the first file's in
    order either way: this process's files all come before the child's, and the child,
    going backwards, stops at its first. A child that dies leaves its files to this
    process."""
    if len(files) < SPLIT_FILES or not fork_safe():
        return _scan_part(files)
    import mmap
    from multiprocessing import Lock

    ends = np.frombuffer(mmap.mmap(-1, 16), np.int64)  # shared: [front, back) not taken
    ends[:] = (0, len(files))
    lock = Lock()

    def take(front: bool) -> int | None:
        if not lock.acquire(timeout=LOCK_WAIT):
            return None  # the child died holding it: what is left is read here, after
        try:
            if ends[0] >= ends[1]:
                return None
            if front:
                ends[0] += 1
                return int(ends[0]) - 1
            ends[1] -= 1
            return int(ends[1])
        finally:
            lock.release()

    with Forked(_scan_taking, files, take, False) as child:
        first = _scan_taking(files, take, True)
        try:
            second = child.result()
        except ChildLost:
            second = None
    front, back = int(ends[0]), int(ends[1])
    # what neither took (none, unless the child died), then the child's, or all it took
    middle = _scan_part(files[front:back if second is not None else len(files)])
    second = second or ([], [], 0)
    return (first[0] + middle[0] + second[0], first[1] + middle[1] + second[1],
            first[2] + middle[2] + second[2])


#: seconds the two readers of a folder wait for their lock (held for microseconds): a
#: child killed while it held the lock leaves the rest to the parent
LOCK_WAIT = 10.0


def _scan_taking(files: list[Path], take, front: bool
                 ) -> tuple[list[DicomImage], list[Path], int]:
    """`_scan_part` of the files `take(front)` gives, one at a time, in file order."""
    images: list[DicomImage] = []
    others: list[Path] = []
    skipped = 0
    while (i := take(front)) is not None:
        skipped += _add(files[i], images, others)
    if not front:
        images.reverse()
        others.reverse()
    return images, others, skipped


def _scan_part(files: list[Path]) -> tuple[list[DicomImage], list[Path], int]:
    images: list[DicomImage] = []
    others: list[Path] = []
    skipped = sum(_add(file, images, others) for file in files)
    return images, others, skipped


def _add(file: Path, images: list[DicomImage], others: list[Path]) -> int:
    """The file's header in `images`, or the file in `others` (a DICOM object that is no
    image); 1 for a file that is not DICOM, else 0."""
    if not has_preamble(file):
        return 1
    image = read_image_header(file)
    if image is None:
        others.append(file)
    else:
        images.append(image)
    return 0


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


def _read_roi(structure_path: Path, images: list[DicomImage], folder: Path, options: Options
              ) -> tuple[Dataset, np.dtype]:
    """`roi=`: the ROI of the structure set as a signed distance in mm (negative inside)
    or, with `mask=True`, 0/1, on the grid of the images its contours were drawn on (in
    `folder`), or on one of its own at `spacing=` mm (rtstruct.py)."""
    from . import rtstruct

    assert options.roi is not None
    try:
        structures = rtstruct.read(structure_path)
        roi = structures.find(options.roi)
        grid = structure_grid(structures, folder, images, options.series)
        found = grid.for_roi(roi, structure_path, options.spacing)
        if found is None:
            named = (f"series {structures.series_uid}" if structures.series_uid
                     else "no image series")
            raise DataError(f"{structure_path}: error: its contours were drawn on {named}, "
                            f"which is not in {folder}; put the structure set beside its "
                            f"images, or give spacing= (mm) for a grid of its own")
        affine, shape = found
        spacing = tuple(float(v) for v in np.linalg.norm(affine[:3, :3], axis=0))
        on = f"on the grid of {grid.on}" if grid.affine is not None else \
            f"on a grid of its own, {spacing[0]:g} x {spacing[1]:g} x {spacing[2]:g} mm"
        mask = rtstruct.rasterise(roi, affine, shape, structure_path,
                                  fraction=options.mask == "fraction")
        values: np.ndarray | FrameSource
        if options.mask == "fraction":
            values, what, units = mask, "share of each voxel inside", ""
        elif options.mask:
            values, what, units = mask.astype(np.float32), "0/1 mask", ""
        else:
            rtstruct.check_boundary(mask, structure_path, roi.name)
            # computed when the values are streamed (0.5 s for a tumour on the sample
            # grid), so a load reads it beside the kernel's compile (`side_read`)
            values = computed_source(mask.shape, functools.partial(
                rtstruct.signed_distance, mask, spacing, structure_path, roi.name),  # type: ignore[arg-type]
                structure_path)
            what, units = "signed distance, mm, negative inside", "mm"
        contoured = rtstruct.contour_volume(roi, grid.slice_step, structure_path).cc
    except rtstruct.StructureError as err:
        raise DataError(str(err)) from None
    source = (f"RT Structure Set {structure_path.name} ROI {roi.number} '{roi.name}' ({what}) "
              f"{on}")
    metadata = {"modality": "RTSTRUCT", "roi": roi.name, "roi_number": roi.number,
                "roi_type": roi.kind, "volume_cc": contoured,
                "voxel_volume_cc": rtstruct.volume_cc(mask, affine),
                "frame_of_reference_uid": structures.frame_of_reference,
                "warnings": list(grid.warnings)}
    if not options.mask:  # beyond the grid is outside the ROI: the largest distance
        metadata["outside"] = "maximum"
    return Dataset(values=values, dims=3, spacing=spacing, affine=affine,
                   units=units, source=source, metadata=metadata), np.dtype(np.float32)


@dataclass
class StructureGrid:
    """Where a structure set's ROIs are filled (`structure_grid`): the grid of the image
    series its contours were drawn on, or, where that series is absent or incomplete,
    a grid of each ROI's own (`rtstruct.own_grid`), and the warnings to say why."""

    #: the image's grid; None: each ROI on a grid of its own
    affine: np.ndarray | None
    shape: tuple[int, int, int] | None
    #: what the contours were drawn on, as `shadie info` says it
    on: str
    warnings: list[str] = field(default_factory=list)
    #: a grid of its own: the in-plane spacing (x, y) mm and a voxel centre (mm) of the
    #: present slices it keeps (None: no slices of the series here)
    pitch: tuple[float, float] | None = None
    align: np.ndarray | None = None
    #: the image's slice step, mm (the slab of an ROI drawn on one plane)
    slice_step: float | None = None

    def for_roi(self, roi, where: Path, spacing: float | None = None
                ) -> tuple[np.ndarray, tuple[int, int, int]] | None:
        """The grid `roi` is filled on: the image's; else one of its own at the present
        slices' spacing, else at `spacing` mm; None when neither is known."""
        from . import rtstruct

        if self.affine is not None:
            assert self.shape is not None
            return self.affine, self.shape
        pitch = spacing if spacing is not None else self.pitch
        if pitch is None:
            return None
        return rtstruct.own_grid([roi], pitch, where, self.align)


def structure_grid(structures, folder: Path, images: list[DicomImage] | None = None,
                   series: str | int | None = None) -> StructureGrid:
    """The grid of the image series a structure set's contours were drawn on (or the one
    `series=` names), found among the `images` of `folder` (read when not given).

    The series is complete when every image the structure set names (its series' list
    and its contours' images) is here; when some are missing, the ROIs are filled on a
    grid of their own at the present slices' in-plane spacing, with a warning naming the
    missing planes (`series=` naming that series is an error instead): the image's grid
    lacks planes the contours lie on. A series of another frame of reference than the
    structure set's is used with a warning naming both."""
    if images is None:
        images = folder_images(folder)[0]
    where = structures.path
    if series is not None:
        chosen = choose_units([i for i in images if (i.modality or "").upper() != "RTDOSE"],
                              folder, Options(series=series, kind="data3d"))
        series_uid = chosen[0][0].series_uid
    else:
        series_uid = drawn_on(structures, images)
    referenced = [i for i in images if i.series_uid == series_uid]
    if not referenced:
        return StructureGrid(None, None, f"series {structures.series_uid} (not in {folder})"
                             if structures.series_uid else "no image series it names")
    unit = [u for u in series_units(referenced) if u[0].series_uid == series_uid][0]
    label = unit_label(unit)
    warnings = []
    theirs = str(referenced[0].metadata.get("frame_of_reference_uid") or "")
    if structures.frame_of_reference and theirs and theirs != structures.frame_of_reference:
        warnings.append(f"{where}: warning: its frame of reference "
                        f"{structures.frame_of_reference} is not that of {label} ({theirs}): "
                        f"the ROIs are placed on that series as if they were one")
    named = structures.named_images
    present = {i.sop_uid for i in referenced}
    missing = named - present if named & present or series_uid == structures.series_uid \
        else set()
    if missing:
        count = f"{len(named) - len(missing)} of the {len(named)} images it names"
        planes = _missing_planes(structures.image_planes(missing))
        if series is not None:
            raise DataError(f"{where}: error: series {series!r} is incomplete in {folder}: "
                            f"{count} are here; missing: {planes}")
        first = referenced[0].slices[0]
        pitch = (first.pixel_spacing[1], first.pixel_spacing[0])
        warning = (f"{where}: warning: its image series is incomplete in {folder} ({label}: "
                   f"{count}; missing: {planes}): the ROIs are filled on grids of their own "
                   f"from the contours, {pitch[0]:g} x {pitch[1]:g} mm in plane as the "
                   f"present slices")
        return StructureGrid(None, None, f"{label}, {count} (incomplete)",
                             [*warnings, warning], pitch, first.position, first.thickness)
    grid, _ = _assemble(referenced, folder, Options(series=series_uid, kind="data3d"),
                        "series")
    if grid.frames:
        raise DataError(f"{where}: error: the structure set's image series "
                        f"{series_uid} has {grid.frames} frames; ROIs are 3D")
    affine = grid.affine
    assert affine is not None
    shape = grid.grid_shape
    return StructureGrid(affine, (shape[0], shape[1], shape[2]), label, warnings,
                         slice_step=float(np.linalg.norm(affine[:3, 2])))


#: planes `_missing_planes` names before it counts the rest
PLANES_SHOWN = 4


def _missing_planes(planes: dict[str, float | None]) -> str:
    """The missing images' planes in a few words: runs of evenly spaced planes as
    `z -150 to -3 mm`, single planes as `z 12 mm`, and how many images no contour names
    (so their planes are not known)."""
    known = sorted({round(z, 2) for z in planes.values() if z is not None})
    unknown = sum(z is None for z in planes.values())
    steps = np.diff(known)
    step = float(np.median(steps)) if len(steps) else 0.0
    runs: list[list[float]] = []
    for z in known:
        if runs and abs(z - runs[-1][-1] - step) <= 0.01 + 0.05 * step:
            runs[-1].append(z)
        else:
            runs.append([z])
    words = [f"z {r[0]:g} mm" if len(r) == 1 else f"z {r[0]:g} to {r[-1]:g} mm"
             for r in runs[:PLANES_SHOWN]]
    if len(runs) > PLANES_SHOWN:
        words.append(f"{sum(len(r) for r in runs[PLANES_SHOWN:])} planes more")
    text = f"the planes {', '.join(words)}" if words else ""
    if any(len(r) > 1 for r in runs):
        text += f" ({step:g} mm apart)"
    if unknown:
        text += (" and " if text else "") + \
            f"{unknown} image{'s' if unknown != 1 else ''} no contour lies on"
    return text


def drawn_on(structures, images: list[DicomImage]) -> str:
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
    with Caught():  # a UID longer than DICOM allows: pydicom warns as it names it
        name = UID(found).name
    printable = "".join(c if c.isprintable() else "?" for c in name)
    return f"{path.name}: {printable[:64]}{'...' if len(printable) > 64 else ''}"


def _read_file(path: Path, options: Options) -> tuple[Dataset, np.dtype]:
    if options.roi is not None:  # an RT Structure Set: its images beside it
        images, _, _ = folder_images(path.parent)
        return _read_roi(path, images, path.parent, options)
    force = not has_preamble(path)
    image = read_image_header(path, force=force)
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
            image = interpret_header(ds, item, False, None, 0)
        except pydicom_errors() + (UnicodeDecodeError,) as err:
            raise DataError(f"{item}: error: not a readable DICOM dataset ({reason_of(err)})"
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
