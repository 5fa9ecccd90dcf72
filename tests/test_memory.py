"""Peak memory of a load (docs/data.md, "Memory"): values stream from the file into their
array a block at a time, so loading and rendering a 4D dataset needs at most 1.2 times
what the arrays store, beyond the process's base.

Each case runs in a subprocess of its own (`benchmarks.clinical4d.child`), on an empty
cache (no offline cache): it loads and renders a tiny dataset of the same format and
type first (Taichi and LLVM started, the kernels that stream such data in compiled), then
measures each phase's own peak RSS from the phase's start (Linux resets the peak:
/proc/self/clear_refs): the load of the 4D dataset, which compiles nothing, and the
render after its kernel was compiled (`Shader.warm_up`, left out: a compile costs the
same whatever the data). What is left is what the data cost; 1 MiB is allowed for the
allocator's rounding (one malloc arena, so the DICOM reads' threads do not add arenas of
their own). No time is asserted.

`make test` measures one format, a DICOM series stored as int16 (its slices decoded by
a pool of threads: the read with the most parts); `MEMORY_FORMATS=all` (as `make fuzz`
runs it) adds `.npy` as float32 and MHA as float16, 30 s more.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from benchmarks.clinical4d import data_costs, measure_in_subprocess, synthetic_ct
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


FORMATS = [("dicom", "int16")] + ([("npy", "float32"), ("mha", "float16")]
                                  if os.environ.get("MEMORY_FORMATS") == "all" else [])


@pytest.mark.parametrize("fmt, dtype", FORMATS)
def test_load_and_render_peak_is_within_1_2_of_the_stored_size(tmp_path, fmt, dtype):
    if not Path("/proc/self/clear_refs").exists():
        pytest.skip("the peak of a phase needs Linux's /proc/self/clear_refs")
    shader = tmp_path / "sum.py"
    options = "" if dtype == "float32" else f", dtype='{dtype}'"
    shader.write_text(SHADER.format(options=options), encoding="utf-8")
    big = _write(tmp_path / "big", fmt, FRAMES, SIZE)
    tiny = _write(tmp_path / "tiny", fmt, 2, 12)
    got = measure_in_subprocess({"ct": str(big)}, {"ct": str(tiny)}, 32, 1, shader)
    load, peak = data_costs(got)
    stored = got["stored_bytes"]
    itemsize = 4 if dtype == "float32" else 2
    assert stored == FRAMES * (SIZE + 4) ** 3 * itemsize  # padded by 2
    assert load <= 1.2 * stored + 2**20, (load / stored, got)
    assert peak <= 1.2 * stored + 2**20, (peak / stored, got)
    # and the data are measured at all
    assert load >= 0.9 * stored, (load / stored, got)
