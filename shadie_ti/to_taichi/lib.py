"""The query library: the Taichi functions generated shaders call (docs/rendering.md).

Every query takes its dataset as a `ti.template()`: a `GpuDataset` (see
`fields.py`) whose static facts (shape, padding, strides, frame count,
periodicity, the scene-to-voxel matrix) are read at compile time, so the
generated module stays the same for any data; its arrays (values, brick tables,
and `constants`: the outside value and the whole range) are kernel arguments.
Conventions, shared with the NumPy oracles of the tests:

- Voxel coordinates have the voxel centres at the integers (cell-centred, as GPU
  textures and `scipy.ndimage.map_coordinates` are).
- Inside the dataset's box (voxel coordinates in [-0.5, n - 0.5]) values clamp at
  the edge; outside it a query returns the dataset's `outside` value.
- Cubic queries are the uniform cubic B-spline over 4^3 taps, equal to
  `map_coordinates(order=3, mode='nearest', prefilter=False)`; with
  `prefilter=True` the stored values are the spline coefficients, so the
  spline interpolates (`order=3, prefilter=True`).
- Gradients are in value per scene unit: the voxel-space gradient times the
  scene-to-voxel Jacobian. Cubic gradients are the spline's exact derivative;
  linear gradients are central differences of the linear query one voxel apart.
- 4D queries interpolate linearly between frames floor(f) and the next, modulo
  the frame count when periodic, clamped otherwise.

How sampling is made cheap (docs/compiled.md, "Lean sampling"):

- Volumes are stored flat, padded by `PAD` voxels of edge copies on every side, so
  the edge clamp costs nothing: a sample anywhere in the box (and up to 1.5 voxels
  beyond, for the taps of a cubic or a central difference) reads only real memory,
  and its 8 (or 64) taps are constant offsets from one base index.
- A query point that moves along a ray (`P = (1 - t) * S + t * E`) becomes a
  per-ray start and increment in padded voxel coordinates (`voxel_ray`); sample k
  is `ray_point(u0, du, k)`, and when both ends of the ray lie inside the box, no
  sample tests the box again.
- Padded coordinates of points in the box are positive, so `int()` (truncation) is
  the floor.

The chunk functions (`chunk_end`, `chunk_range`) and the `iv_*` interval helpers (from
`intervals.py`, called through this module) serve empty-space skipping
(`to_taichi/skipping.py`): the range of values a query can return over a run of
samples, from each dataset's table of per-brick minima and maxima, and interval
arithmetic over it, evaluated in the same f32 operations as the samples themselves, so
a bound holds for the values the samples compute.

This module imports Taichi and nothing of the compiler. It must not use
`from __future__ import annotations`: Taichi reads the annotations as objects.
"""


import taichi as ti

from .frontend_speedups import install
from .intervals import (  # noqa: F401 - the generated code calls them as lib.iv_*
    iv_abs,
    iv_add,
    iv_after_max,
    iv_after_min,
    iv_at_least,
    iv_at_most,
    iv_ceil,
    iv_checked,
    iv_clamp,
    iv_div,
    iv_floor,
    iv_hull,
    iv_max,
    iv_min,
    iv_mul,
    iv_neg,
    iv_point,
    iv_repeat_add,
    iv_repeat_sub,
    iv_select,
    iv_sqrt,
    iv_sub,
    iv_unknown,
    not_negative_zero,
    not_positive_zero,
)

install()  # before the definitions below: `kernel_impl._inside_class` is asked by each

vec2 = ti.math.vec2
vec3 = ti.math.vec3
vec4 = ti.math.vec4

# Voxel coordinates may miss the box by rounding when a ray is clipped exactly to it.
EDGE_TOLERANCE = 1e-3
#: edge copies stored on every side of a volume (the cubic's and the central difference's
#: taps reach 1.5 voxels beyond the box)
PAD = 2
#: the slots of a dataset's `constants` array (`fields.GpuDataset.constants`): uniforms, so
#: new data (`Shader.set_data`) with another minimum or range keeps the kernel
OUTSIDE, RANGE_LO, RANGE_HI = 0, 1, 2
#: voxels along each side of a brick of the min/max tables (a power of two)
BRICK_BITS = 3
BRICK = 1 << BRICK_BITS
#: bricks along each side of a macro brick, the coarse level a march loop tests first
MACRO_BITS = 2
MACRO_BRICK_BITS = BRICK_BITS + MACRO_BITS
#: how far a brick's range is widened (at load, fields.widen), relative to its magnitude,
#: to hold every value an interpolation of its voxels can round to (64 taps of f32 with
#: weights that sum to 1 within a few ulp, and a blend of two frames)
RANGE_SLACK = 1e-4
#: values of this magnitude or more bound nothing (`fields.finished_ranges`): between
#: +-1e38 an interpolation's b - a stays below float32's largest value, 3.4e38
BOUND_LIMIT = 1e38
INF = float("inf")
NAN = float("nan")
#: the annotation of a generated kernel's array parameters (any element type and shape:
#: the arrays of `fields.Context.arrays`)
ARRAY = ti.types.ndarray()


@ti.kernel
def copy_into(dst: ti.types.ndarray(), src: ti.types.ndarray(), start: ti.i32):
    """dst[start:start + len(src)] = src: filling an array a frame at a time."""
    for i in range(src.shape[0]):
        dst[start + i] = src[i]


# ---------------------------------------------------------------------- geometry


