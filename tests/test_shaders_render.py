"""Every shipped shader renders, on the small sample data, to a non-empty image."""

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
