"""The viewer with render processes (shadie_ti/ui/workers.py): a save compiles the new
shader in another process while the shader shown keeps rendering.

Checked with the viewer's frame step and synthetic drags (no window): during a load no
step takes anywhere near the load's time and the view keeps following the camera; the
new shader's picture, and a saved view, equal `Shader.render` of the same file in this
process; errors of the new shader (its diagnostics, a missing file) show while the old
shader stays; a render process that dies is replaced; closing the viewer ends its
processes.
"""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
from PIL import Image

import shadie_ti
from shadie_ti.ui import viewer as viewer_module
from shadie_ti.ui.camera import Camera
from shadie_ti.ui.viewer import Input, Viewer
from shadie_ti.ui.workers import RemoteShader

SIZE = (48, 40)
#: a MIP with a gain: each test writes its own gain, so each save makes a new kernel
SHADER = """\
vol = data3d('vol.npy')
m = 0.0
for t in linspace(0.0, 1.0, 48):
    m = max(m, linear_query_3d(vol, (1 - t) * S + t * E))
return float3(m * {gain}, m, 0.5)
"""
#: seconds a load in a render process may take here, its start included (a busy CI
#: machine); a test that waits longer fails
PATIENCE = 120.0


def write(folder, gain: float) -> None:
    (folder / "view.py").write_text(SHADER.format(gain=gain))


@pytest.fixture(scope="module")
def viewer(tmp_path_factory):
    folder = tmp_path_factory.mktemp("workers")
    rng = np.random.default_rng(11)
    np.save(folder / "vol.npy", rng.random((18, 16, 14)).astype(np.float32))
    write(folder, 0.25)
    v = Viewer(folder / "view.py", size=SIZE, workers=True, log=lambda line: None)
    upgraded(v)
    yield v
    v.close()


def upgraded(v: Viewer) -> None:
    """Steps until the first shader, loaded without skipping, is swapped for the one with
    skipping from a render process (`Viewer._upgrade`)."""
    deadline = time.monotonic() + PATIENCE
    while not isinstance(v.shader, RemoteShader) or v.pool.loading is not None:
        assert time.monotonic() < deadline and v.error is None, v.error
        step(v)
        time.sleep(0.01)


def step(v: Viewer, x: float | None = None):
    """One frame: a left drag at x (window fractions), or no button held."""
    held = frozenset({"LMB"}) if x is not None else frozenset()
    return v.step(Input(size=SIZE, cursor=(x if x is not None else 0.5, 0.5), held=held,
                        now=time.monotonic()))


def settle(v: Viewer):
    """Steps without input until the picture is done and nothing is loading: a save's
    shader, shown without skipping, has been swapped for the same with skipping."""
    deadline = time.monotonic() + PATIENCE
    while (shown := step(v)).state != "done" or v.pool.loading is not None or v._unskipped:
        assert time.monotonic() < deadline
    return shown


def wait_for(v: Viewer, done, drag: bool = True) -> list[tuple[float, np.ndarray]]:
    """Steps (dragging, so every frame renders a new view) until `done()`; each step's
    seconds and image."""
    steps = []
    deadline = time.monotonic() + PATIENCE
    while not done():
        assert time.monotonic() < deadline, f"nothing happened in {PATIENCE} s: {v.error}"
        began = time.perf_counter()
        shown = step(v, 0.3 + 0.01 * (len(steps) % 30) if drag else None)
        steps.append((time.perf_counter() - began, shown.image.copy()))
        time.sleep(0.01)
    step(v)  # the drag ends
    return steps


def local_render(v: Viewer) -> np.ndarray:
    """The viewer's view rendered by a shader loaded in this process."""
    shader = shadie_ti.load(v.path)
    try:
        return shader.render(*SIZE, camera=v.camera, params=v.params).rgba
    finally:
        shader.close()


