"""Peak memory of a load (docs/data.md, "Memory"): values stream from the file into the
field a block at a time, so loading and rendering a 4D dataset needs at most 1.2 times
what the fields store, beyond the process's fixed base.

Each case runs twice, each in a subprocess of its own
(`benchmarks.clinical4d.data_peak`: peak RSS is per process): load and render a tiny
dataset, then the 4D dataset, or another tiny one of another shape. Both do the same
but for the data (Taichi and LLVM, the kernels compiled with no offline cache, the copy
kernels of new fields: several MiB each), so the difference of their peaks is what the
data costs; 1 MiB is allowed for the allocator's rounding (one malloc arena, so the
DICOM reads' threads do not add arenas of their own). No time is asserted.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.clinical4d import data_peak, synthetic_ct
from shadie_ti.volumes4d.writers import uid, write_dicom_series, write_mha

FRAMES, SIZE = 4, 96
# a sum along the ray: no sample provably changes nothing, so no brick tables are made
# (their ranges are computed a whole frame at a time, docs/data.md)
SHADER = """ct = data4d('ct'{options})
total = 0.0
for t in linspace(0.0, 1.0, 24):
    total += linear_query_4d(ct, (1 - t) * S + t * E, T * frame_count(ct)) * 0.0001
return total
"""


def _write(folder, fmt: str, frames: int, size: int):
    grid = (size, size, size)
    hu = np.stack([synthetic_ct(grid, f, frames) for f in range(frames)])
    affine = np.diag([1.0, 1.0, 1.5, 1.0])
    folder.mkdir(parents=True)
    if fmt == "npy":
        np.save(folder / "ct.npy", hu)
        return folder / "ct.npy"
    if fmt == "mha":
        return write_mha(folder / "ct.mha", hu.astype(np.int16), affine, 0.4)
    series = uid(9, size, 1)
    for f in range(frames):
        write_dicom_series(folder / "ct", hu[f], affine, study=uid(9, size), series=series,
                           frame_of_reference=uid(9, size, 2), description="4D",
                           phase=f, trigger_ms=400.0 * f)
    return folder / "ct"


@pytest.mark.parametrize("fmt, dtype", [("npy", "float32"), ("mha", "float16"),
                                        ("dicom", "int16")])
def test_load_and_render_peak_is_within_1_2_of_the_stored_size(tmp_path, fmt, dtype,
                                                               monkeypatch):
    # what users run: Taichi's default configuration (conftest.py turns its advanced
    # optimisations off for the tests, and unoptimised compiles peak higher)
    monkeypatch.delenv("TI_ADVANCED_OPTIMIZATION", raising=False)
    shader = tmp_path / "sum.py"
    options = "" if dtype == "float32" else f", dtype='{dtype}'"
    shader.write_text(SHADER.format(options=options), encoding="utf-8")
    big = _write(tmp_path / "big", fmt, FRAMES, SIZE)
    tiny = _write(tmp_path / "tiny", fmt, 2, 12)
    other = _write(tmp_path / "other", fmt, 3, 10)
    peak, stored, got = data_peak({"ct": str(big)}, {"ct": str(tiny)}, {"ct": str(other)}, 32,
                                  shader=shader)
    itemsize = 4 if dtype == "float32" else 2
    assert stored == (FRAMES * (SIZE + 4) ** 3 - 3 * 14 ** 3) * itemsize  # padded by 2
    assert peak <= 1.2 * stored + 2**20, (peak / stored, got)
    # and the data are measured at all (less than stored where the field reuses memory
    # the tiny load had freed)
    assert peak >= 0.5 * stored, (peak / stored, got)
