"""Frames on demand (docs/data.md): with a memory budget, a 4D dataset whose frames depend
only on T and parameters keeps only the frames a render reads on the device, and the
pictures are exactly those of the fully resident dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import shadie_ti
from shadie_ti import cli
from shadie_ti.pipeline import compile as compile_shader
from shadie_ti.runtime import parse_size
from shadie_ti.to_taichi.resident import known_frames
from shadie_ti.volumes4d import DataError

FRAMES = 6
SHAPE = (20, 18, 16)
#: one padded frame of SHAPE in float32 (lib.PAD = 2 on each side)
FRAME_BYTES = 24 * 22 * 20 * 4

TWO_SITES = """\
ct = data4d('x.npy')
k = float_param(1, 0, 3, 'K')
frame = T * k
m = 0.0
for t in linspace(0, 1, 30):
    P = (1 - t) * S + t * E
    m = max(m, linear_query_4d(ct, P, frame) + 0.5 * cubic_query_4d(ct, P, frame + 2.5))
return m
"""


@pytest.fixture(scope="module")
def frames():
    rng = np.random.default_rng(4)
    return rng.random((FRAMES,) + SHAPE).astype(np.float32)


def test_renders_equal_the_resident_ones_at_every_time(frames):
    resident = shadie_ti.compile_source(TWO_SITES, datasets={"ct": frames})
    budget = 4 * FRAME_BYTES + 1000  # two query sites: two pairs
    on_demand = shadie_ti.compile_source(TWO_SITES, datasets={"ct": frames},
                                         max_memory=budget)
    assert resident.on_demand == {} and on_demand.on_demand == {"ct": 4}
    assert on_demand.context.datasets["ct"].values.shape == (4 * FRAME_BYTES // 4,)
    # forward, back, wrapping past the last frame, a parameter change, a whole frame
    for time, k in ((0.0, 1), (0.4, 1), (1.7, 1), (5.6, 1), (3.0, 1), (0.9, 2.5), (2.0, 2)):
        kwargs = {"time": time, "params": {"k": k}, "yaw": 30.0, "pitch": 10.0}
        expect = resident.render(24, 20, **kwargs).rgba
        got = on_demand.render(24, 20, **kwargs).rgba
        np.testing.assert_array_equal(got, expect)
        held = {f for f in on_demand.context.datasets["ct"].in_slot if f >= 0}
        assert len(held) <= 4
    resident.close()
    on_demand.close()


def test_everything_stays_resident_while_it_fits(frames):
    shader = shadie_ti.compile_source(TWO_SITES, datasets={"ct": frames},
                                      max_memory=FRAMES * FRAME_BYTES + 1000)
    assert shader.on_demand == {}
    shader.close()


def test_a_frame_that_depends_on_the_ray_keeps_every_frame_and_says_so(frames):
    source = TWO_SITES.replace("frame + 2.5", "frame + S.x")
    with pytest.raises(DataError) as err:
        shadie_ti.compile_source(source, datasets={"ct": frames}, max_memory=4 * FRAME_BYTES)
    message = str(err.value)
    assert "more than the" in message and "'ct' must keep every frame" in message
    assert "T and parameters" in message


@pytest.mark.parametrize("source, known", [
    ("frame = T * 2\n", True),
    ("frame = 0.0\nfor i in range(3):\n    frame = frame + 1\n", False),  # in a loop
    ("frame = T\nif S.x > 0.5:\n    frame = 1\n", False),  # in a branch
])
def test_which_frames_are_known_before_a_render(tmp_path, source, known):
    text = ("ct = data4d('x.nii')\n" + source
            + "return linear_query_4d(ct, 0.5 * (S + E), frame)\n")
    path = tmp_path / "s.py"
    path.write_text(text)
    found = known_frames(compile_shader(path).typed)
    assert ("ct" in found) is known


def test_shipped_dose_shader_has_its_frames_known():
    root = Path(__file__).resolve().parent.parent / "shaders"
    found = known_frames(compile_shader(root / "dose4d_cut.py").typed)
    assert set(found) == {"ct", "dose"}
    assert [a.target.id for a in found["ct"].assignments] == ["frame"]


def test_memory_sizes():
    assert parse_size("512M") == 512 * 2**20
    assert parse_size("1.5G") == 3 * 2**29
    assert parse_size("2GiB") == parse_size("2 gb") == 2 * 2**30
    assert parse_size(1000) == 1000
    for bad in ("", "1Q", "-5M", "0", "M"):
        with pytest.raises(ValueError, match="memory size"):
            parse_size(bad)


def test_max_memory_is_checked_by_the_cli(capsys):
    with pytest.raises(SystemExit) as err:
        cli.main(["render", "x.py", "-o", "x.png", "--max-memory", "lots"])
    assert err.value.code == 2
    assert "not a memory size: 'lots'" in capsys.readouterr().err


ONE_SITE = """\
ct = data4d('x.npy')
m = 0.0
for t in linspace(0, 1, 30):
    m = max(m, linear_query_4d(ct, (1 - t) * S + t * E, T * 2))
