"""The Python API: `load(path) -> Shader`, `Shader.render(...) -> Frame`.

    shader = shadie_ti.load("mip.py", arch="cpu")        # compile once
    frame = shader.render(512, 512, yaw=30, params={"thr": 150})   # no recompile
    frame.rgba        # float32 (H, W, 4), row 0 at the top, unclamped
    frame.save("mip.png")

`load` runs the front end, emits the Taichi module into the cache (or takes a
hand-written `*.ti.py` module as it is), reads and places the datasets, builds
the kernel. `render` writes the uniforms (time, parameters, camera) and launches;
it never rebuilds a kernel, which `compile_count` lets tests check.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .camera import (
    DEFAULT_DISTANCE,
    DEFAULT_FOV,
    camera_values,
    framing_distance,
)
from .errors import RunError
from .frames import Frame
from .params import Param, ParamValue, checked_value
from .pieces import PIECE_SECONDS, PROBE_SECONDS, PieceSizer, centre_blocks, pieces
from .pipeline import compile as compile_shader
from .volumes4d import read_dataset
from .volumes4d.dataset import Dataset, DataWarning, Options, grid_text
from .volumes4d.placement import Scene, place

ARCHS = ("cpu", "cuda", "vulkan", "auto")
class Stopped(Exception):
    """`Shader.render_in_pieces` was asked to stop between two bands."""


class ShaderRuntimeError(RunError):
    """A shader that checked but could not be built or run: one line for the user."""


#: a parameter's value: a number, a boolean, or a vector's components
_taichi_arch: str | None = None


def init_taichi(arch: str = "cpu", threads: int | None = None) -> str:
    """Initialise Taichi once per process; the arch it got ('cpu', 'cuda', 'vulkan').
    `threads` caps the CPU threads of a kernel (Dask workers sharing a machine). When
    the caller has initialised Taichi already, its runtime is used as it is (same arch),
    never reset: the caller's fields live on (`_adopt_callers_runtime`)."""
    global _taichi_arch
    if arch not in ARCHS:
        raise ValueError(f"arch must be one of {', '.join(ARCHS)}, not {arch!r}")
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")  # keep stdout for the user
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")  # no request to the network
    import taichi as ti

    from .to_taichi.frontend_speedups import install

    install()  # Taichi's front end without three of its costs (frontend_speedups.py)
    if _taichi_arch is None and ti.lang.impl.get_runtime().prog is not None:
        _taichi_arch = _adopt_callers_runtime(ti, arch)
    if _taichi_arch is not None:
        if arch not in ("auto", _taichi_arch):
            raise ShaderRuntimeError(
                f"Taichi already runs on {_taichi_arch} in this process; it cannot switch to "
                f"{arch} (start a new process, or load every shader with the same arch)")
        return _taichi_arch
    wanted = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "auto": ti.gpu}[arch]
    options = {"cpu_max_num_threads": threads} if threads else {}
    if not os.environ.get("TI_ADVANCED_OPTIMIZATION"):
        # Taichi's advanced optimisations off: kernels compile in a third to a half of the
        # time and render as fast on the CPU (docs/compiled.md, measured); the variable
        # TI_ADVANCED_OPTIMIZATION=1 turns them on
        options["advanced_optimization"] = False
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # "[Taichi] Starting on arch=..."
            # fast_math off: IEEE arithmetic, so NaN tests and the interval bounds of
            # empty-space skipping hold (it made no measurable difference to speed)
            ti.init(arch=wanted, default_fp=ti.f32, default_ip=ti.i32, offline_cache=True,
                    log_level=ti.WARN, enable_fallback=arch == "auto", fast_math=False,
                    **options)
    except Exception as err:
        raise ShaderRuntimeError(f"error: arch {arch} is not available here ({err})") from None
    got = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    got = {"x64": "cpu", "arm64": "cpu"}.get(got, got)
    if arch not in ("auto", got):
        raise ShaderRuntimeError(f"arch {arch} is not available here (Taichi fell back to {got})")
    _taichi_arch = got
    return got


def _adopt_callers_runtime(ti, arch: str) -> str:
    """The caller called `ti.init` before us: use its runtime (initialising again would
    free every field it made), if it runs on the arch asked for. Its settings stay; the
    ones our kernels are exact under (float32, int32, IEEE arithmetic) are checked and a
    difference is a warning, since the images may then differ slightly."""
    import warnings

    cfg = ti.lang.impl.current_cfg()
    got = str(cfg.arch).split(".")[-1]
    got = {"x64": "cpu", "arm64": "cpu"}.get(got, got)
    if arch not in ("auto", got):
        raise ShaderRuntimeError(
            f"error: Taichi was initialised in this process for {got} (ti.init), and "
            f"arch={arch} would initialise it again, freeing the fields already made: load "
            f"with arch={got!r}, or call ti.init(arch=ti.{arch}) instead")
    differences = []
    if cfg.fast_math:
        differences.append("fast_math=True (NaN tests and the bounds of empty-space "
                           "skipping assume IEEE arithmetic: ti.init(..., fast_math=False))")
    if cfg.default_fp != ti.f32 or cfg.default_ip != ti.i32:
        differences.append(f"default_fp={cfg.default_fp}, default_ip={cfg.default_ip} "
                           "(shaders compute in float32 and int32)")
    if differences:
        warnings.warn("shadie_ti uses the Taichi runtime this process initialised, with "
                      + "; ".join(differences), RuntimeWarning, stacklevel=4)
    return got


