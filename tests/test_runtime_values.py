"""Values a shader makes at run time that are not numbers, and a Taichi runtime the
caller already made.

- NaN and infinity in a shader's result stay in `Frame.rgba` and EXR, show magenta in
  PNG (and on screen), and `render` counts them and says so;
- a 4D query at a NaN, infinite or huge frame index reads a frame that exists;
- `load` uses the Taichi runtime a script initialised (same arch) without resetting it:
  the script's own fields keep their values (in a subprocess: this one has its runtime).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from PIL import Image

from shadie_ti.cli import main
from shadie_ti.frames import NOT_FINITE_RGB, read_exr

from .render_helpers import load_shader, scene_box


def test_nan_and_infinity_are_kept_counted_and_shown_magenta(tmp_path, capsys):
    source = ("vol = data3d('vol.npy')\n"
              "x = S.x - 0.5\n"
              "if S.y > 0.75:\n"
              "    return float3(1 / (x - x))\n"        # 0/0 and x/0: NaN (x = 0) or inf
              "return float3(sqrt(x) + 1 / (x + 1))\n")  # NaN where x < 0
    shape = (16, 16, 16)
    shader = load_shader(tmp_path, source, {"vol": np.zeros(shape, np.float32)})
    frame = shader.render(16, 12, view="z")
    lo, hi = scene_box(shape)
    x = lo[0] + (np.arange(16) + 0.5) / 16 * (hi[0] - lo[0]) - 0.5
    y = lo[1] + (np.arange(12) + 0.5) / 12 * (hi[1] - lo[1])
    X, Y = np.meshgrid(x, y)
    with np.errstate(all="ignore"):
        want = np.where(Y > 0.75, 1 / (X - X), np.sqrt(X) + 1 / (X + 1))
    bad = ~np.isfinite(want)
    assert 0 < bad.sum() < bad.size
    got = frame.rgba[..., 0]
    assert (~np.isfinite(got) == bad).all()
    np.testing.assert_allclose(got[~bad], want[~bad], rtol=1e-5)
    assert frame.metadata["not_finite"] == bad.sum()
    shader.render(16, 12, view="z").save(tmp_path / "a.png")
    png = np.asarray(Image.open(tmp_path / "a.png"))
    assert (png[bad] == np.array(NOT_FINITE_RGB) * 255).all()
    assert not (png[~bad] == np.array(NOT_FINITE_RGB) * 255).all(axis=-1).any()
    # the CLI: the EXR keeps them, the message counts them
    assert main(["render", str(tmp_path / "shader.py"), "-o", str(tmp_path / "a.exr"),
                 "--size", "16x12", "--view", "z"]) == 0
    err = capsys.readouterr().err
    assert f"warning: {bad.sum()} of 192 pixels are not finite" in err
    assert "kept as NaN or infinity in the EXR" in err
    exr = read_exr(tmp_path / "a.exr")[..., 0]
    assert (np.isnan(exr) == np.isnan(want)).all() and (np.isinf(exr) == np.isinf(want)).all()


def test_a_4d_query_at_a_frame_that_is_not_a_number_reads_a_frame_that_exists(tmp_path):
    frames = np.stack([np.full((4, 4, 4), 10.0 * (f + 1), np.float32) for f in range(5)])
    source = ("w = data4d('w.npy', periodic={periodic})\n"
              "f = float_param(0, -1e38, 1e38)\n"
              "k = int_param(0, 0, 3)\n"
              "frame = f\n"
              "if k == 1:\n    frame = sqrt(-1.0)\n"
              "if k == 2:\n    frame = 1 / 0.0\n"
              "if k == 3:\n    frame = -1 / 0.0\n"
              "return linear_query_4d(w, (S + E) / 2, frame)\n")
    for periodic in (True, False):
        shader = load_shader(tmp_path, source.format(periodic=periodic), {"w": frames},
                             name=f"q{periodic}.py")
        for k, f in [(1, 0), (2, 0), (3, 0), (0, 1e30), (0, -1e30), (0, 3e9), (0, 2.5)]:
            value = shader.render(1, 1, view="z", params={"k": k, "f": f}).rgba[0, 0, 0]
            assert np.isfinite(value), (periodic, k, f)
            assert 10 <= value <= 50, (periodic, k, f, value)
            if k == 1 or k and periodic:  # NaN reads frame 0; infinity wraps to NaN
                assert value == 10
            elif k:  # clamped: +inf is the last frame, -inf the first
                assert value == (50 if k == 2 else 10)
        assert shader.render(1, 1, view="z", params={"f": 2.5}).rgba[0, 0, 0] == \
            pytest.approx(35)


SCRIPT = """
import json, sys, warnings
import numpy as np
import taichi as ti
ti.init(arch=ti.cpu, fast_math={fast_math}, log_level=ti.WARN)
mine = ti.field(ti.f32, shape=8)
mine.from_numpy(np.arange(8, dtype=np.float32))
import shadie_ti
out = {{}}
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    shader = shadie_ti.load(sys.argv[1], arch={arch!r})
    out["value"] = float(shader.render(1, 1, view="z").rgba[0, 0, 0])
out["warnings"] = [str(w.message) for w in caught]
out["mine"] = mine.to_numpy().tolist()
mine[3] = 30.0
out["mine_after"] = float(mine[3])
print(json.dumps(out))
"""


def run_script(tmp_path, arch: str, fast_math: bool) -> subprocess.CompletedProcess:
    np.save(tmp_path / "vol.npy", np.full((4, 4, 4), 7.0, np.float32))
    (tmp_path / "s.py").write_text("vol = data3d('vol.npy')\n"
                                   "return linear_query_3d(vol, (S + E) / 2)\n")
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent(SCRIPT.format(arch=arch, fast_math=fast_math)))
    return subprocess.run([sys.executable, str(script), str(tmp_path / "s.py")],
                          capture_output=True, text=True, timeout=300)


def test_load_uses_the_runtime_a_script_initialised(tmp_path):
    run = run_script(tmp_path, "cpu", fast_math=False)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["value"] == 7.0 and out["warnings"] == []
    assert out["mine"] == list(range(8)) and out["mine_after"] == 30.0  # not freed


def test_a_runtime_with_other_settings_is_used_with_a_warning(tmp_path):
    run = run_script(tmp_path, "cpu", fast_math=True)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["value"] == 7.0 and out["mine"] == list(range(8))
    assert len(out["warnings"]) == 1 and "fast_math=True" in out["warnings"][0]


def test_another_arch_than_the_scripts_is_a_clear_error(tmp_path):
    run = run_script(tmp_path, "vulkan", fast_math=False)
    assert run.returncode == 1
    assert "Taichi was initialised in this process for cpu" in run.stderr
    assert "load with arch='cpu'" in run.stderr
