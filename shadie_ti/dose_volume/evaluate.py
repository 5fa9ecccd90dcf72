"""`shadie_ti.dvh(dose, structures, roi=None)`: the DVH of each ROI, one pipeline:

1. the inputs (`sources.gather`): structure set, plan dose and/or dose per phase,
   prescription, and the warnings they raise;
2. the ROIs asked for (by name, any case, or number; all with closed contours by
   default: an ROI without them is a warning), each on its planes with its slab
   thickness (`volumes4d.rtstruct.contour_planes`) and its volume from its contours;
3. the samples (`sampling.roi_runs`): rows and pieces `step_mm` apart (by default half
   the dose grid's finest spacing, at most 1 mm; finer for a small ROI), slabs in layers
   of half the dose grid's finest spacing (or `step_mm`, if larger);
4. one kernel launch per dose (`kernel.dose_histograms`): the plan dose; the dose per
   phase, every phase at once (and, with no plan dose, the mean over the phases);
5. the statistics (`statistics.DoseStatistics`) into the result (`result`), and a
   warning for each ROI the dose grid does not cover.

An export per phase, each with its structure set and dose (`sources.phase_folders`),
runs 1-5 for each phase and gives each ROI the mean of its phases' DVHs
(`_structures_per_phase`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..volumes4d.dataset import Dataset
from ..volumes4d.rtstruct import (
    Planes,
    Roi,
    StructureError,
    StructureSet,
    contour_planes,
    no_volume_text,
    planes_volume,
)
from . import kernel, sampling
from .result import DEFAULT_D, DEFAULT_V, DoseVolumeHistograms, Phase, RoiDvh
from .sources import DoseInput, Inputs, PhaseFolder, gather, phase_folders
from .statistics import DoseStatistics, mean_over

#: the finest sample step (mm) by default: half the dose grid's spacing up to this
MAX_STEP_MM = 1.0
#: an ROI whose volume outside the dose grid is more than this share gets a warning
OUTSIDE_WARNING = 1e-4


def dvh(dose: str | Path | Dataset, structures: str | Path | StructureSet | None = None,
        roi: str | int | Sequence[str | int] | None = None, *, plan: str | Path | None = None,
        prescription_gy: float | None = None, d: Sequence[float] = DEFAULT_D,
        v: Sequence[float] = DEFAULT_V, step_mm: float | None = None,
        bin_width_gy: float | None = None, arch: str = "cpu") -> DoseVolumeHistograms:
    """Steps 1-5: `dose` an RT Dose, an export folder, a dose per phase (a folder of RT
    Doses, `data4d`'s layouts) or a `Dataset`; `structures` an RT Structure Set (found in
    the folder when not given)."""
    if structures is None and not isinstance(dose, Dataset):
        layout = phase_folders(Path(dose))
        if layout is not None:  # a structure set per phase
            return _structures_per_phase(Path(dose), *layout, roi=roi, plan=plan,
                                         prescription_gy=prescription_gy, d=d, v=v,
                                         step_mm=step_mm, bin_width_gy=bin_width_gy, arch=arch)
    inputs = gather(dose, structures, plan, prescription_gy)
    rois, empty = _chosen(inputs.structures, roi)
    doses = [given for given in (inputs.dose, inputs.phases) if given is not None]
    step = step_mm if step_mm is not None else min(
        MAX_STEP_MM, min(_finest_spacing(g.dataset) for g in doses) / 2)
    if not step > 0:
        raise DataError(f"{inputs.structures.path}: error: step_mm must be a positive "
                        f"number of mm, not {step_mm!r}")
    where = inputs.structures.path
    planes = [_planes(where, r, inputs.structures) for r in rois]
    # layers as thin as half the dose grid's finest spacing: each layer's volume is spread
    # between the doses at its faces, exact while the dose is linear across it
    layer = max(step, min(_finest_spacing(g.dataset) for g in doses) / 2)
    runs = [sampling.roi_runs(p, sampling.rows_across(p, step), layer) for p in planes]
    volumes = [planes_volume(p).cc for p in planes]
    plan_hist = kernel.dose_histograms(inputs.dose.dataset, runs, arch) \
        if inputs.dose is not None else None
    phase_hist = kernel.dose_histograms(inputs.phases.dataset, runs, arch,
                                        mean_frame=inputs.dose is None) \
        if inputs.phases is not None else None
    warnings = [*inputs.warnings,
                *(f"{where}: warning: {no_volume_text(r)}: no DVH" for r in empty)]
    results = []
    for index, (r, volume) in enumerate(zip(rois, volumes)):
        hist = plan_hist if plan_hist is not None else phase_hist
        assert hist is not None
        sampled = float(hist.sampled[index])
        outside = float(hist.outside[index]) / sampled if sampled > 0 else 0.0
        if outside > OUTSIDE_WARNING:
            warnings.append(f"{where}: warning: {100 * outside:.3g} % of ROI '{r.name}' lies "
                            f"outside the dose grid, read as 0 Gy there")
        stats = None
        if plan_hist is not None:
            stats = _stats(plan_hist, 0, index, len(rois))
        phases = []
        if phase_hist is not None and inputs.phases is not None:
            labels = inputs.phases.phase_labels or []
            values = inputs.phases.phase_values or [None] * len(labels)
            phases = [Phase(f, labels[f], values[f], _stats(phase_hist, f, index, len(rois)))
                      for f in range(len(labels))]
            if plan_hist is None:  # the mean over the phases, voxel by voxel
                stats = _stats(phase_hist, len(labels), index, len(rois))
        results.append(RoiDvh(r.number, r.name, r.colour, r.kind, volume,
                              sampled / 1000.0, outside, stats, phases))
    return DoseVolumeHistograms(results, _describe(inputs, step), inputs.prescription_gy,
                                tuple(float(x) for x in d), tuple(float(x) for x in v),
                                warnings, bin_width_gy)


def _structures_per_phase(folder: Path, phases: list[PhaseFolder], rule: str, *,
                          roi, plan, prescription_gy, d, v, step_mm, bin_width_gy, arch
                          ) -> DoseVolumeHistograms:
    """An export per phase: each phase's DVH with its own structure set and dose (steps
    1-5 for each), then per ROI (by name) the phases and, as its own numbers, the mean of
    the phases' DVHs (`statistics.mean_over`: each phase's curve in shares of its own
    volume), with the mean of their volumes; an ROI missing from some phases is a
    warning naming them."""
    results = [dvh(p.dose, p.structures, roi, plan=plan or p.plan,
                   prescription_gy=prescription_gy, d=d, v=v, step_mm=step_mm,
                   bin_width_gy=bin_width_gy, arch=arch) for p in phases]
    warnings = [w for result in results for w in result.warnings]
    names = list(dict.fromkeys(r.name for result in results for r in result.rois))
    rois = []
    for name in names:
        found = [(n, next(r for r in result.rois if r.name == name))
                 for n, result in enumerate(results) if any(r.name == name for r in
                                                           result.rois)]
        if len(found) < len(phases):
            lacking = ", ".join(phases[n].label for n in range(len(phases))
                                if n not in dict(found))
            warnings.append(f"{folder}: warning: ROI '{name}' is in {len(found)} of the "
                            f"{len(phases)} phases' structure sets (not in: {lacking})")
        each = [r for _, r in found]
        assert all(r.stats is not None for r in each)  # a 3D dose each
        rois.append(RoiDvh(each[0].number, name, each[0].colour, each[0].kind,
                           float(np.mean([r.volume_cc for r in each])),
                           float(np.mean([r.voxel_volume_cc for r in each])),
                           max(r.outside_share for r in each),
                           mean_over([r.stats for r in each]),  # type: ignore[misc]
                           [Phase(n, phases[n].label, phases[n].value, r.stats,  # type: ignore[arg-type]
                                  r.volume_cc) for n, r in found]))
    described = {"path": str(folder), "description": "a structure set and a dose per phase "
                 "(the ROI's own numbers: the mean of its phases' DVHs)",
                 "phases": len(phases), "phase_order": rule,
                 "per_phase": [result.dose for result in results]}
    return DoseVolumeHistograms(rois, described, results[0].prescription_gy,
                                tuple(float(x) for x in d), tuple(float(x) for x in v),
                                warnings, bin_width_gy)


def _stats(hist: kernel.Histograms, frame: int, roi: int, rois: int) -> DoseStatistics:
    slot = frame * rois + roi
    return DoseStatistics(hist.counts[slot], hist.bin_width, float(hist.sums[slot]),
                          float(hist.minima[slot]), float(hist.maxima[slot]))


def _chosen(structures: StructureSet, roi) -> tuple[list[Roi], list[Roi]]:
    """Step 2: the ROIs asked for, with their contours read, and (all asked for) those
    without closed contours, left out."""
    try:
        if roi is None:
            every = [structures.with_contours(r) for r in structures.rois]
            chosen = [r for r in every if r.contours]
            if not chosen:
                raise DataError(f"{structures.path}: error: no ROI here has closed contours")
            return chosen, [r for r in every if not r.contours]
        names = [roi] if isinstance(roi, (str, int)) else list(roi)
        return [structures.find(str(name)) for name in names], []
    except StructureError as err:
        raise DataError(str(err)) from None


def _planes(where: Path, roi: Roi, structures: StructureSet) -> Planes:
    one_plane = bool(roi.contours) and len(np.unique(np.round(
        [float(np.mean(c[:, 2])) for c in roi.contours], 3))) == 1
    try:
        return contour_planes(roi, _common_step(structures) if one_plane else None, where)
    except StructureError as err:
        raise DataError(str(err)) from None


def _common_step(structures: StructureSet) -> float | None:
    """The smallest step between the planes of any ROI: the slab of an ROI drawn on one
    plane only."""
    steps = []
    for r in structures.rois:
        r = structures.with_contours(r)
        planes = np.unique(np.round([float(np.mean(c[:, 2])) for c in r.contours], 3))
        if len(planes) > 1:
            steps.append(float(np.diff(planes).min()))
    return min(steps) if steps else None


def _finest_spacing(dataset: Dataset) -> float:
    return float(np.linalg.norm(dataset.voxel_to_patient()[:3, :3], axis=0).min())


def _describe(inputs: Inputs, step: float) -> dict:
    """The JSON's `dose`: what was read, and how it was sampled."""
    def one(given: DoseInput) -> dict:
        data = given.dataset
        spacing = np.linalg.norm(data.voxel_to_patient()[:3, :3], axis=0)
        out: dict = {"path": str(given.where), "description": given.description,
                     "summation": given.summation, "grid": list(data.grid_shape),
                     "spacing_mm": [float(s) for s in spacing]}
        if given.phase_labels is not None:
            out.update(phases=len(given.phase_labels), phase_order=given.phase_rule)
        return out

    main = inputs.dose if inputs.dose is not None else inputs.phases
    assert main is not None
    out = one(main)
    if inputs.dose is None:
        out["description"] = f"{main.description} (mean over the phases, voxel by voxel)"
    if inputs.dose is not None and inputs.phases is not None:
        out["per_phase"] = one(inputs.phases)
    out.update(structures=str(inputs.structures.path), sample_step_mm=step,
               plan=str(inputs.plan) if inputs.plan else None,
               outside="0 Gy outside the dose grid")
    return out
