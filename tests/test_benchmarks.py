"""The Table 1 suite runs, at a tiny size, and its contenders agree on the images.

No timing is asserted here (timings belong in benchmarks/results, measured side by
side); what is checked is that every row is there, every file is written, and the
renderers being compared compute the same pictures: Shadie-Ti's MIP against the
naive Taichi kernel and NumPy/SciPy, its compositing against the naive kernel, and
both against VTK on average (VTK's image is 8-bit and its box half a voxel smaller).
"""

from __future__ import annotations

import csv

import pytest

from benchmarks import table1


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bench")
    docs = folder / "benchmarks.md"
    docs.write_text(f"# Benchmarks\n\n{table1.MARK_BEGIN}\nold\n{table1.MARK_END}\nkept\n")
    # without the Table 1 column of samples evaluated: a second compile of each shader
    # (counting is tested with the equal-work rows here, and in test_skipping.py)
    status = table1.main(["--size", "20", "--volume", "20", "--frames", "2", "--rounds", "1",
                          "--no-counts", "--data", str(folder / "data"), "--small-data",
                          "--out", str(folder / "out"), "--update-docs", str(docs)])
    assert status == 0
    with (folder / "out" / "table1.csv").open() as f:
        rows = list(csv.DictReader(f))
    return folder, rows, docs.read_text()


def test_every_table1_example_is_measured_beside_the_paper(results):
    _, rows, _ = results
    table = [r for r in rows if r["section"] == "table1"]
    assert [r["name"] for r in table] == [name for name, _, _ in table1.TABLE1]
    for row in table:
        assert float(row["median_s"]) > 0 and float(row["fps"]) > 0
        assert float(row["paper_c1060_s"]) > 0
        assert "x" in row["data"] and "voxel" in row["step"]
        assert row["evaluated_fraction"] == ""  # --no-counts
    equal = [r for r in rows if r["section"] == "equal" and r["contender"] == "Shadie-Ti"]
    fractions = [float(r["evaluated_fraction"]) for r in equal]
    assert len(fractions) == 2 and all(0 <= f <= 1 for f in fractions) and max(fractions) > 0


def test_equal_work_has_every_contender(results):
    _, rows, _ = results
    equal = {(r["name"], r["contender"]) for r in rows if r["section"] == "equal"}
    for kind in ("MIP", "composite"):
        for contender in ("VTK", "naive Taichi", "Shadie-Ti", "Shadie-Ti, no skipping",
                          "Shadie-Ti, yaw 30 pitch 15"):
            assert (kind, contender) in equal
    assert ("MIP", "NumPy/SciPy map_coordinates") in equal
    vtk = [r for r in rows if r["section"] == "equal" and r["contender"] == "VTK"]
    assert all(float(r["ratio_to_vtk"]) == 1.0 for r in vtk)


def test_the_contenders_render_the_same_images(results):
    _, rows, _ = results
    found = {r["name"]: float(r["difference"]) for r in rows if r["section"] == "agreement"}
    assert found["MIP: Shadie-Ti vs naive Taichi"] < 2e-3
    assert found["MIP: Shadie-Ti vs NumPy"] < 1e-4
    assert found["composite: Shadie-Ti vs naive Taichi"] < 2e-3
    assert found["MIP: Shadie-Ti vs VTK (mean)"] < 0.05
    assert found["composite: Shadie-Ti vs VTK (mean)"] < 0.05


