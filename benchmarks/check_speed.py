"""How fast `shadie check` is: the in-process front end and the whole command.

    python benchmarks/check_speed.py [SHADER]

Prints the median of repeated runs of (1) `compile(path, stop_after="infer")`
in this process and (2) `shadie check SHADER` as a new process, start to exit.
The default shader is the longest one shipped.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from timing import median_seconds

from shadie_ti.pipeline import compile

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    shader = Path(sys.argv[1]) if len(sys.argv) > 1 else max(
        (ROOT / "shaders").glob("*.py"), key=lambda p: len(p.read_text().splitlines()))
    lines = len(shader.read_text().splitlines())
    in_process = median_seconds(lambda: compile(shader), 50)
    command = [sys.executable, "-m", "shadie_ti", "check", str(shader)]
    whole = median_seconds(lambda: subprocess.run(command, check=True), 10)
    bare = median_seconds(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True), 10)
    print(f"shader: {shader.name} ({lines} lines)")
    print(f"front end in process:   {in_process * 1e3:7.1f} ms (median of 50)")
    print(f"`shadie check` command: {whole * 1e3:7.1f} ms (median of 10)")
    print(f"bare python start:      {bare * 1e3:7.1f} ms (median of 10, for comparison)")


if __name__ == "__main__":
    main()