@ti.func
def voxel_point(vol: ti.template(), P):
    """Scene point -> padded voxel coordinates. The matrix is a compile-time constant of
    the dataset, so an axis-aligned grid costs three multiply-adds, not a matrix product."""
    u = vec3(0.0)
    for r in ti.static(range(3)):
        value = ti.cast(ti.static(vol.to_padded[r][3]), ti.f32)
        for c in ti.static(range(3)):
            if ti.static(vol.to_padded[r][c] != 0.0):
                value += ti.static(vol.to_padded[r][c]) * P[c]
        u[r] = value
    return u


@ti.func
def voxel_vector(vol: ti.template(), d):
    """A scene displacement -> voxel units (the matrix without its offset)."""
    u = vec3(0.0)
    for r in ti.static(range(3)):
        for c in ti.static(range(3)):
            if ti.static(vol.to_padded[r][c] != 0.0):
                u[r] += ti.static(vol.to_padded[r][c]) * d[c]
    return u


@ti.func
def voxel_to_scene_gradient(vol: ti.template(), gu):
    """A gradient in value per voxel -> value per scene unit (the Jacobian's transpose)."""
    g = vec3(0.0)
    for c in ti.static(range(3)):
        for r in ti.static(range(3)):
            if ti.static(vol.to_padded[r][c] != 0.0):
                g[c] += ti.static(vol.to_padded[r][c]) * gu[r]
    return g


@ti.func
def inside_box(vol: ti.template(), up):
    """Padded voxel coordinates `up` lie in the dataset's box (the outer half voxel included)."""
    n = ti.static(vol.grid_shape)
    lo = ti.static(PAD - 0.5 - EDGE_TOLERANCE)
    return (up[0] >= lo and up[0] <= ti.static(n[0] + PAD - 0.5 + EDGE_TOLERANCE)
            and up[1] >= lo and up[1] <= ti.static(n[1] + PAD - 0.5 + EDGE_TOLERANCE)
            and up[2] >= lo and up[2] <= ti.static(n[2] + PAD - 0.5 + EDGE_TOLERANCE))


@ti.func
def cut_away(P, N, d):
    """docs/rendering.md: P is removed by the plane (N, d) when dot(P - 0.5, normalize(N)) > -d."""
    n = N.normalized()
    return (P - 0.5).dot(n) > -d


@ti.func
def ray_point(u0, du, k):
    """Sample k of a voxel ray. Every use of sample k (the sample itself and the bounds
    of a chunk) goes through here, so all see the same f32 coordinates; they are
    monotone in k on each axis, which the chunk bounds rely on."""
    return u0 + ti.cast(k, ti.f32) * du


@ti.func
def voxel_ray(vol: ti.template(), base, slope, count):
    """The points base + k * slope, k in [0, count), as a padded voxel ray: its start, its
    increment, whether every sample lies in the box (both ends do: the box is convex
    and each coordinate is monotone in k), and 1 / increment per axis (+inf where the
    increment is 0), which `chunk_end` steps with."""
    u0 = voxel_point(vol, base)
    du = voxel_vector(vol, slope)
    inside = inside_box(vol, u0) and inside_box(vol, ray_point(u0, du, ti.max(count - 1, 0)))
    inverse = vec3(INF)
    for a in ti.static(range(3)):
        if du[a] != 0.0:
            inverse[a] = 1.0 / du[a]
    return u0, du, inside, inverse


# ---------------------------------------------------------------------- 3D sampling


# A voxel is read as `ti.cast(vol.values[i], ti.f32)` where it is read, and a blend is
# written out, not called: a function of their own, Taichi's front end would inline each
# of a query's 8 or 64 reads at every query (docs/compiled.md, "What skipping costs to
# compile").

@ti.func
def _base_index(vol: ti.template(), offset, b):
    s = ti.static(vol.strides)
    return offset + b[0] * s[0] + b[1] * s[1] + b[2]


@ti.func
def _nearest(vol: ti.template(), offset, up):
    b = ti.cast(up + 0.5, ti.i32)
    return ti.cast(vol.values[_base_index(vol, offset, b)], ti.f32)


@ti.func
def _linear(vol: ti.template(), offset, up):
    """The trilinear blend a + f * (b - a) along z, then y, then x."""
    b = ti.cast(up, ti.i32)
    f = up - ti.cast(b, ti.f32)
    i = _base_index(vol, offset, b)
    sx, sy = ti.static(vol.strides[0]), ti.static(vol.strides[1])
    v000, v001 = ti.cast(vol.values[i], ti.f32), ti.cast(vol.values[i + 1], ti.f32)
    v010, v011 = ti.cast(vol.values[i + sy], ti.f32), ti.cast(vol.values[i + sy + 1], ti.f32)
    v100, v101 = ti.cast(vol.values[i + sx], ti.f32), ti.cast(vol.values[i + sx + 1], ti.f32)
    v110 = ti.cast(vol.values[i + sx + sy], ti.f32)
    v111 = ti.cast(vol.values[i + sx + sy + 1], ti.f32)
    c00 = v000 + f[2] * (v001 - v000)
    c01 = v010 + f[2] * (v011 - v010)
    c10 = v100 + f[2] * (v101 - v100)
    c11 = v110 + f[2] * (v111 - v110)
    c0 = c00 + f[1] * (c01 - c00)
    c1 = c10 + f[1] * (c11 - c10)
    return c0 + f[0] * (c1 - c0)


@ti.func
def bspline_weights(f):
    """Uniform cubic B-spline weights of the taps at offsets -1, 0, 1, 2."""
    g = 1.0 - f
    f2 = f * f
    f3 = f2 * f
    return vec4(g * g * g, 3.0 * f3 - 6.0 * f2 + 4.0, -3.0 * f3 + 3.0 * f2 + 3.0 * f + 1.0,
                f3) * (1.0 / 6.0)


