"""Writing volumes in the formats users bring from the clinic, for the sample data and
the tests: a DICOM CT series (a phase of a 4D CT as a series of its own, as planning
systems archive it), a DICOM RT Dose, an RT Structure Set (contours of masks or given
polygons), an RT Plan, MHA (3D and 4D) and NIfTI.

Geometry comes from a `phantoms.Grid` (axis-aligned, LPS millimetres) or any 4x4
voxel-to-patient affine. Every file is written to a temporary name and renamed, so
an interrupted run never leaves a half-written file under its final name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from ..atomic import write_with

CT_IMAGE_STORAGE = "1.2.840.10008.5.1.4.1.1.2"
RT_DOSE_STORAGE = "1.2.840.10008.5.1.4.1.1.481.2"
RT_STRUCTURE_SET_STORAGE = "1.2.840.10008.5.1.4.1.1.481.3"
RT_PLAN_STORAGE = "1.2.840.10008.5.1.4.1.1.481.5"
# A fixed root under the UUID-derived arc (2.25), so the sample data is byte-stable.
UID_ROOT = "2.25.1971"


def uid(*parts: int) -> str:
    return ".".join([UID_ROOT] + [str(p) for p in parts])


def _write_dicom(ds, path: str) -> None:
    from pydicom import dcmwrite

    dcmwrite(path, ds, enforce_file_format=True)


def atomic(path: Path, write: Callable[[str], None], suffix: str = "") -> None:
    write_with(path, write, suffix)


def _axes(affine: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Unit row and column directions, spacings (i, j, k) and the origin of an affine."""
    columns = affine[:3, :3]
    spacing = np.linalg.norm(columns, axis=0)
    return columns[:, 0] / spacing[0], columns[:, 1] / spacing[1], spacing, affine[:3, 3]


def _base_dataset(sop_class: str, sop_instance: str, modality: str, study: str, series: str,
                  frame_of_reference: str, description: str):
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import UID, ExplicitVRLittleEndian

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = UID(sop_class)
    meta.MediaStorageSOPInstanceUID = UID(sop_instance)
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    meta.ImplementationClassUID = UID(uid(0, 1))
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = sop_class
    ds.SOPInstanceUID = sop_instance
    ds.Modality = modality
    ds.PatientName = "SHADIE^PHANTOM"
    ds.PatientID = "SHADIE-0001"
    ds.PatientBirthDate = ""
    ds.PatientSex = "O"
    ds.StudyInstanceUID = study
    ds.SeriesInstanceUID = series
    ds.FrameOfReferenceUID = frame_of_reference
    ds.StudyDate = ds.SeriesDate = ds.ContentDate = "20261214"
    ds.StudyTime = ds.SeriesTime = ds.ContentTime = "120000"
    ds.StudyID = "1"
    ds.SeriesNumber = 1
    ds.SeriesDescription = description
    ds.Manufacturer = "Shadie-Ti sample data"
    ds.PositionReferenceIndicator = ""
    return ds


def _decimal(value: float) -> str:
    """A DICOM decimal string (DS): at most 16 characters, no trailing zeros."""
    return f"{float(value):.6f}".rstrip("0").rstrip(".") or "0"


def _image_plane(ds, row_dir, col_dir, spacing, shape: tuple[int, ...], bits: int,
                 signed: bool) -> None:
    """The image plane and pixel modules shared by CT slices and RT Dose frames."""
    ds.ImageOrientationPatient = [_decimal(v) for v in (*row_dir, *col_dir)]
    ds.PixelSpacing = [_decimal(spacing[1]), _decimal(spacing[0])]  # row, column spacing
    ds.SliceThickness = _decimal(spacing[2])
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.Rows, ds.Columns = shape[1], shape[0]
    ds.BitsAllocated = ds.BitsStored = bits
    ds.HighBit = bits - 1
    ds.PixelRepresentation = 1 if signed else 0


def ct_instance_uid(series: str, number: int) -> str:
    """The SOPInstanceUID `write_dicom_series` gives slice `number` of `series`."""
    return uid(2, int(series.rsplit(".", 1)[-1]), number)


