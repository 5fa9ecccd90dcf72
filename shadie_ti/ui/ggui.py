"""The GGUI window (Taichi's Vulkan UI): input in, panel and image out.

Facts this relies on (measured, docs/viewer.md): events carry only a key name, so
both queues are drained every frame and buttons are read with `is_pressed`; there
is no wheel and no motion event (the cursor is polled); widgets are immediate mode
and do not swallow clicks (the viewer hit-tests the panel); `set_image` does not
persist and is fastest from a `ti.Vector.field`; headless windows
(`show_window=False`) must not `show()` and have no input.
"""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from .viewer import Input, Viewer

PANEL_PIXELS = 280  # wide enough for a slider and its label
ERROR_WIDTH = 40    # characters of an error line the panel shows before wrapping
MOUSE_KEYS = {"LMB", "RMB", "MMB"}
MODIFIERS = {"Shift", "Control", "Alt", "CapsLock"}
#: display fields kept, one per window size shown: a field is an SNode tree, and freeing
#: one makes Taichi drop every compiled kernel of the process (the shader's too), so they
#: are freed only past this many sizes
DISPLAY_SIZES = 16


class Window:
    """A window of the view's `size` plus a strip of `PANEL_PIXELS` on its left for the
    panel, so the panel never hides the view. Input reaches the viewer in fractions of
    the view (x < 0 over the panel)."""

    def __init__(self, title: str, size: tuple[int, int], headless: bool = False):
        import taichi as ti

        self.ti = ti
        self.headless = headless
        self._layout = _ImguiLayout()
        self.window = ti.ui.Window(title, (size[0] + PANEL_PIXELS, size[1]), vsync=False,
                                   show_window=not headless, fps_limit=60)
        self.canvas = self.window.get_canvas()
        self.gui = self.window.get_gui()
        #: per shape shown: the field's SNode tree, the Taichi field shown, the pixels
        #: written into it (oldest first)
        self._display: dict[tuple[int, int], tuple[Any, Any, np.ndarray]] = {}

    @property
    def running(self) -> bool:
        return self.headless or self.window.running

    def view_size(self) -> tuple[int, int]:
        width, height = self.window.get_window_shape()
        return max(width - PANEL_PIXELS, 16), max(height, 16)

    def poll(self, now: float) -> Input:
        """The real input of this frame (a headless window has none)."""
        size = self.view_size()
        if self.headless:
            return Input(size=size, now=now)
        keys = [e.key for e in self.window.get_events(self.ti.ui.PRESS)]
        self.window.get_events(self.ti.ui.RELEASE)  # unread releases pile up otherwise
        held = {k for k in ("LMB", "RMB", "MMB", "Shift") if self.window.is_pressed(k)}
        x, y = self.window.get_cursor_pos()
        width = self.window.get_window_shape()[0]
        cursor = ((x * width - PANEL_PIXELS) / size[0], y)
        return Input(size=size, cursor=cursor, held=frozenset(held),
                     keys=tuple(k for k in keys if k not in MOUSE_KEYS | MODIFIERS), now=now)

    def panel(self, viewer: Viewer, status: list[str]) -> dict[str, object]:
        """Draw the panel; what its widgets changed this frame."""
        changes: dict[str, object] = {}
        error = [piece for line in (viewer.error or "").splitlines()
                 for piece in textwrap.wrap(line, ERROR_WIDTH)]
        width, height = self.window.get_window_shape()
        with self.gui.sub_window("Shadie-Ti", 0.0, 0.0, PANEL_PIXELS / max(width, 1), 1.0) as g:
            for line in status:
                g.text(line)
            for line in error:
                g.text(line, color=(1.0, 0.45, 0.35))
            if viewer.shader.uses_time:
                playing = g.checkbox("play [space]", viewer.playing)
                if playing != viewer.playing:
                    changes["@play"] = playing
                t = g.slider_float("T (s)", viewer.time, 0.0, viewer.span)
                if np.float32(t) != np.float32(viewer.time):
                    changes["@time"] = t
                speed = g.slider_float("speed", viewer.speed, 0.0, 4.0)
                if np.float32(speed) != np.float32(viewer.speed):
                    changes["@speed"] = speed
            self._parameters(g, viewer, changes)
            for line in viewer.help():
                g.text(line)
        return changes

    def _parameters(self, g, viewer: Viewer, changes: dict[str, object]) -> None:
        values = viewer.values
        selected = values.controls[values.selected].label if values.controls else None
        done: set[str] = set()
        for control in values.controls:
            param = viewer.shader.params[control.param]
            mark = ">" if control.label == selected else " "
            key = f" [{control.key}]" if control.key else ""
            if control.component is not None and param.size == 3 and control.param not in done \
                    and param.min is not None and param.min >= 0 and param.max is not None \
                    and param.max <= 1:
                # a colour: one editor for the three components
                done.add(control.param)
                sel = ">" if selected and selected.startswith(control.param + ".") else " "
                rgb = values.values[control.param]
                assert isinstance(rgb, tuple)  # a float3 parameter's value
                got = g.color_edit_3(f"{sel} {control.param}{key}##{control.param}", rgb)
                for i, (a, b) in enumerate(zip(got, rgb)):
                    if np.float32(a) != np.float32(b):
                        changes[f"{control.param}.{'xyz'[i]}"] = float(a)
                continue
            if control.param in done:
                continue
            label = f"{mark} {control.label}{key}##{control.label}"
            current = values.get(control)
            if control.kind == "bool":
                got = g.checkbox(label, bool(current))
                if got != current:
                    changes[control.label] = got
            elif control.kind == "int":
                assert control.lo is not None and control.hi is not None  # numbers have ranges
                got = g.slider_int(label, int(current), int(control.lo), int(control.hi))
                if got != current:
                    changes[control.label] = got
            else:
                assert control.lo is not None and control.hi is not None
                got = g.slider_float(label, float(current), float(control.lo), float(control.hi))
                if np.float32(got) != np.float32(current):
                    changes[control.label] = got

    def show(self, image: np.ndarray) -> None:
        """Put the view, an (H, W, 4) image (row 0 at the top), right of the panel."""
        ti = self.ti
        height, width = image.shape[:2]
        shape = (width + PANEL_PIXELS, height)
        if shape not in self._display:
            if len(self._display) >= DISPLAY_SIZES:
                oldest = next(iter(self._display))
                self._display.pop(oldest)[0].destroy()
            builder = ti.FieldsBuilder()
            target = ti.Vector.field(3, ti.f32)
            builder.dense(ti.ij, shape).place(target)
            self._display[shape] = (builder.finalize(), target,
                                    np.zeros(shape + (3,), np.float32))
        _, target, pixels = self._display[shape]
        from ..frames import displayable

        pixels[PANEL_PIXELS:] = displayable(image[::-1]).transpose(1, 0, 2)
        target.from_numpy(pixels)
        self.canvas.set_image(target)

    def grab(self) -> np.ndarray:
        """What the view area shows, (H, W, 3) float, row 0 at the top (before `present`)."""
        pixels = self.window.get_image_buffer_as_numpy()
        return pixels[PANEL_PIXELS:, ::-1, :3].transpose(1, 0, 2)

    def present(self) -> None:
        if not self.headless:
            self.window.show()

    def close(self) -> None:
        self._display = {}  # freed with the process: destroying them would recompile
        self.window.destroy()
        self._layout.put_away()


class _ImguiLayout:
    """Dear ImGui (GGUI's panel) keeps its layout in `imgui.ini` in the working folder,
    and Taichi does not let us name another file. So the layout lives in the cache folder
    (`loader.cache_dir()`): copied into the working folder while a window is open, moved
    back when it closes; a user's own `imgui.ini` there is left alone."""

    NAME = "imgui.ini"

    def __init__(self):
        from ..to_taichi.loader import cache_dir

        self.here = Path.cwd() / self.NAME
        self.kept = cache_dir() / self.NAME
        self.ours = not self.here.exists()
        if self.ours and self.kept.is_file():
            try:
                shutil.copyfile(self.kept, self.here)
            except OSError:
                pass  # the panel starts from its default layout

    def put_away(self) -> None:
        if not (self.ours and self.here.exists()):
            return
        try:
            self.kept.parent.mkdir(parents=True, exist_ok=True)
            shutil.move(str(self.here), str(self.kept))
        except OSError:
            pass  # a read-only cache: the layout stays where ImGui wrote it
