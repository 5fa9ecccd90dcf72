"""Patient space (docs/rendering.md): datasets on different grids meet at the same patient point.

A CT and a dose grid with their own origins, spacings (and an oblique orientation)
hold linear functions of the patient position, which trilinear interpolation
reproduces exactly; probing both at one scene point must give the two functions'
values at one and the same patient point, computed here independently.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shadie_ti.volumes4d.writers import write_mha

from .render_helpers import load_shader, probe

CT_SHAPE, CT_SPACING, CT_ORIGIN = (30, 24, 20), (2.0, 2.5, 3.0), (-30.0, -20.0, -10.0)


def ct_value(p):
    return 3.0 * p[..., 0] - 2.0 * p[..., 1] + 0.5 * p[..., 2] + 100.0


def dose_value(p):
    return 0.2 * p[..., 0] + 0.7 * p[..., 1] - 0.4 * p[..., 2] + 50.0


def affine(spacing, origin, rotation_deg=0.0):
    c, s = math.cos(math.radians(rotation_deg)), math.sin(math.radians(rotation_deg))
    matrix = np.eye(4)
    matrix[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.diag(spacing)
    matrix[:3, 3] = origin
    return matrix


def grid_values(shape, matrix, function):
    index = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1)
    patient = index @ matrix[:3, :3].T + matrix[:3, 3]
    return function(patient).astype(np.float32)


def scene_to_patient(point):
    """The reference (the CT) defines the scene: its box, scaled to longest side 1."""
    extent = np.array(CT_SHAPE) * np.array(CT_SPACING)
    scale = 1.0 / extent.max()
    lo = 0.5 - extent * scale / 2
    voxel = (np.asarray(point) - lo) / (np.array(CT_SPACING) * scale) - 0.5
    return np.array(CT_ORIGIN) + voxel * np.array(CT_SPACING)


@pytest.mark.parametrize("rotation", [0.0, 25.0])
def test_ct_and_dose_meet_at_the_same_patient_point(tmp_path, rotation):
    ct_affine = affine(CT_SPACING, CT_ORIGIN)
    dose_affine = affine((4.0, 3.5, 5.0), (-20.0, -12.0, 0.0), rotation)
    write_mha(tmp_path / "ct.mha", grid_values(CT_SHAPE, ct_affine, ct_value), ct_affine)
    write_mha(tmp_path / "dose.mha", grid_values((12, 10, 9), dose_affine, dose_value),
              dose_affine)
    shader = load_shader(tmp_path, """\
        ct = data3d('ct.mha')
        dose = data3d('dose.mha', outside=-1)
        q = float3_param(0.5, 0.5, 0.5, min=0, max=1)
        return float3(linear_query_3d(ct, q), linear_query_3d(dose, q), 0)
        """)
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(40):
        point = rng.uniform(0.2, 0.8, 3)
        patient = scene_to_patient(point)
        # inside the dose grid (away from its clamped edge)?
        local = np.linalg.solve(dose_affine[:3, :3], patient - dose_affine[:3, 3])
        got = probe(shader, q=tuple(point))
        assert got[0] == pytest.approx(ct_value(patient), abs=2e-2)
        if np.all(local > 0.5) and np.all(local < np.array((12, 10, 9)) - 1.5):
            assert got[1] == pytest.approx(dose_value(patient), abs=2e-2)
            checked += 1
        elif np.any(local < -0.6) or np.any(local > np.array((12, 10, 9)) - 0.4):
            assert got[1] == -1.0  # outside the dose grid: its `outside` value
    assert checked >= 5


@pytest.mark.parametrize("same", [True, False])
def test_a_dose_of_another_frame_of_reference_is_placed_with_a_warning(tmp_path, same):
    """A CT and an RT Dose in DICOM: of one FrameOfReferenceUID, no warning; of two, one
    warning naming both (placed by their coordinates all the same)."""
    from shadie_ti.volumes4d.writers import uid, write_dicom_series, write_rt_dose

    write_dicom_series(tmp_path / "ct", np.zeros((8, 8, 4), np.float32),
                       affine((2.0, 2.0, 2.0), (0.0, 0.0, 0.0)), study=uid(8),
                       series=uid(8, 1), frame_of_reference=uid(8, 10), description="CT")
    write_rt_dose(tmp_path / "dose.dcm", np.ones((4, 4, 2), np.float32),
                  affine((4.0, 4.0, 4.0), (0.0, 0.0, 0.0)), study=uid(8), series=uid(8, 2),
                  frame_of_reference=uid(8, 10 if same else 11))
    shader = load_shader(tmp_path, """
        ct = data3d('ct')
        dose = data3d('dose.dcm')
        return linear_query_3d(ct, S) + linear_query_3d(dose, S)
        """)
    found = [w.message for w in shader.warnings if "frame of reference" in w.message]
    shader.close()
    if same:
        assert found == []
    else:
        (text,) = found
        assert f"'dose' is in frame of reference {uid(8, 11)}" in text
        assert f"'ct' in {uid(8, 10)}" in text
