"""Peak memory of a first load that reads its volumes aside (issue 32, point 6), as a
user's process sees it: `shadie render` of a 4D shader on a big 4D DICOM series, in a
fresh process, its whole-process peak RSS against that of a fresh process rendering the
same shader on a tiny series of the same format (the base: Python, Taichi, LLVM and the
compile cost the same whatever the data). Nothing resets the peak between the phases,
so a peak that spans two of them (the values read aside and copied into the arrays while
the compile's memory is still held) counts.

The peak is the process's VmHWM at its end, which is its `ru_maxrss` but for one thing:
Linux carries `ru_maxrss` over `execve` from the process that started it (the old
address space's peak), so a fresh process started by a large one (a pytest worker of
250 MiB) reads at least its starter's peak. VmHWM counts the process's own address space
from its start. Both are written; started from this small process they are the same.

    python -m benchmarks.first_load_memory [--phases 10] [--size 256] [--slices 64]
                                           [--rounds 2] [--image 512]

Steps:
1. write the case: `--phases` phases of size x size x slices as one DICOM series with
   temporal positions (int16), and a tiny one (2 phases of 16x16x8) the same way;
2. round by round, each a fresh process with empty caches (Taichi's offline cache, the
   DICOM header index): the big case read aside (the default), the tiny case, and the
   big case with `SHADIE_SIDE_READ=0` (read in the process), in turn;
3. the peak the data cost (big minus tiny) against the float32 size of the values (what
   the arrays store, unpadded) and the stored size (padded), and the wall time of each
   `shadie render`; written to `--out` (benchmarks/results/first_load_memory.md).

`tests/test_memory.py` runs steps 1-2 at a size the suite affords and asserts the peak.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = Path(__file__).resolve().parent / "results" / "first_load_memory.md"
#: the brightest value along the ray, with empty-space skipping (its brick tables)
SHADER = """ct = data4d('ct')
brightest = -2000.0
for t in linspace(0.0, 1.0, 64):
    brightest = max(brightest, linear_query_4d(ct, (1 - t) * S + t * E, T * frame_count(ct)))
return brightest * 0.001
"""
#: the user's process: `shadie render ARGS`, then its own peak RSS (KiB: VmHWM and
#: ru_maxrss) and what the load read aside, as one JSON line on stdout
CHILD = """import json, resource, sys
from shadie_ti import cli, runtime
aside = []
load = runtime.load
def recorded(*args, **kwargs):
    shader = load(*args, **kwargs)
    aside.extend(shader.binding.read_aside)
    return shader
runtime.load = recorded
code = cli.main(sys.argv[1:])
with open("/proc/self/status", encoding="ascii") as status:
    hwm = next(int(line.split()[1]) for line in status if line.startswith("VmHWM:"))
