"""The viewer's frame step, in process, with synthetic input (no window).

`Viewer.step(Input)` is everything the window does but drawing: drags, keys, the
panel's values, the clock, reloads and bounded rendering. Checked here against
the camera math (shadie_ti/ui/camera.py), the parameter steps (controls.py),
`Shader.render` (progressive frames converge to exactly its image) and `shadie
render` (the saved view equals the file the printed command writes). The real
window is tested in test_viewer_window.py.
"""

from __future__ import annotations

import math
import os
import shlex
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

import shadie_ti
from shadie_ti import cli
from shadie_ti.ui.camera import ORBIT_DEGREES, PITCH_LIMIT, ZOOM_RATE
from shadie_ti.ui.controls import Values
from shadie_ti.ui.progressive import MOVING_BUDGET, Progressive
from shadie_ti.ui.viewer import Input, Viewer

SIZE = (48, 40)
SHADER = """\
vol = data3d('vol.npy')
thr = float_param(0.5, 0, 2, 'T')
gain = int_param(3, 1, 5, 'G')
flip = bool_param(False, 'F')
tint = float3_param(1, 0.5, 0.25, min=0, max=1)
m = 0.0
for t in linspace(0.0, 1.0, 40):
    m = max(m, linear_query_3d(vol, (1 - t) * S + t * E))
v = clamp(m - thr, 0, 2) * gain * (0.5 + 0.5 * sin(T))
if flip:
    v = 2 - v
return tint * v
"""


def write_shader(folder):
    rng = np.random.default_rng(5)
    np.save(folder / "vol.npy", rng.random((20, 18, 16)).astype(np.float32) * 2)
    (folder / "view.py").write_text(SHADER)
    return folder


@pytest.fixture
def folder(tmp_path):
    return write_shader(tmp_path)


@pytest.fixture(scope="module")
def shared(tmp_path_factory):
    """One viewer for the tests that leave its file alone (a load compiles the kernel)."""
    v = Viewer(write_shader(tmp_path_factory.mktemp("viewer")) / "view.py", size=SIZE,
               log=lambda line: None)
    yield v
    v.shader.close()


@pytest.fixture
def viewer(shared):
    """The shared viewer, as it starts: camera, values, time, drags and renders reset."""
    shared.camera = shared.home
    shared.values = Values(shared.shader.params, shared.shader.param_values())
    shared.time, shared.speed, shared.playing = 0.0, 1.0, False
    shared.drag, shared.drag_buttons, shared.panel = None, frozenset(), (0.0, 0.0, 0.0, 0.0)
    shared.progressive = Progressive(1)
    shared._last_now = None
    return shared


@pytest.fixture
def own_viewer(folder):
    """A viewer of its own, for the tests that edit or save beside its file."""
    v = Viewer(folder / "view.py", size=SIZE, log=lambda line: None)
    yield v
    v.shader.close()


def run_until_done(viewer, inp: Input, limit: int = 200):
    """Step with `inp` (its keys and widget changes once) until the view is refined."""
    shown = viewer.step(inp)
    still = Input(inp.size, inp.cursor, inp.held, now=inp.now)
    for _ in range(limit):
        if shown.state == "done":
            return shown
        shown = viewer.step(still)
    raise AssertionError("the view never finished refining")


