"""The viewer's transfer-function editor: a strip along the bottom of the view with the
histogram of the data (log scale) over the transfer function's range, its opacity curve
and points, and a colour bar (no Taichi, no window: `ggui.py` draws what `geometry()`
gives; the tests drive it with `Input`s).

In the strip (its rectangle `STRIP`, in view fractions with y up):
- a left press on a point selects it and drags it: value across, opacity up (a point
  stays between its neighbours' values);
- a left press elsewhere adds a point there, its colour the curve's colour at that value,
  and drags it;
- a right press on a point removes it (the last one stays);
- the panel's colour editor sets the selected point's colour, its preset buttons start
  again from a preset.
Every change is a new `TransferFunction`, which the viewer renders with
(`params={name: tf}`, no recompile) and saves beside the view on Return.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..transfer import TransferFunction, preset

#: the strip in view fractions: x0, y0, x1, y1 (y up)
STRIP = (0.04, 0.03, 0.96, 0.27)
#: how near (in strip fractions) a press must be to a point to take it
PICK = (0.02, 0.08)
#: histogram bins across the strip
BINS = 96


@dataclass
class Geometry:
    """What the window draws, in view fractions (y up): line segments (pairs of
    points) of the histogram, the frame and the curve, the points (the selected one
    last), and the colour bar as quads (x0, x1, colour at each end)."""

    histogram: list[tuple[float, float]]
    frame: list[tuple[float, float]]
    curve: list[tuple[float, float]]
    points: list[tuple[float, float]]
    colours: list[tuple[float, float, float]]
    selected: int | None
    bar: list[tuple[float, float, tuple[float, float, float], tuple[float, float, float]]]


class TransferEditor:
    """One transfer function being shaped: `tf` is what the view shows."""

    def __init__(self, name: str, tf: TransferFunction, counts=None):
        self.name = name
        self.tf = tf
        #: histogram counts of the data over [lo, hi] in `BINS` bins (None: none shown)
        self.counts = counts
        self.selected: int | None = None
        self.dragging = False
        #: whether the strip is shown (its key, or the transfer function's, toggles it)
        self.visible = True
        self.changed = False

    # -------------------------------------------------------------- coordinates

    @staticmethod
    def inside(cursor: tuple[float, float]) -> bool:
        x0, y0, x1, y1 = STRIP
        return x0 <= cursor[0] <= x1 and y0 <= cursor[1] <= y1

    def to_strip(self, cursor: tuple[float, float]) -> tuple[float, float]:
        """(value, opacity) at a cursor position, clamped to the strip."""
        x0, y0, x1, y1 = STRIP
        u = min(max((cursor[0] - x0) / (x1 - x0), 0.0), 1.0)
        v = min(max((cursor[1] - y0) / (y1 - y0), 0.0), 1.0)
        return self.tf.lo + u * (self.tf.hi - self.tf.lo), v

    def to_view(self, value: float, opacity: float) -> tuple[float, float]:
        x0, y0, x1, y1 = STRIP
        u = (value - self.tf.lo) / (self.tf.hi - self.tf.lo)
        return x0 + min(max(u, 0.0), 1.0) * (x1 - x0), y0 + opacity * (y1 - y0)

    def pick(self, cursor: tuple[float, float]) -> int | None:
        """The point under the cursor, if any (the nearest)."""
        x0, y0, x1, y1 = STRIP
        best, best_distance = None, math.inf
        for i, p in enumerate(self.tf.points):
            px, py = self.to_view(p[0], p[4])
            dx, dy = abs(px - cursor[0]) / (x1 - x0), abs(py - cursor[1]) / (y1 - y0)
            if dx <= PICK[0] and dy <= PICK[1] and dx + dy < best_distance:
                best, best_distance = i, dx + dy
        return best

    # -------------------------------------------------------------- editing

    def press(self, cursor: tuple[float, float], button: str) -> None:
        hit = self.pick(cursor)
        if button == "RMB":
            if hit is not None and len(self.tf.points) > 1:
                self._set(self.tf.without(hit))
                self.selected = None
            return
        if hit is None:
            value, opacity = self.to_strip(cursor)
            tf, hit = self.tf.added((value, *self.tf.colour_at(value), opacity))
            self._set(tf)
        self.selected, self.dragging = hit, True

    def drag(self, cursor: tuple[float, float]) -> None:
        if not self.dragging or self.selected is None:
            return
        value, opacity = self.to_strip(cursor)
        self._set(self.tf.moved(self.selected, value=value, opacity=opacity))

    def release(self) -> None:
        self.dragging = False

    def set_colour(self, rgb: tuple[float, float, float]) -> None:
        if self.selected is not None:
            self._set(self.tf.moved(self.selected,
                                    rgb=[min(max(float(c), 0.0), 1.0) for c in rgb]))

    def use_preset(self, name: str) -> None:
        self.tf = preset(name, self.tf.lo, self.tf.hi)
        self.selected, self.changed = None, True

    def _set(self, tf: TransferFunction) -> None:
        """`tf` shown from now on, if it is another one."""
        if tf != self.tf:
            self.tf, self.changed = tf, True

    # -------------------------------------------------------------- drawing

    def geometry(self) -> Geometry:
        x0, y0, x1, y1 = STRIP
        frame = [(x0, y0), (x1, y0), (x1, y0), (x1, y1), (x1, y1), (x0, y1), (x0, y1), (x0, y0)]
        histogram: list[tuple[float, float]] = []
        if self.counts is not None and len(self.counts) and max(self.counts) > 0:
            top = math.log1p(max(self.counts))
            for i, count in enumerate(self.counts):
                x = x0 + (i + 0.5) / len(self.counts) * (x1 - x0)
                histogram += [(x, y0), (x, y0 + math.log1p(count) / top * (y1 - y0) * 0.9)]
        view = [self.to_view(p[0], p[4]) for p in self.tf.points]
        curve = [(x0, view[0][1]), view[0]]
        for a, b in zip(view, view[1:]):
            curve += [a, b]
        curve += [view[-1], (x1, view[-1][1])]
        bar = []
        ends = [(self.tf.lo, self.tf.colour_at(self.tf.lo))] + [
            (p[0], p[1:4]) for p in self.tf.points] + [(self.tf.hi, self.tf.colour_at(self.tf.hi))]
        for (va, ca), (vb, cb) in zip(ends, ends[1:]):
            if vb > va:
                bar.append((self.to_view(va, 0)[0], self.to_view(vb, 0)[0], ca, cb))
        return Geometry(histogram, frame, curve, view, [p[1:4] for p in self.tf.points],
                        self.selected, bar)


def histogram(values, lo: float, hi: float, bins: int = BINS) -> list[int]:
    """Counts of the finite values in [lo, hi] (a subsample of at most 2 million)."""
    import numpy as np

    values = np.asarray(values)
    if values.size > 2_000_000:
        step = values.size // 2_000_000
        if values.flags.c_contiguous:
            flat = values.reshape(-1)[::step].astype(np.float32)
        else:  # every step-th value in C order, gathered: no whole copy first
            picked = np.unravel_index(np.arange(0, values.size, step), values.shape)
            flat = values[picked].astype(np.float32)
    else:
        flat = values.astype(np.float32).reshape(-1)
    flat = flat[np.isfinite(flat)]
    counts, _ = np.histogram(flat, bins=bins, range=(lo, hi))
    return [int(c) for c in counts]


__all__ = ["BINS", "PICK", "STRIP", "Geometry", "TransferEditor", "histogram"]
