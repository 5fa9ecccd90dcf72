"""The one way every output is written (images, movie frames and movies, compiled modules,
sample data, benchmark tables): to a temporary file beside the target, then renamed over
it, so a reader never sees half a file and an interrupted write leaves the old one.

The file gets the mode a plain `open()` would give it, 0666 less the process's umask
(0644 by default), not the 0600 of `tempfile.mkstemp`: an image or a movie is for a
colleague or a web server to read. Imports the standard library and errors.py only; any
room may use it.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from .errors import WriteError

#: the process's umask, read once (reading it means setting it, which is not thread-safe)
UMASK = os.umask(0)
os.umask(UMASK)
#: the mode of every file written here
MODE = 0o666 & ~UMASK


def _cannot(path: Path, err: OSError, folder: bool) -> WriteError:
    """`folder`: the error came from making the folder (it names the part that failed),
    else from the file (whose temporary name would mean nothing to the user)."""
    reason = err.strerror or str(err)
    if folder and isinstance(err, FileExistsError):
        reason = f"{err.filename} is a file, not a folder"
    elif folder and err.filename is not None and not os.path.basename(
            str(err.filename)).startswith(f".{path.name}."):
        reason += f": {err.filename}"
    return WriteError(f"cannot write {path} ({reason})")


def write_with(path: Path, write: Callable[[str], object], suffix: str = "") -> Path:
    """Atomically make `path` with `write(temporary_path)`, which writes the whole file
    (`suffix` on the temporary name, for writers that choose a format by it). A folder
    that cannot be made, a file that cannot be written or put in place raises
    `WriteError`."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                       suffix=suffix or ".tmp")
    except OSError as err:  # a parent that is a file, no permission, ...
        raise _cannot(path, err, folder=True) from None
    os.close(handle)
    try:
        write(tmp)
        os.chmod(tmp, MODE)
        os.replace(tmp, path)
    except OSError as err:  # a full disk, a target that is a folder, ...
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, WriteError):
            raise
        raise _cannot(path, err, folder=False) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_bytes(path: Path, data: bytes) -> Path:
    """Atomically write `data` to `path`."""
    return write_with(path, lambda tmp: Path(tmp).write_bytes(data))


def write_text(path: Path, text: str) -> Path:
    """Atomically write `text` (UTF-8) to `path`."""
    return write_with(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
