"""What a DVH reads: the structure set, the dose (and the dose per phase), the plan's
prescription, found in an export folder or given one by one (docs/data.md, "Plan
evaluation").

1. the objects of a folder (`volumes4d.export.scan`): RT Structure Sets, RT Doses (each
   with its series, DoseSummationType and phase attributes), RT Plans;
2. the doses' roles: an RT Dose of summation PLAN that names no phase is the plan
   dose, the DVH itself; RT Doses that name a phase (NominalPercentageOfRespiratoryPhase,
   ...: `volumes4d.phases.PHASE_KEYS`) form a dose per phase, read as one `data4d` by the
   readers (phase order and grid checks are theirs); doses of other summation types
   (BEAM, FRACTION, ...) are never phases, and are used only when named;
3. one of each, or an error that lists the choices and says how to pick one;
4. the prescription: the RT Plan's largest TargetPrescriptionDose of a TARGET dose
   reference, else its first fraction group's BeamDose summed over the beams times
   NumberOfFractionsPlanned, else none;
5. warnings a clinic must see: a dose in another frame of reference than the structures.

Imports `volumes4d` (the readers) and pydicom.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from ..errors import DataError
from ..volumes4d import read_dataset
from ..volumes4d.dataset import Dataset, warnings_of
from ..volumes4d.export import DoseObject
from ..volumes4d.export import scan as scan_export
from ..volumes4d.phases import PHASE_KEYS
from ..volumes4d.phases import describe as describe_phase
from ..volumes4d.rtstruct import StructureError, StructureSet
from ..volumes4d.rtstruct import read as read_structures


def _label(dose: DoseObject) -> str:
    """An RT Dose as the errors of step 3 name it."""
    phase = next((f", {k} {describe_phase(k, v)}" for k, v in dose.phase.items()
                  if k in PHASE_KEYS), "")
    return f"{dose.path.name} ('{dose.description}', {dose.summation or 'no'} dose{phase})"


@dataclass
class Found:
    """Step 1: the objects of a folder."""

    structures: list[Path] = field(default_factory=list)
    doses: list[DoseObject] = field(default_factory=list)
    plans: list[Path] = field(default_factory=list)


@dataclass
class DoseInput:
    """A dose the DVH samples: a 3D dose, or a dose per phase (4D: a frame per phase)."""

    dataset: Dataset
    where: Path
    description: str
    summation: str
    phase_labels: list[str] | None = None  # a dose per phase: each phase's name
    phase_values: list[float | None] | None = None
    phase_rule: str = ""


@dataclass
class Inputs:
    structures: StructureSet
    dose: DoseInput | None  # the plan dose (None where only a dose per phase is given)
    phases: DoseInput | None  # the dose per phase
    prescription_gy: float | None
    plan: Path | None
    warnings: list[str] = field(default_factory=list)


def scan(folder: Path) -> Found:
    """Step 1, from the export's listing (`volumes4d.export.scan`, as `shadie info
    FOLDER` shows it)."""
    export = scan_export(folder, maxima=False)
    return Found([s.path for s in export.structure_sets], export.doses,
                 [p.path for p in export.plans])


def gather(dose: str | Path | Dataset, structures: str | Path | StructureSet | None = None,
           plan: str | Path | None = None, prescription_gy: float | None = None) -> Inputs:
    """Steps 1-5 for `shadie dvh PATH [--structures RS]` and `shadie_ti.dvh`."""
    if isinstance(dose, Dataset):
        if structures is None:
            raise DataError("error: a dose given as data needs its structures (structures=)")
        phased = dose.frames > 0
        given = DoseInput(dose, Path(dose.source or "dose"), dose.source or "dose",
                          str(dose.metadata.get("dose_summation", "") or ""))
        if phased:
            _label_phases(given)
        return _finish(_structure_set(structures), None if phased else given,
                       given if phased else None, plan, prescription_gy, [])
    path = Path(dose)
    if not path.exists():
        raise DataError(f"{path}: error: no such file or folder")
    found = scan(path) if path.is_dir() else None
    if found is not None and (found.doses or found.structures):
        plan_dose, phases = _export_doses(path, found)
        rs = structures if structures is not None else _one_structure_set(path, found)
        plans = found.plans
    else:
        plan_dose, phases = _dose_at(path)
        beside = scan(path.parent) if structures is None or plan is None else Found()
        rs = structures if structures is not None else _one_structure_set(path.parent, beside)
        plans = beside.plans
    if plan is None and prescription_gy is None and len(plans) == 1:
        plan = plans[0]
    return _finish(_structure_set(rs), plan_dose, phases, plan, prescription_gy, [])


def _finish(structures: StructureSet, plan_dose: DoseInput | None,
            phases: DoseInput | None, plan: str | Path | None, prescription_gy: float | None,
            warnings: list[str]) -> Inputs:
    """Steps 4 and 5 (with what the dose readers assumed or changed: their warnings)."""
    warnings = [*warnings, *(w for given in (plan_dose, phases) if given is not None
                             for w in warnings_of(given.dataset))]
    if prescription_gy is None and plan is not None:
        prescription_gy = prescription_of(Path(plan))
    for given in (plan_dose, phases):
        if given is None:
            continue
        frame = str(given.dataset.metadata.get("frame_of_reference_uid", "") or "")
        if frame and structures.frame_of_reference and frame != structures.frame_of_reference:
            warnings.append(f"{given.where}: warning: the dose is in frame of reference "
                            f"{frame}, the structures ({structures.path.name}) in "
                            f"{structures.frame_of_reference}: both are placed by their "
                            f"patient coordinates as they are, which may not match")
    return Inputs(structures, plan_dose, phases, prescription_gy,
                  Path(plan) if plan is not None else None, warnings)


def _structure_set(structures: str | Path | StructureSet) -> StructureSet:
    if isinstance(structures, StructureSet):
        return structures
    try:
        return read_structures(Path(structures))
    except StructureError as err:
        raise DataError(str(err)) from None


def _one_structure_set(folder: Path, found: Found) -> Path:
    if len(found.structures) == 1:
        return found.structures[0]
    if not found.structures:
        raise DataError(f"{folder}: error: no RT Structure Set here: give one with "
                        f"--structures RS.dcm (structures= in Python)")
    names = ", ".join(p.name for p in found.structures)
    raise DataError(f"{folder}: error: {len(found.structures)} RT Structure Sets here "
                    f"({names}): choose one with --structures (structures= in Python)")


def _export_doses(folder: Path, found: Found) -> tuple[DoseInput | None, DoseInput | None]:
    """Steps 2 and 3 for a folder."""
    plan_doses = [d for d in found.doses if d.summation in ("PLAN", "") and not d.phase]
    by_series: dict[str, list[DoseObject]] = {}
    for d in found.doses:
        if d.phase:
            by_series.setdefault(d.series_uid, []).append(d)
    groups = list(by_series.values())
    if len(groups) > 1 and all(len(files) == 1 for files in groups):
        groups = [[files[0] for files in groups]]  # a series per phase: one dose per phase
    phased = [files for files in groups if len(files) > 1]
    how = "; pick one: shadie dvh RD.dcm --structures RS.dcm"
    if len(plan_doses) > 1:
        raise DataError(f"{folder}: error: {len(plan_doses)} plan doses here ("
                        + ", ".join(map(_label, plan_doses)) + f"){how}")
    if len(phased) > 1:
        raise DataError(f"{folder}: error: {len(phased)} doses per phase here ("
                        + "; ".join(f"series {files[0].series_uid}: "
                                    + ", ".join(map(_label, files)) for files in phased)
                        + f"){how}, or a folder of one dose per phase")
    if not plan_doses and not phased:
        others = ", ".join(map(_label, found.doses)) or "none"
        raise DataError(f"{folder}: error: no plan dose (DoseSummationType PLAN) and no dose "
                        f"per phase here (RT Doses: {others}){how}")
    plan_dose = None
    if plan_doses:
        plan_dose, _ = _dose_at(plan_doses[0].path)
    phases = None
    if phased:
        series = {d.series_uid for d in phased[0]}
        if len(series) == 1:
            dataset = _read(folder, "data4d", {"series": series.pop()})
        else:  # every RT Dose naming a phase; the others (the plan's, beams') on their own
            dataset = _read(folder, "data4d", {"modality": "RTDOSE"})
            dataset = replace(dataset, metadata={**dataset.metadata, "warnings": [
                w for w in warnings_of(dataset) if "left out of the 4D" not in w]})
        phases = DoseInput(dataset, folder, phased[0][0].description, phased[0][0].summation)
        _label_phases(phases)
    return plan_dose, phases


def _dose_at(path: Path) -> tuple[DoseInput | None, DoseInput | None]:
    """A dose file or folder that is not an export: 3D, or 4D (a dose per phase)."""
    try:
        dataset = _read(path, "data3d", {})
    except DataError as err:
        if "declare it data4d" not in str(err) and "phases of one data4d" not in str(err):
            raise
        dataset = _read(path, "data4d", {})
        phases = DoseInput(dataset, path, dataset.source,
                           str(dataset.metadata.get("dose_summation", "") or ""))
        _label_phases(phases)
        return None, phases
    return DoseInput(dataset, path, str(dataset.metadata.get("series_description", "")
                                        or path.name),
                     str(dataset.metadata.get("dose_summation", "") or "")), None


def _read(path: Path, kind: str, options: dict) -> Dataset:
    return read_dataset(path, kind, options)


def _label_phases(given: DoseInput) -> None:
    """Each frame's name and value, as the reader ordered them (or frame numbers)."""
    phases = given.dataset.metadata.get("phases") or []
    count = given.dataset.frames
    if len(phases) == count:
        given.phase_rule = str(phases[0].get("key", ""))
        given.phase_values = [p.get("value") for p in phases]
        given.phase_labels = [describe_phase(given.phase_rule, value) or str(p.get("label", ""))
                              for p, value in zip(phases, given.phase_values)]
    else:
        given.phase_rule = "frame"
        given.phase_labels = [f"frame {i}" for i in range(count)]
        given.phase_values = [float(i) for i in range(count)]


def prescription_of(path: Path) -> float | None:
    """Step 4: the plan's prescription in Gy, or None: as `shadie info RP.dcm` reads it
    (`volumes4d.export.plan`: the highest TARGET TargetPrescriptionDose, else the first
    fraction group's BeamDose summed times its fractions)."""
    from ..volumes4d.export import plan as read_plan

    return read_plan(Path(path)).prescription_gy


@dataclass
class PhaseFolder:
    """One phase of an export per phase: its folder, its structure set and dose, the plan
    beside them (if one), and its name and value under the phase order."""

    folder: Path
    structures: Path
    dose: Path
    plan: Path | None
    label: str
    value: float | None


def phase_folders(path: Path) -> tuple[list[PhaseFolder], str] | None:
    """An export per phase (a folder of no DICOM files of its own whose subfolders each
    hold a structure set and an RT Dose: the phase's contours and dose): its phases in
    order (`phases.order`: a phase attribute or percentage of each dose, else the
    folders' names) and the rule that ordered them; None for any other layout. A phase
    folder of several structure sets, or of several doses none alone of PLAN summation,
    is an error naming it."""
    from ..volumes4d.dicom_slices import folder_files, has_preamble
    from ..volumes4d.phases import Phase, natural_key, order

    if not path.is_dir() or any(has_preamble(f) for f in folder_files(path)):
        return None
    subfolders = sorted((p for p in path.iterdir() if p.is_dir() and not p.name.startswith(".")),
                        key=lambda p: natural_key(p.name))
    found = []
    for sub in subfolders:
        if not any(has_preamble(f) for f in folder_files(sub)):
            return None
        export = scan_export(sub, maxima=False)
        if not export.structure_sets or not export.doses:
            return None
        if len(export.structure_sets) > 1:
            names = ", ".join(s.path.name for s in export.structure_sets)
            raise DataError(f"{sub}: error: {len(export.structure_sets)} RT Structure Sets in "
                            f"one phase's folder ({names})")
        doses = export.doses if len(export.doses) == 1 else \
            [d for d in export.doses if d.summation in ("PLAN", "")]
        if len(doses) != 1:
            raise DataError(f"{sub}: error: {len(export.doses)} RT Doses in one phase's folder "
                            f"({', '.join(d.path.name for d in export.doses)}): one dose a "
                            f"phase")
        found.append((sub, export.structure_sets[0].path, doses[0],
                      export.plans[0].path if len(export.plans) == 1 else None))
    if len(found) < 2:
        return None
    ranked, rule, values = order([Phase(name=sub.name, description=dose.description,
                                        attributes=dose.phase) for sub, _, dose, _ in found])
    phases = []
    for index, value in zip(ranked, values):
        sub, structures, dose, plan = found[index]
        phases.append(PhaseFolder(sub, structures, dose.path, plan,
                                  describe_phase(rule, value) or sub.name, value))
    return phases, rule
