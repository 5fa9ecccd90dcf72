"""User functions compiled once (Taichi real functions on the CPU) rather than inlined at
each call: which ones the generator marks, that they give the shader's values and the
inlined kernel's image bit for bit, and that Taichi's offline cache keeps two shaders
whose functions were swapped apart (to_taichi/real_functions.py)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from shadie_ti.pipeline import compile
from shadie_ti.to_taichi import emit
from tests.render_helpers import load_shader, probe

SHAPE = (9, 9, 9)


def ramp() -> np.ndarray:
    i, j, k = np.meshgrid(*(np.arange(n, dtype=np.float32) for n in SHAPE), indexing="ij")
    return i + 2 * j + 3 * k


def generated(source: str) -> str:
    return emit(compile("shader.py", source=source).typed)


def marked(source: str) -> set[str]:
    """The user functions the module compiles once: `@_ctx.function` ones, by name."""
    text = generated(source)
    return set(re.findall(r"@_ctx\.function\n\s*def _f\d+_(\w+)\(", text))


HEADER = "vol = data3d('vol.npy')\ntf = data1d_rgba('tf.png')\n"


def test_only_volume_queries_and_loops_inlined_twice_are_compiled_once():
    source = HEADER + """
def twice(p):          # a volume query, called at two places: compiled once
    return linear_query_3d(vol, p)

def once(p):           # called at one place: inlined
    return cubic_query_3d(vol, p)

def lookup(x):         # a table lookup, called twice: inlined (a call would cost more)
    return linear_query_1d_rgba(tf, x).r

def square(x):         # arithmetic, called twice: inlined
    return x * x

def looping(n):        # a loop, called twice: compiled once
    s = 0.0
    for i in range(n):
        s += square(float(i))
    return s

def inner(p):          # called once, from a function compiled once: inlined there
    return linear_query_3d(vol, p + 0.1)

def outer(p):          # queries a volume through `inner`, called twice: compiled once
    return 2 * inner(p)

def leaf(p):           # called once from a function compiled once: inlined there
    return nearest_query_3d(vol, p)

def caller(p):
    return leaf(p) + linear_query_3d(vol, p)

c = 0.5 * (S + E)
a = twice(c) + twice(S) + once(E) + lookup(0.5) + lookup(0.25) + square(2.0) + square(3.0)
b = looping(3) + looping(4) + outer(c) + outer(S) + caller(c) + caller(E)
return a + b
"""
    assert marked(source) == {"twice", "looping", "outer", "caller"}


def test_a_function_of_a_dataset_argument_is_compiled_once_per_dataset():
    source = """
a = data3d('a.npy')
b = data3d('b.npy')

def at(vol, p):
    return linear_query_3d(vol, p)

return at(a, S) + at(a, E) + at(b, S)
"""
    text = generated(source)
    # two instances: at(a, ...) inlined twice, compiled once; at(b, ...) once, inlined
    assert len(re.findall(r"@_ctx\.function\n\s*def _f\d+_at\(", text)) == 1
    assert len(re.findall(r"@ti\.func\n\s*def _f\d+_at\(", text)) == 1


@pytest.fixture
def real_functions(monkeypatch):
    """A function that loads a shader with real functions on or off."""
    def load(folder, source, on: bool, **arrays):
        monkeypatch.setenv("SHADIE_REAL_FUNCTIONS", "1" if on else "0")
        shader = load_shader(folder, source, arrays, name=f"shader_{int(on)}.py")
        assert shader.context.passing.real is on
        return shader
    return load


def test_the_values_of_a_function_compiled_once_are_numpys(tmp_path, real_functions):
    source = """
vol = data3d('vol.npy')
k = int_param(3, 1, 8, 'K')

def mean_at(p, n):
    s = 0.0
    for i in range(n):
        s += linear_query_3d(vol, p)
    return s / n

def gradient_z(p):
    return cubic_gradient_3d(vol, p).z

