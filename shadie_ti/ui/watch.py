"""Watching the shader file and its data for changes, by polling (no Taichi, no window).

A path's signature (`volumes4d.files.signature`) is its modification time and size, a
folder's that of every file in it. `changed()` says whether any signature differs from
the last look, at most every `interval` seconds.
"""

from __future__ import annotations

import time
from pathlib import Path

from ..volumes4d.files import signature


class Watcher:
    def __init__(self, paths: list[Path], interval: float = 0.2):
        self.interval = interval
        self.watch(paths)

    def watch(self, paths: list[Path]) -> None:
        self.paths = list(paths)
        self.seen = {p: signature(p) for p in self.paths}
        self.last = time.monotonic()

    def changed(self) -> list[Path]:
        """The watched paths whose signature changed since the last look."""
        now = time.monotonic()
        if now - self.last < self.interval:
            return []
        self.last = now
        out = []
        for path in self.paths:
            current = signature(path)
            if current != self.seen[path]:
                self.seen[path] = current
                out.append(path)
        return out
