"""Clinical data as a clinic exports it (docs/data.md): a 4D CT as one series per phase
in one folder or one folder per phase, an RT Dose per phase, RT Structure Sets as signed
distances and masks, and whole planning exports (CT, RTSTRUCT, RTDOSE, RTPLAN).

The exports are written here with known values: each phase is filled with its own
level, so the order a reader finds is read back from the values; the ROIs are polygons
whose areas are known (the shoelace formula), with a hole and two islands on a slice,
checked against an independent even-odd rasterisation (matplotlib's `Path`) and SciPy's
distance transform.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from shadie_ti.cli import main
from shadie_ti.volumes4d import DataError, read_dataset
from shadie_ti.volumes4d.writers import (
    RoiSpec,
    uid,
    write_dicom_series,
    write_rt_dose,
    write_rt_plan,
    write_rt_struct,
)

SHAPE = (40, 36, 8)
SPACING = (1.5, 1.5, 2.5)
ORIGIN = (-30.0, -27.0, -10.0)
PHASES = (0, 30, 60, 90)  # percent of the breathing cycle


def affine(spacing=SPACING, origin=ORIGIN) -> np.ndarray:
    a = np.diag([*spacing, 1.0])
    a[:3, 3] = origin
    return a


def level(phase: int) -> np.ndarray:
    """A phase's CT: its own level, plus a ramp so a transposed read would show."""
    ramp = np.arange(SHAPE[0])[:, None, None] * 2.0 + np.zeros(SHAPE)
    return (100.0 * (1 + PHASES.index(phase)) + ramp).astype(np.float32)


def write_phases(folder: Path, *, attribute: bool, percent: bool, numbers: list[int],
                 subfolders: list[str] | None = None, shift_phase: int | None = None) -> None:
    """The CT phases as series of their own: in `folder` (one frame of reference), or one
    subfolder each; `attribute` NominalPercentageOfRespiratoryPhase, `percent` the
    percentage in SeriesDescription, SeriesNumbers `numbers`; `shift_phase` on a grid
    moved half a slice."""
    for n, phase in enumerate(PHASES):
        where = folder / subfolders[n] if subfolders else folder
        a = affine()
        if phase == shift_phase:
            a[2, 3] += SPACING[2] / 2
        write_dicom_series(where, level(phase), a, study=uid(7), series=uid(7, 10 + n),
                           frame_of_reference=uid(7, 99),
                           description=f"CT 4D {phase}%" if percent else "CT 4D",
                           series_number=numbers[n], prefix=f"S{n}_",
                           attributes={"NominalPercentageOfRespiratoryPhase": float(phase)}
                           if attribute else None)


def frame_levels(dataset) -> list[float]:
    values = np.asarray(dataset.values)
    return [float(values[f, 0, 0, 0]) for f in range(dataset.frames)]


@pytest.mark.parametrize("attribute, percent, numbers, key", [
    (True, True, [4, 2, 3, 1], "NominalPercentageOfRespiratoryPhase"),
    (False, True, [4, 2, 3, 1], "SeriesDescription %"),
])
def test_a_4d_ct_as_a_series_per_phase(tmp_path, capsys, attribute, percent, numbers, key):
    folder = tmp_path / "4dct"
    write_phases(folder, attribute=attribute, percent=percent, numbers=numbers)
    dataset = read_dataset(folder, "data4d")
    assert dataset.frames == 4 and dataset.grid_shape == SHAPE
    order = list(PHASES) if key != "SeriesNumber" else \
        [PHASES[i] for i in np.argsort(numbers)]
    assert frame_levels(dataset) == [100.0 * (1 + PHASES.index(p)) for p in order]
    assert [p["key"] for p in dataset.metadata["phases"]] == [key] * 4
    np.testing.assert_array_equal(np.asarray(dataset.values)[0],
                                  level(order[0]) + 1024 - 1024)  # int16 with intercept
    # data3d of the same folder: one series, chosen by number or description
    with pytest.raises(DataError) as err:
        read_dataset(folder, "data3d")
    assert "4 series here" in str(err.value) and "phases of one data4d" in str(err.value)
    chosen = read_dataset(folder, "data3d", {"series": numbers[2]})
    assert float(np.asarray(chosen.values)[0, 0, 0]) == 300.0
    if percent:
        assert float(np.asarray(read_dataset(folder, "data3d", {"series": "CT 4D 90%"})
                                .values)[0, 0, 0]) == 400.0
    assert main(["info", str(folder)]) == 0
    out = capsys.readouterr().out
    assert f"phases       ordered by {key}" in out
    assert out.count("phase ") >= 4


def test_series_of_one_folder_that_name_no_phase_are_never_phases(tmp_path, capsys):
    """Four series of one folder, none naming its phase: not phases by their SeriesNumber
    (nor by file name), an error listing them; one is read by series=."""
    folder = tmp_path / "4dct"
    write_phases(folder, attribute=False, percent=False, numbers=[7, 5, 6, 9])
    with pytest.raises(DataError) as err:
        read_dataset(folder, "data4d")
    message = str(err.value)
    assert "no phase attribute" in message and "tells them apart as phases" in message
    assert all(f"series {n}" in message for n in (5, 6, 7, 9)) and "\n" not in message
    with pytest.raises(DataError) as err:  # data3d's list offers no data4d
        read_dataset(folder, "data3d")
    assert "4 series here" in str(err.value) and "data4d" not in str(err.value)
    assert float(np.asarray(read_dataset(folder, "data3d", {"series": 6}).values)[0, 0, 0]) \
        == 300.0


def test_doses_summed_differently_are_separate_doses(tmp_path, capsys):
    """A plan's RT Dose beside a beam's, neither naming a phase (as planning systems export
    them): two doses, listed with their DoseSummationType; data4d over them is an error
    naming both, and each reads by its file or series."""
    import pydicom

    folder = tmp_path / "doses"
    grid = affine((4.0, 4.0, 4.0), (-20.0, -20.0, -8.0))
    for name, value, kind, number in (("RD_plan.dcm", 60.0, "PLAN", 30),
                                      ("RD_beam1.dcm", 12.0, "BEAM", 31)):
        path = write_rt_dose(folder / name, np.full((10, 10, 5), value, np.float32), grid,
                             study=uid(7), series=uid(7, number), frame_of_reference=uid(7, 99),
                             description=f"{kind.lower()} dose", series_number=number)
        ds = pydicom.dcmread(path)
        ds.DoseSummationType = kind
        ds.save_as(path)
    with pytest.raises(DataError) as err:
        read_dataset(folder, "data4d")
    message = str(err.value)
    assert "DoseSummationType BEAM, PLAN" in message and "RD_plan.dcm, PLAN dose" in message
    assert "RD_beam1.dcm, BEAM dose" in message and "\n" not in message
    assert float(np.asarray(read_dataset(folder / "RD_beam1.dcm", "data3d").values).max()) == \
        pytest.approx(12.0)
    assert float(np.asarray(read_dataset(folder, "data3d", {"series": 30}).values).max()) == \
        pytest.approx(60.0)


