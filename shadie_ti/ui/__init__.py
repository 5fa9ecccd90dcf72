"""The interactive viewer: `shadie FILE` (= `shadie view FILE`) opens a window on a shader.

    from shadie_ti.ui import view
    view("shaders/mip.py", progressive=True)

Modules: `camera` (the orbit camera and drags), `controls` (parameters as keys and
sliders), `progressive` (bounded launches: coarse while moving, refined when still),
`watch` (polling the shader and its data), `viewer` (the state and the frame step),
`loading` (a load that reuses unchanged data), `workers` (render processes: a save
compiles in one while the shader shown renders in another),
`ggui` (the Taichi GGUI window), `legacy` (the X11 `ti.GUI` fallback). A client of
the public API only; nothing outside `ui` imports it. docs/viewer.md is the user's
page.
"""

from __future__ import annotations

import os
import sys
import time

from ..errors import RunError

IDLE_SLEEP = 1 / 20  # an idle window redraws about 15-20 times a second, not 60


class NoWindow(RunError):
    """No window can open here: one line saying why, and what to do instead."""


def check_display(path="FILE") -> None:
    """GLFW calls exit(1), which cannot be caught, when it finds no display: look first."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise NoWindow("no display to open a window on (DISPLAY is not set); "
                       f"render to a file instead: shadie render {path} -o out.png")


def view(path, *, arch: str = "cpu", datasets=None, sets=None, time_: float = 0.0,
         progressive: bool = False, exr: bool = False, size: tuple[int, int] = (512, 512),
         frames: int | None = None, max_memory: int | None = None,
         workers: bool = True) -> int:
    """Open the viewer on the shader at `path` until the window closes; the exit status.
    `frames` stops after that many frames (for tests and benchmarks); `workers=False`
    compiles and renders every shader in this process (`workers.py`)."""
    from .viewer import Viewer

    check_display(path)
    # Taichi starts in the first load (before it, a first load may read its volumes in a
    # second process while its kernel compiles: side_read.py)
    viewer = Viewer(path, arch=arch, datasets=datasets, sets=sets, time=time_,
                    progressive=progressive, exr=exr, size=size, max_memory=max_memory,
                    workers=workers)
    title = f"shadie: {viewer.path.name}"
    try:
        from .ggui import Window

        window = Window(title, size)
    except RuntimeError as err:  # "Vulkan must be available for GGUI"
        from .legacy import run_legacy

        print(f"shadie view: GGUI cannot open a window here ({err}); falling back to the "
              "X11 window of ti.GUI", file=sys.stderr)
        return run_legacy(viewer, title, size, frames)
    return run(viewer, window, frames)


def run(viewer, window, frames: int | None = None) -> int:
    """The frame loop: input, panel, one bounded render, show; idle when nothing moves."""
    from .viewer import now

    shown = None
    count = 0
    try:
        while window.running and not viewer.quit:
            inp = window.poll(now())
            inp.widgets = window.panel(viewer, viewer.status(shown))
            shown = viewer.step(inp)
            window.show(shown.image)
            window.overlay(viewer)
            window.present()
            count += 1
            if frames is not None and count >= frames:
                break
            still = shown.state == "done" and viewer.drag is None and not viewer.playing \
                and not inp.keys and not inp.widgets
            if still:
                time.sleep(IDLE_SLEEP)
    finally:
        window.close()
        viewer.close()
    return 0
