"""Empty-space skipping changes no bit of the image (docs/compiled.md, "What exact means").

Renders with skipping and without (`skip=False`) are compared bit for bit, NaNs equal
to each other and -0.0 apart from +0.0 (`same_bits`). First the five ways a bound was
found wrong (issue 19), each a shader that differed before its fix; then a differential
search (hypothesis) over random shaders and random data, which shrinks a failure to a
small case: `SKIP_FUZZ_EXAMPLES` (8 by default, `make fuzz` runs 400) shaders, each on
data of several kinds. A shader with no loop that skips compiles to the same kernel both
ways: it is discarded, and the search fails when too few were compared
(`test_skipping.differential_search`).
"""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

import shadie_ti

from .test_skipping import differential_search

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


# ---------------------------------------------------------------------- the differential search

EXAMPLES = int(os.environ.get("SKIP_FUZZ_EXAMPLES", "8"))
SHAPE = (24, 20, 16)

HEADER = textwrap.dedent("""\
    vol = data3d('vol.npy')
    pre = data3d('vol.npy', prefilter=True)
    half = data3d('vol.npy', dtype='float16')
    lung = data4d('lung.npy')
    small = data3d('small.npy', outside=-3)
    a = float_param(1.5, -10, 10)
    b = float_param(-0.5, -10, 10)
    f = float_param(0.4, 0, 3)
    z = float_param(1, 0, 1)
    cut = float_param(0, -1, 1)
    N = float3_param(0, 0.3, -1, min=-1, max=1)
    def lift(x, y):
        return x * 2 - y
    def at(d, p):
        return linear_query_3d(d, p)
    """)

#: queries on the voxel ray, off it (a point that is not linear in t, a constant one, a
#: user function's), of prefiltered, float16, 4D (a frame of parameters, or of t), cut and
#: smaller datasets, and gradients
QUERIES = [
    "linear_query_3d(vol, P)", "nearest_query_3d(vol, P)", "cubic_query_3d(vol, P)",
    "cubic_query_3d(pre, P)", "linear_query_3d(pre, Q)", "cubic_query_3d(pre, Q)",
    "linear_query_3d(half, P)", "linear_query_3d(vol, Q)", "at(vol, P)", "at(pre, Q)",
    "linear_query_3d(vol, float3(0.5))", "linear_query_3d(small, P)",
    "linear_query_3d_cut(vol, P, N, cut)", "cubic_query_3d_cut(pre, P, N, cut)",
    "linear_query_4d(lung, P, f)", "cubic_query_4d(lung, P, f + t)",
    "length(linear_gradient_3d(vol, P))", "linear_query_3d(vol, P) * 0.0",
]
ATOMS = ["0", "1", "0.5", "2", "-1", "a", "b", "z", "t", "q", "w", "m", "acc", "-0.0",
         "(0.0 / z)", "(1.0 / z)", "3e38"]


@st.composite
def expressions(draw, depth: int = 2) -> str:
    if depth == 0 or draw(st.booleans()):
        return draw(st.sampled_from(ATOMS))
    kind = draw(st.sampled_from(["bin", "bin", "call", "ifexp", "neg", "lift"]))
    left, right = draw(expressions(depth - 1)), draw(expressions(depth - 1))
    if kind == "bin":
        return f"({left} {draw(st.sampled_from(['+', '-', '*', '/']))} {right})"
    if kind == "call":
        fn = draw(st.sampled_from(["min", "max", "abs", "clamp", "sqrt", "floor"]))
        if fn in ("min", "max"):
            return f"{fn}({left}, {right})"
        if fn == "clamp":
            return f"clamp({left}, {right}, 3)"
        return f"{fn}({left})"
    if kind == "ifexp":
        return f"({left} if {left} < {right} else {right})"
    if kind == "lift":
        return f"lift({left}, {right})"
    return f"(-{left})"


