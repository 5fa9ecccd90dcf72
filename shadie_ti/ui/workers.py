"""Render processes: the viewer's shader keeps rendering while the next one compiles.

Taichi holds Python's lock while it compiles a kernel (1-3.5 s for the shipped shaders
on a 2-core CPU), so a viewer that compiled in its own process did not answer for that
long after each save. With render processes (`shadie view`'s default;
`--one-process` turns them off, docs/viewer.md):

- the first shader loads in the viewer's own process, as before: the first picture
  comes as soon as it can;
- once a picture is done, a render process starts and reads the shader's data (a
  "spare": `Pool.prewarm`);
- a save loads the new shader in the spare while the shader shown keeps rendering;
  once the new one is ready the viewer shows it, and the process that rendered the
  old one closes that shader and is the spare for the next save (its data kept, so an
  edit reads no file again).

A `RemoteShader` stands for a shader loaded in a render process: what the viewer reads
of a `Shader` (parameters, datasets, table, paths) comes with it, and a render is a
request answered with the `Frame`. Requests go over a socket, one at a time per
process, answered in order. A process dies with the viewer (it reads the end of its
socket, and on Linux the parent's death kills it).

    python -m shadie_ti.ui.workers FD ARCH     # a render process (the Pool starts it)
"""

from __future__ import annotations

import subprocess
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from ..camera import DEFAULT_FOV, framing_distance
from ..errors import ShaderRuntimeError

#: seconds `Worker.close` waits for a process to leave before killing it
EXIT_WAIT = 1.0


class WorkerDied(ShaderRuntimeError):
    """A render process ended (it crashed, or was killed): one line for the user."""


class LoadFailed(Exception):
    """A load or request refused in a render process: the line the viewer shows, and what
    it logs (the diagnostics as `shadie check` prints them)."""

    def __init__(self, message: str, log: str):
        super().__init__(message)
        self.log = log


@dataclass(frozen=True)
class DatasetInfo:
    """What the viewer reads of a `Dataset` in a render process."""

    dims: int
    rgba: bool
    frames: int
    frame_times: tuple[float, ...] | None


class Worker:
    """One render process and its socket. `send` a request (numbered), `done` and
    `result` read its reply; `call` is both."""

    def __init__(self, arch: str):
        import socket
        from multiprocessing.connection import Connection

        ours, theirs = socket.socketpair()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "shadie_ti.ui.workers", str(theirs.fileno()), arch],
            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, start_new_session=True)  # Ctrl-C reaches the viewer
        theirs.close()
        self.conn = Connection(ours.detach())
        self.sent = 0
        self.replies: dict[int, tuple] = {}

    def send(self, op: str, *args, reply: bool = True) -> int:
        """Send a request; its number (None is sent for one that wants no reply)."""
        self.sent += 1
        try:
            self.conn.send((self.sent if reply else None, op, args))
        except OSError:
            raise self._died() from None
        return self.sent

    def _receive(self) -> None:
        try:
            number, reply = self.conn.recv()
        except (EOFError, OSError):
            raise self._died() from None
        self.replies[number] = reply

    def _died(self) -> WorkerDied:
        code = self.process.poll()
        if code is None:
            self.process.kill()
            code = self.process.wait()
        return WorkerDied(f"the render process stopped (exit status {code}); save the "
                          "shader to load it again")

    def done(self, number: int) -> bool:
        """Whether request `number` has its reply (without waiting)."""
        while number not in self.replies and self.conn.poll(0):
            self._receive()
        return number in self.replies

    def result(self, number: int):
        """Request `number`'s value (waiting for it), or the error it raised."""
        while number not in self.replies:
            self._receive()
        status, *payload = self.replies.pop(number)
        if status == "ok":
            return payload[0]
        kind, message, log = payload
        if kind == "load":
            raise LoadFailed(message, log)
        if kind == "value":
            raise ValueError(message)
        raise ShaderRuntimeError(message)

    def call(self, op: str, *args):
        return self.result(self.send(op, *args))

    def close(self) -> None:
        if self.process.poll() is None:
            try:
                self.send("exit", reply=False)
                self.process.wait(EXIT_WAIT)
            except (WorkerDied, subprocess.TimeoutExpired):
                self.process.kill()
                self.process.wait()
        self.conn.close()


