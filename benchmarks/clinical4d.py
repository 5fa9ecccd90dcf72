"""4D at clinical size (issue 12): a 4D CT as a DICOM series with temporal positions and
a 4D dose on its own grid, written into a temporary folder, then measured.

    python -m benchmarks.clinical4d [--phases 10] [--size 512] [--slices 150]

Steps:
1. write the case: `--phases` CT phases of size x size x slices (int16 HU, 1 file per
   slice, TemporalPositionIdentifier and TriggerTime), a 4D dose MHA on a coarser grid
   with its own origin, two 1x256 tables for shaders/dose4d_cut.py;
2. load time, ours against SimpleITK's ImageSeriesReader on the same files, interleaved
   (`--rounds`, after one read of each to warm the page cache); SimpleITK is handed each
   phase's file list, so it does no grouping or sorting (ours does);
3. in a subprocess each (peak RSS is per process): load and render dose4d_cut.py at
   `--width`^2, its first frame (with the kernel's compile) and the next frames; the
   peak memory the data costs (against the same run on a tiny case in another process,
   so Taichi, LLVM and the compiled kernels cancel) against the raw and stored sizes;
4. write the table to `--out` (benchmarks/results/clinical4d.md).

Timings are this machine's; tests run it tiny and assert results, never times.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SHADER = ROOT / "shaders" / "dose4d_cut.py"
PHASE_MS = 400.0
OUT = Path(__file__).resolve().parent / "results" / "clinical4d.md"


@dataclass(frozen=True)
class Case:
    folder: Path
    ct: Path
    dose: Path
    tables: Path
    phases: int
    grid: tuple[int, int, int]
    dose_grid: tuple[int, int, int]

    @property
    def raw_bytes(self) -> int:
        """The CT and dose as float32 arrays, unpadded: what a reader used to make."""
        return 4 * self.phases * (int(np.prod(self.grid)) + int(np.prod(self.dose_grid)))

    def datasets(self) -> dict[str, str]:
        return {"ct": str(self.ct), "dose": str(self.dose),
                "colormap": str(self.tables / "jet.png"), "tf": str(self.tables / "bone.png")}


def synthetic_ct(grid: tuple[int, int, int], phase: int, phases: int) -> np.ndarray:
    """A breathing thorax in whole HU: air, a body ellipse, lungs, a tumour that moves."""
    x, y, z = (np.linspace(-1, 1, n, dtype=np.float32) for n in grid)
    X, Y = np.meshgrid(x, y, indexing="ij")
    body = (X / 0.9) ** 2 + (Y / 0.7) ** 2 < 1
    lungs = ((np.abs(X) - 0.4) / 0.3) ** 2 + (Y / 0.45) ** 2 < 1
    shift = 0.15 * np.sin(2 * np.pi * phase / max(phases, 1))
    hu = np.empty(grid, np.float32)
    rng = np.random.default_rng(phase)
    for k, zk in enumerate(z):
        plane = np.where(body, 40.0, -1000.0)
        plane = np.where(body & lungs, -820.0, plane)
        tumour = (X - 0.4) ** 2 + (Y - 0.1) ** 2 + (zk - shift) ** 2 < 0.02
        plane = np.where(tumour, 30.0, plane)
        hu[:, :, k] = np.round(plane + np.where(body, rng.normal(0, 15, plane.shape), 0))
    return hu


def write_case(folder: Path, phases: int, size: int, slices: int) -> Case:
    """Step 1."""
    from PIL import Image

    from shadie_ti.volumes4d.writers import uid, write_dicom_series, write_mha

    grid = (size, size, slices)
    ct_affine = np.diag([0.98, 0.98, 2.0, 1.0])
    ct_affine[:3, 3] = (-250.0, -250.0, -150.0)
    study, series, frame = uid(1, 4), uid(1, 4, 1), uid(1, 4, 2)
    for phase in range(phases):
        write_dicom_series(folder / "ct", synthetic_ct(grid, phase, phases), ct_affine,
                           study=study, series=series, frame_of_reference=frame,
                           description="synthetic 4D CT", phase=phase,
                           trigger_ms=phase * PHASE_MS)
    dose_grid = (max(size // 4, 4), max(size // 4, 4), max(slices // 2, 4))
    dose_affine = np.diag([3.0, 3.0, 3.0, 1.0])
    dose_affine[:3, 3] = (-60.0, -70.0, -80.0)
    gx, gy, gz = np.meshgrid(*(np.linspace(-1, 1, n) for n in dose_grid), indexing="ij")
    dose = np.stack([60.0 * np.exp(-((gx - 0.1 * np.sin(p)) ** 2 + gy ** 2 + gz ** 2) * 3)
                     for p in range(phases)]).astype(np.float32)
    write_mha(folder / "dose4d.mha", dose, dose_affine, PHASE_MS / 1000)
    tables = folder / "tf"
    tables.mkdir(exist_ok=True)
    ramp = np.linspace(0, 1, 256)
    for name, rgba in (("jet", np.stack([ramp, 1 - abs(2 * ramp - 1), 1 - ramp, ramp], -1)),
                       ("bone", np.stack([ramp, ramp, ramp * 0.9, ramp ** 2], -1))):
        Image.fromarray((rgba[None] * 255).astype(np.uint8), "RGBA").save(tables / f"{name}.png")
    return Case(folder, folder / "ct", folder / "dose4d.mha", tables, phases, grid, dose_grid)


def phase_files(case: Case) -> list[list[str]]:
    """Each phase's files, in slice order (as written), for SimpleITK."""
    files = sorted(p.name for p in case.ct.iterdir())
    return [[str(case.ct / f) for f in files if f.startswith(f"P{phase:02d}_")]
            for phase in range(case.phases)]


