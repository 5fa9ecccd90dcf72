"""A shader's data on the device: the datasets read and placed, uploaded into arrays
(`to_taichi.fields.GpuDataset`: values, brick tables, constants), the frames on demand
and the device memory they may take, and new data in place of old (`Binding.set_data`).

`runtime.Shader` renders with a `Binding`; a change to how data reach the device, are
shared between shaders or are replaced goes here. Names the datasets by the module
table's entries (`to_taichi.module_table`), never by the order of a call.
"""

from __future__ import annotations

import os
import re
import weakref
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from .errors import ShaderRuntimeError
from .params import Param, ParamValue
from .side_read import Job, SideRead
from .to_taichi.module_table import DatasetEntry, ModuleTable
from .transfer import TransferFunction
from .volumes4d import read_dataset
from .volumes4d.dataset import Dataset, DataWarning, Options, grid_text
from .volumes4d.placement import Scene, place

#: `load(datasets=...)`: values by dataset name, or a function of each declaration giving
#: its value (None: the declared file)
Given = Mapping[str, object] | Callable[[DatasetEntry], object]
#: `load(reuse=...)`: a dataset read before from this file with this declaration, or None
Reuse = Callable[[Path, DatasetEntry], "Dataset | None"]


class Binding:
    """The datasets of one shader on the device, by name (`context.datasets`), and what
    its kernels take beside them (`context`: uniforms, camera, counters)."""

    def __init__(self, path: Path, table: ModuleTable, datasets: dict[str, Dataset],
                 scene: Scene, arch: str, max_memory: int | None, float_slots: int,
                 int_slots: int, later: Sequence[str] = (), quick: bool = False):
        """`later`: the volumes whose values `arrive` puts in (read aside while the kernel
        compiles, `side_read`); the others are uploaded here. `quick`: the kernel that
        takes them reads a 4D dataset's frames in a loop (`load(..., quick=True)`)."""
        from .to_taichi.fields import Context, DeviceArrays

        self.path = path
        self.table = table
        self.datasets = datasets
        self.scene = scene
        #: the readers' and the upload's warnings
        self.warnings: list = []
        #: the volumes whose values were read in a second process while the kernel
        #: compiled (`side_read`: a first load)
        self.read_aside: tuple[str, ...] = ()
        #: the dataset files given to `load` in place of the declared ones (a movie's spec)
        self.overrides: dict[str, Path] = {}
        #: every dataset file read, resolved (`Shader.data_paths`)
        self.files: dict[str, Path] = {}
        #: frames on demand: the device slots of each 4D dataset that keeps only the frames
        #: a render reads on the device (docs/data.md)
        self.on_demand = frames_on_demand(path, table, datasets, arch, max_memory)
        self._frame_sites = {name: table.frames_known[name] for name in self.on_demand}
        #: the frames the last render read, per dataset with frames on demand
        self.shown: dict[str, set[int]] = {}
        if datasets:
            largest = max(datasets, key=lambda name: datasets[name].values.nbytes)
            check_device_memory(largest, str(path), device_bytes(datasets, self.on_demand),
                                arch)
        self._float_values = np.zeros(max(float_slots, 1), np.float32)
        self._int_values = np.zeros(max(int_slots, 1), np.int32)
        self._arrays: DeviceArrays | None = DeviceArrays()
        gpu: dict = {}
        try:
            for decl in table.datasets:
                # a volume's values stream from its file into its array here (or arrive
                # later), unless a shader alive shares them
                gpu[decl.name] = uploaded(decl, datasets[decl.name], scene,
                                          slots=self.on_demand.get(decl.name, 0),
                                          later=decl.name in later)
                gpu[decl.name].users += 1
        except BaseException:
            for made in gpu.values():
                made.release()
            raise
        self._gpu = gpu
        self.warnings = self._upload_warnings()
        wanted = sum(len(slots) for slots in table.frames_known.values())
        try:
            self.context = Context(gpu, float_slots, int_slots, self._arrays, table.datasets,
                                   wanted, quick)
        except ValueError as err:
            for made in gpu.values():
                made.release()
            raise ShaderRuntimeError(f"{path}: error: {err}") from None

    def _upload_warnings(self) -> list:
        """What the uploads found to say, in the order of the declarations."""
        return [DataWarning(text) for gpu in self._gpu.values() for text in gpu.warnings]

    def arrive(self, side: SideRead | None) -> None:
        """The values of the volumes made to wait (`later`), in the order of the
        declarations: read aside by `side` where it has them, else here."""
        aside = []
        for name, gpu in self._gpu.items():
            if gpu.waiting:
                values = side.take(name) if side is not None else None
                gpu.arrive(values)
                if values is not None:
                    aside.append(name)
        self.read_aside = tuple(aside)
        self.warnings = self._upload_warnings()

    @property
    def closed(self) -> bool:
        return self._arrays is None

    def close(self) -> None:
        """Free the arrays (a dataset's unless another shader alive shares it)."""
        arrays, self._arrays = self._arrays, None
        if arrays is not None:
            arrays.destroy()
            for view in self.context.datasets.values():
                view.target.release()

    def set_data(self, name: str, value: object) -> None:
        """Dataset `name` from `value` (what `load(datasets=...)` takes), on the same grid
        and at the same place in the scene, into new arrays that this shader's kernels
        take from their next launch (`fields.DatasetView`): no kernel is rebuilt, and
        another shader sharing the old arrays keeps them. A ValueError says what
        differs."""
        from .to_taichi.fields import GpuDataset

        declared = {d.name: d for d in self.table.datasets}
        if name not in declared:
            raise ValueError(f"{self.path.name} declares no dataset {name!r} (it declares: "
                             f"{', '.join(declared) or 'none'})")
        decl = declared[name]
        if decl.kind == "tf_param":
            raise ValueError(f"set_data: '{name}' is a transfer function: give its points "
                             f"as a parameter, render(params={{'{name}': ...}})")
        if name in self.on_demand:
            raise ValueError(f"set_data: dataset '{name}' keeps its frames on demand "
                             f"(max_memory): load the shader again with the new data")
        if isinstance(value, (str, os.PathLike)):
            new = read_dataset(Path(value), decl.kind, decl.options)
        else:
            new = dataset_value(value, decl)
        old = self.datasets[name]
        if (new.values.shape, new.frames, new.rgba) != (old.values.shape, old.frames,
                                                          old.rgba):
            raise ValueError(f"set_data: dataset '{name}' is {grid_text(old)}, the new data "
                             f"{grid_text(new)}; a new shape needs a new shader: "
                             f"shadie_ti.load(..., datasets={{'{name}': ...}})")
        if new.values.dtype != old.values.dtype:
            raise ValueError(f"set_data: dataset '{name}' holds {old.values.dtype}, the new "
                             f"data {new.values.dtype}")
        datasets = dict(self.datasets)
        datasets[name] = new
        scene = place(datasets)
        views = self.context.datasets
        for other, data in datasets.items():
            if data.dims == 3 and float32_matrix(scene.to_voxel(other, data)) != \
                    views[other].to_voxel:
                moved = "it" if other == name else f"'{other}'"
                raise ValueError(
                    f"set_data: the new data of '{name}' has another geometry (spacing, "
                    f"origin or direction) and would move {moved} in the scene; give the old "
                    f"one (shadie_ti.volume(array, affine=shader.datasets['{name}'].affine)) or "
                    f"load the shader again")
        before = views[name].target
        # new arrays: a read that fails midway leaves the old data as they were
        after = GpuDataset(name, new, declared_options(decl),
                           scene.to_voxel(name, new) if new.dims == 3 else None, decl.tables)
        if after.compiled_facts() != before.compiled_facts(decl.tables):
            after.release()
            raise ValueError(f"set_data: the new data of '{name}' are laid out otherwise "
                             f"on the device; load the shader again")
        after.users = 1
        views[name].target = after
        before.release()
        self.context.rebind()
        self.datasets[name] = new
        self.scene = scene
        self.files.pop(name, None)
        self.overrides.pop(name, None)
        if isinstance(value, (str, os.PathLike)):
            from .volumes4d.registry import resolve_path

            self.overrides[name] = Path(value)
            self.files[name] = resolve_path(Path(value))

    def show_transfer(self, name: str, tf: TransferFunction) -> bool:
        """Transfer function `name` as `tf` from the next launch: its table into new
        arrays of the same layout (`fields.DatasetView`), no kernel rebuilt; False when
        it is shown already."""
        from .to_taichi.fields import GpuDataset

        if self.datasets[name].metadata.get("transfer_function") == tf:
            return False
        view = self.context.datasets[name]
        data = transfer_dataset(tf, self.datasets[name].source)
        after = GpuDataset(name, data, Options(), None, ())
        assert after.compiled_facts() == view.target.compiled_facts()
        after.users = 1
        before, view.target = view.target, after
        before.release()
        self.context.rebind()
        self.datasets[name] = data
        return True

    def write_uniforms(self, time: float, values: Sequence[tuple[Param, ParamValue]]) -> None:
        """T and each parameter's value (checked) into the uniform arrays, at the slots
        the module table gives."""
        self._float_values[0] = time
        for p, value in values:
            if p.field == "_u":
                self._float_values[p.slot:p.slot + p.size] = value
            else:  # the int uniforms hold int and bool parameters, never a vector
                assert not isinstance(value, tuple)
                self._int_values[p.slot] = int(value)
        self.context.uniforms.from_numpy(self._float_values)
        self.context.int_uniforms.from_numpy(self._int_values)

    # ------------------------------------------------------------ frames on demand

    def frames_shown(self) -> dict[str, float]:
        """For each 4D dataset whose frame was the same for every sample of the render
        (one that depends on T and parameters only): that frame, in [0, frames)."""
        values = self.context.frames.to_numpy()
        return {name: float(values[i]) for i, name in enumerate(self.datasets)
                if self.datasets[name].frames and np.isfinite(values[i])}

    def frames_wanted(self) -> None:
        """Frames on demand: the frames a render with the uniforms just written reads, into
        their datasets' slots."""
        if not self.on_demand:
            return
        self.shown = self.frames_read()
        for name, frames in self.shown.items():
            self.context.datasets[name].ensure(frames)

    def prefetch(self) -> int:
        """Frames on demand: the frames a render with the uniforms just written reads,
        into slots the last render's frames do not hold (a dataset without enough of them
        is left as it is); how many were uploaded."""
        if not self.on_demand or self.closed:
            return 0
        datasets = self.context.datasets
        return sum(datasets[name].ensure(frames, keep=self.shown.get(name, set()))
                   for name, frames in self.frames_read().items()
                   if len(frames | self.shown.get(name, set())) <= datasets[name].slots)

    def frames_read(self) -> dict[str, set[int]]:
        """Per dataset with frames on demand, the frames a render with the uniforms just
        written reads (the probe kernel computes them)."""
        assert self.context.probe is not None  # build() sets it where frames are known
        self.context.probe(*self.context.arrays)
        wanted = self.context.wanted.to_numpy().reshape(-1, 3)
        read: dict[str, set[int]] = {}
        for name, sites in self._frame_sites.items():
            frames: set[int] = set()
            for site in sites:
                f0, f1, w = wanted[site]
                frames |= {int(f0), int(f1)} if w != 0 else {int(f0)}
            read[name] = frames
        return read


