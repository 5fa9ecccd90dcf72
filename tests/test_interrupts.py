"""Long renders stop when asked: `shadie render` launches its kernel in bounded pieces
(`Shader.render_in_pieces`), so Ctrl-C and SIGTERM take effect within about a second,
with a one-line message, no traceback and no output file; the pieces make exactly the
image one launch makes."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from shadie_ti.runtime import Stopped

from .render_helpers import load_shader

SLOW = """\
vol = data3d('vol.npy')
n = float_param(30000, 1, 1e9)
m = 0.0
for t in linspace(0, 1, n):
    m = max(m, linear_query_3d(vol, (1 - t) * S + t * E) * (1 + 0 * t))
return m
"""


@pytest.fixture
def slow(tmp_path):
    volume = np.random.default_rng(1).random((12, 12, 12)).astype(np.float32)
    shader = load_shader(tmp_path, SLOW, {"vol": volume}, name="slow.py")
    return tmp_path, shader


def test_pieces_make_the_same_image(slow):
    _, shader = slow
    whole = shader.render(23, 17, yaw=20, pitch=10, params={"n": 500}).rgba
    pieces = shader.render_in_pieces(23, 17, yaw=20, pitch=10, params={"n": 500},
                                     budget=1e-4)  # one row a launch
    np.testing.assert_array_equal(pieces.rgba, whole)
    calls = []
    with pytest.raises(Stopped):
        shader.render_in_pieces(23, 17, params={"n": 500}, budget=1e-4,
                                stop=lambda: calls.append(1) or len(calls) > 3)
    assert len(calls) == 4


@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_long_render_stops_within_a_second(slow, signum, status):
    import shadie_ti

    folder, _ = slow
    out = folder / "long.png"
    # compiled here first, so the subprocess finds its kernel in the offline cache and is
    # rendering, not compiling, when the signal comes
    shadie_ti.load(folder / "slow.py", skip=False).render(2, 2, params={"n": 10})
    # about a minute of work at 160x160 on this machine: far longer than the wait below
    process = subprocess.Popen([sys.executable, "-m", "shadie_ti", "render",
                                str(folder / "slow.py"), "-o", str(out), "--size", "160x160",
                                "--set", "n=300000", "--no-skip"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(5)  # started, loaded, rendering
    assert process.poll() is None, process.communicate()
    sent = time.monotonic()
    process.send_signal(signum)
    _, err = process.communicate(timeout=30)
    waited = time.monotonic() - sent
    assert process.returncode == status, err
    assert waited < 2.0, waited
    assert "nothing was written" in err and "Traceback" not in err
    assert not out.exists() and not list(folder.glob(".long*"))