#: a CT-only shader with empty-space skipping: its load is what `shadie view` does before
#: the first frame's compile (the field made, the series streamed in, brick tables)
RENDERER_SHADER = """ct = data4d('ct')
brightest = -2000.0
for t in linspace(0.0, 1.0, 64):
    brightest = max(brightest, linear_query_4d(ct, (1 - t) * S + t * E, T * frame_count(ct)))
return brightest
"""

#: the rows of the load table, in the order they run in each round
LOADS = {
    "read_dataset: a float32 NumPy array": "numpy",
    "read_dataset, dtype='int16'": "int16",
    "into the renderer: shadie_ti.load (field, brick tables)": "renderer",
    "SimpleITK ImageSeriesReader (an image per phase)": "simpleitk",
}


def load_times(case: Case, rounds: int) -> dict[str, list[float]]:
    """Step 2: seconds per load, ours (read_dataset into NumPy, float32 and int16, and
    into the renderer) and SimpleITK's, interleaved round by round."""
    import SimpleITK as sitk

    import shadie_ti
    from shadie_ti.runtime import init_taichi
    from shadie_ti.volumes4d import read_dataset

    lists = phase_files(case)
    shader = case.folder / "ct_only.py"
    shader.write_text(RENDERER_SHADER, encoding="utf-8")
    init_taichi("cpu")

    def ours(dtype: str) -> None:
        read_dataset(case.ct, "data4d", {"dtype": dtype})

    def renderer() -> None:
        shadie_ti.load(shader, arch="cpu", datasets={"ct": str(case.ct)}).close()

    def simpleitk() -> None:
        for files in lists:
            reader = sitk.ImageSeriesReader()
            reader.SetFileNames(files)
            reader.Execute()

    how = {"numpy": lambda: ours("float32"), "int16": lambda: ours("int16"),
           "renderer": renderer, "simpleitk": simpleitk}
    runs = {name: how[key] for name, key in LOADS.items()}
    times: dict[str, list[float]] = {name: [] for name in runs}
    for run in runs.values():  # warm the page cache for everyone
        run()
    for _ in range(rounds):
        for name, run in runs.items():
            start = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - start)
    return times


# step 3: in a subprocess -------------------------------------------------------------


def _status_kib(field: str) -> int:
    with open("/proc/self/status", encoding="ascii") as f:
        return next(int(line.split()[1]) for line in f if line.startswith(field + ":"))


def _high_water_kib() -> int:
    return _status_kib("VmHWM")


def _reset_high_water() -> int:
    """Start the peak RSS (VmHWM) afresh at the RSS of now (Linux: /proc/self/clear_refs,
    5), so the next peak read is a phase's own; the RSS of now, KiB."""
    with open("/proc/self/clear_refs", "w", encoding="ascii") as f:
        f.write("5")
    return _status_kib("VmRSS")


