"""Empty-space skipping is invisible: the same image with and without it.

- The brick tables against a brute-force NumPy oracle (NaN, infinity, edges).
- Every shipped shader on the small sample data, rendered with skipping and
  without (`skip=False`, every sample evaluated): the images are equal. The
  shaders whose loops skip are listed, so a regression of the analysis shows.
- Random march loops (hypothesis): queries of 3D, 4D, cut and smaller datasets,
  arithmetic, `continue`, `break`, `return`, reductions and accumulations, on
  blocky data where bricks are often provably empty; equal images again.
- Where only the returned value matters (a MIP windowed by `clamp`), samples
  that cannot change it are skipped and the ray stops once it cannot change:
  random windowed MIPs render the same both ways too.
- Skipping does skip: counted samples (`count_samples=True`) add up to every
  sample, and most of an empty volume is skipped.

A comparison is only worth its time when the two sides run different kernels: a shader
whose loops do not skip compiles to the same code either way. Each random search
(`differential_search`) discards such a shader (hypothesis `assume`), counts the examples
it really compared, prints the count and fails when too few were.
"""

from __future__ import annotations

import itertools
import math
import textwrap
import time
from collections import Counter
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import shadie_ti
from shadie_ti.to_taichi import lib
from shadie_ti.to_taichi.fields import FOOTPRINTS, brick_ranges, macro_ranges

from .render_helpers import shipped_datasets
from .test_shaders_render import SHADERS

#: the shipped shaders whose march loops skip empty space (dose4d_cut accumulates a
#: colour on every sample: nothing there is provably unchanged)
SKIPPING = {"mip", "position", "implicit_phong", "tf", "tf_phong", "mip_tumour", "lung_phases",
            "dose_std", "lq_survival", "dose_margin"}


