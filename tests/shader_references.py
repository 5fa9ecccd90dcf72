"""Float64 NumPy references of the shipped shaders, written from the documents, not from
the code: what position.py, implicit_phong.py, tf.py, tf_phong.py and mip_tumour.py
compute for the rays of a `view='z'` image (tests/test_shaders_render.py compares them
per pixel).

Each one follows its shader line by line, with the semantics of docs/language.md and
docs/rendering.md: the scene box (longest side 1, centred), the z view's rays (pixel
(r, c) at face point ((c + 0.5) / W, (r + 0.5) / H), along +z), `linspace`'s K = floor(n)
samples at a + k (b - a) / (n - 1), `jitter`'s interleaved gradient noise, the cubic
query as SciPy's B-spline without prefilter (`map_coordinates(order=3, mode='nearest',
prefilter=False)`; the linear query as order=1), its gradient as a central difference
of that spline, `phong` as the language defines it, and a transfer function's table of
256 entries at cell centres.
Nothing here imports shadie_ti (nor tests/render_helpers, which does).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import map_coordinates

#: the transfer functions' table (docs/language.md, section 2.2a)
TABLE_SIZE = 256
#: a float32 cubic query of values up to ~3000 HU is within ~5e-3 HU of the float64 one
#: (64 taps, relative rounding 6e-8, plus the point's own rounding times the slope): a
#: sample closer than this to a threshold may be decided the other way in the kernel
UNSURE_HU = 0.05
#: the see-through after ~200 float32 products is within ~1e-8 of the float64 one
UNSURE_SEE_THROUGH = 1e-6


class Volume:
    """A reference dataset (unit spacing, `a[i, j, k]`) and its place in the scene."""

    def __init__(self, values: np.ndarray):
        self.values = np.asarray(values, dtype=np.float64)
        self.shape = self.values.shape
        # unit spacing, the longest side 1, centred in the unit cube
        size = np.array(self.shape, np.float64) / max(self.shape)
        self.lo, self.hi = 0.5 - size / 2, 0.5 + size / 2

    def voxel(self, P: np.ndarray) -> np.ndarray:
        """Scene points (..., 3) -> continuous voxel coordinates (3, ...), centres at
        integers: voxel i spans [i - 0.5, i + 0.5] of the box's n cells."""
        n = np.array(self.shape, dtype=np.float64)
        u = (np.asarray(P, np.float64) - self.lo) / (self.hi - self.lo) * n - 0.5
        return np.moveaxis(u, -1, 0)

    def cubic(self, P: np.ndarray) -> np.ndarray:
        """`cubic_query_3d`: the uniform cubic B-spline without prefilter, the edge
        voxels repeated (inside the box queries clamp at the edge)."""
        u = self.voxel(P)
        flat = map_coordinates(self.values, u.reshape(3, -1), order=3, mode="nearest",
                               prefilter=False)
        return flat.reshape(u.shape[1:])

    def cubic_gradient(self, P: np.ndarray, h: float = 1e-3) -> np.ndarray:
        """`cubic_gradient_3d` in value per scene unit: a central difference of the
        spline h voxels apart (the spline is piecewise cubic and C2, so the error is
        O(h^2) times its third derivative: below 1e-5 of the value's scale here)."""
        P = np.asarray(P, np.float64)
        size = self.hi - self.lo
        grad = np.empty(P.shape)
        for axis in range(3):
            d = np.zeros(3)
            d[axis] = h / self.shape[axis] * size[axis]  # h voxels in scene units
            grad[..., axis] = (self.cubic(P + d) - self.cubic(P - d)) / (2 * d[axis])
        return grad


