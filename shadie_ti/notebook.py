"""Jupyter: `interact(shader)`, a render beside sliders built from the declarations.

`Frame._repr_png_` and `Shader._repr_html_` (in `runtime`) make frames and shaders
show themselves in a notebook; this module adds the widget. Each control writes a
parameter (or the camera, or T) and re-renders: nothing recompiles.

ipywidgets is imported inside `interact` only (the optional extra `notebook`), so
importing shadie_ti never imports it. Knows nothing of Taichi: it calls `render`.
"""

from __future__ import annotations

from html import escape
from typing import Any

INSTALL_HINT = "Shader.interact() needs ipywidgets: pip install shadie-ti[notebook]"
#: steps across a float slider's range
SLIDER_STEPS = 200
#: the time slider's range in seconds when the shader reads T
TIME_RANGE = (0.0, 10.0)


def interact(shader, width: int = 384, height: int = 384, **render_kwargs):
    """A widget box: the image (an `ipywidgets.Image` of `width` x `height` PNG) and a
    control per parameter: FloatSlider / IntSlider over the declared range, Checkbox for
    `bool_param`, a ColorPicker for a float3 whose range lies within [0, 1], else a
    slider per component; a `TransferEditor` per transfer function (`tf_param`); yaw
    and pitch sliders (unless `view=` is given) and a time slider when the shader reads
    T. `render_kwargs` go to every `render` (`params=`, `yaw=`, `pitch=` and `time=` set
    the controls' first values).

    The box has `controls` (name -> widget or editor; 'yaw', 'pitch', 'time' included),
    `image`,
    `status` (an HTML line showing the last error) and `update()` (render again)."""
    try:
        import ipywidgets as widgets
    except ImportError:
        raise ImportError(INSTALL_HINT) from None

    kwargs = dict(render_kwargs)
    start_tf = kwargs.pop("params", None)
    start = shader.param_values(start_tf)
    controls: dict[str, Any] = {}  # ipywidgets has no type information
    for name, param in shader.params.items():
        controls[name] = _param_control(widgets, param, start[name])
    if kwargs.get("view") is None:
        controls["yaw"] = widgets.FloatSlider(value=float(kwargs.pop("yaw", 0.0)), min=-180,
                                              max=180, step=1, description="yaw",
                                              continuous_update=False)
        controls["pitch"] = widgets.FloatSlider(value=float(kwargs.pop("pitch", 0.0)), min=-89,
                                                max=89, step=1, description="pitch",
                                                continuous_update=False)
    if shader.uses_time:
        time = float(kwargs.pop("time", 0.0))
        controls["time"] = widgets.FloatSlider(value=time, min=min(TIME_RANGE[0], time),
                                               max=max(TIME_RANGE[1], time), step=0.05,
                                               description="time (s)", continuous_update=False)
    image = widgets.Image(format="png", width=width, height=height)
    status = widgets.HTML()
    editors = {name: TransferEditor(widgets, tf, lambda: update())
               for name, tf in shader.transfer_values(start_tf).items()}
    controls.update(editors)

    def update(change=None) -> None:
        camera = {key: controls[key].value for key in ("yaw", "pitch", "time")
                  if key in controls}
        params = {name: _control_value(controls[name], shader.params[name])
                  for name in shader.params}
        params.update({name: editor.tf for name, editor in editors.items()})
        try:
            frame = shader.render(width, height, **{**kwargs, **camera}, params=params)
        except Exception as err:  # noqa: BLE001 - shown beside the image, not lost in a log
            status.value = f"<span style='color:#b00'>{escape(str(err))}</span>"
            return
        status.value = ""
        image.value = frame._repr_png_()

    for name, control in controls.items():
        if name in editors:
            continue  # an editor calls `update` itself, once per edit
        for widget in _widgets_of(control):
            widget.observe(update, names="value")
    update()
    box = widgets.HBox([image, widgets.VBox(
        [c.box if isinstance(c, TransferEditor) else c for c in controls.values()] + [status])])
    box.controls = controls
    box.image = image
    box.status = status
    box.update = update
    return box