class RemoteShader:
    """A shader loaded in a render process, as the viewer uses a `Shader`."""

    def __init__(self, worker: Worker, described: dict):
        self.worker = worker
        self.path: Path = described["path"]
        self.name: str = described["name"]
        self.params = described["params"]
        self.transfer_functions = described["transfer_functions"]
        self.table = described["table"]
        self.datasets: dict[str, DatasetInfo] = described["datasets"]
        self.data_paths: dict[str, Path] = described["data_paths"]
        self.uses_time: bool = described["uses_time"]
        self.on_demand: bool = described["on_demand"]
        self.warnings: list[str] = described["warnings"]
        #: seconds the load took in its process (compile included), and its compile
        self.seconds: float = described["seconds"]
        self.compile_seconds: float | None = described["compile_seconds"]
        #: the Taichi kernels its load built (`Shader.compile_count`): one per load
        self.compile_count: int = described["compile_count"]
        self._box = described["box"]
        self.closed = False

    def param_values(self, overrides=None):
        return self.worker.call("param_values", overrides)

    def transfer_values(self, overrides=None):
        return self.worker.call("transfer_values", overrides)

    def framing_distance(self, width: int, height: int, fov: float = DEFAULT_FOV) -> float:
        lo, hi = self._box
        return framing_distance(lo, hi, width, height, fov)

    def render(self, width: int = 512, height: int = 512, **kwargs):
        return self.worker.call("render", width, height, kwargs)

    def render_in_pieces(self, width: int = 512, height: int = 512, **kwargs):
        return self.worker.call("render_in_pieces", width, height, kwargs)

    def prefetch(self, time: float = 0.0, params=None) -> None:
        self.worker.send("prefetch", time, params, reply=False)

    def histogram(self, lo: float, hi: float) -> list[int] | None:
        return self.worker.call("histogram", lo, hi)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            try:
                self.worker.send("retire", reply=False)
            except WorkerDied:
                pass


class Pool:
    """The viewer's render processes: at most two, one rendering the shader shown (when it
    is a `RemoteShader`), the other loading the next one."""

    def __init__(self, arch: str, datasets: dict[str, str], max_memory: int | None):
        self.arch = arch
        self.datasets = dict(datasets)
        self.max_memory = max_memory
        self.workers: list[Worker] = []
        #: the load in flight: its process and request number
        self.loading: tuple[Worker, int] | None = None

    def _spare(self, shown) -> Worker:
        """A process that does not render `shown`; started if there is none."""
        for worker in self.workers:
            if worker is not getattr(shown, "worker", None):
                return worker
        worker = Worker(self.arch)
        self.workers.append(worker)
        return worker

    def wants_spare(self, shown) -> bool:
        return all(worker is getattr(shown, "worker", None) for worker in self.workers)

    def prewarm(self, path: Path, shown) -> None:
        """Start a spare that reads the data of the shader at `path` (and then waits)."""
        self._spare(shown).send("prewarm", str(path), self.datasets, self.max_memory,
                                reply=False)

    def start(self, path: Path, shown, skip: bool = True, quick: bool = False) -> None:
        """Load the shader at `path` in a process that does not render `shown` (`skip`:
        with empty-space skipping; `quick`: a kernel for a short life, `shadie_ti.load`)."""
        for _ in range(2):  # a spare that died since its last request: another one
            worker = self._spare(shown)
            try:
                self.loading = (worker, worker.send("load", str(path), self.datasets,
                                                    self.max_memory, skip, quick))
                return
            except WorkerDied:
                self.forget(worker)
        raise WorkerDied("no render process could start")

    def finished(self) -> RemoteShader | Exception | None:
        """The load in flight once it is done: the shader, or why it failed; else None."""
        if self.loading is None:
            return None
        worker, number = self.loading
        try:
            if not worker.done(number):
                return None
            self.loading = None
            return RemoteShader(worker, worker.result(number))
        except WorkerDied as err:
            self.loading = None
            self.forget(worker)
            return err
        except (LoadFailed, ShaderRuntimeError, ValueError) as err:
            return err

    def wait_idle(self) -> None:
        """Wait until every process has done what it was sent (a spare's prewarm, say)."""
        for worker in self.workers:
            if self.loading is None or worker is not self.loading[0]:
                worker.call("ping")

    def forget(self, worker: Worker) -> None:
        """A process that died."""
        if worker in self.workers:
            self.workers.remove(worker)
            worker.close()

    def close(self) -> None:
        for worker in self.workers:
            worker.close()
        self.workers.clear()
        self.loading = None


# ---------------------------------------------------------------------- the process


def describe(shader, seconds: float) -> dict:
    """What a `RemoteShader` holds of `shader`."""
    return {
        "path": shader.path, "name": shader.name, "params": shader.params,
        "transfer_functions": shader.transfer_functions, "table": shader.table,
        "datasets": {name: DatasetInfo(data.dims, bool(data.rgba), int(data.frames),
                                       None if data.frame_times is None
                                       else tuple(float(t) for t in data.frame_times))
                     for name, data in shader.datasets.items()},
        "data_paths": shader.data_paths, "uses_time": bool(shader.uses_time),
        "on_demand": bool(shader.on_demand), "warnings": [str(w) for w in shader.warnings],
        "box": (shader.scene.box_lo, shader.scene.box_hi), "seconds": seconds,
        "compile_seconds": shader.compile_seconds,
        "compile_count": shader.compile_count}