def write_dicom_series(folder: Path, hu: np.ndarray, affine: np.ndarray, *, study: str,
                       series: str, frame_of_reference: str, description: str,
                       progress=None, phase: int | None = None,
                       trigger_ms: float | None = None, series_number: int = 1,
                       attributes: dict | None = None, prefix: str = "CT") -> list[Path]:
    """A CT series, one file per slice, values stored as int16 with intercept -1024.

    `hu` is (X, Y, Z); slice k is the plane at origin + k * affine[:3, 2]; the pixel
    array of a slice is [row j, column i]. `phase` (0-based) writes one temporal position
    of a 4D series (TemporalPositionIdentifier phase + 1, TriggerTime `trigger_ms`) into
    files named P<phase>_CT<k>.dcm; call it once per phase with the same `series`.
    A phase as a series of its own (a 4D CT as archived) is a call with its own `series`,
    `series_number`, `description` and `attributes` (NominalPercentageOfRespiratoryPhase,
    ...: set on every slice), and file names starting with `prefix`.
    """
    row_dir, col_dir, spacing, origin = _axes(affine)
    stored = np.clip(np.round(hu + 1024.0), -32768, 32767).astype(np.int16)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(hu.shape[2]):
        number = k + 1 if phase is None else phase * 100_000 + k + 1
        instance = ct_instance_uid(series, number)
        ds = _base_dataset(CT_IMAGE_STORAGE, instance, "CT", study, series, frame_of_reference,
                           description)
        ds.SeriesNumber = series_number
        for keyword, value in (attributes or {}).items():
            setattr(ds, keyword, value)
        ds.ImageType = ["ORIGINAL", "PRIMARY", "AXIAL"]
        ds.PatientPosition = "HFS"
        ds.InstanceNumber = number
        if phase is not None:
            ds.TemporalPositionIdentifier = phase + 1
            ds.TriggerTime = _decimal(trigger_ms if trigger_ms is not None else 0.0)
        position = origin + k * affine[:3, 2]
        ds.ImagePositionPatient = [_decimal(v) for v in position]
        ds.SliceLocation = _decimal(position @ np.cross(row_dir, col_dir))
        _image_plane(ds, row_dir, col_dir, spacing, hu.shape, bits=16, signed=True)
        ds.RescaleIntercept = "-1024"
        ds.RescaleSlope = "1"
        ds.RescaleType = "HU"
        ds.WindowCenter, ds.WindowWidth = "40", "400"
        ds.KVP = "120"
        ds.PixelData = np.ascontiguousarray(stored[:, :, k].T).tobytes()
        path = folder / (f"{prefix}{k + 1:04d}.dcm" if phase is None else
                         f"P{phase:02d}_{prefix}{k + 1:04d}.dcm")
        atomic(path, partial(_write_dicom, ds), ".dcm")
        paths.append(path)
        if progress is not None:
            progress()
    return paths


def write_rt_dose(path: Path, gy: np.ndarray, affine: np.ndarray, *, study: str, series: str,
                  frame_of_reference: str, description: str = "planned dose",
                  instance: int = 1, series_number: int = 1,
                  attributes: dict | None = None) -> Path:
    """An RT Dose: one multi-frame file, frames along k at GridFrameOffsetVector, values
    stored as uint32 times DoseGridScaling, in Gy. A dose per phase is one file each, of
    one `series`, told apart by `instance` and `attributes`."""
    from pydicom import dcmwrite

    row_dir, col_dir, spacing, origin = _axes(affine)
    scaling = float(gy.max()) / 4_000_000_000 if gy.max() > 0 else 1e-9
    stored = np.round(np.clip(gy, 0, None) / scaling).astype(np.uint32)
    ds = _base_dataset(RT_DOSE_STORAGE, uid(3, int(series.rsplit(".", 1)[-1]), instance),
                       "RTDOSE", study, series, frame_of_reference, description)
    ds.InstanceNumber = instance
    ds.SeriesNumber = series_number
    for keyword, value in (attributes or {}).items():
        setattr(ds, keyword, value)
    ds.ImagePositionPatient = [_decimal(v) for v in origin]
    _image_plane(ds, row_dir, col_dir, spacing, gy.shape, bits=32, signed=False)
    ds.GridFrameOffsetVector = [_decimal(k * spacing[2]) for k in range(gy.shape[2])]
    ds.NumberOfFrames = gy.shape[2]
    ds.FrameIncrementPointer = 0x3004000C
    ds.DoseUnits = "GY"
    ds.DoseType = "PHYSICAL"
    ds.DoseSummationType = "PLAN"
    ds.DoseGridScaling = f"{scaling:.10e}"
    ds.PixelData = np.ascontiguousarray(stored.transpose(2, 1, 0)).tobytes()
    atomic(path, lambda tmp: dcmwrite(tmp, ds, enforce_file_format=True), ".dcm")
    return path


@dataclass
class RoiSpec:
    """An ROI to write: its name, RTROIInterpretedType, display colour, and either a mask
    on the image grid (contoured slice by slice) or closed planar contours, each (N, 3)
    points in patient millimetres."""

    name: str
    kind: str
    colour: tuple[int, int, int]
    mask: np.ndarray | None = None
    contours: list[np.ndarray] | None = None


