"""Rendering on a Dask cluster: movie frames and the tiles of a large still.

`Cluster(workers=N)` starts a local cluster of N single-threaded worker processes
(each Taichi kernel then uses cores / N threads); `Cluster(scheduler=ADDRESS)` joins
an existing one. Then:

1. Every worker is asked whether it can read the shader and each data path; one that
   cannot is named with the path, and nothing is rendered.
2. Every worker loads the job once (compiles the shader, reads the data) and keeps it
   in a per-process cache keyed by the job, so frames never recompile; a failure here
   (a compile error, unreadable data, a parameter value) is reported with the worker.
3. Frames (or tiles) are submitted as tasks that return encoded bytes (PNG/EXR for
   frames, float32 `.npy` for tiles); only the client writes files, so a frame is
   never written twice. A task that fails is retried (`RETRIES`, on another worker
   where the scheduler so decides, and after a worker dies); frames that fail after
   that are reported, and a resumed run renders them again.
"""

from __future__ import annotations

import io
import logging
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import RunError

if TYPE_CHECKING:
    from ..runtime import Shader

RETRIES = 2
_JOBS: dict[str, Shader] = {}  # in each worker process: job key -> loaded Shader


class ClusterError(RunError):
    """A cluster that cannot render the job: one line naming the worker and the problem."""


@dataclass(frozen=True)
class Job:
    """What a worker needs to load the shader: plain values, so it pickles small."""

    shader: str
    datasets: tuple[tuple[str, str], ...]
    arch: str
    skip: bool
    threads: int | None
    #: each worker's device memory budget for the datasets (frames on demand), bytes
    max_memory: int | None = None

    @property
    def key(self) -> str:
        return repr(asdict(self))


def _loaded(job: Job):
    shader = _JOBS.get(job.key)
    if shader is None:
        from ..runtime import init_taichi, load

        init_taichi(job.arch, threads=job.threads)
        for old in list(_JOBS):  # one job at a time per worker: free the last one's fields
            _JOBS.pop(old).close()
        shader = load(job.shader, arch=job.arch, datasets=dict(job.datasets), skip=job.skip,
                      max_memory=job.max_memory)
        _JOBS[job.key] = shader
    return shader


def _missing_paths(paths: list[str]) -> list[str]:
    return [p for p in paths if not os.access(p, os.R_OK)]


def _setup(job: Job, params: dict) -> str:
    shader = _loaded(job)
    shader.param_values(params)
    shader.render(1, 1)  # compile now, not in the first frame
    return "ok"


def _frame(job: Job, spec_fields: dict, i: int) -> tuple[int, bytes]:
    from ..frames import encode_image
    from .spec import render_frame

    spec = _spec(spec_fields)
    return i, encode_image(render_frame(_loaded(job), spec, i), spec.frame_suffix)


def _tile(job: Job, render: dict, top: int, bottom: int) -> tuple[int, bytes]:
    rgba = _loaded(job).render(**render, rows=(top, bottom)).rgba
    buffer = io.BytesIO()
    np.save(buffer, rgba)
    return top, buffer.getvalue()


def _spec(fields: dict):
    from .camera_path import CameraPath
    from .spec import MovieSpec

    camera = fields["camera"]
    return MovieSpec(**{**fields, "shader": Path(fields["shader"]),
                        "output": Path(fields["output"]),
                        "camera": CameraPath(**{**camera, "keyframes": tuple(
                            (t, tuple(v)) for t, v in camera["keyframes"])})})


class Cluster:
    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        from distributed import Client, LocalCluster

        self.local = None
        self.threads = None
        if scheduler:
            import dask

            # how long to wait for the scheduler: Dask's connect timeout (30 s by default;
            # DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT or dask.config to change it)
            timeout = dask.config.get("distributed.comm.timeouts.connect")
            try:
                self.client = Client(scheduler, timeout=timeout)
            except (OSError, TimeoutError) as err:
                raise ClusterError(f"no Dask scheduler answers at {scheduler} "
                                   f"({err})") from None
        else:
            count = int(workers or 1)
            self.threads = max(1, (os.cpu_count() or 1) // count)
            self.local = LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                                      dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.local)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        self.client.close()
        if self.local is not None:
            self.local.close()

    def job(self, shader: Path, datasets: dict, arch: str, skip: bool,
            max_memory: int | None = None) -> Job:
        return Job(str(Path(shader).resolve()),
                   tuple(sorted((k, str(Path(v).resolve())) for k, v in datasets.items())),
                   arch, skip, self.threads, max_memory)

    def prepare(self, job: Job, paths: list[Path], params: dict) -> None:
        """Steps 1 and 2 of the module docstring, on every worker."""
        wanted = [str(Path(p).resolve()) for p in [Path(job.shader), *paths]]
        for worker, missing in sorted(self.client.run(_missing_paths, wanted).items()):
            if missing:
                raise ClusterError(f"Dask worker {worker} cannot read "
                                   f"{missing[0]} (workers must see the shader and the data "
                                   "at the same paths)")
        results = self.client.run(_setup, job, params, on_error="return")
        for worker, outcome in sorted(results.items()):
            if isinstance(outcome, BaseException):
                raise ClusterError(f"Dask worker {worker} cannot load the "
                                   f"shader: {str(outcome).strip()}")

    def start(self, spec) -> Job:
        """The movie's job, loaded on every worker (steps 1 and 2)."""
        from .spec import data_paths

        job = self.job(spec.shader, spec.datasets, spec.arch, spec.skip, spec.max_memory)
        self.prepare(job, list(data_paths(spec).values()), spec.params)
        return job

    def frames(self, spec, job: Job, indices: list[int], stop):
        """Yield (index, bytes or None, error or None) as frames finish (any order)."""
        from distributed import as_completed

        fields = asdict(spec)
        fields.update(shader=str(spec.shader), output=str(spec.output),
                      camera={**spec.camera.describe()})
        futures = {self.client.submit(_frame, job, fields, i, pure=False, retries=RETRIES): i
                   for i in indices}
        pending = as_completed(futures)
        for future in pending:
            if stop.signum:
                for other in futures:
                    other.cancel()
                return
            i = futures[future]
            try:
                index, data = future.result()
            except Exception as err:  # noqa: BLE001 - reported per frame, after the retries
                yield i, None, f"{type(err).__name__}: {err}"
                continue
            yield index, data, None

    def tiles(self, shader: Path, datasets: dict, arch: str, skip: bool, render: dict,
              bands: list[tuple[int, int]], params_check: dict, data: list[Path],
              max_memory: int | None = None):
        """Render row bands of one image on the cluster; yield (top, rgba band)."""
        from distributed import as_completed

        job = self.job(shader, datasets, arch, skip, max_memory)
        self.prepare(job, data, params_check)
        futures = [self.client.submit(_tile, job, render, top, bottom, pure=False,
                                      retries=RETRIES) for top, bottom in bands]
        for future in as_completed(futures):
            top, data_bytes = future.result()
            yield top, np.load(io.BytesIO(data_bytes))
