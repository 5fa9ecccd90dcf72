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