@ti.func
def bspline_derivatives(f):
    g = 1.0 - f
    return vec4(-0.5 * g * g, 1.5 * f * f - 2.0 * f, -1.5 * f * f + f + 0.5, 0.5 * f * f)


@ti.func
def _dot4(w, a, b, c, d):
    """w . (a, b, c, d), summed as a tree: a shorter dependency chain than a running sum."""
    return (w[0] * a + w[1] * b) + (w[2] * c + w[3] * d)


@ti.func
def _row(vol: ti.template(), j, w):
    """The 4 taps along z (contiguous in memory) from index j, weighted by w."""
    return _dot4(w, ti.cast(vol.values[j], ti.f32), ti.cast(vol.values[j + 1], ti.f32),
                 ti.cast(vol.values[j + 2], ti.f32), ti.cast(vol.values[j + 3], ti.f32))


#: False (the default): a cubic query's 4 planes of taps and a linear gradient's 3 axes
#: are loops in the kernel, not copies made by Taichi's front end: the same arithmetic in
#: the same order (the same bits), and kernels that compile in less time (docs/compiled.md,
#: "Loops, not copies"; `python -m benchmarks.query_loops` compares the two). True:
#: unrolled, as before; read when a kernel compiles.
UNROLLED = False


@ti.func
def _plane(vol: ti.template(), j, sy: ti.template(), wy, wz):
    return _dot4(wy, _row(vol, j, wz), _row(vol, j + sy, wz), _row(vol, j + 2 * sy, wz),
                 _row(vol, j + 3 * sy, wz))


@ti.func
def _cubic(vol: ti.template(), offset, up):
    b = ti.cast(up, ti.i32)
    f = up - ti.cast(b, ti.f32)
    i = _base_index(vol, offset, b - 1)
    sx, sy = ti.static(vol.strides[0]), ti.static(vol.strides[1])
    wx, wy, wz = bspline_weights(f[0]), bspline_weights(f[1]), bspline_weights(f[2])
    planes = vec4(0.0)
    if ti.static(not UNROLLED):
        for a in range(4):
            planes[a] = _plane(vol, i + a * sx, sy, wy, wz)
    else:
        for a in ti.static(range(4)):
            planes[a] = _plane(vol, i + a * sx, sy, wy, wz)
    return _dot4(wx, planes[0], planes[1], planes[2], planes[3])


@ti.func
def _gradient_plane(vol: ti.template(), j0, sy: ti.template(), wy, wz, dy, dz):
    rows = vec4(0.0)
    rows_dz = vec4(0.0)
    for c in ti.static(range(4)):
        j = j0 + c * sy
        v0, v1 = ti.cast(vol.values[j], ti.f32), ti.cast(vol.values[j + 1], ti.f32)
        v2, v3 = ti.cast(vol.values[j + 2], ti.f32), ti.cast(vol.values[j + 3], ti.f32)
        rows[c] = _dot4(wz, v0, v1, v2, v3)
        rows_dz[c] = _dot4(dz, v0, v1, v2, v3)
    return (_dot4(wy, rows[0], rows[1], rows[2], rows[3]),
            _dot4(dy, rows[0], rows[1], rows[2], rows[3]),
            _dot4(wy, rows_dz[0], rows_dz[1], rows_dz[2], rows_dz[3]))


@ti.func
def _cubic_gradient(vol: ti.template(), offset, up):
    """The B-spline's exact derivative, separably: 64 taps, each read once."""
    b = ti.cast(up, ti.i32)
    f = up - ti.cast(b, ti.f32)
    i = _base_index(vol, offset, b - 1)
    sx, sy = ti.static(vol.strides[0]), ti.static(vol.strides[1])
    wx, wy, wz = bspline_weights(f[0]), bspline_weights(f[1]), bspline_weights(f[2])
    dx, dy, dz = bspline_derivatives(f[0]), bspline_derivatives(f[1]), bspline_derivatives(f[2])
    value_yz = vec4(0.0)  # per x tap: the value weights over y and z
    slope_y = vec4(0.0)   # d/dy
    slope_z = vec4(0.0)   # d/dz
    if ti.static(not UNROLLED):
        for a in range(4):
            value_yz[a], slope_y[a], slope_z[a] = _gradient_plane(vol, i + a * sx, sy, wy, wz,
                                                                  dy, dz)
    else:
        for a in ti.static(range(4)):
            value_yz[a], slope_y[a], slope_z[a] = _gradient_plane(vol, i + a * sx, sy, wy, wz,
                                                                  dy, dz)
    return vec3(_dot4(dx, value_yz[0], value_yz[1], value_yz[2], value_yz[3]),
                _dot4(wx, slope_y[0], slope_y[1], slope_y[2], slope_y[3]),
                _dot4(wx, slope_z[0], slope_z[1], slope_z[2], slope_z[3]))


@ti.func
def _linear_gradient(vol: ti.template(), offset, up):
    gu = vec3(0.0)
    if ti.static(not UNROLLED):
        for axis in range(3):
            gu[axis] = _central_difference(vol, offset, up, axis)
    else:
        for axis in ti.static(range(3)):
            gu[axis] = _central_difference(vol, offset, up, axis)
    return gu


@ti.func
def _central_difference(vol: ti.template(), offset, up, axis):
    """The linear interpolant's difference one voxel apart along `axis`, halved."""
    e = vec3(0.0)
    e[axis] = 1.0
    return 0.5 * (_linear(vol, offset, up + e) - _linear(vol, offset, up - e))


