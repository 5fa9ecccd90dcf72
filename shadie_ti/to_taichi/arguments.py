"""The arrays a shader's kernels take as arguments, in the order they take them.

A generated module's kernels (`_s_render`, `_s_probe`) take every device array of the
shader as a parameter (fields.py says why: no SNode trees). The code generator writes
the parameters from `kernel_arrays(table.datasets)`, and `fields.Context.arrays`
hands the arrays over in the same order: one list for both. No Taichi here (the code
generator imports it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .module_table import DatasetEntry

#: voxels a query reads below and above its base voxel (floor of the coordinate), per
#: method: the footprint a brick's range must cover (nearest rounds up at most one)
FOOTPRINTS = {"nearest": (0, 1), "linear": (0, 1), "cubic": (-1, 2)}
#: the arrays a Taichi kernel takes beside its image (`Kernel.launch_kernel`: 64 arguments)
MAX_KERNEL_ARRAYS = 63

#: the arrays every kernel of a shader takes first, as (parameter, `Context` attribute)
CONTEXT_ARRAYS = (("_k_uniforms", "uniforms"), ("_k_int_uniforms", "int_uniforms"),
                  ("_k_camera", "camera"), ("_k_counters", "counters"),
                  ("_k_frames", "frames"), ("_k_wanted", "wanted"))


def kernel_arrays(declarations: Sequence[DatasetEntry]) -> list[tuple[str, str, str, int]]:
    """The device arrays a shader's kernels take, in order: (parameter name, what, dataset
    name, footprint index), `what` being a `Context` attribute (the dataset name empty), or
    'values', 'constants' (the outside value and the whole range: `GpuDataset.constants`),
    'slots' (4D: the slot of each frame, frames on demand), 'bricks' or
    'macro' (a brick table of the dataset's `footprint`-th footprint). The code generator
    writes the kernel's parameters from it, `Context.arrays` hands the arrays over in it:
    one list for both, from the module table's `datasets` (`module_table.ModuleTable`)."""
    arrays = [(parameter, what, "", 0) for parameter, what in CONTEXT_ARRAYS]
    for index, decl in enumerate(declarations):
        name = decl.name
        arrays.append((f"_k{index}_values", "values", name, 0))
        arrays.append((f"_k{index}_constants", "constants", name, 0))
        if decl.kind == "data4d":
            arrays.append((f"_k{index}_slots", "slots", name, 0))
        for j, _ in enumerate(table_footprints(decl.tables)):
            arrays.append((f"_k{index}_bricks{j}", "bricks", name, j))
            arrays.append((f"_k{index}_macro{j}", "macro", name, j))
    return arrays


def table_footprints(methods) -> list[tuple[int, int]]:
    """The distinct footprints of a dataset's brick tables, in the order of its methods:
    methods of one footprint (nearest, linear) share a table."""
    found: list[tuple[int, int]] = []
    for method in methods:
        if FOOTPRINTS[method] not in found:
            found.append(FOOTPRINTS[method])
    return found
