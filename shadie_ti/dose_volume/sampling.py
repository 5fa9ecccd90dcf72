"""Where a structure is, as the points a DVH samples the dose at (docs/data.md, "Plan
evaluation"): an ROI's closed planar contours -> runs, straight pieces of its inside.

The volume rule is the planning systems' (and dicompyler-core's): each contour's plane
stands for a slab one plane step thick centred on it, and in the plane a point is inside
when it is inside an odd number of that plane's contours (the even-odd rule: a contour
inside another is a hole, one inside a hole an island). `roi_runs` samples that volume:

1. the ROI's planes (`volumes4d.rtstruct.contour_planes`): the contours' common
   normal, each contour's position along it, the slab thickness (the ROI's smallest
   step between planes, else the structure set's);
2. in each plane, rows `step` mm apart (each plane's rows shifted within the step by
   `row_shift`) cross the contours' edges, half-open (an edge covers
   the rows from its lower end up to, not including, its upper one), so every row
   crosses every closed contour an even number of times;
3. the crossings of a row, sorted, pair up (first-second, third-fourth, ...): the runs
   inside by the even-odd rule, their ends exact;
4. each run is cut into pieces of at most `step` mm and each slab into `layers` layers:
   a sample, a piece's centre across one layer (the kernel reads the dose at the layer's
   two faces and spreads the volume evenly between the two doses), stands for piece
   length x row step x layer thickness of volume.

So the inside is exact along each row; across the rows it is the midpoint rule, whose
area error for a circle of radius r is about 0.05 (step / r)^1.5 (0.17 % at 32 rows
across: `rows_across`). The volume a user reads is the same rule's from the contours' own
areas and planes (`volumes4d.rtstruct.planes_volume`). NumPy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..volumes4d.rtstruct import Planes

#: the least number of sample rows across an ROI's narrowest in-plane extent
ROWS_ACROSS = 48


@dataclass(frozen=True)
class Runs:
    """The samples of one ROI, run by run: each run starts at `start` (patient mm) and
    runs `length` mm along `along`; `pieces` samples along it, `layers` across its slab
    (`slab`, the slab's full thickness vector); `weight` mm^3 per sample."""

    start: np.ndarray  # (R, 3)
    length: np.ndarray  # (R,)
    along: np.ndarray  # (3,)
    slab: np.ndarray  # (3,)
    pieces: np.ndarray  # (R,) int
    layers: int
    weight: np.ndarray  # (R,) mm^3 per sample
    step: float  # the row step and the longest piece, mm
    thickness: float  # the slab, mm

    @property
    def samples(self) -> int:
        return int(self.pieces.sum()) * self.layers

    @property
    def volume_mm3(self) -> float:
        """The volume the samples stand for (the rows' midpoint rule)."""
        return float(np.sum(self.weight * self.pieces) * self.layers)


def rows_across(planes: Planes, step: float) -> float:
    """The row step `roi_runs` uses for a wanted `step`: at most `step`, and at least
    `ROWS_ACROSS` rows across the ROI's narrowest in-plane extent (a small ROI's
    boundary needs the rows, and costs little)."""
    every = np.concatenate(planes.polygons)
    extent = float(min(np.ptp(every[:, 0]), np.ptp(every[:, 1])))
    return min(step, extent / ROWS_ACROSS) if extent > 0 else step


def roi_runs(planes: Planes, step: float, layer_step: float) -> Runs:
    """Steps 2-4: the runs of samples of an ROI, rows `step` mm apart, its slabs in
    layers at most `layer_step` mm thick."""
    every = np.concatenate(planes.polygons)
    v_lo = float(every[:, 1].min())
    edges_a = np.concatenate(planes.polygons)
    edges_b = np.concatenate([np.roll(p, -1, axis=0) for p in planes.polygons])
    plane = np.repeat(planes.plane_of, [len(p) for p in planes.polygons])

    shift = row_shift(len(planes.positions))[plane]

    def row_of(v: np.ndarray) -> np.ndarray:
        """The first row at or above `v` (row r of a plane at v_lo + (r + shift) step)."""
        return np.ceil((v - v_lo) / step - shift).astype(np.int64)

    va, vb = edges_a[:, 1], edges_b[:, 1]
    first, end = row_of(np.minimum(va, vb)), row_of(np.maximum(va, vb))
    count = np.maximum(end - first, 0)
    edge = np.repeat(np.arange(len(va)), count)
    row = first[edge] + np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    v_row = v_lo + (row + shift[edge]) * step
    a, b = edges_a[edge], edges_b[edge]
    u_cross = a[:, 0] + (v_row - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    key = plane[edge] * (int(row.max(initial=0)) + 1) + row
    order = np.lexsort((u_cross, key))
    key, u_cross, v_row = key[order], u_cross[order], v_row[order]
    row_plane = plane[edge][order]
    assert len(key) % 2 == 0 and np.array_equal(key[0::2], key[1::2]), "unpaired crossings"
    u0, u1 = u_cross[0::2], u_cross[1::2]
    keep = u1 > u0
    u0, u1, v_run, plane_run = u0[keep], u1[keep], v_row[0::2][keep], row_plane[0::2][keep]
    length = u1 - u0
    thickness = planes.thickness
    layers = max(1, math.ceil(thickness / layer_step - 1e-9))
    pieces = np.maximum(np.ceil(length / step - 1e-9), 1).astype(np.int64)
    weight = length / pieces * step * thickness / layers
    start = (planes.positions[plane_run][:, None] * planes.n + u0[:, None] * planes.u
             + v_run[:, None] * planes.v)
    return Runs(start, length, planes.u.copy(), thickness * planes.n, pieces, layers, weight,
                step, thickness)


def row_shift(planes: int) -> np.ndarray:
    """Where each plane's rows lie within their step (0-1): 0.5 + p times the golden
    ratio's fraction, so the rows of successive planes are staggered, not on one lattice:
    the doses of a field that changes across the rows do not bunch at a few values."""
    return np.mod(0.5 + np.arange(planes) * 0.6180339887498949, 1.0)
