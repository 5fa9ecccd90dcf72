"""`shadie sample-data DIR`: the demo datasets of SPEC 7, from `phantoms`, with fixed
seeds, in the formats users bring from the clinic.

    head_ct/            head-and-neck CT, DICOM series, HU
    thorax_ct/          the thorax at exhale (phase 0), DICOM series, HU
    thorax_4dct.mha     10-phase 4D thorax CT, MHA (int16 HU, frame interval 0.4 s)
    thorax_dose.dcm     the planned dose, DICOM RT Dose, Gy, on its own coarser grid
                        and origin around the tumour
    thorax_dose4d.mha   the dose of each phase on that grid, 4D MHA, Gy
    thorax_itv.nii.gz   ITV mask (1 inside the union of the tumour positions), NIfTI
    tf/bone.png, tf/jet.png, tf/hot.png, tf/gray.png   1x256 RGBA tables

Names match what the shipped shaders declare (they leave out the suffix). Every
file is written atomically; the same call writes the same data.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import phantoms
from .writers import atomic, uid, write_dicom_series, write_mha, write_nifti, write_rt_dose


@dataclass(frozen=True)
class Sizes:
    head: tuple[int, int, int]
    thorax: tuple[int, int, int]
    dose_spacing_mm: float


DEFAULT = Sizes(head=(256, 256, 256), thorax=(256, 192, 128), dose_spacing_mm=4.0)
SMALL = Sizes(head=(32, 32, 32), thorax=(32, 24, 16), dose_spacing_mm=16.0)
HEAD_EXTENT_MM = (240.0, 240.0, 240.0)
THORAX_EXTENT_MM = (400.0, 300.0, 260.0)
# the dose grid: a box around the tumour, not the CT's box
DOSE_CENTRE_MM = (-60.0, 5.0, 10.0)
DOSE_EXTENT_MM = (200.0, 160.0, 140.0)
PHASE_INTERVAL_S = 0.4  # ten phases of a 4 s breathing cycle


def dose_grid(spacing: float) -> phantoms.Grid:
    shape = tuple(int(round(e / spacing)) for e in DOSE_EXTENT_MM)
    return phantoms.centred_grid(shape, DOSE_EXTENT_MM, DOSE_CENTRE_MM)  # type: ignore[arg-type]


def _save_png(path: Path, rgba: np.ndarray) -> None:
    from PIL import Image

    pixels = (np.clip(rgba, 0, 1) * 255 + 0.5).astype(np.uint8)[None, :, :]
    atomic(path, lambda tmp: Image.fromarray(pixels, mode="RGBA").save(tmp, format="PNG"),
           ".png")


def write_sample_data(folder: str | Path, small: bool = False, progress=print) -> list[Path]:
    """Write every demo dataset into `folder`; the paths written."""
    folder = Path(folder)
    (folder / "tf").mkdir(parents=True, exist_ok=True)
    sizes = SMALL if small else DEFAULT
    written: list[Path] = []

    def done(path: Path, what: str) -> None:
        written.append(path)
        progress(f"  {path}  {what}")

    study = uid(1)
    head = phantoms.centred_grid(sizes.head, HEAD_EXTENT_MM)
    write_dicom_series(folder / "head_ct", phantoms.head_ct(head), head.affine(), study=study,
                       series=uid(1, 1), frame_of_reference=uid(1, 100),
                       description="head and neck phantom")
    done(folder / "head_ct", f"DICOM CT series {head.shape}")

    thorax = phantoms.centred_grid(sizes.thorax, THORAX_EXTENT_MM)
    frames = np.stack([phantoms.thorax_ct(thorax, p) for p in range(phantoms.PHASES)])
    thorax_uid = uid(1, 101)
    write_dicom_series(folder / "thorax_ct", frames[0], thorax.affine(), study=study,
                       series=uid(1, 2), frame_of_reference=thorax_uid,
                       description="thorax phantom, exhale")
    done(folder / "thorax_ct", f"DICOM CT series {thorax.shape}")
    hu16 = np.clip(np.round(frames), -32768, 32767).astype(np.int16)
    done(write_mha(folder / "thorax_4dct.mha", hu16, thorax.affine(), PHASE_INTERVAL_S),
         f"4D MHA {hu16.shape}")

    grid = dose_grid(sizes.dose_spacing_mm)
    done(write_rt_dose(folder / "thorax_dose.dcm", phantoms.dose(grid), grid.affine(),
                       study=study, series=uid(1, 3), frame_of_reference=thorax_uid),
         f"DICOM RT Dose {grid.shape}, {grid.spacing[0]:g} mm")
    dose4d = np.stack([phantoms.dose(grid, p) for p in range(phantoms.PHASES)])
    done(write_mha(folder / "thorax_dose4d.mha", dose4d, grid.affine(), PHASE_INTERVAL_S),
         f"4D MHA {dose4d.shape}")
    itv = phantoms.itv_mask(thorax).astype(np.uint8)
    done(write_nifti(folder / "thorax_itv.nii.gz", itv, thorax.affine()),
         f"NIfTI {itv.shape}")
    for name in phantoms.COLORMAPS:
        path = folder / "tf" / f"{name}.png"
        _save_png(path, phantoms.colormap(name))
        done(path, "1x256 RGBA")
    return written