class Shader:
    """A compiled shader bound to its data: render it as often as you like."""

    def __init__(self, path: Path, module, datasets: dict[str, Dataset], scene: Scene,
                 arch: str, warnings: list | None = None, counts_samples: bool = False,
                 max_memory: int | None = None):
        from .to_taichi.fields import Context, DeviceArrays

        self.path = path
        #: what messages and `_repr_html_` call the shader: its path, or the `name` given to
        #: `compile_source`
        self.name = str(path)
        self.module = module
        self.arch = arch
        #: kernels built before `set_data` had to build a new one (`compile_count`)
        self._earlier_compiles = 0
        self.scene = scene
        self.warnings = warnings or []
        #: renders report samples evaluated and skipped (`load(..., count_samples=True)`)
        self.counts_samples = counts_samples
        table = module.SHADIE
        #: lines of the march loops that skip empty space (docs/compiled.md)
        self.skipping: list[int] = list(table.get("skipping", ()))
        #: whether the shader reads T (the viewer offers play and a time slider)
        self.uses_time = bool(table.get("time", True))
        self.result_type = table["result"]
        self.params: dict[str, Param] = {
            p["name"]: Param(p["name"], p["kind"], p["type"],
                             tuple(p["default"]) if isinstance(p["default"], list)
                             else p["default"], p["min"], p["max"], p["key"], p["field"],
                             p["slot"]) for p in table["params"]}
        self.datasets = datasets
        gpu = {}
        #: frames on demand: the device slots of each 4D dataset that keeps only the frames
        #: a render reads on the device (docs/data.md), and where its probe writes them
        self.on_demand = _frames_on_demand(path, table, datasets, arch, max_memory)
        self._frame_sites = {name: table["frames_known"][name] for name in self.on_demand}
        #: the frames the last render read, per dataset with frames on demand
        self._shown: dict[str, set[int]] = {}
        if datasets:
            from .volumes4d.dataset import check_device_memory

            largest = max(datasets, key=lambda name: datasets[name].values.nbytes)
            check_device_memory(largest, str(path), _device_bytes(datasets, self.on_demand),
                                arch)
        self._fields: DeviceArrays | None = DeviceArrays()
        #: the dataset paths given to `load` in place of the declared ones (`_bind`)
        self.dataset_overrides: dict[str, Path] = {}
        try:
            for decl in table["datasets"]:
                name = decl["name"]
                data = datasets[name]
                # a volume's values stream from its file into its array here, unless a
                # shader alive shares them
                gpu[name] = _uploaded(name, data, decl, scene,
                                      slots=self.on_demand.get(name, 0))
                gpu[name].users += 1
                self.warnings += [DataWarning(text) for text in gpu[name].warnings]
        except BaseException:
            for made in gpu.values():
                made.release()
            raise
        floats = 1 + sum(p.size for p in self.params.values() if p.field == "_u")
        ints = sum(1 for p in self.params.values() if p.field == "_i")
        wanted = sum(len(slots) for slots in table.get("frames_known", {}).values())
        try:
            self.context = Context(gpu, floats, ints, self._fields, table["datasets"], wanted)
        except ValueError as err:
            for made in gpu.values():
                made.release()
            raise ShaderRuntimeError(f"{path}: error: {err}") from None
        #: launches of the render kernel so far (tests count them: pieces, warm-ups)
        self.launches = 0
        #: whether the kernel is compiled and ready (`warm_up`)
        self._ready = False
        #: the Taichi kernels made for this shader's kernel so far (`compile_count`)
        self._built: list = []
        self._float_values = np.zeros(max(floats, 1), np.float32)
        self._int_values = np.zeros(max(ints, 1), np.int32)
        try:
            self.kernel = module.build(self.context)
        except Exception as err:  # a hand-written module's own mistake
            raise ShaderRuntimeError(f"{path}: error: build() failed: {err}") from err

    def close(self) -> None:
        """Free the shader's arrays (its data on the device, unless another shader alive
        shares it); it cannot render after this. Also done when the shader is
        garbage-collected. No other shader's kernel is affected."""
        fields, self._fields = getattr(self, "_fields", None), None
        if fields is not None:
            fields.destroy()
            for made in self.context.datasets.values():
                made.release()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - Taichi may be gone at interpreter exit
            pass

    @property
    def compile_count(self) -> int:
        """How many times a Taichi kernel was built for this shader (cache loads included):
        each kernel Taichi made for a launch counts once, so one made again (Taichi drops
        every compiled kernel of the process when an SNode tree is destroyed) counts."""
        self._note_built()
        return self._earlier_compiles + len(self._built)

    def _note_built(self) -> None:
        primal = getattr(self.kernel, "_primal", None)
        for made in (primal.compiled_kernels.values() if primal is not None else ()):
            if not any(made is seen for seen in self._built):
                self._built.append(made)

    def param_values(self, overrides: Mapping[str, object] | None = None
                     ) -> dict[str, ParamValue]:
        values = {name: p.default for name, p in self.params.items()}
        for name, value in (overrides or {}).items():
            if name not in self.params:
                known = ", ".join(self.params) or "none"
                raise ValueError(f"{self.path.name} has no parameter '{name}' "
                                 f"(its parameters: {known})")
            values[name] = checked_value(self.params[name], value)
        return values

    def set_data(self, name: str, value: object) -> bool:
        """Replace the values of dataset `name` without a new kernel where it can be done.

        `value` is anything `load(datasets=...)` takes: a path (relative to the current
        folder), a `Dataset`, a NumPy array, `shadie_ti.volume(...)`, a nibabel or
        SimpleITK image, pydicom datasets; it is read with the dataset's declared options.
        It must have the same shape (and frame count) and lie at the same place in the
        scene (the same geometry, or none where there was none): anything else is a
        ValueError, and a new `load` is the way. The values are copied into the existing
        fields, and what is made from them is made again: the padded copy, the brick
        tables of empty-space skipping, the cubic prefilter coefficients, the value range.

        Returns False when the kernel is kept (no recompile; renders equal a fresh `load`
        with the new data). Returns True when it had to be built again, because a value
        compiled into it changed: the `outside` value (by default the data's minimum), or,
        for a shader whose skipping reads the dataset's whole range, a range wider than
        the old one. The new kernel compiles on the next render (`compile_count` + 1).
        """
        if self._fields is None:
            raise ShaderRuntimeError(f"{Path(self.name).name}: the shader was closed")
        declarations = {d["name"]: d for d in self.module.SHADIE["datasets"]}
        if name not in declarations:
            raise ValueError(f"{Path(self.name).name} declares no dataset {name!r} (it "
                             f"declares: {', '.join(declarations) or 'none'})")
        decl = declarations[name]
        if name in self.on_demand:
            raise ValueError(f"set_data: dataset '{name}' keeps its frames on demand "
                             f"(max_memory): load the shader again with the new data")
        if isinstance(value, (str, os.PathLike)):
            new = read_dataset(Path(value), decl["kind"], decl["options"])
        else:
            new = _dataset_value(value, decl, name)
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
        gpu = self.context.datasets
        for other, data in datasets.items():
            if data.dims == 3 and _float32_matrix(scene.to_voxel(other, data)) != \
                    gpu[other].to_voxel:
                moved = "it" if other == name else f"'{other}'"
                raise ValueError(
                    f"set_data: the new data of '{name}' has another geometry (spacing, "
                    f"origin or direction) and would move {moved} in the scene; give the old "
                    f"one (shadie_ti.volume(array, affine=shader.datasets['{name}'].affine)) or "
                    f"load the shader again")
        from .to_taichi.fields import GpuDataset

        before = gpu[name]
        # new arrays: a read that fails midway leaves the old data as it was
        after = GpuDataset(name, new, Options.from_declaration(decl["options"]),
                           scene.to_voxel(name, new) if new.dims == 3 else None,
                           tuple(decl.get("tables", ())))
        after.users = 1
        rebuild = not _same_number(after.outside, before.outside)
        # the kernel bounds chunks by the whole dataset's range (the module table says
        # which; a hand-written module without the entry: any)
        if name in self.module.SHADIE.get("whole_ranges", [name]):
            rebuild |= not (after.range_all[0] >= before.range_all[0]
                            and after.range_all[1] <= before.range_all[1])
        # another shader alive renders with `before` (it took it from this one): a kernel
        # of this shader's own reads `after`
        rebuild |= before.users > 1
        self.datasets[name] = new
        self.scene = scene
        overrides = getattr(self, "dataset_overrides", {})
        if isinstance(value, (str, os.PathLike)):
            overrides[name] = Path(value)
        else:
            overrides.pop(name, None)
        if rebuild:
            # the kernel read `before`'s constants when it compiled: a new one reads `after`
            gpu[name] = after
            before.release()
            self.context.rebind()
            self._earlier_compiles = self.compile_count
            self._built = []
            self._ready = False
            self.kernel = self.module.build(self.context)
        else:
            before.take(after)
            self.context.rebind()
        return rebuild

    def framing_distance(self, width: int, height: int, fov: float = DEFAULT_FOV) -> float:
        """The camera distance at which the scene box fills `FRAME_FILL` (90 %) of a
        width x height image seen at yaw 0, pitch 0: the default of `render`."""
        return framing_distance(self.scene.box_lo, self.scene.box_hi, width, height, fov)

    def render_in_pieces(self, width: int = 512, height: int = 512, *,
                         budget: float = PIECE_SECONDS, stop=None, **kwargs) -> Frame:
        """`render(width, height, **kwargs)` in pieces of about `budget` seconds each, so
        that Ctrl-C, SIGTERM or `stop()` (a callable asked between pieces: True raises
        `Stopped`) take effect within about that: a running Taichi kernel cannot be
        interrupted. The kernel is made ready first (compiled or loaded: `warm_up`), then
        the pieces are sized by what a pixel costs now (`pieces.py`: blocks of the image's
        centre timed in turn set the floor, each piece's measured cost the next one's
        size). The image equals `render`'s."""
        import time as _time

        image = self._begin(width, height, **kwargs)
        out = np.empty((height, width, 4), np.float32)
        self.warm_up()
        began = _time.perf_counter()
        self._launch_region(image, out, (0, 0), (0, 0))  # a piece of no pixels
        overhead = _time.perf_counter() - began
        for rows, cols in centre_blocks(width, height):
            began = _time.perf_counter()
            self._launch_region(image, out, rows, cols)
            spent = _time.perf_counter() - began
            floor = max(spent - overhead, 0.0) / ((rows[1] - rows[0]) * (cols[1] - cols[0]))
            if spent >= PROBE_SECONDS:
                break
        self.context.counters.fill(0)  # the centre's pixels are counted with their pieces
        sizer = PieceSizer(budget, overhead, floor)
        done = 0
        for rows, cols in pieces(width, height, sizer):
            if stop is not None and stop():
                raise Stopped(f"stopped after {done} of {width * height} pixels")
            began = _time.perf_counter()
            self._launch_region(image, out, rows, cols)
            count = (rows[1] - rows[0]) * (cols[1] - cols[0])
            sizer.record(_time.perf_counter() - began, count)
            done += count
        return self._finish(image, out)

    def render(self, width: int = 512, height: int = 512, *, yaw: float = 0.0,
               pitch: float = 0.0, distance: float | None = DEFAULT_DISTANCE,
               fov: float = DEFAULT_FOV,
               pan: Sequence[float] = (0.0, 0.0), view: str | None = None, time: float = 0.0,
               params: Mapping[str, object] | None = None,
               background: Sequence[float] = (0.0, 0.0, 0.0),
               rows: tuple[int, int] | None = None,
               cols: tuple[int, int] | None = None) -> Frame:
        """Render one frame. Nothing here recompiles: it writes uniforms and launches.

        Without a `distance`, the camera frames the box (`framing_distance`: 90 % of the
        image at yaw 0, pitch 0, the same distance at every yaw and pitch).
        `rows=(top, bottom)` and `cols=(left, right)` render only that part of the
        width x height image (`rgba` of shape (bottom - top, right - left, 4)): the same
        pixels as the full image has there, for rendering a frame in pieces."""
        image = self._begin(width, height, yaw=yaw, pitch=pitch, distance=distance, fov=fov,
                            pan=pan, view=view, time=time, params=params,
                            background=background)
        top, bottom = rows if rows is not None else (0, height)
        left, right = cols if cols is not None else (0, width)
        if not 0 <= top < bottom <= height:
            raise ValueError(f"rows must be within 0..{height} and not empty, not {rows!r}")
        if not 0 <= left < right <= width:
            raise ValueError(f"cols must be within 0..{width} and not empty, not {cols!r}")
        out = np.empty((bottom - top, right - left, 4), np.float32)
        self._launch_region(image, out, (top, bottom), (left, right), offset=(top, left))
        return self._finish(image, out)

    def warm_up(self) -> None:
        """Compile the kernel (or load it from the offline cache) and make it ready, by a
        launch over no pixels (once)."""
        if not self._ready:
            self._check_open()
            self._launch(np.empty((0, 1, 4), np.float32))
            self._ready = True

    def _check_open(self) -> None:
        if self._fields is None:
            raise ShaderRuntimeError(f"{Path(self.name).name}: the shader was closed")

    def _begin(self, width: int, height: int, *, yaw: float = 0.0, pitch: float = 0.0,
               distance: float | None = DEFAULT_DISTANCE, fov: float = DEFAULT_FOV,
               pan: Sequence[float] = (0.0, 0.0), view: str | None = None,
               time: float = 0.0, params: Mapping[str, object] | None = None,
               background: Sequence[float] = (0.0, 0.0, 0.0)) -> _Image:
        """One image's uniforms, camera and frames written, its counters reset: what every
        launch of its pixels shares."""
        if width < 1 or height < 1:
            raise ValueError(f"image size must be at least 1x1, not {width}x{height}")
        self._check_open()
        values = self._write_uniforms(time, params)
        if distance is None and view is None:
            distance = self.framing_distance(width, height, fov)
        camera = camera_values(width, height, yaw=yaw, pitch=pitch, distance=distance, fov=fov,
                               pan=pan, view=view, scene=self.scene, background=background)
        self.context.counters.fill(0)
        self.context.frames.fill(np.nan)
        self._frames_wanted()
        return _Image(width, height, camera, {"time": time, "view": view, "yaw": yaw,
                                              "pitch": pitch, "params": values})

    def _launch_region(self, image: _Image, out: np.ndarray, rows: tuple[int, int],
                       cols: tuple[int, int], offset: tuple[int, int] = (0, 0)) -> None:
        """Pixels rows x cols of the image into `out[rows - offset, cols - offset]`."""
        from .to_taichi.footer import CAMERA_SLOTS

        region = CAMERA_SLOTS["region"]
        image.camera[region:region + 4] = (rows[0], cols[0], image.height, image.width)
        self.context.camera.from_numpy(image.camera)
        view = out[rows[0] - offset[0]:rows[1] - offset[0],
                   cols[0] - offset[1]:cols[1] - offset[1]]
        if view.flags.c_contiguous:  # whole rows, or a run of one row: written in place
            self._launch(view)
        else:
            block = np.empty(view.shape, np.float32)
            self._launch(block)
            view[...] = block

    def _finish(self, image: _Image, out: np.ndarray) -> Frame:
        from .frames import not_finite

        metadata: dict[str, object] = dict(
            image.metadata, frames=self._frames_shown(),
            # pixels whose colour is NaN or infinite: magenta in PNG and on screen
            not_finite=int(not_finite(out).sum()))
        if self.counts_samples:
            evaluated, skipped = (int(v) for v in self.context.counters.to_numpy())
            metadata["samples"] = {"evaluated": evaluated, "skipped": skipped}
        return Frame(out, metadata)

    def _write_uniforms(self, time: float, params: Mapping[str, object] | None) -> dict:
        """T and the parameters (checked, defaults filled in) into the uniform fields."""
        values = self.param_values(params)
        self._float_values[0] = time
        for name, value in values.items():
            p = self.params[name]
            if p.field == "_u":
                self._float_values[p.slot:p.slot + p.size] = value
            else:  # the int uniforms hold int and bool parameters, never a vector
                assert not isinstance(value, tuple)
                self._int_values[p.slot] = int(value)
        self.context.uniforms.from_numpy(self._float_values)
        self.context.int_uniforms.from_numpy(self._int_values)
        return values

    def prefetch(self, time: float = 0.0, params: Mapping[str, object] | None = None) -> int:
        """Frames on demand: upload now the frames a render at `time` (with `params`) will
        read, so that render uploads none. Only into slots the last render's frames do not
        hold (a dataset without enough of them is left as it is). The viewer calls it
        while playing, once a frame is shown; how many frames it uploaded."""
        if not self.on_demand or self._fields is None:
            return 0
        self._write_uniforms(time, params)
        return sum(self.context.datasets[name].ensure(frames, keep=self._shown.get(name, set()))
                   for name, frames in self._frames_read().items()
                   if len(frames | self._shown.get(name, set())) <=
                   self.context.datasets[name].slots)

    def movie(self, output: str | Path | None = None, *, start: float = 0.0,
              duration: float = 4.0, fps: float = 10.0, width: int = 512, height: int = 512,
              yaw: float = 0.0, pitch: float = 0.0, distance: float | None = DEFAULT_DISTANCE,
              fov: float = DEFAULT_FOV, orbit: float = 0.0, path: str | Path | None = None,
              params: Mapping[str, object] | None = None, exr: bool = False,
              resume: bool = False, progress: bool = False):
        """Frame i at T = start + i / fps for round(duration * fps) frames, the camera
        turning `orbit` degrees about the vertical over the movie (or following the
        keyframes of the JSON file `path`, docs/movies.md).

        With `output` (`.mp4`, `.gif`, or a folder for numbered PNG frames, EXR with
        `exr=True`), the frames are written atomically into a work folder, the video
        assembled last, and the files written are returned; `resume=True` finishes an
        interrupted run. Without `output`, the frames are returned as float32 RGBA arrays.
        """
        from .offline.camera_path import CameraPath, read_path
        from .offline.movie import MovieError, MovieSpec, check, make_movie, render_frame

        camera = CameraPath(yaw, pitch, distance, fov, orbit)
        if path is not None:
            camera = read_path(path, camera)
        spec = MovieSpec(self.path, Path(output) if output is not None else Path("frames"),
                         start, duration, fps, width, height, camera, dict(params or {}),
                         {k: str(v) for k, v in getattr(self, "dataset_overrides", {}).items()},
                         self.arch, exr)
        if output is None:
            check(spec)
            self.param_values(spec.params)
            return [render_frame(self, spec, i) for i in range(spec.count)]
        result = make_movie(spec, resume=resume, shader=self, progress=progress)
        if result.failed:
            raise MovieError(f"frames {sorted(result.failed)} failed")
        return result.outputs

    def interact(self, width: int = 384, height: int = 384, **render_kwargs):
        """A Jupyter widget: the render beside sliders for the parameters (and yaw, pitch,
        and time when the shader reads T); moving one re-renders, never recompiles. Needs
        ipywidgets (`pip install shadie-ti[notebook]`); see `shadie_ti.notebook.interact`."""
        from .notebook import interact

        return interact(self, width, height, **render_kwargs)

    def _repr_html_(self) -> str:
        """The shader as Jupyter shows it (`notebook.shader_html`)."""
        from .notebook import shader_html

        return shader_html(self)

    def _frames_shown(self) -> dict[str, float]:
        """For each 4D dataset whose frame was the same for every sample of the render
        (one that depends on T and parameters only): that frame, in [0, frames)."""
        values = self.context.frames.to_numpy()
        return {name: float(values[i]) for i, name in enumerate(self.datasets)
                if self.datasets[name].frames and np.isfinite(values[i])}

    def _frames_wanted(self) -> None:
        """Frames on demand: the frames this render reads into their datasets' slots."""
        if not self.on_demand:
            return
        self._shown = self._frames_read()
        for name, frames in self._shown.items():
            self.context.datasets[name].ensure(frames)

    def _frames_read(self) -> dict[str, set[int]]:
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

    def _launch(self, out: np.ndarray) -> None:
        import taichi as ti

        self.launches += 1
        try:
            self.kernel(out, *self.context.arrays)
        except ti.TaichiCompilationError as err:
            raise ShaderRuntimeError(_taichi_error_at_shader_line(err, Path(self.name),
                                                                  self.module)) from err
        self._note_built()


