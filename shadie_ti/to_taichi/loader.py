"""Generated modules live in a cache folder, keyed by a hash of their source and the
package version, and are imported from there (Taichi reads a kernel's source with
`inspect`, so it must be a real file). Writes are atomic: a crash never leaves a
half-written module that a later run would import.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from .. import atomic
from ..caches import cache_dir
from ..version import __version__


def module_path(source: str, stem: str) -> Path:
    digest = hashlib.sha256(f"{__version__}\n{source}".encode()).hexdigest()[:16]
    safe_stem = "".join(c if c.isalnum() or c == "_" else "_" for c in stem) or "shader"
    return cache_dir() / "generated" / f"{safe_stem}_{digest}.ti.py"


def write_atomic(path: Path, text: str) -> None:
    atomic.write_text(path, text)


def cached_module(source: str, stem: str) -> Path:
    """The cache file holding `source`, written if it is not there yet."""
    path = module_path(source, stem)
    if not path.exists() or path.read_text(encoding="utf-8") != source:
        write_atomic(path, source)
    return path


def import_module(path: Path) -> ModuleType:
    """Import a generated (or hand-written `*.ti.py`) module from its file."""
    name = "shadie_generated_" + hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:12]
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
