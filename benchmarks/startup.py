"""Time from `shadie render` start to the written file, cold and with the caches warm.

    python benchmarks/startup.py [SHADER] [--repeat 5] [--size 256x256]

Cold: empty generated-module and Taichi offline caches for every run (fresh
SHADIE_CACHE_DIR and TI_OFFLINE_CACHE_FILE_PATH). Warm: the caches of one earlier
run. Both read the same data; the default shader is shaders/mip.py on the sample
data in data/ (written first if missing, with `shadie sample-data`).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run(command: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    subprocess.run(command, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("shader", nargs="?", default=str(ROOT / "shaders" / "mip.py"))
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--size", default="256x256")
    args = parser.parse_args()
    shadie = [sys.executable, "-m", "shadie_ti"]
    if not (ROOT / "data" / "head_ct.npy").exists() and not (ROOT / "data" / "head_ct").exists():
        subprocess.run(shadie + ["sample-data", str(ROOT / "data")], check=True)
    out = Path(tempfile.mkdtemp(prefix="shadie-startup-")) / "frame.png"
    command = shadie + ["render", args.shader, "-o", str(out), "--size", args.size]

    def fresh_env() -> dict[str, str]:
        caches = tempfile.mkdtemp(prefix="shadie-caches-")
        return dict(os.environ, SHADIE_CACHE_DIR=f"{caches}/shadie",
                    TI_OFFLINE_CACHE_FILE_PATH=f"{caches}/taichi")

    cold = [run(command, fresh_env()) for _ in range(args.repeat)]
    warm_env = fresh_env()
    run(command, warm_env)
    warm = [run(command, warm_env) for _ in range(args.repeat)]
    bare = [run([sys.executable, "-c", "import taichi"], dict(os.environ))
            for _ in range(args.repeat)]
    print(f"# {Path(args.shader).name} at {args.size}, median of {args.repeat}")
    print(f"cold (empty caches):   {statistics.median(cold):6.2f} s")
    print(f"warm (caches filled):  {statistics.median(warm):6.2f} s")
    print(f"`import taichi` alone: {statistics.median(bare):6.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
