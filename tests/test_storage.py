"""Storage types (`dtype=`, docs/data.md "Storage types"): float32, float16, int16.

int16 holds whole numbers exactly, so every query of integer data (CT in HU) stored as
int16 returns what the float32 copy returns, bit for bit; both agree with SciPy.
float16 rounds each voxel once, and queries then read exactly those rounded values.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from shadie_ti.ast_types import CompileError
from shadie_ti.volumes4d import read_dataset
from shadie_ti.volumes4d.dataset import DataError
from shadie_ti.volumes4d.memory import read_object

from .helpers import check_source
from .render_helpers import load_shader, probe, voxel_to_scene

SHAPE = (21, 18, 16)
RNG = np.random.default_rng(7)
HU = RNG.integers(-1024, 3000, SHAPE).astype(np.int16)
HU4 = RNG.integers(-1024, 3000, (3,) + SHAPE).astype(np.int16)
POINTS = RNG.uniform(1.0, np.array(SHAPE) - 2.0, (6, 3))

QUERY = """vol = data3d('hu.npy'{options})
q = float3_param(0.5, 0.5, 0.5, min=0, max=1)
return {method}_query_3d(vol, q)
"""
QUERY_4D = """vol = data4d('hu4.npy'{options})
q = float3_param(0.5, 0.5, 0.5, min=0, max=1)
f = float_param(0, 0, 3)
return linear_query_4d(vol, q, f)
"""


def _dtype(name: str) -> str:
    return "" if name == "float32" else f", dtype='{name}'"


@pytest.fixture(scope="module")
def shaders(tmp_path_factory):
    folder = tmp_path_factory.mktemp("storage")
    np.save(folder / "hu.npy", HU)
    np.save(folder / "hu4.npy", HU4)
    made = {}
    for dtype in ("float32", "float16", "int16"):
        for method in ("nearest", "linear", "cubic"):
            made[dtype, method] = load_shader(
                folder, QUERY.format(options=_dtype(dtype), method=method),
                name=f"{dtype}_{method}.py")
        made[dtype, "4d"] = load_shader(folder, QUERY_4D.format(options=_dtype(dtype)),
                                        name=f"{dtype}_4d.py")
    yield made
    for shader in made.values():
        shader.close()


def _scene(u) -> tuple[float, ...]:
    return tuple(voxel_to_scene(u, SHAPE))


@pytest.mark.parametrize("method, order", [("nearest", 0), ("linear", 1), ("cubic", None)])
def test_int16_queries_equal_float32_exactly(shaders, method, order):
    assert shaders["int16", method].datasets["vol"].values.dtype == np.int16
    for u in POINTS:
        got = probe(shaders["int16", method], q=_scene(u))
        want = probe(shaders["float32", method], q=_scene(u))
        np.testing.assert_array_equal(got, want)
        if order is not None:  # SciPy's spline of order 1 (0: the voxel itself)
            point = np.round(u) if order == 0 else u
            oracle = map_coordinates(HU.astype(np.float64), point[:, None], order=order,
                                     mode="nearest", prefilter=False)[0]
            assert got[0] == pytest.approx(oracle, abs=2e-3 * max(1.0, abs(oracle)))
    # a whole image, not only points: every pixel the same
    image = shaders["int16", method].render(24, 20, view="z").rgba
    np.testing.assert_array_equal(image, shaders["float32", method].render(24, 20,
                                                                          view="z").rgba)


def test_int16_4d_queries_equal_float32_exactly(shaders):
    for f in (0.0, 0.5, 1.25, 2.0):
        for u in POINTS[:3]:
            np.testing.assert_array_equal(probe(shaders["int16", "4d"], q=_scene(u), f=f),
                                          probe(shaders["float32", "4d"], q=_scene(u), f=f))


def test_float16_queries_read_the_rounded_values(shaders, tmp_path):
    """float16 rounds each voxel once (to nearest): the query is then the float32 query
    of those rounded values."""
    np.save(tmp_path / "hu.npy", HU.astype(np.float16).astype(np.float32))
    rounded = load_shader(tmp_path, QUERY.format(options="", method="linear"))
    for u in POINTS:
        np.testing.assert_array_equal(probe(shaders["float16", "linear"], q=_scene(u)),
                                      probe(rounded, q=_scene(u)))
    rounded.close()


def test_memory_per_voxel(shaders):
    for dtype, size in (("float32", 4), ("float16", 2), ("int16", 2)):
        data = shaders[dtype, "linear"].datasets["vol"]
        assert data.values.itemsize == size
        assert data.values.nbytes == size * int(np.prod(SHAPE))


def test_int16_of_values_that_are_not_whole_numbers_names_the_file(tmp_path):
    np.save(tmp_path / "half.npy", np.full((4, 4, 4), 0.5, np.float32))
    with pytest.raises(DataError, match=r"half\.npy: error: dtype='int16' stores whole "
                                        r"numbers from -32768 to 32767, but this dataset "
                                        r"holds 0\.5: use dtype='float32' or 'float16'"):
        read_dataset(tmp_path / "half.npy", "data3d", {"dtype": "int16"})
    np.save(tmp_path / "big.npy", np.full((4, 4, 4), 40000, np.int32))
    with pytest.raises(DataError, match="holds 40000"):
        read_dataset(tmp_path / "big.npy", "data3d", {"dtype": "int16"})
    # scale makes whole numbers fractional: the check is on the values a shader reads
    np.save(tmp_path / "hu.npy", HU)
    with pytest.raises(DataError, match="dtype='int16'"):
        read_dataset(tmp_path / "hu.npy", "data3d", {"dtype": "int16", "scale": 0.1})
    with pytest.raises(DataError, match=r"dataset 'ct': error: dtype='int16'"):
        read_object(np.full((3, 3, 3), 1.5), "data3d", {"dtype": "int16"}, "dataset 'ct'")
    # in range and whole after the options: fine
    got = read_dataset(tmp_path / "hu.npy", "data3d", {"dtype": "int16", "offset": -24})
    np.testing.assert_array_equal(got.values, HU.astype(np.int16) - 24)


def test_int16_with_prefilter_is_a_compile_error():
    with pytest.raises(CompileError) as err:
        check_source("ct = data3d('ct.npy', dtype='int16', prefilter=True)\n"
                     "return linear_query_3d(ct, S)\n")
    text = str(err.value)
    assert "dtype='int16' holds whole numbers, and prefilter=True" in text
    assert "shader.py:1:" in text