def mask_contours(mask: np.ndarray, affine: np.ndarray) -> list[np.ndarray]:
    """The closed contours of a mask, slice by slice (scikit-image's marching squares at
    0.5, between the voxel centres inside and outside), in patient millimetres."""
    from skimage.measure import find_contours

    contours = []
    padded = np.pad(mask.astype(np.float32), ((1, 1), (1, 1), (0, 0)))  # every loop closes
    for k in range(mask.shape[2]):
        if not mask[:, :, k].any():
            continue
        for loop in find_contours(padded[:, :, k], 0.5):
            ij = loop[:-1] - 1.0  # the last point repeats the first; undo the padding
            voxels = np.column_stack([ij, np.full(len(ij), float(k)), np.ones(len(ij))])
            contours.append((affine @ voxels.T)[:3].T)
    return contours


def write_rt_struct(path: Path, rois: list[RoiSpec], affine: np.ndarray, *, study: str,
                    series: str, frame_of_reference: str, image_series: str,
                    slices: int, label: str = "RS") -> Path:
    """An RT Structure Set of `rois`, drawn on the CT series `image_series` (written by
    `write_dicom_series`: its slices' UIDs are referenced) of the grid `affine`."""
    from pydicom import dcmwrite
    from pydicom.dataset import Dataset
    from pydicom.sequence import Sequence

    ds = _base_dataset(RT_STRUCTURE_SET_STORAGE, uid(4, int(series.rsplit(".", 1)[-1])),
                       "RTSTRUCT", study, series, frame_of_reference, label)
    ds.StructureSetLabel = label
    ds.StructureSetDate, ds.StructureSetTime = "20261214", "120000"
    images = []
    for k in range(slices):
        item = Dataset()
        item.ReferencedSOPClassUID = CT_IMAGE_STORAGE
        item.ReferencedSOPInstanceUID = ct_instance_uid(image_series, k + 1)
        images.append(item)
    series_item = Dataset()
    series_item.SeriesInstanceUID = image_series
    series_item.ContourImageSequence = Sequence(images)
    study_item = Dataset()
    study_item.ReferencedSOPClassUID = "1.2.840.10008.3.1.2.3.1"  # Detached Study Mgmt
    study_item.ReferencedSOPInstanceUID = study
    study_item.RTReferencedSeriesSequence = Sequence([series_item])
    reference = Dataset()
    reference.FrameOfReferenceUID = frame_of_reference
    reference.RTReferencedStudySequence = Sequence([study_item])
    ds.ReferencedFrameOfReferenceSequence = Sequence([reference])
    step = affine[:3, 2] / np.linalg.norm(affine[:3, 2])
    origin = affine[:3, 3]
    structures, contours_of, observations = [], [], []
    for number, roi in enumerate(rois, start=1):
        item = Dataset()
        item.ROINumber = number
        item.ReferencedFrameOfReferenceUID = frame_of_reference
        item.ROIName = roi.name
        item.ROIGenerationAlgorithm = "MANUAL"
        structures.append(item)
        polygons = roi.contours if roi.contours is not None else \
            mask_contours(roi.mask, affine)  # type: ignore[arg-type]
        contour_items = []
        for points in polygons:
            contour = Dataset()
            k = int(round(float((points[0] - origin) @ step / np.linalg.norm(affine[:3, 2]))))
            image = Dataset()
            image.ReferencedSOPClassUID = CT_IMAGE_STORAGE
            image.ReferencedSOPInstanceUID = ct_instance_uid(image_series, k + 1)
            contour.ContourImageSequence = Sequence([image])
            contour.ContourGeometricType = "CLOSED_PLANAR"
            contour.NumberOfContourPoints = len(points)
            contour.ContourData = [_decimal(v) for v in np.asarray(points).ravel()]
            contour_items.append(contour)
        roi_contour = Dataset()
        roi_contour.ReferencedROINumber = number
        roi_contour.ROIDisplayColor = list(roi.colour)
        roi_contour.ContourSequence = Sequence(contour_items)
        contours_of.append(roi_contour)
        observation = Dataset()
        observation.ObservationNumber = number
        observation.ReferencedROINumber = number
        observation.RTROIInterpretedType = roi.kind
        observation.ROIInterpreter = ""
        observations.append(observation)
    ds.StructureSetROISequence = Sequence(structures)
    ds.ROIContourSequence = Sequence(contours_of)
    ds.RTROIObservationsSequence = Sequence(observations)
    atomic(path, lambda tmp: dcmwrite(tmp, ds, enforce_file_format=True), ".dcm")
    return path


