"""The query library against SciPy and NumPy on the same data (docs/rendering.md).

Each query is probed through a one-pixel shader whose point is a parameter, so
the whole path runs: declaration, placement, generated code, library, footer.
Voxel coordinates follow SciPy's convention (centres at integers), which is the
cell-centred convention of docs/rendering.md; `mode='nearest'` is the edge clamp.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from .render_helpers import load_shader, probe, voxel_to_scene

SHAPE = (20, 17, 23)  # not cubic, so axis mix-ups show
RNG = np.random.default_rng(42)
VOLUME = RNG.normal(100.0, 40.0, SHAPE).astype(np.float32)
# interior points, away from the outer voxels (SciPy's and our edge handling agree
# there too, but the interior is the contract the issue asks for)
POINTS = RNG.uniform(2.0, np.array(SHAPE) - 3.0, (12, 3))
FRAMES = RNG.normal(0.0, 1.0, (4,) + SHAPE).astype(np.float32)


@pytest.fixture(scope="module")
def query_shaders(tmp_path_factory):
    folder = tmp_path_factory.mktemp("queries")
    arrays = {"vol": VOLUME, "frames": FRAMES}
    point = "q = float3_param(0.5, 0.5, 0.5, min=0, max=1)\n"
    shaders = {}
    for kind in ("nearest", "linear", "cubic"):
        shaders[kind] = load_shader(folder, f"vol = data3d('vol.npy')\n{point}"
                                    f"return {kind}_query_3d(vol, q)\n", arrays,
                                    name=f"{kind}.py")
    shaders["prefiltered"] = load_shader(
        folder, f"vol = data3d('vol.npy', prefilter=True)\n{point}"
        "return cubic_query_3d(vol, q)\n", arrays, name="prefiltered.py")
    for kind in ("linear", "cubic"):
        shaders[f"{kind}_gradient"] = load_shader(
            folder, f"vol = data3d('vol.npy')\n{point}return {kind}_gradient_3d(vol, q)\n",
            arrays, name=f"{kind}_gradient.py")
    frame = "f = float_param(0, -10, 10)\n"
    for periodic in (True, False):
        shaders[f"4d_periodic={periodic}"] = load_shader(
            folder, f"vol = data4d('frames.npy', periodic={periodic})\n{point}{frame}"
            "return linear_query_4d(vol, q, f)\n", arrays, name=f"frames_{periodic}.py")
    shaders["cut"] = load_shader(
        folder, "vol = data3d('vol.npy', outside=-5)\n" + point
        + "n = float3_param(1, 0, 0, min=-1, max=1)\nd = float_param(0, -1, 1)\n"
        "return linear_query_3d_cut(vol, q, n, d)\n", arrays, name="cut.py")
    shaders["outside"] = load_shader(
        folder, "big = data3d('big.npy')\nsmall = data3d('vol.npy', outside=-7)\n" + point
        + "return linear_query_3d(small, q)\n",
        {"big": np.zeros((40, 40, 40), np.float32)}, name="outside.py")
    return shaders


def scene(u: np.ndarray) -> tuple[float, float, float]:
    return tuple(voxel_to_scene(u, SHAPE))


@pytest.mark.parametrize("order, kind", [(1, "linear"), (3, "cubic")])
def test_point_queries_match_map_coordinates(query_shaders, order, kind):
    shader = query_shaders[kind]
    for u in POINTS:
        got = probe(shader, q=scene(u))[0]
        want = map_coordinates(VOLUME.astype(np.float64), u[:, None], order=order,
                               mode="nearest", prefilter=False)[0]
        assert got == pytest.approx(want, abs=2e-3), u


def test_prefiltered_cubic_interpolates_like_scipy_order_3(query_shaders):
    for u in POINTS:
        got = probe(query_shaders["prefiltered"], q=scene(u))[0]
        want = map_coordinates(VOLUME.astype(np.float64), u[:, None], order=3,
                               mode="nearest", prefilter=True)[0]
        assert got == pytest.approx(want, abs=2e-3), u
    # and it passes through the samples
    corner = np.array([5.0, 6.0, 7.0])
    assert probe(query_shaders["prefiltered"], q=scene(corner))[0] == pytest.approx(
        VOLUME[5, 6, 7], abs=2e-3)


def test_nearest_query_returns_the_voxel_value(query_shaders):
    for u in POINTS:
        index = tuple(np.floor(u + 0.5).astype(int))
        assert probe(query_shaders["nearest"], q=scene(u))[0] == VOLUME[index]


def test_queries_clamp_in_the_outer_half_voxel(query_shaders):
    # a quarter voxel outside the outermost centre: still inside the box, clamped
    u = np.array([-0.25, 3.0, SHAPE[2] - 0.75])
    want = map_coordinates(VOLUME.astype(np.float64), u[:, None], order=1, mode="nearest")[0]
    assert probe(query_shaders["linear"], q=scene(u))[0] == pytest.approx(want, abs=2e-3)


def _scene_per_voxel() -> np.ndarray:
    """d(voxel coordinate) / d(scene coordinate) along each axis."""
    n = np.array(SHAPE, dtype=np.float64)
    return n.max() * np.ones(3)  # unit spacing: the box is n / max(n) wide


def test_cubic_gradient_is_the_spline_derivative(query_shaders):
    h = 1e-3
    a = VOLUME.astype(np.float64)
    for u in POINTS[:6]:
        got = probe(query_shaders["cubic_gradient"], q=scene(u))[:3]
        want = np.array([
            (map_coordinates(a, (u + h * e)[:, None], order=3, mode="nearest", prefilter=False)[0]
             - map_coordinates(a, (u - h * e)[:, None], order=3, mode="nearest",
                               prefilter=False)[0]) / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(got, want * _scene_per_voxel(), rtol=2e-3, atol=0.5)


def test_linear_gradient_is_central_differences_one_voxel_apart(query_shaders):
    a = VOLUME.astype(np.float64)
    for u in POINTS[:6]:
        got = probe(query_shaders["linear_gradient"], q=scene(u))[:3]
        want = np.array([
            (map_coordinates(a, (u + e)[:, None], order=1, mode="nearest")[0]
             - map_coordinates(a, (u - e)[:, None], order=1, mode="nearest")[0]) / 2
            for e in np.eye(3)])
        np.testing.assert_allclose(got, want * _scene_per_voxel(), rtol=1e-4, atol=0.05)


def _lerp_frames(u: np.ndarray, f0: int, f1: int, w: float) -> float:
    a = map_coordinates(FRAMES[f0].astype(np.float64), u[:, None], order=1, mode="nearest")[0]
    b = map_coordinates(FRAMES[f1].astype(np.float64), u[:, None], order=1, mode="nearest")[0]
    return (1 - w) * a + w * b


@pytest.mark.parametrize("frame, f0, f1, w", [
    (0.0, 0, 1, 0.0), (1.25, 1, 2, 0.25), (2.5, 2, 3, 0.5),
    (3.75, 3, 0, 0.75),   # from the last frame back to the first
    (5.5, 1, 2, 0.5),     # modulo the frame count
    (-0.5, 3, 0, 0.5),    # negative time wraps too
])
def test_periodic_frames_interpolate_linearly_and_wrap(query_shaders, frame, f0, f1, w):
    u = POINTS[0]
    got = probe(query_shaders["4d_periodic=True"], q=scene(u), f=frame)[0]
    assert got == pytest.approx(_lerp_frames(u, f0, f1, w), abs=1e-4)


@pytest.mark.parametrize("frame, f0, f1, w", [
    (3.75, 3, 3, 0.0), (7.0, 3, 3, 0.0), (-2.0, 0, 0, 0.0), (2.5, 2, 3, 0.5)])
def test_clamped_frames(query_shaders, frame, f0, f1, w):
    u = POINTS[1]
    got = probe(query_shaders["4d_periodic=False"], q=scene(u), f=frame)[0]
    assert got == pytest.approx(_lerp_frames(u, f0, f1, w), abs=1e-4)


def test_cut_plane_removes_points_beyond_the_plane(query_shaders):
    shader = query_shaders["cut"]
    inside_left = np.array([4.0, 8.0, 11.0])     # scene x < 0.5
    inside_right = np.array([15.0, 8.0, 11.0])   # scene x > 0.5
    value = map_coordinates(VOLUME.astype(np.float64), inside_left[:, None], order=1)[0]
    # normal +x, d = 0: removed where x - 0.5 > 0
    assert probe(shader, q=scene(inside_left), n=(1, 0, 0), d=0)[0] == pytest.approx(value,
                                                                                       abs=2e-3)
    assert probe(shader, q=scene(inside_right), n=(1, 0, 0), d=0)[0] == -5.0
    # d = -1 keeps everything, d = 1 removes everything; the normal need not be unit
    assert probe(shader, q=scene(inside_right), n=(3, 0, 0), d=-1)[0] != -5.0
    assert probe(shader, q=scene(inside_left), n=(0.2, 0, 0), d=1)[0] == -5.0


def test_outside_a_smaller_dataset_gives_its_outside_value(query_shaders):
    # the 40^3 reference fills the cube, and the 20x17x23 dataset, having no geometry,
    # fills the same box: its centre is the cube's, and beyond the cube it is outside
    shader = query_shaders["outside"]
    value = probe(shader, q=(0.5, 0.5, 0.5))[0]
    centre = (np.array(SHAPE) - 1) / 2
    want = map_coordinates(VOLUME.astype(np.float64), centre[:, None], order=1)[0]
    assert value == pytest.approx(want, abs=2e-3)
    assert probe(shader, q=(1.5, 0.5, 0.5))[0] == -7.0  # a point beyond its box


def test_rgba_table_lookup_matches_numpy_interp(tmp_path):
    table = np.random.default_rng(3).uniform(0, 1, (37, 4)).astype(np.float32)
    shader = load_shader(tmp_path, "tf = data1d_rgba('tf.npy')\nx = float_param(0.5, -1, 2)\n"
                                   "return linear_query_1d_rgba(tf, x)\n", {"tf": table})
    n = len(table)
    for x in (-0.2, 0.0, 0.01, 0.3, 0.5, 0.77, 0.99, 1.0, 1.4):
        got = probe(shader, x=x)
        # cell-centred: entry i sits at x = (i + 0.5) / n; np.interp clamps at both ends
        want = [np.interp(x * n - 0.5, np.arange(n), table[:, c]) for c in range(4)]
        # float4 results are composited over the (black) background: rgb unchanged
        np.testing.assert_allclose(got, want, atol=1e-5)


def test_png_table_is_read_as_colours_in_0_1(tmp_path):
    table = np.linspace(0, 1, 16)[:, None] * np.ones(4)
    table[:, 3] = 1.0
    shader = load_shader(tmp_path, "tf = data1d_rgba('tf.png')\nx = float_param(0.5, 0, 1)\n"
                                   "return linear_query_1d_rgba(tf, x).rgb\n", tf=table)
    got = probe(shader, x=(3 + 0.5) / 16)[:3]
    np.testing.assert_allclose(got, np.round(table[3, :3] * 255) / 255, atol=1e-6)


def test_2d_table_lookup_is_bilinear(tmp_path):
    image = np.random.default_rng(5).uniform(0, 1, (6, 9)).astype(np.float32)  # (U, V)
    shader = load_shader(tmp_path, "im = data2d('im.npy')\nuv = float2_param(0.5, 0.5)\n"
                                   "return linear_query_2d(im, uv)\n", {"im": image})
    for uv in ((0.3, 0.6), (0.05, 0.95), (0.5, 0.5)):
        coords = np.array(uv) * image.shape - 0.5
        want = map_coordinates(image.astype(np.float64), coords[:, None], order=1,
                               mode="nearest")[0]
        assert probe(shader, uv=uv)[0] == pytest.approx(want, abs=1e-5)
