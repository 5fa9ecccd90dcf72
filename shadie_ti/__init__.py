"""Shadie-Ti: Python-syntax volume shaders, type-checked and run as Taichi kernels.

    import shadie_ti
    shader = shadie_ti.load("mip.py", arch="cpu")
    frame = shader.render(width=512, height=512, yaw=30, params={"thr": 150})

Importing the package is cheap: it does not import Taichi (or NumPy), so
`shadie check` starts fast. The renderer is imported on first use of `load`.
"""

__version__ = "0.1.0"

__all__ = ["__version__", "load"]


def load(path, arch="cpu", datasets=None, skip=True, count_samples=False):
    """Compile the shader at `path` and bind its datasets; see `shadie_ti.runtime.load`."""
    from .runtime import load as _load

    return _load(path, arch=arch, datasets=datasets, skip=skip, count_samples=count_samples)
