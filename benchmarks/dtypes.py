"""What each storage type (`dtype=`) costs in render time on this machine.

    python -m benchmarks.dtypes [--volume 256] [--size 512] [--rounds 5] [--arch cpu]

The equal-work MIP and compositing shaders of the Table 1 suite (benchmarks/shaders/)
on its skull phantom, rounded to whole HU so that `int16` can hold it exactly, stored
as float32, float16 and int16: the three take turns round by round (A B C A B C ...),
and each round's frame time is divided by float32's of the same round. Writes
benchmarks/results/dtypes.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
HERE = Path(__file__).resolve().parent
DTYPES = ("float32", "float16", "int16")
KINDS = {"MIP": "mip.py", "composite": "composite.py"}


def shader_with_dtype(kind: str, dtype: str, folder: Path) -> Path:
    """The benchmark shader of `kind` with its CT stored as `dtype`."""
    text = (HERE / "shaders" / KINDS[kind]).read_text(encoding="utf-8")
    declared = "ct = data3d('phantom.npy')"
    assert declared in text
    path = folder / f"{kind}-{dtype}.py"
    path.write_text(text.replace(declared, f"ct = data3d('phantom.npy', dtype='{dtype}')"),
                    encoding="utf-8")
    return path


def measure(volume: int, size: int, rounds: int, arch: str) -> tuple[dict, dict]:
    """Per (kind, dtype): the frame times, and each one's ratio to float32's round."""
    sys.path.insert(0, str(ROOT))
    import shadie_ti
    from benchmarks.table1 import skull_phantom

    folder = Path(tempfile.mkdtemp(prefix="shadie-dtypes-"))
    np.save(folder / "phantom.npy", np.round(skull_phantom(volume)))
    params = {"samples": 2 * volume}
    shaders = {(kind, dtype): shadie_ti.load(shader_with_dtype(kind, dtype, folder), arch=arch)
               for kind in KINDS for dtype in DTYPES}
    images = {key: s.render(size, size, view="z", params=params).rgba
              for key, s in shaders.items()}  # compiled, caches warm
    for kind in KINDS:  # int16 holds the rounded phantom exactly: the same picture
        assert np.array_equal(images[(kind, "int16")], images[(kind, "float32")]), kind
    times: dict = {key: [] for key in shaders}
    for _ in range(rounds):
        for key, shader in shaders.items():
            start = time.perf_counter()
            shader.render(size, size, view="z", params=params)
            times[key].append(time.perf_counter() - start)
    ratios = {(kind, dtype): [t / r for t, r in zip(times[(kind, dtype)],
                                                     times[(kind, "float32")])]
              for kind, dtype in shaders}
    for shader in shaders.values():
        shader.close()
    return times, ratios


def report(times: dict, ratios: dict, volume: int, size: int, rounds: int,
           arch: str) -> str:
    lines = [f"Storage types on this machine ({arch}), the equal-work shaders on a "
             f"{volume}^3 skull phantom in whole HU, {size}x{size} rays along z, "
             f"{2 * volume} samples a ray, {rounds} interleaved rounds; "
             f"`python -m benchmarks.dtypes --volume {volume} --size {size} "
             f"--rounds {rounds} --arch {arch}`:", "",
             "| render | dtype | bytes per voxel | frame time (s) | x float32's time |",
             "| --- | --- | --- | --- | --- |"]
    for (kind, dtype), got in times.items():
        ratio = ratios[(kind, dtype)]
        lines.append(f"| {kind} | `{dtype}` | {np.dtype(dtype).itemsize} | "
                     f"{statistics.median(got):.3f} | {statistics.median(ratio):.2f} "
                     f"({min(ratio):.2f}-{max(ratio):.2f}) |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--volume", type=int, default=256)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--arch", default="cpu", choices=("cpu", "cuda", "vulkan"))
    parser.add_argument("--out", type=Path, default=HERE / "results" / "dtypes.md")
    args = parser.parse_args(argv)
    times, ratios = measure(args.volume, args.size, args.rounds, args.arch)
    text = report(times, ratios, args.volume, args.size, args.rounds, args.arch)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    partial = args.out.with_name(args.out.name + ".partial")
    partial.write_text(text, encoding="utf-8")
    partial.replace(args.out)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
