"""A planning export as a DICOM browser lists it (`shadie info FOLDER`, `shadie dvh`): every
object of one folder, each with what a physicist checks first.

`scan(folder)` reads the folder's headers once (`dicom.folder_images`) and returns an
`Export`:

1. image series (CT, MR, PT, ...): the planes here, and for each structure set drawn on
   one how many of the images it names are here ("1 of the 98 images RS.dcm names");
2. RT Structure Sets: label, ROI count, the series they name (and whether it is here);
3. RT Doses, one per file: grid, spacing, maximum, units, DoseSummationType (PLAN, BEAM,
   FRACTION, ...), DoseType, the phase a header names;
4. RT Plans: label, prescription (TargetPrescriptionDose of the dose references, Gy),
   fractions planned, beams with their names, radiation, energies and gantry angles;
5. other DICOM objects by their SOP class name.

`describe(export)` is the listing; `plan(path)` reads one RT Plan (`shadie info RP.dcm`).
Imports numpy and pydicom only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .dataset import DataError, Options
from .dicom_header import cut_short
from .dicom_series import series_units, unit_label
from .dicom_slices import Caught, DicomImage, pydicom_errors, reason_of, sop_class
from .phases import describe as describe_phase

RT_PLAN_STORAGE = "1.2.840.10008.5.1.4.1.1.481.5"
RT_ION_PLAN_STORAGE = "1.2.840.10008.5.1.4.1.1.481.8"


@dataclass
class ImageSeries:
    uid: str
    label: str  # as `dicom_series.unit_label` lists a volume
    modality: str
    planes: int
    #: (structure set file name, its images here, the images it names)
    named_by: list[tuple[str, int, int]] = field(default_factory=list)


@dataclass
class StructureSetObject:
    path: Path
    label: str
    rois: int
    series_uid: str
    frame_of_reference: str
    #: how many of the images it names (series list and contours) are here
    images_here: int = 0
    images_named: int = 0


@dataclass
class DoseObject:
    path: Path
    description: str  # SeriesDescription
    series_uid: str
    grid: tuple[int, int, int]
    spacing: tuple[float, float, float]
    maximum: float | None  # None: not read (`scan(maxima=False)`)
    units: str
    summation: str  # DoseSummationType: PLAN, BEAM, FRACTION, ...
    dose_type: str  # PHYSICAL, EFFECTIVE, ERROR
    frame_of_reference: str
    phase: dict = field(default_factory=dict)


@dataclass
class Beam:
    number: int
    name: str
    radiation: str
    energy: str  # the first control point's NominalBeamEnergy, MeV (or '')
    gantry: str  # an angle, or an arc 'start -> stop (CW)'


@dataclass
class PlanObject:
    path: Path
    label: str
    #: TargetPrescriptionDose of each TARGET dose reference that gives one, Gy
    prescriptions: list[float]
    fractions: int | None
    beams: list[Beam]
    structure_set_uid: str
    #: the first fraction group's BeamDose summed over its beams, times its fractions, Gy
    #: (None where it gives none)
    beam_dose_gy: float | None = None

    @property
    def prescription_gy(self) -> float | None:
        """The plan's prescription: the highest target prescription it gives (a plan
        with a boost names two); else the dose its beams deliver over its fractions;
        None when it gives neither."""
        return max(self.prescriptions) if self.prescriptions else self.beam_dose_gy


@dataclass
class Export:
    folder: Path
    series: list[ImageSeries]
    structure_sets: list[StructureSetObject]
    doses: list[DoseObject]
    plans: list[PlanObject]
    #: other DICOM objects: (file name, SOP class name)
    others: list[tuple[str, str]]

    @property
    def count(self) -> int:
        return (len(self.series) + len(self.structure_sets) + len(self.doses)
                + len(self.plans) + len(self.others))

    @property
    def is_export(self) -> bool:
        """More than one image volume, or any RT object: what `shadie info` lists first
        (other objects alone, a DICOMDIR beside one series, are not an export)."""
        return bool(self.structure_sets or self.doses or self.plans or len(self.series) > 1)


def scan(folder: Path, maxima: bool = True) -> Export:
    """Steps 1-5 for `folder` (its headers read once); without `maxima`, the RT Doses'
    values are not read (their `maximum` is None: `shadie dvh` reads the doses it
    evaluates itself)."""
    from . import rtstruct
    from .dicom import folder_images

    images, others, _ = folder_images(folder)
    series: list[ImageSeries] = []
    doses: list[DoseObject] = []
    for unit in series_units(images):
        head = unit[0]
        if (head.modality or "").upper() == "RTDOSE":
            doses.append(_dose(head, maxima))
        else:
            series.append(ImageSeries(head.series_uid, unit_label(unit), head.modality,
                                      sum(len(i.slices) for i in unit)))
    structure_sets, plans, rest = [], [], []
    for path in others:
        kind = sop_class(path)
        if kind == rtstruct.RT_STRUCTURE_SET_STORAGE:
            structure_sets.append(_structure_set(path, images, series))
        elif kind in (RT_PLAN_STORAGE, RT_ION_PLAN_STORAGE):
            plans.append(plan(path))
        else:
            rest.append((path.name, _sop_name(kind)))
    return Export(folder, series, structure_sets, doses, plans, rest)


def _sop_name(uid: str) -> str:
    from pydicom.uid import UID

    with Caught():
        return UID(uid).name if uid else "unknown SOP class"


def _dose(head: DicomImage, maximum: bool) -> DoseObject:
    from .dicom import DicomFileReader
    from .stream import read_whole

    opened = DicomFileReader().open(head.path, Options(kind="data3d"))  # the header only
    dataset = opened[0]
    affine = dataset.voxel_to_patient()
    top = None
    if maximum:
        values = np.asarray(read_whole(opened)[0].values)
        top = float(values.max()) if values.size else 0.0
    return DoseObject(head.path, head.description, head.series_uid,
                      tuple(int(n) for n in dataset.grid_shape),  # type: ignore[arg-type]
                      tuple(float(v) for v in np.linalg.norm(affine[:3, :3], axis=0)),  # type: ignore[arg-type]
                      top, dataset.units,
                      head.metadata.get("dose_summation", ""), head.metadata.get("dose_type", ""),
                      str(head.metadata.get("frame_of_reference_uid") or ""), dict(head.phase))


def _structure_set(path: Path, images: list[DicomImage], series: list[ImageSeries]
                   ) -> StructureSetObject:
    from . import rtstruct
    from .dicom import drawn_on

    try:
        structures = rtstruct.read(path)
    except rtstruct.StructureError as err:
        raise DataError(str(err)) from None
    series_uid = drawn_on(structures, images) or structures.series_uid
    named = structures.named_images
    here = len(named & {i.sop_uid for i in images if i.series_uid == series_uid})
    for entry in series:
        if entry.uid == series_uid and named:
            entry.named_by.append((path.name, here, len(named)))
    return StructureSetObject(path, structures.label, len(structures.rois), series_uid,
                              structures.frame_of_reference, here, len(named))


def plan(path: Path) -> PlanObject:
    """An RT Plan's label, prescription, fractions and beams (an RT Ion Plan's too)."""
    import pydicom

    try:
        with Caught():
            ds = pydicom.dcmread(path, stop_before_pixels=True)
    except pydicom_errors() as err:
        raise DataError(f"{path}: error: not a readable DICOM file ({reason_of(err)})") from None
    if (why := cut_short(path)) is not None:  # pydicom reads the beams that are there
        raise DataError(f"{path}: error: not a readable DICOM file, perhaps truncated ({why})")
    try:  # pydicom parses an element when it is read: a damaged one raises here
        with Caught():
            return _plan(path, ds)
    except pydicom_errors() as err:
        raise DataError(f"{path}: error: cannot read the RT Plan ({reason_of(err)})") from None


def _plan(path: Path, ds) -> PlanObject:
    if str(ds.get("SOPClassUID", "")) not in (RT_PLAN_STORAGE, RT_ION_PLAN_STORAGE):
        raise DataError(f"{path}: error: not an RT Plan "
                        f"({_sop_name(str(ds.get('SOPClassUID', '')))})")
    prescriptions = [float(item.TargetPrescriptionDose)
                     for item in ds.get("DoseReferenceSequence", [])
                     if item.get("TargetPrescriptionDose") not in (None, "")
                     and str(item.get("DoseReferenceType", "TARGET") or "TARGET").upper()
                     == "TARGET"]
    groups = ds.get("FractionGroupSequence", [])
    fractions = next((int(g.NumberOfFractionsPlanned) for g in groups
                      if g.get("NumberOfFractionsPlanned") not in (None, "")), None)
    beam_dose = None
    for group in groups[:1]:
        doses = [float(b.BeamDose) for b in group.get("ReferencedBeamSequence", [])
                 if b.get("BeamDose") not in (None, "")]
        count = group.get("NumberOfFractionsPlanned")
        if doses and count not in (None, ""):
            beam_dose = sum(doses) * int(count)
    beams = [_beam(b) for b in ds.get("BeamSequence", ds.get("IonBeamSequence", []))]
    structure_set = next((str(r.get("ReferencedSOPInstanceUID", "")) for r in
                          ds.get("ReferencedStructureSetSequence", [])), "")
    label = str(ds.get("RTPlanLabel", "") or ds.get("RTPlanName", "") or "")
    return PlanObject(path, label, prescriptions, fractions, beams, structure_set, beam_dose)


def _beam(beam) -> Beam:
    points = list(beam.get("ControlPointSequence", beam.get("IonControlPointSequence", [])))
    energy = next((f"{float(p.NominalBeamEnergy):g}" for p in points
                   if p.get("NominalBeamEnergy") not in (None, "")), "")
    angles = [float(p.GantryAngle) for p in points if p.get("GantryAngle") not in (None, "")]
    gantry = ""
    if angles:
        gantry = f"{angles[0]:g}"
        if len(angles) > 1 and angles[-1] != angles[0]:
            turn = next((str(p.GantryRotationDirection) for p in points
                         if p.get("GantryRotationDirection") not in (None, "", "NONE")), "")
            gantry += f" -> {angles[-1]:g}" + (f" ({turn})" if turn else "")
    return Beam(int(beam.get("BeamNumber", 0) or 0), str(beam.get("BeamName", "") or ""),
                str(beam.get("RadiationType", "") or ""), energy, gantry)


def plan_lines(entry: PlanObject, indent: str = "  ") -> list[str]:
    """An RT Plan in a few lines: label, prescription and fractions, then each beam."""
    if entry.prescriptions:
        dose = "prescription " + " / ".join(f"{d:g}" for d in sorted(set(entry.prescriptions),
                                                                      reverse=True)) + " Gy"
    elif entry.beam_dose_gy is not None:
        dose = f"prescription {entry.beam_dose_gy:.4g} Gy (its beams' BeamDose, no target's)"
    else:
        dose = "no prescription dose"
    if entry.fractions:
        dose += f" in {entry.fractions} fractions"
        if entry.prescription_gy is not None:
            dose += f" ({entry.prescription_gy / entry.fractions:.3g} Gy each)"
    lines = [f"{indent}RT Plan      {entry.path.name}"
             f"{f' {entry.label!r}' if entry.label else ''}: {dose}, "
             f"{len(entry.beams)} beam{'s' if len(entry.beams) != 1 else ''}"]
    for beam in entry.beams:
        parts = [f"{beam.number} {beam.name!r}" if beam.name else str(beam.number)]
        parts += [beam.radiation] if beam.radiation else []
        parts += [f"{beam.energy} MeV"] if beam.energy else []
        parts += [f"gantry {beam.gantry}"] if beam.gantry else []
        lines.append(f"{indent}  beam       " + ", ".join(parts))
    return lines


def describe(export: Export) -> list[str]:
    """Every object of the export, one line each (a plan's beams below it)."""
    lines = []
    for entry in export.series:
        line = f"  series       {entry.label} ({entry.uid})"
        for name, here, named in entry.named_by:
            line += f"; {here} of the {named} planes {name} names" + \
                ("" if here == named else " (incomplete)")
        lines.append(line)
    for s in export.structure_sets:
        on = next((e.label for e in export.series if e.uid == s.series_uid), None)
        where = (f"drawn on {on}" if on else
                 f"drawn on series {s.series_uid} (not here)" if s.series_uid
                 else "names no image series")
        counted = f", {s.images_here} of its {s.images_named} images here" \
            if s.images_named and on else ""
        lines.append(f"  RT Struct    {s.path.name}{f' {s.label!r}' if s.label else ''}: "
                     f"{s.rois} ROIs, {where}{counted}")
    for d in export.doses:
        lines.append(f"  RT Dose      {d.path.name}"
                     f"{f' {d.description!r}' if d.description else ''}: "
                     f"{d.summation or 'no DoseSummationType'}"
                     f"{f' {d.dose_type}' if d.dose_type else ''}, "
                     f"{' x '.join(map(str, d.grid))} at "
                     f"{' x '.join(f'{s:g}' for s in d.spacing)} mm"
                     + (f", max {d.maximum:.4g}{f' {d.units}' if d.units else ''}"
                        if d.maximum is not None else "")
                     + "".join(f", {k} {describe_phase(k, v)}" for k, v in d.phase.items()))
    for p in export.plans:
        lines += plan_lines(p)
    lines += [f"  other        {name}: {kind}" for name, kind in export.others]
    return lines
