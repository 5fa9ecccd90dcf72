"""The volume readers: one contract run over every reader, then cross-checks against
SimpleITK and nibabel, the frame folder, errors and `read_dataset` end to end.

Files are written into tmp_path with SimpleITK and nibabel; arrays are small.
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import nibabel as nib
import numpy as np
import pytest
import SimpleITK as sitk

from shadie_ti.volumes4d import dataset as dataset_module
from shadie_ti.volumes4d.dataset import DataError, Options
from shadie_ti.volumes4d.frame_folders import FrameFolderReader
from shadie_ti.volumes4d.itk import ItkReader
from shadie_ti.volumes4d.nifti import NiftiReader
from shadie_ti.volumes4d.phases import natural_key
from shadie_ti.volumes4d.registry import FRAME_READERS, READERS, read_dataset

LPS_FROM_RAS = np.diag([-1.0, -1.0, 1.0, 1.0])
GRID = (12, 10, 8)  # X, Y, Z
SPACING = (0.7, 0.9, 2.5)
ORIGIN = (-10.0, 20.5, -30.25)
FRAMES = 3
FRAME_INTERVAL = 0.25  # seconds


def rotation(z_degrees: float, x_degrees: float) -> np.ndarray:
    cz, sz = math.cos(math.radians(z_degrees)), math.sin(math.radians(z_degrees))
    cx, sx = math.cos(math.radians(x_degrees)), math.sin(math.radians(x_degrees))
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ rx


DIRECTION = rotation(30, 10)  # columns: the i, j, k axes in LPS


def lps_affine(direction=DIRECTION, spacing=SPACING, origin=ORIGIN) -> np.ndarray:
    affine = np.eye(4)
    affine[:3, :3] = np.asarray(direction) @ np.diag(spacing)
    affine[:3, 3] = origin
    return affine


def volume(offset: int = 0) -> np.ndarray:
    """An int16 (X, Y, Z) volume where every voxel differs and the axes are told apart."""
    i, j, k = np.indices(GRID)
    return (i * 100 + j * 7 + k * 3 - 300 + offset).astype(np.int16)


def volume4d() -> np.ndarray:
    return np.stack([volume(1000 * f) for f in range(FRAMES)])  # (F, X, Y, Z)


# --- writers ------------------------------------------------------------------------------

def write_itk(path: Path, values: np.ndarray, affine: np.ndarray | None = None,
              frame_interval: float = FRAME_INTERVAL) -> Path:
    """(X, Y, Z) or (F, X, Y, Z) values with an LPS affine, written by SimpleITK."""
    affine = lps_affine() if affine is None else affine
    spacing = np.linalg.norm(affine[:3, :3], axis=0)
    direction = affine[:3, :3] / spacing
    if values.ndim == 3:
        image = sitk.GetImageFromArray(values.transpose(2, 1, 0))
        image.SetSpacing(tuple(spacing))
        image.SetOrigin(tuple(affine[:3, 3]))
        image.SetDirection(tuple(direction.ravel()))
    else:
        image = sitk.GetImageFromArray(values.transpose(0, 3, 2, 1), isVector=False)
        direction4 = np.eye(4)
        direction4[:3, :3] = direction
        image.SetSpacing((*spacing, frame_interval))
        image.SetOrigin((*affine[:3, 3], 0.0))
        image.SetDirection(tuple(direction4.ravel()))
    sitk.WriteImage(image, str(path))
    return path


def write_nifti(path: Path, values: np.ndarray, affine: np.ndarray | None = None,
                time_unit: str = "msec", frame_interval: float = 1000 * FRAME_INTERVAL,
                pair: bool = False) -> Path:
    """(X, Y, Z) or (F, X, Y, Z) values with an LPS affine, written by nibabel (sform)."""
    affine = lps_affine() if affine is None else affine
    data = values if values.ndim == 3 else values.transpose(1, 2, 3, 0)
    cls = nib.Nifti1Pair if pair else nib.Nifti1Image
    image = cls(data, LPS_FROM_RAS @ affine)
    image.header.set_xyzt_units("mm", time_unit)
    if values.ndim == 4:
        image.header.set_zooms((*image.header.get_zooms()[:3], frame_interval))
    nib.save(image, str(path))
    return path


def patch_scaling(path: Path, slope: float, inter: float) -> None:
    """Write scl_slope and scl_inter into a saved .nii (nibabel refuses a slope of 0)."""
    raw = bytearray(path.read_bytes())
    endian = nib.load(str(path)).header.endianness
    raw[112:120] = struct.pack(endian + "ff", slope, inter)
    path.write_bytes(bytes(raw))


# --- the contract, run over every reader --------------------------------------------------

@dataclass(frozen=True)
class Written:
    """A file a factory wrote, and what reading it must give."""

    path: Path
    reader: str  # the `name` of the reader that must claim it
    values: np.ndarray  # (X, Y, Z) or (F, X, Y, Z)
    affine: np.ndarray | None  # LPS; None for data without geometry
    stored_dtype: np.dtype
    frame_times: tuple[float, ...] | None = None
    # a bare array does not say that its first axis is time: the declaration does
    # (`read_dataset(..., "data4d")`), so the NumPy reader itself leaves frames at 0
    reader_knows_frames: bool = True
    units: str = ""
    # stored as scaled integers (RT Dose): equal to this relative precision
    tolerance: float = 0.0
    # what the reader returns for a table rather than a volume: its spatial dims and
    # grid, the kind to declare it as, and the values a declaration of that kind sees
    dims: int = 3
    grid: tuple[int, ...] = ()
    kind: str | None = None
    declared_values: np.ndarray | None = None

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return self.grid or GRID

    @property
    def frames(self) -> int:
        return self.values.shape[0] if self.values.ndim == 4 else 0


def npy_3d(tmp: Path) -> Written:
    np.save(tmp / "ct.npy", volume())
    return Written(tmp / "ct.npy", "NumPy", volume(), None, np.dtype(np.int16))


def npy_4d(tmp: Path) -> Written:
    np.save(tmp / "ct4d.npy", volume4d())
    return Written(tmp / "ct4d.npy", "NumPy", volume4d(), None, np.dtype(np.int16),
                   reader_knows_frames=False)


def itk_3d(suffix: str) -> Callable[[Path], Written]:
    def factory(tmp: Path) -> Written:
        path = write_itk(tmp / f"ct{suffix}", volume())
        return Written(path, "MetaImage/NRRD", volume(), lps_affine(), np.dtype(np.int16))
    factory.__name__ = f"itk_3d{suffix}"
    return factory


def mha_4d(tmp: Path) -> Written:
    path = write_itk(tmp / "ct4d.mha", volume4d())
    return Written(path, "MetaImage/NRRD", volume4d(), lps_affine(), np.dtype(np.int16),
                   tuple(f * FRAME_INTERVAL for f in range(FRAMES)))


def nifti_3d(suffix: str) -> Callable[[Path], Written]:
    def factory(tmp: Path) -> Written:
        path = write_nifti(tmp / f"ct{suffix}", volume())
        return Written(path, "NIfTI", volume(), lps_affine(), np.dtype(np.int16))
    factory.__name__ = f"nifti_3d{suffix}"
    return factory


def nifti_4d(tmp: Path) -> Written:
    path = write_nifti(tmp / "ct4d.nii.gz", volume4d())
    return Written(path, "NIfTI", volume4d(), lps_affine(), np.dtype(np.int16),
                   tuple(f * FRAME_INTERVAL for f in range(FRAMES)))


def nifti_pair(tmp: Path) -> Written:
    write_nifti(tmp / "ct.img", volume(), pair=True)
    return Written(tmp / "ct.hdr", "NIfTI", volume(), lps_affine(), np.dtype(np.int16))


def frame_folder_mha(tmp: Path) -> Written:
    folder = tmp / "phases"
    folder.mkdir()
    for f, frame in enumerate(volume4d()):
        write_itk(folder / f"phase{f + 1}.mha", frame)
    return Written(folder, "frame folder", volume4d(), lps_affine(), np.dtype(np.int16))


def frame_folder_npy(tmp: Path) -> Written:
    folder = tmp / "frames"
    folder.mkdir()
    for f, frame in enumerate(volume4d()):
        np.save(folder / f"t{f}.npy", frame)
    return Written(folder, "frame folder", volume4d(), None, np.dtype(np.int16))


def dicom_ct_series(tmp: Path) -> Written:
    from shadie_ti.volumes4d.writers import uid, write_dicom_series

    folder = tmp / "ct"
    write_dicom_series(folder, volume().astype(np.float32), lps_affine(), study=uid(9),
                       series=uid(9, 1), frame_of_reference=uid(9, 2), description="contract")
    return Written(folder, "DICOM series", volume(), lps_affine(), np.dtype(np.int16),
                   units="HU")


def dicom_rt_dose(tmp: Path) -> Written:
    from shadie_ti.volumes4d.writers import uid, write_rt_dose

    gy = np.abs(volume()).astype(np.float32) / 40.0
    path = write_rt_dose(tmp / "dose.dcm", gy, lps_affine(), study=uid(9), series=uid(9, 3),
                         frame_of_reference=uid(9, 2))
    return Written(path, "DICOM file", gy, lps_affine(), np.dtype(np.uint32), units="Gy",
                   tolerance=1e-6)


def png_table(tmp: Path) -> Written:
    from PIL import Image

    rgba = np.random.default_rng(4).integers(0, 256, (1, 24, 4), dtype=np.uint8)
    Image.fromarray(rgba, "RGBA").save(tmp / "tf.png")
    return Written(tmp / "tf.png", "image", rgba.astype(np.float32), None, np.dtype(np.uint8),
                   dims=2, grid=(1, 24, 4), kind="data1d_rgba",
                   declared_values=rgba[0].astype(np.float32) / 255)


# Every reader of the registry joins the contract with a factory: it takes tmp_path and
# returns `Written`.
CONTRACT_FACTORIES: list[Callable[[Path], Written]] = [
    npy_3d, npy_4d,
    itk_3d(".mha"), itk_3d(".mhd"), itk_3d(".nrrd"), itk_3d(".nhdr"), mha_4d,
    nifti_3d(".nii"), nifti_3d(".nii.gz"), nifti_4d, nifti_pair,
    frame_folder_mha, frame_folder_npy,
    dicom_ct_series, dicom_rt_dose, png_table,
]


class ReaderContract:
    """What every reader promises (`written` is a fixture giving a `Written`)."""

    def reader_for(self, path: Path):
        return next(r for r in READERS if r.sniff(path))

    def test_claimed_by_its_reader(self, written: Written):
        assert self.reader_for(written.path).name == written.reader

    def test_values_shape_and_frames(self, written: Written):
        dataset, stored = self.reader_for(written.path).read(written.path, Options())
        assert dataset.values.dtype == np.float32
        # C order, or each frame x fastest (F order: DICOM slices, as read)
        frames = dataset.values if dataset.values.ndim == 4 else dataset.values[None]
        assert dataset.values.flags.c_contiguous or all(f.flags.f_contiguous for f in frames)
        assert dataset.values.shape == written.values.shape
        np.testing.assert_allclose(dataset.values, written.values.astype(np.float32),
                                   rtol=written.tolerance, atol=0)
        assert dataset.dims == written.dims
        if written.reader_knows_frames:
            assert dataset.frames == written.frames
            assert dataset.grid_shape == written.grid_shape
        assert np.dtype(stored) == written.stored_dtype

    def test_geometry(self, written: Written):
        dataset, _ = self.reader_for(written.path).read(written.path, Options())
        if written.affine is None:
            assert dataset.affine is None
            return
        # NIfTI keeps its transforms as float32: a hundredth of a micrometre
        np.testing.assert_allclose(dataset.affine, written.affine, atol=1e-4)
        np.testing.assert_allclose(dataset.spacing,
                                   np.linalg.norm(dataset.affine[:3, :3], axis=0), rtol=1e-12)
        np.testing.assert_allclose(dataset.spacing, SPACING, rtol=1e-5)

    def test_frame_times_and_description(self, written: Written):
        dataset, _ = self.reader_for(written.path).read(written.path, Options())
        if written.frame_times is None:
            assert dataset.frame_times is None
        else:
            np.testing.assert_allclose(dataset.frame_times, written.frame_times, atol=1e-9)
        assert str(written.path) in dataset.source
        assert dataset.units == written.units

    def test_through_the_registry(self, written: Written):
        kind = written.kind or ("data4d" if written.frames else "data3d")
        dataset = read_dataset(written.path, kind)
        assert dataset.frames == written.frames
        expected = written.values if written.declared_values is None else \
            written.declared_values
        if written.declared_values is None:
            assert dataset.grid_shape == GRID
        np.testing.assert_allclose(dataset.values, expected.astype(np.float32),
                                   rtol=written.tolerance,
                                   atol=0 if written.declared_values is None else 1e-7)


class TestReaderContract(ReaderContract):
    @pytest.fixture(params=CONTRACT_FACTORIES, ids=lambda f: f.__name__)
    def written(self, request, tmp_path) -> Written:
        return request.param(tmp_path)


# --- cross-checks against SimpleITK and nibabel --------------------------------------------

@pytest.mark.parametrize("suffix", [".mha", ".mhd", ".nrrd", ".nhdr"])
def test_itk_matches_simpleitk(tmp_path, suffix):
    affine = lps_affine(rotation(-20, 35), (1.25, 0.5, 3.0), (100.0, -50.0, 12.5))
    path = write_itk(tmp_path / f"dose{suffix}",
                     np.random.default_rng(1).random(GRID).astype(np.float32), affine)
    dataset, stored = ItkReader().read(path, Options())
    image = sitk.ReadImage(str(path))
    np.testing.assert_array_equal(dataset.values,
                                  sitk.GetArrayFromImage(image).transpose(2, 1, 0))
    np.testing.assert_allclose(dataset.spacing, image.GetSpacing(), rtol=1e-12)
    np.testing.assert_allclose(dataset.affine[:3, 3], image.GetOrigin(), rtol=1e-12)
    direction = np.array(image.GetDirection()).reshape(3, 3)
    np.testing.assert_allclose(dataset.affine[:3, :3] / dataset.spacing, direction, atol=1e-12)
    # a voxel maps where SimpleITK maps it
    np.testing.assert_allclose(dataset.affine @ (3, 4, 5, 1),
                               (*image.TransformIndexToPhysicalPoint((3, 4, 5)), 1), atol=1e-9)
    assert stored == np.float32


def _nifti_with_transforms(path: Path, qform=None, sform=None) -> Path:
    """An int16 NIfTI with the RAS transforms given (None: that code is 0)."""
    header = nib.Nifti1Header()
    header.set_data_dtype(np.int16)
    header.set_data_shape(GRID)
    header.set_qform(qform, code=1 if qform is not None else 0)
    header.set_sform(sform, code=2 if sform is not None else 0)
    if qform is None and sform is None:
        header.set_zooms((2.0, 3.0, 4.0))
    nib.save(nib.Nifti1Image(volume(), None, header=header), str(path))
    return path


def test_nifti_qform_only(tmp_path):
    qform = LPS_FROM_RAS @ lps_affine()  # a rotation: a qform can hold it
    path = _nifti_with_transforms(tmp_path / "q.nii", qform=qform)
    image = nib.load(str(path))
    assert (int(image.header["qform_code"]), int(image.header["sform_code"])) == (1, 0)
    dataset, _ = NiftiReader().read(path, Options())
    np.testing.assert_allclose(dataset.affine, LPS_FROM_RAS @ image.affine, atol=1e-9)
    np.testing.assert_allclose(dataset.affine, lps_affine(), atol=1e-4)
    assert dataset.metadata["affine_from"] == "qform (code 1)"
    # SimpleITK reads a qform-only file the same way, so LPS is LPS
    itk_image = sitk.ReadImage(str(path))
    np.testing.assert_allclose(dataset.affine @ (3, 4, 5, 1),
                               (*itk_image.TransformIndexToPhysicalPoint((3, 4, 5)), 1),
                               atol=1e-4)


def test_nifti_sform_wins_over_qform(tmp_path):
    sform = LPS_FROM_RAS @ lps_affine()
    qform = np.diag([3.0, 3.0, 3.0, 1.0])
    path = _nifti_with_transforms(tmp_path / "s.nii", qform=qform, sform=sform)
    image = nib.load(str(path))
    dataset, _ = NiftiReader().read(path, Options())
    np.testing.assert_allclose(dataset.affine, LPS_FROM_RAS @ image.affine, atol=1e-9)
    np.testing.assert_allclose(dataset.affine, LPS_FROM_RAS @ image.header.get_sform(),
                               atol=1e-9)
    assert dataset.metadata["affine_from"] == "sform (code 2)"


def test_nifti_oblique_sheared_sform(tmp_path):
    # an sform may hold what a qform cannot: shear and a left-handed frame
    sform = np.array([[0.9, 0.2, 0.1, -80.0],
                      [-0.15, 1.1, 0.3, 40.0],
                      [0.05, -0.25, -2.4, 12.0],
                      [0, 0, 0, 1]])
    path = _nifti_with_transforms(tmp_path / "oblique.nii.gz", sform=sform)
    image = nib.load(str(path))
    dataset, _ = NiftiReader().read(path, Options())
    np.testing.assert_allclose(dataset.affine, LPS_FROM_RAS @ image.affine, atol=1e-9)
    np.testing.assert_allclose(dataset.affine, LPS_FROM_RAS @ sform, atol=1e-5)
    np.testing.assert_allclose(dataset.spacing, np.linalg.norm(sform[:3, :3], axis=0),
                               rtol=1e-6)


def test_nifti_without_transforms_follows_simpleitk(tmp_path):
    """sform and qform codes 0: pixdim spacing, origin 0, identity direction, as
    SimpleITK reads the same file (in LPS, as ours), with a warning saying so."""
    import SimpleITK as sitk

    path = _nifti_with_transforms(tmp_path / "bare.nii")
    dataset, _ = NiftiReader().read(path, Options())
    image = sitk.ReadImage(str(path))
    want = np.eye(4)
    want[:3, :3] = np.array(image.GetDirection()).reshape(3, 3) @ np.diag(image.GetSpacing())
    want[:3, 3] = image.GetOrigin()
    np.testing.assert_allclose(dataset.affine, want, atol=1e-9)
    np.testing.assert_allclose(dataset.affine, np.diag([2.0, 3.0, 4.0, 1.0]), atol=1e-9)
    np.testing.assert_allclose(dataset.spacing, (2.0, 3.0, 4.0))
    assert dataset.metadata["affine_from"].startswith("pixdim")
    assert any("warning" in w for w in dataset.metadata.get("warnings", ()))


def test_analyze_pair(tmp_path):
    nib.save(nib.AnalyzeImage(volume(), np.diag([2.0, 3.0, 4.0, 1.0])), str(tmp_path / "an.img"))
    image = nib.load(str(tmp_path / "an.hdr"))
    dataset = read_dataset(tmp_path / "an.img", "data3d")  # either half names the pair
    np.testing.assert_array_equal(dataset.values, volume())
    np.testing.assert_allclose(dataset.affine, LPS_FROM_RAS @ image.affine, atol=1e-9)
    assert dataset.source.startswith("Analyze 7.5 ")


def test_nifti_space_units_in_metres(tmp_path):
    image = nib.Nifti1Image(volume(), np.diag([0.001, 0.002, 0.003, 1.0]))
    image.header.set_xyzt_units("meter")
    nib.save(image, str(tmp_path / "m.nii"))
    dataset, _ = NiftiReader().read(tmp_path / "m.nii", Options())
    np.testing.assert_allclose(dataset.spacing, (1.0, 2.0, 3.0), rtol=1e-6)


def test_nifti_scaling_applied(tmp_path):
    path = write_nifti(tmp_path / "ct.nii", volume())
    patch_scaling(path, 2.0, -1024.0)
    dataset, stored = NiftiReader().read(path, Options())
    np.testing.assert_array_equal(dataset.values, volume() * 2.0 - 1024.0)
    assert stored == np.int16
    assert (dataset.metadata["scl_slope"], dataset.metadata["scl_inter"]) == (2.0, -1024.0)
    # through the registry, the declaration's scale and offset come on top
    declared = read_dataset(path, "data3d", {"scale": 0.5, "offset": 1.0})
    np.testing.assert_allclose(declared.values, (volume() * 2.0 - 1024.0) * 0.5 + 1.0)


@pytest.mark.parametrize("slope", [0.0, float("nan")])
def test_nifti_slope_zero_or_nan_is_no_scaling(tmp_path, slope):
    path = write_nifti(tmp_path / "ct.nii", volume())
    patch_scaling(path, slope, 500.0)
    dataset, _ = NiftiReader().read(path, Options())
    np.testing.assert_array_equal(dataset.values, volume())


def test_mha_4d_frame_times(tmp_path):
    path = write_itk(tmp_path / "breathing.mha", volume4d(), frame_interval=0.4)
    dataset = read_dataset(path, "data4d")
    assert dataset.frames == FRAMES
    np.testing.assert_allclose(dataset.frame_times, (0.0, 0.4, 0.8))
    assert dataset.source == f"MetaImage {path} (12x10x8, 3 frames)"
    image = sitk.ReadImage(str(path))
    np.testing.assert_array_equal(dataset.values,
                                  sitk.GetArrayFromImage(image).transpose(0, 3, 2, 1))


@pytest.mark.parametrize("unit, interval, expected_step", [
    ("msec", 500.0, 0.5), ("sec", 0.5, 0.5), ("usec", 2e5, 0.2), ("hz", 3.0, None)])
def test_nifti_4d_frame_times(tmp_path, unit, interval, expected_step):
    path = write_nifti(tmp_path / "breathing.nii.gz", volume4d(), time_unit=unit,
                       frame_interval=interval)
    dataset = read_dataset(path, "data4d")
    assert dataset.frames == FRAMES
    if expected_step is None:  # the 4th axis is not time
        assert dataset.frame_times is None
    else:
        np.testing.assert_allclose(dataset.frame_times,
                                   [f * expected_step for f in range(FRAMES)], rtol=1e-6)
    assert dataset.source == f"NIfTI-1 {path} (12x10x8, 3 frames)"


def test_nibabel_example4d():
    from nibabel.testing import data_path

    path = Path(os.path.join(data_path, "example4d.nii.gz"))
    image = nib.load(str(path))
    dataset = read_dataset(path, "data4d")
    assert dataset.values.shape == (2, 128, 96, 24)
    assert dataset.frames == 2 and dataset.grid_shape == (128, 96, 24)
    np.testing.assert_allclose(dataset.affine, LPS_FROM_RAS @ image.affine, atol=1e-9)
    np.testing.assert_allclose(dataset.values,
                               np.moveaxis(image.get_fdata(), 3, 0).astype(np.float32))
    # its header says TR 2000 with seconds as the unit; we take the header at its word
    np.testing.assert_allclose(dataset.frame_times, (0.0, 2000.0))
    assert dataset.source == f"NIfTI-1 {path} (128x96x24, 2 frames)"


@pytest.mark.parametrize("write", [write_itk, write_nifti], ids=["mha", "nii"])
def test_single_frame_4d_file_is_a_volume(tmp_path, write):
    suffix = ".mha" if write is write_itk else ".nii"
    path = write(tmp_path / f"one{suffix}", volume4d()[:1])
    dataset = read_dataset(path, "data3d")
    np.testing.assert_array_equal(dataset.values, volume())
    np.testing.assert_allclose(dataset.affine, lps_affine(), atol=1e-4)


# --- frame folders -------------------------------------------------------------------------

def test_natural_key():
    names = ["f10.npy", "f2.npy", "F3.npy", "f1.npy", "f01.npy", "a.npy"]
    assert sorted(names, key=natural_key) == ["a.npy", "f01.npy", "f1.npy", "f2.npy",
                                              "F3.npy", "f10.npy"]


def test_frame_folder_natural_order_and_ignored_files(tmp_path):
    folder = tmp_path / "phases"
    folder.mkdir()
    for number in (10, 1, 2):
        np.save(folder / f"f{number}.npy", np.full(GRID, number, np.float32))
    np.save(folder / ".f0.npy", np.zeros((2, 2, 2), np.float32))  # hidden: other shape
    (folder / "README").write_text("phases of a breathing cycle\n")
    (folder / "notes.txt").write_text("x")
    (folder / "meta.json").write_text("{}")
    (folder / "subfolder").mkdir()
    dataset = read_dataset(folder, "data4d")
    assert dataset.frames == 3
    np.testing.assert_array_equal(dataset.values[:, 0, 0, 0], [1, 2, 10])
    assert dataset.metadata["frame_files"] == ["f1.npy", "f2.npy", "f10.npy"]
    assert dataset.source == f"Frame folder {folder} (12x10x8, 3 frames of NumPy)"


def test_frame_folder_of_mixed_formats(tmp_path):
    folder = tmp_path / "phases"
    folder.mkdir()
    frames = volume4d()
    write_itk(folder / "p1.mha", frames[0])
    write_nifti(folder / "p2.nii.gz", frames[1])
    write_itk(folder / "p3.nrrd", frames[2])
    dataset = read_dataset(folder, "data4d")
    np.testing.assert_array_equal(dataset.values, frames)
    np.testing.assert_allclose(dataset.affine, lps_affine(), atol=1e-4)


def test_frame_folder_of_nifti_pairs(tmp_path):
    folder = tmp_path / "phases"
    folder.mkdir()
    for f, frame in enumerate(volume4d()):
        write_nifti(folder / f"p{f}.img", frame, pair=True)
    dataset = read_dataset(folder, "data4d")  # each .hdr/.img pair is one frame
    assert dataset.metadata["frame_files"] == ["p0.hdr", "p1.hdr", "p2.hdr"]
    np.testing.assert_array_equal(dataset.values, volume4d())


def test_frame_folder_shapes_differ(tmp_path):
    folder = tmp_path / "phases"
    folder.mkdir()
    np.save(folder / "f1.npy", np.zeros(GRID, np.float32))
    np.save(folder / "f2.npy", np.zeros(GRID, np.float32))
    np.save(folder / "f10.npy", np.zeros((12, 10, 9), np.float32))
    with pytest.raises(DataError) as caught:
        read_dataset(folder, "data4d")
    message = str(caught.value)
    assert message == (f"{folder / 'f10.npy'}: error: frame f10.npy is 12x10x9 but the first "
                       f"frame f1.npy is 12x10x8; every frame of a 4D folder must have the "
                       f"same grid")


def test_frame_folder_grids_differ(tmp_path):
    folder = tmp_path / "phases"
    folder.mkdir()
    write_itk(folder / "f1.mha", volume())
    # shifted by a tenth of a voxel: a different grid
    write_itk(folder / "f2.mha", volume(), lps_affine(origin=(-10.0, 20.5, -30.25 + 0.25)))
    with pytest.raises(DataError, match=r"f2\.mha: error: frame f2\.mha lies on another grid"):
        read_dataset(folder, "data4d")
    # rounding far below a voxel is the same grid
    write_itk(folder / "f2.mha", volume(), lps_affine(origin=(-10.0, 20.5, -30.25 + 1e-4)))
    assert read_dataset(folder, "data4d").frames == 2


def test_frame_folder_needs_3d_frames(tmp_path):
    folder = tmp_path / "phases"
    folder.mkdir()
    np.save(folder / "f1.npy", np.zeros((4, 4), np.float32))
    with pytest.raises(DataError, match=r"f1\.npy: error: a frame of a 4D folder must be one 3D"):
        read_dataset(folder, "data4d")


@pytest.mark.parametrize("content", [[], ["README", "notes.txt", ".hidden.npy"]],
                         ids=["empty", "no-volumes"])
def test_frame_folder_without_volumes(tmp_path, content):
    folder = tmp_path / "phases"
    folder.mkdir()
    for name in content:
        (folder / name).write_text("x")
    with pytest.raises(DataError) as caught:
        read_dataset(folder, "data4d")
    message = str(caught.value)
    assert message.startswith(f"{folder}: error: no volume files in this folder")
    assert "\n" not in message
    assert ("(it is empty)" in message) == (not content)


def test_frame_folder_leaves_dicom_folders_alone(tmp_path):
    folder = tmp_path / "ct_series"
    folder.mkdir()
    for number in (1, 2):
        (folder / f"IM{number}").write_bytes(b"\0" * 128 + b"DICM" + b"\0" * 64)
    assert not FrameFolderReader(FRAME_READERS).sniff(folder)
    (tmp_path / "dcm").mkdir()
    (tmp_path / "dcm" / "slice1.dcm").write_bytes(b"\0" * 16)  # suffix alone is enough
    assert not FrameFolderReader(FRAME_READERS).sniff(tmp_path / "dcm")


# --- errors: one line naming the file -------------------------------------------------------

def _truncated(path: Path, cut: int = 100) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[:-cut])
    return path


BAD_FILES = {
    "truncated-mha": (lambda t: _truncated(write_itk(t / "x.mha", volume())),
                      "cannot read the image data, is the file truncated?"),
    "mhd-without-raw": (lambda t: write_itk(t / "x.mhd", volume()) and (t / "x.raw").unlink()
                        or t / "x.mhd", "is its data file missing or truncated?"),
    "junk-mha": (lambda t: (t / "x.mha").write_text("hello") and t / "x.mha",
                 "not a readable image"),
    "mha-2d": (lambda t: sitk.WriteImage(sitk.Image(4, 5, sitk.sitkInt16), str(t / "x.mha"))
               or t / "x.mha", "a 2D image (4x5)"),
    "mha-5d": (lambda t: sitk.WriteImage(sitk.Image([3, 3, 3, 2, 2], sitk.sitkInt16),
                                         str(t / "x.mha")) or t / "x.mha", "a 5D image"),
    "mha-vector": (lambda t: sitk.WriteImage(sitk.Image([3, 3, 3], sitk.sitkVectorFloat32, 3),
                                             str(t / "x.mha")) or t / "x.mha",
                   "an image of 3 components per voxel"),
    "nrrd-complex": (lambda t: sitk.WriteImage(sitk.Image([3, 3, 3], sitk.sitkComplexFloat32),
                                               str(t / "x.nrrd")) or t / "x.nrrd",
                     "complex"),
    "truncated-nii": (lambda t: _truncated(write_nifti(t / "x.nii", volume())),
                      "cannot read the voxel data, is the file truncated?"),
    "truncated-nii-gz": (lambda t: (t / "x.nii.gz").write_bytes(
        (write_nifti(t / "y.nii.gz", volume())).read_bytes()[:400]) and t / "x.nii.gz",
                         "error: "),
    "truncated-nii-gz-data": (lambda t: _truncated(write_nifti(
        t / "x.nii.gz", np.random.default_rng(0).integers(-999, 999, (40, 40, 40)).astype(
            np.int16)), cut=20000), "cannot read the voxel data, is the file truncated?"),
    "junk-nii": (lambda t: (t / "x.nii").write_text("hello") and t / "x.nii",
                 "not a readable NIfTI file"),
    "nii-2d": (lambda t: nib.save(nib.Nifti1Image(np.zeros((4, 5), np.int16), np.eye(4)),
                                  str(t / "x.nii")) or t / "x.nii", "a 2D image (4x5)"),
    "nii-5d": (lambda t: nib.save(nib.Nifti1Image(np.zeros((3, 3, 3, 2, 3), np.int16),
                                                  np.eye(4)), str(t / "x.nii")) or t / "x.nii",
               "a 5D image (3x3x3x2x3)"),
    "nii-complex": (lambda t: nib.save(nib.Nifti1Image(np.zeros((3, 3, 3), np.complex64),
                                                       np.eye(4)), str(t / "x.nii"))
                    or t / "x.nii", "voxels of type complex64"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_file_is_one_line_naming_it(tmp_path, case):
    write, problem = BAD_FILES[case]
    path = write(tmp_path)
    with pytest.raises(DataError) as caught:
        read_dataset(path, "data3d")
    message = str(caught.value)
    assert message.startswith(f"{path}: error: ")
    assert problem in message
    assert "\n" not in message and ".cxx" not in message


@pytest.mark.parametrize("write, suffix", [(write_itk, ".mha"), (write_nifti, ".nii.gz")])
def test_memory_is_checked_before_reading(tmp_path, monkeypatch, write, suffix):
    # a truncated file: reading its pixels would fail, so the memory error must come first
    path = _truncated(write(tmp_path / f"ct4d{suffix}", volume4d()), cut=200)
    monkeypatch.setattr(dataset_module, "available_memory", lambda: 1000)
    with pytest.raises(DataError) as caught:
        read_dataset(path, "data4d")
    assert str(caught.value).startswith(f"{path}: error: 3x12x10x8 as float32 needs about")


def test_frame_folder_checks_memory_for_all_frames(tmp_path, monkeypatch):
    folder = frame_folder_npy(tmp_path).path
    one_frame = int(np.prod(GRID)) * 4 * 2
    monkeypatch.setattr(dataset_module, "available_memory", lambda: one_frame + 10)
    with pytest.raises(DataError, match=r"frames: error: 3x12x10x8 as float32"):
        read_dataset(folder, "data4d")


# --- end to end through read_dataset --------------------------------------------------------

@pytest.mark.parametrize("file_name", ["ct.mha", "ct.nrrd", "ct.nii", "ct.nii.gz", "ct.hdr"])
def test_path_without_suffix(tmp_path, file_name):
    if file_name.endswith((".mha", ".nrrd")):
        write_itk(tmp_path / file_name, volume())
    elif file_name.endswith(".hdr"):
        write_nifti(tmp_path / "ct.img", volume(), pair=True)
    else:
        write_nifti(tmp_path / file_name, volume())
    dataset = read_dataset(tmp_path / "ct", "data3d")
    np.testing.assert_array_equal(dataset.values, volume())
    assert str(tmp_path / file_name) in dataset.source


def test_4d_path_without_suffix(tmp_path):
    write_nifti(tmp_path / "thorax_4dct.nii.gz", volume4d())
    dataset = read_dataset(str(tmp_path / "thorax_4dct"), "data4d")
    assert dataset.frames == FRAMES and dataset.grid_shape == GRID


@pytest.mark.parametrize("write, suffix", [(write_itk, ".mha"), (write_nifti, ".nii")])
def test_normalized_int16(tmp_path, write, suffix):
    path = write(tmp_path / f"ct{suffix}", volume())
    dataset = read_dataset(path, "data3d", {"units": "normalized"})
    np.testing.assert_allclose(dataset.values, volume() / 32767.0, rtol=1e-6)


def test_declared_kind_is_checked(tmp_path):
    path = write_itk(tmp_path / "ct4d.mha", volume4d())
    expected = r"ct4d\.mha: error: this holds 3 frames of 12x10x8: declare it data4d"
    with pytest.raises(DataError, match=expected):
        read_dataset(path, "data3d")


def test_nii_is_not_claimed_by_the_itk_reader(tmp_path):
    for name in ("a.nii", "a.NII.GZ", "a.nii.gz"):
        (tmp_path / name).write_bytes(b"x")
        assert not ItkReader().sniff(tmp_path / name)
    (tmp_path / "A.MHA").write_bytes(b"x")
    assert ItkReader().sniff(tmp_path / "A.MHA")
    (tmp_path / "disk.img").write_bytes(b"not an analyze header")
    assert not NiftiReader().sniff(tmp_path / "disk.img")