def test_a_folder_per_phase_in_natural_order(tmp_path, capsys):
    folder = tmp_path / "phases"
    names = ["phase_60", "phase_0", "phase_90", "phase_30"]  # listed out of order
    order_by_name = sorted(names, key=lambda n: int(n.split("_")[1]))
    write_phases(folder, attribute=False, percent=False, numbers=[1, 1, 1, 1],
                 subfolders=[f"phase_{p}" for p in PHASES])
    dataset = read_dataset(folder, "data4d")
    assert frame_levels(dataset) == [100.0, 200.0, 300.0, 400.0]
    assert dataset.metadata["frame_files"] == order_by_name
    assert dataset.metadata["phases"][0]["key"] == "name"
    # and by the standard attribute where the folders' names say nothing
    other = tmp_path / "by_attribute"
    write_phases(other, attribute=True, percent=False, numbers=[1, 1, 1, 1],
                 subfolders=["d", "c", "b", "a"])
    dataset = read_dataset(other, "data4d")
    assert frame_levels(dataset) == [100.0, 200.0, 300.0, 400.0]
    assert dataset.metadata["phases"][0]["key"] == "NominalPercentageOfRespiratoryPhase"
    assert main(["info", str(other)]) == 0
    assert "ordered by NominalPercentageOfRespiratoryPhase" in capsys.readouterr().out


@pytest.mark.parametrize("subfolders", [None, ["p0", "p1", "p2", "p3"]])
def test_phases_on_different_grids_are_an_error_naming_both(tmp_path, subfolders):
    folder = tmp_path / "moved"
    write_phases(folder, attribute=True, percent=True, numbers=[1, 2, 3, 4],
                 subfolders=subfolders, shift_phase=60)
    with pytest.raises(DataError) as err:
        read_dataset(folder, "data4d")
    message = str(err.value)
    assert "different grid" in message or "another grid" in message
    if subfolders is None:
        assert "CT 4D 60%" in message and "CT 4D 0%" in message
    else:
        assert "p2" in message and "p0" in message


def test_a_4d_dose_as_an_rt_dose_per_phase(tmp_path):
    folder = tmp_path / "doses"
    grid = affine((4.0, 4.0, 4.0), (-20.0, -20.0, -8.0))
    for n, phase in enumerate(reversed(PHASES)):  # files written out of order
        gy = np.full((10, 10, 5), 2.0 + phase / 10.0, np.float32)
        write_rt_dose(folder / f"RD{n}.dcm", gy, grid, study=uid(8), series=uid(8, 20),
                      frame_of_reference=uid(7, 99), description="4D dose", instance=n + 1,
                      attributes={"NominalPercentageOfRespiratoryPhase": float(phase)})
    dataset = read_dataset(folder, "data4d")
    assert dataset.frames == 4
    np.testing.assert_allclose(frame_levels(dataset), [2.0, 5.0, 8.0, 11.0], rtol=1e-6)
    assert dataset.metadata["phases"][0]["key"] == "NominalPercentageOfRespiratoryPhase"



def test_volumes_that_are_not_phases_are_left_out_with_a_warning(tmp_path):
    """An average CT beside the phases of a 4D CT, a planned dose beside the dose per
    phase: neither names a phase, so data4d reads the phases and says what it left out;
    the per-phase doses, one series of several files, are listed as one series."""
    folder = tmp_path / "export"
    write_phases(folder, attribute=True, percent=True, numbers=[1, 2, 3, 4])
    write_dicom_series(folder, np.full(SHAPE, -5.0, np.float32), affine(), study=uid(7),
                       series=uid(7, 50), frame_of_reference=uid(7, 99),
                       description="Average CT", series_number=20, prefix="AVG_")
    grid = affine((4.0, 4.0, 4.0), (-20.0, -20.0, -8.0))
    write_rt_dose(folder / "RD.dcm", np.full((10, 10, 5), 60.0, np.float32), grid,
                  study=uid(7), series=uid(7, 60), frame_of_reference=uid(7, 99),
                  description="planned dose", series_number=30)
    for n, phase in enumerate(PHASES):
        write_rt_dose(folder / f"RD_{n}.dcm", np.full((10, 10, 5), 1.0 + n, np.float32),
                      grid, study=uid(7), series=uid(7, 61), frame_of_reference=uid(7, 99),
                      description="4D dose", instance=n + 1, series_number=31,
                      attributes={"NominalPercentageOfRespiratoryPhase": float(phase)})
    ct = read_dataset(folder, "data4d")
    assert frame_levels(ct) == [100.0, 200.0, 300.0, 400.0]
    assert "left out of the 4D: CT 'Average CT', series 20" in ct.metadata["warnings"][0]
    dose = read_dataset(folder, "data4d", {"modality": "RTDOSE"})
    np.testing.assert_allclose(frame_levels(dose), [1.0, 2.0, 3.0, 4.0], rtol=1e-6)
    assert "RTDOSE 'planned dose', series 30" in dose.metadata["warnings"][0]
    with pytest.raises(DataError) as err:
        read_dataset(folder, "data3d", {"modality": "RTDOSE"})
    assert "2 series here" in str(err.value)
    assert (f"RTDOSE '4D dose', series 31, 4 files of 5 frames, "
            f"NominalPercentageOfRespiratoryPhase 0 % to 90 % ({uid(7, 61)})") in str(err.value)
    with pytest.raises(DataError) as err:
        read_dataset(folder, "data3d", {"series": "4D dose"})
    assert "is 4 volumes" in str(err.value) and "name one file" in str(err.value)
    assert float(np.asarray(read_dataset(folder / "RD_2.dcm", "data3d").values)[0, 0, 0]) == \
        pytest.approx(3.0)


# ---------------------------------------------------------------------- structures

def circle(centre, radius, z, points=72, phase=0.3) -> np.ndarray:
    angles = phase + np.linspace(0, 2 * np.pi, points, endpoint=False)
    return np.column_stack([centre[0] + radius * np.cos(angles),
                            centre[1] + radius * np.sin(angles), np.full(points, z)])


