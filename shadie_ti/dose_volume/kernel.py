# mypy: disable-error-code="valid-type,name-defined"
# (Taichi's annotations, `ti.types.ndarray()` and `ti.f32` of the Taichi imported at the
# start, are calls and names mypy cannot read as types)
"""The dose where each ROI is, in one Taichi kernel over every ROI (and every phase) at
once: fine histograms of volume over dose, and each ROI's exact sum, minimum and maximum.

1. the dose goes on the device as the renderer keeps it (`to_taichi.fields.GpuDataset`:
   one flat array, each frame padded by two edge copies, so a trilinear fetch anywhere
   in the dose box reads no clamp and reads what the renderer reads);
2. each run of samples (`sampling.Runs`) is mapped into the dose grid's voxel
   coordinates once, in NumPy (its start, its step along the run and across its slab),
   so the kernel only adds vectors;
3. the kernel, parallel over the runs: for each sample (a piece of a run across one
   layer of its slab) the dose of each frame at the layer's two faces by trilinear
   interpolation (outside the dose box, the whole voxels of its grid: 0 Gy, and the
   sample's volume counted as outside), the sample's volume spread evenly over the bins
   between the two doses (exact where the dose is linear across the layer, so a dose
   that changes across the slab does not bunch at the layers' doses), by float64 atomic
   adds of what falls in the two end bins and of the density's two steps (`spread`); the
   run's own sum (the faces' mean times the volume), minimum and maximum, added to the
   ROI's once per run (no contention on one address per sample); with `mean_frame`, one
   more frame: each point's mean over the frames;
4. each bin's volume: what fell in it plus the running sum of the density's steps.

Taichi is imported here and started by `taichi_start.init_taichi` (one runtime per
process); the kernel is made once per process and found in Taichi's offline cache. No
`from __future__ import annotations` here: Taichi reads the kernel's annotations as objects.
"""

import functools
from dataclasses import dataclass

import numpy as np

from ..errors import RunError
from ..taichi_start import import_taichi, init_taichi
from ..volumes4d.dataset import Dataset, Options
from .sampling import Runs


@dataclass
class Histograms:
    """What the kernel found, per slot (frame x ROI, frame-major; the mean frame last):
    `counts` (slots, bins) mm^3 per bin of `bin_width` Gy from 0, the weighted dose
    sums (Gy mm^3), minima and maxima (Gy), and per ROI the volume outside the dose box
    and the whole sampled volume (mm^3)."""

    counts: np.ndarray
    sums: np.ndarray
    minima: np.ndarray
    maxima: np.ndarray
    outside: np.ndarray
    sampled: np.ndarray
    bin_width: float
    frames: int  # slots per ROI (the mean frame included)


#: fine bins of the histograms: a bin is 1/BINS of the highest dose (0.006 Gy at 60 Gy)
BINS = 16384


def dose_histograms(dose: Dataset, runs: list[Runs], arch: str = "cpu",
                    mean_frame: bool = False, frame: int | None = None) -> Histograms:
    """Steps 1-3 for the ROIs' `runs` in `dose` (3D, or 4D: every frame, or only `frame`),
    bins from 0 to the dose's maximum."""
    got = init_taichi(arch)
    if got not in ("cpu", "cuda"):  # Vulkan has no float64 atomics
        raise RunError(f"error: the DVH kernel adds float64 atomically, which Taichi runs on "
                       f"cpu and cuda, not on {got} (this process runs Taichi on {got})")
    from ..to_taichi.fields import GpuDataset, padded_layout
    from ..to_taichi.lib import PAD

    frames = max(dose.frames, 1)
    chosen = range(frames) if frame is None else range(frame, frame + 1)
    gpu = GpuDataset("dose", dose, Options(), None)
    try:
        top = max(float(gpu.data_range[1]), 1e-6)
        bin_width = top * (1 + 1e-6) / BINS
        strides, frame_stride = padded_layout(gpu.grid_shape)
        to_voxel = np.linalg.inv(dose.voxel_to_patient())
        table = _run_table(runs, to_voxel)
        slots = len(chosen) + int(mean_frame)
        shape = tuple(int(n) for n in gpu.grid_shape)
        out = _launch(table, gpu.values.array, shape, strides, frame_stride, PAD,
                      chosen.start, len(chosen), int(mean_frame), len(runs), bin_width)
    finally:
        gpu.release()
    counts, sums, minima, maxima, outside, sampled = out
    return Histograms(counts.reshape(slots, len(runs), BINS).reshape(-1, BINS),
                      sums, minima, maxima, outside, sampled, bin_width, slots)