class TransferEditor:
    """A transfer function's editor in a notebook (`tf_param`): the same edits as the
    viewer's strip, as widgets: a preset menu, a point menu, the point's value (across
    the range) and opacity sliders and its colour, add and remove buttons, and a colour
    bar of the table (RGB over the checkerboard its opacity shows). `tf` is the
    transfer function shown; each edit calls `changed()` once."""

    def __init__(self, widgets, tf, changed):
        from .transfer import PRESETS

        self.tf = tf
        self.changed = changed
        self._quiet = False
        self.preset = widgets.Dropdown(options=["(points)", *PRESETS], value="(points)",
                                       description="preset")
        self.point = widgets.Dropdown(options=self._point_options(), value=0,
                                      description="point")
        step = (tf.hi - tf.lo) / SLIDER_STEPS
        self.value = widgets.FloatSlider(min=tf.lo, max=tf.hi, step=step, description="value",
                                         continuous_update=False, readout_format=".4g")
        self.opacity = widgets.FloatSlider(min=0.0, max=1.0, step=0.005,
                                           description="opacity", continuous_update=False)
        self.colour = widgets.ColorPicker(description="colour", concise=False)
        self.add = widgets.Button(description="add point")
        self.remove = widgets.Button(description="remove point")
        self.bar = widgets.Image(format="png", width=256, height=16)
        self._show_point()
        self.preset.observe(self._preset, names="value")
        self.point.observe(lambda change: self._show_point(), names="value")
        for widget in (self.value, self.opacity, self.colour):
            widget.observe(self._edit, names="value")
        self.add.on_click(self._add)
        self.remove.on_click(self._remove)
        self.box = widgets.VBox([self.preset, self.point, self.value, self.opacity,
                                 self.colour, widgets.HBox([self.add, self.remove]),
                                 self.bar])

    def _point_options(self):
        return [(f"{i + 1}: {p[0]:.4g}", i) for i, p in enumerate(self.tf.points)]

    def _show_point(self) -> None:
        """The selected point into the widgets (no edit)."""
        self._quiet = True
        try:
            p = self.tf.points[self.point.value]
            self.value.value, self.opacity.value = p[0], p[4]
            self.colour.value = _hex(p[1:4])
            self.bar.value = _table_png(self.tf.table())
        finally:
            self._quiet = False

    def _set(self, tf, selected: int) -> None:
        self.tf = tf
        self._quiet = True
        try:
            self.point.options = self._point_options()
            self.point.value = min(selected, len(tf.points) - 1)
        finally:
            self._quiet = False
        self._show_point()
        self.changed()

    def _edit(self, change=None) -> None:
        if self._quiet:
            return
        i = self.point.value
        self._set(self.tf.moved(i, value=float(self.value.value),
                                rgb=_rgb(self.colour.value, self.tf.points[i][1:4]),
                                opacity=float(self.opacity.value)), i)

    def _add(self, button=None) -> None:
        """A point halfway between the selected one and the next (or the previous)."""
        points = self.tf.points
        i = self.point.value
        j = i + 1 if i + 1 < len(points) else i - 1
        if j < 0:
            new = (self.tf.lo + 0.5 * (self.tf.hi - self.tf.lo), *points[0][1:])
        else:
            new = tuple((x + y) / 2 for x, y in zip(points[i], points[j]))
        self._set(*self.tf.added(new))

    def _remove(self, button=None) -> None:
        if len(self.tf.points) > 1:
            self._set(self.tf.without(self.point.value), self.point.value)

    def _preset(self, change) -> None:
        from .transfer import preset

        if change["new"] != "(points)":
            self._set(preset(change["new"], self.tf.lo, self.tf.hi), 0)