def z_view_rays(volume: Volume, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """S, E (height, width, 3) of a `view='z'` image: rays along +z through the face
    points ((c + 0.5) / W, (r + 0.5) / H) of the box's x and y, row 0 at y's low end."""
    lo, hi = volume.lo, volume.hi
    x = lo[0] + (np.arange(width) + 0.5) / width * (hi[0] - lo[0])
    y = lo[1] + (np.arange(height) + 0.5) / height * (hi[1] - lo[1])
    S = np.stack(np.broadcast_arrays(x[None, :], y[:, None], lo[2]), axis=-1)
    E = np.stack(np.broadcast_arrays(x[None, :], y[:, None], hi[2]), axis=-1)
    return S.astype(np.float64), E.astype(np.float64)


def linspace(a: np.ndarray | float, b: float, n: float) -> np.ndarray:
    """`for t in linspace(a, b, n)`: K = floor(n) values a + k (b - a) / (n - 1), along a
    new last axis (a may be an array, one start per pixel)."""
    k = np.arange(int(np.floor(n)), dtype=np.float64)
    a = np.asarray(a, np.float64)[..., None]
    return a + k * (b - a) / (n - 1) if n != 1 else a + 0 * k


def jitter(height: int, width: int) -> np.ndarray:
    """The shader's `jitter` of each pixel: fract(52.9829189 * fract(0.06711056 c +
    0.00583715 r)), in float32 as docs/language.md specifies it."""
    f32 = np.float32
    c = np.arange(width, dtype=f32)[None, :]
    r = np.arange(height, dtype=f32)[:, None]
    inner = f32(0.06711056) * c + f32(0.00583715) * r
    inner = inner - np.floor(inner)
    outer = f32(52.9829189) * inner
    return (outer - np.floor(outer)).astype(np.float64)


def along(S: np.ndarray, E: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(1 - t) S + t E for t (..., K) of each ray: points (..., K, 3)."""
    return (1 - t[..., None]) * S[..., None, :] + t[..., None] * E[..., None, :]


def normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def phong(L, N, V, color, kd: float, shininess: float, ks: float) -> np.ndarray:
    """kd color max(N.L, 0) + ks max(reflect(-L, N).V, 0)^n, N turned towards V first."""
    dot = lambda a, b: np.sum(a * b, axis=-1, keepdims=True)  # noqa: E731
    N = np.where(dot(N, V) < 0, -N, N)
    R = -L - 2 * dot(N, -L) * N  # reflect(I, N) = I - 2 (N.I) N
    return (kd * np.asarray(color) * np.maximum(dot(N, L), 0)
            + ks * np.maximum(dot(R, V), 0) ** shininess)


def first_hit(volume: Volume, S: np.ndarray, E: np.ndarray, thr: float, step: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """position.py / implicit_phong.py's march: the first of linspace(0, 1, steps)
    samples above thr, refined by 10 bisections between the sample before it (t - 1 /
    (steps - 1), at least 0) and it. Returns (hit, Q, sure): whether the ray hits, the
    point `(1 - above) S + above E` (NaN where it does not), and whether every sample up
    to the hit (all of them on a miss) is more than UNSURE_HU from thr, so that float32
    cannot decide it the other way."""
    n = _steps(S, E, step)
    t = linspace(np.zeros(S.shape[:-1]), 1.0, n)
    value = volume.cubic(along(S, E, t))
    above_thr = value > thr
    hit = above_thr.any(axis=-1)
    index = np.where(hit, above_thr.argmax(axis=-1), t.shape[-1] - 1)
    reached = np.arange(t.shape[-1]) <= index[..., None]
    sure = ~(reached & (np.abs(value - thr) < UNSURE_HU)).any(axis=-1)
    first = np.take_along_axis(t, index[..., None], -1)[..., 0]
    below, above = np.maximum(first - 1 / (n - 1), 0), first
    for _ in range(10):
        mid = (below + above) / 2
        inside = volume.cubic((1 - mid[..., None]) * S + mid[..., None] * E) > thr
        above = np.where(inside, mid, above)
        below = np.where(inside, below, mid)
    Q = (1 - above[..., None]) * S + above[..., None] * E
    return hit, np.where(hit[..., None], Q, np.nan), sure


def _steps(S: np.ndarray, E: np.ndarray, step: float) -> float:
    """`steps = length(E - S) / step`, one number for all the rays of an axis view; it
    must not be within float32 rounding of a whole number, where floor(steps), the
    number of samples, could come out one less in the kernel."""
    steps = np.linalg.norm(E - S, axis=-1) / step
    assert np.ptp(steps) < 1e-9, "an axis view's rays all have one length"
    n = float(steps.flat[0])
    assert abs(n - round(n)) > 1e-3, f"steps = {n}: pick a size whose steps is not whole"
    return n


def table_query(points: list[list[float]], lo: float, hi: float, value: np.ndarray
                ) -> np.ndarray:
    """`linear_query_1d_rgba(tf, value)` of a tf_param over [lo, hi]: the points'
    piecewise-linear RGBA (constant beyond the ends) sampled at the 256 cell centres
    lo + (i + 0.5) / 256 (hi - lo), read linearly between them, clamped at both ends."""
    p = np.asarray(points, np.float64)
    centres = lo + (np.arange(TABLE_SIZE) + 0.5) / TABLE_SIZE * (hi - lo)
    table = np.stack([np.interp(centres, p[:, 0], p[:, 1 + ch]) for ch in range(4)], -1)
    return np.stack([np.interp(value, centres, table[:, ch]) for ch in range(4)], -1)


def composite(volume: Volume, S: np.ndarray, E: np.ndarray, step: float, threshold: float,
              points: list[list[float]], lo: float, hi: float, opacity: float = 1.0,
              shade=None) -> tuple[np.ndarray, np.ndarray]:
    """tf.py / tf_phong.py's march: samples at linspace(jitter / steps, 1, steps); a
    sample below `threshold` is skipped; otherwise the transfer function's colour (or
    `shade(rgba, P)`) is added front to back with alpha = a * opacity, and the march
    stops once the see-through falls below 0.01. Returns (rgb, sure): sure where no
    sample the march reached is within UNSURE_HU of the threshold and no see-through
    tested is within UNSURE_SEE_THROUGH of 0.01 (float32 decides those the same way)."""
    n = _steps(S, E, step)
    t = linspace(jitter(*S.shape[:2]) / n, 1.0, n)
    P = along(S, E, t)
    density = volume.cubic(P)
    rgba = table_query(points, lo, hi, density)
    color = rgba[..., :3] if shade is None else shade(rgba, P)
    result = np.zeros(S.shape)
    see_through = np.ones(S.shape[:-1])
    going = np.ones(S.shape[:-1], bool)
    sure = np.ones(S.shape[:-1], bool)
    for k in range(t.shape[-1]):
        sure &= ~(going & (np.abs(density[..., k] - threshold) < UNSURE_HU))
        used = going & (density[..., k] >= threshold)
        alpha = rgba[..., k, 3] * opacity
        result += np.where(used[..., None], see_through[..., None] * alpha[..., None]
                           * color[..., k, :], 0)
        see_through = np.where(used, see_through * (1 - alpha), see_through)
        sure &= ~(used & (np.abs(see_through - 0.01) < UNSURE_SEE_THROUGH))
        going &= ~(used & (see_through < 0.01))
    return result, sure


def linear(values: np.ndarray, volume: Volume, P: np.ndarray) -> np.ndarray:
    """`linear_query_3d` of a grid `values` that fills `volume`'s box (an .npy beside the
    reference): trilinear between voxel centres, the edge voxels repeated."""
    n = np.array(values.shape, dtype=np.float64)
    u = np.moveaxis((np.asarray(P, np.float64) - volume.lo) / (volume.hi - volume.lo) * n
                    - 0.5, -1, 0)
    flat = map_coordinates(np.asarray(values, np.float64), u.reshape(3, -1), order=1,
                           mode="nearest")
    return flat.reshape(u.shape[1:])


def mip_and_tumour(volume: Volume, itv: np.ndarray, S: np.ndarray, E: np.ndarray,
                   step: float, points: list[list[float]], lo: float, hi: float,
                   opacity: float, exposure: float) -> tuple[np.ndarray, np.ndarray]:
    """mip_tumour.py's march: samples at linspace(jitter / steps, 1, steps); outside the
    ITV (its distance > 0) a MIP of (density + 1000) / 3000 from 0; inside, the transfer
    function composited front to back with alpha = opacity * a, to the end of the ray.
    The pixel: the MIP times 2^exposure where nothing was composited, else the composite
    plus the see-through times that. Returns (rgb, sure: no sample's distance within
    1e-4 of 0)."""
    n = _steps(S, E, step)
    t = linspace(jitter(*S.shape[:2]) / n, 1.0, n)
    P = along(S, E, t)
    density = volume.cubic(P)
    distance = linear(itv, volume, P)
    outside = distance > 0
    # m = 0.0 before the loop, so a ray of values below -1000 HU shows 0
    m = np.maximum(np.where(outside, (density + 1000) / 3000, 0.0).max(axis=-1), 0.0)
    rgba = table_query(points, lo, hi, density)
    alpha = np.where(outside, 0.0, opacity * rgba[..., 3])
    # see-through in front of sample k: the product of (1 - alpha) before it
    before = np.cumprod(np.concatenate([np.ones(alpha.shape[:-1] + (1,)), 1 - alpha[..., :-1]],
                                       -1), -1)
    result = np.sum((before * alpha)[..., None] * rgba[..., :3], axis=-2)
    see_through = before[..., -1] * (1 - alpha[..., -1])
    glow = m * 2.0 ** exposure
    rgb = np.where(np.all(result == 0, axis=-1)[..., None], glow[..., None],
                   result + (see_through * glow)[..., None])
    return rgb, ~(np.abs(distance) < 1e-4).any(axis=-1)
