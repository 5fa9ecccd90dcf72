"""Python-first data (docs/python.md): data in memory gives the Dataset its file gives,
`Shader.set_data` renders what a fresh `load` renders, `compile_source` is `load` of a
string.

- Every in-memory form (NumPy array, `shadie_ti.volume`, nibabel, SimpleITK, pydicom
  datasets) against the file reader on the same data written to a file, and against
  the values and geometry the test knows it wrote.
- Renders of in-memory data against renders of the files, and against NumPy.
- `set_data`: no recompile, renders equal to a fresh `load` and to NumPy, with empty-
  space skipping on and brick ranges that change; a recompile exactly where a value
  compiled into the kernel changed; one-line errors for what it cannot do.
- `compile_source`: diagnostics named by `name`, the same images as the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import shadie_ti
from shadie_ti.ast_types import CompileError
from shadie_ti.ast_types.diagnostics import render_all
from shadie_ti.volumes4d import DataError, read_dataset
from shadie_ti.volumes4d.memory import read_object
from shadie_ti.volumes4d.placement import place

RNG = np.random.default_rng(11)
RAS_TO_LPS = np.diag([-1.0, -1.0, 1.0, 1.0])

MIP = """\
vol = data3d('vol.npy')
steps = length(E - S) / 0.002
m = 0.0
for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    m = max(m, nearest_query_3d(vol, P))
return m
"""

#: a CT MIP with a dose colour overlay: the dose on its own grid, placed by geometry
OVERLAY = """\
ct = data3d('ct')
dose = data3d('dose')
level = float_param(1.0, 0.0, 5.0)
steps = length(E - S) / 0.01
m = -1000.0
d = 0.0
for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    m = max(m, linear_query_3d(ct, P))
    d = max(d, linear_query_3d(dose, P))