def write_rt_plan(path: Path, *, study: str, series: str, frame_of_reference: str,
                  structure_set: str, label: str = "lung SBRT", dose_gy: float = 60.0,
                  gantry_angles: tuple[float, ...] = (0.0, 72.0, 144.0, 216.0, 288.0),
                  isocentre: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Path:
    """An RT Plan: its label, prescription, one fraction group, static photon beams at
    `gantry_angles` to `isocentre`, referencing the structure set."""
    from pydicom import dcmwrite
    from pydicom.dataset import Dataset
    from pydicom.sequence import Sequence

    ds = _base_dataset(RT_PLAN_STORAGE, uid(5, int(series.rsplit(".", 1)[-1])), "RTPLAN",
                       study, series, frame_of_reference, label)
    ds.RTPlanLabel = label
    ds.RTPlanDate, ds.RTPlanTime = "20261214", "120000"
    ds.RTPlanGeometry = "PATIENT"
    reference = Dataset()
    reference.ReferencedSOPClassUID = RT_STRUCTURE_SET_STORAGE
    reference.ReferencedSOPInstanceUID = structure_set
    ds.ReferencedStructureSetSequence = Sequence([reference])
    prescription = Dataset()
    prescription.DoseReferenceNumber = 1
    prescription.DoseReferenceStructureType = "SITE"
    prescription.DoseReferenceType = "TARGET"
    prescription.TargetPrescriptionDose = _decimal(dose_gy)
    ds.DoseReferenceSequence = Sequence([prescription])
    group = Dataset()
    group.FractionGroupNumber = 1
    group.NumberOfFractionsPlanned = 8
    group.NumberOfBeams = len(gantry_angles)
    group.NumberOfBrachyApplicationSetups = 0
    beams = []
    for number, angle in enumerate(gantry_angles, start=1):
        beam = Dataset()
        beam.BeamNumber = number
        beam.BeamName = f"G{angle:g}"
        beam.BeamType = "STATIC"
        beam.RadiationType = "PHOTON"
        beam.TreatmentDeliveryType = "TREATMENT"
        beam.NumberOfWedges = beam.NumberOfCompensators = beam.NumberOfBoli = 0
        beam.NumberOfBlocks = 0
        beam.NumberOfControlPoints = 1
        point = Dataset()
        point.ControlPointIndex = 0
        point.NominalBeamEnergy = "6"
        point.GantryAngle = _decimal(angle)
        point.IsocenterPosition = [_decimal(v) for v in isocentre]
        beam.ControlPointSequence = Sequence([point])
        beams.append(beam)
    ds.BeamSequence = Sequence(beams)
    ds.FractionGroupSequence = Sequence([group])
    atomic(path, lambda tmp: dcmwrite(tmp, ds, enforce_file_format=True), ".dcm")
    return path


def _sitk_image(values: np.ndarray, affine: np.ndarray, frame_interval: float | None):
    import SimpleITK as sitk

    row_dir, col_dir, spacing, origin = _axes(affine)
    direction = affine[:3, :3] / spacing
    if frame_interval is None:
        image = sitk.GetImageFromArray(np.ascontiguousarray(values.transpose(2, 1, 0)))
        image.SetSpacing(tuple(float(s) for s in spacing))
        image.SetOrigin(tuple(float(o) for o in origin))
        image.SetDirection(tuple(float(d) for d in direction.ravel()))
        return image
    frames = [_sitk_image(frame, affine, None) for frame in values]
    return sitk.JoinSeries(frames, 0.0, float(frame_interval))


def write_mha(path: Path, values: np.ndarray, affine: np.ndarray,
              frame_interval: float | None = None, compress: bool = False) -> Path:
    """MHA through SimpleITK: (X, Y, Z) 3D, or (F, X, Y, Z) 4D with the frame interval (s)
    as the fourth spacing."""
    import SimpleITK as sitk

    image = _sitk_image(values, affine, frame_interval)
    atomic(path, lambda tmp: sitk.WriteImage(image, tmp, useCompression=compress), ".mha")
    return path


def write_nifti(path: Path, values: np.ndarray, affine: np.ndarray,
                frame_interval: float | None = None) -> Path:
    """NIfTI-1 through nibabel: the LPS affine turned into NIfTI's RAS, as qform and sform."""
    import nibabel as nib

    ras = np.diag([-1.0, -1.0, 1.0, 1.0]) @ affine
    data = values if frame_interval is None else np.moveaxis(values, 0, -1)
    image = nib.Nifti1Image(np.ascontiguousarray(data), ras)
    image.set_qform(ras, code=1)
    image.set_sform(ras, code=1)
    if frame_interval is not None:
        zooms = image.header.get_zooms()
        image.header.set_zooms(zooms[:3] + (frame_interval,))
        image.header.set_xyzt_units("mm", "sec")
    else:
        image.header.set_xyzt_units("mm")
    suffix = ".nii.gz" if path.name.endswith(".gz") else ".nii"
    atomic(path, lambda tmp: nib.save(image, tmp), suffix)
    return path
