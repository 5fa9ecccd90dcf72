"""Broken and unusual data (issue 11): a corpus of small bad files written into tmp_path,
each read by `shadie info` and `shadie render` as a user would, in process.

A bad file is one line on stderr naming it (`PATH: error: ...`), no traceback, exit
status 1, and no output image (nor a temporary file beside it). Unusual files that can
be used load, with a warning saying what was assumed or replaced: NaN and infinite
values, and geometry a file lacks, which is taken as SimpleITK takes it (each is
compared with SimpleITK's reading of the same file). docs/reliability.md lists every
case with its message.
"""

from __future__ import annotations

import shutil
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import nibabel as nib
import numpy as np
import pydicom
import pytest
import SimpleITK as sitk
from PIL import Image
from pydicom.data import get_testdata_file
from pydicom.dataset import Dataset as DicomDataset
from pydicom.dataset import FileDataset, FileMetaDataset
from pydicom.uid import (
    UID,
    EnhancedMRImageStorage,
    ExplicitVRLittleEndian,
    MRImageStorage,
    generate_uid,
)

from shadie_ti.cli import main
from shadie_ti.volumes4d.dataset import DataError, Dataset
from shadie_ti.volumes4d.registry import read_dataset
from tests.test_dicom import pattern, write_series, write_slice

# --- writing the corpus ------------------------------------------------------------------


def small_series(folder: Path, **options) -> list[Path]:
    """A CT series of 4x3 pixels, 4 slices (pattern values), as tests/test_dicom.py writes."""
    return write_series(folder, pattern((4, 3, 4)), **options)


def without(path: Path, *keywords: str) -> Path:
    """The DICOM file at `path` rewritten without the attributes `keywords`."""
    ds = pydicom.dcmread(path)
    for keyword in keywords:
        delattr(ds, keyword)
    ds.save_as(path, enforce_file_format=True)
    return path


def cut(path: Path, size: int) -> Path:
    path.write_bytes(path.read_bytes()[:size])
    return path


def write_multiframe(path: Path, frames: int = 4, enhanced: bool = False, **geometry) -> Path:
    """An MR of `frames` frames of 6x5 pixels (frame f holds 10 * f + the column), with no
    per-frame positions: a classic MR Image Storage file (its geometry attributes as
    `geometry` gives them), or an Enhanced MR whose functional groups have pixel
    measures and an orientation but no PlanePositionSequence."""
    sop = EnhancedMRImageStorage if enhanced else MRImageStorage
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID, meta.MediaStorageSOPInstanceUID = sop, generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = FileDataset(str(path), {}, file_meta=meta, preamble=b"\0" * 128)
    ds.SOPClassUID, ds.SOPInstanceUID = sop, meta.MediaStorageSOPInstanceUID
    ds.StudyInstanceUID, ds.SeriesInstanceUID = generate_uid(), generate_uid()
    ds.Modality, ds.SamplesPerPixel, ds.PhotometricInterpretation = "MR", 1, "MONOCHROME2"
    ds.Rows, ds.Columns, ds.NumberOfFrames = 6, 5, frames
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
    if enhanced:
        measures, plane, shared = DicomDataset(), DicomDataset(), DicomDataset()
        measures.PixelSpacing, measures.SliceThickness = [0.8, 0.7], 2.0
        plane.ImageOrientationPatient = [0, 1, 0, 0, 0, -1]
        shared.PixelMeasuresSequence, shared.PlaneOrientationSequence = [measures], [plane]
        ds.SharedFunctionalGroupsSequence = [shared]
        groups = []
        for f in range(frames):
            content, group = DicomDataset(), DicomDataset()
            content.InStackPositionNumber = f + 1
            group.FrameContentSequence = [content]
            groups.append(group)
        ds.PerFrameFunctionalGroupsSequence = groups
    for keyword, value in geometry.items():
        setattr(ds, keyword, value)
    pixels = 10 * np.arange(frames)[:, None, None] + np.arange(5)[None, None, :] \
        + np.zeros((frames, 6, 5))
    ds.PixelData = pixels.astype("<i2").tobytes()
    ds.save_as(path, enforce_file_format=True)
    return path


def write_npy(path: Path, values) -> Path:
    np.save(path, np.asarray(values))
    return path


