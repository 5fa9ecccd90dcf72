"""The sample data (SPEC 7): valid files that other libraries read back with the same
geometry, deterministic, and anatomically plausible in HU and Gy."""

from __future__ import annotations

import hashlib
from pathlib import Path

import nibabel as nib
import numpy as np
import pydicom
import pytest
import SimpleITK as sitk

from shadie_ti.volumes4d import phantoms
from shadie_ti.volumes4d.sample_data import (
    HEAD_EXTENT_MM,
    SMALL,
    THORAX_EXTENT_MM,
    dose_grid,
    write_sample_data,
)


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sample")
    write_sample_data(folder, small=True, progress=lambda line: None)
    return folder


def sitk_series(folder: Path) -> sitk.Image:
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(reader.GetGDCMSeriesFileNames(str(folder)))
    return reader.Execute()


def test_head_ct_series_reads_back_with_its_geometry(sample):
    grid = phantoms.centred_grid(SMALL.head, HEAD_EXTENT_MM)
    image = sitk_series(sample / "head_ct")
    assert image.GetSize() == grid.shape
    np.testing.assert_allclose(image.GetSpacing(), grid.spacing, rtol=1e-6)
    np.testing.assert_allclose(image.GetOrigin(), grid.origin, atol=1e-4)
    np.testing.assert_allclose(image.GetDirection(), np.eye(3).ravel())
    hu = sitk.GetArrayFromImage(image).transpose(2, 1, 0)
    np.testing.assert_array_equal(hu, np.round(phantoms.head_ct(grid) + 1024) - 1024)
    first = pydicom.dcmread(sorted((sample / "head_ct").iterdir())[0])
    assert first.Modality == "CT" and first.RescaleIntercept == -1024


def test_rt_dose_reads_back_in_gy_on_its_own_grid(sample):
    grid = dose_grid(SMALL.dose_spacing_mm)
    ds = pydicom.dcmread(sample / "thorax_dose.dcm")
    gy = ds.pixel_array * float(ds.DoseGridScaling)  # (frames = k, rows = j, columns = i)
    np.testing.assert_allclose(gy.transpose(2, 1, 0), phantoms.dose(grid), atol=1e-5)
    image = sitk.ReadImage(str(sample / "thorax_dose.dcm"))
    assert image.GetSize() == grid.shape
    np.testing.assert_allclose(image.GetOrigin(), grid.origin, atol=1e-4)
    np.testing.assert_allclose(image.GetSpacing(), grid.spacing, rtol=1e-5)
    ct = sitk_series(sample / "thorax_ct")
    # its own coarser grid and origin, in the CT's frame of reference
    assert grid.spacing[0] > ct.GetSpacing()[0] and not np.allclose(grid.origin, ct.GetOrigin())
    assert ds.FrameOfReferenceUID == pydicom.dcmread(
        sorted((sample / "thorax_ct").iterdir())[0]).FrameOfReferenceUID


def test_4d_ct_mha_and_itv_nifti(sample):
    grid = phantoms.centred_grid(SMALL.thorax, THORAX_EXTENT_MM)
    image = sitk.ReadImage(str(sample / "thorax_4dct.mha"))
    assert image.GetDimension() == 4 and image.GetSize() == grid.shape + (10,)
    np.testing.assert_allclose(image.GetOrigin()[:3], grid.origin, atol=1e-4)
    frames = sitk.GetArrayFromImage(image).transpose(0, 3, 2, 1)
    np.testing.assert_array_equal(frames[3], np.round(phantoms.thorax_ct(grid, 3)))
    itv = nib.load(sample / "thorax_itv.nii.gz")
    lps = np.diag([-1, -1, 1, 1]) @ itv.affine
    np.testing.assert_allclose(lps, grid.affine(), atol=1e-4)
    np.testing.assert_array_equal(itv.get_fdata(), phantoms.itv_mask(grid))


def test_sample_data_is_deterministic(tmp_path):
    digests = []
    for name in ("a", "b"):
        write_sample_data(tmp_path / name, small=True, progress=lambda line: None)
        digests.append({p.relative_to(tmp_path / name): hashlib.sha256(p.read_bytes()).hexdigest()
                        for p in sorted((tmp_path / name).rglob("*")) if p.is_file()})
    assert digests[0] == digests[1]


def test_phantoms_have_realistic_hounsfield_units():
    head = phantoms.head_ct(phantoms.centred_grid((96, 96, 96), HEAD_EXTENT_MM), noise=0)
    values = set(np.unique(head).tolist())
    for tissue in (phantoms.AIR, phantoms.FAT, phantoms.MUSCLE, phantoms.BRAIN_GREY,
                   phantoms.BRAIN_WHITE, phantoms.CSF, phantoms.CORTICAL, phantoms.TOOTH):
        assert tissue in values, tissue
    grid = phantoms.centred_grid((80, 60, 52), THORAX_EXTENT_MM)
    exhale, inhale = (phantoms.thorax_ct(grid, p, noise=0) for p in (0, 5))
    lung = exhale[(exhale > -900) & (exhale < -700)]
    assert lung.size > 0.05 * exhale.size  # lungs are a large part of the thorax
    assert (exhale >= phantoms.CORTICAL).sum() > 0  # ribs and spine
    # the diaphragm moves down at inhale: more lung
    assert ((inhale < -700) & (inhale > -950)).sum() > ((exhale < -700) & (exhale > -950)).sum()


def test_tumour_moves_with_breathing_and_itv_is_the_union():
    grid = phantoms.centred_grid((100, 75, 65), THORAX_EXTENT_MM)
    _, _, z = grid.mesh()
    centres = []
    for phase in (0, 5):
        ct = phantoms.thorax_ct(grid, phase, noise=0)
        tumour = ct == phantoms.TUMOUR_HU
        centres.append((z * tumour).sum() / tumour.sum())
    assert centres[0] - centres[1] == pytest.approx(12.0, abs=3.0)  # mm inferior at inhale
    itv = phantoms.itv_mask(grid)
    for phase in range(phantoms.PHASES):
        tumour = phantoms.thorax_ct(grid, phase, noise=0) == phantoms.TUMOUR_HU
        assert (tumour <= (itv == 1)).all()


def test_dose_peaks_near_60_gy_at_the_tumour_with_penumbra():
    grid = dose_grid(2.0)
    gy = phantoms.dose(grid)
    assert gy.max() == pytest.approx(60.0, rel=0.1)
    x, y, z = grid.mesh()
    iso = np.mean([phantoms.tumour_centre(p) for p in range(phantoms.PHASES)], axis=0)
    r = np.sqrt((x - iso[0]) ** 2 + (y - iso[1]) ** 2 + (z - iso[2]) ** 2)
    assert gy[r < 5].mean() == pytest.approx(60.0, rel=0.05)
    assert gy[r > 80].mean() < 20.0
