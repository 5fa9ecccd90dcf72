"""Movies on this machine: frames per second serial and on a local Dask cluster, the
distributed path's per-frame overhead, and what a worker costs to start.

    python -m benchmarks.movies [--size 512] [--frames 8] [--rounds 3] [--workers 2]

The movie is `shaders/dose4d_cut.py` (the breathing thorax with its 4D dose) on the
sample data (written to data/ first if missing), frames at T = i / 10 over an orbit.

1. **Start-up.** Starting a local cluster of `--workers` single-threaded processes and
   loading the job on every worker (import, Taichi, compile, data): the wall time
   until the first frame can be submitted, and its share per worker.
2. **Throughput.** Interleaved rounds: `--frames` frames rendered in this process
   (what `shadie movie` does without Dask, all cores in each kernel), then the same
   frames on the warm cluster (each worker one frame at a time, cores / workers threads
   each), frames encoded to PNG on the workers and sent back; fps and their ratio round
   by round.
3. **Overhead.** The same cluster rendering 1x1 frames: what scheduling, pickling and
   the round trip cost per frame when the render costs nothing, beside the 512x512
   render time and the bytes of one encoded frame.

Writes benchmarks/results/movies.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


class _Never:
    signum = 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--data", type=Path, default=ROOT / "data")
    parser.add_argument("--output", type=Path, default=ROOT / "benchmarks" / "results" /
                        "movies.md")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from benchmarks.sample import ensure_sample_data, shipped_datasets
    from benchmarks.table1 import describe_machine, write_atomic
    from shadie_ti.frames import encode_image
    from shadie_ti.offline.camera_path import CameraPath
    from shadie_ti.offline.cluster import Cluster
    from shadie_ti.offline.movie import MovieSpec, data_paths, render_frame
    from shadie_ti.runtime import init_taichi, load

    init_taichi("cpu")
    ensure_sample_data(args.data)
    path = ROOT / "shaders" / "dose4d_cut.py"
    datasets = shipped_datasets(path, args.data)
    frames = args.frames

    def spec(size: int) -> MovieSpec:
        return MovieSpec(path, Path("movie.mp4"), 0.0, frames / 10.0, 10.0, size, size,
                         CameraPath(yaw=30, pitch=15, orbit=90), {}, datasets)

    full, tiny = spec(args.size), spec(1)
    shader = load(path, datasets=datasets)
    render_frame(shader, full, 0)  # compile and warm up here

    started = time.perf_counter()
    cluster = Cluster(workers=args.workers)
    processes = time.perf_counter() - started
    job = cluster.job(path, datasets, "cpu", True)
    cluster.prepare(job, list(data_paths(full).values()), {})
    startup = time.perf_counter() - started

    def serial() -> tuple[float, int]:
        begin = time.perf_counter()
        size = 0
        for i in range(frames):
            size = len(encode_image(render_frame(shader, full, i), ".png"))
        return time.perf_counter() - begin, size

    def distributed(which: MovieSpec) -> float:
        begin = time.perf_counter()
        got = list(cluster.frames(which, job, list(range(frames)), _Never()))
        assert len(got) == frames and all(error is None for _, _, error in got)
        return time.perf_counter() - begin

    distributed(full)  # the first frames on each worker warm its caches
    rounds = []
    for _ in range(args.rounds):
        one, png_bytes = serial()
        many = distributed(full)
        empty = distributed(tiny)
        rounds.append({"serial": one, "cluster": many, "empty": empty})
        print(f"serial {frames / one:.2f} fps, {args.workers} workers {frames / many:.2f} fps, "
              f"1x1 frames {empty / frames * 1000:.1f} ms each", flush=True)
    cluster.close()

    ratio = statistics.median(r["serial"] / r["cluster"] for r in rounds)
    serial_fps = statistics.median(frames / r["serial"] for r in rounds)
    cluster_fps = statistics.median(frames / r["cluster"] for r in rounds)
    per_frame = statistics.median(r["serial"] / frames for r in rounds)
    overhead = statistics.median(r["empty"] / frames for r in rounds)
    command = "python -m benchmarks.movies " + " ".join(argv if argv is not None else
                                                         sys.argv[1:])
    text = "\n".join([
        f"**Movies** ({path.name} on the sample data, {args.size}x{args.size}, {frames} "
        f"frames a round, {args.rounds} rounds interleaved, medians; `{command.strip()}`; "
        f"{describe_machine('cpu')})",
        "",
        "| measure | value |",
        "| --- | --- |",
        f"| serial (this process, all cores per frame) | {serial_fps:.2f} fps "
        f"({per_frame:.3f} s a frame, PNG encoding included) |",
        f"| `--workers {args.workers}` (warm local cluster) | {cluster_fps:.2f} fps |",
        f"| cluster / serial throughput, round by round | {ratio:.2f}x |",
        f"| distributed overhead per frame (1x1 frames: scheduling, transfer) | "
        f"{overhead * 1000:.1f} ms ({overhead / per_frame:.1%} of a frame's render) |",
        f"| one encoded {args.size}x{args.size} PNG frame sent back | "
        f"{png_bytes / 1024:.0f} KiB |",
        f"| start-up: {args.workers} worker processes, then the job loaded on each "
        f"(in parallel: import, Taichi, compile, data) | {processes:.1f} s + "
        f"{startup - processes:.1f} s = {startup:.1f} s |",
        "",
    ])
    print(text)
    write_atomic(args.output, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
