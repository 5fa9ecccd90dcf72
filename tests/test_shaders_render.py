"""Every shipped shader renders, on the small sample data, to a non-empty image."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import shadie_ti
from shadie_ti.pipeline import compile
from shadie_ti.volumes4d.sample_data import write_sample_data

SHADERS = sorted((Path(__file__).parent.parent / "shaders").glob("*.py"))


@pytest.fixture(scope="module")
def sample_data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sample")
    write_sample_data(folder, small=True, progress=lambda line: None)
    return folder


@pytest.mark.parametrize("path", SHADERS, ids=lambda p: p.name)
def test_shipped_shader_renders(path, sample_data):
    declared = compile(path).module.datasets
    datasets = {d.name: sample_data / d.path.removeprefix("../data/") for d in declared}
    shader = shadie_ti.load(path, datasets=datasets)
    frame = shader.render(32, 24, yaw=25, pitch=15, time=1.0)
    rgb = frame.rgba[..., :3]
    assert np.isfinite(frame.rgba).all()
    assert (rgb > 1e-3).sum() > 20, "the image is (nearly) empty"