def test_the_view_keeps_rendering_while_a_save_compiles_elsewhere(viewer, tmp_path):
    settle(viewer)
    old = viewer.shader
    write(viewer.path.parent, 1.75)
    began = time.perf_counter()
    said = []
    steps = wait_for(viewer, lambda: said.append(viewer.status(None)) or
                     viewer.shader is not old)
    assert any("compiling the saved shader" in " ".join(lines) for lines in said)
    assert "compiling" not in " ".join(viewer.status(None))
    load = time.perf_counter() - began
    assert isinstance(viewer.shader, RemoteShader) and viewer.error is None
    # the old shader answered each frame: no step took a fraction of the load's time (in
    # one process a step took all of it), and the pictures followed the drag
    assert len(steps) >= 5
    assert max(s for s, _ in steps) < load / 3, (load, [s for s, _ in steps])
    distinct = {hash(image.tobytes()) for _, image in steps[:-1]}
    assert len(distinct) >= 3

    # the new shader's picture is this file's, rendered in this process
    shown = settle(viewer)
    np.testing.assert_array_equal(shown.image, local_render(viewer))
    # and so is a saved view
    out = viewer.save()
    expected = np.clip(local_render(viewer)[..., :3], 0, 1)
    got = np.asarray(Image.open(out).convert("RGB"), dtype=np.float64) / 255
    assert np.abs(got - expected).max() <= 1 / 255 + 1e-6
    out.unlink()


def test_the_next_save_goes_to_the_other_process_and_back(viewer, monkeypatch):
    """A save of a shader slow to load with skipping (here: any) loads in the spare
    without skipping (its picture comes sooner), and once that picture is done the same
    file with skipping loads in the other process, which takes over: the same picture,
    bit for bit."""
    monkeypatch.setattr(viewer_module, "SLOW_COMPILE", 0.0)
    settle(viewer)
    seen = set()
    for gain in (0.5, 2.5, 1.25):
        old = viewer.shader
        write(viewer.path.parent, gain)
        wait_for(viewer, lambda old=old: viewer.shader is not old, drag=False)
        saved = viewer.shader
        assert saved.table.skipping == () and saved.compile_count == 1  # one compile
        first = settle(viewer).image
        assert viewer.shader is not saved and viewer.shader.table.skipping
        assert viewer.shader.compile_count == 1
        seen |= {saved.worker.process.pid, viewer.shader.worker.process.pid}
        np.testing.assert_array_equal(first, local_render(viewer))
        np.testing.assert_array_equal(settle(viewer).image, first)
    assert len(seen) == 2  # the spare loads, the one shown before becomes the spare
    assert len(viewer.pool.workers) == 2


def test_a_shader_quick_to_load_with_skipping_loads_so_at_once(viewer):
    """Below `SLOW_COMPILE` seconds (this shader's last kernel with skipping), a save
    loads with skipping: no second load."""
    settle(viewer)
    assert viewer._skip_compile is not None
    assert viewer._skip_compile < viewer_module.SLOW_COMPILE
    old = viewer.shader
    write(viewer.path.parent, 0.75)
    wait_for(viewer, lambda: viewer.shader is not old, drag=False)
    saved = viewer.shader
    assert saved.table.skipping and saved.compile_count == 1
    shown = settle(viewer)
    assert viewer.shader is saved
    np.testing.assert_array_equal(shown.image, local_render(viewer))


def test_an_error_of_the_saved_shader_shows_and_the_old_one_stays(viewer):
    settle(viewer)
    old = viewer.shader
    write(viewer.path.parent, "nowhere")  # an undefined name
    wait_for(viewer, lambda: viewer.error is not None)
    assert "view.py:5:" in viewer.error and "nowhere" in viewer.error
    assert viewer.shader is old and not old.closed
    before = settle(viewer).image.copy()
    step(viewer, 0.2)
    assert not np.array_equal(step(viewer, 0.8).image, before)  # it still renders

    (viewer.path.parent / "view.py").write_text(
        SHADER.format(gain=1.0).replace("'vol.npy'", "'missing.npy'"))
    wait_for(viewer, lambda: viewer.error is not None and "missing.npy" in viewer.error)
    assert viewer.shader is old

    write(viewer.path.parent, 3.0)
    wait_for(viewer, lambda: viewer.shader is not old)
    assert viewer.error is None
    np.testing.assert_array_equal(settle(viewer).image, local_render(viewer))


