"""The viewer's state and its frame step, independent of the window that shows it.

`Viewer.step(Input) -> Shown` is one frame: it applies the keys pressed and the
drags in progress (camera.py), the panel's changes (controls.py), advances the time
when playing, reloads the shader when its file or data changed (watch.py), and
renders one bounded piece of the view (progressive.py). The window front (ggui.py,
legacy.py) polls the real input into an `Input`; the tests build `Input`s by hand.

Keys: a parameter's key selects it, Tab cycles, Up/Down step it (Left/Right finely),
space plays and pauses T, Backspace resets the camera, Return saves the view at full
resolution beside the shader (PNG, or EXR with `--exr`) and prints the `shadie
render` command that reproduces it, Escape quits.

A client of the public API only (`shadie_ti.load`, `Shader.render`, `Shader.params`).
"""

from __future__ import annotations

import shlex
import sys
import time as clock
from dataclasses import dataclass, field
from pathlib import Path

from ..ast_types import CompileError, render_all
from ..pieces import PIECE_SECONDS
from .camera import Camera, Drag
from .controls import Values
from .loading import Counts, DataCache, load_reusing
from .progressive import Progressive, Shown
from .transfer_editor import TransferEditor
from .watch import Watcher
from .workers import LoadFailed, Pool, RemoteShader, WorkerDied

#: keys the viewer itself uses (parameter keys are letters)
KEYS = {"Tab": "cycle", "Up": "up", "Down": "down", "Left": "left", "Right": "right",
        " ": "play", "BackSpace": "reset", "Return": "save", "Escape": "quit"}
#: the time slider's span when no 4D dataset says how long its cycle is
DEFAULT_SPAN = 10.0
#: the most seconds a frame waits, while a render process compiles, so that the compile
#: has a core of its own (on 2 cores the view's renders would otherwise halve its speed)
LOADING_YIELD = 0.1
#: seconds the window size must stay the same before the render size follows it
RESIZE_SETTLE = 0.25


@dataclass
class Input:
    """One frame's input: window size in pixels, cursor in window fractions (y up), the
    mouse buttons and modifiers held ('LMB', 'RMB', 'MMB', 'Shift'), the keys pressed
    since the last frame, the clock, and the values the panel's widgets changed
    (control labels, or '@time', '@speed', '@play')."""

    size: tuple[int, int]
    cursor: tuple[float, float] = (0.5, 0.5)
    held: frozenset[str] = frozenset()
    keys: tuple[str, ...] = ()
    now: float = 0.0
    widgets: dict[str, object] = field(default_factory=dict)


#: a save whose shader's last kernel with skipping took this many seconds or more to
#: compile loads without skipping first (`Viewer._start_save`). Measured here with render
#: processes, 5 saves each: at 2 s, `lung_phases.py`'s new picture came 1.9 s after the
#: save (3.2 s with skipping at once) and `dose_margin.py`'s 2.5 s (3.7 s), while
#: `mip.py`, `implicit_phong.py` and `tf_phong.py` loaded with skipping at once (1.7-1.9 s)
#: and refined in 2.1-2.7 s; at 1.5 s these three went without skipping first, and
#: refined in 4.1-4.7 s
SLOW_COMPILE = 2.0


def _swaps(table) -> bool:
    """Whether a shader (its module table) has a kernel that compiles sooner than its
    full one, to show first: one without empty-space skipping where it skips, a quick one
    where it reads a 4D dataset (`load(..., skip=False, quick=True)`)."""
    return table is not None and (bool(table.skipping) or any(
        d.kind == "data4d" for d in table.datasets))


def _message(err: Exception) -> str:
    if isinstance(err, CompileError):
        return "\n".join(d.header for d in err.diagnostics if d.severity == "error")
    return str(err).strip()


