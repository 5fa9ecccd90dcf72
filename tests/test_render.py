"""Whole renders against independent NumPy oracles: MIP, compositing, Phong, the camera,
the language's loop and return semantics as they run, and no recompiles
(docs/language.md, docs/rendering.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from shadie_ti.frames import read_exr

from .render_helpers import load_shader, probe, scene_box

RNG = np.random.default_rng(7)
CUBE = RNG.random((48, 48, 48)).astype(np.float32)

MIP = """\
vol = data3d('vol.npy')
steps = length(E - S) / 0.002
m = 0.0
for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    m = max(m, nearest_query_3d(vol, P))
return m
"""


@pytest.fixture(scope="module")
def mip(tmp_path_factory):
    return load_shader(tmp_path_factory.mktemp("mip"), MIP, {"vol": CUBE})


@pytest.mark.parametrize("view, axis", [("z", 2), ("-z", 2), ("x", 0), ("-x", 0), ("y", 1),
                                        ("-y", 1)])
def test_axis_view_mip_is_numpy_max(mip, view, axis):
    image = mip.render(48, 48, view=view).rgba
    # docs/rendering.md: the image is the box face, u and v the other two axes in cyclic order:
    # x: (y, z), y: (z, x), z: (x, y); pixel (r, c) at (u, v) = ((c+.5)/W, (r+.5)/H)
    expected = {0: CUBE.max(axis=0).T, 1: CUBE.max(axis=1), 2: CUBE.max(axis=2).T}[axis]
    np.testing.assert_array_equal(image[..., 0], expected)
    np.testing.assert_array_equal(image[..., 1], expected)
    assert (image[..., 3] == 1).all()


def test_renders_never_recompile(mip, tmp_path):
    mip.render(16, 16, view="z")
    before = mip.compile_count
    assert before >= 1
    for kwargs in ({"yaw": 30, "pitch": -20}, {"distance": 4, "fov": 25}, {"time": 3.5},
                   {"view": "-x"}, {"pan": (0.1, -0.2)}, {"background": (0.2, 0.3, 0.4)}):
        mip.render(20, 12, **kwargs)
    assert mip.compile_count == before
    shader = load_shader(tmp_path, "k = float_param(1, 0, 10)\nn = int_param(2, 0, 5)\n"
                                   "b = bool_param(True)\nc = float3_param(1, 2, 3)\n"
                                   "return float3(k * n) + c if b else c + T\n")
    first = probe(shader)
    count = shader.compile_count
    assert first[:3] == pytest.approx([3, 4, 5])
    assert probe(shader, k=2.5, n=4)[:3] == pytest.approx([11, 12, 13])
    assert probe(shader, b=False, c=(0, 1, 0))[:3] == pytest.approx([0, 1, 0])
    assert shader.render(1, 1, view="z", time=2.0, params={"b": False}).rgba[0, 0, 0] == 3.0
    assert shader.compile_count == count


def test_closing_a_shader_frees_its_arrays_and_no_other_kernel(mip, tmp_path):
    """A shader's data are Taichi ndarrays that nothing else holds once it is closed, and
    closing it leaves another shader's compiled kernel alone (an SNode tree freed made
    Taichi drop every compiled kernel of the process)."""
    import gc
    import weakref

    mip.render(8, 8, view="z")
    kernel = next(iter(mip.kernel._primal.compiled_kernels.values()))
    rng = np.random.default_rng(2)
    other = load_shader(tmp_path, MIP, {"vol": rng.random((24, 20, 16), np.float32)})
    other.render(8, 8)
    arrays = [weakref.ref(ref.array) for ref in other.context._refs]
    other.close()
    del other
    gc.collect()
    assert [ref() for ref in arrays] == [None] * len(arrays)
    mip.render(8, 8, view="z")
    assert next(iter(mip.kernel._primal.compiled_kernels.values())) is kernel


# ---------------------------------------------------------------------- compositing

SHAPE = (32, 28, 30)
DENSITY = (RNG.random(SHAPE) * 400.0).astype(np.float32)
TABLE = np.stack([np.linspace(0.1, 1.0, 64), np.linspace(1.0, 0.2, 64),
                  np.linspace(0.3, 0.6, 64), np.linspace(0.0, 0.9, 64) ** 2], axis=1)

TF = """\
ct = data3d('ct.npy')
tf = data1d_rgba('tf.npy')
steps = float_param(60, 2, 500)
tf_pos = float_param(200, 0, 400)
tf_width = float_param(150, 10, 400)
result = float3(0)
see_through = 1.0
for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    x = (linear_query_3d(ct, P) - tf_pos + tf_width) / (2 * tf_width)
    if x < 0:
        continue
    rgba = linear_query_1d_rgba(tf, x)
    result += see_through * rgba.a * rgba.rgb
    see_through *= 1 - rgba.a
    if see_through < 0.01:
        break