def test_left_drag_orbits_right_drag_zooms_shift_drag_pans(viewer):
    home = viewer.camera
    viewer.step(Input(SIZE, (0.6, 0.5), frozenset({"LMB"}), now=1.0))
    viewer.step(Input(SIZE, (0.85, 0.6), frozenset({"LMB"}), now=1.1))
    assert viewer.camera.yaw == pytest.approx((home.yaw - 0.25 * ORBIT_DEGREES) % 360)
    assert viewer.camera.pitch == pytest.approx(home.pitch - 0.1 * ORBIT_DEGREES)
    viewer.step(Input(SIZE, (0.85, 0.6), now=1.2))  # released
    assert viewer.drag is None
    turned = viewer.camera
    viewer.step(Input(SIZE, (0.7, 0.5), frozenset({"RMB"}), now=1.3))
    viewer.step(Input(SIZE, (0.7, 0.7), frozenset({"RMB"}), now=1.4))
    assert viewer.camera.distance == pytest.approx(turned.distance * math.exp(-ZOOM_RATE * 0.2))
    viewer.step(Input(SIZE, (0.7, 0.7), now=1.5))
    zoomed = viewer.camera
    viewer.step(Input(SIZE, (0.6, 0.5), frozenset({"LMB", "Shift"}), now=1.6))
    viewer.step(Input(SIZE, (0.7, 0.5), frozenset({"LMB", "Shift"}), now=1.7))
    height = 2 * zoomed.distance * math.tan(math.radians(zoomed.fov) / 2)
    assert viewer.camera.pan[0] == pytest.approx(-0.1 * height * SIZE[0] / SIZE[1])
    assert (viewer.camera.yaw, viewer.camera.distance) == (zoomed.yaw, zoomed.distance)
    viewer.step(Input(SIZE, (0.7, 0.5), now=1.8))
    viewer.step(Input(SIZE, keys=("BackSpace",), now=1.9))
    assert viewer.camera == viewer.home


def test_pitch_stays_within_its_limit(viewer):
    viewer.step(Input(SIZE, (0.6, 0.0), frozenset({"LMB"}), now=1.0))
    viewer.step(Input(SIZE, (0.6, 1.0), frozenset({"LMB"}), now=1.1))
    assert viewer.camera.pitch == -PITCH_LIMIT


def test_a_drag_that_starts_on_the_panel_moves_no_camera(viewer):
    viewer.panel = (0.0, 0.0, 0.4, 0.5)  # what the window reports: x, y from the top, w, h
    viewer.step(Input(SIZE, (0.2, 0.8), frozenset({"LMB"}), now=1.0))  # y up: near the top
    viewer.step(Input(SIZE, (0.9, 0.1), frozenset({"LMB"}), now=1.1))
    assert viewer.camera == viewer.home and viewer.drag is None


def test_keys_select_step_and_clamp_parameters(viewer):
    values = viewer.values.values
    viewer.step(Input(SIZE, keys=("t", "Up", "Up", "Left"), now=1.0))
    assert viewer.values.controls[viewer.values.selected].label == "thr"
    assert values["thr"] == pytest.approx(0.5 + 2 * 2 / 100 - 2 / 1000)
    viewer.step(Input(SIZE, keys=("g",) + ("Up",) * 5, now=1.1))
    assert values["gain"] == 5  # clamped to its range
    viewer.step(Input(SIZE, keys=("f", "Down"), now=1.2))
    assert values["flip"] is True
    viewer.step(Input(SIZE, keys=("Tab", "Down"), now=1.3))
    assert viewer.values.controls[viewer.values.selected].label == "tint.x"
    assert values["tint"] == pytest.approx((0.99, 0.5, 0.25))
    viewer.step(Input(SIZE, widgets={"thr": 7.0, "tint.z": 0.75}, now=1.4))  # typed values
    assert values["thr"] == 2.0 and values["tint"][2] == 0.75


def test_changes_re_render_and_never_recompile(viewer):
    shown = run_until_done(viewer, Input(SIZE, now=1.0))
    compiled = viewer.shader.compile_count
    first = shown.image.copy()
    for i, keys in enumerate([("t", "Up"), ("g", "Down"), ("f", "Up"), ("Tab", "Down")]):
        shown = run_until_done(viewer, Input(SIZE, keys=keys, now=2.0 + i))
        assert not np.array_equal(shown.image, first), (keys, viewer.values.values)
        first = shown.image.copy()
    viewer.step(Input(SIZE, (0.6, 0.5), frozenset({"LMB"}), now=9.0))
    run_until_done(viewer, Input(SIZE, (0.7, 0.5), frozenset({"LMB"}), now=9.1))
    assert viewer.shader.compile_count == compiled


