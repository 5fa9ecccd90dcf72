"""Notebooks (docs/python.md): frames and shaders show themselves, `interact()` builds
sliders that re-render without recompiling, and docs/tutorial.ipynb runs.

- `Frame._repr_png_` decodes to the frame's size and to its pixels, 8-bit RGB clamped
  as a PNG file is (an independent NumPy rounding).
- `Shader._repr_html_` names every dataset and parameter.
- `interact()`: a control per declaration; setting a value re-renders, the image
  changes and matches `render` with the same values, `compile_count` does not move.
  Without ipywidgets it is a one-line error; importing shadie_ti never imports it.
- The tutorial executes in a fresh python3 kernel: no cell fails, the image cells
  have PNG outputs.
"""

from __future__ import annotations

import io
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import shadie_ti

ROOT = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(5)
VOLUME = RNG.random((20, 16, 12)).astype(np.float32)
TABLE = np.stack([np.linspace(0, 1, 8)] * 4, axis=1).astype(np.float32)

SOURCE = textwrap.dedent("""\
    vol = data3d('vol.npy')
    tf = data1d_rgba('tf.npy')
    gain = float_param(1.0, 0.0, 4.0, 'G')
    steps = int_param(24, 2, 64)
    invert = bool_param(False, 'I')
    tint = float3_param(1.0, 0.5, 0.25, min=0, max=1)
    shift = float3_param(0.0, 0.0, 0.0, min=-1, max=2)
    m = 0.0
    for t in linspace(0.0, 1.0, steps):
        m = max(m, linear_query_3d(vol, (1 - t) * S + t * E))
    m = 1 - m if invert else m
    return tint * (gain * m) + shift + linear_query_1d_rgba(tf, 0.5).xyz * 0.0 + float3(T * 0.1)
    """)


@pytest.fixture(scope="module")
def shader():
    return shadie_ti.compile_source(SOURCE, name="panel.py",
                                    datasets={"vol": VOLUME, "tf": TABLE})


def test_a_frame_shows_as_its_png(shader):
    frame = shader.render(24, 18, yaw=20, params={"gain": 3.0, "shift": (-0.5, 0.2, 1.5)})
    data = frame._repr_png_()
    assert data.startswith(b"\x89PNG\r\n\x1a\n")
    image = Image.open(io.BytesIO(data))
    assert (image.size, image.mode) == ((24, 18), "RGB")
    rgb = np.clip(frame.rgba[..., :3], 0.0, 1.0)
    expected = np.floor(rgb.astype(np.float64) * 255.0 + 0.5).astype(np.uint8)
    np.testing.assert_array_equal(np.asarray(image), expected)
    assert (expected == 255).any() and (expected == 0).any()  # the clamp was exercised


def test_a_shader_shows_as_a_table_of_its_declarations(shader):
    page = shader._repr_html_()
    assert page.startswith("<div>") and page.endswith("</div>")
    for text in ("panel.py", "result float3", "arch cpu", ">vol<", ">data3d<", "20x16x12",
                 ">tf<", ">data1d_rgba<", "8 RGBA", ">gain<", ">float<", "0 .. 4", ">G<",
                 ">steps<", ">int<", ">invert<", ">boolean<", ">tint<", "1, 0.5, 0.25",
                 ">shift<", "-1 .. 2", "(no geometry)"):
        assert text in page, text
    low, high = float(VOLUME.min()), float(VOLUME.max())
    assert f"{low:.6g} .. {high:.6g}" in page


def test_interact_re_renders_without_recompiling(shader):
    pytest.importorskip("ipywidgets")
    import ipywidgets

    box = shader.interact(width=32, height=24, yaw=10)
    controls = box.controls
    assert set(controls) == {"gain", "steps", "invert", "tint", "shift", "yaw", "pitch",
                             "time"}
    assert isinstance(controls["gain"], ipywidgets.FloatSlider)
    assert (controls["gain"].min, controls["gain"].max, controls["gain"].value) == (0, 4, 1)
    assert isinstance(controls["steps"], ipywidgets.IntSlider)
    assert isinstance(controls["invert"], ipywidgets.Checkbox)
    assert isinstance(controls["tint"], ipywidgets.ColorPicker)  # a range within [0, 1]
    assert controls["tint"].value == "#ff8040"
    assert [type(w) for w in controls["shift"].children] == [ipywidgets.FloatSlider] * 3
    assert controls["yaw"].value == 10
    assert isinstance(box.image, ipywidgets.Image) and box.image.format == "png"
    count = shader.compile_count
    first = bytes(box.image.value)
    assert Image.open(io.BytesIO(first)).size == (32, 24)

    def shown() -> np.ndarray:
        return np.asarray(Image.open(io.BytesIO(bytes(box.image.value))))

    def rendered(**params) -> np.ndarray:
        values = {"gain": 1.0, "steps": 24, "invert": False, "tint": (1.0, 128 / 255, 64 / 255),
                  "shift": (0.0, 0.0, 0.0)}
        values.update(params)
        frame = shader.render(32, 24, yaw=controls["yaw"].value,
                              pitch=controls["pitch"].value, time=controls["time"].value,
                              params=values)
        return np.asarray(Image.open(io.BytesIO(frame._repr_png_())))

    controls["gain"].value = 2.5
    assert bytes(box.image.value) != first
    np.testing.assert_array_equal(shown(), rendered(gain=2.5))
    controls["invert"].value = True
    controls["shift"].children[2].value = 0.5
    np.testing.assert_array_equal(shown(), rendered(gain=2.5, invert=True, shift=(0, 0, 0.5)))
    controls["tint"].value = "#00ff00"
    controls["yaw"].value = 60
    controls["time"].value = 2.0
    np.testing.assert_array_equal(shown(), rendered(gain=2.5, invert=True, shift=(0, 0, 0.5),
                                                    tint=(0.0, 1.0, 0.0)))
    assert shader.compile_count == count
    assert box.status.value == ""
    # an axis view has no yaw and pitch; a shader without T has no time slider
    still = shadie_ti.compile_source("g = float_param(0.5)\nreturn g\n", name="still.py")
    assert set(still.interact(width=8, height=8, view="z").controls) == {"g"}


