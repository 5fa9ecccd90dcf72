"""Time to picture: per shipped shader, `shadie render` as a user runs it, the Python API,
and an edit in the viewer until the new picture shows.

    python -m benchmarks.startup [--shaders mip tf ...] [--rounds 3] [--edits 20]
                                 [--size 512] [--update-docs docs/benchmarks.md]

On the sample data (written to data/ first if missing), each figure a whole process's
wall time unless it says otherwise, the shaders taking turns round by round:

- **cold render**: `shadie render SHADER -o out.png --size 512x512` with empty caches
  (a fresh SHADIE_CACHE_DIR and TI_OFFLINE_CACHE_FILE_PATH each run);
- **warm render**: the same with the caches of an earlier run;
- **API**: a Python process that runs `shadie_ti.load(SHADER)` and
  `render(512, 512).save(...)`, warm caches, right after the warm render (their ratio
  is taken round by round); inside it, the import, `load`, the first frame and the save
  (the process without the interpreter's start);
- **next frame**: in this process, after a load and a first frame, another frame at
  another yaw;
- **edit** (the viewer's step without a window, in this process and the viewer's render
  processes; `--viewer one-process` as `shadie view --one-process` runs): the shader
  saved with one more line (`edit_marker = N.5`) `--edits` times in a row, each once
  the render processes are idle; from the save to the first picture of the new shader
  (the camera dragged meanwhile, so each step renders), to its refined picture, the
  longest step (the window does not answer during a step) and the frames a second
  until the new picture; the first and the last edit's time;
- **diagnostics**: a save with an undefined name until the viewer shows the error.

Writes benchmarks/results/startup.md, and with `--update-docs` the "Time to picture"
section of that page.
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
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHADERS = ("mip", "position", "implicit_phong", "tf", "tf_phong", "dose4d_cut",
           "mip_tumour", "lung_phases", "dose_std", "lq_survival",
           "dose_margin")
API = """
import json, sys, time
start = time.perf_counter()
import shadie_ti
shader = shadie_ti.load(sys.argv[1], datasets=json.loads(sys.argv[3]))
shader.render({w}, {h}).save(sys.argv[2])
print(json.dumps({{"load_and_first": time.perf_counter() - start}}))
"""
SECTION = "## Time to picture"


def run(command: list[str], env: dict[str, str]) -> tuple[float, str]:
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
    return time.perf_counter() - start, done.stdout


def caches(folder: Path) -> dict[str, str]:
    return dict(os.environ, SHADIE_CACHE_DIR=str(folder / "shadie"),
                TI_OFFLINE_CACHE_FILE_PATH=str(folder / "taichi"))


def time_commands(shaders: list[str], data: Path, size: tuple[int, int], rounds: int,
                  scratch: Path) -> dict[str, dict[str, list]]:
    from benchmarks.sample import shipped_datasets

    warm = caches(scratch / "warm")
    out = scratch / "out.png"
    found: dict[str, dict[str, list]] = {s: {"cold": [], "warm": [], "api": [], "ratio": [],
                                             "inside": []} for s in shaders}
    script = API.format(w=size[0], h=size[1])
    for r in range(rounds + 1):  # round 0 fills the warm caches, uncounted
        for stem in shaders:
            path = ROOT / "shaders" / f"{stem}.py"
            datasets = shipped_datasets(path, data)
            overrides = [f"--data={name}={where}" for name, where in datasets.items()]
            render = [sys.executable, "-m", "shadie_ti", "render", str(path), "-o", str(out),
                      f"--size={size[0]}x{size[1]}", *overrides]
            api = [sys.executable, "-c", script, str(path), str(out), json.dumps(datasets)]
            cold, _ = run(render, caches(Path(tempfile.mkdtemp(dir=scratch))))
            warm_render, _ = run(render, warm)
            api_seconds, printed = run(api, warm)
            if r == 0:
                continue
            entry = found[stem]
            entry["cold"].append(cold)
            entry["warm"].append(warm_render)
            entry["api"].append(api_seconds)
            entry["ratio"].append(warm_render / api_seconds)
            entry["inside"].append(json.loads(printed.strip().splitlines()[-1]))
            print(f"round {r} {stem}: cold {cold:.2f} s, warm {warm_render:.2f} s, API "
                  f"{api_seconds:.2f} s", flush=True)
    return found


def edit_text(source: str, first_line: int, n: int) -> str:
    lines = source.splitlines(keepends=True)
    return "".join(lines[:first_line - 1] + [f"edit_marker = {n}.5\n"] + lines[first_line - 1:])


def time_next_frame(stem: str, data: Path, size: tuple[int, int], rounds: int) -> list[float]:
    """A frame after the first, in this process (`rounds` of them, at other yaws)."""
    import shadie_ti
    from benchmarks.sample import shipped_datasets

    path = ROOT / "shaders" / f"{stem}.py"
    shader = shadie_ti.load(path, datasets=shipped_datasets(path, data))
    shader.render(*size)
    times = []
    for r in range(rounds):
        start = time.perf_counter()
        shader.render(*size, yaw=10.0 * (r + 1))
        times.append(time.perf_counter() - start)
    shader.close()
    return times


def time_edits(stem: str, data: Path, size: tuple[int, int], edits: int,
               scratch: Path, workers: bool = True) -> dict[str, object]:
    """The viewer on a copy of the shader, edited `edits` times, then broken three times.
    With `workers` (as `shadie view` runs), each save waits until the render processes
    are idle (the spare has read the data: a user looking at the picture), and the
    steps drag the camera until the new shader shows, so every step renders."""
    from benchmarks.sample import shipped_datasets
    from shadie_ti.pipeline import compile as front_end
    from shadie_ti.ui.viewer import Input, Viewer

    original = ROOT / "shaders" / f"{stem}.py"
    source = original.read_text(encoding="utf-8")
    first = front_end(original).module.body[0].span.line
    path = Path(tempfile.mkdtemp(dir=scratch)) / original.name
    path.write_text(edit_text(source, first, 0), encoding="utf-8")
    viewer = Viewer(path, datasets=shipped_datasets(original, data), size=size,
                    log=lambda line: None, workers=workers)

    def step(drag: int | None = None) -> tuple[object, float]:
        began = time.perf_counter()
        held = frozenset({"LMB"}) if drag is not None else frozenset()
        x = 0.5 if drag is None else 0.3 + 0.01 * (drag % 30)
        shown = viewer.step(Input(size=size, now=time.monotonic(), cursor=(x, 0.5),
                                  held=held))
        return shown, time.perf_counter() - began

    def settle() -> None:
        # the picture done, and no load in flight or to come (the shader shown, first
        # or saved, swapped for the same with skipping, `Viewer._upgrade`)
        while step()[0].state != "done" or (viewer.pool is not None and (
                viewer.pool.loading is not None or viewer._unskipped)):
            time.sleep(0.005)
        if viewer.pool is not None:
            if viewer.pool.wants_spare(viewer.shader):
                step()  # a done picture starts the spare
            viewer.pool.wait_idle()

    settle()
    pictures, refined, longest, frames = [], [], 0.0, []
    for n in range(1, edits + 1):
        settle()
        old = viewer.shader
        path.write_text(edit_text(source, first, n), encoding="utf-8")
        saved = time.perf_counter()
        picture, count = None, 0
        while True:
            shown, took = step(count if picture is None else None)
            count += picture is None
            longest = max(longest, took)
            if viewer.shader is not old:
                picture = picture or time.perf_counter() - saved
                if shown.state == "done":
                    break
            time.sleep(0.005)  # a window's frame
        pictures.append(picture)
        refined.append(time.perf_counter() - saved)
        frames.append(count / picture)
    diagnostics = []
    for n in range(3):
        path.write_text(edit_text(source, first, 0) + f"undefined_{n} = nowhere{n}\n",
                        encoding="utf-8")
        saved = time.perf_counter()
        while viewer.error is None or f"nowhere{n}" not in viewer.error:
            step()
            time.sleep(0.005)
        diagnostics.append(time.perf_counter() - saved)
    viewer.close()
    return {"pictures": pictures, "refined": refined, "longest": longest,
            "diagnostics": diagnostics, "fps": frames}


def report(found: dict, edits: dict, size: tuple[int, int], command: str) -> str:
    def span(values: list[float]) -> str:
        return f"{min(values):.2f}-{max(values):.2f}"

    w, h = size
    lines = [
        SECTION, "",
        f"`{command}` on this machine ({os.cpu_count()} cores, the CPU); written by "
        "benchmarks/startup.py, whose docstring says what each figure is. Medians of the "
        "rounds, seconds; a ratio is taken round by round (min-max).", "",
        f"| shader | cold render {w}x{h} | warm render | API process | render / API | "
        "API, inside its process | next frame |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for stem, entry in found.items():
        inside = entry["inside"]
        lines.append(
            f"| `{stem}.py` | {statistics.median(entry['cold']):.2f} | "
            f"{statistics.median(entry['warm']):.2f} | {statistics.median(entry['api']):.2f} | "
            f"{span(entry['ratio'])} | "
            f"{statistics.median(i['load_and_first'] for i in inside):.2f} | "
            f"{statistics.median(entry['next']):.2f} |")
    for mode, by_shader in edits.items():
        count = len(next(iter(by_shader.values()))["pictures"])
        how = ("with render processes, as `shadie view` runs (each save once the spare is "
               "idle; the camera dragged until the new shader shows)" if mode == "workers"
               else "in one process (`shadie view --one-process`)")
        lines += [
            "", f"Live edits in the viewer, {how}: {count} saves in a row, each a new "
            f"kernel; {w}x{h} view.", "",
            "| shader | save to new picture (median, max) | first / last edit | "
            "save to refined picture | longest step (window not answering) | "
            "frames a second until the new picture | save to error shown |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for stem, e in by_shader.items():
            p = e["pictures"]
            lines.append(
                f"| `{stem}.py` | {statistics.median(p):.2f}, {max(p):.2f} | "
                f"{p[0]:.2f} / {p[-1]:.2f} | {statistics.median(e['refined']):.2f} | "
                f"{e['longest']:.2f} | {statistics.median(e['fps']):.1f} | "
                f"{max(e['diagnostics']):.2f} |")
    return "\n".join(lines) + "\n"


def update_docs(page: Path, text: str) -> None:
    """Replace the page's section (to the next `## `) with `text`, or append it."""
    old = page.read_text(encoding="utf-8")
    if SECTION in old:
        head, rest = old.split(SECTION, 1)
        tail = rest[rest.find("\n## "):] if "\n## " in rest else ""
        new = head + text.rstrip("\n") + "\n" + tail
    else:
        new = old.rstrip("\n") + "\n\n" + text
    page.write_text(new, encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shaders", nargs="+", default=list(SHADERS))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--edits", type=int, default=20, help="0: no viewer edits")
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--viewer", nargs="+", choices=("workers", "one-process"),
                        default=["workers"], help="how the viewer runs for the edits")
    parser.add_argument("--skip-commands", action="store_true",
                        help="only the viewer's edits (no cold, warm, API, next frame)")
    parser.add_argument("--data", type=Path, default=ROOT / "data")
    parser.add_argument("--update-docs", type=Path)
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from benchmarks.sample import ensure_sample_data

    ensure_sample_data(args.data)
    size = (args.size, args.size)
    with tempfile.TemporaryDirectory(prefix="shadie-startup-") as folder:
        scratch = Path(folder)
        found = {} if args.skip_commands else time_commands(args.shaders, args.data, size,
                                                              args.rounds, scratch)
        os.environ.update(caches(scratch / "warm"))  # the kernels of the renders above
        from shadie_ti.runtime import init_taichi

        init_taichi("cpu")
        for stem in found:
            found[stem]["next"] = time_next_frame(stem, args.data, size, args.rounds)
        edits: dict[str, dict] = {}
        for mode in args.viewer if args.edits else ():
            edits[mode] = {}
            for stem in args.shaders:
                edits[mode][stem] = time_edits(stem, args.data, size, args.edits, scratch,
                                               workers=mode == "workers")
                print(f"edits {mode} {stem}: {edits[mode][stem]}", flush=True)
    command = "python -m benchmarks.startup " + " ".join(
        a for a in (argv if argv is not None else sys.argv[1:]) if a != "--update-docs"
        and not a.endswith(".md"))
    text = report(found, edits, size, command.strip())
    out = ROOT / "benchmarks" / "results" / "startup.md"
    out.write_text(text, encoding="utf-8")
    print(text)
    if args.update_docs:
        update_docs(args.update_docs, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
