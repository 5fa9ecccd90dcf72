"""Loading a shader for the viewer, in its own process or in a render process
(`workers.py`): datasets whose files have not changed are reused, and the histogram the
transfer-function editor shows is read from the device once per array.
"""

from __future__ import annotations

from pathlib import Path

from ..volumes4d.files import signature
from .transfer_editor import histogram

#: a loader's datasets kept for the next load: per (file, kind, options), the file's
#: signature when it was read and the `Dataset`
DataCache = dict[tuple, tuple[tuple, object]]


def load_reusing(path: Path, cache: DataCache, *, arch: str, datasets: dict[str, str],
                 max_memory: int | None, warm: bool = True, skip: bool = True,
                 quick: bool = False):
    """Compile and load the shader at `path`, reusing the datasets of `cache` whose files
    have not changed (and, while the shader they came from is alive, their arrays on the
    device: nothing is uploaded again), and with `warm` make its kernel ready
    (`Shader.warm_up`: a Taichi error shows here, not later). The loader names each file
    as it reads the declarations (`load(reuse=...)`): the front end runs once. `cache`
    keeps what this load read, and only that. `skip=False`: without empty-space skipping
    (`shadie_ti.load`), and `quick=True`: a 4D query's frames in a loop, kernels that
    compile sooner (the viewer's first, swapped for the full one)."""
    import shadie_ti

    seen: dict[str, tuple[tuple, tuple]] = {}

    def reuse(where: Path, decl) -> object | None:
        key = (str(where), decl.kind, repr(sorted(decl.options.items())))
        seen[decl.name] = (key, signature(where))
        cached = cache.get(key)
        return cached[1] if cached is not None and cached[0] == seen[decl.name][1] else None

    shader = shadie_ti.load(path, arch=arch, datasets=dict(datasets), max_memory=max_memory,
                            reuse=reuse, skip=skip, quick=quick)
    kept = {key: (sig, shader.datasets[name]) for name, (key, sig) in seen.items()}
    cache.clear()
    cache.update(kept)
    if warm:
        shader.warm_up()
    return shader


class Counts:
    """The histogram of a shader's first scalar 3D volume over a range, kept per device
    array and range: a reload that shares the data (the same `GpuDataset`) copies
    nothing back."""

    def __init__(self):
        self._kept: tuple[tuple, list[int] | None] = ((), None)

    def __call__(self, shader, lo: float, hi: float) -> list[int] | None:
        for data_name, data in shader.datasets.items():
            if data.dims == 3 and not data.rgba:
                target = shader.context.datasets[data_name].target
                key = (target, lo, hi)  # the object, not its id: ids are reused
                if self._kept[0] != key:
                    self._kept = (key, histogram(target.stored(), lo, hi))
                return self._kept[1]
        return None
