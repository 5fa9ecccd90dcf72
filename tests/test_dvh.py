"""Dose-volume histograms against closed forms (docs/data.md, "Plan evaluation").

Each case is written as a clinic's files (the contours with `writers.write_rt_struct`,
the dose with `writers.write_rt_dose`), so the readers run, and checked against a
float64 reference computed here from the shape's geometry alone, as Nelms et al. (Med.
Phys. 42(8), 2015) test planning systems: a sphere in a dose linear along z (spherical
caps) and in a Gaussian centred on it, a cylinder with a coaxial hole along z (an annulus)
in a dose linear along x (circular segments) and along z. D98, D95, D50, D2 and the mean
within 1 % of the reference dose, the minimum and maximum within 1 % of the field's
highest dose (they are the samples' own, at most half a sample step inside the boundary),
volumes within 0.5 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from shadie_ti.errors import DataError
from shadie_ti.volumes4d.writers import RoiSpec, uid, write_rt_dose, write_rt_struct

STUDY, FRAME = uid(9), uid(9, 100)
LEVELS = (98.0, 95.0, 50.0, 2.0)
#: the CT the contours name their slices of (1 mm, from -50 mm): no CT is written
CT_AFFINE = np.diag([1.0, 1.0, 1.0, 1.0])
CT_AFFINE[:3, 3] = -50.0
POINTS = 720  # a circle's polygon: its area is 1.3e-5 short of the circle's


def circle(radius: float, z: float, centre=(0.0, 0.0), reverse=False) -> np.ndarray:
    angle = np.linspace(0, 2 * np.pi, POINTS, endpoint=False)
    if reverse:
        angle = angle[::-1]
    return np.column_stack([centre[0] + radius * np.cos(angle),
                            centre[1] + radius * np.sin(angle), np.full(POINTS, z)])


def planes(low: float, high: float, step: float) -> np.ndarray:
    """Plane positions whose slabs (one step thick, centred) tile [low, high]."""
    count = int(round((high - low) / step))
    return low + (np.arange(count) + 0.5) * step


def write_case(folder, rois: list[RoiSpec], dose_of, spacing=2.0, half=34.0, frame=FRAME,
               name="RD.dcm", attributes=None, series=302, instance=1):
    """RS.dcm of `rois` (once) and an RT Dose of `dose_of(x, y, z)` (Gy) on a grid of
    `spacing` mm from -half to half on every axis."""
    rs = folder / "RS.dcm"
    if not rs.exists():
        write_rt_struct(rs, rois, CT_AFFINE, study=STUDY, series=uid(9, 300),
                        frame_of_reference=FRAME, image_series=uid(9, 200), slices=100)
    count = int(round(2 * half / spacing)) + 1
    axis = -half + spacing * np.arange(count)
    x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
    affine = np.diag([spacing, spacing, spacing, 1.0])
    affine[:3, 3] = -half
    write_rt_dose(folder / name, dose_of(x, y, z).astype(np.float32), affine, study=STUDY,
                  series=uid(9, series), frame_of_reference=frame, instance=instance,
                  attributes=attributes)
    return folder / name, rs


def sphere_roi(radius: float, step: float) -> RoiSpec:
    return RoiSpec("SPHERE", "PTV", (255, 0, 0),
                   contours=[circle(math.sqrt(radius**2 - z**2), z)
                             for z in planes(-radius, radius, step)])


def annulus_roi(outer: float, inner: float, z0: float, z1: float, step: float) -> RoiSpec:
    contours = []
    for z in planes(z0, z1, step):
        contours += [circle(outer, z), circle(inner, z, reverse=True)]
    return RoiSpec("ANNULUS", "ORGAN", (0, 128, 255), contours=contours)


def quantile(volume_above, x: float, lo: float, hi: float, total: float) -> float:
    """The dose d in [lo, hi] where the volume at or above d is x % of `total`."""
    if x >= 100:
        return lo
    return brentq(lambda d: volume_above(d) - total * x / 100, lo, hi, xtol=1e-12)


def assert_matches(result, name, volume, volume_above, lo, hi, mean, top):
    """Our DVH of ROI `name` against the reference: total `volume` (mm^3), the volume at
    or above a dose (mm^3), the dose range [lo, hi], the mean, the field's highest dose."""
    roi = result.roi(name)
    assert roi.volume_cc == pytest.approx(volume / 1000, rel=0.005)
    assert roi.voxel_volume_cc == pytest.approx(volume / 1000, rel=0.005)
    for x in LEVELS:
        want = quantile(volume_above, x, lo, hi, volume)
        assert roi.D(x) == pytest.approx(want, rel=0.01), (x, roi.D(x), want)
    assert roi.stats.mean == pytest.approx(mean, rel=0.01)
    assert abs(roi.stats.minimum - lo) <= 0.01 * top
    assert abs(roi.stats.maximum - hi) <= 0.01 * top
    for d in np.linspace(lo, hi, 7)[1:-1]:  # V_d in % of the ROI, within 0.5 % of it
        assert roi.V(d) == pytest.approx(100 * volume_above(d) / volume, abs=0.5), d