c = 0.5 * (S + E)
return float3(mean_at(c, k), mean_at(c, k + 2) + gradient_z(c), gradient_z(c))
"""
    shader = real_functions(tmp_path, source, True, vol=ramp())
    assert generated(source).count("@_ctx.function") == 2
    centre = ramp()[4, 4, 4]  # the box centre is voxel (4, 4, 4)'s centre
    # d/dz of i + 2j + 3k in scene units: 3 per voxel, 9 voxels across the unit box
    want = np.array([centre, centre + 27.0, 27.0])
    np.testing.assert_allclose(probe(shader)[:3], want, rtol=1e-4)
    np.testing.assert_allclose(probe(shader, k=5)[:3], want, rtol=1e-4)


#: functions inside functions, a dataset argument, a loop with a break, 4D frames, a
#: parameter, jitter, an early return: the cases a rewrite could get wrong
BUSY = """
ct = data3d('ct.npy')
moving = data4d('moving.npy')
tf = data1d_rgba('tf.png')
level = float_param(0.4, 0, 1, 'L')

def hit(vol, P, Q):
    t = 0.0
    for i in range(16):
        if linear_query_3d(vol, (1 - t) * P + t * Q) > level:
            break
        t += 1.0 / 16
    return t

def shade(P):
    g = cubic_gradient_3d(ct, P)
    if length(g) == 0:
        return float4(0)
    c = linear_query_1d_rgba(tf, linear_query_3d(ct, P))
    return float4(c.rgb * abs(normalize(g).z), c.a)

def both(P, Q):
    return shade(P) + shade(Q) + float4(hit(ct, P, Q))

def moved(P):
    return linear_query_4d(moving, P, T * frame_count(moving))

t0 = hit(ct, S, E) + jitter * 0.01
colour = both(S, E) + both(E, S) + both((1 - t0) * S + t0 * E, E)
return float4(colour.rgb * 0.2 + float3(moved(S) + moved(E)), min(colour.a, 1))
"""


def test_a_kernel_of_functions_compiled_once_is_the_inlined_ones_bit_for_bit(
        tmp_path, real_functions):
    rng = np.random.default_rng(3)
    arrays = {"ct": rng.uniform(0, 1, (10, 11, 12)).astype(np.float32),
              "moving": rng.uniform(0, 1, (3, 8, 9, 10)).astype(np.float32)}
    from PIL import Image

    table = (rng.uniform(0, 1, (1, 16, 4)) * 255).astype(np.uint8)
    Image.fromarray(table, mode="RGBA").save(tmp_path / "tf.png")
    once = real_functions(tmp_path, BUSY, True, **arrays)
    assert generated(BUSY).count("@_ctx.function") == 4  # hit(ct, ...), shade, both, moved
    inlined = real_functions(tmp_path, BUSY, False, **arrays)
    for time, yaw, params in ((0.0, 30, {}), (0.7, -50, {"level": 0.6})):
        a = once.render(24, 20, yaw=yaw, pitch=20, time=time, params=params).rgba
        b = inlined.render(24, 20, yaw=yaw, pitch=20, time=time, params=params).rgba
        assert np.isfinite(a).all() and a.std() > 0
        np.testing.assert_array_equal(a, b)


SWAPPED = """
vol = data3d('vol.npy')

def first(p):
    return linear_query_3d(vol, p)

def second(p):
    return 2 * linear_query_3d(vol, p) + 1

c = 0.5 * (S + E)
return float3({x}(c) + {x}(c), {y}(c) + {y}(c), 0)
"""


def test_shaders_whose_functions_swap_places_keep_their_own_kernels(tmp_path, real_functions):
    """Taichi lists a kernel's real functions in the order of their addresses, and its
    calls by the order they are met: without the labels (`_s_id`, `_s_label`) these two
    kernels have one offline-cache key, and the second loaded renders the first."""
    centre = float(ramp()[4, 4, 4])
    for x, y, want in (("first", "second", (2 * centre, 4 * centre + 2)),
                       ("second", "first", (4 * centre + 2, 2 * centre))):
        folder = tmp_path / x
        folder.mkdir()
        source = SWAPPED.format(x=x, y=y)
        shader = real_functions(folder, source, True, vol=ramp())
        assert generated(source).count("@_ctx.function") == 2
        np.testing.assert_allclose(probe(shader)[:2], want, rtol=1e-5)
