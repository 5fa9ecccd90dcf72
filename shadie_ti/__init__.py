"""Shadie-Ti: Python-syntax volume shaders, type-checked and run as Taichi kernels.

Importing the package is cheap: it does not import Taichi, so `shadie check`
starts fast. The renderer is imported on first use.
"""

__version__ = "0.1.0"
