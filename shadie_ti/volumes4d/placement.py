"""Where each dataset lies in the scene cube [0, 1]^3 (docs/rendering.md).

The first 3D/4D dataset is the reference: its physical box (shape x spacing, in
its own index frame) is scaled uniformly so the longest side is 1 and centred in
the cube. Every other volume is placed by its voxel-to-patient affine relative to
the reference's, so a dose grid with its own origin and spacing lands on the CT
where it belongs; data without geometry fills the reference box. A placement is a
3x4 matrix from scene point to continuous voxel coordinates (voxel centres at the
integers), applied per query, so nothing is resampled at load.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dataset import Dataset


@dataclass(frozen=True)
class Scene:
    box_lo: np.ndarray  # (3,) scene coordinates of the reference box
    box_hi: np.ndarray
    reference: str | None
    scene_to_patient: np.ndarray  # 4x4

    def to_voxel(self, name: str, dataset: Dataset) -> np.ndarray:
        """The 3x4 matrix taking scene points to the voxel coordinates of dataset `name`."""
        if dataset.affine is None and name != self.reference:
            return _fill_box(self.box_lo, self.box_hi, dataset.grid_shape)
        patient_to_voxel = np.linalg.inv(dataset.voxel_to_patient())
        return (patient_to_voxel @ self.scene_to_patient)[:3]


def place(datasets: dict[str, Dataset]) -> Scene:
    """The scene for `datasets` (in declaration order)."""
    reference = next((name for name, d in datasets.items() if d.dims == 3), None)
    if reference is None:
        return Scene(np.zeros(3), np.ones(3), None, np.eye(4))
    ref = datasets[reference]
    shape = np.array(ref.grid_shape, dtype=np.float64)
    spacing = np.abs(np.array(ref.spacing[:3], dtype=np.float64))
    extent = shape * spacing
    scale = 1.0 / extent.max()
    size = extent * scale
    lo, hi = 0.5 - size / 2, 0.5 + size / 2
    # scene -> reference voxel: u = (P - lo) / (spacing * scale) - 0.5
    scene_to_voxel = np.eye(4)
    scene_to_voxel[:3, :3] = np.diag(1.0 / (spacing * scale))
    scene_to_voxel[:3, 3] = -lo / (spacing * scale) - 0.5
    # the reference's own affine may have negative or oblique axes: its index frame defines
    # the scene, so use the affine as it is (spacing above is the axis lengths)
    scene_to_patient = ref.voxel_to_patient() @ scene_to_voxel
    return Scene(lo, hi, reference, scene_to_patient)


def _fill_box(lo: np.ndarray, hi: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    n = np.array(shape, dtype=np.float64)
    matrix = np.zeros((3, 4))
    matrix[:, :3] = np.diag(n / (hi - lo))
    matrix[:, 3] = -lo * n / (hi - lo) - 0.5
    return matrix


def frame_of_reference_warnings(datasets: dict[str, Dataset], where: object) -> list[str]:
    """One warning per dataset whose FrameOfReferenceUID differs from the reference's
    (the first 3D/4D dataset): placement puts both in one patient space by their
    coordinates, which is right only when the two frames are one (a dose computed on
    another CT, a structure set of another scan may not be)."""
    frames = {name: str(d.metadata.get("frame_of_reference_uid") or "")
              for name, d in datasets.items()}
    reference = next((name for name, d in datasets.items() if d.dims == 3), None)
    if reference is None or not frames[reference]:
        return []
    return [f"{where}: warning: dataset '{name}' is in frame of reference {uid}, the "
            f"reference '{reference}' in {frames[reference]}: placed by their patient "
            f"coordinates as if the two were one"
            for name, uid in frames.items() if uid and uid != frames[reference]]
