"""How much empty-space skipping skips: per shipped shader, the share of samples evaluated
and the frame time.

    python -m benchmarks.skipping [--size 512] [--rounds 3] [--json]

On the sample data: the share from a render at 256x256 (yaw 30, pitch 15, T 0.3) of the
shader compiled with `count_samples=True`; the frame time the median of `--rounds`
renders at `--size` squared of the shader as users get it, at yaws 30, 40, ... To compare
two versions of the code, run it under each, in turn (`--json` prints one line).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--data", type=Path, default=ROOT / "data")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    import shadie_ti
    from benchmarks.sample import ensure_sample_data, shipped_datasets

    ensure_sample_data(args.data)
    found = {}
    view = {"pitch": 15.0, "time": 0.3}
    for path in sorted((ROOT / "shaders").glob("*.py")):
        datasets = shipped_datasets(path, args.data)
        counted = shadie_ti.load(path, datasets=datasets, count_samples=True)
        samples = counted.render(256, 256, yaw=30.0, **view).metadata["samples"]
        counted.close()
        shader = shadie_ti.load(path, datasets=datasets)
        shader.warm_up()
        times = []
        for r in range(args.rounds):
            start = time.perf_counter()
            shader.render(args.size, args.size, yaw=30.0 + 10 * r, **view)
            times.append(time.perf_counter() - start)
        shader.close()
        total = samples["evaluated"] + samples["skipped"]
        found[path.stem] = {"evaluated": samples["evaluated"] / max(total, 1),
                            "frame": statistics.median(times)}
    if args.json:
        print(json.dumps(found))
        return 0
    print(f"| shader | samples evaluated | frame at {args.size}x{args.size} |")
    print("| --- | --- | --- |")
    for stem, entry in found.items():
        print(f"| `{stem}.py` | {100 * entry['evaluated']:.1f} % | {entry['frame']:.3f} s |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
