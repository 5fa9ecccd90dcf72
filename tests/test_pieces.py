"""An image in pieces (shadie_ti/pieces.py, `Shader.render_in_pieces`): sized by what a
pixel costs now, not by the compile. Launches are counted, never timed: a 512x512 image of
a cheap shader takes a handful of launches, however long its kernel took to compile."""

from __future__ import annotations

import numpy as np

from shadie_ti.pieces import GROWTH, PieceSizer, centre_blocks, launch_in_pieces, pieces

from .render_helpers import load_shader

MIP = """\
vol = data3d('vol.npy')
m = 0.0
for t in linspace(0, 1, 48):
    m = max(m, linear_query_3d(vol, (1 - t) * S + t * E))
return m
"""


def test_pieces_cover_the_image_once_in_order():
    sizer = PieceSizer(budget=1.0, overhead=0.0, floor=1.0 / 7)  # 7 pixels a piece
    seen = np.zeros((5, 16), int)
    order = []
    for (top, bottom), (left, right) in pieces(16, 5, sizer):
        seen[top:bottom, left:right] += 1
        order.append((top, left))
        sizer.record(0.0, (bottom - top) * (right - left))  # cheaper than the floor
    assert (seen == 1).all()
    assert order == sorted(order)


def test_the_estimate_follows_the_cost_down_and_up():
    sizer = PieceSizer(budget=0.25, overhead=0.001, floor=1e-6)
    first = sizer.size()
    assert first == int(0.249 / 1e-6)
    sizer.record(10.0, 100)  # a piece 1000 times dearer than expected: a hundredth
    assert sizer.size() == int(0.249 / (9.999 / 100))
    sizer.record(0.001 + 2e-4, 2)  # cheap again: grows, at most GROWTH times a piece
    assert sizer.size() == GROWTH * 2
    for _ in range(20):
        sizer.record(0.001 + 1e-7 * sizer.size(), sizer.size())
    assert sizer.size() == first  # back to the floor's size, not below it


def test_centre_blocks_grow_around_the_centre_until_they_cover_the_image():
    assert list(centre_blocks(512, 512)) == [((256, 257), (256, 257)), ((254, 258), (254, 258)),
                                             ((248, 264), (248, 264)), ((224, 288), (224, 288))]
    assert list(centre_blocks(5, 3)) == [((1, 2), (2, 3)), ((0, 3), (0, 4)), ((0, 3), (0, 5))]


#: launches of a 512x512 image of a cheap shader, at most, as docs/reliability.md says
#: ("6-12"). Measured: 8 (the warm-up over no pixels, 2 empty launches, the 4 centre
#: blocks, then the rest of the image in one piece), 7 (once 8) once compiled, on 2 cores,
#: on one, and on one shared with a busy loop (half as fast): pieces are sized by time, and
#: the whole image is less than one piece (one 512x512 launch: 0.07 s, 0.14 s half as fast)
LAUNCHES = 12
#: for a pause of the process (another one took the CPU): a paused block of the centre is
#: timed again, and a paused piece makes the next ones smaller while they regrow, at most
#: 4 times a piece; far below 262,144 (a pixel a launch, the bug below)
LAUNCH_MARGIN = 4


def test_a_512_image_of_a_cheap_shader_takes_a_handful_of_launches(tmp_path):
    """The bug this guards: the first piece timed the compile, and every later piece was
    one pixel (262,144 launches for 512x512)."""
    rng = np.random.default_rng(3)
    shader = load_shader(tmp_path, MIP, {"vol": rng.random((32, 32, 32), np.float32)})
    assert shader.launches == 0
    frame = shader.render_in_pieces(512, 512, yaw=20)
    assert shader.launches <= LAUNCHES + LAUNCH_MARGIN, shader.launches
    # the pieces make the image one launch makes
    np.testing.assert_array_equal(frame.rgba, shader.render(512, 512, yaw=20).rgba)
    before = shader.launches
    shader.render_in_pieces(512, 512, yaw=40)
    # compiled: no warm-up launch over no pixels
    assert shader.launches - before <= LAUNCHES + LAUNCH_MARGIN - 1, shader.launches - before


def _simulated(width: int, height: int, pauses: dict[int, float], per_pixel: float = 1e-4,
               budget: float = 0.25) -> list[float]:
    """`launch_in_pieces` on a simulated clock: each launch costs 0.1 ms and `per_pixel`
    a pixel, and launch number i (0 and 1: the empty ones, then the centre blocks) is
    also paused `pauses[i]` seconds, as when another process takes the CPU. What each
    launch really cost, pauses left out."""
    now = [0.0]
    costs: list[float] = []

    def launch(piece):
        (top, bottom), (left, right) = piece
        cost = 1e-4 + (bottom - top) * (right - left) * per_pixel
        now[0] += cost + pauses.get(len(costs), 0.0)
        costs.append(cost)

    launch_in_pieces(width, height, launch, budget=budget, clock=lambda: now[0])
    return costs


def test_a_pause_in_the_empty_launches_leaves_every_piece_within_its_budget():
    """The weakness this guards: both empty launches paused past the centre probe's time
    made the overhead larger than the probe, the floor 0 and the first piece the whole
    image (26 s of work here, deaf to Ctrl-C meanwhile), as a pause of the process
    (another one took the CPU) could."""
    # twice the budget, by design: the floor is at least half what the probe's pixels
    # cost, so a piece is at most twice its budget (0.41 s with both empty launches paused
    # 0.02 s; 0.205 s in the other cases)
    for pause in (0.02, 0.3, 3.0):
        costs = _simulated(512, 512, {0: pause, 1: pause})
        assert max(costs) <= 2 * 0.25, (pause, max(costs))
        costs = _simulated(512, 512, {0: pause})
        assert max(costs) <= 2 * 0.25, (pause, max(costs))


def test_a_pause_in_a_centre_probe_does_not_make_the_pieces_small():
    """A probe paused once (0.5 s for one pixel of 0.1 ms) is timed again: the floor is the
    pixel's cost, not the pause's, and 512x512 takes about 130 pieces of a quarter
    second (26 s of work), not a pixel a launch."""
    for probe in (2, 3, 4):
        costs = _simulated(512, 512, {probe: 0.5})
        # 134 or 135 on this simulated clock (no noise: the figure is the sizer's); 140
        # leaves room for a change in its rounding, none for a pixel a launch
        assert len(costs) <= 140, (probe, len(costs))
        assert max(costs) <= 2 * 0.25
