"""Taichi's advanced optimisations on and off: compile time and frame time of each shipped
shader, side by side in one process; and Taichi's front end with its own functions and
with `to_taichi/frontend_speedups.py`. With `--skipping`: the kernel with empty-space
skipping and without it (`load(..., skip=False)`), what skipping costs a compile and
saves a frame.

    python -m benchmarks.compile_settings [--shaders mip tf ...] [--rounds 5] [--size 512]
                                          [--skipping]

The two kernels of a shader are built in this process, one with
`advanced_optimization` on and one off (Taichi reads the setting when it compiles a
kernel; or one with skipping and one without), with no offline cache, so each compile
is a whole one: its time is the first launch (`Shader.warm_up`), the mean of two, one
first and one second (A B B A: a second compile of the same shader is helped by the
front end's caches the first filled). Then frames of both at
`--size` squared (yaw 30, T 0.3), in turn, round by round, and the ratio of their times
each round. The pictures of the two are compared too. Last (not with `--skipping`), the
transform of each shader's kernel into Taichi's IR (`Kernel.ensure_compiled`), with
Taichi's own front-end functions and with ours, in turn, 3 rounds. Writes
benchmarks/results/compile_settings.md (skipping_compile.md).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(ROOT))
    import taichi as ti

    import shadie_ti
    from benchmarks.sample import frames_in_turn, shader_arguments, shipped_datasets, write_result
    from shadie_ti.runtime import init_taichi

    args = shader_arguments(__doc__.splitlines()[0], argv, rounds=5, flags=[
        ("--skipping", "compare the kernels with and without empty-space skipping")])
    ti.init(arch=ti.cpu, offline_cache=False, fast_math=False, log_level=ti.WARN)
    init_taichi("cpu")
    config = ti.lang.impl.current_cfg()
    stems = args.shaders or sorted(p.stem for p in (ROOT / "shaders").glob("*.py"))
    view = {"yaw": 30.0, "time": 0.3}
    # (the default, the other): advanced optimisations off / on, or skipping / none
    order = (True, False) if args.skipping else (False, True)
    rows = []
    for stem in stems:
        path = ROOT / "shaders" / f"{stem}.py"
        shaders: dict = {}
        compiles: dict = {variant: [] for variant in order}
        # each kernel twice, A B B A: a process's second compile of a shader is helped by
        # what its first left in the front end's caches (the source's texts)
        for variant in order + order[::-1]:
            skip = variant if args.skipping else True
            config.advanced_optimization = False if args.skipping else variant
            shader = shadie_ti.load(path, datasets=shipped_datasets(path, args.data),
                                    skip=skip)
            start = time.perf_counter()
            shader.warm_up()
            compiles[variant].append(time.perf_counter() - start)
            if variant in shaders:
                shaders[variant].close()
            shaders[variant] = shader
        config.advanced_optimization = False
        compiles = {variant: statistics.mean(times) for variant, times in compiles.items()}
        frames, ratios, same = frames_in_turn(shaders, order, args.rounds, args.size, view)
        first, second = order
        rows.append(f"| `{stem}.py` | {compiles[first]:.2f} / {compiles[second]:.2f} | "
                    f"{statistics.median(frames[first]):.3f} / "
                    f"{statistics.median(frames[second]):.3f} | "
                    f"{min(ratios):.2f}-{max(ratios):.2f} | {same} |")
        print(rows[-1], flush=True)
        for shader in shaders.values():
            shader.close()
    what = "skipping / none" if args.skipping else "off / on"
    command = "python -m benchmarks.compile_settings" + (" --skipping" if args.skipping else "")
    title = ("# Empty-space skipping: what it costs a compile, what it saves a frame"
             if args.skipping else "# Taichi's advanced optimisations: off (the default) / on")
    lines = [
        title, "",
        f"`{command} --rounds {args.rounds} --size {args.size}` on this machine's CPU; "
        "written by benchmarks/compile_settings.py. Seconds; frame times at "
        f"{args.size}x{args.size} are medians of {args.rounds} rounds, the ratio "
        f"{what} taken round by round.", "",
        f"| shader | compile, {what} | frame, {what} | frame {what}, by round | pictures |",
        "| --- | --- | --- | --- | --- |", *rows, ""]
    if not args.skipping:
        lines += ["## The front end's transform: Taichi's functions / frontend_speedups.py", "",
                  "| shader | transform, Taichi's / ours (median of 3) | ours / Taichi's, by "
                  "round |", "| --- | --- | --- |", *front_end_rows(stems, args.data), ""]
    write_result("skipping_compile.md" if args.skipping else "compile_settings.md",
                 "\n".join(lines))
    return 0


def front_end_rows(stems: list[str], data: Path, rounds: int = 3) -> list[str]:
    """The transform (`ensure_compiled`) of each shader's kernel, Taichi's front-end
    functions and ours taking turns."""
    from taichi.lang import kernel_impl
    from taichi.lang.ast import ast_transformer_utils

    import shadie_ti
    from benchmarks.sample import shipped_datasets
    from shadie_ti.to_taichi import frontend_speedups as fs

    def use(ours: bool) -> None:
        context = ast_transformer_utils.ASTTransformerContext
        context.get_pos_info = fs.get_pos_info if ours else fs.ORIGINALS["get_pos_info"]
        kernel_impl._get_tree_and_ctx = (fs._get_tree_and_ctx if ours
                                         else fs.ORIGINALS["get_tree_and_ctx"])

    rows = []
    try:
        for stem in stems:
            path = ROOT / "shaders" / f"{stem}.py"
            times: dict[bool, list[float]] = {False: [], True: []}
            for _ in range(rounds):
                for ours in (False, True):
                    use(ours)
                    shader = shadie_ti.load(path, datasets=shipped_datasets(path, data))
                    start = time.perf_counter()
                    shader.kernel._primal.ensure_compiled(
                        np.zeros((0, 1, 4), np.float32), *shader.context.arrays)
                    times[ours].append(time.perf_counter() - start)
                    shader.close()
            ratios = [a / b for a, b in zip(times[True], times[False])]
            rows.append(f"| `{stem}.py` | {statistics.median(times[False]):.2f} s / "
                        f"{statistics.median(times[True]):.2f} s | "
                        f"{min(ratios):.2f}-{max(ratios):.2f} |")
            print(rows[-1], flush=True)
    finally:
        use(True)
    return rows


if __name__ == "__main__":
    sys.exit(main())