def child(datasets: dict[str, str], tiny: dict[str, str], width: int, frames: int,
          shader_path: str | None = None) -> dict:
    """Load and render `tiny` (Taichi, LLVM, the kernels that stream data of its kind in:
    compiled), then, each phase's peak RSS measured from its start (`_reset_high_water`):
    load `datasets` (what the data cost: nothing is compiled), compile the kernel
    (`Shader.warm_up`: not the data's), render. The stored size and the frame times."""
    import taichi as ti

    import shadie_ti
    from shadie_ti.runtime import init_taichi

    path = Path(shader_path) if shader_path else SHADER
    # no offline cache: every run compiles its kernels, whatever ran before it
    ti.init(arch=ti.cpu, offline_cache=False, log_level=ti.WARN)
    init_taichi("cpu")
    warm = shadie_ti.load(path, arch="cpu", datasets=tiny)
    warm.render(width, width, time=0.0)
    warm.close()
    base = _reset_high_water()
    start = time.perf_counter()
    shader = shadie_ti.load(path, arch="cpu", datasets=datasets)
    loaded = time.perf_counter() - start
    load_peak, after_load = _high_water_kib(), _status_kib("VmRSS")
    start = time.perf_counter()
    shader.warm_up()
    compiled = time.perf_counter() - start
    before_render = _reset_high_water()
    start = time.perf_counter()
    shader.render(width, width, time=0.0)
    first = time.perf_counter() - start
    nexts = []
    # dose4d_cut.py shows frame T * breaths * frame_count: breaths is 0.25 by default
    per_frame = 1.0 / (0.25 * max(shader.datasets["ct"].frames, 1))
    for n in range(1, frames + 1):
        start = time.perf_counter()
        shader.render(width, width, time=n * per_frame)
        nexts.append(time.perf_counter() - start)
    render_peak = _high_water_kib()
    stored = 0
    for gpu in shader.context.datasets.values():
        if hasattr(gpu, "frame_stride"):
            itemsize = {ti.f16: 2, ti.i16: 2}.get(gpu.values.dtype, 4)
            stored += gpu.frame_stride * max(gpu.frames, 1) * itemsize
    shader.close()
    return {"base_kib": base, "load_peak_kib": load_peak, "after_load_kib": after_load,
            "before_render_kib": before_render,
            "render_peak_kib": render_peak, "stored_bytes": stored, "load_s": loaded,
            "compile_s": compiled, "first_frame_s": first, "next_frame_s": nexts,
            "playback_fps": playback_fps(path, datasets, width)}


def data_costs(measured: dict) -> tuple[int, int]:
    """From `child`'s figures, bytes: the load's peak beyond the base (the data), and the
    peak of load and render together beyond the base, the compile left out (what the load
    left resident, and the render's peak beyond what it started from)."""
    load = (measured["load_peak_kib"] - measured["base_kib"]) * 1024
    render = (measured["after_load_kib"] - measured["base_kib"]
              + measured["render_peak_kib"] - measured["before_render_kib"]) * 1024
    return load, max(load, render)


def playback_fps(path: Path, datasets: dict[str, str], width: int, frames: int = 20) -> float:
    """Frames a second of the viewer playing the breathing cycle with `-p` (one ray per
    2x2 pixels or coarser while the time moves, the view's own budget), each frame the
    viewer's whole step without the display: after the peak was taken."""
    from shadie_ti.ui.viewer import Input, Viewer

    size = (width, width)
    viewer = Viewer(path, datasets=datasets, size=size, progressive=True, log=lambda line: None)
    try:
        now = 0.0
        viewer.step(Input(size, now=now))  # the kernel: compiled, cached
        viewer.playing = True
        start = time.perf_counter()
        for _ in range(frames):
            now += 1 / 30
            viewer.step(Input(size, now=now))
        return frames / (time.perf_counter() - start)
    finally:
        viewer.shader.close()