def test_an_error_saved_during_a_load_drops_that_load(viewer):
    settle(viewer)
    old = viewer.shader
    viewer.watcher.interval = 0.0  # each step looks at the file
    try:
        write(viewer.path.parent, 0.125)
        wait_for(viewer, lambda: viewer.pool.loading is not None, drag=False)
        write(viewer.path.parent, "nowhere")
        step(viewer)
        assert viewer.error is not None and "nowhere" in viewer.error
        wait_for(viewer, lambda: viewer.pool.loading is None)
        # the load of the good text ended after the error was saved: not shown
        assert viewer.shader is old and "nowhere" in viewer.error
        write(viewer.path.parent, 0.625)
        wait_for(viewer, lambda: viewer.shader is not old)
    finally:
        viewer.watcher.interval = 0.2
    assert viewer.error is None
    np.testing.assert_array_equal(settle(viewer).image, local_render(viewer))


def test_a_render_process_that_dies_is_replaced(viewer):
    settle(viewer)
    if not isinstance(viewer.shader, RemoteShader):  # this test alone: make it remote
        old = viewer.shader
        write(viewer.path.parent, 0.75)
        wait_for(viewer, lambda: viewer.shader is not old)
    dead = viewer.shader
    os.kill(dead.worker.process.pid, signal.SIGKILL)
    dead.worker.process.wait()
    viewer.camera = viewer.home  # a new view: the next step renders
    step(viewer)
    assert viewer.error is not None and "render process stopped" in viewer.error
    wait_for(viewer, lambda: viewer.shader is not dead)
    assert viewer.error is None
    np.testing.assert_array_equal(settle(viewer).image, local_render(viewer))


#: SHADER on a 4D volume, its frame blended by T: a first kernel without skipping and
#: quick (its two frames in a loop), a full one after
SHADER_4D = SHADER.replace("data3d('vol.npy')", "data4d('vol.npy')").replace(
    "linear_query_3d(vol, (1 - t) * S + t * E)", "linear_query_4d(vol, (1 - t) * S + t * E, "
    "0.6 + T)")


def test_the_first_picture_is_from_a_kernel_without_skipping_then_the_same_with_it(
        tmp_path):
    """The first shader compiles without empty-space skipping and quick (sooner); once
    its first picture shows, the same shader with skipping, in full, loads in a render
    process and takes over: the same pictures, bit for bit, which are this file's in this
    process. The volume is 4D, so the frames of the first kernel's query are a loop."""
    rng = np.random.default_rng(5)
    np.save(tmp_path / "vol.npy", rng.random((3, 18, 16, 14)).astype(np.float32))
    (tmp_path / "view.py").write_text(SHADER_4D.format(gain=0.5))
    v = Viewer(tmp_path / "view.py", size=SIZE, workers=True, log=lambda line: None)
    try:
        first = v.shader
        assert not isinstance(first, RemoteShader) and first.table.skipping == ()
        assert first.quick and first.context.datasets["vol"].frames_in_loop
        said = []
        shown = step(v)
        assert v.pool.loading is not None  # the first picture started the other load
        said.append(" ".join(v.status(shown)))
        before = settle(v).image.copy()
        camera = v.camera
        deadline = time.monotonic() + PATIENCE
        while not isinstance(v.shader, RemoteShader):
            assert time.monotonic() < deadline, v.error
            said.append(" ".join(v.status(None)))
            step(v)
            time.sleep(0.01)
        assert any("compiling the full kernel" in line for line in said)
        assert first.binding.closed and v.error is None and v.shader.table.skipping
        assert v.camera == camera
        np.testing.assert_array_equal(settle(v).image, before)
        v.camera = Camera(yaw=40.0, pitch=10.0, distance=v.home.distance)
        np.testing.assert_array_equal(settle(v).image, local_render(v))
        # a save now loads in the spare, as it would have
        old = v.shader
        (tmp_path / "view.py").write_text(SHADER_4D.format(gain=1.5))
        wait_for(v, lambda: v.shader is not old, drag=False)
        np.testing.assert_array_equal(settle(v).image, local_render(v))
    finally:
        v.close()


