"""Every well-typed program becomes Taichi code that compiles and runs.

Random expressions over every type, operator, function, query, constructor,
swizzle and user function (the generator of `test_properties`) are rendered
through the whole back end on small data: a shader the front end accepts must
never fail in Taichi or crash the process. (The values themselves are checked
against oracles in test_queries and test_render.)
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

import shadie_ti

from . import test_properties as generated

COUNTER = itertools.count()


@pytest.fixture(scope="module")
def data_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("codegen")
    rng = np.random.default_rng(0)
    np.save(folder / "tbl.npy", rng.random(16).astype(np.float32))
    np.save(folder / "img.npy", rng.random((6, 5)).astype(np.float32))
    np.save(folder / "ct.npy", rng.random((8, 9, 10)).astype(np.float32))
    np.save(folder / "lung.npy", rng.random((3, 8, 9, 10)).astype(np.float32))
    for name, shape in (("tf", (1, 16, 4)), ("photo", (5, 6, 4))):
        pixels = (rng.random(shape) * 255).astype(np.uint8)
        Image.fromarray(pixels, "RGBA").save(folder / f"{name}.png")
    return folder


@settings(max_examples=30, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.sampled_from(generated.VALUE_TYPES).flatmap(lambda t: generated.typed_expr(t)))
def test_well_typed_programs_compile_and_run_in_taichi(data_folder, node):
    source = generated.shader_for(node.source()).replace(
        "return 0\n", "return float3(float(x == x), T, 0)\n")
    path = data_folder / f"case{next(COUNTER)}.py"
    path.write_text(source, encoding="utf-8")
    frame = shadie_ti.load(path).render(2, 1, view="z")
    assert frame.rgba.shape == (1, 2, 4)
