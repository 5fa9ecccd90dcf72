"""The viewer's transfer-function editor (ui/transfer_editor.py), driven by `Input`s as the
window would send them: a drag moves a point (value across, opacity up), a click adds one,
a right-click removes one, the panel's colour and presets apply; the view then equals
`Shader.render` with those points, with no recompile; Return saves the points (JSON and
PNG) and prints a `shadie render` command that makes the same picture. The same in a real
window under Xvfb is in test_viewer_window.py."""

from __future__ import annotations

import json
import shlex

import numpy as np
import pytest
from PIL import Image

import shadie_ti
from shadie_ti.transfer import preset, transfer_function
from shadie_ti.ui.transfer_editor import BINS, STRIP, TransferEditor, histogram
from shadie_ti.ui.viewer import Input, Viewer

SIZE = (64, 48)
SHADER = """\
vol = data3d('vol.npy')
tf = tf_param('mr', 0, 2, 'F')
result = float3(0)
see = 1.0
for t in linspace(0.0, 1.0, 40):
    v = linear_query_3d(vol, (1 - t) * S + t * E)
    rgba = linear_query_1d_rgba(tf, v)
    result += see * 0.1 * rgba.a * rgba.rgb
    see *= 1 - 0.1 * rgba.a
return result
"""


@pytest.fixture
def viewer(tmp_path):
    rng = np.random.default_rng(4)
    volume = np.zeros((20, 18, 16), np.float32)
    volume[4:16, 3:15, 2:14] = rng.random((12, 12, 12)) * 2
    np.save(tmp_path / "vol.npy", volume)
    (tmp_path / "view.py").write_text(SHADER)
    viewer = Viewer(tmp_path / "view.py", size=SIZE, log=lambda line: None)
    yield viewer
    viewer.shader.close()


def done(viewer: Viewer, inp: Input) -> np.ndarray:
    shown = viewer.step(inp)
    for i in range(100):
        if shown.state == "done":
            break
        shown = viewer.step(Input(SIZE, inp.cursor, now=inp.now + 0.01 * (i + 1)))
    return shown.image


def at(editor: TransferEditor, value: float, opacity: float) -> tuple[float, float]:
    return editor.to_view(value, opacity)


def test_a_drag_moves_a_point_and_the_view_follows_without_a_recompile(viewer):
    editor = viewer.editor
    assert editor is not None and editor.tf == preset("mr", 0, 2)
    before = done(viewer, Input(SIZE, (0.5, 0.5), now=1.0))
    count = viewer.shader.compile_count
    value, *_, opacity = editor.tf.points[2]  # (1.0, ..., 0.3)
    start = at(editor, value, opacity)
    viewer.step(Input(SIZE, start, now=2.0))  # the cursor over the point
    viewer.step(Input(SIZE, start, frozenset({"LMB"}), now=2.1))
    target = at(editor, 1.3, 0.8)
    viewer.step(Input(SIZE, target, frozenset({"LMB"}), now=2.2))
    after = done(viewer, Input(SIZE, target, now=2.3))  # released
    tf = viewer.transfer["tf"]
    assert len(tf.points) == 4  # moved, not added
    assert tf.points[2][0] == pytest.approx(1.3, abs=1e-9)
    assert tf.points[2][4] == pytest.approx(0.8, abs=1e-9)
    assert not np.array_equal(before, after)
    want = viewer.shader.render(*SIZE, **viewer.camera.render_kwargs(), params={"tf": tf})
    np.testing.assert_array_equal(after, want.rgba)
    assert viewer.shader.compile_count == count
    # the camera did not turn: the drag was the editor's
    assert viewer.camera == viewer.home


def test_click_adds_right_click_removes_colour_and_presets_apply(viewer):
    editor = viewer.editor
    where = at(editor, 1.6, 0.5)
    for held, now in ((frozenset(), 1.0), (frozenset({"LMB"}), 1.1), (frozenset(), 1.2)):
        viewer.step(Input(SIZE, where, held, now=now))
    points = viewer.transfer["tf"].points
    assert len(points) == 5
    added = next(p for p in points if p[0] == pytest.approx(1.6))
    assert added[4] == pytest.approx(0.5)
    # its colour: the curve's at that value (between 1.0 -> 0.7 and 2.0 -> 1.0 grey)
    assert added[1:4] == pytest.approx((0.88, 0.88, 0.88))
    viewer.step(Input(SIZE, where, now=1.3, widgets={"@tf_colour": (1.0, 0.0, 0.25)}))
    coloured = next(p for p in viewer.transfer["tf"].points if p[0] == pytest.approx(1.6))
    assert coloured[1:4] == (1.0, 0.0, 0.25)
    for held, now in ((frozenset(), 1.4), (frozenset({"RMB"}), 1.5), (frozenset(), 1.6)):
        viewer.step(Input(SIZE, where, held, now=now))
    assert len(viewer.transfer["tf"].points) == 4
    viewer.step(Input(SIZE, where, now=1.7, widgets={"@tf_preset": "ct_bone"}))
    assert viewer.transfer["tf"] == preset("ct_bone", 0, 2)
    # its key hides the strip: a drag there turns the camera again
    viewer.step(Input(SIZE, where, keys=("f",), now=1.8))
    assert not viewer.editor.visible
    viewer.step(Input(SIZE, where, frozenset({"LMB"}), now=1.9))
    viewer.step(Input(SIZE, (where[0] + 0.2, where[1]), frozenset({"LMB"}), now=2.0))
    assert viewer.camera != viewer.home


