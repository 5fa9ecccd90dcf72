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

Those phases start after Taichi, so their load reads in place. A process's first load
reads its values in a forked child while the kernel compiles (`side_read.py`), and its
peak may span phases (the values copied in while the compile's memory is held): so
`test_a_first_load_read_aside_peaks_within_1_2_of_the_float32_size` measures as a user's
process sees it, the whole-process peak of a fresh `shadie render` on a 4D DICOM series
against the same on a tiny one (`benchmarks.first_load_memory`, which runs it at 160
MiB): VmHWM at its end, which is its `ru_maxrss` without what Linux carries over exec
from the process that started it (here a pytest worker, larger than either).
"""

from __future__ import annotations

import mmap
import os
from pathlib import Path

import numpy as np
import pytest

from benchmarks import first_load_memory
from benchmarks.clinical4d import data_costs, measure_in_subprocess, synthetic_ct
from shadie_ti.side_read import CHUNK_BYTES, Job, move_into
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


#: 3 phases of 224x224x96 (288 files): 55 MiB as float32, and padding of 8 % only, so a
#: volume held twice (2.1 x) and a volume held once (1.08-1.10 x here) are far apart
ASIDE_PHASES, ASIDE_SIZE, ASIDE_SLICES = 3, 224, 96


def test_a_first_load_read_aside_peaks_within_1_2_of_the_float32_size(tmp_path):
    if not Path("/proc/self/status").exists():
        pytest.skip("a side read needs Linux")
    case = first_load_memory.write_case(tmp_path, ASIDE_PHASES, ASIDE_SIZE, ASIDE_SLICES)
    got = first_load_memory.data_cost(case, image=64)
    assert got["big"]["aside"] == ["ct"], got  # read in the forked child, as `shadie` does
    assert got["tiny"]["aside"] == [], got  # (too small to fork for)
    cost = got["cost_bytes"]
    assert cost <= 1.2 * case.float32_bytes, (cost / case.float32_bytes, got)
    # and the data are measured at all
    assert cost >= 0.95 * case.float32_bytes, (cost / case.float32_bytes, got)


def _shared_kib() -> int:
    with open("/proc/self/status", encoding="ascii") as status:
        return next(int(line.split()[1]) for line in status if line.startswith("RssShmem:"))


def test_a_volume_read_aside_moves_into_its_array_and_frees_the_shared_pages():
    if not Path("/proc/self/status").exists():
        pytest.skip("RssShmem is Linux's")
    # 3 frames of an odd number of int16 values: no chunk boundary falls on a frame's
    job = Job(source=None, grid=(8, 8, 8), frames=3, frame_stride=700_001, strides=(1, 1, 1),
              dtype=np.dtype(np.int16), prefilter=False, footprints=())
    assert job.nbytes % CHUNK_BYTES
    buffer = mmap.mmap(-1, job.nbytes)
    try:
        values = np.random.default_rng(3).integers(-2000, 3000, job.size).astype(np.int16)
        job.flat(buffer)[:] = values
        held = _shared_kib()
        target = np.zeros(job.size, np.int16)
        move_into(buffer, job, target)
        np.testing.assert_array_equal(target, values)
        # the pages are given back, not only unmapped (they read as zeros again)
        assert held - _shared_kib() >= 0.95 * job.nbytes / 1024, (held, _shared_kib())
        assert not job.flat(buffer).any()
    finally:
        buffer.close()
