"""A cubic query's planes and a linear gradient's axes are loops in the kernel
(`lib.UNROLLED` False, the default), and a quick kernel's 4D queries read their two
frames in a loop (`load(..., quick=True)`): less for Taichi to compile, docs/compiled.md.
A loop computes what the unrolled copies computed, in the same order: a shader of every
query the loops touch (3D and 4D, values and gradients, frames blended, in the kernel and
in a function compiled once) renders the same bits every way, through the edge of the box
and outside it. (The values themselves are
held to NumPy oracles by tests/test_queries.py, with the default.)"""

from __future__ import annotations

import numpy as np

import shadie_ti
from shadie_ti.to_taichi import lib

from .render_helpers import load_shader

SHADER = """\
ct = data3d('ct.npy')
lung = data4d('lung.npy')
steps = 12


def breath(Q):
    # called twice: compiled once, a Taichi real function on the CPU
    return linear_query_4d(lung, Q, T * 2.5) + cubic_gradient_4d(lung, Q, T * 2.5).z


total = float3(0)
for t in linspace(0, 1, steps):
    P = (1 - t) * S + t * E
    total += float3(cubic_query_3d(ct, P), cubic_query_4d(lung, P, T * 2.5), breath(P))
    total.z += breath(0.5 * (P + E))
    total += cubic_gradient_3d(ct, P) * 0.01 + cubic_gradient_4d(lung, P, T * 2.5) * 0.01
    total += linear_gradient_3d(ct, P) + linear_gradient_4d(lung, P, T * 2.5)
return total / steps
"""


def test_loops_render_the_bits_of_the_unrolled_taps(tmp_path):
    rng = np.random.default_rng(7)
    arrays = {"ct": rng.normal(size=(14, 11, 9)).astype(np.float32),
              "lung": rng.normal(size=(3, 10, 12, 8)).astype(np.float32)}
    assert lib.UNROLLED is False  # the default
    view = dict(yaw=35.0, pitch=20.0, distance=1.6, time=0.3)  # frame 0.75: both blended
    images = {}
    for unrolled in (False, True):
        lib.UNROLLED = unrolled  # read when the kernel compiles, at its first launch
        try:
            shader = load_shader(tmp_path, SHADER, arrays)
            assert not shader.quick
            images[unrolled] = shader.render(12, 10, **view).rgba
            shader.close()
        finally:
            lib.UNROLLED = False
    quick = shadie_ti.load(tmp_path / "shader.py", quick=True)
    assert quick.context.datasets["lung"].frames_in_loop
    images["quick"] = quick.render(12, 10, **view).rgba
    quick.close()
    assert np.isfinite(images[False]).all() and images[False][..., :3].std() > 0.01
    assert np.array_equal(images[False], images[True])
    assert np.array_equal(images[False], images["quick"])