@ti.func
def _sample(vol: ti.template(), offset, up, method: ti.template()):
    value = 0.0
    if ti.static(method == "nearest"):
        value = _nearest(vol, offset, up)
    elif ti.static(method == "linear"):
        value = _linear(vol, offset, up)
    else:
        value = _cubic(vol, offset, up)
    return value


@ti.func
def _gradient(vol: ti.template(), offset, up, method: ti.template()):
    gu = vec3(0.0)
    if ti.static(method == "linear"):
        gu = _linear_gradient(vol, offset, up)
    else:
        gu = _cubic_gradient(vol, offset, up)
    return gu


@ti.func
def frame_pair(vol: ti.template(), frame):
    """The two frames around `frame` and the weight of the second (docs/rendering.md), as a vec3
    (f0, f1, w); for a 3D dataset (0, 0, 0)."""
    pair = vec3(0.0)
    if ti.static(vol.frames > 0):
        count = ti.static(vol.frames)
        f = ti.cast(frame, ti.f32)
        if ti.static(vol.periodic):
            f = f - count * ti.floor(f / count)
        else:
            f = ti.min(ti.max(f, 0.0), count - 1.0)
        # a NaN frame (or an infinite one, which wraps to NaN) reads frame 0; rounding
        # of a huge one may leave the wrap a hair outside [0, count]: never an index
        # outside the frames
        f = ti.select(f == f, f, 0.0)
        f = ti.min(ti.max(f, 0.0), ti.cast(count, ti.f32))
        f0 = ti.min(ti.cast(ti.floor(f), ti.i32), count - 1)
        w = f - f0
        f1 = f0 + 1
        if ti.static(vol.periodic):
            f1 = f1 % count
        else:
            f1 = ti.min(f1, count - 1)
        pair = vec3(f0, f1, w)
    return pair


@ti.func
def store3(array: ti.template(), i, v):
    """array[3i], array[3i + 1], array[3i + 2] = v: a vec3 in a scalar array."""
    for c in ti.static(range(3)):
        array[3 * i + c] = v[c]


@ti.func
def frame_position(pair):
    """Where in [0, frames) a frame pair lies: f0 + w."""
    return pair[0] + pair[2]


@ti.func
def _frame_offset(vol: ti.template(), f):
    offset = 0
    if ti.static(vol.slots > 0):  # frames on demand: the slot the frame was put in
        offset = vol.slot_of[ti.cast(f, ti.i32)] * ti.static(vol.frame_stride)
    else:
        offset = ti.cast(f, ti.i32) * ti.static(vol.frame_stride)
    return offset


@ti.func
def _zero(gradient: ti.template()):
    """0.0, or vec3(0.0) for a gradient."""
    if ti.static(gradient):
        return vec3(0.0)
    else:
        return 0.0


@ti.func
def _one_frame(vol: ti.template(), up, f, method: ti.template(), gradient: ti.template()):
    """The sample (or voxel gradient) of frame `f` at `up`."""
    if ti.static(gradient):
        return _gradient(vol, _frame_offset(vol, f), up, method)
    else:
        return _sample(vol, _frame_offset(vol, f), up, method)


@ti.func
def _blend(vol: ti.template(), up, pair, method: ti.template(), gradient: ti.template()):
    """The sample (or voxel gradient) at `up`, blended between the frames of `pair`; the
    second frame is read only when its weight is not zero. A quick kernel's view
    (`DatasetView.frames_in_loop`) reads the frames in a loop: one copy of the query's
    code, the same arithmetic in the same order."""
    if ti.static(vol.frames > 0 and vol.frames_in_loop):
        first = _zero(gradient)
        second = _zero(gradient)
        for k in range(1 if pair[2] == 0.0 else 2):
            got = _one_frame(vol, up, pair[k], method, gradient)
            if k == 0:
                first = got
            else:
                second = got
        value = first
        if pair[2] != 0.0:
            value = (1.0 - pair[2]) * first + pair[2] * second
        return value
    else:
        value = _one_frame(vol, up, pair[0], method, gradient)
        if ti.static(vol.frames > 0):
            if pair[2] != 0.0:
                value = (1.0 - pair[2]) * value + pair[2] * _one_frame(
                    vol, up, pair[1], method, gradient)
        return value


@ti.func
def ray_query(vol: ti.template(), up, inside, pair, method: ti.template()):
    """A query at padded voxel point `up` of a voxel ray; `inside` says the whole ray is
    in the box, so only other rays test the point."""
    value = vol.constants[OUTSIDE]
    ok = inside
    if not ok:
        ok = inside_box(vol, up)
    if ok:
        value = _blend(vol, up, pair, method, False)
    return value


@ti.func
def ray_gradient(vol: ti.template(), up, inside, pair, method: ti.template()):
    g = vec3(0.0)
    ok = inside
    if not ok:
        ok = inside_box(vol, up)
    if ok:
        g = voxel_to_scene_gradient(vol, _blend(vol, up, pair, method, True))
    return g


@ti.func
def ray_query_cut(vol: ti.template(), P, N, d, up, inside, pair, method: ti.template()):
    value = vol.constants[OUTSIDE]
    if not cut_away(P, N, d):
        value = ray_query(vol, up, inside, pair, method)
    return value


@ti.func
def query_3d(vol: ti.template(), P, method: ti.template()):
    return ray_query(vol, voxel_point(vol, P), False, vec3(0.0), method)


@ti.func
def query_4d(vol: ti.template(), P, frame, method: ti.template()):
    return ray_query(vol, voxel_point(vol, P), False, frame_pair(vol, frame), method)


@ti.func
def gradient_3d(vol: ti.template(), P, method: ti.template()):
    return ray_gradient(vol, voxel_point(vol, P), False, vec3(0.0), method)