def cap(radius: float, height: float) -> float:
    """The volume of a spherical cap of `height`."""
    h = min(max(height, 0.0), 2 * radius)
    return math.pi * h * h * (3 * radius - h) / 3


def segment(radius: float, x0: float) -> float:
    """The area of the part of a disc of `radius` with x >= x0."""
    if x0 <= -radius:
        return math.pi * radius**2
    if x0 >= radius:
        return 0.0
    return radius**2 * math.acos(x0 / radius) - x0 * math.sqrt(radius**2 - x0**2)


def test_sphere_in_a_dose_linear_along_z(tmp_path):
    from shadie_ti import dvh

    radius = 20.0
    rd, rs = write_case(tmp_path, [sphere_roi(radius, 2.0)], lambda x, y, z: 40.0 + z)
    result = dvh(rd, rs)
    assert_matches(result, "SPHERE", 4 / 3 * math.pi * radius**3,
                   lambda d: cap(radius, radius - (d - 40.0)), 20.0, 60.0, 40.0, 60.0)
    assert result.warnings == []


def test_sphere_in_a_gaussian_dose_centred_on_it(tmp_path):
    from shadie_ti import dvh

    radius, sigma, peak = 20.0, 15.0, 70.0

    def dose(r):
        return peak * np.exp(-r * r / (2 * sigma * sigma))

    def above(d):  # the ball of the radius where the dose falls to d
        r = sigma * math.sqrt(2 * math.log(peak / d)) if d < peak else 0.0
        return 4 / 3 * math.pi * min(r, radius) ** 3

    # planes 1 mm apart: the slab rule puts the end slabs' corners outside the sphere,
    # where the dose falls fastest; at 2 mm planes the samples there read 1.2 Gy (1.7 %
    # of the peak) below the sphere's lowest dose, and D98 is 0.99 % low (measured)
    rd, rs = write_case(tmp_path, [sphere_roi(radius, 1.0)],
                        lambda x, y, z: dose(np.sqrt(x * x + y * y + z * z)))
    volume = 4 / 3 * math.pi * radius**3
    mean = quad(lambda r: dose(r) * 4 * math.pi * r * r, 0, radius)[0] / volume
    assert_matches(dvh(rd, rs), "SPHERE", volume, above, float(dose(radius)), peak, mean, peak)


def test_annulus_in_a_dose_linear_along_x(tmp_path):
    from shadie_ti import dvh

    outer, inner, z0, z1 = 20.0, 8.0, -15.0, 15.0
    rd, rs = write_case(tmp_path, [annulus_roi(outer, inner, z0, z1, 2.0)],
                        lambda x, y, z: 40.0 + x)

    def above(d):
        return (z1 - z0) * (segment(outer, d - 40.0) - segment(inner, d - 40.0))

    volume = (z1 - z0) * math.pi * (outer**2 - inner**2)
    assert_matches(dvh(rd, rs), "ANNULUS", volume, above, 20.0, 60.0, 40.0, 60.0)


def test_annulus_in_a_dose_linear_along_z(tmp_path):
    from shadie_ti import dvh

    outer, inner, z0, z1 = 20.0, 8.0, -15.0, 15.0
    rd, rs = write_case(tmp_path, [annulus_roi(outer, inner, z0, z1, 3.0)],
                        lambda x, y, z: 40.0 + z)
    area = math.pi * (outer**2 - inner**2)

    def above(d):
        return area * min(max(z1 - (d - 40.0), 0.0), z1 - z0)

    result = dvh(rd, rs)
    assert_matches(result, "ANNULUS", area * (z1 - z0), above, 25.0, 55.0, 40.0, 55.0)
    # the hole is a hole: nothing of the ROI within the inner radius
    assert result.roi("ANNULUS").volume_cc == pytest.approx(area * 30 / 1000, rel=1e-3)