def write_mha(path: Path, values: np.ndarray) -> Path:
    sitk.WriteImage(sitk.GetImageFromArray(values.transpose(2, 1, 0).copy()), str(path))
    return path


def write_nii(path: Path, values: np.ndarray) -> Path:
    nib.save(nib.Nifti1Image(values, np.diag([2.0, 3.0, 4.0, 1.0])), str(path))
    return path


def patched(path: Path, offset: int, data: bytes) -> Path:
    raw = bytearray(path.read_bytes())
    raw[offset:offset + len(data)] = data
    path.write_bytes(bytes(raw))
    return path


def with_syntax(path: Path, syntax: str) -> Path:
    """A file's TransferSyntaxUID replaced in its bytes by another of the same length
    (pydicom will not write one it does not know)."""
    old = ExplicitVRLittleEndian.encode() + b"\0"
    raw = path.read_bytes()
    assert raw.count(old) == 1 and len(syntax) == len(old)
    path.write_bytes(raw.replace(old, syntax.encode()))
    return path


def pydicom_file(tmp: Path, name: str) -> Path:
    return Path(shutil.copy(get_testdata_file(name), tmp / name))


def decodable(path: Path) -> bool:
    from pydicom.pixels import get_decoder

    return get_decoder(pydicom.dcmread(path).file_meta.TransferSyntaxUID).is_available


def four_d_series_of_two_sizes(tmp: Path) -> Path:
    folder = tmp / "ct4d"
    write_series(folder, pattern((4, 3, 3)), names=[f"a{k}.dcm" for k in range(3)],
                 TemporalPositionIdentifier=1)
    write_series(folder, pattern((5, 3, 3)), names=[f"b{k}.dcm" for k in range(3)],
                 TemporalPositionIdentifier=2)
    return folder


def frame_folder(tmp: Path, *shapes: tuple[int, ...]) -> Path:
    folder = tmp / "frames"
    folder.mkdir()
    for n, shape in enumerate(shapes, start=1):
        np.save(folder / f"f{n}.npy", np.zeros(shape, np.float32))
    return folder


def symlink_loop(tmp: Path) -> Path:
    (tmp / "loop_a.npy").symlink_to(tmp / "loop_b.npy")
    (tmp / "loop_b.npy").symlink_to(tmp / "loop_a.npy")
    return tmp / "loop_a.npy"


@dataclass(frozen=True)
class Bad:
    """A bad file: how to write it (returning the path to read), the declared kind, what
    the message says, and (when not the path read) the file the message names."""

    write: Callable[[Path], Path]
    kind: str
    says: str
    names: Callable[[Path], Path] | None = None


