"""Reading 1D-4D data and placing it in the scene (docs/rendering.md, docs/data.md).

`read_dataset(path, kind, options)` picks a reader from the ordered registry
(`registry.READERS`), each with a cheap `sniff`, and returns one `Dataset`;
`placement.place` maps every dataset into the scene cube. Nothing here knows
of shaders or of Taichi.
"""

from .dataset import DataError, Dataset
from .registry import READERS, read_dataset

__all__ = ["DataError", "Dataset", "READERS", "read_dataset"]