grey = clamp((m + 1000.0) / 2000.0, 0, 1)
return float3(grey) + float3(clamp(d / level, 0, 1), 0, 0)
"""


def assert_same_dataset(got, want):
    """Values, dtype, grid, geometry and frame times: what rendering reads."""
    assert got.values.dtype == want.values.dtype
    np.testing.assert_array_equal(got.values, want.values)
    assert (got.dims, got.frames, got.rgba, got.grid_shape) == \
        (want.dims, want.frames, want.rgba, want.grid_shape)
    assert got.spacing == want.spacing
    assert (got.affine is None) == (want.affine is None)
    if want.affine is not None:
        np.testing.assert_array_equal(got.affine, want.affine)
    assert got.frame_times == want.frame_times
    assert got.units == want.units


def oblique_lps() -> np.ndarray:
    """An index -> LPS affine with swapped and flipped axes whose numbers are exact in
    float32 (NIfTI keeps its sform in float32)."""
    affine = np.array([[0.0, -2.0, 0.0, 12.5],
                       [1.5, 0.0, 0.0, -30.0],
                       [0.0, 0.0, 2.5, 40.0],
                       [0.0, 0.0, 0.0, 1.0]])
    return affine


# ------------------------------------------------------------------ datasets, by format


def test_a_numpy_array_is_its_npy_file(tmp_path):
    for array, kind in ((RNG.integers(-500, 500, (7, 6, 5)).astype(np.int16), "data3d"),
                        (RNG.random((3, 7, 6, 5)).astype(np.float32), "data4d"),
                        (RNG.random((16, 4)), "data1d_rgba"), (RNG.random(9), "data1d"),
                        (RNG.random((5, 4)), "data2d")):
        np.save(tmp_path / "a.npy", array)
        for options in ({}, {"scale": 2.0, "offset": -1.0}, {"units": "normalized"},
                        {"dtype": "float16"}):
            if kind.endswith("_rgba") and options:
                continue
            want = read_dataset(tmp_path / "a.npy", kind, options)
            got = read_object(array, kind, options, "dataset 'a'")
            assert_same_dataset(got, want)
            assert got.affine is None  # a bare array has no geometry, as a .npy file
    # docs/rendering.md: a 4D array is (frames, X, Y, Z), the frame axis first, as a .npy file
    four = RNG.random((3, 7, 6, 5)).astype(np.float32)
    data = read_object(four, "data4d", {}, "dataset 'a'")
    assert (data.frames, data.grid_shape) == (3, (7, 6, 5))
    np.testing.assert_array_equal(data.values, four)


def test_volume_geometry_is_the_affine_an_mha_file_gives(tmp_path):
    from shadie_ti.volumes4d.writers import write_mha

    array = RNG.random((6, 5, 4)).astype(np.float32)
    spacing, origin = (0.5, 1.25, 2.0), (-10.0, 20.0, 30.5)
    axis_aligned = np.eye(4)
    axis_aligned[:3, :3] = np.diag(spacing)
    axis_aligned[:3, 3] = origin
    write_mha(tmp_path / "a.mha", array, axis_aligned)
    from_file = read_dataset(tmp_path / "a.mha", "data3d")
    got = read_object(shadie_ti.volume(array, spacing=spacing, origin=origin), "data3d", {},
                      "dataset 'a'")
    assert_same_dataset(got, from_file)
    np.testing.assert_array_equal(got.affine, axis_aligned)
    # an affine of permuted, flipped axes (exact numbers): the MHA's direction and spacing
    write_mha(tmp_path / "b.mha", array, oblique_lps())
    got = read_object(shadie_ti.volume(array, affine=oblique_lps()), "data3d", {}, "dataset 'b'")
    assert_same_dataset(got, read_dataset(tmp_path / "b.mha", "data3d"))
    assert got.spacing == (1.5, 2.0, 2.5)
    # one number is isotropic spacing; origin alone keeps unit spacing
    assert read_object(shadie_ti.volume(array, spacing=2), "data3d", {}, "x").spacing == \
        (2.0, 2.0, 2.0)
    only_origin = read_object(shadie_ti.volume(array, origin=(1, 2, 3)), "data3d", {}, "x")
    np.testing.assert_array_equal(only_origin.affine[:3, 3], [1, 2, 3])
    np.testing.assert_array_equal(only_origin.affine[:3, :3], np.eye(3))


@pytest.mark.parametrize("frames", [0, 3])
def test_a_nibabel_image_is_its_nifti_file(tmp_path, frames):
    import nibabel as nib

    shape = (6, 5, 4) + ((frames,) if frames else ())
    data = RNG.integers(-1000, 2000, shape).astype(np.int16)
    ras = RAS_TO_LPS @ oblique_lps()
    image = nib.Nifti1Image(data, ras)
    if frames:
        image.header.set_zooms(image.header.get_zooms()[:3] + (0.25,))
        image.header.set_xyzt_units("mm", "sec")
    nib.save(image, tmp_path / "ct.nii.gz")
    want = read_dataset(tmp_path / "ct.nii.gz", "data4d" if frames else "data3d")
    got = read_object(image, "data4d" if frames else "data3d", {}, "dataset 'ct'")
    assert_same_dataset(got, want)
    # and what the test wrote: NIfTI's RAS affine in LPS, 4D as (frames, X, Y, Z)
    np.testing.assert_array_equal(got.affine, oblique_lps())
    expected = np.moveaxis(data, -1, 0) if frames else data
    np.testing.assert_array_equal(got.values, expected.astype(np.float32))
    if frames:
        assert got.frame_times == (0.0, 0.25, 0.5)
    # units='normalized' reads the stored int16 the same way
    assert_same_dataset(read_object(image, "data4d" if frames else "data3d",
                                    {"units": "normalized"}, "x"),
                        read_dataset(tmp_path / "ct.nii.gz", "data4d" if frames else "data3d",
                                     {"units": "normalized"}))
    # an image nibabel opened from the file is the same too
    assert_same_dataset(read_object(nib.load(tmp_path / "ct.nii.gz"),
                                    "data4d" if frames else "data3d", {}, "x"), want)


@pytest.mark.parametrize("frames", [0, 2])
def test_a_simpleitk_image_is_its_mha_file(tmp_path, frames):
    import SimpleITK as sitk

    def one(volume: np.ndarray):
        image = sitk.GetImageFromArray(volume.transpose(2, 1, 0).copy())  # [z, y, x]
        image.SetSpacing((0.75, 1.5, 3.0))
        image.SetOrigin((-5.0, 7.0, 100.0))
        image.SetDirection((0, 1, 0, -1, 0, 0, 0, 0, 1))  # exact numbers
        return image

    volumes = [RNG.random((6, 5, 4)).astype(np.float32) for _ in range(max(frames, 1))]
    image = sitk.JoinSeries([one(v) for v in volumes], 0.0, 0.5) if frames else one(volumes[0])
    sitk.WriteImage(image, str(tmp_path / "a.mha"))
    kind = "data4d" if frames else "data3d"
    got = read_object(image, kind, {}, "dataset 'a'")
    assert_same_dataset(got, read_dataset(tmp_path / "a.mha", kind))
    expected = np.stack(volumes) if frames else volumes[0]
    np.testing.assert_array_equal(got.values, expected)
    direction = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], float)
    np.testing.assert_array_equal(got.affine[:3, :3], direction @ np.diag([0.75, 1.5, 3.0]))
    np.testing.assert_array_equal(got.affine[:3, 3], [-5.0, 7.0, 100.0])


def write_ct_series(folder, hu: np.ndarray, affine: np.ndarray):
    from shadie_ti.volumes4d.writers import write_dicom_series

    return write_dicom_series(folder, hu, affine, study="2.25.1971.9", series="2.25.1971.9.1",
                              frame_of_reference="2.25.1971.9.2", description="test CT")


def test_pydicom_datasets_are_their_series_folder(tmp_path):
    import pydicom

    hu = RNG.integers(-1000, 1500, (6, 5, 7)).astype(np.float32)
    affine = np.diag([0.5, 0.75, 2.0, 1.0])
    affine[:3, 3] = (-20.0, -15.0, 35.0)
    paths = write_ct_series(tmp_path / "ct", hu, affine)
    want = read_dataset(tmp_path / "ct", "data3d")
    series = [pydicom.dcmread(p) for p in paths]
    order = RNG.permutation(len(series))  # sorted by position, never by list order
    got = read_object([series[i] for i in order], "data3d", {}, "dataset 'ct'")
    assert_same_dataset(got, want)
    np.testing.assert_array_equal(got.values, hu)
    np.testing.assert_array_equal(got.affine, affine)
    assert got.units == "HU"
    # objects that are not images are skipped, as in a folder
    plan = pydicom.Dataset()
    plan.file_meta = pydicom.dataset.FileMetaDataset()
    plan.file_meta.TransferSyntaxUID = pydicom.uid.ExplicitVRLittleEndian
    plan.SOPClassUID = "1.2.840.10008.5.1.4.1.1.481.5"  # RT Plan
    plan.Modality = "RTPLAN"
    assert_same_dataset(read_object(series + [plan], "data3d", {}, "x"), want)


def test_a_pydicom_rt_dose_is_its_file(tmp_path):
    import pydicom

    from shadie_ti.volumes4d.writers import write_rt_dose

    gy = (RNG.random((5, 4, 6)) * 60).astype(np.float32)
    affine = np.diag([2.0, 2.5, 3.0, 1.0])
    affine[:3, 3] = (-4.0, 6.0, 10.0)
    path = write_rt_dose(tmp_path / "dose.dcm", gy, affine, study="2.25.1971.9",
                         series="2.25.1971.9.3", frame_of_reference="2.25.1971.9.2")
    want = read_dataset(path, "data3d")
    got = read_object(pydicom.dcmread(path), "data3d", {}, "dataset 'dose'")
    assert_same_dataset(got, want)
    np.testing.assert_allclose(got.values, gy, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(got.affine, affine)


def test_wrong_objects_are_one_line_errors(tmp_path):
    import nibabel as nib
    import pydicom

    cases = [(5, ValueError, "dataset 'ct' takes a path, a NumPy array"),
             ([1, 2], ValueError, "not a list of int"),
             ([], ValueError, "not an empty list"),
             (nib.MGHImage(np.zeros((4, 4, 4), np.float32), np.eye(4)), ValueError,
              "not a NIfTI or Analyze image"),
             (np.zeros((4, 4)), DataError, "dataset 'ct': error: data3d needs a 3D array"),
             (np.array(["a", "b"]), DataError, "is not numeric"),
             (shadie_ti.volume(np.zeros((4, 4, 4, 4)), spacing=1), DataError,
              "data3d needs a 3D array, this one has shape (4, 4, 4, 4)")]
    bare = pydicom.Dataset()
    bare.Rows = 4
    cases.append(([bare], DataError, "dataset 'ct' item 0: error: no file_meta"))
    for value, error, text in cases:
        with pytest.raises(error) as raised:
            read_object(value, "data3d", {}, "dataset 'ct'")
        assert text in str(raised.value)
        assert "\n" not in str(raised.value)
    with pytest.raises(DataError, match="geometry .* applies to data3d and data4d"):
        read_object(shadie_ti.volume(np.zeros((4, 4, 4)), spacing=2), "data2d_rgba", {}, "tf")
    for kwargs, text in (({"spacing": 1, "affine": np.eye(4)}, "not both"),
                         ({"spacing": (1, 0, 1)}, "positive"),
                         ({"spacing": (1, 2)}, "one number or three"),
                         ({"affine": np.eye(3)}, "4x4"),
                         ({"affine": np.diag([1, 1, 0, 1])}, "singular"),
                         ({"affine": np.ones((4, 4))}, "last row")):
        with pytest.raises(ValueError, match=text):
            shadie_ti.volume(np.zeros((4, 4, 4)), **kwargs)
    with pytest.raises(ValueError, match="3D and 4D arrays"):
        shadie_ti.volume(np.zeros((4, 4)), spacing=1)


# ------------------------------------------------------------------------ renders


@pytest.fixture(scope="module")
def mip(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mip")
    first = RNG.random((24, 20, 16)).astype(np.float32)
    np.save(folder / "vol.npy", first)
    return shadie_ti.compile_source(MIP, name="mip.py", folder=folder), first


def test_a_bare_array_renders_as_numpy_says():
    array = RNG.random((24, 20, 16)).astype(np.float32)
    fresh = shadie_ti.compile_source(MIP, name="mip.py", datasets={"vol": array})
    for view, expected in (("z", array.max(axis=2).T), ("x", array.max(axis=0).T),
                           ("y", array.max(axis=1))):
        image = fresh.render(*expected.shape[::-1], view=view).rgba
        np.testing.assert_array_equal(image[..., 0], expected)


def test_in_memory_images_render_as_their_files(tmp_path):
    """A DICOM CT with an MHA dose on its own grid, from files and from memory, the dose
    placed by geometry: the same pixels; and NIfTI CT with a `volume` dose."""
    import nibabel as nib
    import pydicom
    import SimpleITK as sitk

    from shadie_ti.volumes4d.writers import write_mha

    shape = (20, 18, 16)
    grid = np.stack(np.meshgrid(*(np.arange(n) for n in shape), indexing="ij"), axis=-1)
    hu = np.where(np.linalg.norm(grid - np.array(shape) / 2, axis=-1) < 7, 400.0, -1000.0)
    hu = hu.astype(np.float32)
    ct_affine = np.diag([2.0, 2.0, 2.5, 1.0])
    ct_affine[:3, 3] = (-20.0, -18.0, -20.0)
    dose = np.zeros((8, 8, 6), np.float32)
    dose[2:6, 3:7, 1:5] = 2.0
    dose_affine = np.diag([3.0, 3.0, 4.0, 1.0])
    dose_affine[:3, 3] = (-6.0, -9.0, -10.0)  # a smaller grid inside the CT
    paths = write_ct_series(tmp_path / "ct", hu, ct_affine)
    write_mha(tmp_path / "dose.mha", dose, dose_affine)
    (tmp_path / "overlay.py").write_text(OVERLAY)

    def frames(shader):
        return [shader.render(32, 28, yaw=30, pitch=20).rgba,
                shader.render(20, 18, view="z").rgba]

    files = shadie_ti.load(tmp_path / "overlay.py", datasets={
        "ct": tmp_path / "ct", "dose": tmp_path / "dose.mha"})
    memory = shadie_ti.load(tmp_path / "overlay.py", datasets={
        "ct": [pydicom.dcmread(p) for p in paths],
        "dose": sitk.ReadImage(str(tmp_path / "dose.mha"))})
    for a, b in zip(frames(files), frames(memory)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(files.scene.box_lo, memory.scene.box_lo)
    # the dose shows (red) where it lies, and only there
    red = frames(memory)[1][..., 0] - frames(memory)[1][..., 1]
    assert red.max() > 0.9 and (red < 1e-6).mean() > 0.5
    nifti = shadie_ti.load(tmp_path / "overlay.py", datasets={
        "ct": nib.Nifti1Image(hu, RAS_TO_LPS @ ct_affine),
        "dose": shadie_ti.volume(dose, spacing=(3.0, 3.0, 4.0), origin=(-6.0, -9.0, -10.0))})
    for a, b in zip(frames(files), frames(nifti)):
        np.testing.assert_array_equal(a, b)


def test_load_says_which_dataset_got_what():
    with pytest.raises(ValueError) as raised:
        shadie_ti.compile_source(MIP, datasets={"vol": {"not": "data"}})
    assert str(raised.value).startswith("dataset 'vol' takes a path, a NumPy array")
    assert str(raised.value).endswith("not dict")


# ------------------------------------------------------------------------ set_data


def blocky(shape=(32, 32, 32), hot=None) -> np.ndarray:
    """Zeros with a bright slab at z 20:22 (empty bricks before it) and, optionally, a hot
    spot in a brick that was empty."""
    volume = np.zeros(shape, np.float32)
    volume[:, :, 20:22] = 5.0
    if hot is not None:
        volume[hot] = 9.0
    return volume


def test_set_data_keeps_the_kernel_and_renders_as_a_fresh_load(tmp_path):
    old = blocky()
    np.save(tmp_path / "vol.npy", old)
    shader = shadie_ti.compile_source(MIP, folder=tmp_path, count_samples=True)
    before = shader.render(32, 32, view="z")
    assert before.metadata["samples"]["skipped"] > 0  # skipping is on and skips
    count = shader.compile_count
    # new values in bricks that were empty: stale brick ranges would skip them
    new = blocky(hot=(slice(4, 12), slice(6, 9), slice(2, 5)))
    new[30, 30, 30] = 7.5
    assert shader.set_data("vol", new) is False
    after = shader.render(32, 32, view="z")
    np.testing.assert_array_equal(after.rgba[..., 0], new.max(axis=2).T)
    fresh = shadie_ti.compile_source(MIP, datasets={"vol": new}, count_samples=True)
    for kwargs in ({"view": "z"}, {"view": "-x"}, {"yaw": 40, "pitch": -25}):
        np.testing.assert_array_equal(shader.render(32, 32, **kwargs).rgba,
                                      fresh.render(32, 32, **kwargs).rgba)
    assert after.metadata["samples"] == fresh.render(32, 32, view="z").metadata["samples"]
    assert shader.compile_count == count
    assert shader.datasets["vol"].value_range == (0.0, 9.0)
    # a path (relative to the current folder) and a Dataset work too
    np.save(tmp_path / "other.npy", blocky(hot=(0, 0, 0)))
    assert shader.set_data("vol", tmp_path / "other.npy") is False
    assert shader.render(32, 32, view="z").rgba[0, 0, 0] == 9.0
    assert shader.set_data("vol", fresh.datasets["vol"]) is False
    np.testing.assert_array_equal(shader.render(32, 32, view="z").rgba[..., 0],
                                  new.max(axis=2).T)
    assert shader.compile_count == count


def test_set_data_remakes_prefilter_4d_and_table_data():
    source = """\
    vol = data3d('v.npy', prefilter=True)
    lung = data4d('l.npy', periodic=False)
    tf = data1d_rgba('tf.npy')
    f = float_param(0.5, 0, 2)
    m = 0.0
    for t in linspace(0.0, 1.0, 40):
        P = (1 - t) * S + t * E
        m = max(m, cubic_query_3d(vol, P) + linear_query_4d(lung, P, f))
    return linear_query_1d_rgba(tf, clamp(m / 4, 0, 1))
    """
    import textwrap

    source = textwrap.dedent(source)

    def data(seed):
        rng = np.random.default_rng(seed)
        vol = rng.random((12, 10, 8)).astype(np.float32)
        lung = rng.random((3, 12, 10, 8)).astype(np.float32)
        tf = rng.random((16, 4)).astype(np.float32)
        # the same minimum (the outside value) and maximum (the range) for both
        for array in (vol, lung, tf):
            array.flat[0], array.flat[-1] = 0.0, 1.0
        return {"vol": vol, "lung": lung, "tf": tf}

    def coefficient_range(volume):
        """The range of the B-spline coefficients a prefiltered dataset stores (SciPy, as
        map_coordinates(mode='nearest') extends the grid): what its bounds come from."""
        from scipy.ndimage import spline_filter

        padded = np.pad(volume.astype(np.float64), 12, mode="edge")
        inner = spline_filter(padded, order=3, mode="nearest")[12:-12, 12:-12, 12:-12]
        inner = inner.astype(np.float32)
        return float(inner.min()), float(inner.max())

    first, second = data(1), data(2)
    shader = shadie_ti.compile_source(source, datasets=first)
    shader.render(20, 16, yaw=20)
    count = shader.compile_count
    (old_lo, old_hi), (new_lo, new_hi) = (coefficient_range(d["vol"]) for d in (first, second))
    # the whole range of the coefficients is a uniform now: a wider one keeps the kernel
    assert (new_lo, new_hi) != (old_lo, old_hi)
    for name in ("vol", "lung", "tf"):
        assert shader.set_data(name, second[name]) is False
    fresh = shadie_ti.compile_source(source, datasets=second)
    for f in (0.0, 0.7, 1.5):
        np.testing.assert_array_equal(shader.render(20, 16, yaw=20, params={"f": f}).rgba,
                                      fresh.render(20, 16, yaw=20, params={"f": f}).rgba)
    assert shader.compile_count == count


def test_set_data_never_recompiles_for_another_outside_value_or_range():
    """The outside value (the data's minimum) and the whole range a skip bound reads are
    uniforms (`GpuDataset.constants`): new data with another minimum, a narrower or a
    wider range keep the kernel, and render what a fresh load and NumPy give."""
    array = RNG.random((16, 16, 16)).astype(np.float32) + 1.0
    shader = shadie_ti.compile_source(MIP, datasets={"vol": array})
    shader.render(16, 16, view="z")
    count = shader.compile_count
    lower = array - 0.5  # another minimum: another outside value
    assert shader.set_data("vol", lower) is False
    image = shader.render(16, 16, yaw=10, pitch=5).rgba
    fresh = shadie_ti.compile_source(MIP, datasets={"vol": lower})
    np.testing.assert_array_equal(image, fresh.render(16, 16, yaw=10, pitch=5).rgba)
    np.testing.assert_array_equal(shader.render(16, 16, view="z").rgba[..., 0],
                                  lower.max(axis=2).T)
    assert shader.compile_count == count
    # a shader whose skipping reads the whole range
    ranged = MIP.replace("m = max(m, nearest_query_3d(vol, P))",
                         "m = max(m, nearest_query_3d(vol, P) + linear_query_3d(vol, float3(t)))")
    shader = shadie_ti.compile_source(ranged, datasets={"vol": array})
    assert shader.table.whole_ranges == ("vol",)
    assert "dataset_range" in Path(shader.module.__file__).read_text()
    shader.render(16, 16, view="z")
    count = shader.compile_count
    narrower = np.clip(array, 1.2, 1.8)
    narrower[0, 0, 0] = array.min()
    wider = array.copy()
    wider[3, 3, 3] = 5.0
    for new in (narrower, wider):
        assert shader.set_data("vol", new) is False
        fresh = shadie_ti.compile_source(ranged, datasets={"vol": new})
        for kwargs in ({"view": "z"}, {"yaw": 25, "pitch": -10}):
            np.testing.assert_array_equal(shader.render(16, 16, **kwargs).rgba,
                                          fresh.render(16, 16, **kwargs).rgba)
    assert shader.compile_count == count


def test_set_data_refuses_what_needs_a_new_shader(mip):
    shader, first = mip
    cases = [("vol", np.zeros((8, 8, 8)), "set_data: dataset 'vol' is 24x20x16, the new data "
              "8x8x8; a new shape needs a new shader"),
             ("vol", shadie_ti.volume(first, spacing=(1, 2, 1)), "has another geometry"),
             ("ct", first, "mip.py declares no dataset 'ct' (it declares: vol)"),
             ("vol", "nothing-here.npy", "nothing-here.npy: error: no such file"),
             ("vol", 3.5, "dataset 'vol' takes a path")]
    for name, value, text in cases:
        with pytest.raises((ValueError, DataError)) as raised:
            shader.set_data(name, value)
        assert text in str(raised.value)
        assert "\n" not in str(raised.value)
    # nothing changed
    np.testing.assert_array_equal(shader.render(24, 20, view="z").rgba[..., 0],
                                  first.max(axis=2).T)


def test_set_data_keeps_the_placement_of_every_dataset(tmp_path):
    """A dose on its own grid: new dose values on the same grid keep the kernel; the
    reference's geometry decides where the others lie, so it must stay too."""
    ct = RNG.random((16, 16, 12)).astype(np.float32)
    dose = np.zeros((6, 6, 4), np.float32)
    dose[2:4, 2:4, 1:3] = 1.0
    ct_volume = shadie_ti.volume(ct, spacing=(2.0, 2.0, 3.0), origin=(0, 0, 0))
    dose_volume = shadie_ti.volume(dose, spacing=3.0, origin=(6.0, 6.0, 6.0))
    source = OVERLAY.replace("data3d('ct')", "data3d('ct.npy')").replace(
        "data3d('dose')", "data3d('dose.npy')")
    shader = shadie_ti.compile_source(source, datasets={"ct": ct_volume, "dose": dose_volume})
    shader.render(24, 24, view="z")
    count = shader.compile_count
    new_dose = dose * 3.0
    assert shader.set_data("dose", shadie_ti.volume(new_dose, spacing=3.0,
                                                    origin=(6.0, 6.0, 6.0))) is False
    fresh = shadie_ti.compile_source(source, datasets={
        "ct": ct_volume, "dose": shadie_ti.volume(new_dose, spacing=3.0, origin=(6, 6, 6))})
    np.testing.assert_array_equal(shader.render(24, 24, view="z").rgba,
                                  fresh.render(24, 24, view="z").rgba)
    assert shader.compile_count == count
    with pytest.raises(ValueError, match="would move it in the scene"):
        shader.set_data("dose", shadie_ti.volume(new_dose, spacing=3.0, origin=(0, 6, 6)))
    with pytest.raises(ValueError, match="would move 'dose' in the scene"):
        shader.set_data("ct", shadie_ti.volume(ct, spacing=(2.0, 2.0, 3.0), origin=(1, 0, 0)))
    assert place(shader.datasets).reference == "ct"


# ------------------------------------------------------------------- compile_source


def test_compile_source_names_its_diagnostics():
    text = "vol = data3d('vol.npy')\nm = 0.0\nm = float3(1)\nreturn q\n"
    with pytest.raises(CompileError) as raised:
        shadie_ti.compile_source(text, name="notebook-cell.py")
    rendered = render_all(raised.value.diagnostics, raised.value.source)
    assert rendered.startswith("notebook-cell.py:3:1: error[assign-type]: ")
    assert "notebook-cell.py:4:8: error[undefined-name]: undefined name 'q'" in rendered
    assert "    return q\n" in rendered
    with pytest.raises(ValueError, match="takes the shader's text as a str, not bytes"):
        shadie_ti.compile_source(text.encode())


def test_datasets_as_a_function_of_each_declaration(tmp_path):
    """`load(datasets=f)`: f(entry) gives a dataset's value from its declaration (name,
    kind, declared path, options), or None for the declared file; the front end runs
    once, in `load` (the gallery's `--data` is this)."""
    array = RNG.random((20, 16, 12)).astype(np.float32)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    np.save(elsewhere / "vol.npy", array)
    (tmp_path / "mip.py").write_text(MIP)
    seen = []

    def where(entry):
        seen.append((entry.name, entry.kind, entry.path))
        return elsewhere / entry.path

    shader = shadie_ti.load(tmp_path / "mip.py", datasets=where)
    assert seen == [("vol", "data3d", "vol.npy")]
    assert shader.data_paths == {"vol": elsewhere / "vol.npy"}
    np.testing.assert_array_equal(shader.render(16, 12, view="x").rgba[..., 0],
                                  array.max(axis=0).T)
    np.save(tmp_path / "vol.npy", array * 2)  # None: the declared file
    declared = shadie_ti.load(tmp_path / "mip.py", datasets=lambda entry: None)
    np.testing.assert_array_equal(declared.render(16, 12, view="x").rgba[..., 0],
                                  2 * array.max(axis=0).T)


def test_compile_source_renders_as_the_same_file(tmp_path, monkeypatch):
    array = RNG.random((20, 16, 12)).astype(np.float32)
    np.save(tmp_path / "vol.npy", array)
    text = MIP + "\n"
    (tmp_path / "mip.py").write_text(text)
    from_file = shadie_ti.load(tmp_path / "mip.py")
    # relative paths: against `folder=`, else the current folder
    from_folder = shadie_ti.compile_source(text, name="mip.py", folder=tmp_path)
    monkeypatch.chdir(tmp_path)
    from_cwd = shadie_ti.compile_source("\ufeff" + text)
    for shader in (from_folder, from_cwd):
        for kwargs in ({"view": "z"}, {"yaw": 30, "pitch": 15}):
            np.testing.assert_array_equal(shader.render(20, 16, **kwargs).rgba,
                                          from_file.render(20, 16, **kwargs).rgba)
    assert from_folder.name == "mip.py" and from_folder.path.name == "mip.py"
    assert from_folder.path.read_text() == text  # a real file, for movies
    assert from_cwd.data_paths == {"vol": tmp_path / "vol.npy"}
    with pytest.raises(ValueError, match="^mip.py has no parameter 'x'"):
        from_folder.render(4, 4, params={"x": 1})


def test_methods_of_one_footprint_share_a_brick_table_and_set_data_refills_it():
    """nearest and linear queries read the same voxels around a sample: one brick table
    serves both, and `set_data` refills that one table (as a new load makes it)."""
    source = """ct = data3d('x.npy')
m = 0.0
for t in linspace(0, 1, 20):
    P = (1 - t) * S + t * E
    m = max(m, nearest_query_3d(ct, P) + linear_query_3d(ct, P))
return m
"""
    rng = np.random.default_rng(0)
    first = rng.random((12, 10, 9)).astype(np.float32)
    second = (first * 0.5 + 0.1).astype(np.float32)
    shader = shadie_ti.compile_source(source, datasets={"ct": first})
    tables = shader.context.datasets["ct"].tables
    assert set(tables) == {"nearest", "linear"} and tables["nearest"] is tables["linear"]
    shader.set_data("ct", second)
    fresh = shadie_ti.compile_source(source, datasets={"ct": second})
    np.testing.assert_array_equal(shader.render(16, 12, yaw=20.0).rgba,
                                  fresh.render(16, 12, yaw=20.0).rgba)
    np.testing.assert_array_equal(shader.context.datasets["ct"].tables["linear"].values
                                  .to_numpy(),
                                  fresh.context.datasets["ct"].tables["linear"].values
                                  .to_numpy())
    shader.close()
    fresh.close()
