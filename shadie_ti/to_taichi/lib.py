"""The query library: the Taichi functions generated shaders call (SPEC 4).

Every query takes its dataset as a `ti.template()`: a `GpuDataset` (see
`fields.py`) whose fields and static facts (shape, frame count, outside value,
periodicity) are read at compile time, so the generated module stays the same
for any data. Conventions, shared with the NumPy oracles of the tests:

- `to_voxel(P)` maps a scene point to continuous voxel coordinates in which
  voxel centres are the integers (cell-centred, as GPU textures and
  `scipy.ndimage.map_coordinates` are).
- Inside the dataset's box (voxel coordinates in [-0.5, n - 0.5]) indices are
  clamped at the edge; outside it a query returns the dataset's `outside` value.
- Cubic queries are the uniform cubic B-spline over 4^3 taps, equal to
  `map_coordinates(order=3, mode='nearest', prefilter=False)`; with
  `prefilter=True` the stored values are the spline coefficients, so the
  spline interpolates (`order=3, prefilter=True`).
- Gradients are in value per scene unit: the voxel-space gradient times the
  scene-to-voxel Jacobian. Cubic gradients are the spline's exact derivative;
  linear gradients are central differences of the linear query one voxel apart.
- 4D queries interpolate linearly between frames floor(f) and the next, modulo
  the frame count when periodic, clamped otherwise.

This module imports Taichi and nothing of the compiler. It must not use
`from __future__ import annotations`: Taichi reads the annotations as objects.
"""


import taichi as ti

vec2 = ti.math.vec2
vec3 = ti.math.vec3
vec4 = ti.math.vec4

# Voxel coordinates may miss the box by rounding when a ray is clipped exactly to it.
EDGE_TOLERANCE = 1e-3


# ---------------------------------------------------------------------- geometry


@ti.func
def to_voxel(vol: ti.template(), P):
    """Scene point -> voxel coordinates. The matrix is a compile-time constant of the
    dataset, so an axis-aligned grid costs three multiply-adds, not a matrix product."""
    u = vec3(0.0)
    for r in ti.static(range(3)):
        value = ti.cast(ti.static(vol.to_voxel[r][3]), ti.f32)
        for c in ti.static(range(3)):
            if ti.static(vol.to_voxel[r][c] != 0.0):
                value += ti.static(vol.to_voxel[r][c]) * P[c]
        u[r] = value
    return u


@ti.func
def voxel_to_scene_gradient(vol: ti.template(), gu):
    """A gradient in value per voxel -> value per scene unit (the Jacobian's transpose)."""
    g = vec3(0.0)
    for c in ti.static(range(3)):
        for r in ti.static(range(3)):
            if ti.static(vol.to_voxel[r][c] != 0.0):
                g[c] += ti.static(vol.to_voxel[r][c]) * gu[r]
    return g


@ti.func
def inside_box(vol: ti.template(), u):
    n = ti.static(vol.grid_shape)
    return (u[0] >= -0.5 - EDGE_TOLERANCE and u[0] <= n[0] - 0.5 + EDGE_TOLERANCE
            and u[1] >= -0.5 - EDGE_TOLERANCE and u[1] <= n[1] - 0.5 + EDGE_TOLERANCE
            and u[2] >= -0.5 - EDGE_TOLERANCE and u[2] <= n[2] - 0.5 + EDGE_TOLERANCE)


@ti.func
def cut_away(P, N, d):
    """SPEC 4: P is removed by the plane (N, d) when dot(P - 0.5, normalize(N)) > -d."""
    n = N.normalized()
    return (P - 0.5).dot(n) > -d


# ---------------------------------------------------------------------- 3D sampling


