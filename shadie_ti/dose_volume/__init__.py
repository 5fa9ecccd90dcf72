"""Plan evaluation: dose-volume histograms of the ROIs of an RT Structure Set under an RT
Dose, or a dose per phase (docs/data.md, "Plan evaluation"; SPEC.md).

    import shadie_ti
    result = shadie_ti.dvh("data/thorax_export")         # the export folder
    result.roi("ITV").D(95), result.roi("LUNGS").V(20)     # Gy; % of the ROI
    result.to_json(), result.to_csv(), result.plot("dvh.png")

The pipeline (`evaluate.dvh`): the inputs (`sources`), each ROI's samples (`sampling`),
one Taichi kernel per dose over every ROI at once (`kernel`), the statistics from its
histograms (`statistics`), the result (`result`) and its plot (`plot`).

A room at the level of the public API: it may import `volumes4d` (the readers,
structure sets, phases), `to_taichi` (the device arrays), `taichi_start`, `atomic`,
`errors`; NumPy, Taichi (in `kernel` only, after Taichi's start), pydicom, and
matplotlib (in `plot` only). Importing it imports neither Taichi nor matplotlib.
"""

from .evaluate import dvh
from .result import DoseVolumeHistograms, RoiDvh

__all__ = ["DoseVolumeHistograms", "RoiDvh", "dvh"]
