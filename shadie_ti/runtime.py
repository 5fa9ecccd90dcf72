"""The Python API: `load(path) -> Shader`, `Shader.render(...) -> Frame`.

    shader = shadie_ti.load("mip.py", arch="cpu")        # compile once
    frame = shader.render(512, 512, yaw=30, params={"thr": 150})   # no recompile
    frame.rgba        # float32 (H, W, 4), row 0 at the top, unclamped
    frame.save("mip.png")

`load` runs the front end, emits the Taichi module into the cache (or takes a
hand-written `*.ti.py` module as it is), reads and places the datasets, builds
the kernel. `render` writes the uniforms (time, parameters, camera) and launches;
it never rebuilds a kernel, which `compile_count` lets tests check.

The rooms around it (docs/architecture.md): the data on the device in `binding.py`,
Taichi's start in `taichi_start.py`, the camera in `camera.py`, parameters in
`params.py`, the piece planner in `pieces.py`, `Frame` in `frames.py`, the module table
in `to_taichi/module_table.py`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from time import perf_counter

import numpy as np

from . import side_read
from .binding import (
    Binding,
    Given,
    Reuse,
    frames_on_demand,
    parse_size,
    read_declared,
    side_read_jobs,
)
from .camera import DEFAULT_DISTANCE, DEFAULT_FOV, Camera, camera_values, framing_distance
from .errors import ShaderRuntimeError
from .forking import meanwhile
from .frames import Frame
from .params import Param, ParamValue, param_values
from .pieces import PIECE_SECONDS, Stopped, launch_in_pieces
from .pipeline import compile as compile_shader
from .taichi_start import ARCHS, import_taichi, init_taichi
from .to_taichi.module_table import ModuleTable, ModuleTableError
from .transfer import TransferFunction
from .volumes4d.dataset import Dataset, DataWarning
from .volumes4d.placement import Scene, frame_of_reference_warnings, place

__all__ = ["ARCHS", "DEFAULT_DISTANCE", "DEFAULT_FOV", "Frame", "Shader",
           "ShaderRuntimeError", "Stopped", "compile_source", "init_taichi", "load",
           "parse_size"]


class Shader:
    """A compiled shader bound to its data: render it as often as you like."""

    def __init__(self, path: Path, module, table: ModuleTable, datasets: dict[str, Dataset],
                 scene: Scene, arch: str, warnings: list | None = None,
                 counts_samples: bool = False, max_memory: int | None = None,
                 later: Sequence[str] = (), quick: bool = False):
        self.path = path
        #: what messages and `_repr_html_` call the shader: its path, or the `name` given to
        #: `compile_source`
        self.name = str(path)
        self.module = module
        #: the module's `SHADIE`, checked (`to_taichi.module_table.ModuleTable`)
        self.table = table
        self.arch = arch
        #: renders report samples evaluated and skipped (`load(..., count_samples=True)`)
        self.counts_samples = counts_samples
        #: lines of the march loops that skip empty space (docs/compiled.md)
        self.skipping: list[int] = list(table.skipping)
        #: whether the shader reads T (the viewer offers play and a time slider)
        self.uses_time = table.time
        self.result_type = table.result
        self.params: dict[str, Param] = {
            p.name: Param(p.name, p.kind, p.type, p.default, p.min, p.max, p.key, p.field,
                          p.slot) for p in table.params}
        floats = 1 + sum(p.size for p in self.params.values() if p.field == "_u")
        ints = sum(1 for p in self.params.values() if p.field == "_i")
        #: the data on the device (binding.py): datasets, scene, uniforms, frames on demand
        self.binding = Binding(path, table, datasets, scene, arch, max_memory, floats, ints,
                               later, quick)
        #: its kernel was compiled for a short life (`load(..., quick=True)`)
        self.quick = quick
        self._compiler_warnings = list(warnings or [])
        self.warnings = [*self._compiler_warnings, *self.binding.warnings]
        #: each transfer function (`tf_param`) as declared, or as `load` was given it: what
        #: a render shows unless its `params` give other points
        self.transfer_functions: dict[str, TransferFunction] = {
            d.name: self.datasets[d.name].metadata["transfer_function"]
            for d in table.datasets if d.kind == "tf_param"}
        self.context = self.binding.context
        #: launches of the render kernel so far (tests count them: pieces, warm-ups)
        self.launches = 0
        #: whether the kernel is compiled and ready (`warm_up`), and how long that took
        #: (Taichi's compile, or its load from the offline cache)
        self._ready = False
        self.compile_seconds: float | None = None
        #: the Taichi kernels made for this shader's kernel so far (`compile_count`)
        self._built: list = []
        try:
            self.kernel = module.build(self.context)
        except Exception as err:  # a hand-written module's own mistake
            self.binding.close()
            raise ShaderRuntimeError(f"{path}: error: build() failed: {err}") from err

    # the data, as the binding holds them
    datasets = property(lambda self: self.binding.datasets,
                        doc="The datasets by name (`Dataset`: values, grid, placement).")
    scene = property(lambda self: self.binding.scene,
                     doc="Where the datasets lie (`volumes4d.placement.Scene`).")
    on_demand = property(lambda self: self.binding.on_demand,
                         doc="Per 4D dataset with frames on demand, its device slots.")

    @property
    def data_paths(self) -> dict[str, Path]:
        """The file or folder each dataset was read from, resolved (a dataset given as an
        object has none): what a movie's resume check and the viewer's file watch read,
        so neither runs the front end again to find them."""
        return dict(self.binding.files)

    def close(self) -> None:
        """Free the shader's arrays (its data on the device, unless another shader alive
        shares it); it cannot render after this. Also done when the shader is
        garbage-collected. No other shader's kernel is affected."""
        binding = getattr(self, "binding", None)
        if binding is not None:
            binding.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - Taichi may be gone at interpreter exit
            pass

    @property
    def compile_count(self) -> int:
        """How many times a Taichi kernel was built for this shader (cache loads included):
        each kernel Taichi made for a launch counts once."""
        self._note_built()
        return len(self._built)

    def _note_built(self) -> None:
        primal = getattr(self.kernel, "_primal", None)
        for made in (primal.compiled_kernels.values() if primal is not None else ()):
            if not any(made is seen for seen in self._built):
                self._built.append(made)

    def param_values(self, overrides: Mapping[str, object] | None = None
                     ) -> dict[str, ParamValue]:
        """The parameters' values: the defaults, `overrides` checked in their place (a
        transfer function's is checked too, and left to `transfer_values`)."""
        self.transfer_values(overrides)
        return self._numbers(overrides)

    def _numbers(self, overrides: Mapping[str, object] | None) -> dict[str, ParamValue]:
        """The numeric parameters' values (transfer functions left out, unchecked)."""
        numbers = {k: v for k, v in (overrides or {}).items()
                   if k not in self.transfer_functions}
        return param_values(self.params, numbers, self.path.name)

    def transfer_values(self, overrides: Mapping[str, object] | None = None
                        ) -> dict[str, TransferFunction]:
        """Each transfer function a render with `overrides` shows: the one given there (a
        preset, a .json, .png or .npy file, points, a `TransferFunction`), else its
        own. A ValueError names what cannot be one."""
        from .binding import declared_transfer

        shown = dict(self.transfer_functions)
        for name, value in (overrides or {}).items():
            if name in shown:
                try:
                    shown[name] = declared_transfer(self.table.dataset(name).options, value,
                                                    None)
                except ValueError as err:  # a file's error names the file
                    raise ValueError(str(err) if ": error: " in str(err) else
                                     f"{self.path.name}: transfer function '{name}': "
                                     f"{err}") from None
        return shown

    def set_data(self, name: str, value: object) -> bool:
        """Replace the values of dataset `name` with `value` (anything `load(datasets=...)`
        takes, read with the declared options) on the same grid and at the same place in
        the scene; anything else is a ValueError that says what differs. The kernel stays
        (it never recompiles: `Binding.set_data`, docs/python.md), and renders equal a
        fresh `load` with the new data. Returns False (the kernel was kept)."""
        self._check_open()
        self.binding.set_data(name, value)
        return False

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
        the pieces are sized by what a pixel costs now (`pieces.launch_in_pieces`). The
        image equals `render`'s."""
        camera = kwargs.pop("camera", None)
        image = self._begin(width, height, **(camera.render_kwargs() if camera else {}),
                            **kwargs)
        out = np.empty((height, width, 4), np.float32)
        self.warm_up()
        launch_in_pieces(width, height, lambda piece: self._launch_region(image, out, *piece),
                         budget, stop, restart=lambda: self.context.counters.fill(0))
        return self._finish(image, out)

    def render(self, width: int = 512, height: int = 512, *, yaw: float = 0.0,
               pitch: float = 0.0, distance: float | None = DEFAULT_DISTANCE,
               fov: float = DEFAULT_FOV,
               pan: Sequence[float] = (0.0, 0.0), view: str | None = None, time: float = 0.0,
               params: Mapping[str, object] | None = None,
               background: Sequence[float] = (0.0, 0.0, 0.0),
               rows: tuple[int, int] | None = None,
               cols: tuple[int, int] | None = None, camera: Camera | None = None) -> Frame:
        """Render one frame. Nothing here recompiles: it writes uniforms and launches.

        The camera is the keywords yaw ... view, or a `camera.Camera` of the same fields
        in their place (the viewer's, a movie path's frame). Without a `distance`, the
        camera frames the box (`framing_distance`: 90 % of the image at yaw 0, pitch 0,
        the same distance at every yaw and pitch).
        `rows=(top, bottom)` and `cols=(left, right)` render only that part of the
        width x height image (`rgba` of shape (bottom - top, right - left, 4)): the same
        pixels as the full image has there, for rendering a frame in pieces."""
        if camera is None:
            camera = Camera(yaw, pitch, distance, fov, (pan[0], pan[1]), view)
        image = self._begin(width, height, **camera.render_kwargs(), time=time, params=params,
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
            began = perf_counter()
            self._launch(np.empty((0, 1, 4), np.float32))
            self.compile_seconds = perf_counter() - began
            self._ready = True

    def arrive(self, side: side_read.SideRead | None = None) -> None:
        """The values of the volumes that waited for them (`later`: read aside while the
        kernel compiled, `side_read`) into their arrays; their warnings join the
        shader's."""
        self.binding.arrive(side)
        self.warnings = [*self._compiler_warnings, *self.binding.warnings]

    def prefetch(self, time: float = 0.0, params: Mapping[str, object] | None = None) -> int:
        """Frames on demand: upload now the frames a render at `time` (with `params`) will
        read, so that render uploads none. Only into slots the last render's frames do not
        hold (a dataset without enough of them is left as it is). The viewer calls it
        while playing, once a frame is shown; how many frames it uploaded."""
        if not self.on_demand or self.binding.closed:
            return 0
        self._write_uniforms(time, params)
        return self.binding.prefetch()

    def _check_open(self) -> None:
        if self.binding.closed:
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
        self.binding.frames_wanted()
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
            image.metadata, frames=self.binding.frames_shown(),
            # pixels whose colour is NaN or infinite: magenta in PNG and on screen
            not_finite=int(not_finite(out).sum()))
        if self.transfer_functions:
            metadata["transfer_functions"] = {
                name: self.datasets[name].metadata["transfer_function"].to_json()
                for name in self.transfer_functions}
        if self.counts_samples:
            evaluated, skipped, elided = (int(v) for v in self.context.counters.to_numpy())
            metadata["samples"] = {"evaluated": evaluated, "skipped": skipped,
                                   "queries_elided": elided}
        return Frame(out, metadata)

    def _write_uniforms(self, time: float, params: Mapping[str, object] | None) -> dict:
        """T and the parameters (checked, defaults filled in) into the uniform arrays."""
        shown = self.transfer_values(params)  # once: a file given is read once a render
        values = self._numbers(params)
        self.binding.write_uniforms(time, [(self.params[k], v) for k, v in values.items()])
        for name, tf in shown.items():
            self.binding.show_transfer(name, tf)
        return values

    def _launch(self, out: np.ndarray) -> None:
        import taichi as ti

        self.launches += 1
        try:
            self.kernel(out, *self.context.arrays)
        except ti.TaichiCompilationError as err:
            raise ShaderRuntimeError(_taichi_error_at_shader_line(err, Path(self.name),
                                                                  self.module)) from err
        self._note_built()

    # conveniences: the clients they call import this module, not the other way round
    def movie(self, output: str | Path | None = None, **options):
        """`offline.movie.shader_movie(self, output, **options)`: frames at T = start +
        i / fps, the camera orbiting or following a path (docs/movies.md); written to
        `output` (.mp4, .gif, a folder of frames) or returned as RGBA arrays."""
        from .offline.movie import shader_movie

        return shader_movie(self, output, **options)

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


