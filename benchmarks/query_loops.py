"""A query's taps in loops (the default) against taps copied by Taichi's front end
(`lib.UNROLLED`): compile time and frame time of each shipped shader, side by side in
one process.

    python -m benchmarks.query_loops [--shaders mip tf ...] [--rounds 8] [--size 512]
                                     [--quick]

Taichi's front end copies the body of a `ti.static` loop once per turn, and each copy
inlines the functions it calls by transforming their source again: a cubic query's 64
taps were 64 such copies. `to_taichi/lib.py` now loops over a cubic query's 4 planes
(and a linear gradient's 3 axes) in the kernel; LLVM unrolls what it judges worth it.
The two kernels of a shader are built in this process with no offline cache, in turn
(which one first alternates from shader to shader, after a throwaway compile, since a
process's first compile pays for more than its kernel); each compile's time is its
first launch (`Shader.warm_up`). Then frames of both at `--size` squared (yaw 30, T
0.3), in turn, and the ratio loops / unrolled taken round by round. The pictures are
compared bit for bit. Writes benchmarks/results/query_loops.md.

`--quick`: the same, a quick kernel (`load(..., quick=True)`: a 4D query's two frames in
a loop as well) against the default; writes benchmarks/results/query_loops_quick.md.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(ROOT))
    import taichi as ti

    import shadie_ti
    from benchmarks.sample import frames_in_turn, shader_arguments, shipped_datasets, write_result
    from shadie_ti.runtime import init_taichi
    from shadie_ti.to_taichi import lib

    quick = "--quick" in (argv if argv is not None else sys.argv[1:])
    argv = [a for a in (argv if argv is not None else sys.argv[1:]) if a != "--quick"]
    args = shader_arguments(__doc__.splitlines()[0], argv, rounds=8)
    ti.init(arch=ti.cpu, offline_cache=False, fast_math=False, log_level=ti.WARN,
            advanced_optimization=False)  # as init_taichi starts it, less the offline cache
    init_taichi("cpu")
    stems = args.shaders or sorted(p.stem for p in (ROOT / "shaders").glob("*.py"))
    view = {"yaw": 30.0, "time": 0.3}
    first = ROOT / "shaders" / "position.py"
    shadie_ti.load(first, datasets=shipped_datasets(first, args.data)).warm_up()
    rows = []
    for number, stem in enumerate(stems):
        path = ROOT / "shaders" / f"{stem}.py"
        shaders, compiles = {}, {}
        for loops in ((True, False) if number % 2 == 0 else (False, True)):
            lib.UNROLLED = not loops and not quick  # read when the kernel compiles
            try:
                shader = shadie_ti.load(path, datasets=shipped_datasets(path, args.data),
                                        quick=quick and loops)
                start = time.perf_counter()
                shader.warm_up()
                compiles[loops] = time.perf_counter() - start
            finally:
                lib.UNROLLED = False
            shaders[loops] = shader
        frames, ratios, same = frames_in_turn(shaders, (True, False), args.rounds, args.size,
                                              view, alternate=True)
        rows.append(f"| `{stem}.py` | {compiles[True]:.2f} / {compiles[False]:.2f} | "
                    f"{statistics.median(frames[True]):.3f} / "
                    f"{statistics.median(frames[False]):.3f} | "
                    f"{min(ratios):.2f}-{max(ratios):.2f} "
                    f"(median {statistics.median(ratios):.2f}) | {same} |")
        print(rows[-1], flush=True)
        for shader in shaders.values():
            shader.close()
    a, b = ("quick", "default") if quick else ("loops", "unrolled")
    text = "\n".join([
        "# A quick kernel (a 4D query's frames in a loop) / the default" if quick else
        "# A query's taps: in loops (the default) / copied by Taichi's front end",
        "",
        f"`python -m benchmarks.query_loops --rounds {args.rounds} --size {args.size}"
        f"{' --quick' if quick else ''}` on this machine's CPU; written by "
        f"benchmarks/query_loops.py. Seconds; frame times at {args.size}x{args.size} are "
        f"medians of {args.rounds} rounds, the ratio {a} / {b} taken round by round. A "
        "shader without the queries concerned has the same kernel both ways (its second "
        "compile is Taichi's own cache).",
        "",
        f"| shader | compile, {a} / {b} | frame, {a} / {b} | frame {a} / {b}, by round | "
        "pictures |",
        "| --- | --- | --- | --- | --- |",
        *rows, ""])
    write_result("query_loops_quick.md" if quick else "query_loops.md", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
