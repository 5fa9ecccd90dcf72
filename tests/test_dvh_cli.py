"""`shadie dvh`: the JSON of SPEC.md ("Plan evaluation"), CSV, the plot, and every user
mistake as one line with exit status 1, on the sample planning export (a plan dose, a dose
per phase, a structure set and a plan)."""

from __future__ import annotations

import csv
import io
import json
import shutil

import numpy as np
import pytest

from shadie_ti.cli import main


@pytest.fixture(scope="module")
def export(sample_data):
    return sample_data / "thorax_export"


def run(capsys, *argv):
    status = main(["dvh", *map(str, argv)])
    out, err = capsys.readouterr()
    return status, out, err


def test_json_has_the_keys_of_the_spec_and_sensible_numbers(capsys, export):
    from shadie_ti.volumes4d import rtstruct

    status, out, err = run(capsys, export, "--json")
    assert status == 0
    blob = json.loads(out)
    assert set(blob) >= {"dose", "prescription_gy", "rois"}
    assert blob["prescription_gy"] == pytest.approx(60.0)  # the sample plan's
    structures = rtstruct.read(export / "RS.dcm")
    assert [r["name"] for r in blob["rois"]] == [r.name for r in structures.rois]
    for item, roi in zip(blob["rois"], structures.rois):
        assert set(item) >= {"number", "name", "colour", "volume_cc", "voxel_volume_cc", "min",
                             "mean", "max", "D", "V", "curve", "phases"}
        assert item["number"] == roi.number and tuple(item["colour"]) == roi.colour
        assert item["volume_cc"] == pytest.approx(rtstruct.contour_volume_cc(
            structures.with_contours(roi)), rel=1e-9)
        assert item["voxel_volume_cc"] == pytest.approx(item["volume_cc"], rel=0.01)
        assert set(item["D"]) == {"98", "95", "50", "2"} and "20" in item["V"]
        d = item["D"]
        assert item["min"] <= d["98"] <= d["95"] <= d["50"] <= d["2"] <= item["max"]
        assert item["min"] <= item["mean"] <= item["max"]
        curve = np.array(item["curve"]["volume_pct"])
        assert curve[0] == pytest.approx(100.0) and np.all(np.diff(curve) <= 1e-9)
        assert len(item["curve"]["dose_gy"]) == len(curve)
        assert len(item["phases"]) == 10
        assert {"phase", "min", "mean", "max", "D"} <= set(item["phases"][0])
        assert [p["phase"] for p in item["phases"]] == [10.0 * p for p in range(10)]
    itv = blob["rois"][[r["name"] for r in blob["rois"]].index("ITV")]
    assert 50 < itv["D"]["95"] <= 60.5 and itv["D_pct"]["95"] == pytest.approx(
        100 * itv["D"]["95"] / 60.0)
    # the spinal cord of the sample lies outside the dose grid: said on stderr
    assert "'SPINAL_CORD' lies outside the dose grid" in err


def test_csv_and_the_api_give_the_same_numbers(capsys, export):
    import shadie_ti

    status, out, _ = run(capsys, export / "RD.dcm", "--structures", export / "RS.dcm",
                         "--roi", "itv", "--roi", "GTV", "--csv", "--d", "95,2", "--v", "50")
    assert status == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert [r["name"] for r in rows] == ["ITV", "GTV"]  # RD.dcm alone: no phases
    api = shadie_ti.dvh(export / "RD.dcm", export / "RS.dcm", roi=["ITV", "GTV"])
    for row in rows:
        roi = api.roi(row["name"])
        assert float(row["D95_gy"]) == pytest.approx(roi.D(95), rel=1e-5)
        assert float(row["V50Gy_pct"]) == pytest.approx(roi.V(50), rel=1e-5)
        assert float(row["mean_gy"]) == pytest.approx(roi.stats.mean, rel=1e-5)


def test_plot_writes_a_png(capsys, export, tmp_path):
    from PIL import Image

    target = tmp_path / "dvh.png"
    status, out, _ = run(capsys, export, "--roi", "ITV", "--roi", "LUNGS", "--plot", target)
    assert status == 0 and "ITV" in out
    with Image.open(target) as image:
        assert image.format == "PNG" and image.size[0] >= 400
        pixels = np.asarray(image.convert("RGB"))
    # the ITV's colour (255, 128, 0 in the sample's RS) is drawn
    assert np.any(np.all(np.abs(pixels.astype(int) - [255, 128, 0]) < 30, axis=-1))


def test_a_notebook_shows_the_dvh(export):
    import shadie_ti

    result = shadie_ti.dvh(export / "RD.dcm", export / "RS.dcm", roi="ITV")
    assert result._repr_png_().startswith(b"\x89PNG")
    assert "<img" in result._repr_html_() and "ITV" in result._repr_html_()


@pytest.mark.parametrize("case", ["missing", "roi", "two_plan_doses", "no_structures"])
def test_mistakes_are_one_line_and_exit_1(capsys, export, tmp_path, case):
    if case == "missing":
        argv, words = [tmp_path / "nowhere"], "no such file or folder"
    elif case == "roi":
        argv, words = [export, "--roi", "NOPE"], "no ROI 'NOPE'"
    elif case == "two_plan_doses":
        for name in ("RD.dcm", "RS.dcm"):
            shutil.copy(export / name, tmp_path / name)
        shutil.copy(export / "RD.dcm", tmp_path / "RD_copy.dcm")
        argv, words = [tmp_path], "2 plan doses here"
    else:
        shutil.copy(export / "RD.dcm", tmp_path / "RD.dcm")
        argv, words = [tmp_path / "RD.dcm"], "no RT Structure Set"
    status, out, err = run(capsys, *argv)
    assert status == 1 and out == ""
    assert len(err.strip().splitlines()) == 1 and words in err and ": error: " in err
    assert "Traceback" not in err