def oracle_ranges(volume: np.ndarray, footprint: tuple[int, int], brick: int = lib.BRICK):
    """Min and max over each brick's footprint window, by slicing, in float64."""
    below, above = footprint
    counts = [-(-n // brick) for n in volume.shape]
    lo = np.empty(counts)
    hi = np.empty(counts)
    for b in itertools.product(*(range(c) for c in counts)):
        window = tuple(slice(max(i * brick + below, 0), min(i * brick + brick + above, n))
                       for i, n in zip(b, volume.shape))
        block = volume[window].astype(np.float64)
        lo[b], hi[b] = block.min(), block.max()
    return lo, hi


@pytest.mark.parametrize("method", sorted(FOOTPRINTS))
def test_brick_ranges_bound_every_footprint(method):
    rng = np.random.default_rng(3)
    volume = rng.normal(0.0, 100.0, (21, 16, 9)).astype(np.float32)
    volume[3, 4, 5] = np.nan
    volume[20, 15, 8] = np.inf
    volume[10, 2, 2] = 2e38  # beyond lib.BOUND_LIMIT: an interpolation may overflow
    got = brick_ranges(volume, FOOTPRINTS[method])
    lo, hi = oracle_ranges(volume, FOOTPRINTS[method])
    # NaN, infinity or a magnitude past the limit in the footprint: unknown, (NaN, NaN)
    unknown = ~(np.maximum(np.abs(lo), np.abs(hi)) < lib.BOUND_LIMIT)
    assert np.isnan(lo).any() and np.isinf(hi).any() and (np.abs(hi) == np.float32(2e38)).any()
    assert np.isnan(got[unknown]).all() and not np.isnan(got[~unknown]).any()
    known = ~unknown
    assert (got[..., 0][known] <= lo[known]).all() and (got[..., 1][known] >= hi[known]).all()
    # and tight: widened by the documented slack, no more
    slack = lib.RANGE_SLACK * np.maximum(np.abs(lo), np.abs(hi)) + 1e-3
    finite = known & np.isfinite(hi)
    assert (got[..., 0][finite] >= lo[finite] - slack[finite]).all()
    assert (got[..., 1][finite] <= hi[finite] + slack[finite]).all()


@pytest.mark.parametrize("method", sorted(FOOTPRINTS))
def test_macro_ranges_bound_every_macro_bricks_footprint(method):
    """A macro brick's range holds every value its bricks' ranges hold: the minimum and
    maximum over the macro brick's own footprint window (partial ones at the far edges
    and a 4D stack of two frames included)."""
    rng = np.random.default_rng(5)
    frames = rng.normal(0.0, 100.0, (2, 70, 33, 9)).astype(np.float32)
    frames[1, 40:, :, :] += 1000.0
    got = macro_ranges(np.stack([brick_ranges(f, FOOTPRINTS[method]) for f in frames]))
    size = lib.BRICK << lib.MACRO_BITS
    for frame, volume in zip(got, frames):
        lo, hi = oracle_ranges(volume, FOOTPRINTS[method], brick=size)
        assert frame.shape == lo.shape + (2,)
        assert (frame[..., 0] <= lo).all() and (frame[..., 1] >= hi).all()
        slack = lib.RANGE_SLACK * np.maximum(np.abs(lo), np.abs(hi)) + 1e-3
        assert (frame[..., 0] >= lo - slack).all() and (frame[..., 1] <= hi + slack).all()


def test_the_shipped_shaders_that_skip(sample_data):
    """Which shipped shaders have a loop that skips: those the test below compares both
    ways (the others, dose4d_cut, compile one and the same kernel either way)."""
    found = set()
    for path in SHADERS:
        shader = shadie_ti.load(path, datasets=shipped_datasets(path, sample_data))
        if shader.skipping:
            found.add(path.stem)
        shader.close()
    assert found == SKIPPING


@pytest.mark.parametrize("path", [p for p in SHADERS if p.stem in SKIPPING],
                         ids=lambda p: p.stem)
def test_shipped_shaders_look_the_same_with_and_without_skipping(path, sample_data):
    datasets = shipped_datasets(path, sample_data)
    skipping = shadie_ti.load(path, datasets=datasets)
    plain = shadie_ti.load(path, datasets=datasets, skip=False)
    assert skipping.skipping and plain.skipping == []  # two different kernels
    for view in ({"yaw": 25, "pitch": 15, "time": 1.0}, {"view": "z", "time": 0.3}):
        np.testing.assert_array_equal(skipping.render(40, 32, **view).rgba,
                                      plain.render(40, 32, **view).rgba)


def test_skipped_and_evaluated_samples_add_up(tmp_path):
    volume = np.zeros((32, 32, 32), np.float32)
    volume[:, :, 20:22] = 5.0  # a bright slab: before it everything is 0, after it nothing wins
    np.save(tmp_path / "slab.npy", volume)
    (tmp_path / "mip.py").write_text(textwrap.dedent("""\
        vol = data3d('slab.npy')
        m = 0.0
        for t in linspace(0.0, 1.0, 64):
            m = max(m, linear_query_3d(vol, (1 - t) * S + t * E))
        return m
        """))
    counted = shadie_ti.load(tmp_path / "mip.py", count_samples=True)
    frame = counted.render(16, 16, view="z")
    samples = frame.metadata["samples"]
    assert samples["evaluated"] + samples["skipped"] == 16 * 16 * 64
    # before the slab nothing beats m = 0: only the slab's brick and its neighbour's edge
    assert samples["skipped"] > 0.6 * 16 * 16 * 64
    np.testing.assert_array_equal(frame.rgba[..., 0], np.full((16, 16), 5.0, np.float32))
    plain = shadie_ti.load(tmp_path / "mip.py", count_samples=True, skip=False)
    assert plain.render(16, 16, view="z").metadata["samples"] == {
        "evaluated": 16 * 16 * 64, "skipped": 0, "queries_elided": 0}


# ---------------------------------------------------------------------- random march loops

QUERIES = [
    "linear_query_3d(vol, P)", "nearest_query_3d(vol, P)", "cubic_query_3d(vol, P)",
    "linear_query_3d_cut(vol, P, N, cut)", "linear_query_4d(lung, P, f)",
    "cubic_query_4d(lung, P, 1.5)", "linear_query_3d(small, P)",
    "linear_query_3d(vol, P + float3(0.05, 0, 0))", "linear_query_3d(vol, float3(0.5))",
]

#: the datasets and parameters every random shader declares
HEADER = textwrap.dedent("""\
    vol = data3d('vol.npy')
    lung = data4d('lung.npy')
    small = data3d('small.mha', outside=-3)
    a = float_param(1.5, -10, 10)
    b = float_param(-0.5, -10, 10)
    f = float_param(0.4, 0, 3)
    cut = float_param(0, -1, 1)
    N = float3_param(0, 0.3, -1, min=-1, max=1)
    """)

numbers = st.sampled_from(["0", "1", "0.5", "2", "-1", "a", "b", "t", "q", "w", "m"])


@st.composite
def expressions(draw, depth: int = 2) -> str:
    if depth == 0 or draw(st.booleans()):
        return draw(numbers)
    kind = draw(st.sampled_from(["bin", "bin", "call", "ifexp", "neg"]))
    left, right = draw(expressions(depth - 1)), draw(expressions(depth - 1))
    if kind == "bin":
        op = draw(st.sampled_from(["+", "-", "*", "/"]))
        return f"({left} {op} {right})"
    if kind == "call":
        fn = draw(st.sampled_from(["min", "max", "abs", "clamp", "sqrt", "floor"]))
        if fn in ("min", "max"):
            return f"{fn}({left}, {right})"
        if fn == "clamp":
            return f"clamp({left}, {right}, 3)"
        if fn == "sqrt":
            return f"sqrt(abs({left}))"
        return f"{fn}({left})"
    if kind == "ifexp":
        return f"({left} if {left} < {right} else {right})"
    return f"(-{left})"


@st.composite
def comparisons(draw) -> str:
    op = draw(st.sampled_from(["<", "<=", ">", ">=", "==", "!="]))
    test = f"{draw(expressions(1))} {op} {draw(expressions(1))}"
    if draw(st.integers(0, 3)) == 0:
        test = f"{test} and not {draw(expressions(0))} > a"
    return test


@st.composite
def statements(draw) -> str:
    kind = draw(st.sampled_from(["continue", "continue", "max", "min", "add", "mul", "break",
                                 "return", "if_max", "local", "else"]))
    test = draw(comparisons())
    e = draw(expressions())
    return {
        "continue": f"if {test}: continue",
        "max": f"m = max(m, {e})",
        "min": f"m = min({e}, m)",
        "add": f"acc += {e}",
        "mul": f"acc *= {e}",
        "break": f"if {test}: break",
        "return": f"if {test}: return float3(m, acc, 7)",
        "if_max": f"if {test}:\n        m = max(m, {e})",
        "local": f"w = {e}",
        "else": f"if {test}:\n        w = {e}\n    else:\n        w = {e}",
    }[kind]


@st.composite
def march_shaders(draw) -> str:
    query = draw(st.sampled_from(QUERIES))
    second = draw(st.sampled_from(QUERIES))
    body = "\n    ".join(draw(st.lists(statements(), min_size=1, max_size=4)))
    return HEADER + textwrap.dedent("""\
        m = -2.0
        acc = 1.0
        for t in linspace(0.0, 1.0, length(E - S) / 0.03):
            P = (1 - t) * S + t * E
            q = {query}
            w = {second}
            {body}
        return float3(m, acc, 0)
        """).format(query=query, second=second, body=body)


def blocky(shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """Values constant over 8^3 blocks (so bricks are often provably empty), a few
    noisy blocks, in [-2, 4]."""
    coarse = rng.choice([-2.0, 0.0, 0.5, 1.0, 4.0], size=[-(-n // 8) for n in shape])
    volume = np.kron(coarse, np.ones((8,) * len(shape)))[tuple(slice(0, n) for n in shape)]
    noisy = rng.random(volume.shape) < 0.05
    volume[noisy] += rng.normal(0.0, 1.0, int(noisy.sum()))
    return volume.astype(np.float32)


@pytest.fixture(scope="module")
def march_folder(tmp_path_factory):
    import SimpleITK as sitk

    folder = tmp_path_factory.mktemp("march")
    rng = np.random.default_rng(11)
    np.save(folder / "vol.npy", blocky((30, 26, 20), rng))
    np.save(folder / "lung.npy", np.stack([blocky((30, 26, 20), rng) for _ in range(3)]))
    small = sitk.GetImageFromArray(blocky((12, 14, 10), rng).transpose(2, 1, 0))
    small.SetSpacing((1.0, 1.0, 1.0))
    small.SetOrigin((8.0, 4.0, 3.0))
    sitk.WriteImage(small, str(folder / "small.mha"))
    return folder


COUNTER = itertools.count()

#: of a search's examples, the share that must really be compared (with `assume`
#: hypothesis draws until it has `examples` valid ones; a little slack for a run that
#: ends early, as a small search space may)
LEAST_COMPARED = 0.75


def differential_search(compare: Callable[..., bool], *strategies, examples: int,
                        what: str) -> Counter:
    """Run `compare` on `examples` draws of `strategies` (hypothesis, shrinking a failure).
    `compare` returns True when it compared two different kernels, False when the two
    sides would have run the same code (and it compared nothing): that draw is discarded
    (`assume`). Prints how many were compared and discarded, and fails when fewer than
    `LEAST_COMPARED` of `examples` were compared."""
    tally: Counter = Counter()
    start = time.perf_counter()

    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
    @given(st.tuples(*strategies))
    def one(drawn: tuple):
        compared = compare(*drawn)
        tally["compared" if compared else "discarded"] += 1
        assume(compared)

    one()
    print(f"\n{what}: {tally['compared']} compared both ways, {tally['discarded']} discarded "
          f"(no loop that skips), {time.perf_counter() - start:.1f} s")
    least = math.ceil(LEAST_COMPARED * examples)
    assert tally["compared"] >= least, \
        f"{what}: only {tally['compared']} of {examples} examples compared two kernels ({tally})"
    return tally


def same_both_ways(folder, stem: str, source: str, camera: dict,
                   params: dict | None = None) -> bool:
    """`source`, written to `folder` as a new shader, renders the same image bit for bit
    with skipping and without (`skip=False`); False, comparing nothing, when none of its
    loops skips (the two kernels would be the same)."""
    path = folder / f"{stem}{next(COUNTER)}.py"
    path.write_text(source, encoding="utf-8")
    skipping = shadie_ti.load(path)
    if not skipping.skipping:
        skipping.close()
        return False
    plain = shadie_ti.load(path, skip=False)
    assert plain.skipping == []
    try:
        np.testing.assert_array_equal(skipping.render(12, 10, params=params, **camera).rgba,
                                      plain.render(12, 10, params=params, **camera).rgba,
                                      err_msg=source)
    finally:
        skipping.close()
        plain.close()
    return True


def test_random_march_loops_look_the_same_with_and_without_skipping(march_folder):
    differential_search(
        lambda source, camera: same_both_ways(march_folder, "march", source, camera),
        march_shaders(), st.sampled_from([{"view": "z"}, {"view": "-x"},
                                          {"yaw": 35, "pitch": 20}, {"yaw": 200, "pitch": -40}]),
        examples=8, what="random march loops")


@st.composite
def windowed_mips(draw) -> str:
    """A MIP (or minimum) whose result saturates: only what the return shows matters."""
    op = draw(st.sampled_from(["max", "min"]))
    query = draw(st.sampled_from(QUERIES))
    value = draw(st.sampled_from(["q", "q * 2 - a", "(q - b) / 3", "abs(q)", "q + t"]))
    guard = draw(st.sampled_from(["", "if q < b: continue", "if t > 0.7: continue"]))
    result = draw(st.sampled_from([
        "clamp((m - a) / 2, 0, 1)", "clamp(m, b, a)", "min(m, a) * 3", "max(m, b)",
        "float3(clamp(m - b, 0, 1))", "(m if m > a else a) - b"]))
    start = "-2.0" if op == "max" else "4.0"
    return HEADER + textwrap.dedent("""\
        m = {start}
        for t in linspace(0.0, 1.0, length(E - S) / 0.03):
            P = (1 - t) * S + t * E
            q = {query}
            {guard}
            m = {op}(m, {value})
        return {result}
        """).format(start=start, query=query, guard=guard or "pass", op=op, value=value,
                    result=result)


def test_windowed_mips_look_the_same_with_and_without_skipping(march_folder):
    differential_search(
        lambda source, camera, params: same_both_ways(march_folder, "window", source, camera,
                                                      params),
        windowed_mips(), st.sampled_from([{"view": "z"}, {"yaw": 35, "pitch": 20}]),
        st.sampled_from([{}, {"a": -1.0, "b": 0.2}, {"a": 5.0, "b": -3.0}]),
        examples=6, what="windowed MIPs")


def test_a_windowed_mip_skips_what_it_cannot_show_and_stops_when_saturated(tmp_path):
    volume = np.full((32, 32, 32), -1000.0, np.float32)
    volume[:, :, 24:] = 3000.0  # behind the air: bone brighter than the window
    np.save(tmp_path / "ct.npy", volume)
    (tmp_path / "mip.py").write_text(textwrap.dedent("""\
        ct = data3d('ct.npy')
        low = float_param(-200, -1000, 1000)
        high = float_param(1500, 0, 3000)
        m = -1000.0
        for t in linspace(0.0, 1.0, 64):
            m = max(m, linear_query_3d(ct, (1 - t) * S + t * E))
        return clamp((m - low) / (high - low), 0, 1)
        """))
    # the same with a line after the return (never run: a warning): it stops the same
    text = (tmp_path / "mip.py").read_text()
    (tmp_path / "mip_dead.py").write_text(text + "unused = 1.5\n")
    counts = []
    for name in ("mip.py", "mip_dead.py"):
        shader = shadie_ti.load(tmp_path / name, count_samples=True)
        frame = shader.render(8, 8, view="z")
        np.testing.assert_array_equal(frame.rgba[..., 0], np.ones((8, 8), np.float32))
        samples = frame.metadata["samples"]
        assert samples["evaluated"] + samples["skipped"] == 8 * 8 * 64
        # the air cannot show (it is below `low`), and once past `high` nothing can change
        assert samples["evaluated"] < 0.3 * 8 * 8 * 64
        counts.append(samples)
    assert counts[0] == counts[1]


# ---------------------------------------------------------------------- queries not made

def test_a_query_read_only_by_tests_is_made_only_where_its_bounds_leave_them_open(tmp_path):
    """A MIP of a CT with a surface of a distance map (`dose_margin.py`'s loop): the
    distance is read only by `if` tests, so a brick far from the surface (its bounds
    decide both tests) is stepped for the MIP without querying the distance. The image
    is the one without skipping, and the one NumPy computes; read by an expression too,
    the distance is queried at every sample evaluated."""
    ct = np.zeros((32, 32, 32), np.float32)
    ct[4:28, 4:28, 4:28] = 1.0
    ct[10:14, 16:20, :] = 3.0  # a rod along z, beside the sphere
    np.save(tmp_path / "ct.npy", ct)
    x = np.arange(32, dtype=np.float64)
    distance = np.sqrt(sum(np.square(g - 20.0) for g in np.meshgrid(x, x, x, indexing="ij")))
    np.save(tmp_path / "dist.npy", (distance - 5.0).astype(np.float32))  # a 5-voxel sphere
    source = textwrap.dedent("""\
        ct = data3d('ct.npy')
        dist = data3d('dist.npy')
        m = 0.0
        hit = 0.0
        near = False
        for t in linspace(0.0, 1.0, 96):
            P = (1 - t) * S + t * E
            m = max(m, nearest_query_3d(ct, P))
            d = linear_query_3d(dist, P)
            if not near and d < 2:
                near = True
            if d < 0:
                hit = 1.0
                break
        return float3(m, hit, 1.0 if near else 0.0)
        """)
    (tmp_path / "surface.py").write_text(source)
    (tmp_path / "read.py").write_text(source.replace("hit = 1.0\n", "hit = d\n"))
    counted = shadie_ti.load(tmp_path / "surface.py", count_samples=True)
    frame = counted.render(16, 16, view="z")
    samples = frame.metadata["samples"]
    assert samples["queries_elided"] > 0.5 * samples["evaluated"]
    np.testing.assert_array_equal(
        frame.rgba, shadie_ti.load(tmp_path / "surface.py", skip=False).render(
            16, 16, view="z").rgba)
    # the oracle: rays along z through pixel centres; the sphere's disc hits, its 2-voxel
    # ring is near; the MIP is 3 on the rod's pixels, 1 over the cube, 0 outside
    centres = (np.arange(16) + 0.5) * 2.0 - 0.5  # voxel coordinates of the pixel centres
    cx, cy = np.meshgrid(centres, centres, indexing="xy")  # columns x, rows y (camera.py)
    off = np.hypot(cx - 20.0, cy - 20.0)
    sure = (off < 4.5) | (off > 7.5)  # away from the discs' edges (sampling decides there)
    np.testing.assert_array_equal(frame.rgba[..., 1][sure], (off < 5.0)[sure])
    np.testing.assert_array_equal(frame.rgba[..., 2][sure], (off < 7.0)[sure])
    assert frame.rgba[..., 0].max() == 3.0
    read = shadie_ti.load(tmp_path / "read.py", count_samples=True).render(16, 16, view="z")
    assert read.metadata["samples"]["queries_elided"] == 0
    assert read.metadata["samples"]["evaluated"] > 0


@st.composite
def surface_shaders(draw) -> str:
    """A MIP beside queries read only by `if` tests (of them, and of what the loop
    changes): what the tests decide must be what they decide with every query made."""
    mip = draw(st.sampled_from(QUERIES))
    query = draw(st.sampled_from([q for q in QUERIES if "float3(0.5)" not in q]))
    tests = st.sampled_from([
        "d < a", "d > b", "not near and d < a", "d < b or t > 0.6", "d == 0", "d != 1",
        "abs(d - a) < 0.5", "d * 2 < m", "near and d >= 1", "(d if d < a else b) > 0.25",
        "clamp(d, 0, 1) <= b"])
    effects = st.sampled_from([
        "near = True", "acc += t", "acc *= 0.5", "m = max(m, 1.5)", "break", "continue",
        "return float3(m, acc, 9)"])
    ifs = draw(st.lists(st.tuples(tests, effects), min_size=1, max_size=3))
    body = "\n    ".join(f"if {test}:\n        {effect}" for test, effect in ifs)
    return HEADER + textwrap.dedent("""\
        m = -2.0
        acc = 1.0
        near = False
        for t in linspace(0.0, 1.0, length(E - S) / 0.03):
            P = (1 - t) * S + t * E
            m = max(m, {mip})
            d = {query}
            {body}
        return float3(m, acc, 1 if near else 0)
        """).format(mip=mip, query=query, body=body)


#: the views and parameter values (a, b) the surface and sum shaders are drawn under
CAMERAS = st.sampled_from([{"view": "z"}, {"yaw": 35, "pitch": 20}, {"yaw": 200, "pitch": -40}])
PARAMETERS = st.sampled_from([{}, {"a": -1.0, "b": 0.2}, {"a": 3.5, "b": -3.0}])


def test_queries_read_only_by_tests_look_the_same_with_and_without_skipping(march_folder):
    differential_search(
        lambda source, camera, params: same_both_ways(march_folder, "surface", source, camera,
                                                      params),
        surface_shaders(), CAMERAS, PARAMETERS, examples=8, what="queries read only by tests")


# ---------------------------------------------------------------------- nested sums

def test_a_mean_over_the_frames_skips_where_every_frame_is_below_the_threshold(tmp_path):
    """`dose_std.py`'s loop: a nested loop sums a 4D query over the frames, and a sample
    whose mean is below a threshold does nothing. Where every frame of a brick is below
    it, the chunk is skipped (the sum bounded turn by turn, every frame's range); the
    image is the one without skipping and the one NumPy computes."""
    frames = np.zeros((3, 32, 32, 32), np.float32)
    frames[:, 8:16, 8:16, :] = [[[[5.0]]], [[[1.0]]], [[[3.0]]]]  # mean 3 in a rod along z
    np.save(tmp_path / "dose.npy", frames)
    (tmp_path / "mean.py").write_text(textwrap.dedent("""\
        dose = data4d('dose.npy')
        low = float_param(2, 0, 10)
        n = frame_count(dose)
        hits = 0.0
        for t in linspace(0.0, 1.0, 64):
            P = (1 - t) * S + t * E
            total = 0.0
            for f in range(n):
                total += linear_query_4d(dose, P, f)
            if total / n < low:
                continue
            hits += 1
        return hits
        """))
    counted = shadie_ti.load(tmp_path / "mean.py", count_samples=True)
    frame = counted.render(16, 16, view="z")
    samples = frame.metadata["samples"]
    assert samples["evaluated"] + samples["skipped"] == 16 * 16 * 64
    assert samples["skipped"] > 0.6 * 16 * 16 * 64
    plain = shadie_ti.load(tmp_path / "mean.py", skip=False).render(16, 16, view="z")
    np.testing.assert_array_equal(frame.rgba, plain.rgba)
    # the oracle: the rod's pixels (x and y in 8..15: columns and rows 4..7) see every
    # sample, the others none
    expected = np.zeros((16, 16), np.float32)
    expected[4:8, 4:8] = 64.0
    np.testing.assert_array_equal(frame.rgba[..., 0], expected)


@st.composite
def summing_shaders(draw) -> str:
    """A nested loop of sums (of 4D queries over the frames, of 3D queries, of the loop
    variable), then statements that read the sums."""
    count = draw(st.sampled_from(["n", "2", "0", "n - 1", "1"]))
    added = draw(st.sampled_from([
        "linear_query_4d(lung, P, j)", "linear_query_4d(lung, P, j * 0.5)",
        "cubic_query_4d(lung, P, j)", "linear_query_3d(vol, P)", "linear_query_3d(vol, P) * 2 - j",
        "linear_query_4d(lung, P, j) * b"]))
    second = draw(st.sampled_from(["q * q", "abs(q)", "1", "q - a"]))
    op = draw(st.sampled_from(["+=", "-="]))
    after = draw(st.lists(st.sampled_from([
        "if s < a: continue", "if s / 3 > b: continue", "if s2 > a and s < b: continue",
        "m = max(m, s)", "m = max(m, s2 - s)", "acc += s * 0", "if s > 4: break",
        "if s < b:\n        continue\n    acc += 1"]), min_size=1, max_size=3))
    body = "\n    ".join(after)
    return HEADER + textwrap.dedent("""\
        n = frame_count(lung)
        m = -2.0
        acc = 1.0
        for t in linspace(0.0, 1.0, length(E - S) / 0.03):
            P = (1 - t) * S + t * E
            s = 0.0
            s2 = a
            for j in range({count}):
                q = {added}
                s {op} q
                s2 += {second}
            {body}
        return float3(m, acc, 0)
        """).format(count=count, added=added, op=op, second=second, body=body)


def test_nested_sums_look_the_same_with_and_without_skipping(march_folder):
    differential_search(
        lambda source, camera, params: same_both_ways(march_folder, "sums", source, camera,
                                                      params),
        summing_shaders(), CAMERAS, PARAMETERS, examples=8, what="nested sums")


@pytest.mark.parametrize("dtype", ["float32", "float16", "int16"])
def test_brick_ranges_on_the_field_equal_numpys(dtype):
    """The kernel that makes the brick tables on the array (`FieldSink.brick_ranges`,
    `lib.brick_extremes`) gives what `brick_ranges` gives on the same frame in NumPy
    (itself checked against the oracle above): every footprint, NaN and infinity, a
    grid that is no multiple of the brick, two frames."""
    import taichi as ti

    from shadie_ti.runtime import init_taichi
    from shadie_ti.to_taichi.fields import FieldSink, taichi_dtype
    from shadie_ti.volumes4d.stream import raw_source, stream_into

    init_taichi("cpu")
    rng = np.random.default_rng(11)
    shape = (2, 21, 16, 11)
    values = np.round(rng.normal(0.0, 300.0, shape)).astype(dtype)
    if dtype != "int16":
        values[0, 3, 4, 5] = np.nan
        values[1, 20, 15, 10] = np.inf
        values[1, 0, 0, 0] = -np.inf
    pad = lib.PAD
    padded = tuple(n + 2 * pad for n in shape[1:])
    field = ti.ndarray(taichi_dtype(np.dtype(dtype)), 2 * int(np.prod(padded)))
    sink = FieldSink(field, shape[1:], (padded[1] * padded[2], padded[2], 1),
                     int(np.prod(padded)), 2)
    stream_into(raw_source(values), sink)
    for method, footprint in FOOTPRINTS.items():
        for frame in range(2):
            want = brick_ranges(values[frame].astype(np.float32), footprint)
            np.testing.assert_array_equal(sink.brick_ranges(frame, footprint), want,
                                          err_msg=f"{method} frame {frame}")