def measure_in_subprocess(datasets: dict[str, str], tiny: dict[str, str], width: int,
                          frames: int = 3, shader: Path | None = None) -> dict:
    """`child` in a fresh Python: peak RSS is a per-process figure."""
    command = [sys.executable, "-m", "benchmarks.clinical4d", "--child",
               json.dumps({"datasets": datasets, "tiny": tiny, "width": width,
                           "frames": frames, "shader": str(shader) if shader else None})]
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, check=False,
                          # one malloc arena: per-thread arenas (the DICOM reads' threads)
                          # would make the peak depend on the threads' timing
                          env={**os.environ, "SHADIE_PROGRESS": "0", "MALLOC_ARENA_MAX": "1"})
    if done.returncode != 0:
        raise RuntimeError(f"the measuring process failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


# step 4 ----------------------------------------------------------------------------------


def _mib(n: float) -> str:
    return f"{n / 2**20:.0f} MiB"


def report(case: Case, times: dict[str, list[float]], measured: dict, command: str) -> str:
    files = sum(1 for _ in case.ct.iterdir())
    lines = [
        "# 4D at clinical size",
        "",
        f"`{command}` on this machine ({os.cpu_count()} cores); written by "
        "benchmarks/clinical4d.py.",
        "",
        f"Case: {case.phases} phases of {'x'.join(map(str, case.grid))} as a DICOM series "
        f"({files} files, int16 with temporal positions), a 4D dose of "
        f"{'x'.join(map(str, case.dose_grid))} x {case.phases} (MHA, its own grid); "
        f"raw size as float32 {_mib(case.raw_bytes)}.",
        "",
        "## Load time (median of the interleaved rounds)",
        "",
        "| load | median | min | its time / SimpleITK's, round by round | rounds |",
        "| --- | --- | --- | --- | --- |",
    ]
    reference = times[next(name for name in times if name.startswith("SimpleITK"))]
    for name, values in times.items():
        ratios = [a / b for a, b in zip(values, reference)]
        lines.append(f"| {name} | {np.median(values):.2f} s | {min(values):.2f} s | "
                     f"{min(ratios):.2f}-{max(ratios):.2f} x | {len(values)} |")
    _, peak = data_costs(measured)
    stored = measured["stored_bytes"]
    lines += [
        "",
        "## Peak memory and frames (shaders/dose4d_cut.py, one subprocess)",
        "",
        "| figure | value |",
        "| --- | --- |",
        f"| raw size, float32 | {_mib(case.raw_bytes)} |",
        f"| stored (arrays, padded, float32) | {_mib(stored)} |",
        f"| peak RSS of load and render beyond the process's base (the compile left out) | "
        f"{_mib(peak)} ({peak / stored:.2f} x stored, {peak / case.raw_bytes:.2f} x raw) |",
        f"| peak RSS of the process, all in | {_mib(measured['render_peak_kib'] * 1024)} |",
        f"| load (read and stream into the arrays) | {measured['load_s']:.2f} s |",
        f"| compile (no offline cache) | {measured['compile_s']:.2f} s |",
        f"| first frame at {measured['width']}x{measured['width']} | "
        f"{measured['first_frame_s']:.2f} s |",
        f"| next frames (median of {len(measured['next_frame_s'])}) | "
        f"{np.median(measured['next_frame_s']):.2f} s |",
        f"| viewer playing the cycle with -p, frames a second (no display) | "
        f"{measured['playback_fps']:.1f} |",
        "",
    ]
    return "\n".join(lines)


def run(phases: int, size: int, slices: int, width: int, rounds: int, out: Path,
        keep: Path | None = None) -> dict:
    with tempfile.TemporaryDirectory(prefix="clinical4d-") as scratch:
        folder = keep or Path(scratch)
        start = time.perf_counter()
        case = write_case(folder / "case", phases, size, slices)
        written = time.perf_counter() - start
        tiny = write_case(folder / "tiny", 2, 16, 8)
        times = load_times(case, rounds)
        measured = measure_in_subprocess(case.datasets(), tiny.datasets(), width)
        measured.update(width=width)
        command = (f"python -m benchmarks.clinical4d --phases {phases} --size {size} "
                   f"--slices {slices} --width {width} --rounds {rounds}")
        text = report(case, times, measured, command)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + f"\nWriting the case took {written:.1f} s.\n", encoding="utf-8")
        return {"case": case, "times": times, "measured": measured, "text": text}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--phases", type=int, default=10)
    parser.add_argument("--size", type=int, default=512, help="rows and columns per slice")
    parser.add_argument("--slices", type=int, default=150)
    parser.add_argument("--width", type=int, default=512, help="image width and height")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--keep", type=Path, help="write the case here and keep it")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        spec = json.loads(args.child)
        print(json.dumps(child(spec["datasets"], spec["tiny"], spec["width"], spec["frames"],
                               spec.get("shader"))))
        return 0
    result = run(args.phases, args.size, args.slices, args.width, args.rounds, args.out,
                 args.keep)
    print(result["text"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