@dataclass
class _Image:
    """What the launches of one image share (`Shader._begin`)."""

    width: int
    height: int
    camera: np.ndarray
    metadata: dict


def load(path: str | Path, arch: str = "cpu",
         datasets: Given | None = None, skip: bool = True,
         count_samples: bool = False, max_memory: int | str | None = None,
         reuse: Reuse | None = None, quick: bool = False) -> Shader:
    """Compile the shader at `path` (or import a `*.ti.py` module) and bind its data.

    `datasets` maps declared dataset names to what replaces the declared path: a path
    (relative paths in the shader are relative to its folder; these to the caller's), a
    `Dataset` already read (the viewer's reload reuses them), or data in memory (a NumPy
    array, `shadie_ti.volume(array, ...)`, a nibabel or SimpleITK image, pydicom
    datasets: docs/python.md), read as its file would be; or a function of each
    declaration (`module_table.DatasetEntry`: name, kind, declared path, options)
    returning such a value, or None to read the declared file.
    `skip=False` compiles without empty-space skipping (the same image, every sample
    evaluated: for comparison); `count_samples=True` compiles loops that count the samples
    they evaluate and skip and the queries they do not make, reported in
    `Frame.metadata["samples"]` (slower).
    `max_memory` (bytes, or '512M', '2G'; on CUDA the GPU's free memory by default) bounds
    the device memory of the datasets: 4D ones whose frames depend only on T and
    parameters then keep only the frames a render reads there (frames on demand,
    docs/data.md). `reuse(file, entry)` may give a `Dataset` read before from that file
    (resolved) with that declaration (`module_table.DatasetEntry`), in place of reading
    it again: the viewer's reload passes the datasets whose files have not changed. Raises
    `CompileError` (diagnostics), `DataError` or `ShaderRuntimeError`; a dataset value of
    no accepted type is a `ValueError`.
    `quick=True` compiles a kernel for one picture or a few: a 4D query reads its two
    frames in a loop, not in two copies of the query's code, so a shader of 4D queries
    compiles sooner (`dose4d_cut.py`: 1.28 s against 1.83 s) and renders the same bits,
    its frames 12-15 % slower (docs/compiled.md, "Loops, not copies"). `shadie render` up
    to 512x512 and the viewer's first kernel use it.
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
                 max_memory=max_memory, reuse=reuse, quick=quick,
                 table=None if path.name.endswith(".ti.py") else compiled.table)


def compile_source(text: str, name: str = "shader.py", arch: str = "cpu",
                   datasets: Mapping[str, object] | None = None, skip: bool = True,
                   count_samples: bool = False, folder: str | Path | None = None,
                   max_memory: int | str | None = None, quick: bool = False) -> Shader:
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
                   base, count_samples, record_paths=True, max_memory=max_memory,
                   quick=quick, table=compiled.table)
    shader.name = name
    return shader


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
          datasets: Given | None, folder: Path, count_samples: bool,
          record_paths: bool = False, max_memory: int | str | None = None,
          reuse: Reuse | None = None, quick: bool = False,
          table: ModuleTable | None = None) -> Shader:
    """Import the generated module, check its table, read and place its datasets
    (declared paths relative to `folder`), build the Shader. `record_paths`: list every
    dataset file read in `data_paths`, not only the overridden ones (a shader without a
    folder). `table`: the module's table as the compiler made it, where there is one: the
    declarations are then read first, and the imports the module needs (Taichi, the
    query library) are made while a helper process reads headers (`forking.meanwhile`)."""
    from .to_taichi.loader import import_module

    aside = side_read.wanted(arch)  # before Taichi starts: a reader may be forked
    if not aside:
        init_taichi(arch)
    early = aside and table is not None
    if early:
        assert table is not None
        with meanwhile(*_imports_of(table)):
            loaded, paths, files = read_declared(path, table, datasets, folder, record_paths,
                                                 reuse)
    import_taichi()  # (done already where it was done meanwhile, or Taichi started)
    module = import_module(module_file)
    if not hasattr(module, "SHADIE") or not hasattr(module, "build"):
        raise ShaderRuntimeError(f"{path}: error: a .ti.py module must define SHADIE and "
                                 "build(ctx), as `shadie compile` writes them")
    try:
        read_table = ModuleTable.read(module.SHADIE)
    except ModuleTableError as err:
        raise ShaderRuntimeError(f"{path}: error: {err}") from None
    if table is None or not early:  # (early: table is not None)
        loaded, paths, files = read_declared(path, read_table, datasets, folder, record_paths,
                                             reuse)
    elif read_table.datasets != table.datasets:  # the compiler's own module: never
        raise ShaderRuntimeError(f"{path}: error: {module_file} declares other datasets "
                                 "than its shader")
    table = read_table
    scene = place(loaded)
    # the readers' warnings (what a file lacked and what was assumed), after the compiler's
    warnings = [*warnings, *(DataWarning(text) for data in loaded.values()
                             for text in data.metadata.get("warnings", ())),
                *map(DataWarning, frame_of_reference_warnings(loaded, path))]
    budget = parse_size(max_memory) if max_memory is not None else None
    aside = aside and side_read.wanted(arch)  # (a hand-written module may start Taichi)
    jobs = side_read_jobs(table, loaded, frames_on_demand(path, table, loaded, arch, budget)
                          ) if aside else {}
    # the volumes' values read in a second process while the kernel compiles here
    with side_read.SideRead(jobs) if side_read.worth_it(jobs) else nullcontext() as side:
        got_arch = init_taichi(arch)
        shader = Shader(path, module, table, loaded, scene, got_arch, warnings, count_samples,
                        budget, later=tuple(side.jobs) if side is not None else (),
                        quick=quick)
        if side is not None:
            try:
                shader.warm_up()
                shader.arrive(side)
            except BaseException:
                shader.close()
                raise
    shader.binding.overrides, shader.binding.files = paths, files
    return shader


def _imports_of(table: ModuleTable) -> list:
    """What a generated module and its declarations will import in this process: Taichi
    and the query library, and pydicom for a structure set's ROI (`forking.meanwhile`)."""
    import importlib

    work: list = [import_taichi, lambda: importlib.import_module("shadie_ti.to_taichi.lib"),
                  lambda: importlib.import_module("shadie_ti.to_taichi.footer")]
    if any(d.options.get("roi") is not None for d in table.datasets):
        work.append(lambda: importlib.import_module("pydicom"))
    return work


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
