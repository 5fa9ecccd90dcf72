"""Every shipped shader renders, on the small sample data, to a non-empty image; and each
against what it computes: a float64 NumPy reference of the same shader where one exists
(mip, position, implicit_phong, tf, tf_phong, mip_tumour, lq_survival), otherwise a
property only the intended picture has."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import shadie_ti

from .render_helpers import shipped_datasets

SHADERS = sorted((Path(__file__).parent.parent / "shaders").glob("*.py"))


@pytest.mark.parametrize("path", SHADERS, ids=lambda p: p.name)
def test_shipped_shader_renders(path, sample_data):
    shader = shadie_ti.load(path, datasets=shipped_datasets(path, sample_data))
    frame = shader.render(32, 24, yaw=25, pitch=15, time=1.0)
    rgb = frame.rgba[..., :3]
    assert np.isfinite(frame.rgba).all()
    assert (rgb > 1e-3).sum() > 20, "the image is (nearly) empty"


# ---------------------------------------------------------------------- what each one shows
#
# Each shipped shader against what it is for, on the small sample data: an independent
# NumPy computation where one exists, otherwise a property that only the intended
# picture has (the near half of a cut has no influence; a variant of the shader that
# differs in one line, and only there). Axis views keep the rays simple.

SHADER_DIR = Path(__file__).parent.parent / "shaders"


def shipped(name: str, sample_data, **overrides):
    path = SHADER_DIR / name
    return shadie_ti.load(path, datasets={**shipped_datasets(path, sample_data), **overrides})


def variant(name: str, sample_data, tmp_path, old: str, new: str, **overrides):
    """The shipped shader with one line changed (a test's comparison shader)."""
    path = SHADER_DIR / name
    source = path.read_text()
    assert source.count(old) == 1, old
    copy = tmp_path / f"variant_{name}"
    copy.write_text(source.replace(old, new))
    # without empty-space skipping: the same image (tests/test_skipping.py), less to compile
    return shadie_ti.load(copy, datasets={**shipped_datasets(path, sample_data), **overrides},
                          skip=False)


def test_mip_equals_the_numpy_projection(sample_data):
    from scipy.ndimage import map_coordinates

    shader = shipped("mip.py", sample_data)
    values = np.asarray(shader.datasets["ct"].values, dtype=np.float64)
    nx, ny, nz = values.shape
    got = shader.render(nx, ny, view="z").rgba[..., 0]
    # pixel (r, c) of the z view is the ray through voxel centres i = c, j = r; the
    # shader's cubic query is the B-spline without prefilter (docs/rendering.md)
    k = np.linspace(0, 1, 400) * nz - 0.5
    i, j, kk = np.meshgrid(np.arange(nx), np.arange(ny), k, indexing="xy")
    samples = map_coordinates(values, [i.ravel(), j.ravel(), kk.ravel()], order=3,
                              prefilter=False, mode="nearest").reshape(ny, nx, len(k))
    low, high = shader.params["window_low"].default, shader.params["window_high"].default
    want = np.clip((np.maximum(samples.max(axis=-1), -1000) - low) / (high - low), 0, 1)
    np.testing.assert_allclose(got, want, atol=3e-3)
    assert want.std() > 0.05  # the head is there, not a uniform image


# ------------------------------------------------------------- shaders against float64
#
# position.py, implicit_phong.py, tf.py, tf_phong.py and mip_tumour.py on a volume made
# here (Gaussian blobs over -1000 HU with some smoothed noise, 40 x 36 x 33 so that the
# box is not a cube and each axis has its own size) seen along +z at one pixel per voxel
# column, against tests/shader_references.py: the same march written in float64 NumPy from
# the language's definitions. Where the reference finds a decision that float32 could take
# the other way (a sample within UNSURE_HU of a threshold, a see-through within 1e-6 of
# 0.01), that pixel is left out; there are few, and the test says how few.

BLOB_SHAPE = (40, 36, 33)  # steps = 0.825 / 0.004 = 206.25: floor(steps) is not on a knife edge


@pytest.fixture(scope="module")
def blobs(tmp_path_factory):
    """(path of the .npy, its reference Volume)."""
    from scipy.ndimage import gaussian_filter

    from .shader_references import Volume

    ijk = np.indices(BLOB_SHAPE, dtype=np.float64)
    values = np.full(BLOB_SHAPE, -1000.0)
    for centre, sigma, height in [((14, 12, 13), 6.0, 2600), ((27, 22, 18), 4.5, 2200),
                                  ((20, 26, 9), 3.5, 1800), ((10, 28, 24), 5.0, 1600)]:
        r2 = sum((ijk[axis] - centre[axis]) ** 2 for axis in range(3))
        values += height * np.exp(-r2 / (2 * sigma * sigma))
    values += 450 * gaussian_filter(np.random.default_rng(7).normal(size=BLOB_SHAPE), 1.5)
    values = values.astype(np.float32)
    path = tmp_path_factory.mktemp("blobs") / "ct.npy"
    np.save(path, values)
    return path, Volume(values)


def render_z(name: str, ct_path: Path, **params):
    """The shipped shader on the blobs, seen along +z at one pixel per voxel column, with
    its declared defaults (and `params`): (image, defaults)."""
    shader = shadie_ti.load(SHADER_DIR / name, datasets={"ct": ct_path})
    defaults = {key: param.default for key, param in shader.params.items()}
    nx, ny, _ = BLOB_SHAPE
    frame = shader.render(nx, ny, view="z", params=params)
    shader.close()
    return frame.rgba, {**defaults, **params}


def mostly_sure(sure: np.ndarray) -> np.ndarray:
    assert sure.mean() > 0.99, f"{(~sure).sum()} pixels too close to call"
    return sure


def test_position_equals_the_float64_first_hit(blobs):
    """position.py: the first sample above thr, refined by bisection, as RGB = its point."""
    from .shader_references import first_hit, z_view_rays

    path, volume = blobs
    got, p = render_z("position.py", path)
    S, E = z_view_rays(volume, *BLOB_SHAPE[:2])
    hit, Q, sure = first_hit(volume, S, E, p["thr"], p["step"])
    sure = mostly_sure(sure)
    assert 0.1 < hit.mean() < 0.9  # blobs and background, not one of them
    assert np.all(got[..., 3] == 1)
    want = np.where(hit[..., None], Q, 0.0)
    # x and y are the ray's own (float32 rounding, 6e-8). Along z the two bisections end in
    # intervals of step / 1024 (x n / (n - 1)) scene units; where the spline at a midpoint
    # is within float32 rounding of thr the kernel may keep the other half, and then its
    # point lies up to one such interval from ours (never more: the midpoint it kept was
    # itself within rounding of the surface). So z: 1.5 intervals, and such pixels are rare
    # (measured: 1 of 322 hits), where one bisection less would move half of them.
    np.testing.assert_allclose(got[sure][:, :2], want[sure][:, :2], rtol=0, atol=1e-6)
    interval = p["step"] / 1024
    dz = np.abs(got[sure][:, 2] - want[sure][:, 2])
    np.testing.assert_allclose(dz, 0, rtol=0, atol=1.5 * interval)
    assert (dz[hit[sure]] > interval / 4).mean() < 0.02, "not float32 rounding alone"


def test_implicit_phong_equals_the_float64_lit_surface(blobs):
    """implicit_phong.py: phong at the refined first hit, the normal from the spline's
    gradient, the light at `light`, seen from -z; black where the ray misses."""
    from .shader_references import first_hit, normalize, phong, z_view_rays

    path, volume = blobs
    got, p = render_z("implicit_phong.py", path)
    S, E = z_view_rays(volume, *BLOB_SHAPE[:2])
    hit, Q, sure = first_hit(volume, S, E, p["thr"], p["step"])
    sure = mostly_sure(sure)
    Q = np.where(hit[..., None], Q, 0.5)  # any point where it misses: not shown
    N = -normalize(volume.cubic_gradient(Q))
    lit = phong(normalize(np.array(p["light"]) - Q), N, normalize(S - E), p["color"],
                1, 20, 0.2)
    want = np.where(hit[..., None], lit, 0.0)
    assert want[hit].std() > 0.05  # shading, not a flat colour
    # Q may differ by one final bisection interval (test above: 4e-6 scene units = 1.6e-4
    # voxels); over that the normal turns by at most ~1e-4 rad (the blobs' surfaces curve
    # over voxels, not 1e-4 voxels), and phong changes by at most (kd + ks n) x that
    # = (1 + 0.2 x 20) x 1e-4 = 5e-4. Measured: 1e-6.
    np.testing.assert_allclose(got[..., :3][sure], want[sure], rtol=0, atol=5e-4)


#: a transfer function for the composites: its points at table cell centres (lo + (i + 0.5)
#: x 3000 / 256), so the table holds the curve exactly, with opacity below tf.py's
#: threshold (150 HU) that only the threshold keeps out, and one above 0.9 that ends
#: marches early
TF_POINTS = [[-1000 + (i + 0.5) * 3000 / 256, *rgba] for i, rgba in [
    (70, (0.2, 0.4, 0.9, 0.0)), (90, (0.3, 0.8, 0.5, 0.35)), (97, (0.9, 0.5, 0.2, 0.1)),
    (120, (1.0, 0.9, 0.6, 0.5)), (180, (1.0, 1.0, 1.0, 0.95))]]


def test_tf_equals_the_float64_composite(blobs):
    """tf.py: front-to-back compositing of the transfer function's colours from a jittered
    start, skipping samples below the threshold, stopping below 1 % see-through."""
    from .shader_references import composite, z_view_rays

    path, volume = blobs
    got, p = render_z("tf.py", path, tf=TF_POINTS)
    S, E = z_view_rays(volume, *BLOB_SHAPE[:2])
    want, sure = composite(volume, S, E, p["step"], p["threshold"], TF_POINTS, -1000, 2000)
    sure = mostly_sure(sure)
    assert want.std() > 0.05 and want.max() > 0.5
    # ~200 samples, each adding a few float32 roundings (relative 6e-8) of terms <= 1 and
    # a query error (~5e-3 HU) times the curve's slope (<= 3e-3 per HU): a worst case of
    # ~5e-5. Measured: 2e-6. A table read half a cell off moves colours by ~1e-2.
    np.testing.assert_allclose(got[..., :3][sure], want[sure], rtol=0, atol=5e-5)


def test_tf_phong_equals_the_float64_lit_composite(blobs):
    """tf_phong.py: tf.py's march with each sample's colour lit by phong (the normal from
    the spline's gradient there) and its opacity scaled by `opacity`."""
    from .shader_references import composite, normalize, phong, z_view_rays

    path, volume = blobs
    got, p = render_z("tf_phong.py", path, tf=TF_POINTS)
    S, E = z_view_rays(volume, *BLOB_SHAPE[:2])
    V = normalize(S - E)[..., None, :]  # one per ray, against its samples (..., K, 3)

    def shade(rgba, P):
        N = -normalize(volume.cubic_gradient(P))
        return phong(normalize(np.array(p["light"]) - P), N, V, rgba[..., :3], 1, 50, 0.5)

    want, sure = composite(volume, S, E, p["step"], p["threshold"], TF_POINTS, -1000, 2000,
                           opacity=p["opacity"], shade=shade)
    sure = mostly_sure(sure)
    assert want.std() > 0.02
    # as tf.py (5e-5), the lit colour <= 1.5 in place of <= 1, and the normal: the weakest
    # gradient of a sample shown is ~360 HU per scene unit, float32's error in it ~5e-2, so
    # a normal turns by <= 1.5e-4 rad and a sample's specular (ks n = 25 per rad) by
    # <= 4e-3 at worst, times its weight alpha x see-through. Measured: 1e-6 over the
    # image; 1e-4 lies between, 100 times below what a one-sided phong makes.
    np.testing.assert_allclose(got[..., :3][sure], want[sure], rtol=0, atol=1e-4)


def test_mip_tumour_equals_the_float64_composite_and_mip(blobs, sample_data, tmp_path):
    """mip_tumour.py with an ITV of its own (a sphere's signed distance, radius 10 voxels,
    around the largest blob): the transfer function composited inside it, a MIP of the
    rest behind, scaled by 2^exposure; the MIP alone where nothing was composited."""
    from .shader_references import mip_and_tumour, z_view_rays

    path, volume = blobs
    ijk = np.indices(BLOB_SHAPE, dtype=np.float64)
    itv = np.sqrt(sum((ijk[axis] - c) ** 2 for axis, c in enumerate((14, 12, 13)))) - 10
    np.save(tmp_path / "itv.npy", itv.astype(np.float32))
    shader = shipped("mip_tumour.py", sample_data, ct=path, itv=tmp_path / "itv.npy")
    p = {key: param.default for key, param in shader.params.items()}
    # points at the table's cell centres over the declared -200..200 HU, as TF_POINTS
    points = [[-200 + (i + 0.5) * 400 / 256, *rgba] for i, rgba in [
        (40, (0.1, 0.2, 0.9, 0.0)), (100, (0.9, 0.3, 0.1, 0.6)), (200, (1.0, 1.0, 0.4, 0.3))]]
    got = shader.render(*BLOB_SHAPE[:2], view="z", params={"tf": points}).rgba
    shader.close()
    S, E = z_view_rays(volume, *BLOB_SHAPE[:2])
    want, sure = mip_and_tumour(volume, itv.astype(np.float32), S, E, p["step"], points,
                                -200, 200, p["tumour_opacity"], p["exposure"])
    sure = mostly_sure(sure)
    tinted = np.ptp(want, axis=-1) > 1e-3  # composited: not grey
    assert 0.05 < tinted.mean() < 0.5 and want[~tinted].std() > 0.02
    # no early stop and a decision on the ITV only (left out where within 1e-4 of it):
    # float32 rounding over ~200 samples as in tf.py, 5e-5. Measured: 4e-6.
    np.testing.assert_allclose(got[..., :3][sure], want[sure], rtol=0, atol=5e-5)


def test_cut_plane_removes_the_near_half(sample_data):
    """dose4d_cut seen along +y with the cut at the centre: nothing in the near half
    (scene y < 0.5) changes the picture, and the far half does; without the cut, the
    near half shows."""
    from dataclasses import replace

    from shadie_ti.volumes4d import read_dataset

    path = SHADER_DIR / "dose4d_cut.py"
    ct = read_dataset(shipped_datasets(path, sample_data)["ct"], "data4d")
    ny = ct.values.shape[2]
    near, far = ct.values.copy(), ct.values.copy()
    rng = np.random.default_rng(3)
    near[:, :, :ny // 2 - 3] += rng.uniform(200, 900, near[:, :, :ny // 2 - 3].shape)
    far[:, :, ny // 2 + 3:] += rng.uniform(200, 900, far[:, :, ny // 2 + 3:].shape)
    assert near.min() == far.min() == ct.values.min()  # the outside value stays
    images = {}
    shader = shipped("dose4d_cut.py", sample_data, ct=ct)
    for label, values in (("plain", ct.values), ("near", near), ("far", far)):
        # the same kernel: the minimum (the outside value) and the geometry stay
        assert shader.set_data("ct", replace(ct, values=values)) is False
        images[label] = {cut: shader.render(24, 20, view="y", time=1.0,
                                            params={"cut": cut, "step": 0.01}).rgba
                         for cut in (0.0, -1.0)}
    assert shader.compile_count == 1
    shader.close()
    plain = images["plain"]
    assert plain[0.0][..., :3].max() > 0.05
    np.testing.assert_allclose(images["near"][0.0], plain[0.0], atol=1e-6)
    assert np.abs(images["far"][0.0] - plain[0.0]).max() > 0.05
    assert np.abs(images["near"][-1.0] - plain[-1.0]).max() > 0.05


def test_mip_and_tumour_equals_the_mip_outside_the_tumour(sample_data, tmp_path):
    """mip_tumour is the plain MIP wherever no sample of the ray is in the ITV."""
    size = dict(width=40, height=32, yaw=20, pitch=10)
    both = shipped("mip_tumour.py", sample_data).render(**size).rgba[..., :3]
    mip = variant("mip_tumour.py", sample_data, tmp_path, "if linear_query_3d(itv, P) > 0:",
                  "if True:").render(**size).rgba[..., :3]
    # where the tumour projects: the rays with a sample in the ITV (the same samples)
    tumour = variant("mip_tumour.py", sample_data, tmp_path,
                     "    density = cubic_query_3d(ct, P)",
                     "    density = cubic_query_3d(ct, P)\n"
                     "    if linear_query_3d(itv, P) <= 0:\n        return float3(1)"
                     ).render(**size).rgba[..., 0] == 1
    assert 0 < tumour.sum() < tumour.size / 2
    np.testing.assert_allclose(both[~tumour], mip[~tumour], atol=1e-6)


def test_lung_view_differs_from_plain_tf_exactly_where_the_wall_was_skipped(sample_data,
                                                                           tmp_path):
    """lung_phases composites only after the ray crossed into soft tissue and back into
    lung; the same shader starting in phase 2 is a plain transfer function. They differ
    where the skipped part of the ray held something visible, and only there."""
    size = dict(width=28, height=24, yaw=15, pitch=5)
    lung = shipped("lung_phases.py", sample_data).render(**size).rgba[..., :3]
    plain = variant("lung_phases.py", sample_data, tmp_path, "phase = 0\n",
                    "phase = 2\n").render(**size).rgba[..., :3]
    # a sample before phase 2 that the transfer function makes visible
    skipped = variant("lung_phases.py", sample_data, tmp_path,
                      "    if phase == 2:\n",
                      "    if phase < 2 and linear_query_1d_rgba(tf, density).a > 0:\n"
                      "        return float3(1)\n"
                      "    if phase == 2:\n").render(**size).rgba[..., 0] == 1
    assert 0 < skipped.sum() < skipped.size
    np.testing.assert_allclose(lung[~skipped], plain[~skipped], atol=1e-6)
    assert (np.abs(lung[skipped] - plain[skipped]).max(axis=-1) > 1e-4).mean() > 0.9


def test_dose_std_is_zero_where_the_dose_does_not_move(sample_data, tmp_path):
    """With a dose that is the same in every frame, dose_std shows what it shows for a
    standard deviation of zero everywhere; with the breathing dose it does not."""
    from dataclasses import replace

    from shadie_ti.volumes4d import read_dataset

    path = SHADER_DIR / "dose_std.py"
    dose = read_dataset(shipped_datasets(path, sample_data)["dose"], "data4d",
                        {"outside": 0, "series": "4D dose"})
    still = replace(dose, values=np.repeat(dose.values[:1], dose.frames, axis=0))
    size = dict(width=24, height=20, yaw=30, pitch=15)
    zero = "    std = 0.0"
    line = "    std = sqrt(max(total_sq / frames - mean * mean, 0))"
    shader = shipped("dose_std.py", sample_data)
    zeroed = variant("dose_std.py", sample_data, tmp_path, line, zero)
    moving, moving_zero = shader.render(**size).rgba, zeroed.render(**size).rgba
    assert shader.set_data("dose", still) is False and zeroed.set_data("dose", still) is False
    still_img, still_zero = shader.render(**size).rgba, zeroed.render(**size).rgba
    np.testing.assert_allclose(still_img, still_zero, atol=2e-3)
    assert np.abs(moving - moving_zero).max() > 0.05


def test_lq_survival_matches_the_linear_quadratic_model(sample_data, tmp_path):
    """A dose ramp across the box (20 to 70 Gy along x), the ITV everywhere (a distance
    of -1 mm) and full opacity: pixel column c shows the colormap at -log10(S) / 12 for
    the dose of voxel column c, with S = exp(-n (alpha d + beta d^2)) and d = D / n."""
    from PIL import Image

    nx = 16
    ramp = np.linspace(20, 70, nx)
    np.save(tmp_path / "dose.npy", np.broadcast_to(ramp[:, None, None], (nx, 8, 8))
            .astype(np.float32))
    np.save(tmp_path / "itv.npy", np.full((4, 4, 4), -1.0, np.float32))  # inside everywhere
    shader = shipped("lq_survival.py", sample_data, dose=tmp_path / "dose.npy",
                     itv=tmp_path / "itv.npy")
    jet = np.asarray(Image.open(sample_data / "tf" / "jet.png").convert("RGBA"),
                     np.float64)[0] / 255
    n = len(jet)
    for fractions, alpha, beta in [(5, 0.3, 0.03), (30, 0.15, 0.05), (1, 0.05, 0.002)]:
        got = shader.render(nx, 6, view="z", params={"fractions": fractions, "alpha": alpha,
                                                       "beta": beta, "opacity": 1.0}).rgba
        # the dose npy fills the CT's box: voxel column c of the dose is pixel column c
        d = ramp / fractions
        survival = np.exp(-fractions * (alpha * d + beta * d * d))
        x = np.clip(-np.log10(survival) / 12, 0, 1)
        want = np.stack([np.interp(x * n - 0.5, np.arange(n), jet[:, ch]) for ch in range(3)],
                        -1)
        for row in got[..., :3]:
            np.testing.assert_allclose(row, want, atol=2e-3)
        assert np.ptp(x) > 0.1  # the ramp spans the colormap, not one end of it


def test_dose_margin_draws_the_itv_and_the_margin_where_the_distance_says(sample_data,
                                                                         tmp_path):
    """dose_margin on a sphere's signed distance (radius 6 voxels), an empty CT and a
    uniform dose, seen along z: with an invisible shell only the ITV shows, a disc of
    radius 6; with an opaque shell only the shell shows, a disc of radius 6 + margin.
    The discs are computed from the distance's definition, not from the shader."""
    n = 32
    ijk = np.indices((n, n, n), dtype=np.float64)
    centre = (n - 1) / 2
    rho = np.hypot(ijk[0] - centre, ijk[1] - centre)
    distance = np.sqrt(rho ** 2 + (ijk[2] - centre) ** 2) - 6.0
    np.save(tmp_path / "itv.npy", distance.astype(np.float32))
    np.save(tmp_path / "ct.npy", np.full((n, n, n), -1000.0, np.float32))
    np.save(tmp_path / "dose.npy", np.full((n, n, n), 60.0, np.float32))
    shader = shipped("dose_margin.py", sample_data, itv=tmp_path / "itv.npy",
                     ct=tmp_path / "ct.npy", dose=tmp_path / "dose.npy")
    disc = rho[..., 0].T  # pixel (r, c) of the z view: voxel i = c, j = r
    for opacity, margin, radius in [(0.0, 5.0, 6.0), (1.0, 3.0, 9.0), (1.0, 7.5, 13.5)]:
        got = shader.render(n, n, view="z", params={"shell_opacity": opacity,
                                                   "margin": margin}).rgba[..., :3]
        lit = got.max(axis=-1) > 1e-3
        sure = np.abs(disc - radius) > 0.75  # pixels not on the disc's rim
        np.testing.assert_array_equal(lit[sure], (disc < radius)[sure])
        assert lit.sum() > 0.5 * np.pi * radius ** 2
