"""Interval arithmetic on vec2(lo, hi), the bounds empty-space skipping computes
(`to_taichi/skipping.py` writes the calls, `lib.chunk_range` gives the intervals of the
data): every value v a sample computes there satisfies lo <= v <= hi, and none is NaN.
The generated code calls these through `lib` (`_sl.iv_add`), which takes them from here.

This module imports Taichi only. It must not use `from __future__ import annotations`:
Taichi reads the annotations as objects.
"""

import taichi as ti

from .frontend_speedups import install

install()  # before the definitions below, as in lib.py

vec2 = ti.math.vec2
INF = float("inf")
NAN = float("nan")


# Interval arithmetic on vec2(lo, hi): every value v a sample computes there satisfies
# lo <= v <= hi, and none is NaN. Each bound is computed by the same f32 operation as the
# value it bounds (IEEE operations are monotone), so the bounds hold for the f32 values
# the samples compute. Where a value may be NaN (0 * inf, inf - inf, inf / inf, x / 0,
# the square root of a negative, a NaN operand, data that are not finite) the interval
# is unknown: (NaN, NaN), which every operation passes on (`_nan_min`, `_nan_max`: Taichi's
# min and max return the operand that is not NaN) and every comparison of a skip
# condition fails on, so a chunk with such a bound is always evaluated.

# A NaN test is written out where it is made, as `ti.math.isnan` makes it (the f32 bits:
# the exponent all ones, the mantissa not zero): `isnan` is a function of its own, which
# Taichi's front end inlines at each call, and a skipping loop makes some hundred of them
# (docs/compiled.md, "What skipping costs to compile").

@ti.func
def _nan_min(a, b):
    either = (((ti.bit_cast(ti.cast(a, ti.f32), ti.u32) & 0x7FFFFFFF) > 0x7F800000)
              | ((ti.bit_cast(ti.cast(b, ti.f32), ti.u32) & 0x7FFFFFFF) > 0x7F800000))
    return ti.select(either, NAN, ti.min(a, b))


@ti.func
def _nan_max(a, b):
    either = (((ti.bit_cast(ti.cast(a, ti.f32), ti.u32) & 0x7FFFFFFF) > 0x7F800000)
              | ((ti.bit_cast(ti.cast(b, ti.f32), ti.u32) & 0x7FFFFFFF) > 0x7F800000))
    return ti.select(either, NAN, ti.max(a, b))


@ti.func
def iv_point(x):
    v = ti.cast(x, ti.f32)
    return iv_checked(vec2(v, v))


@ti.func
def iv_unknown():
    return vec2(NAN, NAN)


@ti.func
def iv_checked(r):
    """A NaN bound (inf - inf, 0 * inf) makes the interval unknown."""
    out = r
    if (((ti.bit_cast(ti.cast(r[0], ti.f32), ti.u32) & 0x7FFFFFFF) > 0x7F800000)
            | ((ti.bit_cast(ti.cast(r[1], ti.f32), ti.u32) & 0x7FFFFFFF) > 0x7F800000)):
        out = vec2(NAN, NAN)
    return out


@ti.func
def iv_add(a, b):
    return iv_checked(vec2(a[0] + b[0], a[1] + b[1]))


@ti.func
def iv_sub(a, b):
    return iv_checked(vec2(a[0] - b[1], a[1] - b[0]))


@ti.func
def iv_repeat_add(start, e, count):
    """Bounds on x after `count` turns of `x += v` (v within e each turn), x within
    `start` before: each turn's sum is monotone in both operands, so adding the bounds
    turn by turn, in f32 as the samples do, bounds the sum."""
    r = start
    for _ in range(ti.max(count, 0)):
        r = iv_add(r, e)
    return r


@ti.func
def iv_repeat_sub(start, e, count):
    """`iv_repeat_add` for `x -= v`."""
    r = start
    for _ in range(ti.max(count, 0)):
        r = iv_sub(r, e)
    return r


@ti.func
def iv_neg(a):
    return vec2(-a[1], -a[0])


@ti.func
def iv_mul(a, b):
    p, q, r, s = a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]
    return iv_checked(vec2(_nan_min(_nan_min(p, q), _nan_min(r, s)),
                           _nan_max(_nan_max(p, q), _nan_max(r, s))))


@ti.func
def iv_div(a, b):
    out = vec2(NAN, NAN)  # unknown
    if b[0] > 0.0 or b[1] < 0.0:
        p, q, r, s = a[0] / b[0], a[0] / b[1], a[1] / b[0], a[1] / b[1]
        out = iv_checked(vec2(_nan_min(_nan_min(p, q), _nan_min(r, s)),
                              _nan_max(_nan_max(p, q), _nan_max(r, s))))
    return out


@ti.func
def iv_min(a, b):
    return iv_checked(vec2(_nan_min(a[0], b[0]), _nan_min(a[1], b[1])))


@ti.func
def iv_max(a, b):
    return iv_checked(vec2(_nan_max(a[0], b[0]), _nan_max(a[1], b[1])))


@ti.func
def iv_abs(a):
    out = a
    if a[1] <= 0.0:
        out = vec2(-a[1], -a[0])
    elif a[0] < 0.0:
        out = vec2(0.0, ti.max(-a[0], a[1]))
    return out


@ti.func
def iv_clamp(x, lo, hi):
    return iv_min(iv_max(x, lo), hi)


@ti.func
def iv_sqrt(a):
    out = vec2(NAN, NAN)  # unknown
    if a[0] >= 0.0:
        out = vec2(ti.sqrt(a[0]), ti.sqrt(a[1]))
    return out


@ti.func
def iv_floor(a):
    return vec2(ti.floor(a[0]), ti.floor(a[1]))


@ti.func
def iv_ceil(a):
    return vec2(ti.ceil(a[0]), ti.ceil(a[1]))


@ti.func
def iv_hull(a, b):
    return iv_checked(vec2(_nan_min(a[0], b[0]), _nan_max(a[1], b[1])))


@ti.func
def iv_select(always, never, a, b):
    """`a if c else b` where c is proven true (`always`), proven false (`never`) or neither."""
    out = iv_hull(a, b)
    if always:
        out = a
    elif never:
        out = b
    return out


@ti.func
def iv_at_least(m):
    """What m can become by `m = max(m, x)` updates: [m, inf] (unknown for a NaN m, which
    the first update replaces)."""
    return iv_checked(vec2(m, INF))


@ti.func
def iv_at_most(m):
    return iv_checked(vec2(-INF, m))


@ti.func
def iv_after_max(m, e):
    """What m can be after `m = max(m, x)` for x in e."""
    return iv_checked(vec2(m, _nan_max(m, e[1])))


@ti.func
def iv_after_min(m, e):
    return iv_checked(vec2(_nan_min(m, e[0]), m))


@ti.func
def not_negative_zero(x):
    """x is not -0.0: adding a zero to it gives it back, bit for bit (-0.0 + 0.0 is +0.0)."""
    return x != 0.0 or ti.bit_cast(x, ti.i32) == 0


@ti.func
def not_positive_zero(x):
    return x != 0.0 or ti.bit_cast(x, ti.i32) != 0