def _run_table(runs: list[Runs], to_voxel: np.ndarray) -> dict[str, np.ndarray]:
    """Step 2: every ROI's runs in voxel coordinates, as the kernel's arrays: the first
    piece's centre on the slab's lower face, the step to the next piece, to the next
    layer's face."""
    linear = to_voxel[:3, :3]
    geometry, counts, weights = [], [], []
    for roi, r in enumerate(runs):
        start = r.start @ linear.T + to_voxel[:3, 3]
        piece = (r.length / r.pieces)[:, None] * (linear @ r.along)[None, :]
        layer = (linear @ r.slab) / r.layers
        first = start + 0.5 * piece - 0.5 * (linear @ r.slab)[None, :]
        geometry.append(np.column_stack([first, piece, np.broadcast_to(layer, first.shape)]))
        counts.append(np.column_stack([r.pieces, np.full(len(r.pieces), r.layers),
                                       np.full(len(r.pieces), roi)]))
        weights.append(r.weight)
    return {"geometry": np.concatenate(geometry).astype(np.float32),
            "counts": np.concatenate(counts).astype(np.int32),
            "weights": np.concatenate(weights).astype(np.float64)}


def _launch(table, values, shape, strides, frame_stride, pad, first_frame, frames,
            mean_frame, rois, bin_width):
    ti = import_taichi()
    slots = (frames + mean_frame) * rois
    within = ti.ndarray(ti.f64, slots * BINS)
    steps = ti.ndarray(ti.f64, slots * (BINS + 1))
    sums = ti.ndarray(ti.f64, slots)
    minima = ti.ndarray(ti.f32, slots)
    maxima = ti.ndarray(ti.f32, slots)
    outside = ti.ndarray(ti.f64, rois)
    sampled = ti.ndarray(ti.f64, rois)
    for array, value in ((within, 0), (steps, 0), (sums, 0), (minima, np.inf),
                         (maxima, -np.inf), (outside, 0), (sampled, 0)):
        array.fill(value)
    n = len(table["weights"])
    geometry = ti.ndarray(ti.f32, (max(n, 1), 9))
    run_counts = ti.ndarray(ti.i32, (max(n, 1), 3))
    weights = ti.ndarray(ti.f64, max(n, 1))
    if n:
        geometry.from_numpy(table["geometry"])
        run_counts.from_numpy(table["counts"])
        weights.from_numpy(table["weights"])
        _kernel()(geometry, run_counts, weights, values, within, steps, sums, minima, maxima,
                  outside, sampled, n, shape[0], shape[1], shape[2], strides[0], strides[1],
                  frame_stride, pad, first_frame, frames, mean_frame, rois, BINS,
                  1.0 / bin_width)
    # a bin's volume: what began within it, plus the densities running through it
    density = np.cumsum(steps.to_numpy().reshape(slots, BINS + 1), axis=1)[:, :BINS]
    counts = np.maximum(within.to_numpy().reshape(slots, BINS) + density, 0.0)
    return (counts, sums.to_numpy(), minima.to_numpy().astype(np.float64),
            maxima.to_numpy().astype(np.float64), outside.to_numpy(), sampled.to_numpy())


