"""The viewer in a real GGUI window: headless in a subprocess, and under Xvfb with xdotool.

GGUI allows one window per process and Taichi one init, so both run in
subprocesses. `.ci/run` installs Xvfb, xdotool, ImageMagick and Mesa's lavapipe
Vulkan driver; a developer machine without them skips, saying which is missing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from shadie_ti.ui.ggui import PANEL_PIXELS

from .test_viewer import SHADER

HEADLESS = textwrap.dedent("""\
    import json, sys
    import numpy as np
    from shadie_ti.runtime import init_taichi
    init_taichi("cpu")
    from shadie_ti.ui.ggui import Window
    from shadie_ti.ui.viewer import Input, Viewer
    folder = sys.argv[1]
    size = (160, 120)
    try:
        window = Window("headless", size, headless=True)
    except RuntimeError as err:
        print(json.dumps({"unavailable": str(err)}))
        sys.exit(0)
    viewer = Viewer(folder + "/view.py", size=size, progressive=True)

    def frame(inp):
        inp.widgets = window.panel(viewer, viewer.status(viewer.progressive.shown))
        shown = viewer.step(inp)
        window.show(shown.image)
        return shown, window.grab()

    frame(Input(size, (0.8, 0.5), frozenset({"LMB"}), now=1.0))
    shown, grab = frame(Input(size, (0.95, 0.55), frozenset({"LMB"}), now=1.1))
    states = [shown.state]
    for i in range(200):
        shown, grab = frame(Input(size, (0.95, 0.55), now=1.2 + i / 100))
        states.append(shown.state)
        if shown.state == "done":
            break
    whole = window.window.get_image_buffer_as_numpy()[:, ::-1, :3].transpose(1, 0, 2)
    np.savez(folder + "/headless.npz", image=shown.image, grab=grab, whole=whole)
    c = viewer.camera
    print(json.dumps({"states": states, "panel": viewer.panel, "yaw": c.yaw, "pitch": c.pitch,
                      "distance": c.distance, "fov": c.fov, "pan": list(c.pan),
                      "time": viewer.time, "params": viewer.values.values}))
    window.close()
    """)


@pytest.fixture
def folder(tmp_path):
    rng = np.random.default_rng(5)
    np.save(tmp_path / "vol.npy", rng.random((20, 18, 16)).astype(np.float32) * 2)
    (tmp_path / "view.py").write_text(SHADER)
    return tmp_path


def test_headless_window_shows_the_refined_view(folder):
    script = folder / "headless.py"
    script.write_text(HEADLESS)
    result = subprocess.run([sys.executable, str(script), str(folder)], capture_output=True,
                            text=True, timeout=300, cwd=folder)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    if "unavailable" in report:
        pytest.skip(f"no Vulkan driver for GGUI here: {report['unavailable']}")
    assert report["states"][0] == "coarse" and report["states"][-1] == "done"
    assert report["yaw"] != 0.0  # the drag turned the camera
    saved = np.load(folder / "headless.npz")
    import shadie_ti

    want = shadie_ti.load(folder / "view.py").render(
        160, 120, yaw=report["yaw"], pitch=report["pitch"], distance=report["distance"],
        fov=report["fov"], pan=tuple(report["pan"]), time=report["time"],
        params={k: tuple(v) if isinstance(v, list) else v for k, v in report["params"].items()})
    np.testing.assert_array_equal(saved["image"], want.rgba)
    # what the window shows right of the panel is that image (8-bit on screen); a headless
    # window draws no panel (GGUI renders widgets only on screen): the strip stays black
    np.testing.assert_allclose(saved["grab"], np.clip(want.rgba[..., :3], 0, 1), atol=2 / 255)
    assert saved["whole"][:, :PANEL_PIXELS].max() == 0.0


# ---------------------------------------------------------------------- the real window


def _missing() -> str | None:
    for tool in ("Xvfb", "xdotool", "import"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed (.ci/run installs xvfb, xdotool and imagemagick)"
    if not any(Path(d).glob("*.json") for d in ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d")
               if Path(d).exists()):
        return "no Vulkan driver is installed (.ci/run installs mesa-vulkan-drivers)"
    return None


class Screen:
    """An Xvfb display of our own, and the viewer's window on it."""

    def __init__(self, folder: Path):
        self.folder = folder
        for number in range(90, 120):
            if not Path(f"/tmp/.X11-unix/X{number}").exists() and \
                    not Path(f"/tmp/.X{number}-lock").exists():
                break
        self.display = f":{number}"
        self.xvfb = subprocess.Popen(["Xvfb", self.display, "-screen", "0", "800x600x24",
                                      "-nolisten", "tcp"], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
        self.env = dict(os.environ, DISPLAY=self.display)
        deadline = time.monotonic() + 10
        while not Path(f"/tmp/.X11-unix/X{number}").exists():
            assert time.monotonic() < deadline, "Xvfb did not start"
            time.sleep(0.1)
        self.viewer = None
        self.window = None

    def run(self, *command: str) -> str:
        return subprocess.run(command, env=self.env, capture_output=True, text=True,
                              check=True, timeout=30).stdout

    def open(self, shader: Path, size: str):
        self.log = (self.folder / "viewer.log").open("w")
        self.viewer = subprocess.Popen(
            [sys.executable, "-m", "shadie_ti.cli", str(shader), "--size", size],
            env=self.env, cwd=self.folder, stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 120
        while True:
            found = subprocess.run(["xdotool", "search", "--name", f"shadie: {shader.name}"],
                                   env=self.env, capture_output=True, text=True)
            if found.stdout.strip():
                self.window = found.stdout.split()[0]
                break
            assert self.viewer.poll() is None, self.output()
            assert time.monotonic() < deadline, "the viewer's window never appeared"
            time.sleep(0.3)
        geometry = dict(line.split("=") for line in self.run(
            "xdotool", "getwindowgeometry", "--shell", self.window).split())
        self.box = tuple(int(geometry[k]) for k in ("X", "Y", "WIDTH", "HEIGHT"))

    def output(self) -> str:
        return (self.folder / "viewer.log").read_text()

    def shot(self, settle: float = 2.5) -> np.ndarray:
        """The window's pixels once the view has had time to refine."""
        time.sleep(settle)
        path = self.folder / "shot.png"
        self.run("import", "-window", "root", str(path))
        x, y, w, h = self.box
        return np.asarray(Image.open(path).convert("RGB"))[y:y + h, x:x + w].astype(float)

    def xdotool(self, *args: str) -> None:
        self.run("xdotool", *args)

    def close(self) -> None:
        if self.viewer is not None and self.viewer.poll() is None:
            self.viewer.kill()
            self.viewer.wait()
        self.xvfb.terminate()
        self.xvfb.wait()


@pytest.fixture
def screen(folder):
    missing = _missing()
    if missing:
        pytest.skip(missing)
    s = Screen(folder)
    yield s
    s.close()


def changed(a: np.ndarray, b: np.ndarray, left: int) -> bool:
    """The view (right of the panel) differs."""
    return float(np.abs(a[:, left:] - b[:, left:]).mean()) > 0.5


def test_the_window_answers_drags_keys_and_edits_and_quits_cleanly(screen, folder):
    shader = folder / "view.py"
    screen.open(shader, "360x300")
    left = PANEL_PIXELS  # the view is right of the panel
    assert screen.box[2] == 360 + PANEL_PIXELS
    first = screen.shot(4.0)
    assert first[:, left:].std() > 1.0, "the view is blank"

    # a left-drag on the view turns the volume
    screen.xdotool("mousemove", "--window", screen.window, str(left + 200), "150")
    screen.xdotool("mousedown", "1")
    for _ in range(6):
        screen.xdotool("mousemove_relative", "--", "10", "4")
        time.sleep(0.05)
    screen.xdotool("mouseup", "1")
    turned = screen.shot()
    assert changed(first, turned, left)

    # a parameter's key, then Up, changes it
    screen.xdotool("key", "--window", screen.window, "t", "Up", "Up", "Up", "Up", "Up")
    keyed = screen.shot()
    assert changed(turned, keyed, left)

    # saving an edited shader changes the picture
    shader.write_text(SHADER.replace("return tint * v", "return tint * v * 0.3"))
    edited = screen.shot(3.0)
    for _ in range(10):  # the reload compiles a new kernel: seconds on a busy machine
        if changed(keyed, edited, left):
            break
        edited = screen.shot(1.5)
    assert changed(keyed, edited, left)

    # a type error keeps the window alive, and says where
    shader.write_text(SHADER.replace("v = 2 - v", "v = float3(1)"))
    deadline = time.monotonic() + 30  # checked in a render process, maybe still starting
    while "error[assign-type]" not in screen.output() and time.monotonic() < deadline:
        time.sleep(0.3)
    assert screen.viewer.poll() is None
    assert "view.py:11:" in screen.output() and "error[assign-type]" in screen.output()

    screen.xdotool("mousemove", "--window", screen.window, str(left + 200), "150")
    screen.xdotool("key", "--window", screen.window, "Escape")
    assert screen.viewer.wait(timeout=30) == 0, screen.output()
    # the panel's layout (Dear ImGui's imgui.ini) went to the cache, not the user's folder
    assert not (folder / "imgui.ini").exists()


def test_without_vulkan_the_viewer_falls_back_to_ti_gui(screen, folder):
    screen.env["VK_ICD_FILENAMES"] = str(folder / "no-such-driver.json")  # GGUI cannot start
    screen.open(folder / "view.py", "320x240")
    assert screen.box[2] == 320  # ti.GUI: the view's size, sliders drawn over it
    first = screen.shot(3.0)
    screen.xdotool("mousemove", "--window", screen.window, "60", "120")
    screen.xdotool("key", "--window", screen.window, "t", "Up", "Up", "Up", "Up", "Up")
    assert changed(first, screen.shot(), 0)
    screen.xdotool("key", "--window", screen.window, "Escape")
    assert screen.viewer.wait(timeout=30) == 0, screen.output()
    output = screen.output()
    assert "falling back to the X11 window of ti.GUI" in output
    assert "the ti.GUI window lacks checkboxes" in output


def test_a_drag_in_the_transfer_function_strip_changes_the_picture_and_is_saved(screen,
                                                                               folder):
    """The transfer-function editor in a real window: a drag on a point of the strip
    changes the picture, Return saves its points beside the view, and the printed
    `shadie render` command makes the saved picture."""
    import shlex

    from shadie_ti.ui.transfer_editor import STRIP

    from .test_transfer_editor import SHADER as TF_SHADER

    shader = folder / "tf_view.py"
    shader.write_text(TF_SHADER)
    width, height = 360, 300
    screen.open(shader, f"{width}x{height}")
    left = PANEL_PIXELS
    first = screen.shot(4.0)
    # the 'mr' preset's third point: value 1 of [0, 2], opacity 0.3
    x0, y0, x1, y1 = STRIP
    x = left + round((x0 + 0.5 * (x1 - x0)) * width)
    y = round((1 - (y0 + 0.3 * (y1 - y0))) * height)
    # slowly: a frame on a busy machine takes a while, and each step must be seen by one
    screen.xdotool("mousemove", "--window", screen.window, str(x), str(y))
    time.sleep(1.0)
    screen.xdotool("mousedown", "1")
    time.sleep(0.5)
    for _ in range(6):
        screen.xdotool("mousemove_relative", "--", "0", "-8")
        time.sleep(0.2)
    time.sleep(0.5)
    screen.xdotool("mouseup", "1")
    dragged = screen.shot()
    assert changed(first, dragged, left)
    screen.xdotool("key", "--window", screen.window, "Return")
    deadline = time.monotonic() + 60
    while "saved " not in screen.output():
        assert time.monotonic() < deadline, screen.output()
        time.sleep(0.3)
    screen.xdotool("key", "--window", screen.window, "Escape")
    assert screen.viewer.wait(timeout=30) == 0, screen.output()
    [command] = [line for line in screen.output().splitlines()
                 if line.startswith("shadie render")]
    saved = folder / "tf_view-view1.png"
    points = json.loads((folder / "tf_view-view1-tf.json").read_text())["points"]
    assert len(points) == 4 and points[2][4] > 0.6  # the point moved up, none was added
    again = folder / "again.png"
    args = shlex.split(command)[1:]  # render FILE -o OUT ...
    args[args.index("-o") + 1] = str(again)
    done = subprocess.run([sys.executable, "-m", "shadie_ti.cli", *args], cwd=folder,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    np.testing.assert_array_equal(np.asarray(Image.open(again)), np.asarray(Image.open(saved)))