@dataclass
class _Image:
    """What the launches of one image share (`Shader._begin`)."""

    width: int
    height: int
    camera: np.ndarray
    metadata: dict


def _float32_matrix(matrix: np.ndarray) -> tuple:
    """A placement as `GpuDataset.to_voxel` holds it (float32 values as Python floats)."""
    return tuple(tuple(float(np.float32(v)) for v in row) for row in np.asarray(matrix))


def _same_number(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def load(path: str | Path, arch: str = "cpu",
         datasets: Mapping[str, object] | None = None, skip: bool = True,
         count_samples: bool = False, max_memory: int | str | None = None) -> Shader:
    """Compile the shader at `path` (or import a `*.ti.py` module) and bind its data.

    `datasets` maps declared dataset names to what replaces the declared path: a path
    (relative paths in the shader are relative to its folder; these to the caller's), a
    `Dataset` already read (the viewer's reload reuses them), or data in memory (a NumPy
    array, `shadie_ti.volume(array, ...)`, a nibabel or SimpleITK image, pydicom
    datasets: docs/python.md), read as its file would be.
    `skip=False` compiles without empty-space skipping (the same image, every sample
    evaluated: for comparison); `count_samples=True` compiles loops that count the samples
    they evaluate and skip, reported in `Frame.metadata["samples"]` (slower).
    `max_memory` (bytes, or '512M', '2G'; on CUDA the GPU's free memory by default) bounds
    the device memory of the datasets: 4D ones whose frames depend only on T and
    parameters then keep only the frames a render reads there (frames on demand,
    docs/data.md). Raises
    `CompileError` (diagnostics), `DataError` or `ShaderRuntimeError`; a dataset value of
    no accepted type is a `ValueError`.
    """
    from .to_taichi.loader import cached_module

    path = Path(path)
    warnings: list = []
    if path.name.endswith(".ti.py"):
        module_file = path
        if not path.exists():
            from .pipeline import ShaderFileError

            raise ShaderFileError(f"{path}: error: no such file")
    else:
        compiled = compile_shader(path, stop_after="emit", skip=skip,
                                  count_samples=count_samples)
        warnings = compiled.warnings
        assert compiled.generated is not None
        module_file = cached_module(compiled.generated, path.stem)
    return _bind(path, module_file, warnings, arch, datasets, path.parent, count_samples,
                 max_memory=max_memory)


def compile_source(text: str, name: str = "shader.py", arch: str = "cpu",
                   datasets: Mapping[str, object] | None = None, skip: bool = True,
                   count_samples: bool = False, folder: str | Path | None = None,
                   max_memory: int | str | None = None) -> Shader:
    """A shader from its text, as `load` makes one from a file (the same keywords).

    Diagnostics name `name` as the file (`name:LINE:COL: error[...]`). Relative dataset
    paths in the text resolve against `folder`, by default the current working folder
    at the time of the call. The text is kept in the cache folder beside the generated
    module (`Shader.path`), so movies and their `--resume` checks have a file to read.
    """
    from .to_taichi.loader import cached_module

    if not isinstance(text, str):
        raise ValueError(f"compile_source takes the shader's text as a str, not "
                         f"{type(text).__name__}")
    text = text.removeprefix("\ufeff")  # as a file read as utf-8-sig
    compiled = compile_shader(name, source=text, stop_after="emit", skip=skip,
                              count_samples=count_samples)
    assert compiled.generated is not None
    module_file = cached_module(compiled.generated, Path(name).stem)
    base = Path(folder).resolve() if folder is not None else Path.cwd()
    shader = _bind(_source_file(text, name), module_file, compiled.warnings, arch, datasets,
                   base, count_samples, record_paths=True, max_memory=max_memory)
    shader.name = name
    return shader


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


def _volume_bytes(data: Dataset, frames: int | None = None) -> int:
    """Device bytes of a dataset's values: padded by `lib.PAD` for volumes, `frames` of
    them (all by default)."""
    itemsize = np.dtype(data.values.dtype).itemsize
    if data.dims != 3 or data.rgba:
        return int(np.prod(data.values.shape)) * (4 if data.rgba else itemsize)
    from .to_taichi.lib import PAD  # Taichi is loaded: this runs as a Shader is made

    frame = int(np.prod([n + 2 * PAD for n in data.grid_shape])) * itemsize
    return frame * (max(data.frames, 1) if frames is None else frames)


def _device_bytes(datasets: Mapping[str, Dataset], on_demand: Mapping[str, int]) -> int:
    return sum(_volume_bytes(d, on_demand.get(name)) for name, d in datasets.items())


def _frames_on_demand(path: Path, table: dict, datasets: Mapping[str, Dataset], arch: str,
                      budget: int | None) -> dict[str, int]:
    """Which 4D datasets keep only the frames a render reads on the device, with how many
    slots: none while everything fits `budget` (by default, the GPU's free memory on
    CUDA); else the largest whose frames the compiler knows before a render
    (`frames_known`: a pair per query site), until it fits; then two pairs per site
    where the budget allows (`Shader.prefetch` fills the second). An error before anything is
    allocated when it cannot fit."""
    from .volumes4d.dataset import DataError, cuda_free_memory, format_bytes

    if budget is None and arch == "cuda":
        budget = cuda_free_memory()
    if budget is None or not datasets:
        return {}
    chosen: dict[str, int] = {}
    known = table.get("frames_known", {})
    candidates = sorted((name for name in known if datasets[name].frames
                         and datasets[name].dims == 3 and not datasets[name].rgba),
                        key=lambda name: -_volume_bytes(datasets[name]))
    for name in candidates:
        if _device_bytes(datasets, chosen) <= budget:
            break
        slots = min(2 * len(known[name]), datasets[name].frames)
        if slots < datasets[name].frames:
            chosen[name] = slots
    need = _device_bytes(datasets, chosen)
    for name in chosen:  # room for the next pair too (`Shader.prefetch`) where it fits
        wider = {**chosen, name: min(4 * len(known[name]), datasets[name].frames - 1)}
        if wider[name] > chosen[name] and _device_bytes(datasets, wider) <= budget:
            chosen, need = wider, _device_bytes(datasets, wider)
    if need > budget:
        resident = [name for name, d in datasets.items() if d.frames and name not in chosen]
        why = (f"; {', '.join(map(repr, resident))} must keep every frame: a query reads a "
               f"frame that depends on more than T and parameters" if resident else "")
        raise DataError(f"{path}: error: the datasets need {format_bytes(need)} on the device"
                        f"{' with frames on demand' if chosen else ''}, more than the "
                        f"{format_bytes(budget)} allowed (--max-memory){why}")
    return chosen


#: datasets on the device, by what they were made from, while a shader uses them
#: (`_uploaded`)
_UPLOADED: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def _uploaded(name: str, data: Dataset, decl: dict, scene: Scene, slots: int):
    """The dataset on the device: the one a shader alive made from this very `Dataset`
    with the same declaration, placement and slots (the viewer's reload passes the
    `Dataset`s of the shader it replaces: nothing is uploaded again), else a new one."""
    from .to_taichi.fields import GpuDataset

    to_voxel = scene.to_voxel(name, data) if data.dims == 3 else None
    key = (id(data), repr(sorted(decl["options"].items())), tuple(decl.get("tables", ())),
           None if to_voxel is None else _float32_matrix(to_voxel), slots)
    found = _UPLOADED.get(key)
    if found is not None and found.dataset is data and found.users > 0:
        return found
    made = GpuDataset(name, data, Options.from_declaration(decl["options"]), to_voxel,
                      tuple(decl.get("tables", ())), slots=slots)
    _UPLOADED[key] = made
    return made


def _source_file(text: str, name: str) -> Path:
    """The shader's text in the cache folder, under its own name (a real file)."""
    import hashlib

    from .to_taichi.loader import cache_dir, write_atomic

    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
    safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in Path(name).name)
    path = cache_dir() / "sources" / digest / (safe or "shader.py")
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        write_atomic(path, text)
    return path


