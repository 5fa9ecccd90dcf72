"""Where a figure in the docs comes from: the line each results file opens with (the
date, the CPU, the commit and the command that wrote it), so a number in docs/ can be
traced to the run that produced it (docs/benchmarks.md, "Running them")."""

from __future__ import annotations

import os
import platform
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def cpu() -> str:
    """The CPU's model name and core count."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name}, {os.cpu_count()} cores"


def commit() -> str:
    """The checkout's commit, and whether its tracked files have changes not committed."""
    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                                  timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    head = git("rev-parse", "--short", "HEAD") or "no git checkout"
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return head + (" with changes not committed" if dirty else "")


def stamp(command: str) -> str:
    """'Written by `command` on DATE, CPU, commit C.'"""
    return (f"Written by `{command}` on {time.strftime('%Y-%m-%d %H:%M')}, {cpu()}, "
            f"commit {commit()}.")