class Viewer:
    def __init__(self, path: str | Path, *, arch: str = "cpu",
                 datasets: dict[str, str] | None = None, sets: dict[str, object] | None = None,
                 time: float = 0.0, progressive: bool = False, exr: bool = False,
                 size: tuple[int, int] = (512, 512), log=None,
                 max_memory: int | None = None, workers: bool = False):
        self.path = Path(path)
        self.arch = arch
        self.max_memory = max_memory
        self.overrides = dict(datasets or {})
        self.exr = exr
        self.log = log or (lambda line: print(line, file=sys.stderr))
        self.cache: DataCache = {}
        #: the editor's histogram, kept per device array and range
        self._counts = Counts()
        #: with render processes, the first shader is loaded here without empty-space
        #: skipping and quick (a 4D query's frames in a loop: `shadie_ti.load`), a kernel
        #: that compiles sooner, so the first picture comes sooner; once that picture
        #: shows, the same shader with skipping, in full, is loaded in a render process
        #: and swapped in (the same image; docs/viewer.md): True until that load starts.
        #: A shader that neither skips nor reads 4D data is the same kernel either way
        #: (`_swaps`): no swap
        self._unskipped = workers and self._swappable()
        #: the shader shown came from a save, without skipping: its upgrade waits until
        #: its picture is done (so the upgrade's compile does not slow the refinement)
        self._upgrade_when_done = False
        #: the load in flight is that one (not a save's)
        self._upgrading = False
        #: the load in flight is a save's without skipping (`_start_save`)
        self._saved_unskipped = False
        #: seconds the last kernel with skipping took to compile in a render process
        #: (None: none yet)
        self._skip_compile: float | None = None
        # the first load's errors go to the caller
        self.shader = self._load(skip=not self._unskipped, quick=self._unskipped)
        #: render processes (workers.py): a save compiles the new shader in one while the
        #: shader shown renders; None: everything in this process
        self.pool = Pool(arch, self.overrides, max_memory) if workers else None
        #: what to do with the load in flight when it ends, the file having changed since
        #: it started: None (show it), 'again' (load the file again), 'drop' (the file
        #: has an error now, shown)
        self._then: str | None = None
        self.values = Values(self.shader.params, self.shader.param_values(sets))
        #: transfer functions shown in place of the declared ones (`--set tf=...`, edits)
        self.transfer: dict[str, object] = {
            name: value for name, value in (sets or {}).items()
            if name in self.shader.transfer_functions}
        #: the editor's histogram is made in the step after the first picture (`step`):
        #: 2 before it, 1 in that step, then 0
        self.editor = self._editor(counted=False)
        self._count_later = 2 if self.editor is not None else 0
        #: the cursor while no button was held, and a drag's start (`_edit`)
        self._hover: tuple[float, float] = (0.5, 0.5)
        self._anchor: tuple[tuple[float, float], tuple[float, float]] = ((0, 0), (0, 0))
        self.home = Camera(distance=self.shader.framing_distance(*size))
        self.camera = self.home
        self.time, self.speed, self.playing = float(time), 1.0, False
        self.progressive = Progressive(2 if progressive else 1)
        self.size = size
        self._size_seen = (size, 0.0)
        self.drag: Drag | None = None
        self.drag_buttons: frozenset[str] = frozenset()
        self.panel = (0.0, 0.0, 0.0, 0.0)  # x, y from the top, width, height (fractions)
        self.error: str | None = None
        self.saved: list[tuple[Path, str]] = []
        self.frames: dict[str, float] = {}
        self.quit = False
        self.fps = 0.0
        self._last_now: float | None = None
        self.watcher = Watcher(self._watched())

    # ------------------------------------------------------------------ loading

    def _load(self, skip: bool = True, quick: bool = False):
        """A load in this process (`loading.load_reusing`): the first, or every one without
        render processes."""
        return load_reusing(self.path, self.cache, arch=self.arch, datasets=self.overrides,
                            max_memory=self.max_memory, skip=skip, quick=quick)

    def _swappable(self) -> bool:
        """Whether a kernel of the shader that compiles sooner exists (`_swaps`; its
        generated module, without Taichi: 20-70 ms for the shipped shaders)."""
        from ..pipeline import compile as front_end

        try:
            table = front_end(self.path, stop_after="emit").table
        except Exception:  # noqa: BLE001 - the load that follows says what is wrong
            return False
        return _swaps(table)

    def _start_save(self, swaps: bool | None = None) -> None:
        """Load the saved file in the spare. Where it has a kernel that compiles sooner
        (`_swaps`) and the last full kernel took `SLOW_COMPILE` seconds or more to
        compile, that one first (without skipping, quick: the new picture comes sooner),
        then, once that picture is done, the full one (`_upgrade`: the same image); a
        shader that compiles sooner loads in full at once (its pictures refine fastest
        so)."""
        assert self.pool is not None
        swaps = self._swappable() if swaps is None else swaps
        slow = self._skip_compile is None or self._skip_compile >= SLOW_COMPILE
        first_unskipped = swaps and slow
        self.pool.start(self.path, self.shader, skip=not first_unskipped,
                        quick=first_unskipped)
        self._saved_unskipped = first_unskipped

    def _editor(self, counted: bool = True) -> TransferEditor | None:
        """The editor of the shader's first transfer function, over the histogram of its
        first volume (read from the device: no file is read again; `counted=False`: none
        yet, `_count`)."""
        if not self.shader.transfer_functions:
            return None
        name = next(iter(self.shader.transfer_functions))
        tf = self.shader.transfer_values(self.transfer)[name]
        editor = TransferEditor(name, tf)
        if counted:
            self._count(editor)
        return editor

    def _count(self, editor: TransferEditor) -> None:
        """The editor's histogram, of the data of the shader shown."""
        lo, hi = editor.tf.lo, editor.tf.hi
        editor.counts = self.shader.histogram(lo, hi) if isinstance(
            self.shader, RemoteShader) else self._counts(self.shader, lo, hi)

    def _transfer_key(self, key: str) -> bool:
        """The transfer function's key shows or hides its editor."""
        if self.editor is None:
            return False
        declared = self.shader.table.dataset(self.editor.name).options.get("key")
        if isinstance(declared, str) and key.lower() == declared.lower():
            self.editor.visible = not self.editor.visible
            return True
        return False

    def _edit(self, inp: Input, buttons: frozenset[str]) -> bool:
        """A press, drag or release in the editor's strip; whether it took the mouse."""
        editor = self.editor
        if editor is None or not editor.visible or self.drag is not None:
            return False
        # GLFW hides the cursor while a button is held and may report a jump as it does:
        # a press lands where the cursor was last seen free (or, with no such frame, where
        # it is), drags follow its moves
        where = self._hover if editor.inside(self._hover) else inp.cursor
        if not editor.dragging and not (buttons and not self.drag_buttons
                                        and editor.inside(where)):
            return False
        if buttons and not self.drag_buttons:
            self._anchor = (where, inp.cursor)
            editor.press(where, "RMB" if "RMB" in buttons else "LMB")
        elif buttons:
            (x, y), (cx, cy) = self._anchor
            editor.drag((x + inp.cursor[0] - cx, y + inp.cursor[1] - cy))
        else:
            editor.release()
        self._edited()
        return True

    def _edited(self) -> None:
        if self.editor is not None and self.editor.changed:
            self.transfer[self.editor.name] = self.editor.tf
            self.editor.changed = False

    @property
    def params(self) -> dict[str, object]:
        """What a render takes as `params`: the panel's values and the transfer functions
        shown."""
        return {**self.values.values, **self.transfer}

    def _watched(self) -> list[Path]:
        """The shader and the files its data came from (`Shader.data_paths`)."""
        return [self.path, *self.shader.data_paths.values()]

    def reload(self) -> bool:
        """Load the shader again (and wait for it); on an error keep the last good one
        and show why."""
        if self.pool is None:
            try:
                shader = self._load()
            except Exception as err:  # noqa: BLE001 - `_failed` re-raises the unexpected
                return self._failed(err)
            self._show(shader)
            return True
        if self.pool.loading is None:
            self.pool.start(self.path, self.shader)
        while (got := self.pool.finished()) is None:
            clock.sleep(0.005)
        return self._loaded(got)

    def _changed(self) -> None:
        """The shader or its data changed: in this process, load now; with render
        processes, start the load in the spare (`_poll_load` shows it when it is done)."""
        if self.pool is None:
            self.reload()
            return
        from ..pipeline import ShaderFileError
        from ..pipeline import compile as front_end

        busy = self.pool.loading is not None
        try:  # here, so that its diagnostics show even while the spare is busy
            table = front_end(self.path, stop_after="emit").table
        except (CompileError, ShaderFileError) as err:
            self._failed(err)
            self._then = "drop" if busy else None
            return
        self._unskipped = False  # an upgrade not yet started is for a shader now old
        if busy:
            self._then = "again"
        else:
            self._start_save(_swaps(table))

    def _poll_load(self) -> None:
        if self.pool is None or (got := self.pool.finished()) is None:
            return
        upgrade, self._upgrading = self._upgrading, False
        unskipped, self._saved_unskipped = self._saved_unskipped, False
        then, self._then = self._then, None
        if then is not None:  # what was loaded is already old
            if isinstance(got, RemoteShader):
                got.close()
            if then == "again":
                self._start_save()
            return
        if self._loaded(got, same=upgrade) and unskipped:
            self._unskipped = self._upgrade_when_done = True  # `step` starts the upgrade
        elif isinstance(got, RemoteShader) and not unskipped:
            self._skip_compile = got.compile_seconds  # a kernel with skipping: its compile

    def _upgrade(self) -> None:
        """The shader shown was loaded here without skipping: load it again, with skipping,
        in a render process (`_poll_load` swaps it in, `_show(same=True)`)."""
        assert self.pool is not None
        self._unskipped = self._upgrade_when_done = False
        try:
            self.pool.start(self.path, self.shader)
        except WorkerDied as err:  # the shader shown stays: the same image, slower
            self.log(f"no render process: {err}")
            return
        self._upgrading = True

    def _loaded(self, got, same: bool = False) -> bool:
        if isinstance(got, Exception):
            return self._failed(got)
        local = not isinstance(self.shader, RemoteShader)
        self._show(got, same)
        if local:  # this process renders no more: its data can go
            self.cache.clear()
        return True

    def _failed(self, err: Exception) -> bool:
        from ..pipeline import ShaderFileError
        from ..runtime import ShaderRuntimeError
        from ..volumes4d import DataError

        if isinstance(err, CompileError):
            self.error = _message(err)
            self.log(render_all(err.diagnostics, err.source))
        elif isinstance(err, LoadFailed):
            self.error = str(err)
            self.log(err.log)
        elif isinstance(err, (ShaderFileError, DataError, ShaderRuntimeError, ValueError,
                              OSError)):
            self.error = _message(err)
            self.log(self.error)
        else:
            raise err
        return False

    def _show(self, shader, same: bool = False) -> None:
        """Show `shader` in place of the one shown (closed); `same`: the shader shown with
        skipping (`_upgrade`), whose pictures are the ones shown, so the view goes on
        where it is."""
        values = Values(shader.params, shader.param_values())
        values.keep_from(self.values)
        old, self.shader, self.values = self.shader, shader, values
        # an edited transfer function stays while the shader declares it on the same range
        self.transfer = {name: tf for name, tf in self.transfer.items()
                         if _same_range(shader, name, tf)}
        before = self.editor
        # the same shader with skipping (`same`) shows the same data: the same histogram
        self.editor = self._editor(counted=not same or before is None or before.counts is None)
        if same and before is not None and self.editor is not None:
            self.editor.counts = before.counts
        old.close()
        self.error = None
        if same:
            return
        self.progressive.forget()
        self.watcher.watch(self._watched())
        self.log(f"reloaded {self.path}")

    def close(self) -> None:
        """Close the shader shown and the render processes."""
        self.shader.close()
        if self.pool is not None:
            self.pool.close()

    # ------------------------------------------------------------------ one frame

    @property
    def span(self) -> float:
        """The time slider's range: one cycle of the 4D data (its frame times), else 10 s."""
        for data in self.shader.datasets.values():
            times = data.frame_times
            if data.frames and times and len(times) > 1:
                return float(times[-1] + (times[-1] - times[0]) / (len(times) - 1))
        return DEFAULT_SPAN

    def in_panel(self, cursor: tuple[float, float]) -> bool:
        """Over the panel: left of the view (x < 0), or in `panel`, a rectangle of the view
        (x, y from the top, width, height, in fractions) a front may set."""
        x, top, width, height = self.panel
        return cursor[0] < 0.0 or (x <= cursor[0] <= x + width
                                   and top <= 1.0 - cursor[1] <= top + height)

    def step(self, inp: Input) -> Shown:
        if self._last_now is not None and inp.now > self._last_now:
            self.fps = 0.8 * self.fps + 0.2 / (inp.now - self._last_now)
        dt = 0.0 if self._last_now is None else max(inp.now - self._last_now, 0.0)
        self._last_now = inp.now
        for key in inp.keys:
            self.key(key)
        self._drags(inp)
        self._widgets(inp.widgets)
        if self.playing and self.shader.uses_time:
            self.time = (self.time + dt * self.speed) % self.span
        if self.watcher.changed():
            self._changed()
        self._poll_load()
        self._follow_size(inp.size, inp.now)
        shown = self.render_step()
        if self._count_later == 1:  # after the first picture shows: 0.2-1 s for the phases
            if self.editor is not None and self.editor.counts is None:
                self._count(self.editor)
        self._count_later = max(self._count_later - 1, 0)
        if self._unskipped and self.pool is not None and self.pool.loading is None and (
                not self._upgrade_when_done or shown.state == "done"):
            self._upgrade()  # the picture shows: now the kernel with skipping
        if self.pool is not None and self.pool.loading is not None:
            # a render process compiles: leave it a core (a frame's time each frame)
            clock.sleep(min(shown.rendered, LOADING_YIELD))
        if self.pool is not None and shown.state == "done" and self.pool.loading is None \
                and self.pool.wants_spare(self.shader):
            self.pool.prewarm(self.path, self.shader)  # the next save's process, ready
        if self.playing and self.shader.uses_time and self.shader.on_demand and dt > 0:
            # frames on demand: the next step's frames go up now, once this one is done
            ahead = (self.time + dt * self.speed) % self.span
            self.shader.prefetch(ahead, params=self.params)
        return shown

    def _follow_size(self, size: tuple[int, int], now: float) -> None:
        """Render at the window's size once it has stopped changing (a resize drag would
        otherwise render, and cache for display, every size it passes)."""
        if size != self._size_seen[0]:
            self._size_seen = (size, now)
        elif size != self.size and now - self._size_seen[1] >= RESIZE_SETTLE:
            self.size = size

    def key(self, key: str) -> None:
        action = KEYS.get(key)
        if action is None:
            if len(key) == 1 and key.isalpha() and not self._transfer_key(key):
                self.values.select_key(key.lower())
            return
        if action == "cycle":
            self.values.cycle()
        elif action in ("up", "down", "left", "right"):
            self.values.step(1 if action in ("up", "right") else -1,
                             fine=action in ("left", "right"))
        elif action == "play" and self.shader.uses_time:
            self.playing = not self.playing
        elif action == "reset":
            self.camera = self.home
        elif action == "save":
            self.save()
        elif action == "quit":
            self.quit = True

    def _drags(self, inp: Input) -> None:
        buttons = inp.held & {"LMB", "RMB", "MMB"}
        if not buttons:
            self._hover = inp.cursor  # where the cursor is while no button is held
        if self._edit(inp, buttons):
            self.drag_buttons = buttons
            return
        if self.drag is None and buttons and not self.drag_buttons:
            if not self.in_panel(inp.cursor):  # a drag on the panel moves its widgets
                mode = "zoom" if "RMB" in buttons else "pan" if (
                    "MMB" in buttons or "Shift" in inp.held) else "orbit"
                self.drag = Drag(mode, inp.cursor)
        elif self.drag is not None:
            if buttons:
                width, height = self.size
                self.camera = self.drag.move(self.camera, inp.cursor, width / height)
            else:
                self.drag = None
        self.drag_buttons = buttons

    def _widgets(self, changes: dict[str, object]) -> None:
        for label, value in changes.items():
            if label == "@time":
                self.time = float(value) % self.span  # type: ignore[arg-type]
            elif label == "@speed":
                self.speed = float(value)  # type: ignore[arg-type]
            elif label == "@play":
                self.playing = bool(value)
            elif label == "@tf_colour" and self.editor is not None:
                self.editor.set_colour(value)  # type: ignore[arg-type]
                self._edited()
            elif label == "@tf_preset" and self.editor is not None:
                self.editor.use_preset(str(value))
                self._edited()
            else:
                for control in self.values.controls:
                    if control.label == label:
                        self.values.set(control, value)  # type: ignore[arg-type]

    def view_key(self) -> tuple:
        params = tuple(sorted((k, v) for k, v in self.values.values.items())) + tuple(
            sorted((k, repr(v)) for k, v in self.transfer.items()))
        return (id(self.shader), self.size, self.camera, params,
                self.time if self.shader.uses_time else None)

    def render(self, width: int, height: int, rows=None):
        kwargs = dict(self.camera.render_kwargs(), time=self.time, params=self.params)
        cost = self.progressive.cost
        if rows is None and (cost is None or cost * width * height > PIECE_SECONDS):
            # a whole image that may be slow (nothing measured yet, or a runaway shader):
            # in bounded pieces, so Ctrl-C and SIGTERM take effect between them
            frame = self.shader.render_in_pieces(width, height, **kwargs)
        else:
            frame = self.shader.render(width, height, rows=rows, **kwargs)
        # a band of rows that misses the volume reports no frame: keep what others reported
        self.frames.update(frame.metadata.get("frames", {}))
        return frame.rgba

    def render_step(self) -> Shown:
        from ..runtime import ShaderRuntimeError

        width, height = self.size
        try:
            return self.progressive.step(self.render, width, height, self.view_key())
        except ShaderRuntimeError as err:
            self.error = _message(err)
            self.progressive.forget()
            if isinstance(err, WorkerDied) and isinstance(self.shader, RemoteShader):
                # its process is gone: load the shader again in another
                assert self.pool is not None
                self.pool.forget(self.shader.worker)
                try:
                    if self.pool.loading is None:
                        self.pool.start(self.path, self.shader)
                except WorkerDied as again:  # none starts: the error says so
                    self.error = _message(again)
            assert self.progressive.shown is not None
            return self.progressive.shown

    # ------------------------------------------------------------------ output

    def save(self) -> Path:
        """The view at full resolution beside the shader, and the `shadie render` command
        that makes the same file."""
        width, height = self.size
        suffix = ".exr" if self.exr else ".png"
        stem = self.path.name.removesuffix(".py").removesuffix(".ti")
        n = 1
        while (self.path.parent / f"{stem}-view{n}{suffix}").exists():
            n += 1
        out = self.path.parent / f"{stem}-view{n}{suffix}"
        frame = self.shader.render_in_pieces(width, height, **self.camera.render_kwargs(),
                                             time=self.time, params=self.params)
        frame.save(out)
        # each transfer function shown, beside the view: its points (JSON) and its table
        kept = {}
        for name, tf in self.shader.transfer_values(self.transfer).items():
            if name in self.transfer:
                kept[name] = tf.save_json(out.with_name(f"{out.stem}-{name}.json"))
                tf.save_png(out.with_name(f"{out.stem}-{name}.png"))
        command = self.command(out, kept)
        self.saved.append((out, command))
        print(command, flush=True)
        self.log(f"saved {out}")
        return out

    def command(self, out: Path, transfer: dict[str, Path] | None = None) -> str:
        c = self.camera
        width, height = self.size
        parts = ["shadie", "render", str(self.path), "-o", str(out), f"--size={width}x{height}",
                 f"--yaw={c.yaw!r}", f"--pitch={c.pitch!r}", f"--distance={c.distance!r}",
                 f"--fov={c.fov!r}", f"--pan={c.pan[0]!r},{c.pan[1]!r}", f"--time={self.time!r}"]
        for name, value in self.values.values.items():
            if isinstance(value, bool):
                text = "true" if value else "false"
            elif isinstance(value, tuple):
                text = ",".join(repr(float(v)) for v in value)
            else:
                text = repr(value)
            parts.append(f"--set={name}={text}")
        parts += [f"--set={name}={path}" for name, path in (transfer or {}).items()]
        parts += [f"--data={name}={path}" for name, path in self.overrides.items()]
        if self.arch != "cpu":
            parts.append(f"--arch={self.arch}")
        return " ".join(shlex.quote(p) for p in parts)

    # ------------------------------------------------------------------ what the panel shows

    def status(self, shown: Shown | None) -> list[str]:
        width, height = self.size
        lines = [f"{self.path.name}  {width}x{height}"]
        if shown is not None:
            state = {"coarse": f"1/{shown.factor} resolution", "done": "full resolution",
                     "refining": f"refining {100 * shown.done_rows // max(height, 1)} %"}
            took = f"{1000 * shown.rendered:.0f} ms" if shown.rendered else "idle"
            lines.append(f"{state[shown.state]}, {took}, {self.fps:.0f} fps")
        if self.pool is not None and self.pool.loading is not None:
            lines.append("compiling the full kernel..." if self._upgrading
                         else "compiling the saved shader...")  # in a render process
        if self.shader.uses_time:
            lines.append(f"T = {self.time:.2f} s, {'playing' if self.playing else 'paused'}"
                         " (space)")
            for name, data in self.shader.datasets.items():
                if data.frames:
                    at = self.frames.get(name)
                    shown_at = f"frame {at:.2f}" if at is not None else "frames vary"
                    lines.append(f"{name}: {shown_at} of {data.frames}")
        return lines

    @staticmethod
    def help() -> list[str]:
        return ["drag: turn  right-drag: zoom  shift-drag: pan",
                "Backspace: reset  Return: save  Esc: quit",
                "strip: drag a point, click adds one,",
                "right-click removes it; its key hides it"]


def _same_range(shader, name: str, tf: object) -> bool:
    """Whether `shader` declares a transfer function `name` over the range of `tf`."""
    declared = shader.transfer_functions.get(name)
    return declared is not None and (getattr(tf, "lo", declared.lo),
                                     getattr(tf, "hi", declared.hi)) == (declared.lo,
                                                                         declared.hi)


def now() -> float:
    return clock.monotonic()
