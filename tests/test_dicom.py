"""The DICOM readers: series folders (3D and 4D), RT Dose, enhanced multi-frame and single
slices, against the arrays written, SimpleITK's series reader and pydicom's own files."""

from __future__ import annotations

import random
import shutil
import warnings
from pathlib import Path

import numpy as np
import pydicom
import pytest
import SimpleITK as sitk
from pydicom.data import get_testdata_file
from pydicom.dataset import Dataset as DicomDataset
from pydicom.dataset import FileDataset, FileMetaDataset
from pydicom.uid import (
    CTImageStorage,
    EnhancedCTImageStorage,
    ExplicitVRLittleEndian,
    generate_uid,
)

from shadie_ti.volumes4d import dicom, dicom_header, dicom_pixels, dicom_slices
from shadie_ti.volumes4d.dataset import DataError, Options
from shadie_ti.volumes4d.dicom import DicomFileReader, DicomSeriesReader
from shadie_ti.volumes4d.readers import NpyReader
from shadie_ti.volumes4d.registry import READERS, read_dataset

SHAPE = (16, 12, 10)  # columns, rows, slices
AXIAL = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
STUDY, FRAME_OF_REFERENCE = generate_uid(), generate_uid()


def pattern(shape=SHAPE, frame: int = 0) -> np.ndarray:
    """HU values that tell every axis apart (and each frame)."""
    i, j, k = np.indices(shape)
    return (-1000.0 + 7 * i + 50 * j + 120 * k + 300 * frame).astype(np.float32)


def oblique_orientation() -> tuple[float, ...]:
    a, b = np.radians(20.0), np.radians(15.0)
    rot_z = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    rot_x = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    matrix = rot_z @ rot_x
    return tuple(round(float(v), 6) for v in (*matrix[:, 0], *matrix[:, 1]))


def directions(orientation) -> np.ndarray:
    row, column = np.array(orientation[:3]), np.array(orientation[3:])
    row, column = row / np.linalg.norm(row), column / np.linalg.norm(column)
    return np.column_stack([row, column, np.cross(row, column)])


def expected_affine(orientation, spacing, origin) -> np.ndarray:
    affine = np.eye(4)
    affine[:3, :3] = directions(orientation) * np.array(spacing)
    affine[:3, 3] = origin
    return affine


def write_slice(path: Path, stored: np.ndarray, position, orientation=AXIAL,
                pixel_spacing=(0.8, 0.7), thickness=2.5, slope=1.0, intercept=-1024.0,
                series_uid="1.2.826.0.1.3680043.8.498.1", instance=1, modality="CT",
                description="Head", **extra) -> None:
    """One CT Image Storage file of `stored` (rows, columns) int16 pixels."""
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = CTImageStorage
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = FileDataset(str(path), {}, file_meta=meta, preamble=b"\0" * 128)
    ds.SOPClassUID = CTImageStorage
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.StudyInstanceUID, ds.SeriesInstanceUID = STUDY, series_uid
    ds.FrameOfReferenceUID = FRAME_OF_REFERENCE
    ds.Modality, ds.SeriesDescription, ds.PatientPosition = modality, description, "HFS"
    ds.InstanceNumber = instance
    ds.ImageOrientationPatient = [f"{v:.6f}" for v in orientation]
    ds.ImagePositionPatient = [f"{v:.4f}" for v in position]
    ds.PixelSpacing = list(pixel_spacing)
    ds.SliceThickness = thickness
    ds.RescaleSlope, ds.RescaleIntercept = slope, intercept
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    ds.Rows, ds.Columns = stored.shape
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
    for keyword, value in extra.items():
        setattr(ds, keyword, value)
    ds.PixelData = np.ascontiguousarray(stored, dtype="<i2").tobytes()
    ds.save_as(path, enforce_file_format=True)


def write_series(folder: Path, hu: np.ndarray, orientation=AXIAL, spacing=(0.7, 0.8, 2.5),
                 origin=(-5.6, -4.8, 30.0), slope=1.0, intercept=-1024.0, names=None,
                 reverse=False, first_instance=1, skip=(), **extra) -> list[Path]:
    """A series of `hu` (columns, rows, slices): slice k at origin + k * spacing[2] *
    normal; `names[k]` its file name (default slice_001.dcm ...). `slope` and
    `intercept` may be one value or one per slice."""
    folder.mkdir(parents=True, exist_ok=True)
    normal = directions(orientation)[:, 2]
    count = hu.shape[2]
    slopes = np.broadcast_to(slope, count)
    intercepts = np.broadcast_to(intercept, count)
    paths = []
    for k in range(count):
        if k in skip:
            continue
        number = count - 1 - k if reverse else k
        path = folder / (names[k] if names else f"slice_{number:03d}.dcm")
        stored = np.round((hu[:, :, k] - intercepts[k]) / slopes[k]).astype(np.int16)
        write_slice(path, stored.T, np.array(origin) + k * spacing[2] * normal, orientation,
                    pixel_spacing=(spacing[1], spacing[0]), thickness=spacing[2],
                    slope=float(slopes[k]), intercept=float(intercepts[k]),
                    instance=first_instance + number, **extra)
        paths.append(path)
    return paths


def read_folder(folder: Path, **options) -> tuple:
    reader = DicomSeriesReader()
    assert reader.sniff(folder)
    return reader.read(folder, Options(**options))


