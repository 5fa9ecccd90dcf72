"""Work in a forked child, its result read back: the CPU-bound steps of a first load that
need no Taichi (part of a large DICOM folder's headers, the volumes' values while the
kernel compiles: `side_read.py`) run on the machine's second core, beside the parent.

A fork copies the parent's memory as it is, and only the thread that forks: a lock that
another thread holds at that moment stays held in the child for ever. So `fork_safe()`
is true only on Linux, while this process runs a single Python thread and Taichi has not
started in it (no thread of Taichi's, no runtime), and unless `SHADIE_FORK=0`; NumPy's
BLAS threads mend themselves at a fork (pthread_atfork). The child ignores Ctrl-C (the
parent's to handle: it kills the child), dies with its parent (PR_SET_PDEATHSIG), never
runs the parent's exit handlers (`os._exit`), and sends back what the function returned,
or the exception it raised, pickled. `Forked.result` returns it or raises it, or raises
`ChildLost` when the child died or what it sent cannot be read: the caller then does
the work itself. The standard library only; any room may import it.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from multiprocessing.connection import Connection


class ChildLost(Exception):
    """The child died, was killed, or sent nothing that could be read."""


def fork_safe() -> bool:
    """Whether a fork now copies no lock another thread holds (see the docstring)."""
    if os.environ.get("SHADIE_FORK", "1") == "0":
        return False
    if not (sys.platform.startswith("linux") and hasattr(os, "fork")):
        return False
    if threading.active_count() != 1:
        return False
    taichi = sys.modules.get("taichi")
    try:
        return taichi is None or taichi.lang.impl.get_runtime().prog is None
    except Exception:  # noqa: BLE001 - a Taichi we cannot ask: assume it runs
        return False


#: what the parent does once it has forked its next helper (`meanwhile`)
_MEANWHILE: list[Callable[[], object]] = []


@contextmanager
def meanwhile(*work: Callable[[], object]) -> Iterator[None]:
    """Within it, the first helper this process forks (`Forked`) has the parent do
    `work` while the child starts, not before: a first load's imports (Taichi and the
    query library, 0.3-0.5 s; pydicom, 0.3-0.4 s, for a structure set) then overlap the
    headers' scan, whose child reads more of the folder meanwhile. What is still to do
    at the end of the block is dropped: each step is something its callers do anyway
    when they need it (an import), and an error in one is left for them to meet."""
    _MEANWHILE[:] = work
    try:
        yield
    finally:
        _MEANWHILE.clear()


def _do_meanwhile() -> None:
    work = list(_MEANWHILE)
    _MEANWHILE.clear()
    for step in work:
        try:
            step()
        except Exception:  # noqa: BLE001 - met again, and said, where it is needed
            pass


class Forked:
    """`function(*args)` in a forked child. `result()` waits for it; `close()` (or the
    end of a `with` block) kills the child if it still runs and reaps it."""

    def __init__(self, function: Callable, *args):
        from multiprocessing.connection import Pipe  # (20 ms of imports: here, not at start)

        receive, send = Pipe(duplex=False)
        sys.stdout.flush()
        sys.stderr.flush()
        self.pid = os.fork()
        if self.pid == 0:  # the child: never returns
            receive.close()
            _run(function, args, send)
        send.close()
        self._receive: Connection | None = receive
        try:
            _do_meanwhile()
        except BaseException:  # Ctrl-C meanwhile: the child goes too
            self.close()
            raise

    def __enter__(self) -> Forked:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def result(self):
        """What the function returned; the exception it raised, raised here; `ChildLost`
        when there is neither."""
        receive = self._receive
        if receive is None:
            raise ChildLost("the child was closed")
        try:
            what, value = receive.recv()
        except (EOFError, OSError, pickle.UnpicklingError, AttributeError, ImportError,
                TypeError, ValueError) as err:
            raise ChildLost(f"the child sent nothing readable ({err!r})") from None
        finally:
            self.close()
        if what == "raise":
            raise value
        return value

    def close(self) -> None:
        """Kill the child if it still runs, and reap it."""
        receive, self._receive = self._receive, None
        if receive is None:
            return
        receive.close()
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        try:
            os.waitpid(self.pid, 0)
        except ChildProcessError:
            pass


def _run(function: Callable, args: tuple, send: Connection) -> None:
    """The child: the function's result (or its exception) to the parent, then exit."""
    status = 1
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        die_with_parent()
        if os.environ.get("SHADIE_FORK_FAIL"):  # tests: a child that dies midway
            os._exit(3)
        try:
            message: tuple = ("ok", function(*args))
        except Exception as err:  # noqa: BLE001 - the parent raises it, as it would have
            message = ("raise", err)
        try:
            send.send(message)
        except (pickle.PicklingError, TypeError, AttributeError):
            pass  # the parent reads the end of the pipe: ChildLost, and does it itself
        status = 0
    finally:
        os._exit(status)


def die_with_parent() -> None:
    """On Linux, this process gets SIGKILL when its parent dies (PR_SET_PDEATHSIG), so a
    helper never outlives the process it works for."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