def shoelace(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def slice_z(k: int) -> float:
    return ORIGIN[2] + k * SPACING[2]


#: an ROI with a hole on its slices (a ring), one with two islands on a slice, a plain one
RING = [c for k in range(1, 7) for c in (circle((2.0, 1.0), 17.3, slice_z(k)),
                                         circle((2.0, 1.0), 7.1, slice_z(k), phase=1.1))]
ISLANDS = [circle((-12.0, 8.0), 5.2, slice_z(3)), circle((13.0, -9.0), 6.4, slice_z(3)),
           circle((-12.0, 8.0), 5.0, slice_z(4))]
TUMOUR = [circle((4.0, -3.0), r, slice_z(k)) for k, r in ((2, 6.0), (3, 9.5), (4, 9.9),
                                                         (5, 7.2))]


def expected_cc(contours: list[np.ndarray], hole_pairs: bool = False) -> float:
    """The independent volume: contour areas times the slice spacing (a ring's inner
    contour is a hole)."""
    areas = [shoelace(c) for c in contours]
    if hole_pairs:
        areas = [a if i % 2 == 0 else -a for i, a in enumerate(areas)]
    return sum(areas) * SPACING[2] / 1000.0


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    """A planning export: the CT (3D), its structure set, a dose and a plan, one folder."""
    folder = tmp_path_factory.mktemp("export") / "plan"
    ct_series = uid(9, 1)
    write_dicom_series(folder, level(0), affine(), study=uid(9), series=ct_series,
                       frame_of_reference=uid(9, 99), description="Planning CT",
                       series_number=2)
    rois = [RoiSpec("Ring", "ORGAN", (255, 0, 0), contours=RING),
            RoiSpec("islands", "AVOIDANCE", (0, 255, 0), contours=ISLANDS),
            RoiSpec("ITV", "CTV", (255, 128, 0), contours=TUMOUR)]
    write_rt_struct(folder / "RS.dcm", rois, affine(), study=uid(9), series=uid(9, 2),
                    frame_of_reference=uid(9, 99), image_series=ct_series, slices=SHAPE[2])
    write_rt_dose(folder / "RD.dcm", np.full((8, 8, 4), 1.5, np.float32),
                  affine((5.0, 5.0, 5.0), (-20.0, -20.0, -10.0)), study=uid(9),
                  series=uid(9, 3), frame_of_reference=uid(9, 99), description="Plan dose",
                  series_number=5)
    write_rt_plan(folder / "RP.dcm", study=uid(9), series=uid(9, 4),
                  frame_of_reference=uid(9, 99), structure_set=uid(4, 2))
    return folder


def even_odd_mask(contours: list[np.ndarray]) -> np.ndarray:
    """The oracle: voxel centres inside an odd number of a slice's contours, by
    matplotlib's point-in-polygon test."""
    from matplotlib.path import Path as Polygon

    i, j = np.meshgrid(np.arange(SHAPE[0]), np.arange(SHAPE[1]), indexing="ij")
    centres = np.column_stack([ORIGIN[0] + i.ravel() * SPACING[0],
                               ORIGIN[1] + j.ravel() * SPACING[1]])
    mask = np.zeros(SHAPE, bool)
    for contour in contours:
        k = int(round((contour[0, 2] - ORIGIN[2]) / SPACING[2]))
        inside = Polygon(contour[:, :2]).contains_points(centres).reshape(SHAPE[:2])
        mask[:, :, k] ^= inside
    return mask


@pytest.mark.parametrize("name, contours, holes", [("Ring", RING, True),
                                                   ("islands", ISLANDS, False),
                                                   ("ITV", TUMOUR, False)])
def test_an_roi_as_a_mask_and_a_signed_distance(export, name, contours, holes):
    mask = read_dataset(export / "RS.dcm", "data3d", {"roi": name, "mask": True})
    assert mask.grid_shape == SHAPE
    np.testing.assert_allclose(mask.affine, affine())  # on the CT's grid
    got = np.asarray(mask.values) > 0.5
    np.testing.assert_array_equal(got, even_odd_mask(contours))
    volume = mask.metadata["volume_cc"]
    assert volume == pytest.approx(expected_cc(contours, holes), rel=0.02)
    distance = read_dataset(export, "data3d", {"roi": name})  # the folder finds RS.dcm
    want = distance_transform_edt(~got, sampling=SPACING) - distance_transform_edt(
        got, sampling=SPACING)
    np.testing.assert_allclose(np.asarray(distance.values), want, rtol=1e-6, atol=1e-5)
    assert (np.asarray(distance.values)[got] < 0).all() and distance.units == "mm"


def test_an_export_opens_without_uids(export, capsys):
    ct = read_dataset(export, "data3d")  # the one image series
    assert ct.metadata["modality"] == "CT" and ct.grid_shape == SHAPE
    dose = read_dataset(export, "data3d", {"modality": "RTDOSE"})
    assert dose.metadata["modality"] == "RTDOSE" and dose.grid_shape == (8, 8, 4)
    assert read_dataset(export, "data3d", {"series": 5}).metadata["modality"] == "RTDOSE"
    assert read_dataset(export, "data3d", {"series": "planning ct"}).grid_shape == SHAPE
    with pytest.raises(DataError) as err:
        read_dataset(export, "data3d", {"modality": "MR"})
    assert str(err.value) == (f"{export}: error: no MR here; what is here: CT 'Planning CT', "
                              f"series 2, {SHAPE[2]} slices ({uid(9, 1)}); RTDOSE 'Plan dose', "
                              f"series 5, 4 frames in RD.dcm, PLAN dose ({uid(9, 3)})")
    with pytest.raises(DataError) as err:
        read_dataset(export, "data3d", {"roi": "PTV"})
    assert "no ROI 'PTV'" in str(err.value) and "3 'ITV'" in str(err.value)
    assert main(["info", str(export / "RS.dcm")]) == 0
    out = capsys.readouterr().out
    assert "3 ROIs, drawn on CT 'Planning CT', series 2, 8 slices" in out
    rows = [line.split()[1:] for line in out.splitlines() if line.strip().startswith("roi ")]
    assert [r[:4] for r in rows] == [["1", "Ring", "ORGAN", "255/0/0"],
                                    ["2", "islands", "AVOIDANCE", "0/255/0"],
                                    ["3", "ITV", "CTV", "255/128/0"]]
    for row, (contours, holes) in zip(rows, [(RING, True), (ISLANDS, False),
                                             (TUMOUR, False)]):
        assert float(row[4]) == pytest.approx(expected_cc(contours, holes), rel=0.02)


@pytest.fixture
def counted_copy(export, tmp_path, monkeypatch):
    """A copy of the export, and the names of the files whose headers are parsed
    (`dicom.read_image_header`, counted), cleared by the caller; with the copy's files."""
    from shadie_ti.volumes4d import dicom

    folder = tmp_path / "plan"
    shutil.copytree(export, folder)
    parsed: list[str] = []
    real = dicom.read_image_header

    def counted(path, *args, **kwargs):
        parsed.append(Path(path).name)
        return real(path, *args, **kwargs)

    monkeypatch.setattr(dicom, "read_image_header", counted)
    return folder, parsed, sorted(p.name for p in folder.iterdir())


def rewrite_dose(folder: Path) -> None:
    """The export's dose written again, 6 slices of 2.5 Gy in place of 4 of 1.5."""
    write_rt_dose(folder / "RD.dcm", np.full((8, 8, 6), 2.5, np.float32),
                  affine((5.0, 5.0, 5.0), (-20.0, -20.0, -10.0)), study=uid(9),
                  series=uid(9, 3), frame_of_reference=uid(9, 99), description="Plan dose",
                  series_number=5)


def test_one_shaders_datasets_of_a_folder_read_its_headers_once(counted_copy):
    """`reading_together` (a shader's load): the CT, its ROI and the dose of one export
    parse each header once, and a file changed in between is read again."""
    from shadie_ti.volumes4d.registry import reading_together

    folder, parsed, files = counted_copy
    alone = [read_dataset(folder, "data3d", {"series": "planning ct"}),
             read_dataset(folder, "data3d", {"roi": "ITV"}),
             read_dataset(folder, "data3d", {"modality": "RTDOSE"})]
    assert sorted(parsed) == sorted(files * 3)  # each read scans the folder
    parsed.clear()
    with reading_together():
        together = [read_dataset(folder, "data3d", {"series": "planning ct"}),
                    read_dataset(folder, "data3d", {"roi": "ITV"}),
                    read_dataset(folder, "data3d", {"modality": "RTDOSE"})]
        assert sorted(parsed) == files
        for a, b in zip(alone, together):
            np.testing.assert_array_equal(np.asarray(a.values), np.asarray(b.values))
            np.testing.assert_array_equal(a.affine, b.affine)
        # a dose written again (another size) is seen, and only it is parsed again
        rewrite_dose(folder)
        parsed.clear()
        dose = read_dataset(folder, "data3d", {"modality": "RTDOSE"})
        assert dose.grid_shape == (8, 8, 6) and float(np.asarray(dose.values).max()) == 2.5
        assert sorted(parsed) == files
    parsed.clear()
    read_dataset(folder, "data3d", {"modality": "RTDOSE"})  # the block ended: scanned again
    assert sorted(parsed) == files


def test_a_large_folders_headers_are_read_from_its_index_until_a_file_changes(
        counted_copy, tmp_path, monkeypatch):
    """A folder of `INDEX_FILES` files or more: the next read (another process: nothing
    kept in memory) reads no header while no file changed, and gives the same data; a
    changed file, or a torn index, makes the folder be read again."""
    from shadie_ti.volumes4d import dicom

    monkeypatch.setenv("SHADIE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(dicom, "INDEX_FILES", 3)
    folder, parsed, files = counted_copy

    def read(**options):
        parsed.clear()
        return read_dataset(folder, "data3d", options)

    first = read(series="planning ct")
    assert sorted(parsed) == files
    [index] = (tmp_path / "cache" / "dicom-headers").iterdir()
    again = read(series="planning ct")
    assert parsed == []
    np.testing.assert_array_equal(np.asarray(first.values), np.asarray(again.values))
    np.testing.assert_array_equal(first.affine, again.affine)
    assert read(roi="ITV").grid_shape == SHAPE and parsed == []
    # a dose written again (another size) is seen: the folder is read again
    rewrite_dose(folder)
    dose = read(modality="RTDOSE")
    assert sorted(parsed) == files and dose.grid_shape == (8, 8, 6)
    assert read(modality="RTDOSE").grid_shape == (8, 8, 6) and parsed == []
    index.write_bytes(b"torn")
    assert read(modality="RTDOSE").grid_shape == (8, 8, 6) and sorted(parsed) == files
    assert read(modality="RTDOSE").grid_shape == (8, 8, 6) and parsed == []


@pytest.mark.parametrize("seed", range(4))
def test_the_distance_outside_a_mask_is_scipys_transform(seed):
    """`rtstruct.outside_distance`, by its own minimum over a narrow box or by SciPy,
    against SciPy's transform of random masks, narrow boxes and wide ones."""
    from shadie_ti.volumes4d.rtstruct import SMALL_BOX, outside_distance

    rng = np.random.default_rng(seed)
    for _ in range(6):
        shape = tuple(int(v) for v in rng.integers(3, SMALL_BOX + 12, 3))
        mask = np.zeros(shape, bool)
        lo = [int(rng.integers(0, s)) for s in shape]
        box = tuple(slice(a, a + int(rng.integers(1, SMALL_BOX + 8))) for a in lo)
        mask[box] = rng.random(mask[box].shape) < rng.uniform(0.02, 1.0)
        mask[tuple(lo)] = True
        spacing = tuple(float(v) for v in rng.uniform(0.3, 3.0, 3))
        want = distance_transform_edt(~mask, sampling=spacing)
        np.testing.assert_allclose(outside_distance(mask, spacing), want, rtol=1e-12,
                                   atol=1e-12)


def test_a_structure_set_without_its_image(export, tmp_path):
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(export / "RS.dcm", alone / "RS.dcm")
    with pytest.raises(DataError) as err:
        read_dataset(alone / "RS.dcm", "data3d", {"roi": "ITV"})
    assert "not in" in str(err.value) and "spacing=" in str(err.value)
    own = read_dataset(alone / "RS.dcm", "data3d", {"roi": "ITV", "mask": True,
                                                    "spacing": 0.5})
    assert own.spacing[:2] == (0.5, 0.5) and own.spacing[2] == pytest.approx(SPACING[2])
    assert own.metadata["volume_cc"] == pytest.approx(expected_cc(TUMOUR), rel=0.02)
    # the grid reaches beyond the ROI: room for a margin
    values = np.asarray(own.values)
    assert not values[0].any() and not values[:, :, 0].any()



@pytest.mark.parametrize("keep_images", [True, False])
def test_the_image_series_found_without_its_reference(export, tmp_path, keep_images):
    """A structure set that does not name its series (no RTReferencedSeriesSequence, as
    some systems write it): the series is the one its contours' images belong to, else
    the one CT of its frame of reference in the folder."""
    import pydicom

    folder = tmp_path / "unnamed"
    shutil.copytree(export, folder)
    ds = pydicom.dcmread(folder / "RS.dcm")
    del ds.ReferencedFrameOfReferenceSequence[0].RTReferencedStudySequence
    if not keep_images:
        for item in ds.ROIContourSequence:
            for contour in item.ContourSequence:
                del contour.ContourImageSequence
    ds.save_as(folder / "RS.dcm")
    itv = read_dataset(folder, "data3d", {"roi": "ITV", "mask": True})
    assert itv.grid_shape == SHAPE
    assert itv.metadata["volume_cc"] == pytest.approx(expected_cc(TUMOUR), rel=0.02)

def test_contours_off_the_slices_are_an_error(export, tmp_path):
    folder = tmp_path / "off"
    shutil.copytree(export, folder)
    between = [circle((0.0, 0.0), 8.0, slice_z(3) + 1.0)]
    write_rt_struct(folder / "RS.dcm", [RoiSpec("GTV", "GTV", (1, 2, 3), contours=between)],
                    affine(), study=uid(9), series=uid(9, 2), frame_of_reference=uid(9, 99),
                    image_series=uid(9, 1), slices=SHAPE[2])
    with pytest.raises(DataError) as err:
        read_dataset(folder, "data3d", {"roi": "GTV"})
    assert "is not on a slice of the image" in str(err.value) and "'GTV'" in str(err.value)



def test_rois_of_one_name_are_told_apart_by_number(export, tmp_path):
    folder = tmp_path / "twins"
    shutil.copytree(export, folder)
    write_rt_struct(folder / "RS.dcm", [RoiSpec("GTV", "GTV", (1, 2, 3), contours=TUMOUR),
                                        RoiSpec("gtv", "GTV", (4, 5, 6), contours=ISLANDS)],
                    affine(), study=uid(9), series=uid(9, 2), frame_of_reference=uid(9, 99),
                    image_series=uid(9, 1), slices=SHAPE[2])
    exact = read_dataset(folder, "data3d", {"roi": "GTV", "mask": True})
    assert exact.metadata["roi_number"] == 1  # the exact name before the case-blind one
    with pytest.raises(DataError) as err:
        read_dataset(folder, "data3d", {"roi": "Gtv"})
    assert "2 ROIs are called 'Gtv': numbers 1, 2" in str(err.value)
    second = read_dataset(folder, "data3d", {"roi": "2", "mask": True})
    assert second.metadata["roi_number"] == 2
    assert second.metadata["volume_cc"] == pytest.approx(expected_cc(ISLANDS), rel=0.02)

def test_the_fill_is_scikit_images_polygon_off_the_voxel_centres():
    """`fill_slice` against scikit-image's `draw.polygon` (one polygon at a time, XOR for
    the even-odd rule) on random polygons, self-crossing ones and ones reaching past the
    grid included: no voxel centre lies on an edge, so the two rules agree voxel for
    voxel."""
    from skimage.draw import polygon

    from shadie_ti.volumes4d.rtstruct import fill_slice

    rng = np.random.default_rng(20)
    for _ in range(200):
        shape = (int(rng.integers(3, 40)), int(rng.integers(3, 40)))
        polygons = []
        want = np.zeros(shape, bool)
        for _ in range(int(rng.integers(1, 4))):
            n = int(rng.integers(3, 25))
            points = np.column_stack([rng.uniform(-4, shape[0] + 4, n),
                                      rng.uniform(-4, shape[1] + 4, n)])
            polygons.append(points)
            rows, cols = polygon(points[:, 0], points[:, 1], shape=shape)
            one = np.zeros(shape, bool)
            one[rows, cols] = True
            want ^= one
        np.testing.assert_array_equal(fill_slice(polygons, shape), want)


@pytest.mark.parametrize("corners", [((0, 0), (4, 4)), ((2, 3), (9, 5)), ((-3, 1), (5, 30))])
def test_a_polygon_through_voxel_centres_fills_its_area(corners):
    """A rectangle whose edges run through voxel centres (a contour snapped to the image
    grid): the half-open rule fills its area exactly, and of two rectangles sharing an
    edge each voxel on it goes to one of them. (scikit-image's polygon counts centres on
    the edge inside both: a 4x4 square fills 25 voxels.)"""
    from shadie_ti.volumes4d.rtstruct import fill_slice

    (i0, j0), (i1, j1) = corners
    shape = (12, 20)

    def box(a0, a1, b0, b1):
        return np.array([[a0, b0], [a0, b1], [a1, b1], [a1, b0]], float)

    left = fill_slice([box(i0, i1, j0, j1)], shape)
    inside = np.zeros(shape, bool)
    inside[max(i0, 0):min(i1, shape[0]), max(j0, 0):min(j1, shape[1])] = True
    np.testing.assert_array_equal(left, inside)
    right = fill_slice([box(i0, i1, j1, j1 + 3)], shape)
    assert not (left & right).any()


# ---------------------------------------------------------------------- DICOM SEG

def write_seg(path: Path, masks: dict[str, np.ndarray], a: np.ndarray,
              skip_empty: bool = False) -> None:
    """A DICOM SEG (BINARY) of `masks` (label -> (X, Y, Z) bool) on the grid of `a`, as a
    segmentation tool writes it: one frame per segment and slice, bits packed across
    frames, positions per frame, the frames of the segments interleaved."""
    from pydicom.dataset import Dataset, FileDataset, FileMetaDataset
    from pydicom.sequence import Sequence
    from pydicom.uid import ExplicitVRLittleEndian

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.66.4"
    meta.MediaStorageSOPInstanceUID = uid(11, 1)
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = FileDataset(str(path), {}, file_meta=meta, preamble=b"\0" * 128)
    ds.SOPClassUID, ds.SOPInstanceUID = meta.MediaStorageSOPClassUID, uid(11, 1)
    ds.Modality, ds.SeriesInstanceUID, ds.StudyInstanceUID = "SEG", uid(11, 2), uid(11)
    ds.FrameOfReferenceUID = uid(7, 99)
    ds.SegmentationType = "BINARY"
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    shape = next(iter(masks.values())).shape
    ds.Rows, ds.Columns = shape[1], shape[0]
    ds.BitsAllocated = ds.BitsStored = 1
    ds.HighBit, ds.PixelRepresentation = 0, 0
    ds.SegmentSequence = Sequence()
    for n, label in enumerate(masks, 1):
        item = Dataset()
        item.SegmentNumber, item.SegmentLabel = n, label
        item.SegmentAlgorithmType = "MANUAL"
        ds.SegmentSequence.append(item)
    shared = Dataset()
    measures, plane = Dataset(), Dataset()
    spacing = np.linalg.norm(a[:3, :3], axis=0)
    measures.PixelSpacing = [float(spacing[1]), float(spacing[0])]
    measures.SliceThickness = float(spacing[2])
    plane.ImageOrientationPatient = [*(a[:3, 0] / spacing[0]), *(a[:3, 1] / spacing[1])]
    shared.PixelMeasuresSequence, shared.PlaneOrientationSequence = [measures], [plane]
    ds.SharedFunctionalGroupsSequence = Sequence([shared])
    frames, per_frame = [], Sequence()
    for k in range(shape[2]):
        for n, mask in enumerate(masks.values(), 1):
            if skip_empty and not mask[:, :, k].any():
                continue
            groups, position, segment = Dataset(), Dataset(), Dataset()
            position.ImagePositionPatient = [float(v) for v in a[:3, :3] @ [0, 0, k] + a[:3, 3]]
            segment.ReferencedSegmentNumber = n
            groups.PlanePositionSequence = [position]
            groups.SegmentIdentificationSequence = [segment]
            per_frame.append(groups)
            frames.append(mask[:, :, k].T)  # rows x columns
    ds.PerFrameFunctionalGroupsSequence = per_frame
    ds.NumberOfFrames = len(frames)
    ds.PixelData = np.packbits(np.stack(frames).astype(np.uint8).ravel(),
                               bitorder="little").tobytes()
    ds.save_as(path, enforce_file_format=True)


def test_a_dicom_seg_as_one_volume_per_segment(tmp_path, capsys):
    ijk = np.indices(SHAPE)
    ball = (ijk[0] - 20) ** 2 + (ijk[1] - 18) ** 2 + ((ijk[2] - 4) * 1.6) ** 2 < 60
    box = (ijk[0] > 4) & (ijk[0] < 12) & (ijk[1] > 20) & (ijk[2] >= 1) & (ijk[2] <= 6)
    path = tmp_path / "seg.dcm"
    write_seg(path, {"Liver": ball, "Tumour": box}, affine())
    for chosen, mask in (("Liver", ball), ("tumour", box), (2, box), ("1", ball)):
        seg = read_dataset(path, "data3d", {"segment": chosen})
        assert seg.grid_shape == SHAPE
        np.testing.assert_allclose(seg.affine, affine(), atol=1e-6)
        np.testing.assert_array_equal(np.asarray(seg.values), mask.astype(np.float32))
    with pytest.raises(DataError) as err:
        read_dataset(path, "data3d")
    assert "2 segments here: 1 'Liver', 2 'Tumour'; choose one with segment=" in str(err.value)
    with pytest.raises(DataError) as err:
        read_dataset(path, "data3d", {"segment": "Lung"})
    assert "no segment 'Lung' here" in str(err.value)
    assert main(["info", str(path)]) == 0
    assert "segments     1 'Liver' (below), 2 'Tumour'" in capsys.readouterr().out


def test_a_seg_that_leaves_out_empty_slices(tmp_path):
    """A segmentation writes no frame where a segment has no voxel: the slices between
    its frames come back empty, on the same grid."""
    mask = np.zeros(SHAPE, bool)
    mask[10:20, 5:15, [1, 2, 5, 6]] = True  # empty at k = 0, 3, 4, 7
    path = tmp_path / "seg.dcm"
    write_seg(path, {"GTV": mask}, affine(), skip_empty=True)
    seg = read_dataset(path, "data3d")
    assert seg.grid_shape == (SHAPE[0], SHAPE[1], 6)  # k = 1 ... 6
    np.testing.assert_allclose(seg.affine[:3, 3], affine()[:3, :3] @ [0, 0, 1] + ORIGIN)
    np.testing.assert_array_equal(np.asarray(seg.values), mask[:, :, 1:7].astype(np.float32))


# ------------------------------------------------- an export whose image series is incomplete

@pytest.mark.parametrize("kept", [range(1, SHAPE[2]), range(SHAPE[2] - 1),
                                  [k for k in range(SHAPE[2]) if k != 3], [4]],
                         ids=["first", "last", "middle", "all-but-one"])
def test_an_incomplete_series_fills_the_rois_on_their_own_grid(export, tmp_path, capsys,
                                                               kept):
    """Slices of the CT removed (the first, the last, one in the middle, all but one):
    every ROI keeps its volume, on a grid of its own at the CT's in-plane spacing, with a
    warning that counts the images and names the missing planes; `series=` naming the
    incomplete series is an error naming them."""
    folder = tmp_path / "partial"
    shutil.copytree(export, folder)
    missing = [k for k in range(SHAPE[2]) if k not in kept]
    for k in missing:
        (folder / f"CT{k + 1:04d}.dcm").unlink()
    for name, contours, holes in (("Ring", RING, True), ("islands", ISLANDS, False),
                                  ("ITV", TUMOUR, False)):
        mask = read_dataset(folder / "RS.dcm", "data3d", {"roi": name, "mask": "fraction"})
        assert mask.spacing[:2] == SPACING[:2] and mask.spacing[2] == pytest.approx(SPACING[2])
        want = expected_cc(contours, holes)
        assert mask.metadata["volume_cc"] == pytest.approx(want, rel=1e-6)  # decimal strings
        voxel = float(np.prod(mask.spacing)) / 1000.0
        assert float(np.asarray(mask.values).sum()) * voxel == pytest.approx(want, rel=0.01)
        (warning,) = mask.metadata["warnings"]
        assert f"{len(kept)} of the {SHAPE[2]} images it names" in warning
        # the planes named: every missing slice a contour of the structure set lies on
        spans = [(float(a), float(b or a)) for a, b in
                 re.findall(r"z (-?[\d.]+)(?: to (-?[\d.]+))? mm", warning)]
        planes = {int(round((c[0, 2] - ORIGIN[2]) / SPACING[2]))
                  for c in RING + ISLANDS + TUMOUR}
        named = {k for k in range(SHAPE[2])
                 if any(a - 1e-6 <= slice_z(k) <= b + 1e-6 for a, b in spans)}
        assert named == planes & set(missing)
        unnamed = len(set(missing) - planes)
        assert (f"{unnamed} image{'s' if unnamed > 1 else ''} no contour lies on" in warning) \
            == (unnamed > 0)
    with pytest.raises(DataError) as err:
        read_dataset(folder / "RS.dcm", "data3d", {"roi": "ITV", "series": 2})
    assert "incomplete" in str(err.value) and f"{len(kept)} of the {SHAPE[2]}" in str(err.value)
    assert main(["info", str(folder / "RS.dcm")]) == 0
    out = capsys.readouterr().out
    assert f"{len(kept)} of the {SHAPE[2]} images it names (incomplete)" in out
    assert "warning      its image series is incomplete" in out
    assert f"{expected_cc(TUMOUR):.2f} cc" in out and f"{expected_cc(RING, True):.2f} cc" in out


def test_a_contour_beyond_a_complete_series_is_an_error_naming_its_plane(export, tmp_path):
    folder = tmp_path / "beyond"
    shutil.copytree(export, folder)
    beyond = [circle((0.0, 0.0), 8.0, slice_z(k)) for k in (SHAPE[2] - 1, SHAPE[2] + 1)]
    write_rt_struct(folder / "RS.dcm", [RoiSpec("GTV", "GTV", (1, 2, 3), contours=beyond)],
                    affine(), study=uid(9), series=uid(9, 2), frame_of_reference=uid(9, 99),
                    image_series=uid(9, 1), slices=SHAPE[2] + 2)
    # the series' list names two more images than the folder has: incomplete, own grid
    roi = read_dataset(folder, "data3d", {"roi": "GTV", "mask": True})
    assert "incomplete" in roi.metadata["warnings"][0]
    write_rt_struct(folder / "RS.dcm", [RoiSpec("GTV", "GTV", (1, 2, 3), contours=beyond)],
                    affine(), study=uid(9), series=uid(9, 2), frame_of_reference=uid(9, 99),
                    image_series=uid(9, 1), slices=SHAPE[2])
    # ... but a contour on a plane of no image it names, beyond the complete series: refused
    import pydicom

    ds = pydicom.dcmread(folder / "RS.dcm")
    for item in ds.ROIContourSequence:
        for contour in item.ContourSequence:
            del contour.ContourImageSequence
    ds.save_as(folder / "RS.dcm")
    with pytest.raises(DataError) as err:
        read_dataset(folder, "data3d", {"roi": "GTV", "mask": True})
    assert f"ROI 'GTV' on the plane z = {slice_z(SHAPE[2] + 1):.2f} mm" in str(err.value)
    assert "beyond the grid's 8 slices" in str(err.value)


@pytest.mark.parametrize("complete", [True, False])
def test_a_structure_set_of_another_frame_of_reference_is_placed_with_a_warning(
        export, tmp_path, complete):
    folder = tmp_path / "other"
    shutil.copytree(export, folder)
    write_rt_struct(folder / "RS.dcm", [RoiSpec("ITV", "CTV", (1, 2, 3), contours=TUMOUR)],
                    affine(), study=uid(9), series=uid(9, 2), frame_of_reference=uid(9, 77),
                    image_series=uid(9, 1), slices=SHAPE[2])
    if not complete:
        (folder / "CT0001.dcm").unlink()
    roi = read_dataset(folder / "RS.dcm", "data3d", {"roi": "ITV", "mask": True})
    assert (roi.grid_shape == SHAPE) == complete
    warning = roi.metadata["warnings"][0]
    assert len(roi.metadata["warnings"]) == 1 + (not complete)
    assert uid(9, 77) in warning and uid(9, 99) in warning and "as if they were one" in warning


def test_shadie_info_lists_every_object_of_an_export(export, tmp_path, capsys):
    """`shadie info FOLDER` as a DICOM browser lists it: the image series with its planes
    against those the structure set names, the structure set, each RT Dose with its
    summation type and maximum, the plan with its prescription and beams; then what
    data3d reads. `shadie info RP.dcm` describes the plan."""
    folder = tmp_path / "partial"
    shutil.copytree(export, folder)
    (folder / "CT0001.dcm").unlink()
    assert main(["info", str(folder)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1] == "  format       a DICOM export: 4 objects"
    assert lines[2].startswith("  series       CT 'Planning CT', series 2, 7 slices")
    assert lines[2].endswith(f"; 7 of the {SHAPE[2]} planes RS.dcm names (incomplete)")
    assert lines[3].startswith("  RT Struct    RS.dcm 'RS': 3 ROIs, drawn on CT 'Planning CT'")
    assert lines[3].endswith(f"7 of its {SHAPE[2]} images here")
    assert lines[4] == ("  RT Dose      RD.dcm 'Plan dose': PLAN PHYSICAL, 8 x 8 x 4 at "
                        "5 x 5 x 5 mm, max 1.5 Gy")
    assert lines[5] == "  RT Plan      RP.dcm 'lung SBRT': prescription 60 Gy in 8 fractions " \
                       "(7.5 Gy each), 5 beams"
    assert lines[6:11] == [f"    beam       {n + 1} 'G{a}', PHOTON, 6 MeV, gantry {a}"
                           for n, a in enumerate((0, 72, 144, 216, 288))]
    assert lines[11].startswith("  reads as     DICOM series: DICOM CT series")
    assert main(["info", str(folder / "RP.dcm")]) == 0
    plan = capsys.readouterr().out.splitlines()
    assert plan[1] == "  format       DICOM RT Plan" and plan[2] == lines[5]


def test_an_roi_without_contours_has_one_message(export, tmp_path, capsys):
    folder = tmp_path / "empty"
    shutil.copytree(export, folder)
    rois = [RoiSpec("ITV", "CTV", (1, 2, 3), contours=TUMOUR),
            RoiSpec("Heart", "ORGAN", (4, 5, 6), contours=[])]
    write_rt_struct(folder / "RS.dcm", rois, affine(), study=uid(9), series=uid(9, 2),
                    frame_of_reference=uid(9, 99), image_series=uid(9, 1), slices=SHAPE[2])
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(folder / "RS.dcm", alone / "RS.dcm")
    said = set()
    for where in (folder, alone):
        assert main(["info", str(where / "RS.dcm")]) == 0
        (line,) = [t for t in capsys.readouterr().out.splitlines() if "Heart" in t]
        said.add(line.split("ORGAN  4/5/6  ", 1)[1])
        with pytest.raises(DataError) as err:
            read_dataset(where / "RS.dcm", "data3d", {"roi": "Heart", "spacing": 1.0})
        said.add(str(err.value).split(": error: ", 1)[1])
    assert said == {"ROI 'Heart' has no contours: it bounds no volume"}


# --------------------------------------------- volumes from contours, fractions of voxels

def star(rng, centre, radius, points) -> np.ndarray:
    """A random star-shaped polygon around `centre`: radii within radius * [0.8, 1.0],
    at least 8 points, no two more than 1.5 x 2 pi / points apart in angle (so its edges
    stay beyond 0.8 cos(1.5 pi / 8) = 0.66 of its radius: a smaller star nests inside)."""
    points = max(points, 8)
    angles = (np.arange(points) + rng.uniform(0, 0.5, points)) * 2 * np.pi / points
    radii = radius * rng.uniform(0.8, 1.0, points)
    return np.column_stack([centre[0] + radii * np.cos(angles),
                            centre[1] + radii * np.sin(angles)])


def segment_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Each point's distance to the polygon's edges."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    d = b - a
    t = np.clip(((points[:, None, :] - a) * d).sum(-1) / (d * d).sum(-1), 0, 1)
    nearest = a + t[..., None] * d
    return np.sqrt(((points[:, None, :] - nearest) ** 2).sum(-1)).min(axis=1)


@pytest.mark.parametrize("seed", range(12))
def test_volumes_from_contours_are_shoelace_areas_with_holes_and_islands(seed):
    """Random outlines with a hole, an island in the hole and a second outline, on random
    planes: `contour_volume` gives each plane the shoelace areas added and taken away by
    nesting, times the planes' step; a fractional mask's voxels add up to that area
    within its sampling bound, and voxels wholly inside or outside are 1 and 0."""
    from matplotlib.path import Path as Polygon

    from shadie_ti.volumes4d import rtstruct

    rng = np.random.default_rng(seed)
    step = float(rng.uniform(1.0, 4.0))
    # planes 0 and 1 (so the smallest step is `step`) and up to three more, apart
    count = int(rng.integers(1, 6))
    others = rng.choice(np.arange(2, 12), size=max(count - 2, 0), replace=False)
    planes = 3.0 + step * np.concatenate([[0, 1][:count], others])
    contours, expected, shapes = [], {}, {}
    for z in planes:
        outer = star(rng, (0.0, 0.0), 20.0, int(rng.integers(5, 40)))
        hole = star(rng, (0.0, 0.0), 0.65 * 20, int(rng.integers(5, 40)))
        island = star(rng, (0.0, 0.0), 0.65 * 0.65 * 20, int(rng.integers(5, 40)))
        second = star(rng, (45.0, 5.0), float(rng.uniform(2.0, 10.0)), int(rng.integers(3, 12)))
        polygons = [outer, hole, island, second]
        expected[z] = shoelace(outer) - shoelace(hole) + shoelace(island) + shoelace(second)
        shapes[z] = polygons
        order = rng.permutation(4)  # nesting is found, not read from the order
        contours += [np.column_stack([polygons[i], np.full(len(polygons[i]), z)])
                     for i in order]
    roi = rtstruct.Roi(1, "random", contours=contours)
    thickness = step if len(planes) > 1 else 2.5
    found = rtstruct.contour_volume(roi, thickness_mm=2.5)
    assert found.thickness_mm == pytest.approx(thickness)
    assert sorted(found.areas) == pytest.approx(sorted(expected))
    for z, area in zip(sorted(found.areas), [expected[z] for z in sorted(expected)]):
        assert found.areas[z] == pytest.approx(area, rel=1e-9)
    assert found.cc == pytest.approx(sum(expected.values()) * thickness / 1000, rel=1e-9)

    pitch = float(rng.uniform(0.7, 2.0))
    a, shape = rtstruct.own_grid([roi], pitch, Path("random"))
    share = rtstruct.rasterise(roi, a, shape, Path("random"), fraction=True)
    delta = pitch / rtstruct.FRACTION_SAMPLES
    for z, polygons in shapes.items():
        k = int(round((z - a[2, 3]) / a[2, 2]))
        plane = share[:, :, k].astype(np.float64)
        perimeter = sum(float(np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0),
                                             axis=1).sum()) for p in polygons)
        assert abs(plane.sum() * pitch * pitch - expected[z]) <= 1.5 * perimeter * delta
        i, j = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
        centres = np.column_stack([a[0, 3] + i.ravel() * pitch, a[1, 3] + j.ravel() * pitch])
        inside = np.zeros(len(centres), bool)
        for polygon in polygons:
            inside ^= Polygon(polygon).contains_points(centres)
        clear = np.min([segment_distance(centres, p) for p in polygons], axis=0) > \
            pitch * 0.71
        np.testing.assert_array_equal(plane.ravel()[clear], inside[clear].astype(float))


@pytest.mark.parametrize("damage", ["vr", "cut"])
def test_a_damaged_plan_or_structure_set_is_one_error_line(export, tmp_path, capsys, damage):
    """pydicom reads a sequence's elements when they are first used: a gantry angle or an
    ROI number of an unknown VR raises then (NotImplementedError), long after the file
    opened; a file cut inside its beams or contours reads, without a word, as the items
    that are there (dicom_header.cut_short finds it). `shadie info` of the plan, of the
    structure set and of the folder answer with one error line each, no traceback."""
    folder = tmp_path / "damaged"
    shutil.copytree(export, folder)
    gantry, contour, number = b"\x0a\x30\x1e\x01DS", b"\x06\x30\x50\x00DS", b"\x06\x30\x22\x00IS"
    for name, tag in (("RP.dcm", gantry), ("RS.dcm", number if damage == "vr" else contour)):
        data = (folder / name).read_bytes()
        at = data.index(tag)
        damaged = data[:at + 4] + b"ZZ" + data[at + 6:] if damage == "vr" else data[:at + 7]
        (folder / name).write_bytes(damaged)
    for path in (folder / "RP.dcm", folder / "RS.dcm", folder):
        status = main(["info", str(path)])
        captured = capsys.readouterr()
        assert "Traceback" not in captured.err
        errors = [line for line in captured.err.splitlines() if ": error: " in line]
        assert status == 1 and len(errors) == 1, captured.err


@pytest.mark.parametrize("case", ["boost", "organ", "beams", "none"])
def test_a_plans_prescription(tmp_path, capsys, case):
    """The prescription `shadie info RP.dcm` shows and `shadie dvh` reads (one rule,
    `export.plan`): the highest TARGET TargetPrescriptionDose (a boost names two); an
    ORGAN_AT_RISK reference's dose is a constraint, not a prescription; without a target,
    the first fraction group's BeamDose summed times its fractions; else none."""
    import pydicom
    from pydicom.dataset import Dataset
    from pydicom.sequence import Sequence

    from shadie_ti.dose_volume.sources import prescription_of

    path = write_rt_plan(tmp_path / "RP.dcm", study=uid(9), series=uid(9, 4),
                         frame_of_reference=uid(9, 99), structure_set=uid(4, 2),
                         dose_gy=50.0, gantry_angles=(0.0, 90.0))
    ds = pydicom.dcmread(path)
    references = ds.DoseReferenceSequence
    if case == "boost":
        boost = Dataset()
        boost.DoseReferenceNumber, boost.DoseReferenceStructureType = 2, "SITE"
        boost.DoseReferenceType, boost.TargetPrescriptionDose = "TARGET", "66"
        references.append(boost)
    elif case == "none":
        del ds.DoseReferenceSequence
    else:
        references[0].DoseReferenceType = "ORGAN_AT_RISK"
        references[0].OrganAtRiskMaximumDose = "45"
    if case == "beams":
        beams = []
        for number, dose in ((1, 1.2), (2, 0.8)):
            item = Dataset()
            item.ReferencedBeamNumber, item.BeamDose = number, f"{dose}"
            beams.append(item)
        ds.FractionGroupSequence[0].ReferencedBeamSequence = Sequence(beams)
    ds.save_as(path)
    want = {"boost": 66.0, "organ": None, "beams": 16.0, "none": None}[case]
    assert prescription_of(path) == (pytest.approx(want) if want else None)
    assert main(["info", str(path)]) == 0
    line = capsys.readouterr().out.splitlines()[2]
    assert line.startswith("  RT Plan      RP.dcm 'lung SBRT': ")
    assert {"boost": "prescription 66 / 50 Gy in 8 fractions (8.25 Gy each), 2 beams",
            "organ": "no prescription dose in 8 fractions, 2 beams",
            "beams": "prescription 16 Gy (its beams' BeamDose, no target's) in 8 fractions "
                     "(2 Gy each), 2 beams",
            "none": "no prescription dose in 8 fractions, 2 beams"}[case] in line