def test_a_dose_grid_that_covers_half_the_roi_says_so(tmp_path):
    """The dose grid ends at z = 0 (its last voxel's outer face): half the sphere lies
    outside, read as 0 Gy, and a warning gives the share."""
    from shadie_ti import dvh

    rs = tmp_path / "RS.dcm"
    write_rt_struct(rs, [sphere_roi(20.0, 2.0)], CT_AFFINE, study=STUDY, series=uid(9, 300),
                    frame_of_reference=FRAME, image_series=uid(9, 200), slices=100)
    affine = np.diag([2.0, 2.0, 2.0, 1.0])
    affine[:3, 3] = (-34.0, -34.0, -39.0)  # voxel centres up to z = -1, faces to z = 0
    write_rt_dose(tmp_path / "RD.dcm", np.full((35, 35, 20), 10.0, np.float32), affine,
                  study=STUDY, series=uid(9, 301), frame_of_reference=FRAME)
    result = dvh(tmp_path / "RD.dcm", rs)
    roi = result.roi("SPHERE")
    assert roi.outside_share == pytest.approx(0.5, abs=0.01)
    assert roi.V(5.0) == pytest.approx(50.0, abs=1.0)
    assert roi.stats.mean == pytest.approx(5.0, rel=0.02)
    [warning] = result.warnings
    assert "of ROI 'SPHERE' lies outside the dose grid, read as 0 Gy" in warning
    assert warning.split(": warning: ")[1].startswith("50")


def test_another_frame_of_reference_is_a_warning_naming_both(tmp_path):
    from shadie_ti import dvh

    other = uid(9, 999)
    rd, rs = write_case(tmp_path, [sphere_roi(20.0, 2.0)], lambda x, y, z: 40.0 + z,
                        frame=other)
    [warning] = dvh(rd, rs).warnings
    assert other in warning and FRAME in warning and "frame of reference" in warning


@pytest.mark.parametrize("own_series", [False, True], ids=["one-series", "series-each"])
def test_a_dose_per_phase_gives_each_phase_and_the_spread(tmp_path, own_series):
    """Three RT Doses naming a respiratory phase, the dose 40 + z + 5 p Gy in phase p, as
    one series of three files or a series each (then beside a plan dose of 70 + z Gy):
    the phases in order, each phase's mean exactly 40 + 5 p, the spread over them, and
    the ROI's own numbers from the plan dose, or with none from the mean over the phases
    (45 Gy)."""
    from shadie_ti import dvh

    for p in (2, 0, 1):  # written out of order: the phase attribute orders them
        write_case(tmp_path, [sphere_roi(20.0, 2.0)],
                   lambda x, y, z, p=p: 40.0 + z + 5.0 * p, name=f"RD_{p}.dcm",
                   attributes={"NominalPercentageOfRespiratoryPhase": float(30 * p)},
                   instance=p + 1, series=310 + p if own_series else 302)
    if own_series:
        write_case(tmp_path, [sphere_roi(20.0, 2.0)], lambda x, y, z: 70.0 + z,
                   name="RD_plan.dcm", series=301)
    result = dvh(tmp_path)
    roi = result.roi("SPHERE")
    assert [ph.value for ph in roi.phases] == [0.0, 30.0, 60.0]
    for p, phase in enumerate(roi.phases):
        assert phase.stats.mean == pytest.approx(40.0 + 5 * p, rel=1e-4)
    assert roi.stats.mean == pytest.approx(70.0 if own_series else 45.0, rel=1e-4)
    assert not [w for w in result.warnings if "left out" in w], result.warnings
    blob = result.to_json()["rois"][0]
    assert blob["spread"]["mean"] == pytest.approx([40.0, 50.0], rel=1e-4)
    d95 = quantile(lambda d: cap(20.0, 20.0 - (d - 40.0)), 95, 20, 60, 4 / 3 * math.pi * 8000)
    assert blob["spread"]["D95"] == pytest.approx([d95, d95 + 10], rel=0.01)
    assert [ph["phase"] for ph in blob["phases"]] == [0.0, 30.0, 60.0]


def test_two_plan_doses_in_a_folder_are_an_error_naming_both(tmp_path):
    from shadie_ti import dvh

    write_case(tmp_path, [sphere_roi(20.0, 2.0)], lambda x, y, z: 40.0 + z, name="RD1.dcm",
               series=301)
    write_case(tmp_path, [sphere_roi(20.0, 2.0)], lambda x, y, z: 40.0 + z, name="RD2.dcm",
               series=303)
    with pytest.raises(DataError) as caught:
        dvh(tmp_path)
    text = str(caught.value)
    assert "\n" not in text and "RD1.dcm" in text and "RD2.dcm" in text
    assert "shadie dvh RD.dcm --structures RS.dcm" in text


