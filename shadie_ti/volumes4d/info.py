"""`shadie info PATH`: what a file or folder holds, as the renderer will see it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .dataset import DataError, Dataset, Options, format_bytes, non_finite_text, warnings_of
from .phases import describe as describe_phase
from .registry import READERS, resolve_path


def _is_structure_set(path: Path) -> bool:
    from .rtstruct import RT_STRUCTURE_SET_STORAGE

    return _sop_class(path) == RT_STRUCTURE_SET_STORAGE


def _segments(path: Path) -> dict[int, str]:
    """A DICOM SEG file's segments (number -> label); {} for any other file."""
    from .dicom_slices import SEGMENTATION_STORAGE, has_preamble

    if not (has_preamble(path) or path.suffix.lower() == ".dcm"):
        return {}
    import warnings

    import pydicom

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = pydicom.dcmread(path, stop_before_pixels=True,
                                 specific_tags=["SOPClassUID", "SegmentSequence"])
            if str(ds.get("SOPClassUID", "")) != SEGMENTATION_STORAGE:
                return {}
            return {int(item.SegmentNumber): str(item.get("SegmentLabel", "") or "")
                    for item in ds.get("SegmentSequence", []) if "SegmentNumber" in item}
    except Exception:  # noqa: BLE001 - the reader says what is wrong with the file
        return {}


def read_any(path: str | Path) -> tuple[Dataset, str]:
    """The dataset at `path` as its reader returns it, and the reader: a folder of phases
    (several series of one scan, or a folder per phase) as the data4d it makes; a DICOM
    SEG as its first segment."""
    resolved = resolve_path(Path(path))
    segments = _segments(resolved) if resolved.is_file() else {}
    options = Options(kind="data4d", segment=min(segments) if len(segments) > 1 else None)
    for reader in READERS:
        if reader.sniff(resolved):
            dataset, _ = reader.read(resolved, options)
            return dataset, reader.name
    raise DataError(f"{resolved}: error: no reader for this file")


#: `shadie info` shows an ROI's voxel count's volume beside its contours' where they
#: differ by more than this share
VOLUME_DIFFERENCE = 0.01


def describe_structures(path: Path) -> str:
    """An RT Structure Set: each ROI's number, name, type, colour and volume in cc from
    its contours, as planning systems report it (`rtstruct.contour_volume`), and the
    volume its voxels fill on the grid of the image it was drawn on (or, without that
    image here, of its own at 1 mm) where the two differ by more than 1 %."""
    from . import rtstruct
    from .dicom import structure_grid

    try:
        structures = rtstruct.read(path)
        grid = structure_grid(structures, path.parent)
    except rtstruct.StructureError as err:
        raise DataError(str(err)) from None
    lines = [f"{path}", f"  format       DICOM RT Structure Set"
                        f"{f' {structures.label!r}' if structures.label else ''}, "
                        f"{len(structures.rois)} ROIs, drawn on {grid.on}"]
    lines += [f"  warning      {w.split(': warning: ', 1)[-1]}" for w in grid.warnings]
    lines.append("  ROIs         number  name  type  colour  volume (contours; voxels where "
                 "they differ by over 1 %)")
    for roi in structures.rois:
        colour = "-" if roi.colour is None else "/".join(map(str, roi.colour))
        try:
            roi = structures.with_contours(roi)
            contoured = rtstruct.contour_volume(roi, grid.slice_step, path).cc
            volume = f"{contoured:.2f} cc"
            on = grid.for_roi(roi, path, 1.0)
            assert on is not None
            voxels = rtstruct.volume_cc(rtstruct.rasterise(roi, *on, path), on[0])
            if abs(voxels - contoured) > VOLUME_DIFFERENCE * contoured:
                volume += f" ({voxels:.2f} cc in voxels)"
        except rtstruct.StructureError as err:
            volume = str(err).split(": error: ", 1)[-1]
        lines.append(f"  roi          {roi.number}  {roi.name}  {roi.kind or '-'}  {colour}  "
                     f"{volume}")
    return "\n".join(lines)


def orientation_code(affine: np.ndarray) -> str:
    """The patient direction each voxel axis runs towards, e.g. 'LPS' for an axial CT."""
    letters = (("L", "R"), ("P", "A"), ("S", "I"))
    code = ""
    for column in affine[:3, :3].T:
        axis = int(np.argmax(np.abs(column)))
        code += letters[axis][0 if column[axis] > 0 else 1]
    return code


def _export_lines(folder: Path) -> list[str]:
    """A DICOM folder's objects, a count then one a line (`export.describe`), where it
    holds more than one image volume: [] for a folder of one series, or of no DICOM."""
    from . import export
    from .dicom import DicomSeriesReader

    if not DicomSeriesReader().sniff(folder):
        return []
    found = export.scan(folder)
    if not found.is_export:
        return []
    objects = f"{found.count} object{'s' if found.count != 1 else ''}"
    return [f"  format       a DICOM export: {objects}", *export.describe(found)]