def one_line_error(call, *args, **kwargs) -> str:
    with pytest.raises(DataError) as info:
        call(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


def sitk_series(folder: Path) -> sitk.Image:
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(reader.GetGDCMSeriesFileNames(str(folder)))
    reader.SetOutputPixelType(sitk.sitkFloat32)
    return reader.Execute()


# 3D series ------------------------------------------------------------------------------


def test_series_contract(tmp_path):
    hu = pattern()
    write_series(tmp_path / "ct", hu)
    dataset, stored = read_folder(tmp_path / "ct")
    assert dataset.values.dtype == np.float32 and dataset.values.shape == SHAPE
    np.testing.assert_array_equal(dataset.values, hu)
    np.testing.assert_allclose(dataset.affine, expected_affine(AXIAL, (0.7, 0.8, 2.5),
                                                               (-5.6, -4.8, 30.0)), atol=1e-9)
    assert dataset.spacing == pytest.approx((0.7, 0.8, 2.5))
    assert (dataset.dims, dataset.frames, dataset.frame_times) == (3, 0, None)
    assert dataset.units == "HU" and stored == np.int16
    assert dataset.source == (f"DICOM CT series 1.2.826.0.1.3680043.8.498.1 (10 slices) in "
                              f"{tmp_path / 'ct'}")


def test_rescale_may_differ_per_slice(tmp_path):
    hu = pattern()
    slopes = np.where(np.arange(10) % 2, 0.5, 1.0)
    intercepts = np.where(np.arange(10) % 3, -1024.0, -1000.0)
    write_series(tmp_path / "ct", hu, slope=slopes, intercept=intercepts)
    dataset, _ = read_folder(tmp_path / "ct")
    np.testing.assert_array_equal(dataset.values, hu)


@pytest.mark.parametrize("orientation, reverse", [
    (AXIAL, False), (oblique_orientation(), False), (oblique_orientation(), True),
    ((1.0, 0.0, 0.0, 0.0, -1.0, 0.0), True), ((1.0, 0.0, 0.0, 0.0, 0.0, -1.0), False)],
    ids=["axial", "oblique", "oblique-reversed", "flipped-reversed", "coronal"])
def test_series_matches_simpleitk(tmp_path, orientation, reverse):
    hu = pattern()
    write_series(tmp_path / "ct", hu, orientation=orientation, reverse=reverse,
                 slope=np.linspace(0.5, 1.0, 10).round(2), intercept=-1024.0)
    dataset, _ = read_folder(tmp_path / "ct")
    image = sitk_series(tmp_path / "ct")
    np.testing.assert_allclose(dataset.values, sitk.GetArrayFromImage(image).transpose(2, 1, 0),
                               atol=1e-3)
    np.testing.assert_allclose(dataset.spacing, image.GetSpacing(), rtol=1e-5)
    np.testing.assert_allclose(dataset.affine[:3, 3], image.GetOrigin(), atol=1e-3)
    direction = np.array(image.GetDirection()).reshape(3, 3)
    np.testing.assert_allclose(dataset.affine[:3, :3] / np.array(dataset.spacing), direction,
                               atol=1e-5)
    # and against what was written (to the rounding of the written positions)
    np.testing.assert_allclose(dataset.affine, expected_affine(
        orientation, (0.7, 0.8, 2.5), (-5.6, -4.8, 30.0)), atol=1e-4)
    np.testing.assert_allclose(dataset.values, hu, atol=0.5)


def test_file_names_and_order_do_not_matter(tmp_path):
    hu = pattern()
    write_series(tmp_path / "ordered", hu)
    names = [f"{random.Random(k).getrandbits(48):012x}" for k in range(10)]
    shuffled = list(range(10))
    random.Random(7).shuffle(shuffled)  # instance numbers in no order either
    folder = tmp_path / "renamed"
    folder.mkdir()
    for k in shuffled:
        stored = np.round(hu[:, :, k] + 1024).astype(np.int16)
        write_slice(folder / names[k], stored.T, (-5.6, -4.8, 30.0 + 2.5 * k),
                    pixel_spacing=(0.8, 0.7), instance=shuffled.index(k) + 1)
    (folder / "README").write_text("exported by hand\n")
    (folder / "notes.txt").write_bytes(b"\0" * 200)
    ordered, _ = read_folder(tmp_path / "ordered")
    renamed, _ = read_folder(folder)
    np.testing.assert_array_equal(renamed.values, ordered.values)
    np.testing.assert_allclose(renamed.affine, ordered.affine, atol=1e-9)


# folder mistakes ----------------------------------------------------------------------------


def test_two_series_in_one_folder(tmp_path):
    folder = tmp_path / "mixed"
    write_series(folder, pattern(), series_uid="1.2.3.4.1", description="CT 2.5mm")
    write_series(folder, pattern((16, 12, 6)), series_uid="1.2.3.4.2", description="Scout",
                 names=[f"other_{k}" for k in range(6)])
    message = one_line_error(read_folder, folder)
    assert message == (f"{folder}: error: 2 series here: CT 'CT 2.5mm', 10 slices (1.2.3.4.1); "
                       f"CT 'Scout', 6 slices (1.2.3.4.2); choose one with series= (its number, "
                       f"description or UID)")
    assert read_folder(folder, series="1.2.3.4.1")[0].values.shape == (16, 12, 10)
    assert read_folder(folder, series="1.2.3.4.2")[0].values.shape == (16, 12, 6)
    assert read_folder(folder, series="scout")[0].values.shape == (16, 12, 6)  # description
    message = one_line_error(read_folder, folder, series="1.2.3.4.9")
    assert message.startswith(f"{folder}: error: no series '1.2.3.4.9' here (by "
                              f"SeriesInstanceUID, SeriesNumber or SeriesDescription); what is "
                              f"here: CT 'CT 2.5mm', 10 slices (1.2.3.4.1); CT 'Scout'")


def test_missing_slice(tmp_path):
    write_series(tmp_path / "ct", pattern(), skip=(4,))
    message = one_line_error(read_folder, tmp_path / "ct")
    assert message == (f"{tmp_path / 'ct'}: error: missing slice: nothing at 40.00 mm along the "
                       f"slice normal, between slice_003.dcm (37.50 mm) and slice_005.dcm "
                       f"(42.50 mm); the spacing elsewhere is 2.5 mm")


def test_several_missing_slices(tmp_path):
    write_series(tmp_path / "ct", pattern(), skip=(4, 5, 6))
    message = one_line_error(read_folder, tmp_path / "ct")
    assert message == (f"{tmp_path / 'ct'}: error: missing slices: 3 slices missing from 40.00 "
                       f"to 45.00 mm along the slice normal, between slice_003.dcm (37.50 mm) "
                       f"and slice_007.dcm (47.50 mm); the spacing elsewhere is 2.5 mm")


def test_uneven_spacing(tmp_path):
    folder = tmp_path / "ct"
    write_series(folder, pattern())
    shutil.move(folder / "slice_009.dcm", tmp_path / "last.dcm")
    write_slice(folder / "slice_009.dcm", np.zeros((12, 16), np.int16), (-5.6, -4.8, 53.3),
                pixel_spacing=(0.8, 0.7))
    message = one_line_error(read_folder, folder)
    assert message == (f"{folder}: error: uneven slice spacing: 3.3 mm between slice_008.dcm "
                       f"and slice_009.dcm, 2.5 mm elsewhere (median)")


def test_rounded_positions_are_not_uneven(tmp_path):
    # 0.625 mm slices with positions written to two decimals: steps of 0.62 and 0.63 mm
    folder = tmp_path / "ct"
    folder.mkdir()
    for k in range(10):
        write_slice(folder / f"s{k}", np.zeros((12, 16), np.int16),
                    (0.0, 0.0, float(f"{k * 0.625:.2f}")), instance=k + 1)
    dataset, _ = read_folder(folder)
    assert dataset.spacing[2] == pytest.approx(0.625, abs=1e-3)


def test_truncated_file(tmp_path):
    paths = write_series(tmp_path / "ct", pattern())
    data = paths[6].read_bytes()
    paths[6].write_bytes(data[:len(data) - 100])
    message = one_line_error(read_folder, tmp_path / "ct")
    assert message.startswith(f"{paths[6]}: error: truncated DICOM file: ")
    paths[6].write_bytes(data[:300])  # cut in the file meta header
    message = one_line_error(read_folder, tmp_path / "ct")
    assert message.startswith(f"{paths[6]}: error: not a readable DICOM file, perhaps "
                              f"truncated (element (0002,")
    assert message.endswith("past the end of the file, 300 bytes)")
    # cut inside SeriesInstanceUID; where it lies depends on the length of the UIDs before it
    at = data.index(b"\x20\x00\x0e\x00UI")
    length = int.from_bytes(data[at + 6:at + 8], "little")
    cut = at + 8 + length - 2
    paths[6].write_bytes(data[:cut])
    message = one_line_error(read_folder, tmp_path / "ct")
    assert message == (f"{paths[6]}: error: not a readable DICOM file, perhaps truncated "
                       f"(element (0020,000E) at byte {at} says {length} bytes, past the end "
                       f"of the file, {cut} bytes)")


@pytest.mark.filterwarnings("ignore::UserWarning")  # pydicom warns of values cut short
def test_every_truncation_is_a_data_error(tmp_path):
    small = pattern((4, 3, 4))
    series = write_series(tmp_path / "ct", small)
    enhanced = tmp_path / "enhanced.dcm"
    write_enhanced_ct(enhanced, [small], [2, 0, 3, 1])
    dose = tmp_path / "dose.dcm"
    shutil.copy(get_testdata_file("rtdose.dcm"), dose)
    for path, read in [(series[1], lambda: read_folder(tmp_path / "ct")),
                       (enhanced, lambda: DicomFileReader().read(enhanced, Options())),
                       (dose, lambda: DicomFileReader().read(dose, Options()))]:
        data = path.read_bytes()
        # every cut in the header, a few in the pixel data
        for size in [*range(0, min(len(data), 1600), 3), *range(1600, len(data), 97)]:
            path.write_bytes(data[:size])
            # a slice cut before its preamble is skipped, which leaves a missing slice
            with pytest.raises(DataError, match=r"^[^\n]*: error: [^\n]*$"):
                read()
                print(f"{path} cut to {size} bytes was read")
        path.write_bytes(data)


def test_pydicoms_truncated_file(tmp_path):
    shutil.copy(get_testdata_file("MR_truncated.dcm"), tmp_path / "MR_truncated.dcm")
    message = one_line_error(read_folder, tmp_path)
    assert message == (f"{tmp_path / 'MR_truncated.dcm'}: error: truncated DICOM file: 9630 "
                       f"bytes, but its 64x64x1 pixels need 8192 after a 1488-byte header")


def test_slices_of_different_sizes(tmp_path):
    folder = tmp_path / "ct"
    write_series(folder, pattern())
    write_slice(folder / "slice_003.dcm", np.zeros((12, 20), np.int16), (-5.6, -4.8, 37.5),
                pixel_spacing=(0.8, 0.7))
    message = one_line_error(read_folder, folder)
    assert message.startswith(f"{folder}: error: slices of different sizes: ")
    assert "is 16x12" in message and "slice_003.dcm is 20x12 (columns x rows)" in message


def test_slices_of_different_orientations(tmp_path):
    folder = tmp_path / "ct"
    write_series(folder, pattern())
    write_slice(folder / "slice_003.dcm", np.zeros((12, 16), np.int16), (-5.6, -4.8, 37.5),
                oblique_orientation(), pixel_spacing=(0.8, 0.7))
    message = one_line_error(read_folder, folder)
    assert message.startswith(f"{folder}: error: slices of different orientations: ")
    assert "slice_003.dcm 0.939693" in message


def test_same_position_without_temporal_key(tmp_path):
    folder = tmp_path / "ct"
    write_series(folder, pattern())
    write_series(folder, pattern(), names=[f"copy_{k}" for k in range(10)])
    message = one_line_error(read_folder, folder)
    assert message == (f"{folder}: error: copy_0 and slice_000.dcm are both at 30.00 mm along "
                       f"the slice normal, and no TemporalPositionIdentifier, TriggerTime or "
                       f"AcquisitionNumber tells them apart as frames")


def test_empty_and_not_dicom_folders(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert not DicomSeriesReader().sniff(empty)
    assert one_line_error(DicomSeriesReader().read, empty, Options()) == \
        f"{empty}: error: the folder is empty"
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "README").write_text("CT of the head, see PACS\n")
    assert not DicomSeriesReader().sniff(notes)
    assert one_line_error(DicomSeriesReader().read, notes, Options()) == \
        f"{notes}: error: no DICOM files here (1 file, none with the DICM preamble)"
    for folder in (empty, notes):  # and through the registry: one line naming the folder
        assert one_line_error(read_dataset, folder, "data3d").startswith(f"{folder}: error: ")


def test_folder_of_non_images(tmp_path):
    shutil.copy(get_testdata_file("rtplan.dcm"), tmp_path / "plan.dcm")
    assert dicom.has_preamble(tmp_path / "plan.dcm")  # the premise: a DICOM file, no image
    message = one_line_error(DicomSeriesReader().read, tmp_path, Options())
    assert message.startswith(f"{tmp_path}: error: no DICOM images here, only 1 other DICOM "
                              f"object (plan.dcm: RT Plan Storage)")


def test_memory_is_checked_before_reading_pixels(tmp_path, monkeypatch):
    write_series(tmp_path / "ct", pattern())

    def no_pixels(*args):
        raise AssertionError("pixel data read before the memory check")

    monkeypatch.setattr(dicom_pixels, "_pixel_array", no_pixels)
    monkeypatch.setattr("shadie_ti.volumes4d.dataset.available_memory", lambda: 1000)
    message = one_line_error(read_folder, tmp_path / "ct")
    assert message.startswith(f"{tmp_path / 'ct'}: error: 16x12x10 as float32 needs about ")


def test_progress_names_the_folder(tmp_path, monkeypatch, capsys):
    write_series(tmp_path / "head_ct", pattern())
    monkeypatch.setenv("SHADIE_PROGRESS", "1")
    read_folder(tmp_path / "head_ct")
    assert "reading head_ct" in capsys.readouterr().err


# 4D series --------------------------------------------------------------------------------


@pytest.mark.parametrize("key", ["TemporalPositionIdentifier", "TriggerTime",
                                 "AcquisitionNumber"])
def test_4d_series_is_split_into_frames(tmp_path, key):
    folder = tmp_path / "4dct"
    keys = {0: 2, 1: 3, 2: 1}  # frame -> key value, not in file-name order
    for frame in range(3):
        extra = {key: keys[frame] * (250 if key == "TriggerTime" else 1)}
        if key == "TemporalPositionIdentifier":
            extra["TriggerTime"] = keys[frame] * 250
        write_series(folder, pattern(frame=frame), names=[f"f{frame}_{k}" for k in range(10)],
                     first_instance=1 + 10 * frame, **extra)
    dataset, _ = read_folder(folder)
    assert dataset.values.shape == (3, *SHAPE) and dataset.frames == 3 and dataset.dims == 3
    for position, frame in enumerate([2, 0, 1]):  # ordered by the key
        np.testing.assert_array_equal(dataset.values[position], pattern(frame=frame))
    assert dataset.frame_times == (None if key == "AcquisitionNumber" else (0.25, 0.5, 0.75))
    assert dataset.metadata["temporal_key"] == key
    assert "(3 frames of 10 slices)" in dataset.source


def test_4d_frames_on_different_grids(tmp_path):
    folder = tmp_path / "4dct"
    write_series(folder, pattern(), names=[f"a{k}" for k in range(10)],
                 TemporalPositionIdentifier=1)
    write_series(folder, pattern((16, 12, 11)), names=[f"b{k}" for k in range(11)],
                 TemporalPositionIdentifier=2)
    message = one_line_error(read_folder, folder)
    assert message == (f"{folder}: error: frames on different grids: frame 2 "
                       f"(TemporalPositionIdentifier 2) has 11 slices, frame 1 "
                       f"(TemporalPositionIdentifier 1) has 10")


def test_4d_frame_with_a_missing_slice(tmp_path):
    folder = tmp_path / "4dct"
    write_series(folder, pattern(), names=[f"a{k}" for k in range(10)],
                 TemporalPositionIdentifier=1)
    write_series(folder, pattern(), names=[f"b{k}" for k in range(10)], skip=(2,),
                 TemporalPositionIdentifier=2)
    message = one_line_error(read_folder, folder)
    assert message == (f"{folder}: error: missing slice: nothing at 35.00 mm along the slice "
                       f"normal, between b1 (32.50 mm) and b3 (37.50 mm); the spacing elsewhere "
                       f"is 2.5 mm")


def test_trigger_time_per_slice_is_not_4d(tmp_path):
    folder = tmp_path / "ct"
    write_series(folder, pattern())
    for k, path in enumerate(sorted(folder.iterdir())):
        ds = pydicom.dcmread(path)
        ds.TriggerTime = 40.0 * k
        ds.save_as(path)
    dataset, _ = read_folder(folder)
    assert dataset.frames == 0 and dataset.values.shape == SHAPE


def test_ct_with_its_dose_in_one_folder(tmp_path):
    folder = tmp_path / "plan"
    write_series(folder, pattern(), series_uid="1.2.3.4.1", description="Planning CT")
    shutil.copy(get_testdata_file("rtdose.dcm"), folder / "RD.dcm")
    shutil.copy(get_testdata_file("rtplan.dcm"), folder / "RP.dcm")
    # a planning export: the CT is the folder's one image series, the dose its RT Dose
    ct, _ = read_folder(folder)
    assert ct.values.shape == (16, 12, 10) and ct.metadata["modality"] == "CT"
    for choice in ({"series": "1.2.777.777.77.7.7777.7777"}, {"modality": "RTDOSE"},
                   {"modality": "rtdose"}, {"series": "RD.dcm"}):
        dose, stored = read_folder(folder, **choice)
        assert dose.values.shape == (10, 10, 15) and stored == np.uint32
        assert dose.metadata["modality"] == "RTDOSE"
    message = one_line_error(read_folder, folder, modality="MR")
    assert message == (f"{folder}: error: no MR here; what is here: RTDOSE, series 1, 15 frames "
                       f"in RD.dcm, BEAM dose (1.2.777.777.77.7.7777.7777); CT 'Planning CT', "
                       f"10 slices (1.2.3.4.1)")


# through the registry ------------------------------------------------------------------


def test_registry_order():
    kinds = [type(reader) for reader in READERS]
    assert kinds.index(DicomSeriesReader) < kinds.index(DicomFileReader) < kinds.index(NpyReader)


def test_read_dataset_end_to_end(tmp_path):
    write_series(tmp_path / "head_ct", pattern())
    dataset = read_dataset(tmp_path / "head_ct", "data3d")
    np.testing.assert_array_equal(dataset.values, pattern())
    normalized = read_dataset(tmp_path / "head_ct", "data3d", {"units": "normalized"})
    np.testing.assert_allclose(normalized.values, pattern() / 32767.0, rtol=1e-6)
    for frame in range(2):
        write_series(tmp_path / "thorax", pattern(frame=frame),
                     names=[f"p{frame}_{k}" for k in range(10)], TemporalPositionIdentifier=frame)
    dataset4d = read_dataset(tmp_path / "thorax", "data4d")
    assert dataset4d.values.shape == (2, *SHAPE) and dataset4d.frames == 2
    message = one_line_error(read_dataset, tmp_path / "thorax", "data3d")
    assert message == (f"{tmp_path / 'thorax'}: error: this holds 2 frames of 16x12x10: "
                       "declare it data4d")
    shutil.copy(get_testdata_file("rtdose.dcm"), tmp_path / "dose.dcm")
    dose = read_dataset(tmp_path / "dose", "data3d")  # the declaration leaves out .dcm
    assert dose.values.shape == (10, 10, 15)


# single files ---------------------------------------------------------------------------


def test_pydicom_rtdose():
    path = Path(get_testdata_file("rtdose.dcm"))
    reader = DicomFileReader()
    assert reader.sniff(path) and not DicomSeriesReader().sniff(path)
    dataset, stored = reader.read(path, Options())
    ds = pydicom.dcmread(path)
    assert ds.NumberOfFrames == 15 and len(ds.GridFrameOffsetVector) == 15
    expected = ds.pixel_array.astype(np.float64) * float(ds.DoseGridScaling)  # (z, rows, cols)
    assert dataset.values.shape == (10, 10, 15) and dataset.frames == 0
    np.testing.assert_allclose(dataset.values, expected.transpose(2, 1, 0), rtol=1e-6)
    affine = expected_affine(ds.ImageOrientationPatient,
                             (ds.PixelSpacing[1], ds.PixelSpacing[0],
                              ds.GridFrameOffsetVector[1] - ds.GridFrameOffsetVector[0]),
                             ds.ImagePositionPatient)
    np.testing.assert_allclose(dataset.affine, affine, atol=1e-9)
    assert stored == np.uint32
    # SimpleITK agrees on the grid; it leaves DoseGridScaling to the caller
    image = sitk.ReadImage(str(path), sitk.sitkFloat64)
    np.testing.assert_allclose(dataset.spacing, image.GetSpacing())
    np.testing.assert_allclose(dataset.affine[:3, 3], image.GetOrigin())
    np.testing.assert_allclose(dataset.values, sitk.GetArrayFromImage(image).transpose(2, 1, 0)
                               * float(ds.DoseGridScaling), rtol=1e-6)
    # this file's DoseUnits is RELATIVE; a GY dose says Gy
    assert dataset.units == {"GY": "Gy", "RELATIVE": "relative"}[ds.DoseUnits]


def test_rtdose_in_gy_with_descending_offsets(tmp_path):
    ds = pydicom.dcmread(get_testdata_file("rtdose.dcm"))
    ds.DoseUnits = "GY"
    ds.GridFrameOffsetVector = [-5.0 * n for n in range(15)]  # as some planning systems write
    ds.save_as(tmp_path / "dose.dcm")
    dataset, _ = DicomFileReader().read(tmp_path / "dose.dcm", Options())
    expected = ds.pixel_array[::-1].astype(np.float64) * float(ds.DoseGridScaling)
    np.testing.assert_allclose(dataset.values, expected.transpose(2, 1, 0), rtol=1e-6)
    origin = np.array(ds.ImagePositionPatient, dtype=float) - [0, 0, 70.0]
    np.testing.assert_allclose(dataset.affine[:3, 3], origin)
    np.testing.assert_allclose(dataset.affine[:3, 2], [0, 0, 5.0])
    assert dataset.units == "Gy"


def test_pydicom_ct_small_is_one_slice():
    path = Path(get_testdata_file("CT_small.dcm"))
    assert DicomSeriesReader().sniff(path) and DicomFileReader().sniff(path)
    ds = pydicom.dcmread(path)
    expected = ds.pixel_array.T.astype(np.float64) * float(ds.RescaleSlope) \
        + float(ds.RescaleIntercept)
    for reader in (DicomSeriesReader(), DicomFileReader()):
        dataset, stored = reader.read(path, Options())
        assert dataset.values.shape == (128, 128, 1) and stored == np.int16
        np.testing.assert_array_equal(dataset.values[:, :, 0], expected)
        assert dataset.units == "HU"
        np.testing.assert_allclose(dataset.affine, expected_affine(
            ds.ImageOrientationPatient, (ds.PixelSpacing[1], ds.PixelSpacing[0],
                                         ds.SliceThickness), ds.ImagePositionPatient))


def write_enhanced_ct(path: Path, volumes: list[np.ndarray], order: list[int],
                      per_frame_rescale: bool = False) -> None:
    """An Enhanced CT file of `volumes` (each columns x rows x slices) at 0.7 x 0.8 x 2.5
    mm, frames written in `order` (of slice indices), volume t at TemporalPositionIndex t+1."""
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = EnhancedCTImageStorage
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = FileDataset(str(path), {}, file_meta=meta, preamble=b"\0" * 128)
    ds.SOPClassUID, ds.SOPInstanceUID = EnhancedCTImageStorage, meta.MediaStorageSOPInstanceUID
    ds.StudyInstanceUID, ds.SeriesInstanceUID = STUDY, generate_uid()
    ds.FrameOfReferenceUID, ds.Modality = FRAME_OF_REFERENCE, "CT"
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    columns, rows, _ = volumes[0].shape
    ds.Rows, ds.Columns = rows, columns
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
    measures, plane, rescale = DicomDataset(), DicomDataset(), DicomDataset()
    measures.PixelSpacing, measures.SliceThickness = [0.8, 0.7], 2.5
    plane.ImageOrientationPatient = list(AXIAL)
    rescale.RescaleSlope, rescale.RescaleIntercept, rescale.RescaleType = 1, -1024, "HU"
    shared = DicomDataset()
    shared.PixelMeasuresSequence, shared.PlaneOrientationSequence = [measures], [plane]
    if not per_frame_rescale:
        shared.PixelValueTransformationSequence = [rescale]
    ds.SharedFunctionalGroupsSequence = [shared]
    frames, pixels = [], []
    for t, volume in enumerate(volumes):
        for k in order:
            position, content = DicomDataset(), DicomDataset()
            position.ImagePositionPatient = [-5.6, -4.8, 30.0 + 2.5 * k]
            content.TemporalPositionIndex, content.InStackPositionNumber = t + 1, k + 1
            groups = DicomDataset()
            groups.PlanePositionSequence, groups.FrameContentSequence = [position], [content]
            intercept = -1024.0
            if per_frame_rescale:
                frame_rescale = DicomDataset()
                intercept = -1024.0 + 10 * k
                frame_rescale.RescaleSlope, frame_rescale.RescaleIntercept = 1, intercept
                groups.PixelValueTransformationSequence = [frame_rescale]
            frames.append(groups)
            pixels.append(np.round(volume[:, :, k].T - intercept).astype("<i2"))
    ds.PerFrameFunctionalGroupsSequence = frames
    ds.NumberOfFrames = len(frames)
    ds.PixelData = np.stack(pixels).tobytes()
    ds.save_as(path, enforce_file_format=True)


@pytest.mark.parametrize("per_frame_rescale", [False, True])
def test_enhanced_ct(tmp_path, per_frame_rescale):
    path = tmp_path / "enhanced.dcm"
    order = [9, 3, 0, 5, 1, 7, 2, 8, 4, 6]
    write_enhanced_ct(path, [pattern()], order, per_frame_rescale)
    reader = DicomFileReader()
    assert reader.sniff(path) and not DicomSeriesReader().sniff(path)
    dataset, stored = reader.read(path, Options())
    np.testing.assert_array_equal(dataset.values, pattern())
    np.testing.assert_allclose(dataset.affine, expected_affine(AXIAL, (0.7, 0.8, 2.5),
                                                               (-5.6, -4.8, 30.0)), atol=1e-9)
    assert dataset.units == "HU" and stored == np.int16 and dataset.frames == 0


def test_enhanced_ct_with_temporal_positions(tmp_path):
    path = tmp_path / "enhanced4d.dcm"
    write_enhanced_ct(path, [pattern(frame=0), pattern(frame=1)], list(range(10))[::-1])
    dataset = read_dataset(path, "data4d")
    assert dataset.values.shape == (2, *SHAPE)
    np.testing.assert_array_equal(dataset.values[1], pattern(frame=1))
    assert dataset.metadata["temporal_key"] == "TemporalPositionIndex"


def test_file_that_holds_no_image():
    path = Path(get_testdata_file("rtstruct.dcm"))
    message = one_line_error(DicomFileReader().read, path, Options())
    assert message == f"{path}: error: this DICOM file holds no image (rtstruct.dcm: RT " \
                      f"Structure Set Storage)"


def test_a_file_without_an_image_and_an_overlong_sop_class_warns_nothing(tmp_path):
    """Naming the SOP class of a file that holds no image must not let pydicom's warning
    about a UID longer than 64 characters through (a fuzzed file found it)."""
    import warnings

    from pydicom.dataset import FileMetaDataset
    from pydicom.uid import ExplicitVRLittleEndian

    ds = pydicom.dcmread(get_testdata_file("rtstruct.dcm"), force=True)
    ds.file_meta = FileMetaDataset()
    ds.file_meta.TransferSyntaxUID = ExplicitVRLittleEndian
    path = tmp_path / "long_uid.dcm"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pydicom warns as the test makes it, too
        ds.SOPClassUID = "1.2.840.10008." + "5" * 80
        ds.save_as(path, enforce_file_format=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        message = one_line_error(DicomFileReader().read, path, Options())
    assert message.startswith(f"{path}: error: this DICOM file holds no image (long_uid.dcm: "
                              f"1.2.840.10008.555")


def test_series_option_on_a_file():
    path = Path(get_testdata_file("rtdose.dcm"))
    message = one_line_error(DicomFileReader().read, path, Options(series="1.2.3"))
    assert message.startswith(f"{path}: error: no series '1.2.3' here (by SeriesInstanceUID, "
                              f"SeriesNumber or SeriesDescription); what is here: RTDOSE, "
                              f"series 1, 15 frames in rtdose.dcm, BEAM dose "
                              f"(1.2.777.777.77.7.7777.7777)")


# the fast header reader (dicom_header.py) against pydicom -------------------------------


def pydicom_values(path: Path) -> tuple[dict, dict, int]:
    """What the fast reader keeps, as pydicom reads it: the values, the file meta values
    and where the Pixel Data element starts."""
    with open(path, "rb") as f:
        ds = pydicom.dcmread(f, stop_before_pixels=True)
        offset = f.tell()
    values = {keyword: ds.get(keyword) for keyword in dicom_header.TAGS if keyword in ds}
    meta = {keyword: ds.file_meta.get(keyword) for keyword in dicom_header.META_TAGS
            if keyword in ds.file_meta}
    return values, meta, offset


def assert_agrees_with_pydicom(path: Path) -> None:
    header = dicom_header.read_header(path)
    assert header is not None, path
    values, meta, offset = pydicom_values(path)
    assert set(header.values) == set(values)
    for keyword, value in values.items():
        ours = header.get(keyword)
        if isinstance(value, (list, tuple, pydicom.multival.MultiValue)):
            assert ours == tuple(float(v) for v in value), keyword
        elif isinstance(value, float):  # DSfloat: its str keeps the file's text
            assert type(ours) is float and ours == value, keyword
        elif isinstance(value, int):  # IS and US
            assert type(ours) is int and ours == value, keyword
        else:
            assert type(ours) is str and ours == str(value), keyword
    assert header.file_meta.values == {k: str(v) for k, v in meta.items()}
    assert header.pixel_offset == offset and header.size == path.stat().st_size


def images_both_ways(path: Path, monkeypatch) -> tuple:
    fast = dicom_slices.read_image_header(path)
    with monkeypatch.context() as patch:
        patch.setattr(dicom_slices, "read_fast_header", lambda path: None)
        slow = dicom_slices.read_image_header(path)
    return fast, slow


def assert_same_image(fast, slow) -> None:
    assert (fast.series_uid, fast.sop_uid, fast.modality, fast.description, fast.stored,
            fast.units, fast.metadata, fast.warnings, fast.multi_frame) == \
        (slow.series_uid, slow.sop_uid, slow.modality, slow.description, slow.stored,
         slow.units, slow.metadata, slow.warnings, slow.multi_frame)
    for a, b in zip(fast.slices, slow.slices, strict=True):
        for name in ("orientation", "position"):
            assert np.array_equal(getattr(a, name), getattr(b, name))
        for name in ("rows", "columns", "pixel_spacing", "thickness", "slope", "intercept",
                     "temporal", "assumed", "instance", "between", "raw", "frame"):
            assert getattr(a, name) == getattr(b, name), name


@pytest.mark.parametrize("implicit", [False, True])
def test_fast_header_agrees_with_pydicom(tmp_path, implicit, monkeypatch):
    """The writer of `shadie sample-data` (a 4D phase: temporal tags) and the tests' own
    series, explicit and implicit VR: every kept value, the pixel offset, and the image
    `dicom_slices.interpret_header` makes of it are pydicom's."""
    from pydicom.uid import ImplicitVRLittleEndian

    from shadie_ti.volumes4d.writers import uid, write_dicom_series

    affine = np.diag([0.98, 0.98, 2.0, 1.0])
    affine[:3, 3] = (-250.0, -250.0, -150.0)
    files = write_dicom_series(tmp_path / "sample", pattern(), affine, study=uid(1, 7),
                               series=uid(1, 7, 1), frame_of_reference=uid(1, 7, 2),
                               description="sample", phase=2, trigger_ms=800.0)
    files += write_series(tmp_path / "own", pattern(), orientation=oblique_orientation(),
                          slope=[1.0, 0.5] * 5, intercept=-1024.5, AcquisitionNumber=3,
                          SpacingBetweenSlices="2.5")[:3]
    if implicit:
        for path in files:
            ds = pydicom.dcmread(path)
            ds.file_meta.TransferSyntaxUID = ImplicitVRLittleEndian
            ds.save_as(path, implicit_vr=True, little_endian=True)
    for path in files:
        assert_agrees_with_pydicom(path)
        fast, slow = images_both_ways(path, monkeypatch)
        assert_same_image(fast, slow)
        assert fast.slices[0].raw == (dicom_header.read_header(path).pixel_offset,
                                      not implicit, "<i2")
    dataset, _ = read_folder(tmp_path / "sample")
    assert np.array_equal(dataset.values, pattern())


def test_fast_header_skips_sequences(tmp_path, monkeypatch):
    """Sequences of undefined and of defined length (a scanner's ReferencedImageSequence,
    nested) are skipped, and what follows them is read."""
    from pydicom.sequence import Sequence as DicomSequence

    item = DicomDataset()
    item.ReferencedSOPClassUID, item.ReferencedSOPInstanceUID = CTImageStorage, generate_uid()
    inner = DicomDataset()
    inner.CodeValue = "1"
    item.PurposeOfReferenceCodeSequence = DicomSequence([inner])
    for undefined in (True, False):
        path = tmp_path / f"seq{undefined}.dcm"
        write_slice(path, np.zeros((4, 5), np.int16), (0, 0, 0),
                    ReferencedImageSequence=DicomSequence([item, item]))
        ds = pydicom.dcmread(path)
        for element in (ds["ReferencedImageSequence"],
                        ds.ReferencedImageSequence[0]["PurposeOfReferenceCodeSequence"]):
            element.is_undefined_length = undefined
        ds.save_as(path)
        assert_agrees_with_pydicom(path)
        assert_same_image(*images_both_ways(path, monkeypatch))


@pytest.mark.parametrize("name", ["MR_small_bigendian.dcm", "MR_small_RLE.dcm",
                                  "MR_small_jp2klossless.dcm", "rtdose.dcm", "rtplan.dcm"])
def test_fast_header_leaves_other_files_to_pydicom(name, monkeypatch):
    """Big endian, compressed, an RT Dose, an object that is no image: None, and pydicom
    reads the file (multi-frame images: `test_fast_header_leaves_odd_values_to_pydicom`
    and the enhanced CT tests)."""
    path = Path(get_testdata_file(name))
    assert dicom_header.read_header(path) is None
    calls = []
    monkeypatch.setattr(dicom_slices, "read_fast_header",
                        lambda p: calls.append(p) or dicom_header.read_header(p))
    try:
        dicom_slices.read_image_header(path)
    except DataError:
        pass
    assert calls == [path]


@pytest.mark.parametrize("extra", [{"PixelSpacing": "0.8"}, {"RescaleSlope": "1e999"},
                                   {"InstanceNumber": "1.0"}, {"RescaleSlope": "1_0"},
                                   {"SeriesDescription": "K\u00f6rper"},
                                   {"SeriesDescription": "a\\b"}, {"NumberOfFrames": "2"},
                                   {"Rows": None}])
def test_fast_header_leaves_odd_values_to_pydicom(tmp_path, extra, monkeypatch):
    """A value of another form or multiplicity than DICOM's, non-ASCII text, a missing
    required tag: None, so pydicom reads (and words any error about) the file."""
    path = tmp_path / "odd.dcm"
    write_slice(path, np.zeros((4, 5), np.int16), (0, 0, 0))
    ds = pydicom.dcmread(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pydicom's own checks of the odd values
        for keyword, value in extra.items():
            if value is None:
                del ds[keyword]
            elif keyword == "SeriesDescription" and not value.isascii():
                ds.SpecificCharacterSet = "ISO_IR 100"
                ds.SeriesDescription = value
            elif keyword in ds:
                ds[keyword].value = value  # written as it is
            else:
                setattr(ds, keyword, value)
        ds.save_as(path)
    assert dicom_header.read_header(path) is None


def test_fast_header_of_a_truncated_file_is_none(tmp_path):
    path = tmp_path / "cut.dcm"
    write_slice(path, np.zeros((4, 5), np.int16), (0, 0, 0))
    data = path.read_bytes()
    offset = dicom_header.read_header(path).pixel_offset
    for end in (100, 140, 300, offset - 3, offset + 4):
        path.write_bytes(data[:end])
        try:  # None (pydicom then says why), or an element that runs past the end
            assert dicom_header.read_header(path) is None, end
        except dicom_header.PastTheEnd as err:
            assert f"past the end of the file, {end} bytes" in str(err)


@pytest.mark.parametrize("dtype", ["float32", "float16", "int16"])
@pytest.mark.parametrize("share", [64, 4, 1], ids=["1-slice", "5-slices", "frame"])
def test_series_streams_into_the_field_as_pydicom_reads_it(tmp_path, monkeypatch, dtype,
                                                           share):
    """The pixels go into the field as read (`stream.Slices`: turned, rescaled and
    converted by a kernel, then edge copies made): equal to pydicom's pixel arrays,
    rescaled in float32, converted to the storage type with NumPy, padded by np.pad."""
    import taichi as ti

    from shadie_ti.runtime import init_taichi
    from shadie_ti.to_taichi import lib
    from shadie_ti.to_taichi.fields import FieldSink, HostSink, taichi_dtype
    from shadie_ti.volumes4d.stream import Slices, stream_into

    init_taichi("cpu")
    monkeypatch.setattr(dicom_pixels, "BLOCK_SHARE", share)
    shape = (19, 7, 10)  # 19 columns: two whole tiles of lib.TURN and a part
    if dtype == "int16":  # whole numbers: slopes of 1, whole intercepts
        slopes, intercepts = np.ones(10), np.where(np.arange(10) % 3, -1024.0, -1000.0)
    else:
        slopes = np.array([0.37, 1.0, 2.5, 0.05, 1.0, 0.37, 3.3, 1.0, 0.5, -0.5])
        intercepts = np.array([-1024.3, 0.0, -1000.0, 0.0, 7.25, -1024.3, 0.0, 1.5, -1.0, 0.0])
    for frame in range(2):
        write_series(tmp_path / "ct", pattern(shape, frame), slope=slopes,
                     intercept=intercepts, names=[f"f{frame}_{k:02d}.dcm" for k in range(10)],
                     TemporalPositionIdentifier=frame + 1)
    source = read_dataset(tmp_path / "ct", "data4d", {"dtype": dtype}, stream=True).values
    assert all(isinstance(block, Slices) for _, _, block in source.blocks(1))
    pad = lib.PAD
    padded = tuple(n + 2 * pad for n in shape)
    field = ti.ndarray(taichi_dtype(np.dtype(dtype)), 2 * int(np.prod(padded)))
    sink = FieldSink(field, shape, (padded[1] * padded[2], padded[2], 1),
                     int(np.prod(padded)), 2)
    streamed = stream_into(source, sink)

    expected = np.empty((2, *shape), np.float32)
    for path in sorted((tmp_path / "ct").iterdir()):
        ds = pydicom.dcmread(path)
        frame, k = int(path.name[1]), int(path.name[3:5])
        expected[frame, :, :, k] = ds.pixel_array.T.astype(np.float32) * \
            np.float32(ds.RescaleSlope) + np.float32(ds.RescaleIntercept)
    stored = expected.astype(dtype)
    want = np.stack([np.pad(v, pad, mode="edge") for v in stored])
    got = field.to_numpy().reshape(2, *padded)
    np.testing.assert_array_equal(got, want)
    assert streamed.value_range == (float(stored.min()), float(stored.max()))
    # frames on demand keep them in host memory, in the same layout (`HostSink`)
    host = np.zeros(field.shape, np.dtype(dtype))
    stream_into(source, HostSink(host, shape, sink.strides, sink.frame_stride, 2))
    np.testing.assert_array_equal(host.reshape(2, *padded), want)
    # and the same values through NumPy (read_dataset's array: `ArraySink.write_slices`),
    # each frame x fastest in memory, as the slices are
    array = read_dataset(tmp_path / "ct", "data4d", {"dtype": dtype}).values
    assert array.dtype == np.dtype(dtype) and array.shape == (2, *shape)
    assert array[1].flags.f_contiguous
    np.testing.assert_array_equal(array, stored)


def test_the_uids_known_without_pydicom_are_pydicoms():
    """The header reading names the common SOP classes and uncompressed transfer
    syntaxes without importing pydicom (`dicom_slices.KNOWN_UIDS`); each says what
    pydicom's UID says, and pydicom decodes the native ones without a plugin."""
    from pydicom.pixels import get_decoder
    from pydicom.uid import UID

    from shadie_ti.volumes4d.dicom_slices import KNOWN_UIDS, NATIVE_SYNTAXES

    for text, known in KNOWN_UIDS.items():
        theirs = UID(text)
        assert (known, known.name, known.is_transfer_syntax) == \
            (theirs, theirs.name, theirs.is_transfer_syntax), text
        if theirs.is_transfer_syntax:
            for attribute in ("is_compressed", "is_deflated", "is_little_endian",
                              "is_implicit_VR"):
                assert getattr(known, attribute) == getattr(theirs, attribute), text
    assert len(NATIVE_SYNTAXES) == 3
    assert all(get_decoder(UID(u)).is_available for u in NATIVE_SYNTAXES)


def test_a_scan_of_plain_slices_imports_no_pydicom(tmp_path):
    """A series the fast reader reads whole: pydicom, and its decoders, stay unimported
    (a process's first scan paid 0.25-0.5 s for them)."""
    import subprocess
    import sys

    from shadie_ti.volumes4d.writers import uid, write_dicom_series

    write_dicom_series(tmp_path / "ct", np.zeros((4, 3, 5), np.float32), np.eye(4),
                       study=uid(61), series=uid(61, 1), frame_of_reference=uid(61, 2),
                       description="CT")
    code = ("import sys; from pathlib import Path; from shadie_ti.volumes4d import dicom\n"
            "found = dicom._scan(dicom.folder_files(Path(sys.argv[1])))\n"
            "print(len(found[0]), 'pydicom' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "ct")],
                          capture_output=True, text=True, timeout=60)
    assert done.stdout.split() == ["5", "False"], done.stderr