def test_the_suite_writes_its_files_and_the_docs_section(results):
    folder, _, docs = results
    for name in ("table1.md", "table1.csv", "table1.png"):
        assert (folder / "out" / name).stat().st_size > 0
    assert (folder / "out" / "table1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "old" not in docs and "kept" in docs and "| MIP |" in docs


def test_the_targets_verdicts_are_computed_from_the_run(results):
    """The targets table is the run's own (docs/benchmarks.md types no verdict): a MIP at
    0.70x VTK's time is 1.4 times faster, not the 2x the target asks; 0.38x meets it."""
    _, _, docs = results
    assert "**Against the targets**" in docs and "| generated MIP at most 0.8x" in docs
    assert "every Table 1 example at 60 fps on CUDA | not measured: arch cpu | - |" in docs

    def rows(mip_vs_vtk: float, turned: float):
        made = [table1.Row("equal", "MIP", "Shadie-Ti", times=[1.0],
                           ratios={"VTK": [mip_vs_vtk, mip_vs_vtk + 0.02],
                                   "naive Taichi": [0.5, 0.6]}),
                table1.Row("equal", "MIP", "Shadie-Ti, yaw 30 pitch 15", times=[turned]),
                table1.Row("table1", "MIP", "shaders/mip.py", times=[0.66], paper=0.24)]
        return {target: verdict for target, _, verdict in table1.targets(made, 512, "cpu")}

    slow = rows(0.70, 1.6)
    assert slow["MIP at least 2x faster than VTK"] == "not met"
    assert slow["MIP off the axis (yaw 30, pitch 15) within 1.5x of the axis view"] == \
        "not met"
    assert slow["generated MIP at most 0.8x the naive kernel's time"] == "met"
    assert slow["`shaders/mip.py` (cubic) at 512x512 under 1 s a frame"] == "met"
    fast = rows(0.38, 1.2)
    assert fast["MIP at least 2x faster than VTK"] == "met"
    assert fast["MIP off the axis (yaw 30, pitch 15) within 1.5x of the axis view"] == "met"
    assert "compositing at least 1.5x faster than VTK" not in fast  # no such rows: left out


def test_movie_benchmark_runs_and_writes_its_table(results):
    """benchmarks/movies.py at a tiny size, on the small sample data the suite wrote."""
    from benchmarks import movies

    folder, _, _ = results
    out = folder / "movies.md"
    assert movies.main(["--size", "16", "--frames", "2", "--rounds", "1", "--data",
                        str(folder / "data"), "--output", str(out)]) == 0
    text = out.read_text()
    for words in ("serial", "`--workers 2`", "overhead per frame", "start-up"):
        assert words in text


def test_clinical4d_smoke(tmp_path):
    """benchmarks/clinical4d.py on a tiny case: the DICOM series it writes reads as 4D
    with its temporal positions, SimpleITK reads the same files, the subprocess measures,
    and the report has every figure (no time is asserted)."""
    import numpy as np

    from benchmarks import clinical4d
    from shadie_ti.volumes4d import read_dataset

    case = clinical4d.write_case(tmp_path / "case", 2, 20, 8)
    ct = read_dataset(case.ct, "data4d", {"dtype": "int16"})
    assert (ct.frames, ct.grid_shape, ct.values.dtype) == (2, (20, 20, 8), np.int16)
    np.testing.assert_array_equal(ct.values[1], clinical4d.synthetic_ct((20, 20, 8), 1, 2))
    assert ct.frame_times == (0.0, 0.4)
    times = clinical4d.load_times(case, rounds=1)
    assert list(times) == list(clinical4d.LOADS) and all(len(t) == 1 for t in times.values())
    measured = clinical4d.measure_in_subprocess(case.datasets(), case.datasets(), 8, 1)
    assert measured["stored_bytes"] == 2 * 24 * 24 * 12 * 4 + 2 * 9 * 9 * 8 * 4
    measured.update(width=8, data_peak=measured["stored_bytes"],
                    data_stored=measured["stored_bytes"])
    text = clinical4d.report(case, times, measured, "python -m benchmarks.clinical4d")
    assert measured["playback_fps"] > 0
    for figure in ("SimpleITK ImageSeriesReader", "into the renderer", "x stored",
                   "first frame at 8x8",
                   "next frames", "16 files", "viewer playing the cycle"):
        assert figure in text
