"""A first load reads its volumes' values in a second process while the kernel compiles.

A process's first load spends about as long compiling the shader's kernel (Taichi's
front end, then LLVM: 1-2.5 s for the shipped shaders, in one thread that holds the GIL)
as it does reading its volumes' values (the DICOM pixel data decoded and turned, an
ROI's signed distance, the brick ranges: 0.5-1.6 s for the sample export). Neither needs
the other: the kernel compiles against what the headers say (the grid, the type, the
placement: `GpuDataset.compiled_facts`), and the values need no Taichi. So `runtime.load`
forks a reader once the headers are read and before Taichi starts
(`SideRead`): the child fills each volume's padded layout (`fields.fill_volume`,
NumPy only) in memory shared with the parent, while the parent starts Taichi, makes the
arrays and compiles; then the parent moves each volume into its array (`take`,
`GpuDataset.arrive`): a chunk at a time, each chunk's shared pages freed once copied
(`move_into`), so this process holds the array and at most one chunk of the shared
memory, never both whole (tests/test_memory.py, whole-process peak). The image is the
same, bit for bit: the same function fills the same layout either way
(tests/test_side_read.py).

When it is used: on the CPU (the copy is NumPy's, into the array's host memory), where a
fork is safe (`forking.fork_safe`: Linux, before Taichi starts in the process, while no
other Python thread runs), for volumes read from files whose every frame is on the device
(`binding.side_read_jobs`), while their stored bytes are at least `MIN_BYTES` and at
most `MAX_BYTES` and a quarter of the memory available (the machine holds them twice
while the kernel compiles: in the child's shared memory and in this process's arrays).
`SHADIE_SIDE_READ=0` turns it off (`SHADIE_FORK=0`: every helper process of a load).
Anything that goes wrong in the child (it dies, is killed, or what it sends cannot
be read) leaves the volumes to the parent, which reads them as it always did; an error of
the data (a `DataError`) is raised by the parent, as a read in the parent would raise it.
"""

from __future__ import annotations

import mmap
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from .forking import Forked, fork_safe

#: the most bytes of stored values read aside, in all (each is held twice for a moment)
MAX_BYTES = 1 << 30
#: below this many stored bytes in all, the fork costs more than it saves
MIN_BYTES = 1 << 20
#: the bytes `move_into` copies before it frees what it copied (a whole number of pages):
#: what this process holds of the shared memory at most, beside the arrays
CHUNK_BYTES = 1 << 20


@dataclass(frozen=True)
class Job:
    """One volume to read aside: its values (a `stream.FrameSource`), its stored layout
    (padded flat, `frames` >= 1 of `frame_stride` values of `dtype`; `grid` unpadded) and
    what `fields.fill_volume` takes beside them."""

    source: object
    grid: tuple[int, int, int]
    frames: int
    frame_stride: int
    strides: tuple[int, int, int]
    dtype: np.dtype
    prefilter: bool
    footprints: tuple[tuple[int, int], ...]

    @property
    def size(self) -> int:
        """Values stored, every frame padded."""
        return self.frame_stride * max(self.frames, 1)

    @property
    def nbytes(self) -> int:
        return self.size * np.dtype(self.dtype).itemsize

    def flat(self, buffer: mmap.mmap) -> np.ndarray:
        """The stored layout in `buffer`, as the volume's array holds it (flat)."""
        return np.frombuffer(buffer, self.dtype, count=self.size)


