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

from shadie_ti.pieces import PIECE_SECONDS, Stopped

from .render_helpers import load_shader

SLOW = """\
vol = data3d('vol.npy')
n = float_param(30000, 1, 1e9)
m = 0.0
for t in linspace(0, 1, n):
    m = max(m, linear_query_3d(vol, (1 - t) * S + t * E) * (1 + 0 * t))
return m
"""


#: seconds from the signal to the exit, at most: the piece in flight, at most twice its
#: budget (the floor of the estimate is half what the probe's pixels cost,
#: tests/test_pieces.py), twice again for a machine that turns half as fast during it (a
#: piece is sized by the one before), and 0.5 s for the handler, the message and the exit
#: (under 0.06 s here: SIGTERM's shortest whole wait, on 2 shared cores and on one core shared
#: with a busy loop). Measured: 0.19-0.24 s (SIGINT), 0.06-0.27 s (SIGTERM), as the signal
#: lands early or late in its piece. The typical wait of a bigger render (0.16 s) is
#: measured by hand, docs/reliability.md
STOP_SECONDS = 2 * 2 * PIECE_SECONDS + 0.5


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
    # `shadie render` as `python -m shadie_ti` runs it from a terminal: with Python's
    # Ctrl-C handler. A suite started in the background (`make test &`) has SIGINT and
    # SIGQUIT ignored, as a shell does for background jobs, and a child inherits that:
    # Python then installs no handler, and the command rightly ignores SIGINT (the masks of
    # /proc said so when this test failed that way). And every thread's stack dumped on
    # SIGUSR1: where a signal goes unanswered, the failure says where the command was.
    command = ("import faulthandler, signal, sys; faulthandler.register(signal.SIGUSR1); "
               "signal.signal(signal.SIGINT, signal.default_int_handler); "
               "sys.argv[0] = 'shadie'; from shadie_ti.cli import entry; entry()")
    process = subprocess.Popen([sys.executable, "-c", command, "render",
                                str(folder / "slow.py"), "-o", str(out), "--size", "160x160",
                                "--set", "n=300000", "--no-skip"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # started, loaded, rendering: the same command renders 2x2 and exits in 1.1-1.7 s here,
    # also on one core shared with a busy loop
    time.sleep(5)
    assert process.poll() is None, process.communicate()
    sent = time.monotonic()
    before = _signal_state(process.pid)
    process.send_signal(signum)
    try:
        _, err = process.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        after = _signal_state(process.pid)
        process.send_signal(signal.SIGUSR1)
        time.sleep(2)
        process.kill()
        _, err = process.communicate()
        raise AssertionError(f"no answer to {signum.name} in 30 s; its signal state before "
                             f"{before} and after {after}; its stacks:\n{err}") from None
    waited = time.monotonic() - sent
    assert process.returncode == status, err
    assert waited < STOP_SECONDS, waited
    assert "nothing was written" in err and "Traceback" not in err
    assert not out.exists() and not list(folder.glob(".long*"))


def _signal_state(pid: int) -> dict[str, list[str]]:
    """The Sig* lines of /proc for the process and each of its threads (masks in hex)."""
    from pathlib import Path

    state: dict[str, list[str]] = {}
    for status in sorted(Path(f"/proc/{pid}/task").glob("*/status")):
        try:
            lines = status.read_text().splitlines()
        except OSError:
            continue
        state[status.parent.name] = [line.replace("\t", " ") for line in lines
                                     if line.startswith(("Sig", "Shd"))]
    return state


def test_check_warns_of_loops_that_can_run_too_long(tmp_path):
    """`long-loop`: a literal count, or a parameter's declared range, above 100,000 a ray
    (nested loops multiplied); the shipped shaders get none; a count the check cannot
    bound (data, time) gets none either."""
    from pathlib import Path

    from shadie_ti.pipeline import compile

    source = ("ct = data4d('x.npy')\n"
              "step = float_param(0.004, 0.00001, 0.01, 'S')\n"
              "n = int_param(10, 1, 1000)\n"
              "for t in linspace(0, 1, 1e8):\n    pass\n"                 # 4: a literal
              "steps = length(E - S) / step\n"
              "for t in linspace(jitter / steps, 1, steps):\n"           # 7: step's range
              "    for i in range(n):\n        pass\n"                    # 8: x 1000
              "for i in range(0, 200000, 2):\n    pass\n"                 # 100,000: fine
              "for i in range(frame_count(ct) * 1000000):\n    pass\n"    # unknown: none
              "for t in linspace(0, 1, T * 1e9):\n    pass\n"            # unknown: none
              "return 0\n")
    warnings = [d for d in compile(tmp_path / "s.py", source=source).diagnostics
                if d.code == "long-loop"]
    assert [d.span.line for d in warnings] == [4, 7, 8]
    assert "100,000,000 times per ray (as written)" in warnings[0].message
    assert "173,205 times per ray" in warnings[1].message and "'step'" in warnings[1].message
    assert "173,205,000 times" in warnings[2].message
    # what the bounds cannot know stays unknown, without an error (found by the fuzzer)
    for unknown in ("a = floor(T)\nb = ceil(-T)\nfor i in range(int(floor(T) * 1e30)):\n"
                    "    pass\nfor t in linspace(0, 1, T * 1e30):\n    pass\n"
                    "return a + b\n",):
        assert not [d for d in compile(tmp_path / "u.py", source=unknown).diagnostics
                    if d.code == "long-loop"]
    shipped = Path(__file__).parent.parent / "shaders"
    for path in sorted(shipped.glob("*.py")):
        assert not [d for d in compile(path).diagnostics if d.code == "long-loop"], path
