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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .pipeline import compile as compile_shader
from .volumes4d import read_dataset
from .volumes4d.dataset import Dataset, Options
from .volumes4d.placement import Scene, place

ARCHS = ("cpu", "cuda", "vulkan", "auto")
VIEWS = ("x", "y", "z", "-x", "-y", "-z")
DEFAULT_DISTANCE = 2.5
DEFAULT_FOV = 40.0


class ShaderRuntimeError(Exception):
    """A shader that checked but could not be built or run: one line for the user."""


@dataclass
class Param:
    """A declared parameter: its range and key, and the value renders use by default."""

    name: str
    kind: str
    type: str
    default: float | int | bool | tuple[float, ...]
    min: float | None
    max: float | None
    key: str | None
    field: str
    slot: int

    @property
    def size(self) -> int:
        return len(self.default) if isinstance(self.default, (tuple, list)) else 1


@dataclass
class Frame:
    """One rendered image: `rgba` is float32 (H, W, 4), row 0 at the top, unclamped."""

    rgba: np.ndarray
    metadata: dict = field(default_factory=dict)

    def save(self, path: str | Path) -> Path:
        """PNG (8-bit, clamped) or EXR (float32 RGBA), by suffix; written atomically."""
        from .frames import save_image

        return save_image(self.rgba, Path(path))


_taichi_arch: str | None = None


def init_taichi(arch: str = "cpu", threads: int | None = None) -> str:
    """Initialise Taichi once per process; the arch it got ('cpu', 'cuda', 'vulkan').
    `threads` caps the CPU threads of a kernel (Dask workers sharing a machine)."""
    global _taichi_arch
    if arch not in ARCHS:
        raise ValueError(f"arch must be one of {', '.join(ARCHS)}, not {arch!r}")
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")  # keep stdout for the user
    import taichi as ti

    if _taichi_arch is not None:
        if arch not in ("auto", _taichi_arch):
            raise ShaderRuntimeError(
                f"Taichi already runs on {_taichi_arch} in this process; it cannot switch to "
                f"{arch} (start a new process, or load every shader with the same arch)")
        return _taichi_arch
    wanted = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "auto": ti.gpu}[arch]
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # "[Taichi] Starting on arch=..."
            # fast_math off: IEEE arithmetic, so NaN tests and the interval bounds of
            # empty-space skipping hold (it made no measurable difference to speed)
            ti.init(arch=wanted, default_fp=ti.f32, default_ip=ti.i32, offline_cache=True,
                    log_level=ti.WARN, enable_fallback=arch == "auto", fast_math=False,
                    **({"cpu_max_num_threads": threads} if threads else {}))
    except Exception as err:
        raise ShaderRuntimeError(f"error: arch {arch} is not available here ({err})") from None
    got = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    got = {"x64": "cpu", "arm64": "cpu"}.get(got, got)
    if arch not in ("auto", got):
        raise ShaderRuntimeError(f"arch {arch} is not available here (Taichi fell back to {got})")
    _taichi_arch = got
    return got