BAD = {
    "dicom-cut-in-pixel-data": Bad(
        lambda t: (cut(small_series(t / "ct")[1], -10), t / "ct")[1], "data3d",
        "error: truncated DICOM file: ", lambda t: t / "ct" / "slice_001.dcm"),
    "dicom-cut-in-header": Bad(
        lambda t: cut(write_one_slice(t / "one.dcm"), 300), "data3d",
        "error: not a readable DICOM file, perhaps truncated (element (0002,"),
    "dicom-made-up-transfer-syntax": Bad(
        lambda t: with_syntax(write_one_slice(t / "one.dcm"), "1.2.3.4.5.6.7.8.9.10"),
        "data3d", "error: unknown transfer syntax 1.2.3.4.5.6.7.8.9.10: pydicom cannot decode "
                  "its pixel data"),
    "dicom-missing-slice": Bad(
        lambda t: (small_series(t / "ct", skip=(2,)), t / "ct")[1], "data3d",
        "error: missing slice: nothing at 35.00 mm along the slice normal, between "
        "slice_001.dcm (32.50 mm) and slice_003.dcm (37.50 mm); the spacing elsewhere is "
        "2.5 mm"),
    "dicom-duplicate-position": Bad(
        lambda t: (small_series(t / "ct"), write_one_slice(t / "ct" / "again.dcm",
                                                           z=32.5), t / "ct")[2],
        "data3d", "error: again.dcm and slice_001.dcm are both at 32.50 mm along the slice "
                  "normal, and no TemporalPositionIdentifier, TriggerTime or AcquisitionNumber "
                  "tells them apart as frames"),
    "dicom-4d-frames-of-two-sizes": Bad(
        four_d_series_of_two_sizes, "data4d",
        "error: slices of different sizes: a0.dcm is 4x3 and b0.dcm is 5x3 (columns x rows)"),
    "npy-ragged-frames": Bad(
        lambda t: write_npy(t / "ragged.npy", np.array(
            [np.zeros((2, 2, 2)), np.zeros((3, 3, 3))], dtype=object)), "data4d",
        "error: not a readable NumPy file (it holds Python objects, as NumPy saves a list of "
        "arrays of different shapes; a dataset is one array of numbers)"),
    "frame-folder-of-two-shapes": Bad(
        lambda t: frame_folder(t, (4, 4, 4), (4, 4, 3)), "data4d",
        "error: frame f2.npy is 4x4x3 but the first frame f1.npy is 4x4x4; every frame of a "
        "4D folder must have the same grid", lambda t: t / "frames" / "f2.npy"),
    "npy-0x4x4": Bad(
        lambda t: write_npy(t / "empty.npy", np.zeros((0, 4, 4), np.float32)), "data3d",
        "error: an empty array of shape 0x4x4: a dataset needs at least one value along "
        "every axis"),
    "npy-4x4x0": Bad(
        lambda t: write_npy(t / "empty.npy", np.zeros((4, 4, 0), np.int16)), "data3d",
        "error: an empty array of shape 4x4x0: a dataset needs at least one value along "
        "every axis"),
    "nifti-4x4x0": Bad(
        lambda t: write_nii(t / "empty.nii", np.zeros((4, 4, 0), np.int16)), "data3d",
        "error: an empty array of shape 4x4x0: a dataset needs at least one value along "
        "every axis"),
    "mha-4x4x0": Bad(
        lambda t: (t / "empty.mha").write_text(
            "ObjectType = Image\nNDims = 3\nDimSize = 4 4 0\nElementType = MET_SHORT\n"
            "ElementDataFile = LOCAL\n") and t / "empty.mha", "data3d",
        "error: an empty array of shape 4x4x0: a dataset needs at least one value along "
        "every axis"),
    "nifti-wrong-sizeof-hdr": Bad(
        lambda t: patched(write_nii(t / "bad.nii", np.zeros((3, 3, 3), np.int16)), 0,
                          (349).to_bytes(4, "little")), "data3d",
        "error: not a readable NIfTI file (its sizeof_hdr is 349, not 348 or 540: a broken "
        "header)"),
    "nifti-wrong-magic": Bad(
        lambda t: patched(write_nii(t / "bad.nii", np.zeros((3, 3, 3), np.int16)), 344,
                          b"xyz\0"), "data3d", "error: not a readable NIfTI file ("),
    "nifti-cut-in-header": Bad(
        lambda t: cut(write_nii(t / "bad.nii", np.zeros((3, 3, 3), np.int16)), 200),
        "data3d", "error: not a readable NIfTI file ("),
    "folder-without-images": Bad(
        lambda t: (t / "nothing").mkdir() or t / "nothing", "data3d",
        "error: no volume files in this folder; a 4D folder holds one 3D file "
        "(.npy, .mha, .nii.gz, ...) or DICOM series folder per frame (it is empty)"),
    "folder-with-a-readme": Bad(
        lambda t: (t / "notes").mkdir() or (t / "notes" / "README.txt").write_text("hi")
        and t / "notes", "data3d",
        "error: no volume files in this folder; a 4D folder holds one 3D file "
        "(.npy, .mha, .nii.gz, ...) or DICOM series folder per frame (ignored: README.txt)"),
    "parent-is-a-file": Bad(
        lambda t: (t / "plain.npy").write_bytes(b"x") and t / "plain.npy" / "ct.npy", "data3d",
        "error: no such file or folder"),
    "symlink-loop": Bad(symlink_loop, "data3d", "error: no such file or folder"),
}
# an empty file of every suffix a reader claims
for _suffix in (".npy", ".npz", ".dcm", ".mha", ".nrrd", ".nii", ".nii.gz", ".png"):
    BAD[f"empty{_suffix}"] = Bad(
        lambda t, s=_suffix: (t / f"empty{s}").write_bytes(b"") or t / f"empty{s}",
        "data1d_rgba" if _suffix == ".png" else "data3d", "error: ")