def test_progressive_frames_converge_to_exactly_the_rendered_image(folder):
    viewer = Viewer(folder / "view.py", size=(64, 48), progressive=True, log=lambda line: None)
    viewer.step(Input((64, 48), now=1.0))
    shown = viewer.step(Input((64, 48), keys=("t", "Up"), now=1.1))  # the view moved
    assert shown.state == "coarse" and shown.factor >= 2
    states = []
    while shown.state != "done":
        shown = viewer.step(Input((64, 48), now=1.2))
        states.append(shown.state)
    c = viewer.camera
    want = viewer.shader.render(64, 48, yaw=c.yaw, pitch=c.pitch, distance=c.distance,
                                fov=c.fov, pan=c.pan, time=viewer.time,
                                params=viewer.values.values).rgba
    np.testing.assert_array_equal(shown.image, want)
    # and once done, nothing is rendered until the view changes
    assert viewer.step(Input((64, 48), now=1.3)).rendered == 0.0
    viewer.shader.close()


def test_a_slow_view_is_rendered_coarser(viewer):
    viewer.step(Input(SIZE, now=1.0))
    viewer.progressive.cost = 4 * MOVING_BUDGET / (SIZE[0] * SIZE[1])
    shown = viewer.step(Input(SIZE, keys=("t", "Up"), now=1.1))
    assert shown.state == "coarse" and shown.factor >= 2
    assert shown.factor ** 2 >= 4


def test_a_frame_that_may_be_slow_is_rendered_in_bounded_pieces(viewer, monkeypatch):
    """A whole image of unknown cost (the first one), or one predicted to exceed
    PIECE_SECONDS, goes through Shader.render_in_pieces, so Ctrl-C and SIGTERM take
    effect between its pieces (docs/reliability.md); a cheap one is one launch."""
    from shadie_ti.ui import viewer as viewer_module

    calls = []
    pieces = viewer.shader.render_in_pieces
    monkeypatch.setattr(viewer.shader, "render_in_pieces",
                        lambda *a, **k: calls.append(a[:2]) or pieces(*a, **k))
    first = viewer.step(Input(SIZE, now=1.0))
    assert calls == [(12, 10)] and first.factor == 4  # nothing measured yet
    # a runaway shader: even the coarsest image (16 x 16 blocks: 3 x 3 rays) is dear
    viewer.progressive.cost = 2 * viewer_module.PIECE_SECONDS / (3 * 3)
    viewer.step(Input(SIZE, keys=("t", "Up"), now=1.1))
    assert calls[1:] == [(3, 3)]
    viewer.progressive.cost = 1e-9
    viewer.step(Input(SIZE, keys=("t", "Up"), now=1.2))
    assert len(calls) == 2
    # pieces or not, the image is the one Shader.render makes
    viewer.progressive.minimum_factor = 1
    viewer.progressive.cost = None
    shown = viewer.step(Input(SIZE, keys=("t", "Down"), now=1.3))
    expect = viewer.shader.render(12, 10, **viewer.camera.render_kwargs(), time=viewer.time,
                                  params=viewer.values.values).rgba
    np.testing.assert_array_equal(shown.image[::4, ::4][:10, :12], expect)


def test_time_plays_with_space_and_wraps(viewer):
    assert viewer.shader.uses_time
    viewer.step(Input(SIZE, keys=(" ",), now=10.0))
    assert viewer.playing
    viewer.speed = 2.0
    viewer.step(Input(SIZE, now=10.5))
    assert viewer.time == pytest.approx(1.0)
    viewer.step(Input(SIZE, now=10.5 + viewer.span / 2))
    assert viewer.time == pytest.approx(1.0)  # one whole span later: wrapped
    viewer.step(Input(SIZE, keys=(" ",), widgets={"@time": 3.5}, now=20.0))
    assert not viewer.playing and viewer.time == 3.5