def _bind(path: Path, module_file: Path, warnings: list, arch: str,
          datasets: Mapping[str, object] | None, folder: Path, count_samples: bool,
          record_paths: bool = False, max_memory: int | str | None = None) -> Shader:
    """Import the generated module, read and place its datasets (declared paths relative
    to `folder`), build the Shader. `record_paths`: list every dataset file read in
    `dataset_overrides`, not only the overridden ones (a shader without a folder)."""
    from .to_taichi.loader import import_module

    got_arch = init_taichi(arch)
    module = import_module(module_file)
    if not hasattr(module, "SHADIE") or not hasattr(module, "build"):
        raise ShaderRuntimeError(f"{path}: error: a .ti.py module must define SHADIE and "
                                 "build(ctx), as `shadie compile` writes them")
    from .to_taichi.emit import FORMAT_VERSION

    if module.SHADIE.get("format") != FORMAT_VERSION:
        raise ShaderRuntimeError(
            f"{path}: error: a module of format {module.SHADIE.get('format')!r}; this "
            f"shadie-ti runs format {FORMAT_VERSION} (its kernels take the shader's arrays as "
            f"arguments, docs/compiled.md): write it again from `shadie compile`")
    from .to_taichi.module_table import problem

    wrong = problem(module.SHADIE)
    if wrong:
        raise ShaderRuntimeError(f"{path}: error: {wrong}")
    overrides = dict(datasets or {})
    declared = {d["name"] for d in module.SHADIE["datasets"]}
    unknown = sorted(set(overrides) - declared)
    if unknown:
        raise ValueError(f"{path.name} declares no dataset {', '.join(map(repr, unknown))} "
                         f"(it declares: {', '.join(sorted(declared)) or 'none'})")
    loaded: dict[str, Dataset] = {}
    paths: dict[str, Path] = {}
    for decl in module.SHADIE["datasets"]:
        name = decl["name"]
        if name in overrides:
            given = overrides[name]
            if not isinstance(given, (str, os.PathLike)):
                loaded[name] = _dataset_value(given, decl, name, stream=True)
                continue
            where = Path(given)
        else:
            where = folder / decl["path"]
        # headers only: the values stream into the fields when the Shader is made
        loaded[name] = read_dataset(where, decl["kind"], decl["options"], stream=True)
        if name in overrides or record_paths:
            paths[name] = where
    scene = place(loaded)
    # the readers' warnings (what a file lacked and what was assumed), after the compiler's
    warnings = [*warnings, *(DataWarning(text) for data in loaded.values()
                             for text in data.metadata.get("warnings", ()))]
    shader = Shader(path, module, loaded, scene, got_arch, warnings, count_samples,
                    parse_size(max_memory) if max_memory is not None else None)
    shader.dataset_overrides = paths
    return shader


def _dataset_value(value: object, decl: dict, name: str, stream: bool = False) -> Dataset:
    """A dataset given as an object: a `Dataset` as it is, data in memory read as its
    file would be (`volumes4d.memory`; `stream`: left to stream into the field), anything
    else a one-line ValueError."""
    if isinstance(value, Dataset):
        return value
    from .volumes4d.memory import read_object

    return read_object(value, decl["kind"], decl["options"], f"dataset '{name}'", stream)


def _taichi_error_at_shader_line(err: Exception, shader_path: Path, module) -> str:
    """A Taichi compile error, said at the shader line its generated line came from."""
    from .to_taichi.emit import LINE_COMMENT

    message = str(err).strip().splitlines()
    text = message[-1] if message else type(err).__name__
    generated = Path(module.__file__)
    lines = generated.read_text(encoding="utf-8").splitlines()
    where = None
    for match in re.finditer(r'line (\d+)', str(err)):
        number = int(match.group(1))
        if 1 <= number <= len(lines):
            found = LINE_COMMENT.search(lines[number - 1])
            if found:
                where = int(found.group(1))
    location = f"{shader_path}:{where}" if where else str(shader_path)
    return f"{location}: error[taichi]: {text}"