@st.composite
def statements(draw) -> str:
    kind = draw(st.sampled_from(["continue", "continue", "max", "max_second", "min",
                                 "min_second", "add", "sub", "mul", "break", "return",
                                 "if_max", "local", "else"]))
    op = draw(st.sampled_from(["<", "<=", ">", ">=", "==", "!="]))
    test = f"{draw(expressions(1))} {op} {draw(expressions(1))}"
    e = draw(expressions())
    return {
        "continue": f"if {test}: continue",
        "max": f"m = max(m, {e})",
        "max_second": f"m = max({e}, m)",
        "min": f"m = min(m, {e})",
        "min_second": f"m = min({e}, m)",
        "add": f"acc += {e}",
        "sub": f"acc -= {e}",
        "mul": f"acc *= {e}",
        "break": f"if {test}: break",
        "return": f"if {test}: return float3(m, acc, 7)",
        "if_max": f"if {test}:\n        m = max(m, {e})",
        "local": f"w = {e}",
        "else": f"if {test}:\n        w = {e}\n    else:\n        w = {e}",
    }[kind]


#: what the accumulators start as: numbers, -0.0 at run time, NaN and infinity (z = 0)
STARTS = ["-2.0", "0.0", "-(T * 0.0)", "0.0 / (z - z)", "1.0 / (z - z)", "3e38"]
#: what the shader returns: the accumulators, or a windowed value of m alone (step 3 of
#: skipping.py: samples that cannot change it are skipped, the ray stops once it cannot)
RESULTS = ["float3(m, acc, 0)", "float3(1.0 / m, 1.0 / acc, 0)", "clamp((m - a) / 2, 0, 1)",
           "clamp(m, b, a) + m * 0.0", "min(m, a) * z", "float3(clamp(m - b, 0, 1))"]


@st.composite
def skipping_shaders(draw) -> str:
    body = "\n    ".join(draw(st.lists(statements(), min_size=1, max_size=4)))
    result = draw(st.sampled_from(RESULTS))
    if "acc" not in result:  # step 3: m is all that is returned
        body = f"m = {draw(st.sampled_from(['max', 'min']))}(m, {draw(expressions())})"
    return HEADER + textwrap.dedent("""\
        m = {m0}
        acc = {acc0}
        for t in linspace(0.0, 1.0, length(E - S) / 0.04):
            P = (1 - t) * S + t * E
            Q = S + (E - S) * (t * t)
            q = {query}
            w = {second}
            {body}
        return {result}
        """).format(m0=draw(st.sampled_from(STARTS)), acc0=draw(st.sampled_from(STARTS)),
                    query=draw(st.sampled_from(QUERIES)), second=draw(st.sampled_from(QUERIES)),
                    body=body, result=result)


