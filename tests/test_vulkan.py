"""The same generated kernels on Vulkan (Mesa's lavapipe here, a GPU elsewhere).

Taichi runs one architecture per process, so this runs in a subprocess. It is
skipped only where no Vulkan driver exists (`.ci/run` installs lavapipe).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

SCRIPT = textwrap.dedent("""\
    import json, sys
    import numpy as np
    import shadie_ti
    from shadie_ti.runtime import ShaderRuntimeError
    folder = sys.argv[1]
    try:
        shader = shadie_ti.load(folder + "/mip.py", arch="vulkan")
    except ShaderRuntimeError as err:
        print(json.dumps({"unavailable": str(err)}))
        sys.exit(0)
    mip = shader.render(40, 40, view="z").rgba[..., 0]
    tf = shadie_ti.load(folder + "/tf.py", arch="vulkan").render(24, 24, view="-y").rgba
    print(json.dumps({"arch": shader.arch, "mip": mip.tolist(), "tf": tf.tolist()}))
    """)


def test_vulkan_renders_what_the_cpu_renders(tmp_path):
    rng = np.random.default_rng(11)
    volume = rng.random((40, 40, 40)).astype(np.float32)
    np.save(tmp_path / "vol.npy", volume)
    (tmp_path / "mip.py").write_text(
        "vol = data3d('vol.npy')\nm = 0.0\nfor t in linspace(0, 1, length(E - S) / 0.002):\n"
        "    m = max(m, nearest_query_3d(vol, (1 - t) * S + t * E))\nreturn m\n")
    (tmp_path / "tf.py").write_text(
        "vol = data3d('vol.npy')\nc = float3(0)\na = 1.0\nfor t in linspace(0, 1, 50):\n"
        "    v = cubic_query_3d(vol, (1 - t) * S + t * E)\n"
        "    c += a * 0.05 * float3(v, 1 - v, 0.5)\n    a *= 0.95\nreturn c\n")
    (tmp_path / "run.py").write_text(SCRIPT)
    result = subprocess.run([sys.executable, str(tmp_path / "run.py"), str(tmp_path)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    if "unavailable" in report:
        pytest.skip(f"no Vulkan driver on this machine: {report['unavailable']}")
    assert report["arch"] == "vulkan"
    np.testing.assert_array_equal(np.array(report["mip"]), volume.max(axis=2).T)
    import shadie_ti

    cpu = shadie_ti.load(tmp_path / "tf.py").render(24, 24, view="-y").rgba
    np.testing.assert_allclose(np.array(report["tf"]), cpu, atol=1e-4)
