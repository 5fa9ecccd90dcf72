"""Our DVH against an independent implementation, dicompyler-core 0.5.6, on a real-format
export written with the project's writers (a CT series, an RT Structure Set contoured
from masks slice by slice, an RT Dose of four crossing beams on a 2.5 mm grid:
`benchmarks.dvh`, small).

dicompyler reads the dose at the dose grid's points in each contour's plane whose
centres lie inside the contours, each point a pixel times the plane step (its default;
its `interpolation_resolution` is not used: in 0.5.6 it shifts the dose by about half a
dose pixel, a linear dose x + 100 Gy on 4 mm pixels read 100.94 Gy as the mean of a disc
centred at x = 3 mm); ours samples runs exact along a row, rows of at most 1 mm, the slab
in layers (docs/data.md, "Plan evaluation"). So:

- volumes within 1 % for ROIs of 100 cc or more, 6 % below: the peer counts 2.5 mm
  pixels, whose count for an outline of a few centimetres moves by several pixels as the
  grid shifts against it (a cord of 7 mm radius is 24 pixels a plane);
- mean and D95 within 1 % of the prescription (60 Gy);
- the maximum within 1 % of the prescription for ROIs of 100 cc or more; for smaller ones
  ours may be higher, not lower: ours samples within a fraction of a millimetre of the
  outline, the peer's points are up to a pixel inside it, and the oesophagus lies in
  the beams' penumbra, up to 1.2 Gy/mm there (measured: 2.19 against 0.45 Gy).

ROIs the beams do not reach (the cord) read 0 in both.
"""

import pytest

pytest.importorskip("dicompylercore")

PRESCRIPTION = 60.0


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    from benchmarks.dvh import SMALL, write_export

    return write_export(tmp_path_factory.mktemp("peer_export"), SMALL)


def test_ours_and_dicompyler_core_agree_roi_by_roi(export):
    from benchmarks.dicompyler_peer import peer_dvh, roi_numbers
    from shadie_ti import dvh

    rs, rd = export / "RS.dcm", export / "RD.dcm"
    ours = dvh(rd, rs)
    numbers = roi_numbers(rs)
    assert sorted(numbers) == sorted(r.name for r in ours.rois)
    tolerance = 0.01 * PRESCRIPTION
    for r in ours.rois:
        peer = peer_dvh(rs, rd, numbers[r.name])
        large = peer["volume_cc"] >= 100
        assert r.volume_cc == pytest.approx(peer["volume_cc"], rel=0.01 if large else 0.06), \
            r.name
        assert r.stats.mean == pytest.approx(peer["mean"], abs=tolerance), r.name
        assert r.D(95) == pytest.approx(peer["D"]["95"], abs=tolerance), r.name
        if large:
            assert r.stats.maximum == pytest.approx(peer["max"], abs=tolerance), r.name
        else:
            assert r.stats.maximum >= peer["max"] - tolerance, r.name
    ptv = ours.roi("PTV")
    assert ptv.stats.mean > 50  # the beams cross on the PTV: not a test of zeros