@ti.func
def gradient_4d(vol: ti.template(), P, frame, method: ti.template()):
    return ray_gradient(vol, voxel_point(vol, P), False, frame_pair(vol, frame), method)


@ti.func
def query_3d_cut(vol: ti.template(), P, N, d, method: ti.template()):
    return ray_query_cut(vol, P, N, d, voxel_point(vol, P), False, vec3(0.0), method)


@ti.func
def query_4d_cut(vol: ti.template(), P, N, d, frame, method: ti.template()):
    return ray_query_cut(vol, P, N, d, voxel_point(vol, P), False, frame_pair(vol, frame),
                         method)


# The names of docs/rendering.md, as the code generator calls them.
@ti.func
def nearest_query_3d(vol: ti.template(), P):
    return query_3d(vol, P, "nearest")


@ti.func
def linear_query_3d(vol: ti.template(), P):
    return query_3d(vol, P, "linear")


@ti.func
def cubic_query_3d(vol: ti.template(), P):
    return query_3d(vol, P, "cubic")


@ti.func
def nearest_query_3d_cut(vol: ti.template(), P, N, d):
    return query_3d_cut(vol, P, N, d, "nearest")


@ti.func
def linear_query_3d_cut(vol: ti.template(), P, N, d):
    return query_3d_cut(vol, P, N, d, "linear")


@ti.func
def cubic_query_3d_cut(vol: ti.template(), P, N, d):
    return query_3d_cut(vol, P, N, d, "cubic")


@ti.func
def linear_gradient_3d(vol: ti.template(), P):
    return gradient_3d(vol, P, "linear")


@ti.func
def cubic_gradient_3d(vol: ti.template(), P):
    return gradient_3d(vol, P, "cubic")


@ti.func
def linear_query_4d(vol: ti.template(), P, frame):
    return query_4d(vol, P, frame, "linear")


@ti.func
def cubic_query_4d(vol: ti.template(), P, frame):
    return query_4d(vol, P, frame, "cubic")


@ti.func
def linear_query_4d_cut(vol: ti.template(), P, N, d, frame):
    return query_4d_cut(vol, P, N, d, frame, "linear")


@ti.func
def cubic_query_4d_cut(vol: ti.template(), P, N, d, frame):
    return query_4d_cut(vol, P, N, d, frame, "cubic")


@ti.func
def linear_gradient_4d(vol: ti.template(), P, frame):
    return gradient_4d(vol, P, frame, "linear")


@ti.func
def cubic_gradient_4d(vol: ti.template(), P, frame):
    return gradient_4d(vol, P, frame, "cubic")


@ti.func
def frame_count(vol: ti.template()):
    return ti.static(vol.frames)



# ---------------------------------------------------------------------- empty-space skipping


@ti.func
def _brick_of(vol: ti.template(), up, bits: ti.template()):
    """The brick (of 2^bits voxels a side) of the voxel a sample at `up` interpolates
    from (its base voxel, clamped to the grid: samples beyond the edge read edge values,
    which the edge bricks hold)."""
    n = ti.static(vol.grid_shape)
    top = vec3(ti.static(n[0] + PAD - 1.0), ti.static(n[1] + PAD - 1.0),
               ti.static(n[2] + PAD - 1.0))
    return (ti.cast(ti.min(ti.max(up, ti.static(PAD + 0.0)), top), ti.i32) - PAD) >> bits


@ti.func
def chunk_steps(vol: ti.template(), u0, du, inverse, k, bits: ti.template()):
    """Where the ray crosses the faces of bricks of 2^bits voxels, in samples, for
    stepping chunk by chunk (the classic voxel traversal of Amanatides and Woo, on
    bricks): per axis, the sample position of the next face ahead of sample k, and the
    samples between two faces (+inf on an axis the ray does not move along). Chunks
    found this way are an estimate: `chunk_range` bounds whatever a chunk really covers."""
    brick = _brick_of(vol, ray_point(u0, du, k), bits)
    ahead = ti.select(inverse >= 0.0, brick + 1, brick)
    size = ti.static(1 << bits)
    face = ti.cast(ahead * size + PAD, ti.f32)
    return (face - u0) * inverse, ti.abs(size * inverse)


@ti.func
def chunk_end(faces, k, count):
    """The first sample after `k` past the nearest brick face: faces are not recomputed
    from the sample, so the chunks of a ray do not wait on each other."""
    last = ti.min(ti.min(ti.min(faces[0], faces[1]), faces[2]), ti.cast(count, ti.f32))
    return ti.min(ti.max(ti.cast(ti.floor(last), ti.i32) + 1, k + 1), count)


@ti.func
def chunk_advance(faces, spacing, end):
    """The faces ahead of sample `end`: those before it move one brick on."""
    return ti.select(faces < ti.cast(end, ti.f32), faces + spacing, faces)


@ti.func
def _brick_range(table: ti.template(), frame, b0, b1):
    """Minimum and maximum of `table` (of bricks or of macro bricks) over a chunk whose
    first and last samples lie in the bricks b0 and b1: the brick's, where they are the
    same (the usual case: `chunk_end` ends a chunk at its first brick face), else unknown
    (rounding let the chunk's last sample reach into the next brick: such a chunk is
    evaluated). No loop over bricks: a loop over up to 2 a side was most of what skipping
    added to a kernel's compile (docs/compiled.md, "What skipping costs to compile"),
    and saved at most 0.01 % of the samples."""
    nb = ti.static(table.bricks)
    r = vec2(NAN, NAN)  # unknown
    if all(b0 == b1):
        r = table.values[frame * ti.static(nb[0] * nb[1] * nb[2])
                         + (b0[0] * nb[1] + b0[1]) * nb[2] + b0[2]]
    return r


