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
    slider per component; yaw and pitch sliders (unless `view=` is given) and a time
    slider when the shader reads T. `render_kwargs` go to every `render` (`params=`,
    `yaw=`, `pitch=` and `time=` set the controls' first values).

    The box has `controls` (name -> widget; 'yaw', 'pitch', 'time' included), `image`,
    `status` (an HTML line showing the last error) and `update()` (render again)."""
    try:
        import ipywidgets as widgets
    except ImportError:
        raise ImportError(INSTALL_HINT) from None

    kwargs = dict(render_kwargs)
    start = shader.param_values(kwargs.pop("params", None))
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

    def update(change=None) -> None:
        camera = {key: controls[key].value for key in ("yaw", "pitch", "time")
                  if key in controls}
        params = {name: _control_value(controls[name], shader.params[name])
                  for name in shader.params}
        try:
            frame = shader.render(width, height, **{**kwargs, **camera}, params=params)
        except Exception as err:  # noqa: BLE001 - shown beside the image, not lost in a log
            status.value = f"<span style='color:#b00'>{escape(str(err))}</span>"
            return
        status.value = ""
        image.value = frame._repr_png_()

    for control in controls.values():
        for widget in _widgets_of(control):
            widget.observe(update, names="value")
    update()
    box = widgets.HBox([image, widgets.VBox([*controls.values(), status])])
    box.controls = controls
    box.image = image
    box.status = status
    box.update = update
    return box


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