def test_a_compile_error_keeps_the_last_shader_and_fixing_it_clears(own_viewer, folder):
    viewer = own_viewer
    good = run_until_done(viewer, Input(SIZE, now=1.0)).image.copy()
    shader = viewer.shader
    (folder / "view.py").write_text(SHADER.replace("v = 2 - v", "v = float3(1)"))
    assert not viewer.reload()
    assert viewer.shader is shader
    assert "view.py:11:" in viewer.error and "error[assign-type]" in viewer.error
    np.testing.assert_array_equal(run_until_done(viewer, Input(SIZE, now=2.0)).image, good)
    (folder / "view.py").write_text(SHADER.replace("thr = float_param(0.5", "thr = float_param(0.7")
                                    + "\n")
    viewer.values.set(viewer.values.controls[1], 4)  # gain: kept through the reload
    assert viewer.reload()
    assert viewer.error is None and viewer.shader is not shader
    # values that still exist are kept (thr too, though its default changed)
    assert viewer.values.values["gain"] == 4 and viewer.values.values["thr"] == 0.5
    assert viewer.shader.params["thr"].default == 0.7


def test_a_reload_runs_the_front_end_once_and_watches_the_files_read(own_viewer, folder,
                                                                      monkeypatch):
    """The reload finds the dataset files as the loader reads the declarations
    (`load(reuse=...)`, `Shader.data_paths`): the front end runs once per reload, not a
    second time to find the paths, and the watch list is the shader and its data."""
    import shadie_ti.pipeline as pipeline
    import shadie_ti.runtime as runtime

    calls = []

    def counted(real):
        def compile(*args, **kwargs):
            calls.append(args[0])
            return real(*args, **kwargs)
        return compile

    monkeypatch.setattr(runtime, "compile_shader", counted(runtime.compile_shader))
    monkeypatch.setattr(pipeline, "compile", counted(pipeline.compile))
    viewer = own_viewer
    (folder / "view.py").write_text(SHADER.replace("linspace(0.0, 1.0, 40)",
                                                   "linspace(0.0, 1.0, 42)"))
    assert viewer.reload()
    assert len(calls) == 1
    assert viewer._watched() == [viewer.path, *viewer.shader.data_paths.values()]
    assert [p.name for p in viewer.shader.data_paths.values()] == ["vol.npy"]


def test_a_reload_compiles_once_and_uploads_nothing(own_viewer, folder):
    """The edited shader takes the arrays of the one it replaces (same files: the same
    `Dataset`s), compiles one kernel, and closing the old shader leaves them to it."""
    viewer = own_viewer
    old = viewer.shader
    old_kernel = next(iter(old.kernel._primal.compiled_kernels.values()))
    (folder / "view.py").write_text(SHADER.replace("linspace(0.0, 1.0, 40)",
                                                   "linspace(0.0, 1.0, 41)"))
    assert viewer.reload()
    new = viewer.shader
    assert new.compile_count == 1
    assert new.context.datasets["vol"].target is old.context.datasets["vol"].target
    assert new.context.datasets["vol"].users == 1  # the old shader was closed
    got = run_until_done(viewer, Input(SIZE, now=3.0)).image
    assert new.compile_count == 1
    fresh = shadie_ti.load(folder / "view.py")  # its own arrays, from the file
    assert fresh.context.datasets["vol"].target is not new.context.datasets["vol"].target
    np.testing.assert_array_equal(got, fresh.render(*SIZE, **viewer.camera.render_kwargs())
                                  .rgba)
    kernel = next(iter(new.kernel._primal.compiled_kernels.values()))
    assert kernel is not old_kernel
    fresh.close()
    # closing a shader left the other's compiled kernel as it was (no SNode tree freed)
    new.render(4, 4)
    assert next(iter(new.kernel._primal.compiled_kernels.values())) is kernel
    assert new.compile_count == 1


def test_the_watcher_reloads_on_save(own_viewer, folder):
    viewer = own_viewer
    viewer.watcher.interval = 0.0
    shader = viewer.shader
    (folder / "view.py").write_text(SHADER + "\n# edited\n")
    viewer.step(Input(SIZE, now=1.0))
    assert viewer.shader is not shader and viewer.error is None


