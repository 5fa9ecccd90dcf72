"""Transfer functions declared in the shader (`tf_param`, shadie_ti/transfer.py): tables
against an independent NumPy interpolation, renders against the same table baked into a
`data1d_rgba` file (bit for bit, skipping on), no recompile across points, the CLI's
`--set tf=FILE.json` as the API's, and the front end's diagnostics."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import shadie_ti
from shadie_ti.ast_types import CompileError
from shadie_ti.ast_types.builtins import TF_PRESETS
from shadie_ti.pipeline import compile as compile_shader
from shadie_ti.transfer import PRESETS, TransferFunction, preset, transfer_function

ROOT = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(23)

SHADER = """\
vol = data3d('vol.npy')
tf = tf_param('{source}', -100, 300, 'F')
steps = length(E - S) / 0.02
result = float3(0)
see = 1.0
for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    v = linear_query_3d(vol, P)
    if v < -50:
        continue
    rgba = {query}
    result += see * rgba.a * rgba.rgb
    see *= 1 - rgba.a
return result
"""
BY_VALUE = "linear_query_1d_rgba(tf, v)"
#: the same query on a table file: its position in [0, 1] written out
BY_POSITION = "linear_query_1d_rgba(tf, (v + 100.0) / 400.0)"


def oracle_table(points, lo, hi, size=256):
    """Each channel interpolated at the cell centres, held beyond the ends (NumPy)."""
    points = np.asarray(points, np.float64)
    at = lo + (np.arange(size) + 0.5) * (hi - lo) / size
    return np.stack([np.interp(at, points[:, 0], points[:, c]) for c in range(1, 5)],
                    axis=1).astype(np.float32)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tf")
    volume = np.zeros((20, 18, 16), np.float32) - 100
    volume[4:16, 3:15, 2:14] = RNG.uniform(-60, 300, (12, 12, 12))
    np.save(folder / "vol.npy", volume)
    (folder / "declared.py").write_text(SHADER.format(source="ct_soft_tissue", query=BY_VALUE))
    (folder / "baked.py").write_text(
        SHADER.format(source="x", query=BY_POSITION).replace(
            "tf = tf_param('x', -100, 300, 'F')", "tf = data1d_rgba('table.npy')"))
    return folder


def test_presets_are_the_front_ends_and_their_tables_interpolate_the_points():
    assert tuple(PRESETS) == TF_PRESETS
    for name, (points, relative) in PRESETS.items():
        lo, hi = (0.0, 70.0) if relative else (-1000.0, 2000.0)
        tf = preset(name, lo, hi)
        want = [(lo + p[0] * (hi - lo), *p[1:]) for p in points] if relative else points
        np.testing.assert_allclose(tf.table(), oracle_table(want, lo, hi), atol=1e-7)
        assert tf.table().shape == (256, 4) and tf.table().dtype == np.float32


def test_sources_json_png_npy_and_points(tmp_path):
    points = [[-50, 0.1, 0.2, 0.3, 0.0], [100, 0.9, 0.5, 0.1, 0.4], [250, 1, 1, 1, 0.8]]
    tf = transfer_function(points, -100, 300)
    np.testing.assert_allclose(tf.table(), oracle_table(points, -100, 300), atol=1e-7)
    saved = tf.save_json(tmp_path / "tf.json")
    assert json.loads(saved.read_text())["points"] == points
    assert transfer_function(str(saved), -100, 300) == tf
    np.save(tmp_path / "t.npy", tf.table())
    np.testing.assert_array_equal(transfer_function(tmp_path / "t.npy", -100, 300).table(),
                                  tf.table())  # a table's own cell centres: the same table
    tf.save_png(tmp_path / "t.png")
    png = np.asarray(Image.open(tmp_path / "t.png").convert("RGBA"), np.float64)[0] / 255
    np.testing.assert_allclose(png, tf.table(), atol=0.5 / 255 + 1e-6)
    np.testing.assert_allclose(transfer_function(tmp_path / "t.png", -100, 300).table(),
                               tf.table(), atol=0.5 / 255 + 1e-6)
    for bad, words in [("nothing", "no transfer-function preset"),
                       ([[0, 2, 0, 0, 0]], "lie in [0, 1]"),
                       ([[0, 1, 1]], "five finite numbers"),
                       ([[5, 0, 0, 0, 0], [1, 0, 0, 0, 0]], None),  # sorted, so fine
                       (tmp_path / "missing.json", "cannot read")]:
        if words is None:
            assert transfer_function(bad, -100, 300).points[0][0] == 1.0
            continue
        with pytest.raises(ValueError) as info:
            transfer_function(bad, -100, 300)
        assert words in str(info.value)
    with pytest.raises(ValueError, match="lo < hi"):
        TransferFunction(1.0, 1.0, ((0.0, 1.0, 0.0, 0.0, 0.0),))


def test_a_render_equals_the_same_table_baked_into_a_file(folder):
    """Points given as a parameter, or declared, render what a data1d_rgba table file
    of the same table renders, bit for bit; changing them never recompiles."""
    declared = shadie_ti.load(folder / "declared.py")
    views = [{"yaw": 20, "pitch": 10}, {"view": "z"}]
    default = preset("ct_soft_tissue", -100, 300)
    points = [[-100, 0, 0, 0, 0], [0, 1, 0.2, 0.1, 0.3], [150, 0.2, 1, 0.4, 0.9],
              [300, 1, 1, 1, 1]]
    declared.render(24, 20)
    count = declared.compile_count
    for given, tf in [(None, default), (points, transfer_function(points, -100, 300)),
                      ("ct_bone", preset("ct_bone", -100, 300)), (None, default)]:
        np.save(folder / "table.npy", tf.table())
        baked = shadie_ti.load(folder / "baked.py")
        for view in views:
            params = {} if given is None else {"tf": given}
            got = declared.render(24, 20, params=params, **view)
            assert got.rgba[..., :3].max() > 0.05  # something is seen
            np.testing.assert_array_equal(got.rgba, baked.render(24, 20, **view).rgba)
            assert got.metadata["transfer_functions"]["tf"] == tf.to_json()
        baked.close()
    assert declared.compile_count == count
    with pytest.raises(ValueError, match="'tf' is a transfer function"):
        declared.set_data("tf", np.zeros((4, 4), np.float32))


def test_skipping_stays_exact_with_other_points(folder):
    skipped = shadie_ti.load(folder / "declared.py")
    plain = shadie_ti.load(folder / "declared.py", skip=False)
    assert skipped.skipping and not plain.skipping
    for given in (None, "ct_vessels", [[-100, 1, 1, 1, 1], [300, 0, 0, 0, 0.2]]):
        params = {} if given is None else {"tf": given}
        np.testing.assert_array_equal(skipped.render(20, 20, yaw=35, params=params).rgba,
                                      plain.render(20, 20, yaw=35, params=params).rgba)


def test_shadie_render_with_set_tf_file_is_the_api_render(folder, tmp_path):
    points = [[-100, 0, 0, 0, 0], [50, 0.9, 0.3, 0.2, 0.5], [300, 1, 1, 0.8, 1]]
    tf = transfer_function(points, -100, 300)
    path = tf.save_json(tmp_path / "points.json")
    out = tmp_path / "cli.png"
    done = subprocess.run([sys.executable, "-m", "shadie_ti.cli", "render",
                           str(folder / "declared.py"), "-o", str(out), "--size", "24x20",
                           "--yaw", "20", "--set", f"tf={path}"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    api = shadie_ti.load(folder / "declared.py").render(24, 20, yaw=20,
                                                         params={"tf": str(path)})
    api.save(tmp_path / "api.png")
    np.testing.assert_array_equal(np.asarray(Image.open(out)),
                                  np.asarray(Image.open(tmp_path / "api.png")))


@pytest.mark.parametrize("line, code, words", [
    ("tf = tf_param('ct_bone', 2000, -1000)", "tf-param", "lo < hi"),
    ("tf = tf_param('bones', 0, 1)", "tf-param", "no transfer-function preset"),
    ("tf = tf_param('ct_bone', 0)", "decl-args", "needs hi"),
    ("tf = tf_param(3, 0, 1)", "decl-args", "source of tf_param"),
    ("tf = tf_param('ct_bone', 0, 'x')", "decl-args", "hi of tf_param must be a number"),
    ("tf = tf_param('ct_bone', 0, 1, 'FF')", "decl-key", "one character"),
])
def test_front_end_diagnostics(line, code, words):
    with pytest.raises(CompileError) as info:
        compile_shader("s.py", source=line + "\nreturn linear_query_1d_rgba(tf, 0.5)\n")
    [diagnostic] = info.value.diagnostics
    assert diagnostic.code == code and words in diagnostic.message
    assert diagnostic.span.line == 1


def test_a_transfer_function_is_a_1d_rgba_dataset_to_the_type_checker():
    ok = compile_shader("s.py", source="tf = tf_param('mr', 0, 10)\n"
                                       "return linear_query_1d_rgba(tf, 5).rgb\n")
    assert str(ok.typed.result) == "float3"
    with pytest.raises(CompileError) as info:
        compile_shader("s.py", source="tf = tf_param('mr', 0, 10)\nreturn tf\n")
    assert info.value.diagnostics[0].code == "data-value"