class Server:
    """A render process's requests, by name: one shader at a time, and the data of the
    last load kept for the next. A shader the viewer no longer shows is kept until the
    next load here has shared its arrays on the device (nothing is uploaded again, and
    the editor's histogram of them is kept)."""

    def __init__(self, arch: str):
        from .loading import Counts

        self.arch = arch
        self.cache: dict = {}
        self.shader = None
        self.counts = Counts()

    def _load(self, path: str, datasets: dict, max_memory: int | None, warm: bool,
              skip: bool = True, quick: bool = False):
        from .loading import load_reusing

        shader = load_reusing(Path(path), self.cache, arch=self.arch, datasets=datasets,
                              max_memory=max_memory, warm=warm, skip=skip, quick=quick)
        self.close()  # after the load: the new shader shares the old one's arrays
        self.shader = shader
        return shader

    def load(self, path: str, datasets: dict, max_memory: int | None,
             skip: bool = True, quick: bool = False) -> dict:
        began = time.perf_counter()
        shader = self._load(path, datasets, max_memory, True, skip, quick)
        return describe(shader, time.perf_counter() - began)

    def prewarm(self, path: str, datasets: dict, max_memory: int | None) -> None:
        """Read the data, compile the shader (the first compile of a process is the
        slowest: its next one is the save's) and make the editor's histogram, for the
        next load."""
        try:
            shader = self._load(path, datasets, max_memory, True)
            for tf in shader.transfer_functions.values():
                self.counts(shader, tf.lo, tf.hi)
                break
        except Exception:  # noqa: BLE001 - the load that matters says why
            self.cache.clear()
            self.close()

    def ping(self) -> None:
        """Nothing: its answer says the requests before it are done."""

    def retire(self) -> None:
        """The viewer shows another shader: this one stays until the next load."""

    def close(self) -> None:
        if self.shader is not None:
            self.shader.close()
            self.shader = None

    def _shader(self):
        if self.shader is None:
            raise ShaderRuntimeError("no shader is loaded in this render process")
        return self.shader

    def param_values(self, overrides):
        return self._shader().param_values(overrides)

    def transfer_values(self, overrides):
        return self._shader().transfer_values(overrides)

    def render(self, width: int, height: int, kwargs: dict):
        return self._shader().render(width, height, **kwargs)

    def render_in_pieces(self, width: int, height: int, kwargs: dict):
        return self._shader().render_in_pieces(width, height, **kwargs)

    def prefetch(self, time_: float, params) -> None:
        if self.shader is not None:
            self.shader.prefetch(time_, params=params)

    def histogram(self, lo: float, hi: float):
        return self.counts(self._shader(), lo, hi)


def _failure(err: BaseException) -> tuple[str, str, str]:
    """A request's error as (kind, the line shown, the text logged)."""
    from ..ast_types import CompileError, render_all
    from ..pipeline import ShaderFileError
    from ..volumes4d import DataError

    if isinstance(err, CompileError):
        shown = "\n".join(d.header for d in err.diagnostics if d.severity == "error")
        return "load", shown, render_all(err.diagnostics, err.source)
    if isinstance(err, (ShaderFileError, DataError, OSError)):
        return "load", str(err).strip(), str(err).strip()
    if isinstance(err, ValueError):
        return "value", str(err).strip(), str(err).strip()
    if isinstance(err, ShaderRuntimeError):
        return "runtime", str(err).strip(), str(err).strip()
    text = "".join(traceback.format_exception(err))
    return "runtime", f"the render process failed: {type(err).__name__}: {err}", text


def serve(fd: int, arch: str) -> int:
    from multiprocessing.connection import Connection

    from ..forking import die_with_parent
    from ..runtime import import_taichi

    die_with_parent()  # the kernel kills this process when the viewer's ends
    conn = Connection(fd)
    # Taichi imported now, started by the first load: before it, that load may read its
    # volumes in a second process while its kernel compiles (side_read.py)
    import_taichi()
    server = Server(arch)
    while True:
        try:
            number, op, args = conn.recv()
        except (EOFError, OSError):
            return 0
        if op == "exit":
            return 0
        try:
            reply: tuple = ("ok", getattr(server, op)(*args))
        except Exception as err:  # noqa: BLE001 - every error goes back to the viewer
            reply = ("raise", *_failure(err))
        if number is not None:
            try:
                conn.send((number, reply))
            except (OSError, EOFError):
                return 0
            except Exception as err:  # noqa: BLE001 - a value that does not pickle
                conn.send((number, ("raise", *_failure(err))))


if __name__ == "__main__":
    # the module's own names, not __main__'s: what the viewer unpickles (`DatasetInfo`)
    from shadie_ti.ui.workers import serve as _serve

    sys.exit(_serve(int(sys.argv[1]), sys.argv[2]))