@ti.func
def _fetch(vol: ti.template(), frame, i, j, k):
    n = ti.static(vol.grid_shape)
    ci = ti.min(ti.max(i, 0), n[0] - 1)
    cj = ti.min(ti.max(j, 0), n[1] - 1)
    ck = ti.min(ti.max(k, 0), n[2] - 1)
    value = 0.0
    if ti.static(vol.frames == 0):
        value = ti.cast(vol.values[ci, cj, ck], ti.f32)
    else:
        value = ti.cast(vol.values[frame, ci, cj, ck], ti.f32)
    return value


@ti.func
def _nearest(vol: ti.template(), frame, u):
    i = ti.cast(ti.floor(u + 0.5), ti.i32)
    return _fetch(vol, frame, i[0], i[1], i[2])


@ti.func
def _linear(vol: ti.template(), frame, u):
    base = ti.floor(u)
    f = u - base
    i = ti.cast(base, ti.i32)
    result = 0.0
    for a, b, c in ti.static(ti.ndrange(2, 2, 2)):
        w = (f[0] if a else 1 - f[0]) * (f[1] if b else 1 - f[1]) * (f[2] if c else 1 - f[2])
        result += w * _fetch(vol, frame, i[0] + a, i[1] + b, i[2] + c)
    return result


@ti.func
def bspline_weights(f):
    """Uniform cubic B-spline weights of the taps at offsets -1, 0, 1, 2."""
    g = 1.0 - f
    return vec4(g * g * g / 6.0, (3.0 * f * f * f - 6.0 * f * f + 4.0) / 6.0,
                (-3.0 * f * f * f + 3.0 * f * f + 3.0 * f + 1.0) / 6.0, f * f * f / 6.0)


@ti.func
def bspline_derivatives(f):
    g = 1.0 - f
    return vec4(-0.5 * g * g, 1.5 * f * f - 2.0 * f, -1.5 * f * f + f + 0.5, 0.5 * f * f)


@ti.func
def _cubic(vol: ti.template(), frame, u):
    base = ti.floor(u)
    f = u - base
    i = ti.cast(base, ti.i32) - 1
    wx, wy, wz = bspline_weights(f[0]), bspline_weights(f[1]), bspline_weights(f[2])
    result = 0.0
    for c in ti.static(range(4)):
        plane = 0.0
        for b in ti.static(range(4)):
            row = 0.0
            for a in ti.static(range(4)):
                row += wx[a] * _fetch(vol, frame, i[0] + a, i[1] + b, i[2] + c)
            plane += wy[b] * row
        result += wz[c] * plane
    return result


@ti.func
def _cubic_gradient(vol: ti.template(), frame, u):
    base = ti.floor(u)
    f = u - base
    i = ti.cast(base, ti.i32) - 1
    wx, wy, wz = bspline_weights(f[0]), bspline_weights(f[1]), bspline_weights(f[2])
    dx, dy, dz = bspline_derivatives(f[0]), bspline_derivatives(f[1]), bspline_derivatives(f[2])
    gu = vec3(0.0)
    for c in ti.static(range(4)):
        for b in ti.static(range(4)):
            for a in ti.static(range(4)):
                v = _fetch(vol, frame, i[0] + a, i[1] + b, i[2] + c)
                gu += v * vec3(dx[a] * wy[b] * wz[c], wx[a] * dy[b] * wz[c],
                               wx[a] * wy[b] * dz[c])
    return gu


@ti.func
def _linear_gradient(vol: ti.template(), frame, u):
    gu = vec3(0.0)
    for axis in ti.static(range(3)):
        e = vec3(0.0)
        e[axis] = 1.0
        gu[axis] = 0.5 * (_linear(vol, frame, u + e) - _linear(vol, frame, u - e))
    return gu


@ti.func
def _sample(vol: ti.template(), frame, u, method: ti.template()):
    value = 0.0
    if ti.static(method == "nearest"):
        value = _nearest(vol, frame, u)
    elif ti.static(method == "linear"):
        value = _linear(vol, frame, u)
    else:
        value = _cubic(vol, frame, u)
    return value