@ti.func
def chunk_range(vol: ti.template(), method: ti.template(), level, u0, du, inside, k0, k1,
                pair):
    """Bounds on every value the query by `method` returns at samples k0..k1-1 of a voxel
    ray (`_chunk_range`). Its brick table is found when the kernel compiles
    (`vol.tables`), so new data of the same shape (`Shader.set_data`) keep the kernel."""
    return _chunk_range(vol, vol.tables[method], vol.tables[method].macro, level, u0, du,
                        inside, k0, k1, pair, False)


@ti.func
def chunk_range_any_frame(vol: ti.template(), method: ti.template(), level, u0, du, inside,
                          k0, k1):
    """`chunk_range` of a 4D query whose frame changes from sample to sample (a loop over
    the frames inside the march): the hull of every frame's range, so whatever frames
    the query blends."""
    return _chunk_range(vol, vol.tables[method], vol.tables[method].macro, level, u0, du,
                        inside, k0, k1, vec3(0.0), True)


@ti.func
def _chunk_range(vol: ti.template(), table: ti.template(), macro: ti.template(), level, u0,
                 du, inside, k0, k1, pair, any_frame: ti.template()):
    """The range of `macro` (level 1) or `table` (level 0) over the (macro) brick that
    holds both of the chunk's ends, and so every sample between (each coordinate is
    monotone in k; unknown where the ends lie in two), joined with the outside value
    unless both ends lie in the box. Of a 4D dataset, the range of the frames `pair`
    blends, or with `any_frame` the hull of every frame's (`pair` then (0, 0, 0))."""
    first = ray_point(u0, du, k0)
    last = ray_point(u0, du, k1 - 1)
    shift = BRICK_BITS + level * MACRO_BITS
    b0 = _brick_of(vol, first, shift)
    b1 = _brick_of(vol, last, shift)
    r = _level_range(table, macro, level, ti.cast(pair[0], ti.i32), b0, b1)
    if ti.static(any_frame):
        for frame in range(1, vol.frames):
            r = iv_hull(r, _level_range(table, macro, level, frame, b0, b1))
    elif ti.static(vol.frames > 0):
        if pair[2] != 0.0:
            r = iv_hull(r, _level_range(table, macro, level, ti.cast(pair[1], ti.i32), b0,
                                        b1))
    all_inside = inside
    if not all_inside:
        all_inside = inside_box(vol, first) and inside_box(vol, last)
    if not all_inside:
        r = with_outside(vol, r)
    return r


@ti.func
def _level_range(table: ti.template(), macro: ti.template(), level, frame, b0, b1):
    """`_brick_range` of the level's table: macro bricks at level 1, bricks at 0."""
    r = vec2(0.0)
    if level != 0:
        r = _brick_range(macro, frame, b0, b1)
    else:
        r = _brick_range(table, frame, b0, b1)
    return r


@ti.func
def with_outside(vol: ti.template(), r):
    """The interval r joined with the dataset's outside value (unknown when it is NaN)."""
    return iv_hull(r, iv_point(vol.constants[OUTSIDE]))


@ti.func
def dataset_range(vol: ti.template()):
    """Bounds on every value any query of the dataset returns (outside value included):
    unknown where a value is not finite or may overflow an interpolation
    (`fields.GpuDataset.range_all`)."""
    return vec2(vol.constants[RANGE_LO], vol.constants[RANGE_HI])


@ti.func
def iv_linspace(a, b, n, step_size, k0, k1):
    """Bounds on t over samples k0..k1-1 of a linspace (monotone in k)."""
    t0 = linspace_at(a, b, n, step_size, k0)
    t1 = linspace_at(a, b, n, step_size, k1 - 1)
    return vec2(ti.min(t0, t1), ti.max(t0, t1))


# ---------------------------------------------------------------------- 1D and 2D tables


@ti.func
def _fetch_1d(tab: ti.template(), i):
    n = ti.static(tab.grid_shape[0])
    return tab.values[ti.min(ti.max(i, 0), n - 1)]


@ti.func
def _fetch_2d(tab: ti.template(), i, j):
    n = ti.static(tab.grid_shape)
    return tab.values[ti.min(ti.max(i, 0), n[0] - 1), ti.min(ti.max(j, 0), n[1] - 1)]


@ti.func
def _table_1d(tab: ti.template(), x):
    """The table at x in [0, 1] (cell centres at (i + 0.5) / n); a transfer function's
    table (`tf_param`) at the value x of its declared range (`GpuDataset.domain`)."""
    n = ti.static(tab.grid_shape[0])
    if ti.static(tab.domain != (0.0, 1.0)):
        x = (x - ti.static(tab.domain[0])) / ti.static(tab.domain[1] - tab.domain[0])
    u = ti.min(ti.max(x * n - 0.5, 0.0), n - 1.0)
    i = ti.cast(ti.floor(u), ti.i32)
    f = u - i
    return (1.0 - f) * _fetch_1d(tab, i) + f * _fetch_1d(tab, i + 1)


@ti.func
def _table_2d(tab: ti.template(), uv):
    n = ti.static(tab.grid_shape)
    u = ti.min(ti.max(uv[0] * n[0] - 0.5, 0.0), n[0] - 1.0)
    v = ti.min(ti.max(uv[1] * n[1] - 0.5, 0.0), n[1] - 1.0)
    i, j = ti.cast(ti.floor(u), ti.i32), ti.cast(ti.floor(v), ti.i32)
    fu, fv = u - i, v - j
    return ((1.0 - fv) * ((1.0 - fu) * _fetch_2d(tab, i, j) + fu * _fetch_2d(tab, i + 1, j))
            + fv * ((1.0 - fu) * _fetch_2d(tab, i, j + 1) + fu * _fetch_2d(tab, i + 1, j + 1)))