def test_saved_view_equals_shadie_render_of_the_printed_command(own_viewer, folder, capsys):
    viewer = own_viewer
    viewer.step(Input(SIZE, (0.6, 0.5), frozenset({"LMB"}), now=1.0))
    viewer.step(Input(SIZE, (0.7, 0.45), frozenset({"LMB"}), now=1.1))
    viewer.step(Input(SIZE, keys=("t", "Up", "Tab", "Tab", "Down"), now=1.2))
    viewer.time = 0.7
    out = viewer.save()
    assert out == folder / "view-view1.png"
    command = capsys.readouterr().out.strip().splitlines()[-1]
    assert command.startswith("shadie render ")
    again = folder / "again.png"
    args = shlex.split(command)[1:]
    args[args.index("-o") + 1] = str(again)
    assert cli.main(args) == 0
    np.testing.assert_array_equal(np.asarray(Image.open(out)), np.asarray(Image.open(again)))
    assert viewer.save() == folder / "view-view2.png"  # never overwrites


def test_no_display_is_one_line_and_exit_1(folder):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    result = subprocess.run([sys.executable, "-m", "shadie_ti.cli", str(folder / "view.py")],
                            capture_output=True, text=True, env=env, timeout=60)
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        f"shadie view: error: no display to open a window on (DISPLAY is not set); render to "
        f"a file instead: shadie render {folder / 'view.py'} -o out.png"]


def test_view_arguments_are_checked(folder, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["view", str(folder / "view.py"), "--size", "huge"])
    assert stop.value.code == 2
    assert "expected WxH" in capsys.readouterr().err


def test_the_viewer_starts_with_the_box_framed(viewer):
    assert viewer.home.distance == pytest.approx(viewer.shader.framing_distance(*viewer.size))
    assert (viewer.home.yaw, viewer.home.pitch, viewer.home.pan) == (0.0, 0.0, (0.0, 0.0))


def test_kernels_with_and_without_skipping_share_the_data_on_the_device(folder):
    """A load without skipping (a save's first, `Viewer._start_save`) takes the arrays of
    a shader alive with skipping, whose brick tables it does not need; the reverse needs
    tables, and makes its own. Each renders as a load of its own does, and the one with
    skipping still does after the other rendered with its arrays."""
    from shadie_ti.ui.loading import load_reusing

    cache: dict = {}
    with_skip = load_reusing(folder / "view.py", cache, arch="cpu", datasets={},
                             max_memory=None, skip=True)
    target = with_skip.context.datasets["vol"].target
    assert target.tables  # its brick tables, for skipping
    without = load_reusing(folder / "view.py", cache, arch="cpu", datasets={},
                           max_memory=None, skip=False)
    assert without.table.skipping == () and without.table.dataset("vol").tables == ()
    assert without.context.datasets["vol"].target is target  # nothing uploaded again
    fresh = shadie_ti.load(folder / "view.py", skip=False)
    for yaw in (0.0, 40.0):
        want = fresh.render(*SIZE, yaw=yaw).rgba
        np.testing.assert_array_equal(without.render(*SIZE, yaw=yaw).rgba, want)
        np.testing.assert_array_equal(with_skip.render(*SIZE, yaw=yaw).rgba, want)
    with_skip.close()
    without.close()
    alone = load_reusing(folder / "view.py", cache, arch="cpu", datasets={},
                         max_memory=None, skip=False)
    again = load_reusing(folder / "view.py", cache, arch="cpu", datasets={},
                         max_memory=None, skip=True)
    assert again.context.datasets["vol"].target is not alone.context.datasets["vol"].target
    np.testing.assert_array_equal(again.render(*SIZE, yaw=40.0).rgba,
                                  fresh.render(*SIZE, yaw=40.0).rgba)
    for shader in (alone, again, fresh):
        shader.close()