print(json.dumps({"code": code, "hwm_kib": hwm, "aside": aside,
                  "maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""


@dataclass(frozen=True)
class Case:
    big: Path
    tiny: Path
    shader: Path
    phases: int
    grid: tuple[int, int, int]

    @property
    def float32_bytes(self) -> int:
        """The values as float32, unpadded."""
        return 4 * self.phases * int(np.prod(self.grid))

    @property
    def stored_bytes(self) -> int:
        """The array as stored: float32, each frame padded by `lib.PAD` on every side."""
        return 4 * self.phases * int(np.prod([n + 4 for n in self.grid]))


def write_series(folder: Path, phases: int, grid: tuple[int, int, int]) -> Path:
    """A 4D CT as one DICOM series with temporal positions (int16, a file per slice)."""
    from benchmarks.clinical4d import synthetic_ct
    from shadie_ti.volumes4d.writers import uid, write_dicom_series

    affine = np.diag([0.98, 0.98, 2.0, 1.0])
    series = uid(7, grid[0], 1)
    for phase in range(phases):
        write_dicom_series(folder, synthetic_ct(grid, phase, phases), affine,
                           study=uid(7, grid[0]), series=series,
                           frame_of_reference=uid(7, grid[0], 2), description="4D",
                           phase=phase, trigger_ms=400.0 * phase)
    return folder


def write_case(folder: Path, phases: int, size: int, slices: int) -> Case:
    """Step 1."""
    grid = (size, size, slices)
    shader = folder / "mip4d.py"
    folder.mkdir(parents=True, exist_ok=True)
    shader.write_text(SHADER, encoding="utf-8")
    return Case(write_series(folder / "big", phases, grid),
                write_series(folder / "tiny", 2, (16, 16, 8)), shader, phases, grid)


def render_process(shader: Path, data: Path, image: int, side_read: bool = True) -> dict:
    """`shadie render` in a fresh process with empty caches: its peak RSS (bytes: VmHWM,
    and `ru_maxrss`, see the docstring), its wall time and the volumes it read aside."""
    with tempfile.TemporaryDirectory(prefix="first-load-") as cache:
        env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=cache, SHADIE_CACHE_DIR=cache,
                   SHADIE_PROGRESS="0", PYTHONPATH=str(ROOT))
        env.pop("SHADIE_SIDE_READ", None)
        if not side_read:
            env["SHADIE_SIDE_READ"] = "0"
        command = [sys.executable, "-c", CHILD, "render", str(shader), "--data",
                   f"ct={data}", "--size", f"{image}x{image}", "-o",
                   str(Path(cache) / "out.png")]
        began = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=ROOT,
                              check=False)
        seconds = time.perf_counter() - began
    if done.returncode != 0 or not done.stdout.strip():
        raise RuntimeError(f"shadie render failed:\n{done.stderr[-3000:]}")
    found = json.loads(done.stdout.strip().splitlines()[-1])
    if found["code"] != 0:
        raise RuntimeError(f"shadie render exited {found['code']}:\n{done.stderr[-3000:]}")
    return {"peak_bytes": found["hwm_kib"] * 1024, "maxrss_bytes": found["maxrss_kib"] * 1024,
            "seconds": seconds, "aside": found["aside"]}


def data_cost(case: Case, image: int, side_read: bool = True) -> dict:
    """Step 2, once: the big case's peak beyond the tiny case's (bytes), each rendered in a
    fresh process, and both processes' figures."""
    big = render_process(case.shader, case.big, image, side_read)
    tiny = render_process(case.shader, case.tiny, image, side_read)
    return {"cost_bytes": big["peak_bytes"] - tiny["peak_bytes"], "big": big, "tiny": tiny}


def _mib(n: float) -> str:
    return f"{n / 2**20:.0f} MiB"


def _maxrss_gap(rounds: list[dict]) -> int:
    """The largest difference between a process's `ru_maxrss` and its VmHWM (bytes)."""
    return max(abs(got[which]["maxrss_bytes"] - got[which]["peak_bytes"])
               for figures in rounds for got in figures.values() for which in ("big", "tiny"))


def report(case: Case, rounds: list[dict], command: str) -> str:
    files = sum(1 for _ in case.big.iterdir())
    lines = [
        "# Peak memory of a first load, as a user's process sees it",
        "",
        f"`{command}` on this machine ({os.cpu_count()} cores); written by "
        "benchmarks/first_load_memory.py.",
        "",
        f"Case: {case.phases} phases of {'x'.join(map(str, case.grid))} as one DICOM series "
        f"({files} files, int16 with temporal positions): {_mib(case.float32_bytes)} as "
        f"float32, {_mib(case.stored_bytes)} stored (padded). Base: the same shader on 2 "
        "phases of 16x16x8, the same format. Each figure is the peak RSS of a fresh "
        "`shadie render` process with empty caches (VmHWM at its end; its `ru_maxrss` "
        f"differed by at most {_mib(_maxrss_gap(rounds))}).",
        "",
        "| round | read | peak RSS, big | peak RSS, tiny (base) | data's cost | x float32 | "
        "x stored | render's wall time |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for n, figures in enumerate(rounds, 1):
        for how, got in figures.items():
            cost = got["cost_bytes"]
            lines.append(
                f"| {n} | {how} | {_mib(got['big']['peak_bytes'])} | "
                f"{_mib(got['tiny']['peak_bytes'])} | {_mib(cost)} | "
                f"{cost / case.float32_bytes:.2f} | {cost / case.stored_bytes:.2f} | "
                f"{got['big']['seconds']:.2f} s |")
    for how in rounds[0]:
        costs = [figures[how]["cost_bytes"] / case.float32_bytes for figures in rounds]
        times = [figures[how]["big"]["seconds"] for figures in rounds]
        lines.append("")
        lines.append(f"{how}: the data cost {min(costs):.2f}-{max(costs):.2f} x float32; "
                     f"the render took {statistics.median(times):.2f} s (median).")
    return "\n".join(lines) + "\n"


HOWS = {"aside (default)": True, "in the process (SHADIE_SIDE_READ=0)": False}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--phases", type=int, default=10)
    parser.add_argument("--size", type=int, default=256, help="rows and columns per slice")
    parser.add_argument("--slices", type=int, default=64)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--image", type=int, default=512, help="image width and height")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="first-load-memory-") as scratch:
        case = write_case(Path(scratch), args.phases, args.size, args.slices)
        rounds = []
        for _ in range(args.rounds):
            figures = {how: data_cost(case, args.image, aside) for how, aside in HOWS.items()}
            if not figures["aside (default)"]["big"]["aside"]:
                raise RuntimeError("the big case was not read aside")
            rounds.append(figures)
        command = (f"python -m benchmarks.first_load_memory --phases {args.phases} --size "
                   f"{args.size} --slices {args.slices} --rounds {args.rounds} --image "
                   f"{args.image}")
        text = report(case, rounds, command)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