def test_a_shader_that_skips_nothing_is_not_loaded_twice(tmp_path):
    """No march loop, nothing to skip: the first kernel is the one, and the first done
    picture starts the spare (no second load of the same shader)."""
    np.save(tmp_path / "vol.npy", np.random.default_rng(2).random((9, 8, 7), np.float32))
    (tmp_path / "view.py").write_text("vol = data3d('vol.npy')\n"
                                      "return float3(linear_query_3d(vol, 0.5 * (S + E)))\n")
    v = Viewer(tmp_path / "view.py", size=SIZE, workers=True, log=lambda line: None)
    try:
        assert not v._unskipped
        settle(v)
        assert v.pool.loading is None and not isinstance(v.shader, RemoteShader)
        assert len(v.pool.workers) == 1  # the spare, prewarmed
        np.testing.assert_array_equal(settle(v).image, local_render(v))
    finally:
        v.close()


def test_a_shader_of_4d_data_shows_a_quick_kernel_first():
    """`_swaps`, from the module table: a kernel to show first exists where the shader
    skips empty space, or reads a 4D dataset (a quick kernel, its frames in a loop), and
    not for a 3D shader without a march loop."""
    from shadie_ti.pipeline import compile as front_end
    from shadie_ti.ui.viewer import _swaps

    def table(source: str):
        return front_end("view.py", source=source, stop_after="emit").table

    no_loop = "vol = data{n}d('vol.npy')\nreturn float3(linear_query_{n}d(vol, S{t}))\n"
    assert not _swaps(table(no_loop.format(n=3, t="")))
    assert _swaps(table(no_loop.format(n=4, t=", T")))
    assert _swaps(table(SHADER.format(gain=1)))
    assert _swaps(table(SHADER_4D.format(gain=1)))


def test_closing_the_viewer_ends_its_processes(tmp_path):
    np.save(tmp_path / "vol.npy", np.ones((8, 8, 8), np.float32))
    write(tmp_path, 0.5)
    v = Viewer(tmp_path / "view.py", size=SIZE, workers=True, log=lambda line: None)
    settle(v)  # a done picture starts the spare
    processes = [w.process for w in v.pool.workers]
    assert processes
    v.close()
    assert all(p.poll() is not None for p in processes)


TF_SHADER = """\
vol = data3d('vol.npy')
tf = tf_param('mr', 0, 1, 'F')
result = float3(0)
for t in linspace(0.0, 1.0, 32):
    rgba = linear_query_1d_rgba(tf, linear_query_3d(vol, (1 - t) * S + t * E))
    result += {gain} * rgba.a * rgba.rgb
return result
"""


def test_the_transfer_function_editor_works_on_a_shader_in_a_render_process(viewer):
    from shadie_ti.ui.transfer_editor import histogram

    settle(viewer)
    old = viewer.shader
    (viewer.path.parent / "view.py").write_text(TF_SHADER.format(gain=0.05))
    wait_for(viewer, lambda: viewer.shader is not old)
    assert isinstance(viewer.shader, RemoteShader) and viewer.editor is not None
    # the histogram the strip shows is NumPy's of the data, made in the render process
    volume = np.load(viewer.path.parent / "vol.npy")
    assert viewer.editor.counts == histogram(volume, 0.0, 1.0)
    # an edited point is sent with each render: the picture is this process's render
    # with the same points
    viewer.editor.tf = viewer.editor.tf.moved(1, opacity=1.0)
    viewer.editor.changed = True
    viewer._edited()
    shown = settle(viewer)
    np.testing.assert_array_equal(shown.image, local_render(viewer))
    assert viewer.params["tf"].points[1][4] == 1.0
    write(viewer.path.parent, 0.25)  # back to the shader without a transfer function
    wait_for(viewer, lambda: viewer.editor is None)