def test_statistics_interpolate_the_cumulative_curve():
    """D_x and V_d on a histogram whose answer is known: a uniform share over [10, 20) Gy
    (a bin of 1 Gy each), so V(d) is linear and D_x = 20 - x / 10."""
    from shadie_ti.dose_volume.statistics import DoseStatistics

    counts = np.zeros(40)
    counts[10:20] = 1.0
    stats = DoseStatistics(counts, 1.0, dose_sum=150.0, minimum=10.0, maximum=20.0)
    assert stats.mean == 15.0
    for x in (98, 95, 50, 2, 0, 100):
        assert stats.D(x) == pytest.approx(20 - x / 10)
    for d in (10.0, 12.5, 15.0, 19.9):
        assert stats.V(d) == pytest.approx((20 - d) / 10)
    assert stats.V(25.0) == 0.0 and stats.V(0.0) == 1.0
    doses, cumulative, differential = stats.curve(2.0)
    assert doses[0] == 0 and cumulative[0] == 1.0 and differential.sum() == pytest.approx(1.0)


def test_an_roi_without_contours_is_left_out_with_a_warning(tmp_path):
    """Every ROI by default: one with no contours has no DVH, and the result says so (a
    structure a planning system left empty is never missing from the table unsaid)."""
    from shadie_ti import dvh

    empty = RoiSpec("Heart", "ORGAN", (1, 2, 3), contours=[])
    write_case(tmp_path, [sphere_roi(20.0, 2.0), empty], lambda x, y, z: 40.0 + z)
    result = dvh(tmp_path)
    assert [r.name for r in result.rois] == ["SPHERE"]
    assert any(w.endswith("ROI 'Heart' has no contours: it bounds no volume: no DVH")
               for w in result.warnings), result.warnings


def test_a_structure_set_per_phase(tmp_path):
    """An export per phase (a folder each, its own contours and dose, named out of order):
    each phase's DVH with its own structures, the phases in the order their doses'
    phase attribute gives, and as the ROI's own numbers the mean of the phases' DVHs. A
    sphere of 15 mm moving along z by 5 mm a phase in a dose of 40 + z Gy: each phase's
    mean is the dose at its centre (40, 45, 50 Gy); the mean DVH's mean is 45 Gy, and its
    D50 too (the three curves are one curve shifted, symmetric about their centres); an
    ROI drawn in two of the phases is a warning naming the third."""
    import json

    from shadie_ti import dvh
    from shadie_ti.cli import main

    def moved(radius, dz, name):
        return RoiSpec(name, "PTV", (255, 0, 0),
                       contours=[circle(math.sqrt(radius**2 - z**2), z + dz)
                                 for z in planes(-radius, radius, 1.0)])

    for folder, p in (("b", 2), ("a", 0), ("c", 1)):
        rois = [moved(15.0, 5.0 * p, "CTV")] + ([moved(6.0, 5.0 * p, "GTV")] if p < 2 else [])
        (tmp_path / folder).mkdir()
        write_case(tmp_path / folder, rois, lambda x, y, z: 40.0 + z,
                   attributes={"NominalPercentageOfRespiratoryPhase": float(30 * p)})
    result = dvh(tmp_path)
    roi = result.roi("CTV")
    assert [ph.value for ph in roi.phases] == [0.0, 30.0, 60.0]
    assert [ph.label for ph in roi.phases] == ["0 %", "30 %", "60 %"]
    for p, phase in enumerate(roi.phases):
        assert phase.stats.mean == pytest.approx(40.0 + 5 * p, rel=1e-3)
        assert phase.volume_cc == pytest.approx(4 / 3 * math.pi * 15**3 / 1000, rel=0.005)
    assert roi.stats.mean == pytest.approx(45.0, rel=1e-3)
    assert roi.D(50) == pytest.approx(45.0, rel=1e-3)
    assert roi.stats.minimum == pytest.approx(25.0, abs=0.5)  # phase 0's coldest point
    assert roi.stats.maximum == pytest.approx(65.0, abs=0.5)  # phase 60's hottest
    gtv = result.roi("GTV")
    assert [ph.value for ph in gtv.phases] == [0.0, 30.0]
    assert any("ROI 'GTV' is in 2 of the 3 phases' structure sets (not in: 60 %)" in w
               for w in result.warnings), result.warnings
    assert main(["dvh", str(tmp_path), "--json"]) == 0
    # the JSON: each phase's own volume beside its numbers
    blob = result.to_json()
    json.dumps(blob)
    assert blob["dose"]["phases"] == 3 and len(blob["dose"]["per_phase"]) == 3
    assert all("volume_cc" in ph for ph in blob["rois"][0]["phases"])
