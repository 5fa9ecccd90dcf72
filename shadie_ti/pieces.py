"""How one image is cut into kernel launches of about `budget` seconds each.

A running Taichi kernel cannot be interrupted, so a long render is launched in pieces,
and Ctrl-C, SIGTERM or a viewer's next event wait at most for the piece in flight
(`Shader.render_in_pieces`). The pieces are sized by what a pixel costs now:

1. the kernel is compiled (or loaded from the offline cache) and made ready by a launch
   over no pixels, which is not timed; a second empty launch gives the `overhead` of a
   launch;
2. the centre pixel's ray, about the longest through the box, is timed alone: its cost
   spread over the threads that run a piece (`parallel`) is the `floor` of the estimate,
   the cost per pixel of a piece of pixels as dear as the centre;
3. each piece is as large as `budget` allows at the estimate, the measured cost per pixel
   of the piece before it (never below the floor), growing at most `GROWTH` times a
   piece: the estimate follows the measured cost down to the floor as well as up;
4. pieces are runs of one row while a row costs more than the budget, and bands of whole
   rows after that, in row order.

No Taichi here: `Shader.render_in_pieces` does the launching.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

#: seconds of work in one launch of `Shader.render_in_pieces` (about what Ctrl-C waits)
PIECE_SECONDS = 0.25
#: how many times a piece may be larger than the one before it
GROWTH = 4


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
        pixels = max(1, int((self.budget - self.overhead) / self.cost))
        return min(pixels, GROWTH * self.last) if self.last else pixels

    def record(self, seconds: float, pixels: int) -> None:
        """A piece of `pixels` took `seconds`: the estimate for the next one."""
        self.cost = max(self.floor, (seconds - self.overhead) / max(pixels, 1))
        self.last = pixels


def centre_floor(seconds: float, overhead: float, parallel: int) -> float:
    """The floor of `PieceSizer`: the centre ray's cost, shared by `parallel` threads."""
    return max(seconds - overhead, 0.0) / max(parallel, 1)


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