def move_into(buffer: mmap.mmap, job: Job, target: np.ndarray) -> None:
    """`job`'s stored layout in `buffer` copied into `target` (the volume's array, flat,
    in host memory), `CHUNK_BYTES` at a time, each chunk's pages freed as soon as it is
    copied (MADV_REMOVE: shared memory is given back, not only unmapped; where it cannot
    be, MADV_DONTNEED at least unmaps it). A copy in one go maps every page of the
    buffer in this process beside the array: twice the volume at the peak. `buffer`
    reads as zeros after it."""
    source = job.flat(buffer)
    itemsize = source.dtype.itemsize
    step = max(CHUNK_BYTES // mmap.PAGESIZE, 1) * mmap.PAGESIZE // itemsize
    for start in range(0, job.size, step):
        stop = min(start + step, job.size)
        target[start:stop] = source[start:stop]
        _free(buffer, start * itemsize, (stop - start) * itemsize)


def _free(buffer: mmap.mmap, start: int, length: int) -> None:
    """The pages of `buffer[start:start + length]` given back (`start` page-aligned)."""
    for advice in ("MADV_REMOVE", "MADV_DONTNEED"):
        if hasattr(mmap, advice):
            try:
                buffer.madvise(getattr(mmap, advice), start, length)
                return
            except OSError:  # not on this kernel or this memory: the next, else kept
                continue


def wanted(arch: str) -> bool:
    """Whether a load on `arch` in this process may read aside (see the docstring)."""
    return os.environ.get("SHADIE_SIDE_READ", "1") != "0" and arch == "cpu" and fork_safe()


def worth_it(jobs: Mapping[str, Job]) -> bool:
    """Whether these jobs are worth a second process, and fit twice in memory."""
    total = sum(job.nbytes for job in jobs.values())
    return MIN_BYTES <= total <= min(MAX_BYTES, available_memory() // 4)


def available_memory() -> int:
    """MemAvailable of /proc/meminfo in bytes (0 when it cannot be read)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


class SideRead:
    """The child reading the volumes of `jobs`, in their order, each into a shared
    buffer; `take(name)` waits for them and gives one (`fields.VolumeValues` with
    `move_into`, to call once), or None where the parent must read it itself. `close`
    ends the child and frees the buffers: call it whatever happens (a `with` block)."""

    def __init__(self, jobs: Mapping[str, Job]):
        self.jobs = dict(jobs)
        self.buffers = {name: mmap.mmap(-1, max(job.nbytes, 1)) for name, job in jobs.items()}
        self._child: Forked | None = Forked(_read_all, self.jobs, self.buffers)
        self._got: dict[str, tuple[str, object]] = {}

    def __enter__(self) -> SideRead:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def take(self, name: str):
        """Volume `name`'s values, read aside, or None: the parent reads them."""
        child, self._child = self._child, None
        if child is not None:  # the first call waits for the child
            try:
                self._got = {got: (what, value) for got, what, value in child.result()}
            except Exception:  # noqa: BLE001 - the child is lost: the rest are read here
                self._got = {}
        what, value = self._got.pop(name, ("lost", None))
        if what == "raise":
            raise value  # type: ignore[misc]
        if what != "ok":
            return None
        return replace(value, move_into=partial(  # type: ignore[type-var]
            move_into, self.buffers[name], self.jobs[name]))

    def close(self) -> None:
        """End the child (killed if it still reads) and free the buffers."""
        child, self._child = self._child, None
        if child is not None:
            child.close()
        for buffer in self.buffers.values():
            try:
                buffer.close()
            except BufferError:  # a view of it is alive (a caller's copy failed midway)
                pass
        self.buffers = {}


def _read_all(jobs: Mapping[str, Job], buffers: Mapping[str, mmap.mmap]) -> list[tuple]:
    """In the child: each job's values into its buffer; per job (name, "ok", what
    `fill_volume` found) or, at the first that fails, (name, "raise", its error)."""
    from .to_taichi.fields import HostSink, fill_volume

    found: list[tuple[str, str, object]] = []
    for name, job in jobs.items():
        flat = job.flat(buffers[name])
        sink = HostSink(flat, job.grid, job.strides, job.frame_stride, max(job.frames, 1))
        try:
            values = fill_volume(name, job.source, sink, job.frames,  # type: ignore[arg-type]
                                 job.prefilter, job.footprints)
        except Exception as err:  # noqa: BLE001 - the parent raises it, as it would have
            found.append((name, "raise", err))
            break
        del flat, sink
        found.append((name, "ok", values))
    return found
