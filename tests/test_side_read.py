"""A first load reads its volumes in a second process while its kernel compiles
(`shadie_ti/side_read.py`): the same image and the same warnings as a read in the
process, a child that dies is read for, a data error is the same error.

A load reads aside only before Taichi starts in its process, so each case is a fresh
process (a small script that loads, renders and writes the image as `.npy`, as `shadie
render` would load); the reference is this
process's load of the same shader, which Taichi has started (so it reads in place:
checked too). The data are written here: a DICOM CT and an RT Structure Set of a
planning export (the CT streamed slice by slice, the ROI's signed distance computed
when streamed), a 4D `.npy` holding NaN (a warning, `outside=`), and a cubic query on a
prefiltered copy of the CT (B-spline coefficients in the stored layout).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import shadie_ti
from shadie_ti.errors import DataError
from shadie_ti.runtime import init_taichi
from shadie_ti.volumes4d.writers import RoiSpec, uid, write_dicom_series, write_rt_struct

GRID = (64, 56, 40)
SHADER = """ct = data3d('plan', series='Planning CT')
smooth = data3d('plan', series='Planning CT', prefilter=True)
itv = data3d('plan', roi='Tumour')
motion = data4d('motion.npy', outside=-1)
gain = float_param(1.0, 0.0, 2.0)
total = 0.0
for t in linspace(0.0, 1.0, 48):
    P = (1 - t) * S + t * E
    inside = 1.0 if linear_query_3d(itv, P) < 0 else 0.0
    total += 0.0001 * linear_query_3d(ct, P) + 0.001 * cubic_query_3d(smooth, P) * inside
    total += 0.01 * linear_query_4d(motion, P, 0.5 * frame_count(motion))
return total * gain
"""
#: the child of a load in a fresh process: the image and what the load says of itself
CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    import shadie_ti
    shader = shadie_ti.load(sys.argv[1])
    frame = shader.render(24, 20, yaw=30, pitch=10)
    np.save(sys.argv[2], frame.rgba)
    print(json.dumps({"aside": list(shader.binding.read_aside),
                      "warnings": [str(w) for w in shader.warnings]}))
""")


@pytest.fixture(scope="module")
def planning(tmp_path_factory) -> Path:
    """The shader beside its data: a CT series and its structure set in `plan/`, and a
    4D `.npy` with NaN."""
    folder = tmp_path_factory.mktemp("side")
    affine = np.diag([1.2, 1.3, 2.0, 1.0])
    affine[:3, 3] = (-38.0, -36.0, -40.0)
    x, y, z = np.meshgrid(*(np.arange(n, dtype=np.float32) for n in GRID), indexing="ij")
    ct = (40 * np.sin(x / 5) * np.cos(y / 7) + 8 * z - 500).astype(np.float32)
    series = uid(31, 1)
    write_dicom_series(folder / "plan", ct, affine, study=uid(31), series=series,
                       frame_of_reference=uid(31, 9), description="Planning CT")
    tumour = ((x - 30) ** 2 / 81 + (y - 25) ** 2 / 64 + (z - 20) ** 2 / 36) < 1
    write_rt_struct(folder / "plan" / "RS.dcm",
                    [RoiSpec("Tumour", "GTV", (255, 0, 0), mask=tumour)], affine,
                    study=uid(31), series=uid(31, 2), frame_of_reference=uid(31, 9),
                    image_series=series, slices=GRID[2])
    motion = np.stack([np.cos(x / 9 + f) + z / 40 for f in range(3)]).astype(np.float32)
    motion[1, 10:14, 20:30, 5:9] = np.nan
    np.save(folder / "motion.npy", motion)
    (folder / "shader.py").write_text(SHADER)
    return folder / "shader.py"


def fresh_load(shader: Path, tmp_path: Path, **env: str) -> tuple[np.ndarray, dict]:
    """The shader loaded and rendered in a process of its own (empty caches)."""
    out = tmp_path / "image.npy"
    environment = dict(os.environ, SHADIE_CACHE_DIR=str(tmp_path / "cache"),
                       TI_OFFLINE_CACHE_FILE_PATH=str(tmp_path / "taichi"), **env)
    done = subprocess.run([sys.executable, "-c", CHILD, str(shader), str(out)],
                          capture_output=True, text=True, env=environment, timeout=240)
    assert done.returncode == 0, done.stderr
    return np.load(out), json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def reference(planning):
    """This process's load, Taichi started first: the values are read in place."""
    init_taichi("cpu")
    shader = shadie_ti.load(planning)
    frame = shader.render(24, 20, yaw=30, pitch=10)
    assert shader.binding.read_aside == ()
    return frame.rgba, [str(w) for w in shader.warnings]


def test_a_first_load_reads_its_volumes_aside_into_the_same_image(planning, reference,
                                                                   tmp_path):
    rgba, said = fresh_load(planning, tmp_path)
    assert said["aside"] == ["ct", "smooth", "itv", "motion"]
    np.testing.assert_array_equal(rgba, reference[0])
    assert said["warnings"] == reference[1]
    assert any("NaN" in w for w in said["warnings"])  # the 4D file's, said as before
    assert np.isfinite(rgba).all() and rgba[..., :3].std() > 0  # not an empty picture


def test_a_reader_that_dies_leaves_its_volumes_to_the_load(planning, reference, tmp_path):
    rgba, said = fresh_load(planning, tmp_path, SHADIE_FORK_FAIL="1")
    assert said["aside"] == []
    np.testing.assert_array_equal(rgba, reference[0])
    assert said["warnings"] == reference[1]


def test_a_data_error_met_aside_is_the_loads_error(planning, tmp_path):
    """int16 storage of values that are not whole numbers: found while streaming."""
    text = planning.read_text().replace("series='Planning CT')", "series='Planning CT', "
                                        "scale=0.3, dtype='int16')", 1)
    broken = planning.with_name("broken.py")
    broken.write_text(text)
    with pytest.raises(DataError) as here:
        shadie_ti.load(broken)
    out = tmp_path / "image.npy"
    done = subprocess.run([sys.executable, "-c", CHILD, str(broken), str(out)],
                          capture_output=True, text=True, timeout=240,
                          env=dict(os.environ, SHADIE_CACHE_DIR=str(tmp_path / "cache")))
    assert done.returncode == 1 and not out.exists()
    assert str(here.value) in done.stderr
    assert "whole numbers" in str(here.value)
