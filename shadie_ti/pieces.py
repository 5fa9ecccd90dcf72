"""How one image is cut into kernel launches of about `budget` seconds each.

A running Taichi kernel cannot be interrupted, so a long render is launched in pieces,
and Ctrl-C, SIGTERM or a viewer's next event wait at most for the piece in flight
(`Shader.render_in_pieces`). The pieces are sized by what a pixel costs now:

1. the kernel is compiled (or loaded from the offline cache) and made ready by a launch
   over no pixels, which is not timed; two pieces of no pixels give the `overhead` of a
   launch (the lesser: a pause of the process is no cost of a launch);
2. the centre of the image, whose rays are about the longest through the box, is timed
   in blocks of 1, 4x4, 16x16 and 64x64 pixels (`centre_blocks`), until a block takes
   `PROBE_SECONDS`, well above the timer's noise (timed twice, the lesser counts), or
   covers the image: its cost per pixel, less the overhead but at least half of it, is
   the `floor` of the estimate. A first pixel of a second stops there: a dear shader
   costs two pixels to measure, a cheap one a few milliseconds;
3. each piece is as large as `budget` allows at the estimate, the measured cost per pixel
   of the piece before it (never below the floor), growing at most `GROWTH` times a
   piece: the estimate follows the measured cost down to the floor as well as up;
4. pieces are runs of one row while a row costs more than the budget, and bands of whole
   rows after that, in row order.

No Taichi here: `launch_in_pieces` calls the launch it is given (`Shader.render_in_pieces`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

#: seconds of work in one launch of `Shader.render_in_pieces` (about what Ctrl-C waits)
PIECE_SECONDS = 0.25
#: how many times a piece may be larger than the one before it
GROWTH = 4
#: seconds a centre block must take for its cost per pixel to be the floor (step 2)
PROBE_SECONDS = 0.01
#: sides of the centre blocks timed, in turn (step 2)
PROBE_SIDES = (1, 4, 16, 64)


@dataclass
class PieceSizer:
    """The size, in pixels, of the next piece of an image."""

    budget: float
    #: seconds a launch costs beyond its pixels
    overhead: float
    #: seconds per pixel the estimate never goes below (the centre ray over the threads)
    floor: float
    #: seconds per pixel: the estimate
    cost: float = 0.0
    #: the size of the last piece (0 before the first)
    last: int = 0

    def __post_init__(self) -> None:
        self.floor = max(self.floor, 1e-12)
        self.cost = max(self.cost, self.floor)

    def size(self) -> int:
        # at least half the budget for pixels: one slow empty launch must not make every
        # piece one pixel
        pixels = max(1, int(max(self.budget - self.overhead, self.budget / 2) / self.cost))
        return min(pixels, GROWTH * self.last) if self.last else pixels

    def record(self, seconds: float, pixels: int) -> None:
        """A piece of `pixels` took `seconds`: the estimate for the next one."""
        self.cost = max(self.floor, (seconds - self.overhead) / max(pixels, 1))
        self.last = pixels


def centre_blocks(width: int, height: int) -> Iterator[tuple[tuple[int, int], tuple[int, int]]]:
    """((top, bottom), (left, right)) of the centre blocks of step 2, each clipped to the
    image, the last one the first that covers it."""
    for side in PROBE_SIDES:
        top, left = max(height // 2 - side // 2, 0), max(width // 2 - side // 2, 0)
        rows, cols = (top, min(top + side, height)), (left, min(left + side, width))
        yield rows, cols
        if rows == (0, height) and cols == (0, width):
            return


Piece = tuple[tuple[int, int], tuple[int, int]]


def pieces(width: int, height: int, sizer: PieceSizer) -> Iterator[Piece]:
    """((top, bottom), (left, right)) of each piece in turn, sized by `sizer` as it goes:
    the caller records each piece's time in `sizer` before asking for the next."""
    row, col = 0, 0
    while row < height:
        pixels = sizer.size()
        if col == 0 and pixels >= width:
            rows, cols = (row, min(height, row + pixels // width)), (0, width)
        else:
            rows, cols = (row, row + 1), (col, min(width, col + pixels))
        yield rows, cols
        if cols[1] == width:
            row, col = rows[1], 0
        else:
            col = cols[1]


class Stopped(Exception):
    """`launch_in_pieces` (`Shader.render_in_pieces`) was asked to stop between two
    pieces."""


def launch_in_pieces(width: int, height: int, launch: Callable[[Piece], None],
                     budget: float = PIECE_SECONDS,
                     stop: Callable[[], bool] | None = None,
                     restart: Callable[[], None] | None = None,
                     clock: Callable[[], float] = time.perf_counter) -> None:
    """Every pixel of a width x height image, by `launch((rows, cols))` over pieces
    sized as the module says (the kernel already made ready): a piece of no pixels
    gives the overhead, the centre blocks the floor (`restart()` is then called: the
    centre's pixels count again with their pieces), then the pieces in row order.
    `stop()` is asked between pieces; True raises `Stopped`."""
    def timed(piece: Piece) -> float:
        began = clock()
        launch(piece)
        return clock() - began

    # A pause of this process (another one ran) is no cost of the shader, and either
    # figure too high could undo the sizing: an overhead above a probe's time made the
    # floor 0 and the first piece the whole image (deaf to Ctrl-C until it ends), a
    # probe too slow makes every piece small. So the least of two timings, and the
    # floor at least half its probe's time whatever the overhead.
    overhead = min(timed(((0, 0), (0, 0))) for _ in range(2))  # pieces of no pixels
    floor = 0.0
    for rows, cols in centre_blocks(width, height):
        spent = timed((rows, cols))
        if spent >= PROBE_SECONDS:
            spent = min(spent, timed((rows, cols)))
        floor = max(spent - overhead, spent / 2) / ((rows[1] - rows[0]) * (cols[1] - cols[0]))
        if spent >= PROBE_SECONDS:
            break
    if restart is not None:
        restart()
    sizer = PieceSizer(budget, overhead, floor)
    done = 0
    for piece in pieces(width, height, sizer):
        if stop is not None and stop():
            raise Stopped(f"stopped after {done} of {width * height} pixels")
        spent = timed(piece)
        (top, bottom), (left, right) = piece
        count = (bottom - top) * (right - left)
        sizer.record(spent, count)
        done += count
