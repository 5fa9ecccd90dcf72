"""Data already in memory, read as its file would be (docs/python.md).

`read_object(value, kind, options, where)` takes what a script or notebook holds
instead of a path and returns the `Dataset` the equivalent file gives, through the
same code:

- a NumPy array: `readers.array_dataset`, as a `.npy` file (no geometry; 4D is
  (frames, X, Y, Z), the frame axis first);
- `Volume` (made by `volume(array, spacing=, origin=)` or `volume(array, affine=)`):
  the array, with an index -> patient (LPS, mm) affine;
- a nibabel NIfTI or Analyze image: `nifti.read_image` (its RAS affine turned into LPS);
- a SimpleITK image: `itk.read_image` (origin, spacing and direction, LPS already);
- a pydicom dataset, or a list of them (a series): `dicom.read_datasets`.

Then `readers.as_declared` checks the declared kind and applies the value options,
as `read_dataset` does for a file. nibabel, SimpleITK and pydicom are imported only
when a value is one of theirs. Knows nothing of shaders or Taichi.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .dataset import DataError, Dataset, Options
from .readers import array_dataset, as_declared
from .stream import materialize

#: what `read_object` takes, for messages
ACCEPTED = ("a path, a NumPy array, shadie_ti.volume(array, ...), a nibabel or SimpleITK "
            "image, or pydicom datasets (a list: a series)")


@dataclass(frozen=True, eq=False)
class Volume:
    """An array with its geometry: `affine` maps voxel indices (i, j, k, 1) to patient
    LPS millimetres (None: no geometry, as a `.npy` file)."""

    array: np.ndarray
    affine: np.ndarray | None = None

    def __repr__(self) -> str:
        geometry = "affine" if self.affine is not None else "no geometry"
        return f"Volume({_shape(self.array)} {self.array.dtype}, {geometry})"


def volume(array, spacing=None, origin=None, affine=None) -> Volume:
    """`array` with geometry, for `load(datasets=...)` and `Shader.set_data`.

    `spacing` (mm per voxel along i, j, k, or one number for all three) and `origin`
    (the patient position of voxel (0, 0, 0), mm) give an axis-aligned grid: the
    affine diag(spacing) with `origin` as its translation (spacing 1, origin 0 where
    one is left out). `affine` is the whole 4x4 index -> patient (LPS, mm) matrix
    instead. With none of them the array has no geometry, exactly as a `.npy` file.
    4D arrays are (frames, X, Y, Z).
    """
    values = np.asarray(array)
    if affine is not None and (spacing is not None or origin is not None):
        raise ValueError("volume() takes an affine, or spacing and origin, not both")
    if affine is None and spacing is None and origin is None:
        return Volume(values)
    if values.ndim not in (3, 4):
        raise ValueError(f"geometry applies to 3D and 4D arrays (frames first), not an array "
                         f"of shape {values.shape}")
    if affine is not None:
        matrix = _affine(affine)
    else:
        matrix = np.eye(4)
        matrix[:3, :3] = np.diag(_triple(spacing, "spacing", 1.0, positive=True))
        matrix[:3, 3] = _triple(origin, "origin", 0.0)
    return Volume(values, matrix)


def _triple(value, name: str, default: float, positive: bool = False) -> np.ndarray:
    if value is None:
        return np.full(3, default)
    try:
        items = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)).copy()
    except (TypeError, ValueError):
        raise ValueError(f"{name} is one number or three, not {value!r}") from None
    if not np.all(np.isfinite(items)) or (positive and not np.all(items > 0)):
        raise ValueError(f"{name} must be {'positive' if positive else 'finite'} numbers, "
                         f"not {value!r}")
    return items


def _affine(value) -> np.ndarray:
    try:
        matrix = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"affine must be a 4x4 matrix of numbers, not {value!r}") from None
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise ValueError(f"affine must be a 4x4 matrix of finite numbers, not shape "
                         f"{matrix.shape}")
    if not np.array_equal(matrix[3], [0, 0, 0, 1]):
        raise ValueError(f"the affine's last row must be (0, 0, 0, 1), not {tuple(matrix[3])}")
    if abs(np.linalg.det(matrix[:3, :3])) < 1e-12:
        raise ValueError("the affine's 3x3 part is singular: its voxels have no volume")
    return matrix


def is_data_object(value) -> bool:
    """Whether `value` is one of the in-memory forms `read_object` takes (not a path or
    a `Dataset`)."""
    if isinstance(value, (Volume, np.ndarray)):
        return True
    return _library(value) is not None


def _library(value) -> str | None:
    """'nibabel', 'SimpleITK' or 'pydicom' when `value` is (a list of) their objects."""
    if isinstance(value, (list, tuple)):
        roots = {_root(item) for item in value}
        return "pydicom" if value and roots == {"pydicom"} else None
    root = _root(value)
    return root if root in ("nibabel", "SimpleITK", "pydicom") else None


def _root(value) -> str:
    return type(value).__module__.split(".")[0]


def read_object(value, kind: str, options: dict | Options | None, where: str,
                stream: bool = False) -> Dataset:
    """The dataset `value` holds, as its file would give it, checked against `kind`;
    `where` names it in messages ("dataset 'ct'"). A value of no accepted type is a
    ValueError, a value that cannot be this dataset a `DataError`. `stream=True`: a
    volume's values are left to stream from `value` where they are kept, as
    `read_dataset(..., stream=True)` leaves a file's."""
    opts = options if isinstance(options, Options) else Options.from_declaration(options or {})
    opts = replace(opts, kind=kind)
    dataset, stored = _read(value, where, opts)
    if dataset.affine is not None and kind not in ("data3d", "data4d"):
        raise DataError(f"{where}: error: geometry (spacing, origin, affine) applies to data3d "
                        f"and data4d, not {kind}")
    declared = as_declared(dataset, stored, kind, opts, where)
    return declared if stream else materialize(declared)