def read_declared(path: Path, table: ModuleTable, given: Given | None,
                  folder: Path, record_paths: bool = False, reuse: Reuse | None = None
                  ) -> tuple[dict[str, Dataset], dict[str, Path], dict[str, Path]]:
    """Each declared dataset's header (the values stream in when a `Binding` is made):
    from `given[name]` where it names one (a path, relative to the caller's folder, or an
    object), else from the declared path relative to `folder`. With the paths read in
    place of the declared ones (all of them with `record_paths`), and every file read
    (resolved: `Shader.data_paths`). `reuse(file, entry)` may return a `Dataset` read
    before from that file (resolved) in place of reading it again (the viewer's reload)."""
    from .volumes4d.registry import reading_together

    if callable(given):  # a function of each declaration: its value, or None for the file
        given = {d.name: value for d in table.datasets if (value := given(d)) is not None}
    given = dict(given or {})
    declared = {d.name for d in table.datasets}
    unknown = sorted(set(given) - declared)
    if unknown:
        raise ValueError(f"{path.name} declares no dataset {', '.join(map(repr, unknown))} "
                         f"(it declares: {', '.join(sorted(declared)) or 'none'})")
    loaded: dict[str, Dataset] = {}
    paths: dict[str, Path] = {}
    files: dict[str, Path] = {}
    with reading_together():  # one planning export's headers read once for all its datasets
        for decl in table.datasets:
            _read_one(decl, given, folder, record_paths, reuse, loaded, paths, files)
    return loaded, paths, files


