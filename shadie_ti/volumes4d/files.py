"""Fingerprints of data files and folders: has a dataset changed since it was read?

A file's signature is its modification time and size; a folder's (a DICOM series) is
that of every file in it. The viewer polls them to reload (`ui.watch`), a movie keeps
them in its settings so that `--resume` notices new data (`offline.movie`).
`first_bytes` are a file's first bytes, which the readers look at to tell formats
apart. Standard library only.
"""

from __future__ import annotations

import os
from pathlib import Path


def signature(path: Path) -> tuple:
    """`path`'s modification time and size (a folder: each file's name, time and size),
    or `("missing",)` when it cannot be looked at."""
    try:
        if path.is_dir():
            with os.scandir(path) as entries:
                return tuple(sorted((e.name, e.stat().st_mtime_ns, e.stat().st_size)
                                    for e in entries if e.is_file()))
        info = path.stat()
        return (info.st_mtime_ns, info.st_size)
    except OSError:
        return ("missing",)


def first_bytes(path: Path, size: int) -> bytes | None:
    """The first `size` bytes of the file at `path` (fewer for a shorter file), or None
    when it cannot be read."""
    try:
        with open(path, "rb") as f:
            return f.read(size)
    except OSError:
        return None
