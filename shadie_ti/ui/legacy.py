"""The fallback window where GGUI cannot run (no Vulkan driver): Taichi's X11 `ti.GUI`.

It has sliders, labels, keys, mouse drags and the mouse wheel (which zooms here),
but no checkbox or colour editor and no resizing; so booleans and vector components
are changed with their key and the arrow keys only, the window keeps its size, and
parameters a reloaded shader adds get no slider until the viewer restarts.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from ..frames import displayable
from .viewer import Input, Viewer, now

MISSING = ("checkboxes and colour editors (select with the key, change with the arrows), "
           "resizing, and sliders for parameters a reload adds")
WHEEL_ZOOM = 0.05  # window heights of right-drag one wheel notch is worth


def run_legacy(viewer: Viewer, title: str, size: tuple[int, int], frames: int | None = None
               ) -> int:
    import taichi as ti

    print(f"shadie view: the ti.GUI window lacks {MISSING}", file=sys.stderr)
    gui = ti.GUI(title, res=size, fast_gui=False)
    sliders = {}
    for control in viewer.values.controls:
        if control.kind in ("float", "int") and control.lo is not None and control.hi is not None:
            step = 1 if control.kind == "int" else (control.hi - control.lo) / 1000 or 1e-3
            slider = gui.slider(control.label, control.lo, control.hi, step)
            slider.value = viewer.values.get(control)
            sliders[control.label] = slider
    shown = None
    count = 0
    try:
        while gui.running and not viewer.quit:
            keys, zoom = [], 0.0
            for event in gui.get_events():
                if event.type == ti.GUI.PRESS:
                    if event.key == ti.GUI.WHEEL:
                        zoom += WHEEL_ZOOM * np.sign(event.delta[1])
                    elif event.key not in ("LMB", "RMB", "MMB", "Shift", "Control", "Alt"):
                        keys.append(event.key)
            held = {k for k in ("LMB", "RMB", "MMB", "Shift") if gui.is_pressed(k)}
            widgets = {}
            for control in viewer.values.controls:
                slider = sliders.get(control.label)
                if slider is not None and np.float32(slider.value) != np.float32(
                        viewer.values.get(control)):
                    widgets[control.label] = slider.value
            if zoom:
                viewer.camera = viewer.camera.zoom(zoom)
            inp = Input(size=size, cursor=tuple(gui.get_cursor_pos()),
                        held=frozenset(held), keys=tuple(keys), now=now(), widgets=widgets)
            shown = viewer.step(inp)
            for control in viewer.values.controls:  # keys and arrows move the sliders too
                if control.label in sliders:
                    sliders[control.label].value = viewer.values.get(control)
            gui.set_image(displayable(shown.image[::-1]).transpose(1, 0, 2).copy())
            lines = [(line, 0xFFFFFF) for line in viewer.status(shown)]
            lines += [(line, 0xFF7755) for line in (viewer.error or "").splitlines()]
            for i, (line, color) in enumerate(lines):
                gui.text(line, (0.01, 0.98 - 0.04 * i), font_size=14, color=color)
            gui.show()
            count += 1
            if frames is not None and count >= frames:
                break
            if shown.state == "done" and viewer.drag is None and not keys and not widgets:
                time.sleep(1 / 20)
    finally:
        gui.close()
        viewer.close()
    return 0