def _read_one(decl: DatasetEntry, given: dict, folder: Path, record_paths: bool,
              reuse: Reuse | None, loaded: dict[str, Dataset], paths: dict[str, Path],
              files: dict[str, Path]) -> None:
    """`read_declared` for one declaration, into its three dictionaries."""
    from .volumes4d.registry import resolve_path

    if decl.kind == "tf_param":  # its points: the declared source, or one given
        value = given.get(decl.name, decl.path)
        base = folder if decl.name not in given else None
        loaded[decl.name] = transfer_dataset(
            declared_transfer(decl.options, value, base),
            str(value) if isinstance(value, (str, os.PathLike)) else "")
        if isinstance(value, (str, os.PathLike)) and not is_preset(value):
            files[decl.name] = base / value if base is not None else Path(value)
        return
    if decl.name in given:
        value = given[decl.name]
        if not isinstance(value, (str, os.PathLike)):
            loaded[decl.name] = dataset_value(value, decl, stream=True)
            return
        where = Path(value)
    else:
        where = folder / decl.path
    files[decl.name] = resolve_path(where)
    found = reuse(files[decl.name], decl) if reuse is not None else None
    loaded[decl.name] = found if found is not None else read_dataset(
        where, decl.kind, decl.options, stream=True)
    if decl.name in given or record_paths:
        paths[decl.name] = where