class Shader:
    """A compiled shader bound to its data: render it as often as you like."""

    def __init__(self, path: Path, module, datasets: dict[str, Dataset], scene: Scene,
                 arch: str, warnings: list | None = None, counts_samples: bool = False):
        from .to_taichi.fields import Context, Fields, GpuDataset

        self.path = path
        self.module = module
        self.arch = arch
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
        if datasets:
            from .volumes4d.dataset import check_device_memory

            largest = max(datasets, key=lambda name: datasets[name].values.nbytes)
            check_device_memory(largest, str(path), sum(d.values.nbytes for d in
                                                         datasets.values()), arch)
        self._fields = Fields()
        for decl in table["datasets"]:
            name = decl["name"]
            data = datasets[name]
            to_voxel = scene.to_voxel(name, data) if data.dims == 3 else None
            gpu[name] = GpuDataset(name, data, Options.from_declaration(decl["options"]),
                                   to_voxel, self._fields, tuple(decl.get("tables", ())))
        floats = 1 + sum(p.size for p in self.params.values() if p.field == "_u")
        ints = sum(1 for p in self.params.values() if p.field == "_i")
        self.context = Context(gpu, floats, ints, self._fields, len(table["datasets"]))
        self._fields.finalize()
        self._float_values = np.zeros(max(floats, 1), np.float32)
        self._int_values = np.zeros(max(ints, 1), np.int32)
        try:
            self.kernel = module.build(self.context)
        except Exception as err:  # a hand-written module's own mistake
            raise ShaderRuntimeError(f"{path}: error: build() failed: {err}") from err

    def close(self) -> None:
        """Free the shader's fields (its data on the device); it cannot render after this.
        Also done when the shader is garbage-collected."""
        fields, self._fields = getattr(self, "_fields", None), None
        if fields is not None:
            fields.destroy()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - Taichi may be gone at interpreter exit
            pass

    @property
    def compile_count(self) -> int:
        """How many times a Taichi kernel was built for this shader (cache loads included)."""
        primal = getattr(self.kernel, "_primal", None)
        return len(primal.compiled_kernels) if primal is not None else 0

    def param_values(self, overrides: Mapping[str, object] | None = None) -> dict[str, object]:
        values: dict[str, object] = {name: p.default for name, p in self.params.items()}
        for name, value in (overrides or {}).items():
            if name not in self.params:
                known = ", ".join(self.params) or "none"
                raise ValueError(f"{self.path.name} has no parameter '{name}' "
                                 f"(its parameters: {known})")
            values[name] = _checked_value(self.params[name], value)
        return values

    def render(self, width: int = 512, height: int = 512, *, yaw: float = 0.0,
               pitch: float = 0.0, distance: float = DEFAULT_DISTANCE, fov: float = DEFAULT_FOV,
               pan: Sequence[float] = (0.0, 0.0), view: str | None = None, time: float = 0.0,
               params: Mapping[str, object] | None = None,
               background: Sequence[float] = (0.0, 0.0, 0.0),
               rows: tuple[int, int] | None = None) -> Frame:
        """Render one frame. Nothing here recompiles: it writes uniforms and launches.

        `rows=(top, bottom)` renders only those rows of the width x height image (a
        band, `rgba` of shape (bottom - top, width, 4)): the same pixels as the full
        image has there, for rendering a frame in pieces."""
        if width < 1 or height < 1:
            raise ValueError(f"image size must be at least 1x1, not {width}x{height}")
        top, bottom = rows if rows is not None else (0, height)
        if not 0 <= top < bottom <= height:
            raise ValueError(f"rows must be within 0..{height} and not empty, not {rows!r}")
        if self._fields is None:
            raise ShaderRuntimeError(f"{self.path.name}: the shader was closed")
        values = self.param_values(params)
        self._float_values[0] = time
        for name, value in values.items():
            p = self.params[name]
            if p.field == "_u":
                self._float_values[p.slot:p.slot + p.size] = value
            else:
                self._int_values[p.slot] = int(value)  # type: ignore[call-overload]
        self.context.uniforms.from_numpy(self._float_values)
        self.context.int_uniforms.from_numpy(self._int_values)
        camera = camera_values(width, height, yaw=yaw, pitch=pitch, distance=distance, fov=fov,
                               pan=pan, view=view, scene=self.scene, background=background)
        from .to_taichi.footer import CAMERA_SLOTS

        camera[CAMERA_SLOTS["region"]:CAMERA_SLOTS["region"] + 4] = (top, 0, height, width)
        self.context.camera.from_numpy(camera)
        out = np.zeros((bottom - top, width, 4), np.float32)
        self.context.counters.fill(0)
        self.context.frames.fill(np.nan)
        self._launch(out)
        metadata = {"time": time, "view": view, "yaw": yaw, "pitch": pitch, "params": values,
                    "frames": self._frames_shown()}
        if self.counts_samples:
            evaluated, skipped = (int(v) for v in self.context.counters.to_numpy())
            metadata["samples"] = {"evaluated": evaluated, "skipped": skipped}
        return Frame(out, metadata)

    def movie(self, output: str | Path | None = None, *, start: float = 0.0,
              duration: float = 4.0, fps: float = 10.0, width: int = 512, height: int = 512,
              yaw: float = 0.0, pitch: float = 0.0, distance: float = DEFAULT_DISTANCE,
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

    def _frames_shown(self) -> dict[str, float]:
        """For each 4D dataset whose frame was the same for every sample of the render
        (one that depends on T and parameters only): that frame, in [0, frames)."""
        values = self.context.frames.to_numpy()
        return {name: float(values[i]) for i, name in enumerate(self.datasets)
                if self.datasets[name].frames and np.isfinite(values[i])}

    def _launch(self, out: np.ndarray) -> None:
        import taichi as ti

        try:
            self.kernel(out)
        except ti.TaichiCompilationError as err:
            raise ShaderRuntimeError(_taichi_error_at_shader_line(err, self.path,
                                                                  self.module)) from err


def _checked_value(param: Param, value: object) -> object:
    if param.size > 1:
        try:
            items = tuple(float(v) for v in value)  # type: ignore[union-attr]
        except TypeError:
            raise ValueError(f"parameter '{param.name}' takes {param.size} numbers, "
                             f"not {value!r}") from None
        if len(items) != param.size:
            raise ValueError(f"parameter '{param.name}' takes {param.size} numbers, "
                             f"not {len(items)}")
        return items
    if param.kind == "bool_param":
        if isinstance(value, str):
            lowered = value.strip().lower()
            if lowered not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                raise ValueError(f"parameter '{param.name}' is a boolean, not {value!r}")
            return lowered in ("true", "1", "yes", "on")
        return bool(value)
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"parameter '{param.name}' takes a number, not {value!r}") from None
    if param.kind == "int_param":
        if number != int(number):
            raise ValueError(f"parameter '{param.name}' is an int, not {value!r}")
        return int(number)
    return number