@ti.func
def linear_query_1d(tab: ti.template(), x):
    return _table_1d(tab, x)


@ti.func
def linear_query_1d_rgba(tab: ti.template(), x):
    return _table_1d(tab, x)


@ti.func
def linear_query_2d(tab: ti.template(), uv):
    return _table_2d(tab, uv)


@ti.func
def linear_query_2d_rgba(tab: ti.template(), uv):
    return _table_2d(tab, uv)


# ---------------------------------------------------------------------- vector maths, shading


@ti.func
def length(v):
    return ti.sqrt(v.dot(v))


@ti.func
def normalize(v):
    return v / ti.sqrt(v.dot(v))


@ti.func
def dot(a, b):
    return a.dot(b)


@ti.func
def cross(a, b):
    return a.cross(b)


@ti.func
def distance(a, b):
    return length(a - b)


@ti.func
def reflect(i, n):
    return i - 2.0 * n.dot(i) * n


@ti.func
def phong(L, N, V, color, kd, shininess, ks):
    """docs/rendering.md: kd*color*max(dot(N,L),0) + ks*max(dot(reflect(-L,N),V),0)^n, two-sided."""
    n = N
    if n.dot(V) < 0.0:
        n = -n
    diffuse = kd * color * ti.max(n.dot(L), 0.0)
    specular = ks * ti.pow(ti.max(reflect(-L, n).dot(V), 0.0), shininess)
    return diffuse + specular


@ti.func
def vec_equal(a, b):
    return (a == b).all()


@ti.func
def fract(x):
    return x - ti.floor(x)


@ti.func
def fmod(a, b):
    """C's fmod: the remainder with the sign of a."""
    q = a / b
    return a - b * ti.select(q < 0, ti.ceil(q), ti.floor(q))


@ti.func
def atan(x):
    return ti.atan2(x, ti.cast(1.0, ti.f32) + 0.0 * x)


@ti.func
def step(edge, x):
    return ti.select(x < edge, 0.0 * x, 1.0 + 0.0 * x)