def test_return_saves_the_points_and_the_command_reproduces_the_picture(viewer):
    editor = viewer.editor
    start = at(editor, *editor.tf.points[1][0:1], editor.tf.points[1][4])
    viewer.step(Input(SIZE, start, now=1.0))
    viewer.step(Input(SIZE, start, frozenset({"LMB"}), now=1.1))
    viewer.step(Input(SIZE, at(editor, 0.6, 0.9), frozenset({"LMB"}), now=1.2))
    viewer.step(Input(SIZE, at(editor, 0.6, 0.9), now=1.3))
    out = viewer.save()
    saved = out.with_name(f"{out.stem}-tf.json")
    assert json.loads(saved.read_text())["points"] == [list(p) for p in viewer.transfer["tf"]
                                                       .points]
    table = np.asarray(Image.open(out.with_name(f"{out.stem}-tf.png")).convert("RGBA"))
    np.testing.assert_allclose(table[0] / 255, viewer.transfer["tf"].table(), atol=0.5 / 255)
    command = viewer.saved[-1][1]
    assert f"--set=tf={saved}" in shlex.split(command)
    # the command's settings, through the API: the saved picture
    args = dict(a.removeprefix("--").split("=", 1) for a in shlex.split(command)
                if a.startswith("--") and "=" in a)
    width, height = (int(v) for v in args["size"].split("x"))
    frame = shadie_ti.load(viewer.path).render(
        width, height, yaw=float(args["yaw"]), pitch=float(args["pitch"]),
        distance=float(args["distance"]), fov=float(args["fov"]),
        pan=tuple(float(v) for v in args["pan"].split(",")), time=float(args["time"]),
        params={"tf": args["set"].split("=", 1)[1]})
    frame.save(out.with_name("again.png"))
    np.testing.assert_array_equal(np.asarray(Image.open(out)),
                                  np.asarray(Image.open(out.with_name("again.png"))))


def test_the_histogram_is_numpys_over_the_range():
    values = np.random.default_rng(1).normal(1.0, 0.4, 5000).astype(np.float32)
    counts = histogram(values, 0.0, 2.0, bins=20)
    want, _ = np.histogram(values, bins=20, range=(0.0, 2.0))
    assert counts == list(want)
    editor = TransferEditor("tf", transfer_function("mr", 0, 2), counts)
    geometry = editor.geometry()
    x0, y0, x1, y1 = STRIP
    assert all(x0 <= x <= x1 and y0 <= y <= y1 for x, y in geometry.histogram)
    tallest = max(range(20), key=lambda i: counts[i])
    assert geometry.histogram[2 * tallest + 1][1] == pytest.approx(y0 + 0.9 * (y1 - y0))


def test_the_strip_shows_the_histogram_of_the_data_as_read(viewer):
    """The viewer's histogram is NumPy's of the volume's own voxels, not of the array as
    stored (its edge copies counted the faces twice). It is made once the first picture
    shows, not before it (the sample's ten phases took 0.5-1 s)."""
    assert viewer.editor.counts is None
    shown = viewer.step(Input(SIZE, (0.5, 0.5), now=1.0))
    assert shown.image is not None and viewer.editor.counts is None  # shown first
    viewer.step(Input(SIZE, (0.5, 0.5), now=1.1))
    volume = np.load(viewer.path.parent / "vol.npy")
    want, _ = np.histogram(volume, bins=len(viewer.editor.counts), range=(0.0, 2.0))
    assert viewer.editor.counts == list(want)


@pytest.mark.parametrize("shape, view", [
    ((300, 200, 80), (slice(None), slice(None), slice(None))),   # contiguous, 4.8 M
    ((3, 260, 120, 90), (slice(None), slice(2, -2), slice(1, -3), slice(2, -2))),  # a view
])
def test_a_large_volumes_histogram_is_of_every_step_th_value(shape, view):
    """Over 2 million values, every step-th value in C order (an oracle: NumPy's flat
    copy, strided), whether the values are a contiguous array or a view of the padded
    one."""
    values = np.random.default_rng(5).normal(size=shape).astype(np.float32)[view]
    values[(0,) * values.ndim] = np.nan
    flat = np.ascontiguousarray(values).reshape(-1)
    picked = flat[::flat.size // 2_000_000]
    want, _ = np.histogram(picked[np.isfinite(picked)], bins=BINS, range=(-2.0, 2.0))
    assert histogram(values, -2.0, 2.0) == list(want)
