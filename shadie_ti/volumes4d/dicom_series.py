"""DICOM images as series and frames (docs/data.md; steps 4-7 of `dicom.py`): images
grouped into series (`series=` picks one), series told apart as phases of a 4D CT,
geometry assumed where a file lacks it, slices checked alike, split into frames and
sorted along the normal, frames checked on one grid, the affine. The thresholds are
`dicom.py`'s (`dicom_slices`). Imports numpy only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .dataset import DataError, Options
from .dicom_slices import (
    ASSUMED,
    DRIFT_FRACTION,
    GAP_FACTOR,
    LATERAL_FRACTION,
    ORIENTATION_TOLERANCE,
    POSITION_TOLERANCE_MM,
    SPACING_TOLERANCE,
    TEMPORAL_KEYS,
    UNEVEN_ABSOLUTE_MM,
    UNEVEN_RELATIVE,
    DicomImage,
    Slice,
    fmt,
    stacked_slices,
)
from .phases import PHASE_KEYS, Phase, describe, description_percent, order


def series_units(images: list[DicomImage]) -> list[list[DicomImage]]:
    """The volumes a folder's images make, in the order of their SeriesNumber: a series
    of classic slices is one, a multi-frame file (an RT Dose, an enhanced CT) one each."""
    by_uid: dict[str, list[DicomImage]] = {}
    for image in images:
        by_uid.setdefault(image.series_uid, []).append(image)
    units: list[list[DicomImage]] = []
    for group in by_uid.values():
        if any(image.multi_frame for image in group):
            units += [[image] for image in sorted(group, key=lambda i: i.path.name)]
        else:
            units.append(group)
    return sorted(units, key=lambda u: (u[0].series_number is None, u[0].series_number or 0,
                                        u[0].series_uid, u[0].path.name))


def unit_label(unit: list[DicomImage]) -> str:
    """A volume as a DICOM browser lists it: modality, description, series number, its
    slices or frames, and its phase where its header names one."""
    head = unit[0]
    parts = [head.modality or "?"]
    if head.description:
        parts.append(f"'{head.description}'")
    if head.series_number is not None:
        parts.append(f"series {head.series_number}")
    count = sum(len(image.slices) for image in unit)
    parts.append(f"{count} {'frame' if head.multi_frame else 'slice'}{'s' if count != 1 else ''}"
                 + (f" in {head.path.name}" if head.multi_frame else ""))
    if head.metadata.get("dose_summation"):
        parts.append(f"{head.metadata['dose_summation']} dose")
    for key in PHASE_KEYS:
        if key in head.phase:
            parts.append(f"{key} {describe(key, head.phase[key])}")
            break
    named = 2 if head.description else 1
    return ", ".join([" ".join(parts[:named])] + parts[named:])


def _by_series(units: list[list[DicomImage]]) -> list[list[list[DicomImage]]]:
    """The volumes grouped by SeriesInstanceUID, in order of first appearance (an RT Dose
    per phase is one file each, all of one series)."""
    groups: dict[str, list[list[DicomImage]]] = {}
    for unit in units:
        groups.setdefault(unit[0].series_uid, []).append(unit)
    return list(groups.values())


def _series_label(group: list[list[DicomImage]]) -> str:
    """One series as a DICOM browser lists it: `unit_label` for one volume; for several
    (one file per phase) how many, of what, over which phases."""
    if len(group) == 1:
        return f"{unit_label(group[0])} ({group[0][0].series_uid})"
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


def units_listing(units: list[list[DicomImage]]) -> str:
    return "; ".join(_series_label(group) for group in _by_series(units))


def _matches(unit: list[DicomImage], series: str | int) -> bool:
    head = unit[0]
    text = str(series).strip()
    return (text == head.series_uid
            or (head.series_number is not None and text == str(head.series_number))
            or (bool(head.description) and text.casefold() == head.description.casefold())
            or (head.multi_frame and text == head.path.name))


def choose_units(images: list[DicomImage], where: Path, options: Options) -> list[list[DicomImage]]:
    """Step 4: the volume (or, for data4d, the phases) a declaration reads from a folder's
    images: `modality=` keeps that modality's, `series=` the one its UID, number,
    description (or an RT Dose's file name) names; else the one image volume (an RT Dose
    beside a CT is not an image series: `modality='RTDOSE'` reads it); data4d takes
    every volume as a phase, in the order `phases.order` finds. Anything else is an
    error listing what is here, as a DICOM browser would."""
    units = series_units(images)
    everything = units_listing(units)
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
                            f"is here: {units_listing(units)}")
        if len(chosen) > 1 and options.kind != "data4d":
            if len(_by_series(chosen)) == 1:  # one file per phase: name the file
                raise DataError(f"{where}: error: series {options.series!r} is "
                                f"{len(chosen)} volumes: {units_listing(chosen)}; read them as "
                                f"the phases of one data4d, or name one file (its path)")
            raise DataError(f"{where}: error: {len(_by_series(chosen))} series are "
                            f"{options.series!r}: {units_listing(chosen)}; name one by its "
                            f"SeriesInstanceUID")
        units = chosen
    if len(units) > 1 and not options.modality:
        images_only = [u for u in units if (u[0].modality or "").upper() != "RTDOSE"]
        if images_only:
            units = images_only
    if len(units) == 1 or options.kind == "data4d":
        return units
    hint = ", or read them as the phases of one data4d" if _phases_alike(units) else ""
    raise DataError(f"{where}: error: {len(_by_series(units))} series here: "
                    f"{units_listing(units)}; choose one with series= (its number, "
                    f"description or UID){hint}")


def _phases_alike(units: list[list[DicomImage]]) -> bool:
    """The volumes name their phases and share a frame of reference and a slice count:
    phases of one 4D scan."""
    if not all(_has_phase(u) for u in units):
        return False
    heads = [u[0] for u in units]
    references = {h.metadata.get("frame_of_reference_uid") for h in heads}
    counts = {sum(len(i.slices) for i in u) for u in units}
    return len(references) == 1 and "" not in references and len(counts) == 1


def counted_warnings(warnings: list[str], where: Path) -> list[str]:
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


def _has_phase(unit: list[DicomImage]) -> bool:
    head = unit[0]
    return any(key in head.phase for key in PHASE_KEYS) or \
        description_percent(head.description) is not None


def only_phases(units: list[list[DicomImage]]
                ) -> tuple[list[list[DicomImage]], list[list[DicomImage]]]:
    """Where some volumes name their phase (an attribute, a percentage in the description)
    and others do not, the phases are the former: an average or MIP CT beside the phases
    of a 4D CT, a planned dose beside the dose per phase. The volumes kept and those left
    out (a warning names them)."""
    phased = [u for u in units if _has_phase(u)]
    if len(phased) < 2 or len(phased) == len(units):
        return units, []
    return phased, [u for u in units if not _has_phase(u)]


def phase_order(units: list[list[DicomImage]], where: Path
                ) -> tuple[list[list[DicomImage]], list[dict]]:
    """The phases in order (`phases.order`), and what `shadie info` lists of each. The
    volumes of one folder are phases only when they say so: RT Doses summed differently
    (DoseSummationType PLAN, BEAM, FRACTION, ...) are separate doses, and volumes that
    no phase attribute or percentage tells apart are never phases by their SeriesNumber
    or file names (an error naming them: folders of their own give phases a name order,
    `frame_folders.py`)."""
    summed = {str(u[0].metadata["dose_summation"]) for u in units
              if "dose_summation" in u[0].metadata}
    if len(summed) > 1:
        kinds = ", ".join(sorted(t or "none" for t in summed))
        raise DataError(f"{where}: error: these RT Doses are summed differently "
                        f"(DoseSummationType {kinds}): separate doses, not the phases of one: "
                        f"{units_listing(units)}; read one with series= or its file")
    found = [Phase(name=u[0].path.name if u[0].multi_frame else unit_label(u),
                   description=u[0].description, attributes=u[0].phase,
                   number=u[0].series_number) for u in units]
    ranked, key, values = order(found)
    if key in ("SeriesNumber", "name"):
        raise DataError(f"{where}: error: {len(units)} volumes here, and no phase attribute "
                        f"({', '.join(PHASE_KEYS)}) or percentage in their descriptions tells "
                        f"them apart as phases: {units_listing(units)}; read one with series=, "
                        f"or put each phase in a folder of its own (read in name order)")
    phases = [{"label": unit_label(units[i]), "key": key, "value": value}
              for i, value in zip(ranked, values)]
    return [units[i] for i in ranked], phases


def assume_geometry(slices: list[Slice], where: Path) -> tuple[list[Slice], list[str]]:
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
                slices = stacked_slices(ordered, 1.0)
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


def check_alike(slices: list[Slice], where: Path) -> np.ndarray:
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
                            f"has ImageOrientationPatient {fmt(first.orientation)} and "
                            f"{other.name} {fmt(other.orientation)}")
        if not np.allclose(other.pixel_spacing, first.pixel_spacing, rtol=SPACING_TOLERANCE,
                           atol=0):
            raise DataError(f"{where}: error: slices of different pixel spacings: {first.name} "
                            f"has {fmt(first.pixel_spacing)} mm and {other.name} "
                            f"{fmt(other.pixel_spacing)} mm")
    row, column = first.orientation[:3], first.orientation[3:]
    if (abs(np.linalg.norm(row) - 1) > ORIENTATION_TOLERANCE
            or abs(np.linalg.norm(column) - 1) > ORIENTATION_TOLERANCE
            or abs(row @ column) > ORIENTATION_TOLERANCE):
        raise DataError(f"{where}: error: ImageOrientationPatient {fmt(first.orientation)} of "
                        f"{first.name} is not two orthogonal unit vectors")
    if min(first.pixel_spacing) <= 0:
        raise DataError(f"{where}: error: PixelSpacing {fmt(first.pixel_spacing)} of "
                        f"{first.name} is not positive")
    row, column = row / np.linalg.norm(row), column / np.linalg.norm(column)
    return np.column_stack([row, column, np.cross(row, column)])


def split_frames(slices: list[Slice], normal: np.ndarray, where: Path
                  ) -> tuple[list[list[Slice]], str | None]:
    """The slices as frames of one position each, and the key that told them apart: the
    first key that makes as many frames as the most slices found at one position."""
    repeats = _most_at_one_position(slices, normal)
    if repeats == 1:
        return [slices], None
    for key in TEMPORAL_KEYS:
        if not all(key in s.temporal for s in slices):
            continue
        groups: dict[float, list[Slice]] = {}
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


def _most_at_one_position(slices: list[Slice], normal: np.ndarray) -> int:
    positions = np.sort([float(s.position @ normal) for s in slices])
    starts = np.flatnonzero(np.diff(positions) >= POSITION_TOLERANCE_MM) + 1
    return int(np.diff([0, *starts, len(positions)]).max())


def sort_and_check(slices: list[Slice], normal: np.ndarray, where: Path) -> list[Slice]:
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


def frame_label(key: str | None, frame: list[Slice], number: int) -> str:
    if key is None:
        return f"frame {number + 1}"
    value = frame[0].temporal[key]
    return f"frame {number + 1} ({key} {value:g}{' ms' if key == 'TriggerTime' else ''})"


def check_same_grid(frames: list[list[Slice]], labels: list[str], where: Path,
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


def slice_affine(ordered: list[Slice], directions: np.ndarray) -> np.ndarray:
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


def times_of_frames(frames: list[list[Slice]]) -> tuple[float, ...] | None:
    if len(frames) < 2 or not all("TriggerTime" in s.temporal for f in frames for s in f):
        return None
    return tuple(min(s.temporal["TriggerTime"] for s in frame) / 1000.0 for frame in frames)
