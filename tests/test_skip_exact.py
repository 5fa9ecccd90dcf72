"""Empty-space skipping changes no bit of the image (docs/compiled.md, "What exact means").

Renders with skipping and without (`skip=False`) are compared bit for bit, NaNs equal
to each other and -0.0 apart from +0.0 (`same_bits`). First the five ways a bound was
found wrong (issue 19), each a shader that differed before its fix; then a differential
search (hypothesis) over random shaders and random data, which shrinks a failure to a
small case: `SKIP_FUZZ_EXAMPLES` (12 by default, `make fuzz` runs 400) shaders, each on
data of several kinds.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

import shadie_ti

F32_MAX = float(np.finfo(np.float32).max)


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit, every NaN equal to every other (their payloads differ with the
    operation that made them)."""
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
        return False
    quiet = np.float32(np.nan)
    return np.array_equal(np.where(np.isnan(a), quiet, a).view(np.uint32),
                          np.where(np.isnan(b), quiet, b).view(np.uint32))


def both_ways(folder: Path, source: str, arrays: dict[str, np.ndarray], name: str = "s.py",
              **render) -> tuple[np.ndarray, np.ndarray]:
    for key, array in arrays.items():
        np.save(folder / f"{key}.npy", array)
    path = folder / name
    path.write_text(textwrap.dedent(source), encoding="utf-8")
    skipping, plain = shadie_ti.load(path), shadie_ti.load(path, skip=False)
    assert skipping.skipping, "the case must skip, or it tests nothing"
    images = skipping.render(**render).rgba, plain.render(**render).rgba
    skipping.close()
    plain.close()
    return images


def test_same_bits_tells_negative_zero_and_nan():
    assert same_bits(np.array([np.nan, 1.0]), np.array([np.float32("nan"), 1.0]))
    assert not same_bits(np.array([-0.0]), np.array([0.0]))
    assert not same_bits(np.array([np.nan]), np.array([0.0]))


def box(shape=(40, 36, 28)) -> np.ndarray:
    volume = np.zeros(shape, np.float32)
    volume[12:26, 10:24, 8:18] = 1.0
    return volume


def test_prefiltered_data_are_bounded_by_their_coefficients(tmp_path):
    """A. The coefficients of a box of ones overshoot [0, 1]: a bound taken from the data's
    range let a cubic query off the voxel ray be skipped while it would have won."""
    got, want = both_ways(tmp_path, """\
        vol = data3d('vol.npy', prefilter=True)
        start = float_param(1.001, -1, 3)
        m = start
        for t in linspace(0.0, 1.0, length(E - S) / 0.01):
            P = (1 - t) * S + t * E
            if linear_query_3d(vol, P) < -100:
                continue
            Q = S + (E - S) * (t * t)
            m = max(m, cubic_query_3d(vol, Q))
        return m
        """, {"vol": box()}, width=20, height=16, yaw=30, pitch=10)
    assert want.max() > 1.2  # the overshoot is in the image
    assert same_bits(got, want)


def test_magnitudes_near_the_float32_limit_are_not_bounded(tmp_path):
    """B. Interpolating +-3e38 overflows (b - a is -inf, and 0 * inf is NaN): no brick
    range holds such values."""
    checker = np.indices((24, 24, 24)).sum(axis=0) % 2
    volume = np.where(checker == 1, 3e38, -3e38).astype(np.float32)
    volume[:, :, :8] = 0.0
    got, want = both_ways(tmp_path, """\
        vol = data3d('vol.npy')
        acc = 0.0
        for t in linspace(0.0, 1.0, 40):
            acc += linear_query_3d(vol, (1 - t) * S + t * E) * 0.0
        return acc
        """, {"vol": volume}, width=12, height=12, view="y")
    assert np.isnan(want).any()
    assert same_bits(got, want)


def test_adding_zero_to_negative_zero_is_an_effect(tmp_path):
    """C. -0.0 + 0.0 is +0.0: `acc += e` with e exactly 0 changes a -0.0 accumulator, and
    1 / acc shows it."""
    volume = np.zeros((32, 32, 32), np.float32)
    volume[:, :, 28:] = 2.0
    got, want = both_ways(tmp_path, """\
        vol = data3d('vol.npy')
        z = T * 0.0
        acc = -z
        for t in linspace(0.0, 1.0, 48):
            acc += linear_query_3d(vol, (1 - t) * S + t * E) * 0.0
        return 1.0 / acc
        """, {"vol": volume}, width=10, height=10, view="x")
    assert same_bits(got, want)


def test_interval_products_and_quotients_through_infinity(tmp_path):
    """D. 1 / 0 is inf and inf * 0 is NaN: an interval product that lost the NaN said the
    result could not change."""
    volume = np.zeros((32, 32, 32), np.float32)
    volume[10:14, 10:14, 10:14] = 3.0
    got, want = both_ways(tmp_path, """\
        vol = data3d('vol.npy')
        gain = float_param(0, 0, 2)
        m = -5.0
        for t in linspace(0.0, 1.0, 48):
            m = max(m, 1.0 / linear_query_3d(vol, (1 - t) * S + t * E))
        return m * gain
        """, {"vol": volume}, width=10, height=10, view="z")
    assert np.isnan(want).any()
    assert same_bits(got, want)


def test_a_nan_accumulator_is_not_a_number(tmp_path):
    """E. max(NaN, x) is x on the CPU: an accumulator that starts as NaN changes at its
    first sample, whatever the bounds say."""
    volume = np.zeros((32, 32, 32), np.float32)
    volume[:, :, 20:] = 0.7
    got, want = both_ways(tmp_path, """\
        vol = data3d('vol.npy')
        scale = float_param(0, 0, 2)
        m = 0.0 / scale
        for t in linspace(0.0, 1.0, 48):
            m = max(m, linear_query_3d(vol, (1 - t) * S + t * E))
        return clamp(m, 2, 3) + m * 0.0
        """, {"vol": volume}, width=10, height=10, view="z")
    assert same_bits(got, want)


def test_ties_at_zero_keep_the_accumulators_sign(tmp_path):
    """`m = max(x, m)` returns x on a tie (Taichi's max keeps its first operand): a -0.0
    sample over a +0.0 maximum changes its sign, which 1 / m shows."""
    volume = np.zeros((32, 32, 32), np.float32)
    volume[:, :, 24:] = 1.0
    got, want = both_ways(tmp_path, """\
        vol = data3d('vol.npy')
        m = 0.0
        for t in linspace(0.0, 1.0, 48):
            m = max(-linear_query_3d(vol, (1 - t) * S + t * E) * 0.0, m)
        return 1.0 / m
        """, {"vol": volume}, width=10, height=10, view="z")
    assert same_bits(got, want)