@functools.cache
def _kernel():
    """The kernel (made once per process, after Taichi started)."""
    ti = import_taichi()

    @ti.func
    def fetch(values: ti.template(), x: ti.f32, y: ti.f32, z: ti.f32, sx: ti.i32,
              sy: ti.i32, base: ti.i32, pad: ti.i32) -> ti.f32:
        """Trilinear at voxel coordinates (x, y, z) inside the box: the padding holds the
        edge values, so the outer half voxel reads the edge as the renderer's clamp."""
        fx, fy, fz = ti.floor(x), ti.floor(y), ti.floor(z)
        tx, ty, tz = x - fx, y - fy, z - fz
        i = base + (ti.cast(fx, ti.i32) + pad) * sx + (ti.cast(fy, ti.i32) + pad) * sy \
            + ti.cast(fz, ti.i32) + pad
        c00 = values[i] * (1 - tz) + values[i + 1] * tz
        c01 = values[i + sy] * (1 - tz) + values[i + sy + 1] * tz
        c10 = values[i + sx] * (1 - tz) + values[i + sx + 1] * tz
        c11 = values[i + sx + sy] * (1 - tz) + values[i + sx + sy + 1] * tz
        return (c00 * (1 - ty) + c01 * ty) * (1 - tx) + (c10 * (1 - ty) + c11 * ty) * tx

    @ti.func
    def dose_at(values: ti.template(), x: ti.f32, y: ti.f32, z: ti.f32, nx: ti.i32,
                ny: ti.i32, nz: ti.i32, sx: ti.i32, sy: ti.i32, frame_stride: ti.i32,
                pad: ti.i32, first_frame: ti.i32, f: ti.i32, frames: ti.i32) -> ti.f32:
        """Frame f's dose at (x, y, z) (the mean over the frames for f == frames), the
        point moved onto the dose box where it lies outside (a layer whose centre is
        inside reads the edge there); negative doses read as 0."""
        x = ti.min(ti.max(x, -0.5), nx - 0.5)
        y = ti.min(ti.max(y, -0.5), ny - 0.5)
        z = ti.min(ti.max(z, -0.5), nz - 0.5)
        d = ti.f32(0.0)
        if f < frames:
            d = fetch(values, x, y, z, sx, sy, (first_frame + f) * frame_stride, pad)
        else:
            for g in range(frames):
                d += fetch(values, x, y, z, sx, sy, (first_frame + g) * frame_stride, pad)
            d /= frames
        return ti.max(d, 0.0)

    @ti.func
    def spread(within: ti.template(), steps: ti.template(), slot: ti.i32, bins: ti.i32,
               a: ti.f64, b: ti.f64, w: ti.f64):
        """Volume `w` spread evenly over the bins from `a` to `b` (in bins): what falls
        in the two end bins into `within`, the density in between as its two steps."""
        lo = ti.min(ti.max(ti.min(a, b), 0.0), bins - 0.5)
        hi = ti.min(ti.max(ti.max(a, b), 0.0), bins - 0.5)
        if hi - lo < 1.0:
            ti.atomic_add(within[slot * bins + ti.cast(0.5 * (lo + hi), ti.i32)], w)
        else:
            rho = w / (hi - lo)
            first = ti.cast(lo, ti.i32)
            last = ti.cast(hi, ti.i32)
            ti.atomic_add(within[slot * bins + first], rho * (first + 1 - lo))
            ti.atomic_add(steps[slot * (bins + 1) + first + 1], rho)
            ti.atomic_add(within[slot * bins + last], -rho * (last + 1 - hi))
            ti.atomic_add(steps[slot * (bins + 1) + last + 1], -rho)

    @ti.kernel
    def accumulate(geometry: ti.types.ndarray(), run_counts: ti.types.ndarray(),
                   weights: ti.types.ndarray(), values: ti.types.ndarray(),
                   within: ti.types.ndarray(), steps: ti.types.ndarray(),
                   sums: ti.types.ndarray(), minima: ti.types.ndarray(),
                   maxima: ti.types.ndarray(), outside: ti.types.ndarray(),
                   sampled: ti.types.ndarray(), n: ti.i32, nx: ti.i32, ny: ti.i32,
                   nz: ti.i32, sx: ti.i32, sy: ti.i32, frame_stride: ti.i32, pad: ti.i32,
                   first_frame: ti.i32, frames: ti.i32, mean_frame: ti.i32, rois: ti.i32,
                   bins: ti.i32, per_gy: ti.f64):
        for r in range(n):
            pieces, layers, roi = run_counts[r, 0], run_counts[r, 1], run_counts[r, 2]
            w = weights[r]
            for f in range(frames + mean_frame):
                slot = f * rois + roi
                total = ti.f64(0.0)
                lo = ti.math.inf
                hi = -ti.math.inf
                away = ti.f64(0.0)
                for s in range(pieces):
                    x = geometry[r, 0] + s * geometry[r, 3]
                    y = geometry[r, 1] + s * geometry[r, 4]
                    z = geometry[r, 2] + s * geometry[r, 5]
                    below = dose_at(values, x, y, z, nx, ny, nz, sx, sy, frame_stride, pad,
                                    first_frame, f, frames)
                    for _layer in range(layers):
                        x += geometry[r, 6]
                        y += geometry[r, 7]
                        z += geometry[r, 8]
                        above = dose_at(values, x, y, z, nx, ny, nz, sx, sy, frame_stride,
                                        pad, first_frame, f, frames)
                        # the layer's centre decides whether it is in the dose box:
                        # outside, the whole sample reads 0 Gy
                        cx = x - 0.5 * geometry[r, 6]
                        cy = y - 0.5 * geometry[r, 7]
                        cz = z - 0.5 * geometry[r, 8]
                        a, b = below, above
                        if not (-0.5 <= cx <= nx - 0.5 and -0.5 <= cy <= ny - 0.5 and
                                -0.5 <= cz <= nz - 0.5):
                            away += w
                            a, b = ti.f32(0.0), ti.f32(0.0)
                        spread(within, steps, slot, bins, a * per_gy, b * per_gy, w)
                        # the sample's own dose: its centre's, for a dose linear across
                        # the layer (the minimum and maximum are the samples', not the
                        # slab's corners', which may lie outside the shape drawn)
                        centre = 0.5 * (a + b)
                        total += w * centre
                        lo = ti.min(lo, centre)
                        hi = ti.max(hi, centre)
                        below = above
                ti.atomic_add(sums[slot], total)
                ti.atomic_min(minima[slot], lo)
                ti.atomic_max(maxima[slot], hi)
                if f == 0:
                    ti.atomic_add(outside[roi], away)
                    ti.atomic_add(sampled[roi], w * pieces * layers)

    return accumulate
