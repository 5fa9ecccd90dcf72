"""Shadie-Ti: Python-syntax volume shaders, type-checked and run as Taichi kernels.

    import shadie_ti
    shader = shadie_ti.load("mip.py", arch="cpu")
    frame = shader.render(width=512, height=512, yaw=30, params={"thr": 150})

Importing the package is cheap: it does not import Taichi (or NumPy), so
`shadie check` starts fast. The renderer is imported on first use of `load`.
"""

from .version import __version__

__all__ = ["__version__", "compile_source", "dvh", "load", "volume"]


def load(path, arch="cpu", datasets=None, skip=True, count_samples=False, max_memory=None,
         reuse=None, quick=False):
    """Compile the shader at `path` and bind its datasets; see `shadie_ti.runtime.load`."""
    from .runtime import load as _load

    return _load(path, arch=arch, datasets=datasets, skip=skip, count_samples=count_samples,
                 max_memory=max_memory, reuse=reuse, quick=quick)


def compile_source(text, name="shader.py", arch="cpu", datasets=None, skip=True,
                   count_samples=False, folder=None, max_memory=None, quick=False):
    """A shader from its text, named `name` in diagnostics, relative dataset paths from
    `folder` (default: the current folder); see `shadie_ti.runtime.compile_source`."""
    from .runtime import compile_source as _compile_source

    return _compile_source(text, name=name, arch=arch, datasets=datasets, skip=skip,
                           count_samples=count_samples, folder=folder,
                           max_memory=max_memory, quick=quick)


def volume(array, spacing=None, origin=None, affine=None):
    """A NumPy array with geometry, for `load(datasets=...)` and `Shader.set_data`: spacing
    and origin (mm), or a 4x4 index -> patient (LPS, mm) affine; see
    `shadie_ti.volumes4d.memory.volume`."""
    from .volumes4d.memory import volume as _volume

    return _volume(array, spacing=spacing, origin=origin, affine=affine)


def dvh(dose, structures=None, roi=None, **options):
    """Dose-volume histograms of the ROIs of `structures` (an RT Structure Set; found in an
    export folder when not given) under `dose` (an RT Dose, an export folder, a dose per
    phase); see `shadie_ti.dose_volume.evaluate.dvh` for the options."""
    from .dose_volume import dvh as _dvh

    return _dvh(dose, structures, roi, **options)