def is_preset(value: object) -> bool:
    """Whether a transfer function's source names a preset (no file)."""
    from .transfer import PRESETS

    return isinstance(value, str) and value in PRESETS


def declared_options(decl: DatasetEntry) -> Options:
    """The reader's options of a declaration (a transfer function has none of its own)."""
    return Options() if decl.kind == "tf_param" else Options.from_declaration(decl.options)


def transfer_dataset(tf: TransferFunction, source: str = "") -> Dataset:
    """A transfer function as the 1D RGBA table its queries read (`transfer.py`)."""
    return Dataset(tf.table(), dims=1, rgba=True, source=source or "tf_param",
                   metadata={"domain": (tf.lo, tf.hi), "transfer_function": tf})


def declared_transfer(options: Mapping[str, object], value: object, folder: Path | None
                      ) -> TransferFunction:
    """The transfer function of a `tf_param` declaration (its `options`: lo, hi) from
    `value` (any source `transfer.transfer_function` takes; relative paths from
    `folder`)."""
    from .transfer import transfer_function

    lo, hi = float(options["lo"]), float(options["hi"])  # type: ignore[arg-type]
    return transfer_function(value, lo, hi, folder)


def dataset_value(value: object, decl: DatasetEntry, stream: bool = False) -> Dataset:
    """A dataset given as an object: a `Dataset` as it is, data in memory read as its
    file would be (`volumes4d.memory`; `stream`: left to stream into the array), anything
    else a one-line ValueError."""
    if isinstance(value, Dataset):
        return value
    from .volumes4d.memory import read_object

    return read_object(value, decl.kind, decl.options, f"dataset '{decl.name}'", stream)