def describe(path: str | Path) -> str:
    """What `shadie info PATH` prints: a dataset as the renderer reads it; a structure set's
    ROIs; an RT Plan; a planning export's every object, then what data3d or data4d reads
    of it (or why neither reads it without series= or modality=)."""
    from . import export

    resolved = resolve_path(Path(path))
    if resolved.is_file() and _is_structure_set(resolved):
        return describe_structures(resolved)
    if resolved.is_file() and _sop_class(resolved) in (export.RT_PLAN_STORAGE,
                                                       export.RT_ION_PLAN_STORAGE):
        return "\n".join([f"{path}", "  format       DICOM RT Plan",
                          *export.plan_lines(export.plan(resolved))])
    from .dicom import shared_folder_scans

    with shared_folder_scans():  # the listing and the volume read one scan of the headers
        objects = _export_lines(resolved) if resolved.is_dir() else []
        if not objects:
            return _describe_dataset(path)
        try:
            described = _describe_dataset(path).split("\n")[1:]
            described[0] = described[0].replace("  format       ", "  reads as     ", 1)
        except DataError as err:  # several objects and no one volume: what to choose
            described = [f"  reads as     no one volume: "
                         f"{str(err).split(': error: ', 1)[-1]}"]
    return "\n".join([f"{path}", *objects, *described])


def _sop_class(path: Path) -> str:
    from .dicom_slices import has_preamble, sop_class

    return sop_class(path) if has_preamble(path) or path.suffix.lower() == ".dcm" else ""


def _describe_dataset(path: str | Path) -> str:
    dataset, reader = read_any(path)
    lines = [f"{path}", f"  format       {reader}: {dataset.source}"]
    segments = dataset.metadata.get("segments") or {}
    if segments:  # a DICOM SEG: what segment= takes; the lines below describe the first
        lines.append("  segments     " + ", ".join(
            f"{n} {label!r}" + (" (below)" if n == min(segments) and len(segments) > 1
                                else "") for n, label in sorted(segments.items())))
    if reader == "image":
        rows, cols = dataset.values.shape[:2]
        table = "a 1D table (data1d, data1d_rgba)" if 1 in (rows, cols) else \
            "a 2D image (data2d, data2d_rgba)"
        lines.append(f"  shape        {cols} x {rows} pixels: {table}")
        lines.append("  values       colours in [0, 1] as _rgba; 0-255 grey otherwise")
        return "\n".join(lines)
    shape = dataset.grid_shape
    lines.append(f"  shape        {' x '.join(map(str, shape))}"
                 + (f" x {dataset.frames} frames" if dataset.frames else "")
                 + (" (RGBA)" if dataset.rgba else ""))
    if dataset.dims == 3:
        affine = dataset.voxel_to_patient()
        spacing = np.linalg.norm(affine[:3, :3], axis=0)
        direction = affine[:3, :3] / spacing
        lines.append("  spacing      " + " x ".join(f"{s:g}" for s in spacing) + " mm"
                     + ("" if dataset.affine is not None else " (no geometry: unit spacing)"))
        lines.append("  origin       (" + ", ".join(f"{o:.2f}" for o in affine[:3, 3])
                     + ") mm, LPS")
        oblique = not np.allclose(np.abs(direction), np.eye(3)[:, np.argmax(np.abs(direction),
                                                                            axis=0)], atol=1e-4)
        lines.append(f"  orientation  {orientation_code(affine)}"
                     + (" (oblique)" if oblique else "")
                     + "  rows of the direction matrix: "
                     + "; ".join(" ".join(f"{v:.3f}" for v in row) for row in direction))
        extent = spacing * np.array(shape)
        lines.append("  extent       " + " x ".join(f"{e:.1f}" for e in extent) + " mm")
    if dataset.frames:
        times = dataset.frame_times
        lines.append(f"  frames       {dataset.frames}"
                     + (", times " + ", ".join(f"{t:g}" for t in times) + " s" if times else ""))
        phases = dataset.metadata.get("phases")
        if phases:  # a volume per phase: the rule that ordered them, and each
            lines.append(f"  phases       ordered by {phases[0]['key']}")
            for n, phase in enumerate(phases):
                value = describe_phase(phase["key"], phase["value"])
                lines.append(f"  phase {n:<6} {phase['label']}{f'  ({value})' if value else ''}")
    lo, hi = dataset.value_range
    lines.append(f"  values       {lo:g} to {hi:g}" + (f" {dataset.units}" if dataset.units
                                                       else ""))
    # what the reader assumed, and what a shader will read where values are not finite
    # (as `readers.as_declared` replaces them; `outside=` may change the NaN value)
    notes = [text.split(": warning: ", 1)[-1] for text in warnings_of(dataset)]
    notes += [text for text in [non_finite_text(dataset.values, None)] if text]
    lines.extend(f"  warning      {note}" for note in notes)
    count = int(np.prod(dataset.values.shape))
    lines.append(f"  memory       {format_bytes(count * 4)} as float32, "
                 f"{format_bytes(count * 2)} as float16")
    return "\n".join(lines)