def camera_values(width: int, height: int, *, yaw: float, pitch: float, distance: float,
                  fov: float, pan: Sequence[float], view: str | None, scene: Scene,
                  background: Sequence[float]) -> np.ndarray:
    """The camera field (see `to_taichi.footer.CAMERA_SLOTS`) for one frame.

    Orbit: around the box centre; yaw 0, pitch 0 looks along +y with +z up (a CT
    seen from the front); yaw turns about +z (90 looks along +x), pitch raises
    the camera (positive looks down). Axis views: rays along the axis, the image
    mapped exactly onto the box face, pixel (r, c) at face point
    ((c + 0.5) / W, (r + 0.5) / H) of the other two axes in cyclic order.
    """
    from .to_taichi.footer import CAMERA_SIZE, CAMERA_SLOTS

    values = np.zeros(CAMERA_SIZE, np.float64)
    lo, hi = scene.box_lo, scene.box_hi

    def put(name: str, vector) -> None:
        start = CAMERA_SLOTS[name]
        values[start:start + len(vector)] = vector

    put("box_lo", lo)
    put("box_hi", hi)
    if len(background) != 3:
        raise ValueError(f"background is an RGB triple, not {background!r}")
    put("background", background)
    if view is not None:
        if view not in VIEWS:
            raise ValueError(f"view must be one of {', '.join(VIEWS)}, not {view!r}")
        axis = "xyz".index(view[-1])
        sign = -1.0 if view.startswith("-") else 1.0
        u_axis, v_axis = (axis + 1) % 3, (axis + 2) % 3
        origin = lo.copy()
        origin[axis] = lo[axis] - 1.0 if sign > 0 else hi[axis] + 1.0
        direction = np.zeros(3)
        direction[axis] = sign
        du, dv = np.zeros(3), np.zeros(3)
        du[u_axis] = hi[u_axis] - lo[u_axis]
        dv[v_axis] = hi[v_axis] - lo[v_axis]
        values[CAMERA_SLOTS["mode"]] = 1.0
        put("origin", origin)
        put("direction", direction)
        put("right", du)
        put("up", dv)
        return values.astype(np.float32)
    if not (distance > 0 and 0 < fov < 180):
        raise ValueError(f"the camera needs distance > 0 and 0 < fov < 180, "
                         f"not distance={distance}, fov={fov}")
    y, p = math.radians(yaw), math.radians(pitch)
    forward = np.array([math.sin(y) * math.cos(p), math.cos(y) * math.cos(p), -math.sin(p)])
    right = np.array([math.cos(y), -math.sin(y), 0.0])
    up = np.cross(right, forward)
    centre = (lo + hi) / 2 + pan[0] * right + pan[1] * up
    tan = math.tan(math.radians(fov) / 2)
    put("origin", centre - distance * forward)
    put("direction", forward)
    put("right", right * tan * width / height)
    put("up", up * tan)
    return values.astype(np.float32)


def load(path: str | Path, arch: str = "cpu",
         datasets: Mapping[str, str | Path | Dataset] | None = None, skip: bool = True,
         count_samples: bool = False) -> Shader:
    """Compile the shader at `path` (or import a `*.ti.py` module) and bind its data.

    `datasets` maps declared dataset names to paths that replace the declared ones
    (relative paths in the shader are relative to its folder; these to the caller's), or
    to `Dataset`s already read (the viewer's reload reuses them).
    `skip=False` compiles without empty-space skipping (the same image, every sample
    evaluated: for comparison); `count_samples=True` compiles loops that count the samples
    they evaluate and skip, reported in `Frame.metadata["samples"]` (slower). Raises
    `CompileError` (diagnostics), `DataError` or `ShaderRuntimeError`.
    """
    from .to_taichi.loader import cached_module, import_module

    path = Path(path)
    warnings: list = []
    if path.name.endswith(".ti.py"):
        module_file = path
        if not path.exists():
            from .pipeline import ShaderFileError

            raise ShaderFileError(f"{path}: error: no such file")
    else:
        from .to_taichi import emit

        compiled = compile_shader(path)
        warnings = compiled.warnings
        assert compiled.typed is not None
        module_file = cached_module(emit(compiled.typed, skip=skip,
                                         count_samples=count_samples), path.stem)
    got_arch = init_taichi(arch)
    module = import_module(module_file)
    if not hasattr(module, "SHADIE") or not hasattr(module, "build"):
        raise ShaderRuntimeError(f"{path}: error: a .ti.py module must define SHADIE and "
                                 "build(ctx), as `shadie compile` writes them")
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
        if isinstance(overrides.get(name), Dataset):
            loaded[name] = overrides[name]
            continue
        where = Path(overrides[name]) if name in overrides else path.parent / decl["path"]
        loaded[name] = read_dataset(where, decl["kind"], decl["options"])
        if name in overrides:
            paths[name] = where
    scene = place(loaded)
    shader = Shader(path, module, loaded, scene, got_arch, warnings, count_samples)
    #: the dataset paths given to `load` in place of the declared ones
    shader.dataset_overrides = paths
    return shader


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
