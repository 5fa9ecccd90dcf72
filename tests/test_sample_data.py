"""The sample data (docs/data.md): valid files that other libraries read back with the same
geometry, deterministic, and anatomically plausible in HU and Gy; CTs that look like a
scanner's (partial-volume edges, a point-spread function, correlated noise), not label
maps with one-voxel steps."""

from __future__ import annotations

import hashlib
from pathlib import Path

import nibabel as nib
import numpy as np
import pydicom
import pytest
import SimpleITK as sitk
from scipy import ndimage

from shadie_ti.volumes4d import phantoms
from shadie_ti.volumes4d.sample_data import (
    DEFAULT,
    HEAD_EXTENT_MM,
    NOISE_HU,
    SMALL,
    THORAX_EXTENT_MM,
    dose_grid,
    head_anatomy,
    head_ct,
    thorax_anatomy,
    thorax_ct,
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
    np.testing.assert_array_equal(hu, np.round(head_ct(grid) + 1024) - 1024)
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
    np.testing.assert_array_equal(frames[3], np.round(thorax_ct(grid, 3)))
    exhale = sitk.GetArrayFromImage(sitk_series(sample / "thorax_ct")).transpose(2, 1, 0)
    np.testing.assert_array_equal(exhale, frames[0])  # the DICOM series is phase 0
    itv = nib.load(sample / "thorax_itv.nii.gz")
    lps = np.diag([-1, -1, 1, 1]) @ itv.affine
    np.testing.assert_allclose(lps, grid.affine(), atol=1e-4)
    np.testing.assert_array_equal(itv.get_fdata(), phantoms.itv_mask(grid))


def test_sample_data_is_deterministic_and_the_seed_picks_the_noise(tmp_path):
    digests = []
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        write_sample_data(tmp_path / name, small=True, progress=lambda line: None, seed=seed)
        digests.append({p.relative_to(tmp_path / name): hashlib.sha256(p.read_bytes()).hexdigest()
                        for p in sorted((tmp_path / name).rglob("*")) if p.is_file()})
    assert digests[0] == digests[1]
    assert digests[0].keys() == digests[2].keys()
    changed = {p for p in digests[0] if digests[0][p] != digests[2][p]}
    noisy = {p for p in digests[0] if p.parts[0] in ("head_ct", "thorax_ct")
             or p.parts[0] == "thorax_export" and p.name.startswith("CT")}
    assert changed == noisy | {Path("thorax_4dct.mha")}  # dose, structures, tables stay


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


# ---------------------------------------------------------------------- like a scanner


def sub_grid(grid: phantoms.Grid, start: tuple[int, int, int],
             shape: tuple[int, int, int]) -> phantoms.Grid:
    """The voxels start .. start + shape of `grid`: its centres, without the rest."""
    origin = tuple(o + i * s for o, i, s in zip(grid.origin, start, grid.spacing))
    return phantoms.Grid(shape, grid.spacing, origin)  # type: ignore[arg-type]


def nearest_index(grid: phantoms.Grid, point_mm) -> tuple[int, ...]:
    return tuple(int(round((p - o) / s)) for p, o, s in zip(point_mm, grid.origin, grid.spacing))


@pytest.mark.parametrize("axis", [0, 2], ids=["lateral", "vertex"])
def test_skull_surface_is_a_partial_volume_edge_not_a_step(axis):
    """Out from the cranium's centre at the default 0.94 mm: from soft tissue to cortical
    bone through intermediate values over a few voxels, no neighbour-to-neighbour jump of
    half the fat-bone contrast (a label map jumps all 1390 HU in one voxel)."""
    head = phantoms.centred_grid(DEFAULT.head, HEAD_EXTENT_MM)
    centre = nearest_index(head, (0.0, 4.0, 45.0))
    start, shape = [c - 4 for c in centre], [9, 9, 9]
    start[axis], shape[axis] = centre[axis] + 48, head.shape[axis] - centre[axis] - 48
    ct = head_ct(sub_grid(head, tuple(start), tuple(shape)))  # type: ignore[arg-type]
    line = np.moveaxis(ct, axis, 0)[:, 4, 4].astype(np.float64)
    contrast = phantoms.CORTICAL - phantoms.FAT
    assert np.abs(np.diff(line)).max() < 0.5 * contrast
    bone = np.flatnonzero(line > 900.0)[-1]  # the outer table, the last bone going out
    soft = bone + np.flatnonzero(line[bone:] < 100.0)[0]
    assert 2 <= soft - bone <= 4, line.round()  # a label map: 1


def test_noise_is_correlated_and_about_15_hu_in_soft_tissue():
    """A 24^3 block of white matter at the default spacing: the standard deviation is
    NOISE_HU, neighbours are correlated as a reconstruction kernel makes them, and the
    mean is the tissue's."""
    head = phantoms.centred_grid(DEFAULT.head, HEAD_EXTENT_MM)
    start = tuple(i - 12 for i in nearest_index(head, (32.0, 4.0, 45.0)))
    ct = head_ct(sub_grid(head, start, (24, 24, 24))).astype(np.float64)  # type: ignore[arg-type]
    assert ct.mean() == pytest.approx(phantoms.BRAIN_WHITE, abs=2.0)
    noise = ct - ct.mean()
    assert noise.std() == pytest.approx(NOISE_HU, rel=0.2)
    for axis in range(3):
        a, b = np.moveaxis(noise, axis, 0)[:-1], np.moveaxis(noise, axis, 0)[1:]
        assert (a * b).mean() / noise.var() > 0.5  # white noise: about 0


def test_4d_thorax_noise_differs_per_phase_and_each_phase_is_reproducible():
    thorax = phantoms.centred_grid(DEFAULT.thorax, THORAX_EXTENT_MM)
    start = nearest_index(thorax, (-20.0, -20.0, -120.0))  # deep in the liver, all phases
    grid = sub_grid(thorax, start, (24, 24, 12))  # type: ignore[arg-type]
    phases = [thorax_ct(grid, phase).astype(np.float64) for phase in (0, 1)]
    np.testing.assert_array_equal(thorax_ct(grid, 1), phases[1])
    for ct in phases:
        assert ct.mean() == pytest.approx(phantoms.LIVER, abs=3.0)
        assert ct.std() == pytest.approx(NOISE_HU, rel=0.25)
    noise = [ct - ct.mean() for ct in phases]
    assert abs(np.corrcoef(noise[0].ravel(), noise[1].ravel())[0, 1]) < 0.2


def test_anatomy_is_the_phantoms_geometry_with_partial_volume_at_its_edges():
    """Away from every surface the anatomy is the phantoms' label map, value for value;
    at the surfaces it holds the intermediate values a finite voxel integrates."""
    cases = [(head_anatomy(g), phantoms.head_ct(g, noise=0))
             for g in [phantoms.centred_grid((64, 64, 64), HEAD_EXTENT_MM)]]
    grid = phantoms.centred_grid((80, 60, 52), THORAX_EXTENT_MM)
    cases += [(thorax_anatomy(grid, p), phantoms.thorax_ct(grid, p, noise=0)) for p in (0, 5)]
    for soft, hard in cases:
        edge = ndimage.maximum_filter(hard, 3) != ndimage.minimum_filter(hard, 3)
        off = np.abs(soft - hard) > 0.01
        # vessels thinner than a 5 mm voxel that the label map's centres miss: a few
        assert (off & ~edge).mean() < 1e-3
        assert (off & edge).sum() > 0.25 * edge.sum()  # those within half a voxel
        assert not np.isin(soft[edge], np.unique(hard)).all()


def test_no_neighbour_jumps_by_a_large_part_of_the_contrast_anywhere():
    """Every edge of both CTs is blurred: the largest step between neighbouring voxels is
    well under the contrast (the label maps step by 75-95 % of it), and air stays air."""
    head = phantoms.centred_grid((128, 128, 128), HEAD_EXTENT_MM)
    thorax = phantoms.centred_grid((128, 96, 64), THORAX_EXTENT_MM)
    for ct, hard in [(head_ct(head), phantoms.head_ct(head, noise=0)),
                     (thorax_ct(thorax, 0), phantoms.thorax_ct(thorax, 0, noise=0)),
                     (thorax_ct(thorax, 5), phantoms.thorax_ct(thorax, 5, noise=0))]:
        jump = max(np.abs(np.diff(ct, axis=axis)).max() for axis in range(3))
        assert jump < 0.5 * (hard.max() - hard.min())
        assert ct.min() == phantoms.AIR
        np.testing.assert_array_equal(ct[hard == phantoms.AIR].min(), phantoms.AIR)


def test_each_tissue_keeps_its_hounsfield_units():
    """Mean HU inside each tissue (3 voxels from any other) is the phantoms' level."""
    head = phantoms.centred_grid((160, 160, 160), HEAD_EXTENT_MM)
    thorax = phantoms.centred_grid((128, 96, 64), THORAX_EXTENT_MM)
    cases = [(head_ct(head), phantoms.head_ct(head, noise=0),
              {phantoms.AIR, phantoms.BRAIN_WHITE, phantoms.MUSCLE})]
    for phase in (0, 5):
        lung = phantoms.LUNG - 40.0 * phantoms.breathing(phase)
        cases.append((thorax_ct(thorax, phase), phantoms.thorax_ct(thorax, phase, noise=0),
                      {phantoms.AIR, lung, phantoms.MUSCLE, phantoms.LIVER}))
    for ct, hard, expected in cases:
        core = ndimage.minimum_filter(hard, 7) == ndimage.maximum_filter(hard, 7)
        checked = set()
        for level in np.unique(hard[core]):
            region = core & (hard == level)
            if region.sum() >= 5000:  # noise averages out: about 1 HU or better
                assert ct[region].mean() == pytest.approx(level, abs=2.0), level
                checked.add(float(level))
        assert expected <= checked
