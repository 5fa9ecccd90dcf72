"""Kernels compile with Taichi's advanced optimisations off (runtime.init_taichi: a third
to a half of the compile time, the same frame times, docs/compiled.md);
TI_ADVANCED_OPTIMIZATION=1 turns them on. Here, two shipped shaders rendered in a
subprocess with them on equal the renders of this process to float32 rounding: with IEEE
arithmetic (fast_math off) the optimisations change no result the other tests check.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

import shadie_ti

from .render_helpers import shipped_datasets

SHADER_DIR = Path(__file__).parent.parent / "shaders"
#: compositing with gradients, shading and skipping; a maximum with its skipping: the
#: code the generator emits most, at the least compile time (optimised compiles take
#: 3.6 s and 6.6 s here; lung_phases.py 9.7 s, dose4d_cut.py 9 s)
SHADERS = ("tf_phong.py", "mip.py")
VIEW = {"yaw": 30.0, "pitch": 10.0, "time": 0.3}

CHILD = """
import json, sys
import numpy as np
import shadie_ti
from shadie_ti.runtime import init_taichi
import taichi as ti
init_taichi("cpu")
jobs = json.loads(sys.argv[1])
out = {"advanced_optimization": bool(ti.lang.impl.current_cfg().advanced_optimization)}
images = {}
for name, datasets in jobs["shaders"].items():
    shader = shadie_ti.load(jobs["dir"] + "/" + name, datasets=datasets)
    images[name] = shader.render(40, 32, **jobs["view"]).rgba
    shader.close()
np.savez(jobs["out"], **images)
print(json.dumps(out))
"""


def test_optimised_kernels_render_what_the_tests_render(sample_data, tmp_path):
    import taichi as ti

    shadie_ti.load(SHADER_DIR / "mip.py", datasets=shipped_datasets(SHADER_DIR / "mip.py",
                                                                     sample_data)).close()
    assert not ti.lang.impl.current_cfg().advanced_optimization  # the default
    jobs = {"dir": str(SHADER_DIR), "view": VIEW, "out": str(tmp_path / "optimised.npz"),
            "shaders": {name: {k: str(v) for k, v in
                               shipped_datasets(SHADER_DIR / name, sample_data).items()}
                        for name in SHADERS}}
    env = dict(os.environ, TI_ADVANCED_OPTIMIZATION="1")
    env["TI_OFFLINE_CACHE_FILE_PATH"] = str(tmp_path / "ticache")  # compiled afresh
    done = subprocess.run([sys.executable, "-c", CHILD, json.dumps(jobs)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["advanced_optimization"] is True
    optimised = np.load(tmp_path / "optimised.npz")
    for name in SHADERS:
        shader = shadie_ti.load(SHADER_DIR / name,
                                datasets=shipped_datasets(SHADER_DIR / name, sample_data))
        here = shader.render(40, 32, **VIEW).rgba
        shader.close()
        assert here.std() > 0.01, name  # a picture, not a blank
        np.testing.assert_allclose(here, optimised[name], rtol=0, atol=1e-5, err_msg=name)