return m
"""


def test_prefetched_frames_make_the_next_render_upload_none(frames):
    """Room for two pairs: `prefetch` uploads the next time's pair beside the pair on
    show, the render at that time then uploads nothing and is the resident one; with
    room for one pair only, prefetch leaves the frames on show alone."""
    resident = shadie_ti.compile_source(ONE_SITE, datasets={"ct": frames})
    roomy = shadie_ti.compile_source(ONE_SITE, datasets={"ct": frames},
                                     max_memory=4 * FRAME_BYTES + 1000)
    tight = shadie_ti.compile_source(ONE_SITE, datasets={"ct": frames},
                                     max_memory=2 * FRAME_BYTES + 1000)
    assert roomy.on_demand == {"ct": 4} and tight.on_demand == {"ct": 2}
    data = roomy.context.datasets["ct"]
    for now, ahead in ((0.1, 0.6), (0.6, 1.1), (1.1, 2.9), (2.9, 0.2)):
        np.testing.assert_array_equal(roomy.render(16, 12, time=now).rgba,
                                      resident.render(16, 12, time=now).rgba)
        shown = roomy.binding.shown["ct"]  # the frames the render read
        assert len(shown) == 2 and shown <= set(data.in_slot)
        before = data.uploads
        assert roomy.prefetch(ahead) == data.uploads - before > 0
        assert shown <= {f for f in data.in_slot if f >= 0}  # the frames on show kept
        before = data.uploads
        np.testing.assert_array_equal(roomy.render(16, 12, time=ahead).rgba,
                                      resident.render(16, 12, time=ahead).rgba)
        assert data.uploads == before  # all there already
    tight.render(16, 12, time=0.1)
    held = list(tight.context.datasets["ct"].in_slot)
    assert tight.prefetch(0.6) == 0 and tight.context.datasets["ct"].in_slot == held
    assert resident.prefetch(0.6) == 0
    for shader in (resident, roomy, tight):
        shader.close()


def test_the_viewer_prefetches_while_playing(frames, tmp_path):
    """A playing viewer asks for the next step's frames once a frame is shown, so its
    next render (at the time it predicted) uploads nothing."""
    from shadie_ti.ui.viewer import Input, Viewer

    np.save(tmp_path / "x.npy", frames)
    (tmp_path / "view.py").write_text(ONE_SITE, encoding="utf-8")
    viewer = Viewer(tmp_path / "view.py", size=(16, 12), log=lambda line: None,
                    max_memory=4 * FRAME_BYTES + 1000)
    data = viewer.shader.context.datasets["ct"]
    viewer.playing = True
    viewer.step(Input((16, 12), now=0.0))
    viewer.step(Input((16, 12), now=0.3))  # T = 0.3, and T = 0.6 prefetched
    assert {1} <= {f for f in data.in_slot if f >= 0}  # T * 2 = 1.2: frames 1 and 2
    before = data.uploads
    viewer.step(Input((16, 12), now=0.6))  # renders T = 0.6, frames 1 and 2: there
    assert data.uploads == before
    viewer.shader.close()