def write_one_slice(path: Path, z: float = 30.0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_slice(path, np.zeros((3, 4), np.int16), (-5.6, -4.8, z), instance=7)
    return path


SHADERS = {
    "data3d": "vol = data3d({path!r})\nreturn nearest_query_3d(vol, 0.5 * (S + E))\n",
    "data4d": "vol = data4d({path!r})\nreturn linear_query_4d(vol, 0.5 * (S + E), 0.0)\n",
    "data1d_rgba": "tf = data1d_rgba({path!r})\nreturn linear_query_1d_rgba(tf, 0.5).rgb\n",
}


READER_MODULES = ("pydicom", "nibabel", "numpy", "PIL", "volumes4d")  # where warnings start


def run(capsys, *argv: str) -> tuple[int, str, str]:
    """`shadie ARGV` in process: its status, stdout and stderr. Python warnings (pydicom's,
    nibabel's) would print on stderr beside the message, so there must be none."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status = main(list(argv))
    captured = capsys.readouterr()
    assert [str(w.message) for w in caught if any(
        reader in w.filename for reader in READER_MODULES)] == []
    return status, captured.out, captured.err


def assert_one_line_error(err: str, path: Path, says: str) -> None:
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith(f"{path}: error: "), err
    assert says in err, err
    assert "Traceback" not in err and ".cxx" not in err


@pytest.mark.parametrize("case", list(BAD))
def test_bad_data_is_one_line_exit_1_and_no_output(case, tmp_path, capsys):
    bad = BAD[case]
    data = tmp_path / "data"
    data.mkdir()
    path = bad.write(data)
    named = bad.names(data) if bad.names else path
    status, out, err = run(capsys, "info", str(path))
    assert status == 1 and out == ""
    assert_one_line_error(err, named, bad.says)
    work = tmp_path / "work"
    work.mkdir()
    shader = work / "bad.py"
    shader.write_text(SHADERS[bad.kind].format(path=str(path)), encoding="utf-8")
    status, out, render_err = run(capsys, "render", str(shader), "-o", str(work / "out.png"),
                                  "--size", "4x4")
    assert status == 1 and out == ""
    assert_one_line_error(render_err, named, bad.says)
    assert render_err == err  # the same message from both commands
    assert sorted(p.name for p in work.iterdir()) == ["bad.py"]  # no out.png, no temp file


def permissions_apply(folder: Path) -> bool:
    """Whether a file of mode 000 is unreadable here (not to root, nor to a process with
    CAP_DAC_OVERRIDE)."""
    probe = folder / "probe"
    probe.write_bytes(b"x")
    probe.chmod(0)
    try:
        probe.read_bytes()
    except PermissionError:
        return True
    finally:
        probe.chmod(0o644)
        probe.unlink()
    return False


@pytest.mark.parametrize("what", ["file", "folder"])
def test_unreadable_file_or_folder(what, tmp_path, capsys):
    if not permissions_apply(tmp_path):
        pytest.skip("this process reads a file whatever its permissions (root)")
    if what == "file":
        path = write_npy(tmp_path / "locked.npy", np.zeros((2, 2, 2), np.float32))
    else:
        path = tmp_path / "locked"
        small_series(path)
    path.chmod(0)
    try:
        status, out, err = run(capsys, "info", str(path))
    finally:
        path.chmod(0o755)
    assert status == 1 and out == ""
    assert_one_line_error(err, path, "error: ")


@pytest.mark.parametrize("name", ["JPEG-LS", "JPEG 2000"])
def test_compressed_dicom_without_its_decoder(name, tmp_path, capsys):
    """pydicom's own compressed MR: read when a decoder is installed, else refused before
    any pixel is read, naming the transfer syntax."""
    file = {"JPEG-LS": "MR_small_jpeg_ls_lossless.dcm",
            "JPEG 2000": "MR_small_jp2klossless.dcm"}[name]
    path = pydicom_file(tmp_path, file)
    syntax = UID(pydicom.dcmread(path).file_meta.TransferSyntaxUID)
    status, out, err = run(capsys, "info", str(path))
    if decodable(path):
        assert status == 0 and "64 x 64 x 1" in out
        return
    assert status == 1 and out == ""
    assert_one_line_error(err, path, f"error: pixel data in {syntax.name} ({syntax}), and no "
                                     f"decoder for it is installed (")


def test_all_nan_is_refused(tmp_path, capsys):
    path = write_npy(tmp_path / "nan.npy", np.full((2, 2, 2), np.nan, np.float32))
    with pytest.raises(DataError) as caught:
        read_dataset(path, "data3d")
    assert str(caught.value) == f"{path}: error: all 8 values are NaN or infinite: nothing " \
                                f"to show"
    status, out, _ = run(capsys, "info", str(path))
    assert status == 0 and "  warning      all 8 values are NaN or infinite" in out


# --- NaN and infinity: loaded, replaced, and said ----------------------------------------------

NAN_WRITERS = {".npy": write_npy, ".mha": write_mha, ".nii.gz": write_nii}


def with_non_finite() -> np.ndarray:
    values = np.arange(27, dtype=np.float32).reshape(3, 3, 3) - 5.0  # -5 ... 21
    values[0, 0, 0] = values[1, 2, 0] = np.nan
    values[2, 2, 2] = np.inf
    values[0, 1, 2] = -np.inf
    return values


@pytest.mark.parametrize("suffix", list(NAN_WRITERS))
def test_nan_and_infinity_load_with_a_warning(suffix, tmp_path, capsys):
    values = with_non_finite()
    path = NAN_WRITERS[suffix](tmp_path / f"vol{suffix}", values)
    dataset = read_dataset(path, "data3d")
    expected = values.copy()
    expected[np.isnan(values)] = -4.0  # the outside value: the lowest finite value
    expected[values == np.inf] = 20.0  # the highest finite value (21 was where +inf is)
    expected[values == -np.inf] = -4.0
    finite = values[np.isfinite(values)]
    assert (finite.min(), finite.max()) == (-4.0, 20.0)
    np.testing.assert_array_equal(dataset.values, expected)
    assert dataset.metadata["warnings"] == [
        f"{path}: warning: 4 of 27 values are not finite (2 NaN, 1 +inf, 1 -inf); NaN reads as "
        f"the outside value, -4 (the lowest finite value; outside= sets another), +inf as the "
        f"highest finite value, 20, -inf as the lowest, -4"]
    status, out, err = run(capsys, "info", str(path))
    assert status == 0 and err == ""
    assert f"  warning      {dataset.metadata['warnings'][0].split(': warning: ')[1]}" \
        in out.splitlines()


def test_nan_reads_as_the_declared_outside_value_after_scaling(tmp_path):
    values = np.ones((2, 2, 2), np.float32)
    values[1, 1, 1] = np.nan
    path = write_npy(tmp_path / "vol.npy", values)
    dataset = read_dataset(path, "data3d", {"scale": 2.0, "outside": -7.0})
    assert dataset.values[1, 1, 1] == -7.0 and dataset.values[0, 0, 0] == 2.0
    assert dataset.metadata["warnings"] == [
        f"{path}: warning: 1 of 8 values are not finite (1 NaN); NaN reads as the outside "
        f"value, -7"]


# --- works: odd paths, a one-pixel table, and a render of both ---------------------------------


def test_paths_with_spaces_and_non_ascii_load_and_render(tmp_path, capsys):
    """A shader and its data in a folder named with spaces and non-ASCII letters: the
    DICOM, MHA, NIfTI and NumPy readers read them; a render through a one-pixel table
    of a volume with NaN works and prints the reader's warning as one line."""
    folder = tmp_path / "données patient ü 日本 1"
    folder.mkdir()
    values = np.arange(8, dtype=np.float32).reshape(2, 2, 2)
    series = small_series(folder / "série ct", names=[f"tranche é {k}.dcm" for k in range(4)])
    for path in (write_mha(folder / "vol ü.mha", values), write_nii(folder / "vol ü.nii.gz",
                                                                   values),
                 write_npy(folder / "vol ü.npy", values), series[0].parent):
        assert read_dataset(path, "data3d").grid_shape in ((2, 2, 2), (4, 3, 4))
        status, out, err = run(capsys, "info", str(path))
        assert status == 0 and err == "" and out.startswith(f"{path}\n")
    values[0, 0, 0] = np.nan
    write_npy(folder / "nan ü.npy", values)
    Image.fromarray(np.array([[[255, 128, 0, 255]]], np.uint8), "RGBA").save(
        folder / "one pixel é.png")
    shader = folder / "ombre é.py"
    shader.write_text("vol = data3d('nan ü.npy')\ntf = data1d_rgba('one pixel é.png')\n"
                      "m = 0.0\nfor t in linspace(0, 1, 8):\n"
                      "    m = max(m, nearest_query_3d(vol, (1 - t) * S + t * E))\n"
                      "return linear_query_1d_rgba(tf, m / 7).rgb\n", encoding="utf-8")
    out_png = folder / "image é.png"
    status, _, err = run(capsys, "render", str(shader), "-o", str(out_png), "--size", "4x4",
                         "--view", "z", "--background", "0,0,1")
    assert status == 0
    assert err == (f"{folder / 'nan ü.npy'}: warning: 1 of 8 values are not finite (1 NaN); "
                   f"NaN reads as the outside value, 1 (the lowest finite value; outside= sets "
                   f"another)\n")
    pixels = np.asarray(Image.open(out_png))
    # every ray meets the box: the one-pixel table gives its one colour everywhere
    assert pixels.shape == (4, 4, 3) and (pixels == (255, 128, 0)).all()


def test_one_pixel_png_is_a_constant_table(tmp_path):
    path = tmp_path / "one.png"
    Image.fromarray(np.array([[[10, 20, 30, 40]]], np.uint8), "RGBA").save(path)
    table = read_dataset(path, "data1d_rgba")
    assert table.values.shape == (1, 4)
    np.testing.assert_allclose(table.values[0], np.array([10, 20, 30, 40]) / 255, rtol=1e-6)
    assert read_dataset(path, "data1d").values.shape == (1,)


# --- incomplete geometry: as SimpleITK reads the same file -------------------------------------


def assert_like_simpleitk(dataset: Dataset, image: sitk.Image) -> None:
    """Same shape, values, spacing, origin and direction as SimpleITK's image."""
    array = sitk.GetArrayFromImage(image).astype(np.float32)
    assert dataset.values.shape == array.shape[::-1]
    np.testing.assert_array_equal(dataset.values, array.transpose(2, 1, 0))
    np.testing.assert_allclose(dataset.spacing, image.GetSpacing(), rtol=1e-6)
    np.testing.assert_allclose(dataset.affine[:3, 3], image.GetOrigin(), atol=1e-6)
    direction = np.array(image.GetDirection()).reshape(3, 3)
    np.testing.assert_allclose(dataset.affine[:3, :3] / dataset.spacing, direction, atol=1e-6)


def read_with_warnings(capsys, path: Path, kind: str = "data3d") -> tuple[Dataset, list[str]]:
    dataset = read_dataset(path, kind)
    status, out, err = run(capsys, "info", str(path))
    assert status == 0 and err == ""
    shown = [line.split(None, 1)[1] for line in out.splitlines() if line.startswith("  warning")]
    warnings = dataset.metadata.get("warnings", [])
    assert shown == [w.split(": warning: ", 1)[1] for w in warnings]
    return dataset, warnings


GEOMETRY = {"ImagePositionPatient": [-5.0, -4.0, 30.0], "PixelSpacing": [0.8, 0.7],
            "ImageOrientationPatient": [0, 1, 0, 0, 0, -1]}


@pytest.mark.parametrize("present", [("ImagePositionPatient", "PixelSpacing",
                                      "ImageOrientationPatient"), ()], ids=["plane", "bare"])
@pytest.mark.parametrize("between", [None, 3.0])
def test_multiframe_without_per_frame_positions(present, between, tmp_path, capsys):
    extra = {k: GEOMETRY[k] for k in present}
    if between is not None:
        extra["SpacingBetweenSlices"] = between
    path = write_multiframe(tmp_path / "mr.dcm", SliceThickness=2.0, **extra)
    dataset, warnings = read_with_warnings(capsys, path)
    assert_like_simpleitk(dataset, sitk.ReadImage(str(path)))
    step, why = (between, "SpacingBetweenSlices") if between else (1, "no SpacingBetweenSlices")
    start = "ImagePositionPatient" if present else "(0, 0, 0)"
    expected = [f"{path}: warning: no per-frame positions: 4 frames stacked {step:g} mm apart "
                f"({why}) along the slice normal from {start}, as SimpleITK does"]
    if not present:
        expected += [f"{path}: warning: no PixelSpacing: 1 x 1 mm pixels assumed, as "
                     f"SimpleITK does",
                     f"{path}: warning: no ImageOrientationPatient: the axial orientation "
                     f"1\\0\\0\\0\\1\\0 assumed, as SimpleITK does"]
    assert warnings == expected


def test_enhanced_mr_without_plane_positions(tmp_path, capsys):
    path = write_multiframe(tmp_path / "emr.dcm", enhanced=True)
    dataset, warnings = read_with_warnings(capsys, path)
    assert_like_simpleitk(dataset, sitk.ReadImage(str(path)))
    # SimpleITK ignores the PixelMeasuresSequence too, when no frame has a position
    assert warnings == [f"{path}: warning: no per-frame positions (no PlanePositionSequence): "
                        f"4 frames stacked 1 mm apart along the slice normal from (0, 0, 0), "
                        f"with 1 x 1 mm pixels (PixelSpacing 0.8\\0.7 not used), as SimpleITK "
                        f"does"]


def sitk_series(folder: Path) -> sitk.Image:
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(reader.GetGDCMSeriesFileNames(str(folder)))
    return reader.Execute()


def test_series_without_positions(tmp_path, capsys):
    folder = tmp_path / "ct"
    # file names out of the InstanceNumber order (slice k is instance k + 1)
    for path in small_series(folder, names=["s_d.dcm", "s_b.dcm", "s_a.dcm", "s_c.dcm"]):
        without(path, "ImagePositionPatient")
    dataset, warnings = read_with_warnings(capsys, folder)
    assert_like_simpleitk(dataset, sitk_series(folder))
    np.testing.assert_array_equal(dataset.values, pattern((4, 3, 4)))  # InstanceNumber order
    assert warnings == [f"{folder}: warning: no ImagePositionPatient: 4 slices stacked 1 mm "
                        f"apart along the slice normal from (0, 0, 0), in InstanceNumber order, "
                        f"as SimpleITK does"]


def test_series_without_pixel_spacing(tmp_path, capsys):
    folder = tmp_path / "ct"
    for path in small_series(folder):
        without(path, "PixelSpacing")
    dataset, warnings = read_with_warnings(capsys, folder)
    assert_like_simpleitk(dataset, sitk_series(folder))
    assert warnings == [f"{folder}: warning: no PixelSpacing in 4 files: 1 x 1 mm pixels "
                        f"assumed, as SimpleITK does"]


def test_series_where_only_some_files_have_positions(tmp_path):
    folder = tmp_path / "ct"
    paths = small_series(folder)
    without(paths[2], "ImagePositionPatient")
    with pytest.raises(DataError) as caught:
        read_dataset(folder, "data3d")
    assert str(caught.value) == (f"{folder}: error: no ImagePositionPatient in slice_002.dcm, "
                                 f"which slice_000.dcm has (a series is placed by all its files "
                                 f"or none)")


def bare_nifti(path: Path) -> Path:
    """An int16 NIfTI of 4x3x2 voxels of 2 x 3 x 4 mm, sform and qform codes 0."""
    header = nib.Nifti1Header()
    header.set_data_dtype(np.int16)
    header.set_data_shape((4, 3, 2))
    header.set_qform(None, code=0)
    header.set_sform(None, code=0)
    header.set_zooms((2.0, 3.0, 4.0))
    nib.save(nib.Nifti1Image(np.arange(24, dtype=np.int16).reshape(4, 3, 2), None,
                             header=header), str(path))
    return path


def test_nifti_without_qform_or_sform(tmp_path, capsys):
    path = bare_nifti(tmp_path / "bare.nii")
    dataset, warnings = read_with_warnings(capsys, path)
    assert_like_simpleitk(dataset, sitk.ReadImage(str(path)))
    assert warnings == [NIFTI_WARNING.format(path=path)]


NIFTI_WARNING = ("{path}: warning: sform and qform codes are 0 (no orientation): 2 x 3 x 4 mm "
                 "voxels along the patient axes from (0, 0, 0), as SimpleITK does")


def test_a_frame_folder_says_a_warning_of_every_frame_once(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for n in range(1, 4):
        bare_nifti(folder / f"f{n}.nii")
    dataset = read_dataset(folder, "data4d")
    assert dataset.frames == 3
    assert dataset.metadata["warnings"] == [
        NIFTI_WARNING.format(path=folder / "f1.nii") + " (and 2 more frames)"]
