"""How interactive the viewer is on this CPU: fps while dragging, and the time to a fully
refined frame once the drag stops.

    python benchmarks/viewer.py [--size 512] [--rounds 3] [--frames 20] [--no-window]

For `shaders/tf.py` and `shaders/mip.py` on the sample data (written to data/ first if
missing), at a `--size` squared view with `-p` (one ray per 2x2 pixels while moving): a
left-drag of `--frames` frames, the cursor moving every frame, then still frames until
the view is refined. Each frame is the viewer's whole step: input, one bounded render,
and (unless `--no-window`) putting the image on a headless GGUI window's canvas. The
shaders take turns round by round. Writes benchmarks/results/viewer.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHADERS = ("tf", "mip")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=20, help="frames of each drag")
    parser.add_argument("--no-window", action="store_true", help="leave out the display")
    parser.add_argument("--data", type=Path, default=ROOT / "data")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from shadie_ti.runtime import init_taichi

    init_taichi("cpu")
    from benchmarks.sample import ensure_sample_data, shipped_datasets
    from shadie_ti.ui.viewer import Input, Viewer

    ensure_sample_data(args.data)
    size = (args.size, args.size)
    window = None
    if not args.no_window:
        from shadie_ti.ui.ggui import Window

        window = Window("benchmark", size, headless=True)
    viewers = {}
    for stem in SHADERS:
        path = ROOT / "shaders" / f"{stem}.py"
        datasets = shipped_datasets(path, args.data)
        viewers[stem] = Viewer(path, datasets=datasets, size=size, progressive=True,
                               log=lambda line: None)
    results = {stem: {"drag": [], "refine": [], "coarse": []} for stem in SHADERS}
    clock = 100.0
    for _ in range(args.rounds):
        for stem, viewer in viewers.items():
            def frame(inp, viewer=viewer):
                shown = viewer.step(inp)
                if window is not None:
                    window.show(shown.image)
                return shown
            x = 0.5
            frame(Input(size, (x, 0.5), frozenset({"LMB"}), now=clock))
            start = time.perf_counter()
            for _ in range(args.frames):
                x += 0.01
                clock += 0.05
                shown = frame(Input(size, (x, 0.5), frozenset({"LMB"}), now=clock))
                results[stem]["coarse"].append(shown.factor)
            dragging = time.perf_counter() - start
            results[stem]["drag"].append(args.frames / dragging)
            start = time.perf_counter()
            while True:
                clock += 0.05
                if frame(Input(size, (x, 0.5), now=clock)).state == "done":
                    break
            results[stem]["refine"].append(time.perf_counter() - start)
    lines = [f"Viewer on this machine's CPU (2 cores), a {args.size}x{args.size} view with -p, "
             f"{args.rounds} rounds of a {args.frames}-frame drag "
             f"({'with' if window else 'without'} the display); "
             f"`python benchmarks/viewer.py`:", "",
             "| shader | fps while dragging | coarse factor | to full resolution (s) |",
             "| --- | --- | --- | --- |"]
    for stem, r in results.items():
        fps, refine = r["drag"], r["refine"]
        lines.append(f"| `shaders/{stem}.py` | {statistics.median(fps):.1f} ({min(fps):.1f}-"
                     f"{max(fps):.1f}) | {statistics.median(r['coarse']):.0f} | "
                     f"{statistics.median(refine):.2f} ({min(refine):.2f}-{max(refine):.2f}) |")
    text = "\n".join(lines) + "\n"
    print(text)
    out = ROOT / "benchmarks" / "results" / "viewer.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    if window is not None:
        window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