@ti.func
def _gradient(vol: ti.template(), frame, u, method: ti.template()):
    gu = vec3(0.0)
    if ti.static(method == "linear"):
        gu = _linear_gradient(vol, frame, u)
    else:
        gu = _cubic_gradient(vol, frame, u)
    return gu


@ti.func
def _frames(vol: ti.template(), frame):
    """The two frames around `frame` and the weight of the second (SPEC 4)."""
    count = ti.static(vol.frames)
    f = ti.cast(frame, ti.f32)
    if ti.static(vol.periodic):
        f = f - count * ti.floor(f / count)
    else:
        f = ti.min(ti.max(f, 0.0), count - 1.0)
    f0 = ti.min(ti.cast(ti.floor(f), ti.i32), count - 1)
    w = f - f0
    f1 = f0 + 1
    if ti.static(vol.periodic):
        f1 = f1 % count
    else:
        f1 = ti.min(f1, count - 1)
    return f0, f1, w


@ti.func
def query_3d(vol: ti.template(), P, method: ti.template()):
    u = to_voxel(vol, P)
    value = ti.cast(vol.outside, ti.f32)
    if inside_box(vol, u):
        value = _sample(vol, 0, u, method)
    return value


@ti.func
def query_4d(vol: ti.template(), P, frame, method: ti.template()):
    u = to_voxel(vol, P)
    value = ti.cast(vol.outside, ti.f32)
    if inside_box(vol, u):
        f0, f1, w = _frames(vol, frame)
        value = (1.0 - w) * _sample(vol, f0, u, method) + w * _sample(vol, f1, u, method)
    return value


@ti.func
def gradient_3d(vol: ti.template(), P, method: ti.template()):
    u = to_voxel(vol, P)
    g = vec3(0.0)
    if inside_box(vol, u):
        g = voxel_to_scene_gradient(vol, _gradient(vol, 0, u, method))
    return g


@ti.func
def gradient_4d(vol: ti.template(), P, frame, method: ti.template()):
    u = to_voxel(vol, P)
    g = vec3(0.0)
    if inside_box(vol, u):
        f0, f1, w = _frames(vol, frame)
        gu = (1.0 - w) * _gradient(vol, f0, u, method) + w * _gradient(vol, f1, u, method)
        g = voxel_to_scene_gradient(vol, gu)
    return g


@ti.func
def query_3d_cut(vol: ti.template(), P, N, d, method: ti.template()):
    value = ti.cast(vol.outside, ti.f32)
    if not cut_away(P, N, d):
        value = query_3d(vol, P, method)
    return value


@ti.func
def query_4d_cut(vol: ti.template(), P, N, d, frame, method: ti.template()):
    value = ti.cast(vol.outside, ti.f32)
    if not cut_away(P, N, d):
        value = query_4d(vol, P, frame, method)
    return value


# The names of SPEC 4, as the code generator calls them.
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
    n = ti.static(tab.grid_shape[0])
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
    """SPEC 4: kd*color*max(dot(N,L),0) + ks*max(dot(reflect(-L,N),V),0)^n, two-sided."""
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
    """int ** int is an int (SPEC 3): for b < 0 the true value 1 / a**-b truncated towards
    zero, so 2 ** -1 is 0, 1 ** -3 is 1, (-1) ** -3 is -1 (and 0 ** -1 is 0, not a trap)."""
    positive = ti.pow(a, ti.max(b, 0))
    odd = (ti.abs(b) % 2) == 1
    unit = ti.select(a == 1, 1 + 0 * a, ti.select(a == -1, ti.select(odd, -1 + 0 * a, 1 + 0 * a),
                                                  0 * a))
    return ti.select(b >= 0, positive, unit)


@ti.func
def truncate(x):
    """int(x) of a float: towards zero, as SPEC 3 says."""
    return ti.cast(ti.select(x < 0, ti.ceil(x), ti.floor(x)), ti.i32)


@ti.func
def linspace_count(n):
    """SPEC 2: floor(n) iterations, 0 when n < 1 or not finite (NaN fails every test)."""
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