def float32_matrix(matrix: np.ndarray) -> tuple:
    """A placement as `GpuDataset.to_voxel` holds it (float32 values as Python floats)."""
    return tuple(tuple(float(np.float32(v)) for v in row) for row in np.asarray(matrix))


#: datasets on the device, by what they were made from, while a shader uses them
#: (`uploaded`)
_UPLOADED: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def uploaded(decl: DatasetEntry, data: Dataset, scene: Scene, slots: int,
             later: bool = False):
    """The dataset on the device: the one a shader alive made from this very `Dataset`
    with the same declaration, placement and slots, and the brick tables this one needs
    among its own (the viewer's reload passes the `Dataset`s of the shader it replaces,
    with skipping or without: nothing is uploaded again), else a new one (`later`: a
    volume's values to `arrive` after the kernel compiles)."""
    from .to_taichi.fields import GpuDataset

    to_voxel = scene.to_voxel(decl.name, data) if data.dims == 3 else None
    key = (id(data), repr(sorted(decl.options.items())),
           None if to_voxel is None else float32_matrix(to_voxel), slots)
    found = _UPLOADED.get(key)
    # its brick tables may be more than these need (a kernel with empty-space skipping
    # made them, one without takes none): the kernels take the ones they need by footprint
    if found is not None and found.dataset is data and found.users > 0 \
            and set(decl.tables) <= set(found.tables):
        return found
    made = GpuDataset(decl.name, data, declared_options(decl), to_voxel,
                      decl.tables, slots=slots, later=later)
    _UPLOADED[key] = made
    return made


# ------------------------------------------------------------------ device memory

_SIZE_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def parse_size(text: int | str) -> int:
    """Bytes from 1000000, '512M', '1.5G', '2GiB' or '300MB' (binary units: a memory
    budget); a ValueError that says what is accepted otherwise."""
    if isinstance(text, int) and not isinstance(text, bool):
        if text <= 0:
            raise ValueError(f"a memory size must be positive, not {text}")
        return text
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([KMGT]?)(?:I?B)?\s*", str(text), re.I)
    if match is None or float(match.group(1)) <= 0:
        raise ValueError(f"not a memory size: {text!r} (give bytes, or a number with K, M, "
                         f"G or T: 512M, 1.5G)")
    return int(float(match.group(1)) * _SIZE_UNITS[match.group(2).upper()])


def volume_bytes(data: Dataset, frames: int | None = None) -> int:
    """Device bytes of a dataset's values: padded by `lib.PAD` for volumes, `frames` of
    them (all by default)."""
    itemsize = np.dtype(data.values.dtype).itemsize
    if data.dims != 3 or data.rgba:
        return int(np.prod(data.values.shape)) * (4 if data.rgba else itemsize)
    from .to_taichi.lib import PAD  # Taichi is loaded: this runs as a Binding is made

    frame = int(np.prod([n + 2 * PAD for n in data.grid_shape])) * itemsize
    return frame * (max(data.frames, 1) if frames is None else frames)


def device_bytes(datasets: Mapping[str, Dataset], on_demand: Mapping[str, int]) -> int:
    return sum(volume_bytes(d, on_demand.get(name)) for name, d in datasets.items())


def cuda_free_memory() -> int | None:
    """Free memory of the first CUDA GPU in bytes (from nvidia-smi), None if unknown."""
    import shutil
    import subprocess

    if shutil.which("nvidia-smi") is None:
        return None
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=memory.free",
                              "--format=csv,noheader,nounits"], capture_output=True, text=True,
                             timeout=10, check=True).stdout
        return int(out.split()[0]) * 2**20
    except (OSError, subprocess.SubprocessError, ValueError, IndexError):
        return None


