"""Rendering a view in bounded launches, so the window answers between them.

A Taichi CPU kernel holds the GIL for its whole launch (docs/viewer.md), so the
viewer renders on the main thread, a bounded piece at a time:

- while the view changes (a drag, a slider, the time playing), one coarse image a
  frame: one ray per f x f block, f at least 2 with `-p` (else 1), and larger when
  the measured cost per ray says a frame would exceed `MOVING_BUDGET`;
- when the view is still, the full resolution in slabs of rows of about
  `SLAB_BUDGET` each (`Shader.render(rows=...)`), shown over the coarse image as they
  arrive; the finished image is exactly `Shader.render`'s;
- then nothing, until the view changes again.

No Taichi import here, and no window: `step` returns the image to show.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

MOVING_BUDGET = 0.1   # seconds a frame may take while the view moves
SLAB_BUDGET = 0.05    # seconds a refining launch may take
FACTORS = (1, 2, 3, 4, 6, 8, 12, 16)


@dataclass
class Shown:
    """What to put on screen: a full-size RGBA image (row 0 at the top; a coarse one is
    repeated over its blocks), and what it is."""

    image: np.ndarray
    state: str            # 'coarse', 'refining' or 'done'
    factor: int           # rays per block side of the coarse image
    rendered: float       # seconds the last launch took (0 when nothing was launched)
    done_rows: int


class Progressive:
    def __init__(self, minimum_factor: int = 1):
        self.minimum_factor = minimum_factor
        self.cost: float | None = None  # seconds per ray, smoothed
        self.key: object = None
        self.full: np.ndarray | None = None
        self.coarse: np.ndarray | None = None
        self.factor = minimum_factor
        self.done_rows = 0
        self.shown: Shown | None = None

    def forget(self) -> None:
        """The next step starts afresh (a new shader, other data)."""
        self.key = None
        self.cost = None

    def step(self, render, width: int, height: int, key: object) -> Shown:
        """Advance by one bounded launch. `render(width, height, rows=None)` renders the
        view; `key` identifies it (anything that compares equal while the view is still)."""
        if key != self.key:
            self.key = key
            return self._coarse(render, width, height)
        assert self.shown is not None
        if self.done_rows >= height:
            self.shown = Shown(self.shown.image, "done", self.factor, 0.0, height)
            return self.shown
        return self._slab(render, width, height)

    def _measure(self, seconds: float, rays: int) -> None:
        sample = seconds / max(rays, 1)
        self.cost = sample if self.cost is None else 0.5 * self.cost + 0.5 * sample

    def _coarse(self, render, width: int, height: int) -> Shown:
        factor = self.minimum_factor
        if self.cost is None:
            factor = max(factor, 4)  # nothing measured yet: start cheap
        else:
            for f in FACTORS:
                factor = f
                if f >= self.minimum_factor and \
                        self.cost * (width / f) * (height / f) <= MOVING_BUDGET:
                    break
        w, h = -(-width // factor), -(-height // factor)
        start = time.perf_counter()
        image = render(w, h, None)
        elapsed = time.perf_counter() - start
        self._measure(elapsed, w * h)
        self.factor = factor
        self.coarse = image
        if factor == 1:
            self.full, self.done_rows = image, height
            self.shown = Shown(image, "done", 1, elapsed, height)
        else:
            self.full = np.repeat(np.repeat(image, factor, axis=0), factor, axis=1)[
                :height, :width].copy()
            self.done_rows = 0
            self.shown = Shown(self.full, "coarse", factor, elapsed, 0)
        return self.shown

    def _slab(self, render, width: int, height: int) -> Shown:
        assert self.full is not None and self.cost is not None
        rows = max(1, int(SLAB_BUDGET / (self.cost * width)))
        top, bottom = self.done_rows, min(height, self.done_rows + rows)
        start = time.perf_counter()
        band = render(width, height, (top, bottom))
        elapsed = time.perf_counter() - start
        self._measure(elapsed, width * (bottom - top))
        self.full[top:bottom] = band
        self.done_rows = bottom
        state = "done" if bottom >= height else "refining"
        self.shown = Shown(self.full, state, self.factor, elapsed, bottom)
        return self.shown