@ti.func
def smoothstep(e0, e1, x):
    t = ti.min(ti.max((x - e0) / (e1 - e0), 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


@ti.func
def clamp(x, lo, hi):
    return ti.min(ti.max(x, lo), hi)


@ti.func
def mix(a, b, t):
    return a * (1.0 - t) + b * t


@ti.func
def sign(x):
    return ti.select(x > 0, 1.0 + 0.0 * x, ti.select(x < 0, -1.0 + 0.0 * x, 0.0 * x))


@ti.func
def int_floordiv(a, b):
    """int // int as in Python, defined where Python raises or the CPU traps: a // 0 is 0,
    and -2147483648 // -1 wraps to -2147483648 (a SIGFPE would stop the renderer)."""
    safe = ti.select(b == 0, 1, b)
    safe = ti.select((a == -2147483648) & (safe == -1), 1, safe)
    return ti.select(b == 0, 0 * a, a // safe)


@ti.func
def int_mod(a, b):
    """int % int as in Python (the sign of the divisor); a % 0 is 0."""
    safe = ti.select((b == 0) | (b == -1), 1, b)
    return ti.select(safe == b, a % safe, 0 * a)


@ti.func
def int_pow(a, b):
    """int ** int is an int (docs/language.md): for b < 0 the true value 1 / a**-b truncated towards
    zero, so 2 ** -1 is 0, 1 ** -3 is 1, (-1) ** -3 is -1 (and 0 ** -1 is 0, not a trap)."""
    positive = ti.pow(a, ti.max(b, 0))
    odd = (ti.abs(b) % 2) == 1
    unit = ti.select(a == 1, 1 + 0 * a, ti.select(a == -1, ti.select(odd, -1 + 0 * a, 1 + 0 * a),
                                                  0 * a))
    return ti.select(b >= 0, positive, unit)


@ti.func
def truncate(x):
    """int(x) of a float: towards zero, as docs/language.md says."""
    return ti.cast(ti.select(x < 0, ti.ceil(x), ti.floor(x)), ti.i32)


@ti.func
def linspace_count(n):
    """docs/language.md: floor(n) iterations, 0 when n < 1 or not finite (NaN fails every test)."""
    count = 0
    if n >= 1.0 and n < 2147483647.0:
        count = ti.cast(ti.floor(n), ti.i32)
    return count


@ti.func
def linspace_step(a, b, n):
    step_size = 0.0
    if n > 1.0:
        step_size = (b - a) / (n - 1.0)
    return step_size


@ti.func
def linspace_at(a, b, n, step_size, k):
    """t_k = a + k*step; the last point of a whole n is b exactly, as numpy.linspace."""
    t = a + k * step_size
    if k > 0 and ti.cast(k, ti.f32) == n - 1.0:
        t = b
    return t


@ti.func
def range_count(start, stop, stride):
    count = 0
    if stride > 0 and stop > start:
        count = (stop - start + stride - 1) // stride
    elif stride < 0 and stop < start:
        count = (start - stop - stride - 1) // (-stride)
    return count


# ------------------------------------------------------------ streaming a volume in


@ti.kernel
def write_block(dst: ti.types.ndarray(), src: ti.types.ndarray(), start: ti.i32, sx: ti.i32,
                sy: ti.i32):
    """A padded block of slices into a flat volume array at `start` (strides sx, sy, 1),
    converted to the array's type (fields.FieldSink: values stream in as read). A thread
    copies whole z runs (a 3D ndrange divides per voxel: twice the time)."""
    for x, y in ti.ndrange(src.shape[0], src.shape[1]):
        row = start + x * sx + y * sy
        for z in range(src.shape[2]):
            dst[row + z] = ti.cast(src[x, y, z], dst.get_type().element_type)


#: x voxels a thread turns at once in `write_slices`
TURN = 8


@ti.kernel
def write_slices(dst: ti.types.ndarray(), src: ti.types.ndarray(), slopes: ti.types.ndarray(),
                 intercepts: ti.types.ndarray(), start: ti.i32, sx: ti.i32, sy: ti.i32):
    """Slices as a DICOM reader has them (`stream.Slices`: src[k, row, column]) into a
    flat volume array, turned and rescaled on the way: the voxel (column, row, k) at
    `start` + column * sx + row * sy + k gets src[k, row, column] * slopes[k] +
    intercepts[k] in f32, converted to the array's type. Each thread takes TURN columns
    of a row through every slice: its reads and its writes stay in a few cache lines
    (measured in benchmarks/clinical4d.py). The edge copies: `pad_block`."""
    n, rows, columns = src.shape[0], src.shape[1], src.shape[2]
    for row, tile in ti.ndrange(rows, (columns + TURN - 1) // TURN):
        x0 = tile * TURN
        base = start + x0 * sx + row * sy
        if x0 + TURN <= columns:
            for k in range(n):
                slope, intercept = slopes[k], intercepts[k]
                for i in ti.static(range(TURN)):
                    dst[base + i * sx + k] = ti.cast(
                        ti.cast(src[k, row, x0 + i], ti.f32) * slope + intercept,
                        dst.get_type().element_type)
        else:
            for i in range(columns - x0):
                for k in range(n):
                    dst[base + i * sx + k] = ti.cast(
                        ti.cast(src[k, row, x0 + i], ti.f32) * slopes[k] + intercepts[k],
                        dst.get_type().element_type)


@ti.kernel
def pad_block(dst: ti.types.ndarray(), start: ti.i32, sx: ti.i32, sy: ti.i32, nx: ti.i32,
              ny: ti.i32, nz: ti.i32, z0: ti.i32, z1: ti.i32):
    """The edge copies (PAD voxels each side, as `np.pad(mode='edge')`) of the slices
    z0 <= z < z1 of one padded frame at `start` whose inner voxels were written: first
    the sides in x and y, then, where the slices reach an end of the grid in z, that
    end's copies for the whole padded plane."""
    for x, y in ti.ndrange(nx + 2 * PAD, ny + 2 * PAD):
        if x < PAD or x >= nx + PAD or y < PAD or y >= ny + PAD:
            xs = ti.min(ti.max(x, PAD), nx + PAD - 1)
            ys = ti.min(ti.max(y, PAD), ny + PAD - 1)
            for z in range(z0 + PAD, z1 + PAD):
                dst[start + x * sx + y * sy + z] = dst[start + xs * sx + ys * sy + z]
    for x, y in ti.ndrange(nx + 2 * PAD, ny + 2 * PAD):
        base = start + x * sx + y * sy
        if z0 == 0:
            for z in ti.static(range(PAD)):
                dst[base + z] = dst[base + PAD]
        if z1 == nz:
            for z in ti.static(range(PAD)):
                dst[base + nz + PAD + z] = dst[base + nz + PAD - 1]


@ti.kernel
def brick_extremes(src: ti.types.ndarray(), out: ti.types.ndarray(), start: ti.i32, sx: ti.i32,
                   sy: ti.i32, nx: ti.i32, ny: ti.i32, nz: ti.i32, below: ti.i32,
                   above: ti.i32):
    """Per brick b of one frame of a flat padded volume array (its voxel (0, 0, 0) at
    `start`), the minimum and maximum, as f32, of the voxels b * BRICK + below ...
    b * BRICK + BRICK - 1 + above on each axis, clipped to the grid: out[b] = (min, max),
    or (NaN, NaN) when one of them is NaN (`fields.brick_ranges` in NumPy, on the
    array as it is: no copy of the frame)."""
    for bx, by, bz in ti.ndrange(out.shape[0], out.shape[1], out.shape[2]):
        x0, x1 = ti.max(bx * BRICK + below, 0), ti.min(bx * BRICK + BRICK + above, nx)
        y0, y1 = ti.max(by * BRICK + below, 0), ti.min(by * BRICK + BRICK + above, ny)
        z0, z1 = ti.max(bz * BRICK + below, 0), ti.min(bz * BRICK + BRICK + above, nz)
        lo, hi = ti.f32(INF), ti.f32(-INF)
        nan = 0
        for x in range(x0, x1):
            for y in range(y0, y1):
                row = start + x * sx + y * sy
                for z in range(z0, z1):
                    v = ti.cast(src[row + z], ti.f32)
                    if ti.math.isnan(v):
                        nan = 1
                    lo = ti.min(lo, v)
                    hi = ti.max(hi, v)
        if nan:
            lo, hi = ti.f32(NAN), ti.f32(NAN)
        out[bx, by, bz, 0] = lo
        out[bx, by, bz, 1] = hi


@ti.kernel
def read_block(src: ti.types.ndarray(), dst: ti.types.ndarray(), start: ti.i32, sx: ti.i32,
               sy: ti.i32):
    """A block of a flat volume array back as f32 (a frame, for its brick tables)."""
    for x, y, z in ti.ndrange(dst.shape[0], dst.shape[1], dst.shape[2]):
        dst[x, y, z] = ti.cast(src[start + x * sx + y * sy + z], ti.f32)