def check_device_memory(name: str, source: str, total_bytes: int, arch: str,
                        free: int | None = None) -> None:
    """Before the arrays of a shader's datasets are allocated on a GPU: do they fit?"""
    from .volumes4d.dataset import DataError, format_bytes

    if arch != "cuda":
        return
    free = cuda_free_memory() if free is None else free
    if free is not None and total_bytes > free:
        raise DataError(f"{source}: error: the datasets need about {format_bytes(total_bytes)} "
                        f"on the GPU, but only {format_bytes(free)} is free "
                        f"(dtype='float16' on '{name}' keeps it in half the memory)")


def frames_on_demand(path: Path, table: ModuleTable, datasets: Mapping[str, Dataset],
                     arch: str, budget: int | None) -> dict[str, int]:
    """Which 4D datasets keep only the frames a render reads on the device, with how many
    slots: none while everything fits `budget` (by default, the GPU's free memory on
    CUDA); else the largest whose frames the compiler knows before a render
    (`frames_known`: a pair per query site), until it fits; then two pairs per site
    where the budget allows (`Shader.prefetch` fills the second). An error before
    anything is allocated when it cannot fit."""
    from .volumes4d.dataset import DataError, format_bytes

    if budget is None and arch == "cuda":
        budget = cuda_free_memory()
    if budget is None or not datasets:
        return {}
    chosen: dict[str, int] = {}
    known = table.frames_known
    candidates = sorted((name for name in known if datasets[name].frames
                         and datasets[name].dims == 3 and not datasets[name].rgba),
                        key=lambda name: -volume_bytes(datasets[name]))
    for name in candidates:
        if device_bytes(datasets, chosen) <= budget:
            break
        slots = min(2 * len(known[name]), datasets[name].frames)
        if slots < datasets[name].frames:
            chosen[name] = slots
    need = device_bytes(datasets, chosen)
    for name in chosen:  # room for the next pair too (`Shader.prefetch`) where it fits
        wider = {**chosen, name: min(4 * len(known[name]), datasets[name].frames - 1)}
        if wider[name] > chosen[name] and device_bytes(datasets, wider) <= budget:
            chosen, need = wider, device_bytes(datasets, wider)
    if need > budget:
        resident = [name for name, d in datasets.items() if d.frames and name not in chosen]
        why = (f"; {', '.join(map(repr, resident))} must keep every frame: a query reads a "
               f"frame that depends on more than T and parameters" if resident else "")
        raise DataError(f"{path}: error: the datasets need {format_bytes(need)} on the device"
                        f"{' with frames on demand' if chosen else ''}, more than the "
                        f"{format_bytes(budget)} allowed (--max-memory){why}")
    return chosen


# ------------------------------------------------------------------ read aside

def side_read_jobs(table: ModuleTable, datasets: Mapping[str, Dataset],
                   on_demand: Mapping[str, int]) -> dict[str, Job]:
    """The volumes a first load may read aside while its kernel compiles (`side_read`):
    3D and 4D values still to be read from a file (not RGBA), every frame on the device,
    laid out as `fields.GpuDataset` lays them out, within the host copy's size."""
    from .to_taichi.arguments import table_footprints
    from .to_taichi.fields import HOST_COPY_VOXELS, padded_layout
    from .volumes4d.dataset import is_source

    jobs = {}
    for decl in table.datasets:
        data = datasets[decl.name]
        if decl.kind not in ("data3d", "data4d") or data.dims != 3 or data.rgba \
                or not is_source(data.values) or on_demand.get(decl.name):
            continue
        strides, frame_stride = padded_layout(data.grid_shape)
        if frame_stride * max(data.frames, 1) > HOST_COPY_VOXELS:
            continue
        nx, ny, nz = (int(n) for n in data.grid_shape)
        jobs[decl.name] = Job(data.values, (nx, ny, nz), data.frames, frame_stride, strides,
                              np.dtype(data.values.dtype),
                              bool(declared_options(decl).prefilter),
                              tuple(table_footprints(decl.tables)))
    return jobs