def _blocks(rng: np.random.Generator, values: list[float], shape=SHAPE) -> np.ndarray:
    coarse = rng.choice(values, size=[-(-n // 8) for n in shape])
    volume = np.kron(coarse, np.ones((8,) * len(shape)))[tuple(slice(0, n) for n in shape)]
    return volume.astype(np.float32)


def flavour(kind: str, seed: int, shape=SHAPE) -> np.ndarray:
    """Data of one kind: blocks constant over bricks (so bricks are often provably empty)
    of values the shaders compare against, zeros and signed zeros, the float32 limit,
    NaN and infinity."""
    rng = np.random.default_rng(seed)
    if kind == "sparse":
        volume = np.zeros(shape, np.float32)
        volume[8:12, 4:12, 4:10] = 3.0
    elif kind == "constant":
        volume = np.full(shape, 0.5, np.float32)
    elif kind == "extremes":  # brick extremes equal to the shaders' constants
        volume = _blocks(rng, [-1.0, 0.0, 0.5, 1.0, 2.0], shape)
    elif kind == "negative":
        volume = -_blocks(rng, [0.5, 1.0, 4.0], shape) - 0.25
    elif kind == "huge":
        volume = _blocks(rng, [0.0, 3e38, -3e38, 1.0], shape)
    elif kind == "zeros":
        volume = _blocks(rng, [0.0, -0.0, 0.0], shape)
        volume[rng.random(shape) < 0.2] = -0.0
    elif kind == "nonfinite":
        volume = _blocks(rng, [0.0, 1.0, 2.0], shape)
        volume[rng.random(shape) < 0.02] = np.nan
        volume[rng.random(shape) < 0.02] = np.inf
        volume[rng.random(shape) < 0.02] = -np.inf
    else:
        volume = _blocks(rng, [-2.0, 0.0, 0.5, 1.0, 4.0], shape)
        noisy = rng.random(shape) < 0.05
        volume[noisy] += rng.normal(0.0, 1.0, int(noisy.sum())).astype(np.float32)
    return volume


KINDS = ["blocky", "sparse", "constant", "extremes", "negative", "huge", "zeros", "nonfinite"]


def datasets_of(kind: str) -> dict[str, object]:
    """The shader's datasets, made by hand (`Dataset`) so NaN and infinity stay as they are
    (a file's are mended as it is read: docs/data.md)."""
    from shadie_ti.volumes4d.dataset import Dataset

    volume = flavour(kind, 1)
    lung = np.stack([flavour(kind, seed) for seed in (2, 3, 4)])
    small = flavour(kind, 5, (10, 12, 8))
    with np.errstate(over="ignore"):  # +-3e38 is +-inf in float16
        half = volume.astype(np.float16)
    return {"vol": Dataset(volume, 3), "pre": Dataset(volume, 3), "half": Dataset(half, 3),
            "lung": Dataset(lung, 3, frames=3), "small": Dataset(small, 3)}


CAMERAS = [{"view": "z"}, {"view": "-x"}, {"yaw": 35, "pitch": 20}, {"yaw": 200, "pitch": -40}]
PARAMS = [{}, {"a": -10.0, "b": 10.0, "z": 0.0, "f": 3.0, "cut": -1.0},
          {"a": 10.0, "b": -10.0, "z": 0.0, "f": 0.0, "cut": 1.0}, {"z": 0.0},
          {"a": 0.5, "b": 0.5, "cut": 0.0}]


def test_random_shaders_on_random_data_render_the_same_bits(tmp_path_factory):
    def compare(source: str, kind: str) -> bool:
        folder = tmp_path_factory.mktemp("exact")
        path = folder / "shader.py"
        path.write_text(source, encoding="utf-8")
        for name in ("vol", "lung", "small"):  # what `shadie check` reads (the shapes)
            np.save(folder / f"{name}.npy", np.zeros((3, 4, 4, 4) if name == "lung"
                                                      else (4, 4, 4), np.float32))
        data = datasets_of(kind)
        skipping = shadie_ti.load(path, datasets=data)
        if not skipping.skipping:  # no loop that skips: the same kernel both ways
            skipping.close()
            return False
        plain = shadie_ti.load(path, datasets=data, skip=False)
        assert plain.skipping == []
        try:
            for camera, params in zip(CAMERAS, PARAMS):
                got = skipping.render(10, 8, params=params, **camera).rgba
                want = plain.render(10, 8, params=params, **camera).rgba
                assert same_bits(got, want), (kind, camera, params, source)
        finally:
            skipping.close()
            plain.close()
        return True

    differential_search(compare, skipping_shaders(), st.sampled_from(KINDS),
                        examples=EXAMPLES, what="random shaders on random data")


def test_float16_beyond_its_range_is_said_once_not_warned_by_numpy(tmp_path, recwarn):
    """dtype='float16' holds +-65504: a larger value is stored as +-inf, which our own line
    says (the count, the dataset, the way out), never NumPy's "overflow encountered in
    cast"; and the bounds of empty-space skipping know the stored infinity."""
    volume = np.zeros((16, 16, 16), np.float32)
    volume[2:4, 2:4, 2:4] = 1e6
    volume[10, 10, 10] = -7e4
    np.save(tmp_path / "big.npy", volume)
    (tmp_path / "s.py").write_text("v = data3d('big.npy', dtype='float16')\nm = 0.0\n"
                                   "for t in linspace(0, 1, 30):\n"
                                   "    m = max(m, nearest_query_3d(v, (1 - t) * S + t * E))\n"
                                   "return m\n", encoding="utf-8")
    shader = shadie_ti.load(tmp_path / "s.py")
    said = [str(w) for w in shader.warnings if "float16" in str(w)]
    assert len(said) == 1 and "9 of 4,096 values" in said[0] and "big.npy" in said[0]
    assert "dtype='float32'" in said[0]
    assert not [w for w in recwarn if "overflow" in str(w.message)]
    assert shader.skipping, "the MIP must skip, or the comparison below tests nothing"
    got = shader.render(8, 8, view="z").rgba
    plain = shadie_ti.load(tmp_path / "s.py", skip=False).render(8, 8, view="z").rgba
    assert np.isinf(got).any() and same_bits(got, plain)