return result
"""

PHONG = """\
ct = data3d('ct.npy')
tf = data1d_rgba('tf.npy')
steps = float_param(40, 2, 500)
light = float3_param(2, -1, 3, min=-5, max=5)
V = normalize(S - E)
result = float3(0)
see_through = 1.0
for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    rgba = linear_query_1d_rgba(tf, linear_query_3d(ct, P) / 400)
    N = -normalize(linear_gradient_3d(ct, P))
    L = normalize(light - P)
    result += see_through * rgba.a * phong(L, N, V, rgba.rgb, 1, 20, 0.5)
    see_through *= 1 - rgba.a
return float4(result, 1 - see_through)
"""


def _reference_rays(shape, width, height):
    """Rays of the view='z' camera, in float64: S on the z = lo face, E on z = hi."""
    lo, hi = scene_box(shape)
    cols = lo[0] + (np.arange(width) + 0.5) / width * (hi[0] - lo[0])
    rows = lo[1] + (np.arange(height) + 0.5) / height * (hi[1] - lo[1])
    S = np.stack(np.broadcast_arrays(cols[None, :], rows[:, None], lo[2]), axis=-1)
    E = S.copy()
    E[..., 2] = hi[2]
    return S, E


def _to_voxel(P, shape):
    lo, hi = scene_box(shape)
    return (P - lo) / (hi - lo) * np.array(shape) - 0.5


def _linear(volume, P):
    u = _to_voxel(P, volume.shape)
    return map_coordinates(volume.astype(np.float64), u.reshape(-1, 3).T, order=1,
                           mode="nearest").reshape(P.shape[:-1])


def _table(x):
    n = len(TABLE)
    return np.stack([np.interp(x * n - 0.5, np.arange(n), TABLE[:, c]) for c in range(4)],
                    axis=-1)


def reference_transfer_function(steps, tf_pos, tf_width, width, height):
    """Front-to-back compositing, float64, the same samples as the linspace of docs/language.md."""
    S, E = _reference_rays(SHAPE, width, height)
    result = np.zeros(S.shape[:-1] + (3,))
    see_through = np.ones(S.shape[:-1])
    active = np.ones(S.shape[:-1], bool)
    for t in np.linspace(0.0, 1.0, int(steps)):
        P = (1 - t) * S + t * E
        x = (_linear(DENSITY, P) - tf_pos + tf_width) / (2 * tf_width)
        rgba = _table(x)
        use = active & (x >= 0)
        result += np.where(use[..., None], see_through[..., None] * rgba[..., 3:] * rgba[..., :3],
                           0)
        see_through = np.where(use, see_through * (1 - rgba[..., 3]), see_through)
        active &= ~(use & (see_through < 0.01))
    return result


def _phong(L, N, V, color, kd, n, ks):
    flip = np.sum(N * V, axis=-1, keepdims=True) < 0
    N = np.where(flip, -N, N)
    diffuse = kd * color * np.maximum(np.sum(N * L, axis=-1, keepdims=True), 0)
    R = -L + 2 * np.sum(N * L, axis=-1, keepdims=True) * N  # reflect(-L, N)
    return diffuse + ks * np.maximum(np.sum(R * V, axis=-1, keepdims=True), 0) ** n


def reference_phong(steps, light, width, height):
    S, E = _reference_rays(SHAPE, width, height)
    lo, hi = scene_box(SHAPE)
    per_voxel = np.array(SHAPE) / (hi - lo)
    V = (S - E) / np.linalg.norm(S - E, axis=-1, keepdims=True)
    result = np.zeros(S.shape[:-1] + (3,))
    see_through = np.ones(S.shape[:-1] + (1,))
    for t in np.linspace(0.0, 1.0, int(steps)):
        P = (1 - t) * S + t * E
        rgba = _table(_linear(DENSITY, P) / 400)
        u = _to_voxel(P, SHAPE)
        grad = np.stack([
            (map_coordinates(DENSITY.astype(np.float64), (u + e).reshape(-1, 3).T, order=1,
                             mode="nearest")
             - map_coordinates(DENSITY.astype(np.float64), (u - e).reshape(-1, 3).T, order=1,
                               mode="nearest")).reshape(P.shape[:-1]) / 2 * per_voxel[i]
            for i, e in enumerate(np.eye(3))], axis=-1)
        N = -grad / np.linalg.norm(grad, axis=-1, keepdims=True)
        L = np.asarray(light) - P
        L = L / np.linalg.norm(L, axis=-1, keepdims=True)
        result += see_through * rgba[..., 3:] * _phong(L, N, V, rgba[..., :3], 1, 20, 0.5)
        see_through *= 1 - rgba[..., 3:]
    return np.concatenate([result, 1 - see_through], axis=-1)


@pytest.fixture(scope="module")
def compositing(tmp_path_factory):
    folder = tmp_path_factory.mktemp("compositing")
    arrays = {"ct": DENSITY, "tf": TABLE.astype(np.float32)}
    return (load_shader(folder, TF, arrays, name="tf.py"),
            load_shader(folder, PHONG, arrays, name="phong.py"))


@pytest.mark.parametrize("steps, tf_pos, tf_width", [(60, 200, 150), (25, 120, 60), (7, 300, 40)])
def test_transfer_function_compositing_matches_float64_reference(compositing, steps, tf_pos,
                                                                 tf_width):
    shader, _ = compositing
    got = shader.render(24, 20, view="z",
                        params={"steps": steps, "tf_pos": tf_pos, "tf_width": tf_width}).rgba
    want = reference_transfer_function(steps, tf_pos, tf_width, 24, 20)
    assert np.abs(got[..., :3] - want).max() < 1e-3
    assert want.max() > 0.2  # the test sees real colour, not an empty image


def test_phong_compositing_matches_float64_reference(compositing):
    _, shader = compositing
    got = shader.render(20, 18, view="z", background=(0.0, 0.0, 0.0)).rgba
    want = reference_phong(40, (2, -1, 3), 20, 18)
    assert np.abs(got - want).max() < 1e-3
    assert want[..., :3].max() > 0.2


def test_float4_composites_over_the_background(tmp_path):
    shader = load_shader(tmp_path, "return float4(0.2, 0.1, 0.0, 0.25)\n")
    rgba = shader.render(1, 1, view="z", background=(0.4, 0.8, 1.0)).rgba[0, 0]
    np.testing.assert_allclose(rgba, [0.2 + 0.75 * 0.4, 0.1 + 0.75 * 0.8, 0.75, 0.25],
                               atol=1e-6)


# ---------------------------------------------------------------------- camera


def _slab(origin, direction, lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (lo - origin) / direction
        t1 = (hi - origin) / direction
    near = np.maximum(np.nanmax(np.minimum(t0, t1), axis=-1), 0)
    far = np.nanmin(np.maximum(t0, t1), axis=-1)
    return near, far


def test_perspective_camera_entry_and_exit_points(tmp_path):
    arrays = {"vol": np.zeros((40, 30, 20), np.float32)}
    enter = load_shader(tmp_path, "vol = data3d('vol.npy')\nreturn S\n", arrays, name="s.py")
    leave = load_shader(tmp_path, "vol = data3d('vol.npy')\nreturn E\n", arrays, name="e.py")
    width, height, yaw, pitch, distance, fov = 24, 16, 35.0, 20.0, 2.2, 50.0
    kwargs = dict(yaw=yaw, pitch=pitch, distance=distance, fov=fov)
    got_s = enter.render(width, height, **kwargs).rgba
    got_e = leave.render(width, height, **kwargs).rgba
    # the camera of docs/rendering.md, written out independently
    lo, hi = scene_box((40, 30, 20))
    y, p = math.radians(yaw), math.radians(pitch)
    forward = np.array([math.sin(y) * math.cos(p), math.cos(y) * math.cos(p), -math.sin(p)])
    right = np.cross(forward, [0, 0, 1])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    eye = (lo + hi) / 2 - distance * forward
    tan = math.tan(math.radians(fov) / 2)
    sx = (np.arange(width) + 0.5) / width * 2 - 1
    sy = 1 - (np.arange(height) + 0.5) / height * 2
    rays = (forward + sx[None, :, None] * tan * width / height * right
            + sy[:, None, None] * tan * up)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    near, far = _slab(eye, rays, lo, hi)
    hit = near < far
    assert hit.any() and (~hit).any()
    np.testing.assert_allclose(got_s[hit][:, :3], (eye + near[..., None] * rays)[hit], atol=1e-4)
    np.testing.assert_allclose(got_e[hit][:, :3], (eye + far[..., None] * rays)[hit], atol=1e-4)
    assert (got_s[~hit][:, 3] == 0).all() and (got_s[hit][:, 3] == 1).all()


def test_default_camera_sees_the_front_with_z_up(tmp_path):
    # yaw 0, pitch 0 looks along +y: image right is +x, image up is +z
    shader = load_shader(tmp_path, "return S\n")
    rgba = shader.render(9, 9, distance=3.0).rgba
    centre = rgba[4, 4, :3]
    assert centre[1] == pytest.approx(0.0, abs=1e-5)  # enters through the y = 0 face
    assert rgba[4, 6, 0] > rgba[4, 2, 0]  # x grows to the right
    assert rgba[2, 4, 2] > rgba[6, 4, 2]  # z grows upwards


@pytest.mark.parametrize("size", [(64, 64), (96, 48), (40, 100)])
@pytest.mark.parametrize("shape", [(32, 32, 32), (48, 24, 16), (16, 40, 24)])
def test_default_camera_frames_the_box_at_any_aspect(tmp_path, size, shape):
    """At yaw 0, pitch 0 the box's silhouette spans 90 % of the width or of the height
    (whichever binds) and fits inside the other: counted in pixels the rays hit."""
    shader = load_shader(tmp_path, "vol = data3d('vol.npy')\nreturn 1\n",
                         {"vol": np.zeros(shape, np.float32)})
    width, height = size
    hit = shader.render(width, height).rgba[..., 3] > 0
    cols, rows = hit.any(axis=0).sum() / width, hit.any(axis=1).sum() / height
    lo, hi = scene_box(shape)
    half = (hi - lo) / 2
    # the oracle: the near face (y = lo) seen from the eye at the framing distance
    d = shader.framing_distance(width, height)
    tan = np.tan(np.radians(20))
    assert d - half[1] > 0
    want_cols = half[0] / ((d - half[1]) * tan * width / height)
    want_rows = half[2] / ((d - half[1]) * tan)
    assert max(want_cols, want_rows) == pytest.approx(0.9)
    assert cols == pytest.approx(want_cols, abs=2.5 / width)
    assert rows == pytest.approx(want_rows, abs=2.5 / height)
    assert max(cols, rows) == pytest.approx(0.9, abs=2.5 / min(size))


def ign(rows: int, cols: int, top: int = 0) -> np.ndarray:
    """Interleaved gradient noise in float32 (docs/rendering.md, `jitter`)."""
    row, col = np.mgrid[top:top + rows, 0:cols].astype(np.float32)
    inner = np.float32(0.06711056) * col + np.float32(0.00583715) * row
    inner = inner - np.floor(inner)
    outer = np.float32(52.9829189) * inner
    return outer - np.floor(outer)


def test_jitter_is_the_documented_per_pixel_offset(tmp_path):
    shader = load_shader(tmp_path, "vol = data3d('vol.npy')\n"
                                   "return float3(jitter, T, 0)\n",
                         {"vol": np.zeros((8, 8, 8), np.float32)})
    got = shader.render(61, 47, view="z").rgba[..., 0]
    np.testing.assert_allclose(got, ign(47, 61), atol=2e-6)
    assert 0 <= got.min() and got.max() < 1 and got.std() > 0.25  # spread over [0, 1)
    # the same in every frame and camera, and in every band of an image
    again = shader.render(61, 47, yaw=40, pitch=20, distance=1.5, time=3.0).rgba
    hit = again[..., 3] > 0
    np.testing.assert_array_equal(again[..., 0][hit], got[hit])
    band = shader.render(61, 47, view="z", rows=(20, 31)).rgba[..., 0]
    np.testing.assert_array_equal(band, got[20:31])


def test_jittered_march_matches_float64_reference(tmp_path):
    """A transfer-function march whose start is offset by jitter * h, against NumPy with
    the same per-pixel offsets; and its fixed-step banding is gone: neighbouring pixels
    start at different depths."""
    source = TF.replace("for t in linspace(0.0, 1.0, steps):",
                        "for t in linspace(jitter / (steps - 1), 1.0, steps):")
    assert source != TF
    arrays = {"ct": DENSITY, "tf": TABLE.astype(np.float32)}
    shader = load_shader(tmp_path, source, arrays, name="jittered.py")
    width, height, steps = 20, 16, 40
    got = shader.render(width, height, view="z", params={"steps": steps, "tf_pos": 0,
                                                         "tf_width": 400}).rgba
    offset = ign(height, width).astype(np.float64)[..., None]
    S, E = _reference_rays(SHAPE, width, height)
    result = np.zeros(S.shape[:-1] + (3,))
    see_through = np.ones(S.shape[:-1])
    active = np.ones(S.shape[:-1], bool)
    h = 1.0 / (steps - 1)
    for k in range(steps):
        t = offset * h + k * (1.0 - offset * h) / (steps - 1)
        P = (1 - t) * S + t * E
        x = (_linear(DENSITY, P) - 0 + 400) / 800
        rgba = _table(x)
        use = active & (x >= 0)
        result += np.where(use[..., None], see_through[..., None] * rgba[..., 3:] * rgba[..., :3],
                           0)
        see_through = np.where(use, see_through * (1 - rgba[..., 3]), see_through)
        active &= ~(use & (see_through < 0.01))
    np.testing.assert_allclose(got[..., :3], result, atol=2e-3)


# ---------------------------------------------------------------------- semantics as they run


def test_linspace_runs_floor_n_steps_on_numpy_linspace_points(tmp_path):
    shader = load_shader(tmp_path, "n = float_param(5, -10, 1e9)\ncount = 0\ntotal = 0.0\n"
                                   "last = -1.0\n"
                                   "for t in linspace(-0.5, 2.0, n):\n"
                                   "    count += 1\n    total += t\n    last = t\n"
                                   "return float3(count, total, last)\n")
    for n in (0.0, 0.99, 1.0, 1.5, 2.0, 7.0, 7.9, 33.0, -3.0, math.inf):
        count, total, last = probe(shader, n=n)[:3]
        k = int(math.floor(n)) if math.isfinite(n) and n >= 1 else 0
        assert count == k, n
        whole = math.isfinite(n) and n == math.floor(n)
        points = np.linspace(-0.5, 2.0, k) if whole else \
            -0.5 + np.arange(k) * (2.5 / (n - 1) if n > 1 else 0.0)
        assert total == pytest.approx(points.sum(), abs=1e-4), n
        if k:
            assert last == pytest.approx(points[-1], abs=1e-6), n


def test_returns_inside_nested_loops(tmp_path):
    shader = load_shader(tmp_path, """\
        limit = int_param(6, 0, 100)
        def first_product(n):
            for i in range(1, 10):
                for j in range(1, 10):
                    if i * j > n:
                        return float3(i, j, i * j)
            return float3(-1)
        x = first_product(limit)
        if x.z > 20:
            return float3(100)
        k = 0
        while True:
            k += 1
            if k == 3:
                return x + float3(0, 0, k * 1000)
        return float3(-5)
        """)
    assert probe(shader, limit=6)[:3] == pytest.approx([1, 7, 3007])
    assert probe(shader, limit=30)[:3] == pytest.approx([100, 100, 100])  # 4 * 8 = 32 > 20
    assert probe(shader, limit=90)[:3] == pytest.approx([-1, -1, 2999])


def test_while_is_capped(tmp_path):
    shader = load_shader(tmp_path, "i = 0\nwhile i >= 0:\n    i += 1\nreturn i\n")
    assert probe(shader)[0] == 2 ** 20


def test_range_with_negative_and_zero_strides(tmp_path):
    shader = load_shader(tmp_path, "s = int_param(-3, -5, 5)\ntotal = 0\n"
                                   "for i in range(10, -2, s):\n    total += i\nreturn total\n")
    assert probe(shader, s=-3)[0] == sum(range(10, -2, -3))
    assert probe(shader, s=4)[0] == 0
    assert probe(shader, s=0)[0] == 0  # Python raises; a shader runs no iteration


def test_integer_and_float_operators_follow_python(tmp_path):
    shader = load_shader(tmp_path, """\
        a = int_param(-7, -10, 10)
        b = int_param(2, -10, 10)
        x = float_param(-7.5, -10, 10)
        return float4(a // b, a % b, x % 2, fmod(x, 2)) + float4(int(x), 0, 0, 0) * 100
        """)
    got = probe(shader)  # float4: composited over black, alpha is the fourth value
    assert got[0] == pytest.approx(-7 // 2 + 100 * int(-7.5))
    assert got[1] == pytest.approx(-7 % 2)
    assert got[2] == pytest.approx(-7.5 % 2)
    assert got[3] == pytest.approx(math.fmod(-7.5, 2))


def test_swizzle_stores_and_vector_maths(tmp_path):
    shader = load_shader(tmp_path, """\
        c = float4(0)
        c.xz = float2(1, 2)
        c.w = 0.5
        v = float3(3, 4, 12)
        c[1] = length(v) / 13
        d = c.wzyx
        return d.rgb + float3(cross(float3(1, 0, 0), float3(0, 1, 0)).z * 10)
        """)
    assert probe(shader)[:3] == pytest.approx([10.5, 12, 11])


# ---------------------------------------------------------------------- frames and modules


def test_frame_save_png_and_exr(tmp_path, mip):
    frame = mip.render(12, 10, view="z")
    frame.rgba[0, 0, :3] = (2.0, -1.0, 0.5)  # unclamped values survive in EXR only
    frame.save(tmp_path / "f.exr")
    np.testing.assert_array_equal(read_exr(tmp_path / "f.exr"), frame.rgba)
    frame.save(tmp_path / "f.png")
    from PIL import Image

    png = np.asarray(Image.open(tmp_path / "f.png"))
    assert png.shape == (10, 12, 3)
    assert tuple(png[0, 0]) == (255, 0, 128)
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind
    with pytest.raises(ValueError, match=".tif"):
        frame.save(tmp_path / "f.tif")


def test_compiled_module_renders_like_the_shader(tmp_path):
    import shadie_ti
    from shadie_ti.cli import main

    np.save(tmp_path / "vol.npy", CUBE)
    (tmp_path / "mip.py").write_text(MIP)
    assert main(["compile", str(tmp_path / "mip.py"), "-o", str(tmp_path / "mip.ti.py")]) == 0
    from shadie_ti import atomic  # the mode of open(), 0644 by default, not mkstemp's 0600

    assert (tmp_path / "mip.ti.py").stat().st_mode & 0o777 == atomic.MODE
    module = shadie_ti.load(tmp_path / "mip.ti.py")
    np.testing.assert_array_equal(module.render(48, 48, view="y").rgba[..., 0], CUBE.max(axis=1))


def test_a_taichi_error_is_reported_at_the_shader_line(tmp_path):
    import shadie_ti
    from shadie_ti.cli import main
    from shadie_ti.runtime import ShaderRuntimeError

    (tmp_path / "s.py").write_text("x = T * 2\ny = x + 1\nreturn y\n")
    assert main(["compile", str(tmp_path / "s.py"), "-o", str(tmp_path / "s.ti.py")]) == 0
    text = (tmp_path / "s.ti.py").read_text()
    broken = text.replace("u_y = u_x + 1.0", "u_y = u_x + no_such_name")
    assert broken != text and "# shader line 2" in broken
    (tmp_path / "s.ti.py").write_text(broken)
    shader = shadie_ti.load(tmp_path / "s.ti.py")
    with pytest.raises(ShaderRuntimeError) as info:
        shader.render(2, 2)
    assert str(info.value).startswith(f"{tmp_path / 's.ti.py'}:2: error[taichi]:")


def test_integer_division_by_zero_is_defined_not_a_crash(tmp_path):
    # x86 traps on an integer division by zero (SIGFPE would stop the viewer): the
    # library defines it instead, as docs/language.md says
    shader = load_shader(tmp_path, """\
        n = int_param(2, -1, 5)
        m = int_param(7, -100, 100)
        d = m
        d //= n
        v = int2(m, 9) % int2(n, 0)
        return float4(m // n, m % n, v.y, d)
        """)
    for n, m in [(2, 7), (3, -7), (-1, -7), (0, 7), (0, -5)]:
        got = probe(shader, n=n, m=m)
        want = [m // n, m % n, 0, m // n] if n else [0, 0, 0, 0]
        np.testing.assert_array_equal(got, np.array(want, np.float32) + 0.0)


def test_arithmetic_on_literals_follows_ieee_not_python(tmp_path):
    # Taichi folds operations on Python numbers in Python, where 0.0 / 0.0 raises: the
    # generated code keeps them Taichi values, so they give NaN and infinity as at run time
    shader = load_shader(tmp_path, """\
        a = 0 / 0
        b = (1 + 1) / (0 - 0)
        c = 1.0 % 0.0
        d = pow(0.0, -1.0)
        e = 7 // 0
        return float4(float(a != a), b, float(c != c) + d, float(e))
        """)
    np.testing.assert_array_equal(probe(shader), np.array([1.0, np.inf, np.inf, 0.0],
                                                          np.float32))


def test_integer_power_with_a_negative_exponent_truncates(tmp_path):
    shader = load_shader(tmp_path, "b = int_param(2, -3, 5)\nn = int_param(2, -3, 5)\n"
                                   "v = int2(b, -1) ** int2(n, n)\nreturn float3(b ** n, v.y, 0)\n")
    for b, n in [(2, 3), (2, 0), (2, -1), (1, -3), (-1, -3), (0, -1), (-3, 3), (-1, 2)]:
        got = probe(shader, b=b, n=n)[:2]
        exact = float(b) ** n if b or n >= 0 else 0.0
        want = [math.trunc(exact), math.trunc((-1.0) ** n)]
        assert list(got) == want, (b, n)


HAND_PARAM = {"name": "g", "kind": "float_param", "type": "float", "default": 1.0, "min": 0,
              "max": 2, "key": None, "field": "_u", "slot": 1}


@pytest.mark.parametrize("change, says", [
    (lambda t: t.pop("params"), "SHADIE has no 'params' (docs/compiled.md lists the keys)"),
    (lambda t: t.update(result=3), "SHADIE['result'] is int, not str"),
    (lambda t: t["datasets"][0].pop("kind"), "SHADIE['datasets'][0] has no 'kind'"),
    (lambda t: t["params"].append({**HAND_PARAM, "slot": "1"}),
     "SHADIE['params'][0]['slot'] is str, not int"),
])
def test_a_hand_written_module_with_a_wrong_table_is_one_line(tmp_path, change, says):
    """A `.ti.py` module edited by hand (docs/compiled.md) whose table lacks a key or holds
    one of another type: one line naming the key, not a KeyError inside Shader."""
    import ast

    import shadie_ti
    from shadie_ti.cli import main
    from shadie_ti.runtime import ShaderRuntimeError

    np.save(tmp_path / "vol.npy", CUBE)
    (tmp_path / "mip.py").write_text(MIP)
    module = tmp_path / "mip.ti.py"
    assert main(["compile", str(tmp_path / "mip.py"), "-o", str(module)]) == 0
    text = module.read_text()
    [line] = [line for line in text.splitlines() if line.startswith("SHADIE = ")]
    table = ast.literal_eval(line.removeprefix("SHADIE = "))
    change(table)
    module.write_text(text.replace(line, f"SHADIE = {table!r}"))
    with pytest.raises(ShaderRuntimeError) as err:
        shadie_ti.load(module)
    assert str(err.value) == f"{module}: error: {says}"