def test_interact_without_ipywidgets_says_what_to_install(shader, monkeypatch):
    monkeypatch.setitem(sys.modules, "ipywidgets", None)  # import fails
    with pytest.raises(ImportError) as raised:
        shader.interact()
    assert str(raised.value) == ("Shader.interact() needs ipywidgets: "
                                 "pip install shadie-ti[notebook]")


def test_importing_shadie_ti_never_imports_ipywidgets():
    code = ("import sys, shadie_ti, shadie_ti.runtime, shadie_ti.notebook; "
            "print('ipywidgets' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == "False"


def test_the_tutorial_notebook_runs(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    notebook = nbformat.read(ROOT / "docs" / "tutorial.ipynb", as_version=4)
    # jupyter_client runs a kernel spec of plain `python` as this interpreter
    client = nbclient.NotebookClient(notebook, timeout=180, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code and all(cell.execution_count for cell in code)
    for cell in code:
        assert not [o for o in cell.outputs if o.output_type == "error"], cell.source
    images = [cell for cell in code if "image" in cell.metadata.get("tags", [])]
    assert len(images) == 4
    for cell in images:
        pngs = [o for o in cell.outputs if "image/png" in o.get("data", {})]
        assert pngs, cell.source
    widget = code[-1].outputs[-1]["data"]
    assert "application/vnd.jupyter.widget-view+json" in widget
    assert "recompiled: False" in "".join(o.get("text", "") for c in code for o in c.outputs)


def test_interact_edits_a_transfer_function_as_the_viewer_does(tmp_path):
    """A `tf_param`'s editor in the notebook: moving a point, its colour, adding and
    removing one, a preset; each re-renders what `render` with those points gives, and
    nothing recompiles."""
    pytest.importorskip("ipywidgets")
    from shadie_ti.transfer import preset

    source = textwrap.dedent("""\
        vol = data3d('vol.npy')
        tf = tf_param('mr', 0, 1, 'F')
        result = float3(0)
        see = 1.0
        for t in linspace(0.0, 1.0, 24):
            rgba = linear_query_1d_rgba(tf, linear_query_3d(vol, (1 - t) * S + t * E))
            result += see * 0.2 * rgba.a * rgba.rgb
            see *= 1 - 0.2 * rgba.a
        return result
        """)
    shader = shadie_ti.compile_source(source, name="tf_panel.py", datasets={"vol": VOLUME})
    box = shader.interact(20, 16, yaw=10)
    editor = box.controls["tf"]
    assert editor.tf == preset("mr", 0, 1)
    count = shader.compile_count

    def shown():
        return np.asarray(Image.open(io.BytesIO(box.image.value)).convert("RGB"))

    def rendered():
        frame = shader.render(20, 16, yaw=10, pitch=0.0, params={"tf": editor.tf})
        return np.asarray(Image.open(io.BytesIO(frame._repr_png_())).convert("RGB"))

    first = shown()
    editor.point.value = 2  # (0.5, ..., 0.3)
    editor.opacity.value = 0.9
    assert editor.tf.points[2][4] == pytest.approx(0.9)
    assert not np.array_equal(first, shown())
    np.testing.assert_array_equal(shown(), rendered())
    editor.point.value = 1  # (0.2, ...): moved beyond the next point's value, held at it
    editor.value.value = 0.7
    assert editor.tf.points[1][0] == pytest.approx(0.5)
    editor.point.value = 2
    editor.colour.value = "#ff0000"
    assert editor.tf.points[2][1:4] == (1.0, 0.0, 0.0)
    np.testing.assert_array_equal(shown(), rendered())
    editor.add.click()
    assert len(editor.tf.points) == 5
    editor.remove.click()
    editor.remove.click()
    assert len(editor.tf.points) == 3
    np.testing.assert_array_equal(shown(), rendered())
    editor.preset.value = "ct_bone"
    assert editor.tf == preset("ct_bone", 0, 1)
    np.testing.assert_array_equal(shown(), rendered())
    assert shader.compile_count == count