def _table_png(table) -> bytes:
    """A transfer function's table as a colour bar: its colour over a checkerboard, by its
    opacity."""
    import io

    import numpy as np
    from PIL import Image

    checks = ((np.arange(16)[:, None] // 4 + np.arange(256)[None, :] // 4) % 2) * 0.3 + 0.35
    alpha = table[None, :, 3:4]
    rgb = table[None, :, :3] * alpha + checks[..., None] * (1 - alpha)
    out = io.BytesIO()
    Image.fromarray((np.clip(rgb, 0, 1) * 255).astype(np.uint8), "RGB").save(out, "PNG")
    return out.getvalue()


def _rgb(text: str, default) -> tuple[float, float, float]:
    value = text.lstrip("#")
    try:
        return tuple(int(value[i:i + 2], 16) / 255.0 for i in (0, 2, 4))  # type: ignore
    except ValueError:  # a colour typed by name
        return tuple(default)


def _param_control(widgets, param, value):
    label = param.name + (f" ({param.key})" if param.key else "")
    if param.kind == "bool_param":
        return widgets.Checkbox(value=bool(value), description=label)
    if param.kind == "int_param":
        return widgets.IntSlider(value=int(value), min=int(param.min), max=int(param.max),
                                 description=label, continuous_update=False)
    if param.size == 1:
        return _float_slider(widgets, float(value), param.min, param.max, label)
    if param.size == 3 and 0 <= param.min and param.max <= 1:
        return widgets.ColorPicker(value=_hex(value), description=label, concise=False)
    return widgets.HBox([_float_slider(widgets, float(v), param.min, param.max,
                                       f"{label}.{'xyzw'[i]}") for i, v in enumerate(value)])


def _float_slider(widgets, value: float, low: float, high: float, label: str):
    step = (high - low) / SLIDER_STEPS if high > low else 0.01
    return widgets.FloatSlider(value=value, min=low, max=high, step=step, description=label,
                               continuous_update=False, readout_format=".4g")


def _widgets_of(control) -> list:
    """The widgets whose value a control is: itself, or a row's sliders."""
    children = getattr(control, "children", None)
    return list(children) if children else [control]


def _control_value(control, param):
    if param.size > 1 and getattr(control, "children", None) is None:  # a ColorPicker
        text = control.value.lstrip("#")
        try:
            return tuple(int(text[i:i + 2], 16) / 255.0 for i in (0, 2, 4))
        except ValueError:  # a colour typed by name: the declared default
            return param.default
    if param.size > 1:
        return tuple(child.value for child in control.children)
    return control.value


def _hex(rgb) -> str:
    return "#" + "".join(f"{int(round(min(max(float(c), 0.0), 1.0) * 255)):02x}" for c in rgb)


def shader_html(shader) -> str:
    """A shader as Jupyter shows it: its name, result, arch, datasets (shape, spacing and
    extent, the value range found when they were uploaded) and parameters."""
    from pathlib import Path

    from .volumes4d.dataset import extent_text, grid_text

    def row(cells, tag="td") -> str:
        return "<tr>" + "".join(f"<{tag}>{escape(str(c))}</{tag}>" for c in cells) + "</tr>"

    def table(head, rows) -> str:
        return "<table>" + row(head, "th") + "".join(row(r) for r in rows) + "</table>"

    kinds = {d.name: d.kind for d in shader.table.datasets}
    uploaded = shader.context.datasets if getattr(shader, "context", None) else {}
    data_rows = []
    for name, data in shader.datasets.items():
        low, high = uploaded[name].data_range if name in uploaded else data.value_range
        data_rows.append((name, kinds.get(name, ""), grid_text(data), extent_text(data),
                          f"{low:.6g} .. {high:.6g}"))
    param_rows = []
    for p in shader.params.values():
        default = ", ".join(f"{v:g}" for v in p.default) if isinstance(p.default, tuple) \
            else p.default
        span = "" if p.min is None else f"{p.min:g} .. {p.max:g}"
        param_rows.append((p.name, p.type, default, span, p.key or ""))
    parts = [f"<b>{escape(Path(shader.name).name)}</b>: result {escape(shader.result_type)}, "
             f"arch {escape(shader.arch)}",
             table(("dataset", "kind", "shape", "spacing / extent (mm)", "values"),
                   data_rows) if data_rows else "<p>no datasets</p>",
             table(("parameter", "type", "default", "range", "key"), param_rows)
             if param_rows else "<p>no parameters</p>"]
    return "<div>" + "".join(parts) + "</div>"