def _read(value, where: str, options: Options) -> tuple[Dataset, np.dtype]:
    if isinstance(value, Volume):
        dataset, stored = array_dataset(value.array, where, options,
                                        f"NumPy array {where} ({_shape(value.array)})")
        if value.affine is None:
            return dataset, stored
        spacing = tuple(float(s) for s in np.linalg.norm(value.affine[:3, :3], axis=0))
        return replace(dataset, affine=value.affine.copy(), spacing=spacing), stored
    if isinstance(value, np.ndarray):
        return array_dataset(value, where, options, f"NumPy array {where} ({_shape(value)})")
    library = _library(value)
    if library == "nibabel":
        import nibabel as nib

        from .nifti import read_image as read_nibabel_image

        if not isinstance(value, nib.analyze.AnalyzeImage):
            raise ValueError(f"{where}: a nibabel {type(value).__name__} is not a NIfTI or "
                             f"Analyze image; convert it with nibabel.Nifti1Image(image.dataobj, "
                             f"image.affine)")
        return read_nibabel_image(value, where, options, described=f"image {where}")
    if library == "SimpleITK":
        import SimpleITK as sitk

        from .itk import read_image as read_sitk_image

        if not isinstance(value, sitk.Image):
            raise ValueError(f"{where} takes a SimpleITK Image, not {type(value).__name__}")
        return read_sitk_image(value, where, options)
    if library == "pydicom":
        from pydicom.dataset import Dataset as DicomDataset

        from .dicom import read_datasets

        items = list(value) if isinstance(value, (list, tuple)) else [value]
        if not all(isinstance(item, DicomDataset) for item in items):
            raise ValueError(f"{where} takes pydicom Dataset objects, not "
                             f"{', '.join(sorted({type(i).__name__ for i in items}))}")
        return read_datasets(items, where, options)
    raise ValueError(f"{where} takes {ACCEPTED}, not {_type_name(value)}")


def _shape(array: np.ndarray) -> str:
    return "x".join(map(str, array.shape)) or "scalar"


def _type_name(value) -> str:
    if isinstance(value, (list, tuple)):
        inner = sorted({type(item).__name__ for item in value})
        return f"a {type(value).__name__} of {', '.join(inner)}" if inner else \
            f"an empty {type(value).__name__}"
    return type(value).__name__
