"""Where shadie-ti keeps what it can make again: one folder for every cache (generated
modules, shader sources, the viewer's kept files, DICOM folders' header indexes).
Imports the standard library only; any room may use it."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """`$SHADIE_CACHE_DIR`, else `$XDG_CACHE_HOME/shadie-ti`, else `~/.cache/shadie-ti`."""
    if os.environ.get("SHADIE_CACHE_DIR"):
        return Path(os.environ["SHADIE_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "shadie-ti"
