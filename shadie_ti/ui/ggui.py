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

from ..transfer import PRESETS
from .transfer_editor import BINS, STRIP
from .viewer import Input, Viewer

PANEL_PIXELS = 280  # wide enough for a slider (its label goes on the line above it)
#: characters of a line the panel shows before wrapping (ImGui's font is 7 pixels wide,
#: less the window's padding)
ERROR_WIDTH = 36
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
        #: the transfer-function strip's vertices, made when it is first drawn
        self._strip: _StripFields | None = None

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
            self._transfer(g, viewer, changes)
            for line in viewer.help():
                for piece in textwrap.wrap(line, ERROR_WIDTH):
                    g.text(piece)
        return changes

    def _transfer(self, g, viewer: Viewer, changes: dict[str, object]) -> None:
        """The transfer function's panel part: its name, the selected point's colour and
        value, the presets (the strip itself is drawn over the view: `overlay`)."""
        editor = viewer.editor
        if editor is None:
            return
        key = viewer.shader.table.dataset(editor.name).options.get("key")
        shown = "shown" if editor.visible else "hidden"
        g.text(f"transfer function {editor.name}{f' [{key}]' if key else ''}: {shown}")
        if editor.selected is not None and editor.selected < len(editor.tf.points):
            point = editor.tf.points[editor.selected]
            g.text(f"point {editor.selected + 1}: {point[0]:.4g}, opacity {point[4]:.2f}")
            rgb = g.color_edit_3("##tf colour", point[1:4])
            if any(np.float32(a) != np.float32(b) for a, b in zip(rgb, point[1:4])):
                changes["@tf_colour"] = tuple(float(c) for c in rgb)
        for name in PRESETS:
            if g.button(f"{name}##tf"):
                changes["@tf_preset"] = name

    def overlay(self, viewer: Viewer) -> None:
        """The transfer-function strip over the bottom of the view: histogram, frame,
        opacity curve, colour bar and points (canvas lines, triangles and circles)."""
        editor = viewer.editor
        if editor is None or not editor.visible:
            return
        if self._strip is None:
            self._strip = _StripFields(self.ti)
        width, height = self.window.get_window_shape()
        view = max(width - PANEL_PIXELS, 1)

        def place(points):
            return [((PANEL_PIXELS + x * view) / max(width, 1), y) for x, y in points]

        geometry = editor.geometry()
        strip = self._strip
        grey, white = (0.45, 0.45, 0.5), (0.95, 0.95, 0.95)
        segments = [(place(geometry.histogram), grey), (place(geometry.frame), grey),
                    (place(geometry.curve), white)]
        strip.lines([p for points, _ in segments for p in points],
                    [c for points, c in segments for _ in points])
        self.canvas.lines(strip.line_vertices, 0.003, per_vertex_color=strip.line_colours)
        triangles, colours = [], []
        y0 = STRIP[1]
        for xa, xb, ca, cb in geometry.bar:  # the colour bar just under the strip
            a, b, c, d = place([(xa, y0 - 0.02), (xb, y0 - 0.02), (xb, y0), (xa, y0)])
            triangles += [a, b, c, a, c, d]
            colours += [ca, cb, cb, ca, cb, ca]
        strip.triangles(triangles, colours)
        self.canvas.triangles(strip.triangle_vertices, per_vertex_color=strip.triangle_colours)
        points = place(geometry.points)
        if geometry.selected is not None and geometry.selected < len(points):
            strip.selected([points[geometry.selected]], [white])
            self.canvas.circles(strip.selected_vertex, 9.0 / max(height, 1),
                                per_vertex_color=strip.selected_colour)
        strip.circles(points, geometry.colours)
        # a circle's radius is a fraction of the window's height (not pixels, as Taichi's
        # docstring says: measured)
        self.canvas.circles(strip.circle_vertices, 6.0 / max(height, 1),
                            per_vertex_color=strip.circle_colours)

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
                g.text(f"{sel} {control.param}{key}")
                got = g.color_edit_3(f"##{control.param}", rgb)
                for i, (a, b) in enumerate(zip(got, rgb)):
                    if np.float32(a) != np.float32(b):
                        changes[f"{control.param}.{'xyz'[i]}"] = float(a)
                continue
            if control.param in done:
                continue
            current = values.get(control)
            if control.kind == "bool":
                got = g.checkbox(f"{mark} {control.label}{key}##{control.label}", bool(current))
                if got != current:
                    changes[control.label] = got
                continue
            # the label on a line of its own: a slider takes the panel's width, and a label
            # beside it was cut off (`tf_width [` in tf_phong.py)
            g.text(f"{mark} {control.label}{key}")
            label = f"##{control.label}"
            if control.kind == "int":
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


class _StripFields:
    """Fields of fixed size for the strip's vertices and colours (made once: freeing a
    field's SNode tree would make Taichi drop every compiled kernel); vertices not used
    are put off the window."""

    #: a table source (a PNG's 256 entries) gives as many points
    POINTS = 260
    LINES, TRIANGLES, CIRCLES = 2 * BINS + 8 + 2 * (POINTS + 1), 6 * (POINTS + 1), POINTS

    def __init__(self, ti):
        vec2, vec3 = (lambda n: ti.Vector.field(2, ti.f32, n)), (
            lambda n: ti.Vector.field(3, ti.f32, n))
        self.line_vertices, self.line_colours = vec2(self.LINES), vec3(self.LINES)
        self.triangle_vertices = vec2(self.TRIANGLES)
        self.triangle_colours = vec3(self.TRIANGLES)
        self.circle_vertices, self.circle_colours = vec2(self.CIRCLES), vec3(self.CIRCLES)
        self.selected_vertex, self.selected_colour = vec2(1), vec3(1)

    @staticmethod
    def _fill(vertices, colours, points, rgb, size: int) -> None:
        xy = np.full((size, 2), -2.0, np.float32)
        rgb_out = np.zeros((size, 3), np.float32)
        count = min(len(points), size)
        if count:
            xy[:count] = np.asarray(points[:count], np.float32)
            rgb_out[:count] = np.asarray(rgb[:count], np.float32)
        vertices.from_numpy(xy)
        colours.from_numpy(rgb_out)

    def lines(self, points, rgb) -> None:
        self._fill(self.line_vertices, self.line_colours, points, rgb, self.LINES)

    def triangles(self, points, rgb) -> None:
        self._fill(self.triangle_vertices, self.triangle_colours, points, rgb, self.TRIANGLES)

    def circles(self, points, rgb) -> None:
        self._fill(self.circle_vertices, self.circle_colours, points, rgb, self.CIRCLES)

    def selected(self, points, rgb) -> None:
        self._fill(self.selected_vertex, self.selected_colour, points, rgb, 1)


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
