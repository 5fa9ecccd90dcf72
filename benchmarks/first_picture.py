"""Cold start to the viewer's first picture, per shipped shader: the viewer as `shadie
view` runs it (render processes: its first kernel without empty-space skipping and quick,
`load(..., skip=False, quick=True)`, the full kernel swapped in later) against `shadie
view --one-process` (its first kernel the full one), each a fresh process with empty
caches, in turn, round by round.

    python -m benchmarks.first_picture [--shaders mip tf ...] [--rounds 2] [--size 512]

A child process imports the viewer, makes its model (`ui.viewer.Viewer`, no window: the
window's own start is the same either way) on the shader with the sample data, and steps
it once: the first picture (`Progressive`'s first, coarse one). Its wall time from start
to that picture, as the parent measures it, is the figure; the child says how long the
kernel's compile took (`Shader.warm_up` within the load) and exits. Writes
benchmarks/results/first_picture.md.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODES = ("workers", "one-process")


def child(shader: str, data: str, workers: bool, size: int) -> None:
    """In the child: the viewer's first picture, then one JSON line."""
    import shadie_ti.runtime as runtime
    from benchmarks.sample import shipped_datasets
    from shadie_ti.ui.viewer import Input, Viewer

    compiled: list[float] = []
    warm_up = runtime.Shader.warm_up

    def timed(self):
        began = time.perf_counter()
        warm_up(self)
        compiled.append(time.perf_counter() - began)

    runtime.Shader.warm_up = timed
    viewer = Viewer(shader, datasets=shipped_datasets(Path(shader), Path(data)),
                    size=(size, size), workers=workers, log=lambda line: None)
    shown = viewer.step(Input(size=(size, size), cursor=(0.5, 0.5), held=frozenset(),
                              now=time.monotonic()))
    print(json.dumps({"compile": compiled[0] if compiled else None,
                      "state": shown.state}), flush=True)
    viewer.close()


def one(stem: str, mode: str, data: Path, size: int) -> dict:
    """A fresh process, empty caches: seconds to the first picture, and its compile."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=cache, SHADIE_CACHE_DIR=cache,
                   PYTHONPATH=str(ROOT))
        code = ("import sys; from benchmarks.first_picture import child; "
                "child(sys.argv[1], sys.argv[2], sys.argv[3] == 'workers', int(sys.argv[4]))")
        began = time.perf_counter()
        process = subprocess.Popen(
            [sys.executable, "-c", code, str(ROOT / "shaders" / f"{stem}.py"), str(data),
             mode, str(size)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env,
            cwd=ROOT, text=True)
        assert process.stdout is not None
        line = process.stdout.readline()
        seconds = time.perf_counter() - began
        process.wait(timeout=120)
    if not line:
        raise RuntimeError(f"{stem} ({mode}): the child printed nothing")
    found = json.loads(line)
    return {"seconds": seconds, "compile": found["compile"]}


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(ROOT))
    from benchmarks.sample import shader_arguments, write_result

    args = shader_arguments(__doc__.splitlines()[0], argv, rounds=2)
    stems = args.shaders or sorted(p.stem for p in (ROOT / "shaders").glob("*.py"))
    rows = []
    for stem in stems:
        got: dict[str, list[dict]] = {mode: [] for mode in MODES}
        for _ in range(args.rounds):
            for mode in MODES:  # in turn: the machine's drift falls on both
                got[mode].append(one(stem, mode, args.data, args.size))
        seconds = {m: statistics.median(r["seconds"] for r in got[m]) for m in MODES}
        compiles = {m: statistics.median(r["compile"] for r in got[m]) for m in MODES}
        ratios = [a["seconds"] / b["seconds"] for a, b in zip(got["workers"],
                                                              got["one-process"])]
        rows.append(f"| `{stem}.py` | {seconds['workers']:.2f} s | "
                    f"{seconds['one-process']:.2f} s | {min(ratios):.2f}-{max(ratios):.2f} | "
                    f"{compiles['workers']:.2f} s | {compiles['one-process']:.2f} s |")
        print(rows[-1], flush=True)
    text = "\n".join([
        f"`python -m benchmarks.first_picture --rounds {args.rounds} --size {args.size}` on "
        "this machine (2 cores, the CPU): each figure a fresh process with empty caches, "
        "the two in turn, medians of the rounds; the ratio round by round.",
        "",
        "| shader | to the first picture, `shadie view` (first kernel without skipping, quick) | "
        "`--one-process` (the full kernel) | ratio by round | its compile | its compile |",
        "| --- | --- | --- | --- | --- | --- |",
        *rows, ""])
    write_result("first_picture.md", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
