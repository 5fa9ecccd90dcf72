"""An ROI's dose statistics from its fine histogram (`kernel.Histograms`), in NumPy.

1. the cumulative curve at the bins' edges: the share of the ROI's sampled volume that
   gets at least each edge's dose; between two edges it is taken as linear (the volume of
   a bin spread evenly over it), so it is a continuous, non-increasing function V(d);
2. `V(d)`: that curve at dose d (share 0 to 1), for any d;
3. `D(x)`: the minimum dose to the hottest x % of the volume, the dose where V(d) falls
   to x / 100, interpolated between the two edges around it and kept within the exact
   minimum and maximum (D100 is the minimum, D0 the maximum);
4. the mean is the samples' exact weighted mean (not from the bins), the minimum and
   maximum the samples' own;
5. the curves a user reads (`curve`): V(d) at doses `width` apart from 0 to past the
   maximum, and the differential curve, the share in each [d, d + width).

A bin is 1/`kernel.BINS` of the highest dose, so 3. is off by at most one bin width
(0.006 % of the maximum) from the samples' own quantile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class DoseStatistics:
    """One ROI under one dose: the histogram (mm^3 per bin of `bin_width` Gy from 0) and
    the samples' exact sum (Gy mm^3), minimum and maximum (Gy)."""

    counts: np.ndarray
    bin_width: float
    dose_sum: float
    minimum: float
    maximum: float

    @cached_property
    def total(self) -> float:
        return float(self.counts.sum())

    @cached_property
    def cumulative(self) -> np.ndarray:
        """Step 1: the share at or above each bin edge (len(counts) + 1 values)."""
        if self.total <= 0:
            return np.zeros(len(self.counts) + 1)
        tail = np.cumsum(self.counts[::-1])[::-1] / self.total
        return np.concatenate([tail, [0.0]])

    @property
    def mean(self) -> float:
        return self.dose_sum / self.total if self.total > 0 else 0.0

    def V(self, dose_gy: float) -> float:
        """Step 2: the share (0-1) of the volume that gets at least `dose_gy`."""
        if self.total <= 0:
            return 0.0
        if dose_gy <= self.minimum:
            return 1.0
        if dose_gy > self.maximum:
            return 0.0
        position = dose_gy / self.bin_width
        b = min(int(position), len(self.counts) - 1)
        c = self.cumulative
        return float(c[b] - (position - b) * (c[b] - c[b + 1]))

    def D(self, percent: float) -> float:
        """Step 3: the dose (Gy) the hottest `percent` % of the volume gets at least."""
        if self.total <= 0:
            return 0.0
        share = min(max(percent / 100.0, 0.0), 1.0)
        c = self.cumulative
        # the last edge whose share is at least `share` (c is non-increasing)
        b = int(np.searchsorted(-c, -share, side="right")) - 1
        b = min(max(b, 0), len(self.counts) - 1)
        drop = c[b] - c[b + 1]
        within = (c[b] - share) / drop if drop > 0 else 0.0
        dose = (b + min(max(within, 0.0), 1.0)) * self.bin_width
        return float(min(max(dose, self.minimum), self.maximum))

    def curve(self, width: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step 5: doses (Gy) `width` apart from 0, the cumulative share at each and the
        differential share in each [d, d + width)."""
        count = max(1, math.ceil(self.maximum / width + 1e-9) + 1)
        doses = np.arange(count + 1) * width
        cumulative = np.array([self.V(d) for d in doses])
        return doses[:-1], cumulative[:-1], cumulative[:-1] - cumulative[1:]


def report_width(top_gy: float) -> float:
    """A bin width for the curves a user reads: the round number (1, 2 or 5 times a power
    of ten) nearest to a 500th of the highest dose (0.1 Gy for a 60 Gy plan)."""
    if not top_gy > 0:
        return 0.01
    target = top_gy / 500.0
    power = 10.0 ** math.floor(math.log10(target))
    return min((f * power for f in (1, 2, 5, 10)), key=lambda w: abs(math.log(w / target)))


def mean_over(phases: list[DoseStatistics]) -> DoseStatistics:
    """The phases' mean DVH, where each phase has a structure of its own: the mean of
    their cumulative curves (each in shares of its own volume), on bins of the finest
    phase's width up to the highest maximum (each phase's curve read linearly between its
    own edges, as `V` reads it), for the mean of their volumes; the mean of their means,
    the lowest minimum and the highest maximum."""
    width = min(s.bin_width for s in phases)
    top = max(s.maximum for s in phases)
    edges = np.arange(math.ceil(top / width + 1e-9) + 2) * width
    shares = []
    for s in phases:
        own = np.arange(len(s.cumulative)) * s.bin_width
        shares.append(np.interp(edges, own, s.cumulative, right=0.0))
    cumulative = np.mean(shares, axis=0)
    total = float(np.mean([s.total for s in phases]))
    counts = np.maximum(cumulative[:-1] - cumulative[1:], 0.0) * total
    mean = float(np.mean([s.mean for s in phases]))
    return DoseStatistics(counts, width, mean * float(counts.sum()),
                          min(s.minimum for s in phases), max(s.maximum for s in phases))
