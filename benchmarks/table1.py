"""The paper's Table 1 as a benchmark suite, beside what a user would use instead.

    python -m benchmarks [--size 512] [--volume 256] [--arch cpu] [--quick]
                         [--frames 8] [--rounds 5] [--data data] [--out benchmarks/results]
                         [--update-docs docs/benchmarks.md]

Two parts, each timed in one process with the contenders interleaved (A B C A B C
...), so the machine's drift affects all alike; ratios are taken round by round.

1. **Table 1.** The paper's eight examples with the shipped shaders on the sample data
   (written to `--data` first if missing): the median frame time and fps over a camera
   rotating about the volume (pitch 15, yaw in `--frames` steps, T advancing for 4D),
   at `--size` squared, with the data sizes, the step in scene units and in voxels of
   the reference, the share of samples evaluated (empty-space skipping), and the
   paper's figure on a Tesla C1060 beside it.
2. **Equal work.** One synthetic CT (`--volume`^3 float32: air at -1000 HU with noise,
   a skull-like shell at 1200 HU, a soft interior) viewed along z, `--size` squared,
   2 x `--volume` trilinear samples a ray (half a voxel apart), by VTK's CPU ray
   caster, a naive hand-written Taichi kernel, NumPy/SciPy `map_coordinates` (MIP
   only) and Shadie-Ti (benchmarks/shaders/mip.py and composite.py), with and without
   empty-space skipping, and off the axis (yaw 30, pitch 15).

Writes `table1.md`, `table1.csv` and `table1.png` into `--out`; `--update-docs` also
replaces the results section of docs/benchmarks.md. The images of the contenders
are compared (the largest difference is printed), so a fast wrong renderer shows.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SHADERS = ROOT / "shaders"
HERE = Path(__file__).resolve().parent

#: (Table 1 name, shipped shader, the paper's frame time in seconds on a Tesla C1060)
TABLE1 = [
    ("MIP", "mip", 0.24),
    ("Position", "position", 0.17),
    ("Implicit", "implicit_phong", 0.13),
    ("TF", "tf", 0.16),
    ("Phong", "tf_phong", 0.17),
    ("Dose", "dose4d_cut", 0.25),
    ("MIP + Vol", "mip_tumour", 0.35),
    ("Lung", "lung_phases", 0.14),
]
#: the equal-work shaders, in benchmarks/shaders/
SHADER_FILES = {"MIP": "mip.py", "composite": "composite.py"}
MARK_BEGIN = "<!-- results: written by python -m benchmarks --update-docs -->"
MARK_END = "<!-- end of results -->"


@dataclass
class Row:
    section: str
    name: str
    contender: str
    times: list[float] = field(default_factory=list)
    paper: float | None = None
    data: str = ""
    step: str = ""
    evaluated: float | None = None
    ratios: dict[str, list[float]] = field(default_factory=dict)  # vs contender -> per round

    @property
    def median(self) -> float:
        return statistics.median(self.times)

    @property
    def fps(self) -> float:
        return 1.0 / self.median


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512, help="image width and height")
    parser.add_argument("--volume", type=int, default=256,
                        help="edge of the equal-work volume in voxels")
    parser.add_argument("--arch", default="cpu", choices=("cpu", "cuda", "vulkan", "auto"))
    parser.add_argument("--quick", action="store_true",
                        help="fewer frames and rounds (3 and 2), for a look")
    parser.add_argument("--frames", type=int, help="camera steps per Table 1 example (8)")
    parser.add_argument("--rounds", type=int, help="rounds of the equal-work part (5)")
    parser.add_argument("--data", type=Path, default=ROOT / "data",
                        help="sample data folder (written with shadie sample-data if missing)")
    parser.add_argument("--small-data", action="store_true",
                        help="write the small sample data if it is missing (for tests)")
    parser.add_argument("--out", type=Path, default=HERE / "results")
    parser.add_argument("--update-docs", type=Path, metavar="MD",
                        help="replace the results section of this Markdown file")
    parser.add_argument("--no-counts", action="store_true",
                        help="leave out the Table 1 column of samples evaluated (a second "
                             "compile of each shader, built to count)")
    parser.add_argument("--skip-numpy", action="store_true",
                        help="leave out the (slow) NumPy MIP")
    args = parser.parse_args(argv)
    frames = args.frames or (3 if args.quick else 8)
    rounds = args.rounds or (2 if args.quick else 5)

    from shadie_ti.runtime import init_taichi

    arch = init_taichi(args.arch)
    machine = describe_machine(arch)
    print(f"# Table 1 benchmark on {machine}", flush=True)
    table = table1_rows(args.data, args.small_data, args.size, frames, not args.no_counts)
    equal, agreement = equal_work_rows(args.volume, args.size, rounds, not args.skip_numpy)
    rows = table + equal
    command = "python -m benchmarks " + " ".join(argv if argv is not None else sys.argv[1:])
    markdown = results_markdown(rows, agreement, machine, command.strip(), args)
    args.out.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out / "table1.md", markdown)
    write_csv(args.out / "table1.csv", rows, agreement)
    plot(args.out / "table1.png", rows, machine)
    print(markdown)
    if args.update_docs:
        update_docs(args.update_docs, markdown)
    return 0


# ---------------------------------------------------------------------- part 1: Table 1


def table1_rows(data: Path, small: bool, size: int, frames: int, counts: bool = True
                ) -> list[Row]:
    import shadie_ti

    from .sample import ensure_sample_data, shipped_datasets

    ensure_sample_data(data, small=small)
    rows, shaders = [], []
    for name, stem, paper in TABLE1:
        path = SHADERS / f"{stem}.py"
        datasets = shipped_datasets(path, data)
        shader = shadie_ti.load(path, datasets=datasets)
        evaluated = None
        if counts:
            counted = shadie_ti.load(path, datasets=datasets, count_samples=True)
            got = counted.render(size, size, yaw=30, pitch=15, time=1.0).metadata["samples"]
            total = got["evaluated"] + got["skipped"]
            evaluated = got["evaluated"] / total if total else None
            counted.close()
        row = Row("table1", name, f"shaders/{stem}.py", paper=paper,
                  data=data_sizes(shader), step=step_size(shader), evaluated=evaluated)
        shader.render(size, size, yaw=0, pitch=15)  # compiled, caches warm
        rows.append(row)
        shaders.append(shader)
        print(f"  loaded {name}: {row.data}, step {row.step}", flush=True)
    for i in range(frames):  # interleaved: every example at each camera position in turn
        for row, shader in zip(rows, shaders):
            start = time.perf_counter()
            shader.render(size, size, yaw=360.0 * i / frames, pitch=15.0, time=0.25 * i)
            row.times.append(time.perf_counter() - start)
    return rows


def data_sizes(shader) -> str:
    parts = []
    for name, d in shader.datasets.items():
        shape = "x".join(str(n) for n in d.grid_shape)
        if d.frames:
            shape += f"x{d.frames}"
        parts.append(f"{name} {shape}")
    return ", ".join(parts)


def step_size(shader) -> str:
    """The shader's step parameter (or the literal step of mip.py), in scene units and in
    voxels of the reference (its longest side spans 1 scene unit)."""
    reference = next((d for d in shader.datasets.values() if d.dims == 3), None)
    voxels = max(reference.grid_shape) if reference is not None else 1
    step = shader.params["step"].default if "step" in shader.params else 0.002
    return f"{step:g} ({step * voxels:.2f} voxel)"


# ---------------------------------------------------------------------- part 2: equal work


def skull_phantom(n: int, seed: int = 7) -> np.ndarray:
    """A CT-like head in a box: air (-1000 HU), a skull-like shell (1200 HU, 6 % of the
    radius thick), a soft interior (40 HU), partial-volume edges (a blur of 0.7 voxel) and
    scanner noise (15 HU), float32 (n, n, n)."""
    from scipy.ndimage import gaussian_filter

    x = (np.arange(n, dtype=np.float32) + 0.5) / n * 2.0 - 1.0
    r = np.sqrt(x[:, None, None] ** 2 / 0.92 ** 2 + x[None, :, None] ** 2 / 0.85 ** 2
                + x[None, None, :] ** 2 / 0.95 ** 2)
    volume = np.full((n, n, n), -1000.0, np.float32)
    volume[r < 1.0] = 1200.0
    volume[r < 0.94] = 40.0
    volume = gaussian_filter(volume, 0.7)
    volume += np.random.default_rng(seed).normal(0.0, 15.0, volume.shape).astype(np.float32)
    return volume.astype(np.float32)


def equal_work_rows(n: int, size: int, rounds: int, with_numpy: bool):
    import shadie_ti
    from shadie_ti.runtime import camera_values

    from .contenders import VtkRayCaster, naive_kernels, numpy_mip

    samples = 2 * n
    volume = skull_phantom(n)
    folder = Path(tempfile.mkdtemp(prefix="shadie-bench-"))
    np.save(folder / "phantom.npy", volume)
    params = {"samples": samples}
    datasets = {"ct": folder / "phantom.npy"}
    mip = shadie_ti.load(HERE / "shaders" / SHADER_FILES["MIP"], datasets=datasets)
    composite = shadie_ti.load(HERE / "shaders" / SHADER_FILES["composite"], datasets=datasets)
    mip_plain = shadie_ti.load(HERE / "shaders" / SHADER_FILES["MIP"], datasets=datasets,
                               skip=False)
    composite_plain = shadie_ti.load(HERE / "shaders" / SHADER_FILES["composite"],
                                     datasets=datasets, skip=False)
    scene = mip.scene
    camera, naive_mip, naive_composite = naive_kernels(volume, scene.box_lo, scene.box_hi,
                                                       samples)
    camera.from_numpy(camera_values(size, size, yaw=0, pitch=0, distance=2.5, fov=40,
                                    pan=(0, 0), view="z", scene=scene, background=(0, 0, 0)))
    vtk_mip = VtkRayCaster(volume, size, size, "mip")
    vtk_composite = VtkRayCaster(volume, size, size, "composite")
    naive_out = np.zeros((size, size, 4), np.float32)
    starts = np.zeros((size, size, 3), np.float32)
    rows_, cols = np.mgrid[0:size, 0:size]
    starts[..., 0] = (cols + 0.5) / size * n - 0.5
    starts[..., 1] = (rows_ + 0.5) / size * n - 0.5
    ends = starts.copy()
    starts[..., 2], ends[..., 2] = -0.5, n - 0.5
    view = {"view": "z", "params": params}
    off_axis = {"yaw": 30.0, "pitch": 15.0, "params": params}
    contenders = {
        ("MIP", "VTK"): vtk_mip.render,
        ("MIP", "naive Taichi"): lambda: naive_mip(naive_out),
        ("MIP", "NumPy/SciPy map_coordinates"): lambda: numpy_mip(volume, starts, ends, samples),
        ("MIP", "Shadie-Ti"): lambda: mip.render(size, size, **view),
        ("MIP", "Shadie-Ti, no skipping"): lambda: mip_plain.render(size, size, **view),
        ("MIP", "Shadie-Ti, yaw 30 pitch 15"): lambda: mip.render(size, size, **off_axis),
        ("composite", "VTK"): vtk_composite.render,
        ("composite", "naive Taichi"): lambda: naive_composite(naive_out),
        ("composite", "Shadie-Ti"): lambda: composite.render(size, size, **view),
        ("composite", "Shadie-Ti, no skipping"): lambda: composite_plain.render(size, size,
                                                                               **view),
        ("composite", "Shadie-Ti, yaw 30 pitch 15"): lambda: composite.render(size, size,
                                                                             **off_axis),
    }
    if not with_numpy:
        del contenders[("MIP", "NumPy/SciPy map_coordinates")]
    agreement = compare_images(mip, composite, naive_mip, naive_composite, vtk_mip,
                               vtk_composite, volume, starts, ends, samples, size, params,
                               with_numpy)
    for run in contenders.values():
        run()  # warm: compiled, caches filled
    rows = {key: Row("equal", key[0], key[1],
                     data=f"{n}^3 float32", step="0.5 voxel") for key in contenders}
    for _ in range(rounds):
        for key, run in contenders.items():
            start = time.perf_counter()
            run()
            rows[key].times.append(time.perf_counter() - start)
    for (kind, name), row in rows.items():
        for base in ("VTK", "naive Taichi"):
            reference = rows[(kind, base)].times
            row.ratios[base] = [t / r for t, r in zip(row.times, reference)]
        if name == "Shadie-Ti":
            counted = shadie_ti.load(HERE / "shaders" / SHADER_FILES[kind], datasets=datasets,
                                     count_samples=True)
            got = counted.render(size, size, **view).metadata["samples"]
            row.evaluated = got["evaluated"] / max(got["evaluated"] + got["skipped"], 1)
    return list(rows.values()), agreement


def compare_images(mip, composite, naive_mip, naive_composite, vtk_mip, vtk_composite, volume,
                   starts, ends, samples, size, params, with_numpy) -> dict[str, float]:
    """The largest differences between the contenders' images (grey or RGB in [0, 1])."""
    out = np.zeros((size, size, 4), np.float32)
    ours_mip = mip.render(size, size, view="z", params=params).rgba[..., 0]
    naive_mip(out)
    found = {"MIP: Shadie-Ti vs naive Taichi": float(np.abs(ours_mip - out[..., 0]).max())}
    if with_numpy:
        from .contenders import numpy_mip

        reference = (numpy_mip(volume, starts, ends, samples) + 1000.0) / 3000.0
        found["MIP: Shadie-Ti vs NumPy"] = float(np.abs(ours_mip - reference).max())
    vtk_mip.render()
    found["MIP: Shadie-Ti vs VTK (mean)"] = float(np.abs(
        np.clip(ours_mip, 0, 1) - vtk_mip.image()[..., 0]).mean())
    ours = composite.render(size, size, view="z", params=params).rgba[..., :3]
    naive_composite(out)
    found["composite: Shadie-Ti vs naive Taichi"] = float(np.abs(ours - out[..., :3]).max())
    vtk_composite.render()
    found["composite: Shadie-Ti vs VTK (mean)"] = float(np.abs(
        np.clip(ours, 0, 1) - vtk_composite.image()).mean())
    return found


# ---------------------------------------------------------------------- output


def describe_machine(arch: str) -> str:
    import taichi

    from benchmarks.provenance import cpu

    version = taichi.__version__
    version = ".".join(map(str, version)) if isinstance(version, tuple) else version
    versions = [f"Python {platform.python_version()}", f"Taichi {version}"]
    try:
        import vtk

        versions.append(f"VTK {vtk.vtkVersion.GetVTKVersion()}")
    except ImportError:
        pass
    return f"{cpu()}, arch {arch}; " + ", ".join(versions)


def _ratio(row: Row, base: str, unit: str = "") -> str:
    ratios = row.ratios.get(base)
    if not ratios:
        return ""
    low, mid, high = min(ratios), statistics.median(ratios), max(ratios)
    return f"{mid:.2f}{unit} ({low:.2f}-{high:.2f})"


def results_markdown(rows: list[Row], agreement: dict[str, float], machine: str, command: str,
                     args) -> str:
    size = f"{args.size}x{args.size}"
    lines = [f"Measured on {machine}, {time.strftime('%Y-%m-%d')}, with `{command}`.", "",
             f"**Table 1** (shipped shaders on the sample data, {size}, a camera rotating "
             "about the volume; the paper's figures are a Tesla C1060's):", "",
             "| example | shader | data | step | samples evaluated | frame time (s) | fps "
             "| paper, C1060 (s) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in rows:
        if row.section != "table1":
            continue
        evaluated = f"{100 * row.evaluated:.0f} %" if row.evaluated is not None else ""
        lines.append(f"| {row.name} | `{row.contender}` | {row.data} | {row.step} | "
                     f"{evaluated} | {row.median:.3f} | {row.fps:.1f} | {row.paper:.2f} |")
    equal = [r for r in rows if r.section == "equal"]
    if equal:
        first = equal[0]
        lines += ["", f"**Equal work** ({first.data} skull phantom, {size} rays along z, "
                  f"{2 * args.volume} trilinear samples a ray, {first.step} apart; time per "
                  "frame, and its ratio to VTK's and to the naive kernel's, the median over "
                  "rounds with the range):", "",
                  "| render | contender | frame time (s) | x VTK's time | x naive Taichi's "
                  "| samples evaluated |", "| --- | --- | --- | --- | --- | --- |"]
        for row in equal:
            evaluated = f"{100 * row.evaluated:.0f} %" if row.evaluated is not None else ""
            lines.append(f"| {row.name} | {row.contender} | {row.median:.3f} | "
                         f"{_ratio(row, 'VTK')} | {_ratio(row, 'naive Taichi')} | {evaluated} |")
    verdicts = targets(rows, args.size, describe_arch(machine))
    if verdicts:
        lines += ["", "**Against the targets** (each verdict computed from this run's "
                  "medians):", "", "| target | measured | |", "| --- | --- | --- |"]
        lines += [f"| {target} | {measured} | {verdict} |"
                  for target, measured, verdict in verdicts]
    if agreement:
        lines += ["", "Largest differences between the images (values in [0, 1]; VTK's are "
                  "8-bit and its box is half a voxel smaller, so it is compared on average):",
                  ""]
        lines += [f"- {name}: {value:.2g}" for name, value in agreement.items()]
    return "\n".join(lines) + "\n"


def describe_arch(machine: str) -> str:
    """The arch `describe_machine` named ('cpu', 'cuda', ...)."""
    return machine.split(", arch ", 1)[1].split(";", 1)[0] if ", arch " in machine else ""


def _row(rows: list[Row], section: str, name: str, contender: str) -> Row | None:
    return next((r for r in rows if (r.section, r.name, r.contender) ==
                 (section, name, contender)), None)


def targets(rows: list[Row], size: int, arch: str) -> list[tuple[str, str, str]]:
    """The project's speed targets, each (target, what this run measured, 'met' or 'not
    met'), from this run's rows: never typed into the docs. A target whose rows this run
    did not make is left out; CUDA's is 'not measured' off a GPU."""
    out: list[tuple[str, str, str]] = []

    def median(row: Row | None, base: str) -> float | None:
        return statistics.median(row.ratios[base]) if row and row.ratios.get(base) else None

    def verdict(ok: bool) -> str:
        return "met" if ok else "not met"

    mip = _row(rows, "equal", "MIP", "Shadie-Ti")
    composite = _row(rows, "equal", "composite", "Shadie-Ti")
    naive = median(mip, "naive Taichi")
    if naive is not None:
        out.append(("generated MIP at most 0.8x the naive kernel's time",
                    _ratio(mip, "naive Taichi", "x"), verdict(naive <= 0.8)))  # type: ignore[arg-type]
    for row, name, faster in ((mip, "MIP", 2.0), (composite, "compositing", 1.5)):
        vtk = median(row, "VTK")
        if vtk is not None:
            out.append((f"{name} at least {faster:g}x faster than VTK",
                        f"{_ratio(row, 'VTK', 'x')} VTK's time: {1 / vtk:.1f} times faster",  # type: ignore[arg-type]
                        verdict(vtk <= 1 / faster)))
    for name, row in (("MIP", mip), ("compositing", composite)):
        turned = _row(rows, "equal", row.name if row else "", "Shadie-Ti, yaw 30 pitch 15")
        if row is not None and turned is not None:
            ratio = turned.median / row.median
            out.append((f"{name} off the axis (yaw 30, pitch 15) within 1.5x of the axis view",
                        f"{ratio:.2f}x ({turned.median:.3f} / {row.median:.3f} s)",
                        verdict(ratio <= 1.5)))
    cubic = _row(rows, "table1", "MIP", "shaders/mip.py")
    if cubic is not None and size == 512:
        out.append(("`shaders/mip.py` (cubic) at 512x512 under 1 s a frame",
                    f"{cubic.median:.3f} s", verdict(cubic.median < 1.0)))
    table = [r for r in rows if r.section == "table1"]
    if table:
        slowest = max(table, key=lambda r: r.median)
        out.append(("every Table 1 example at 60 fps on CUDA",
                    f"slowest {slowest.name}: {slowest.fps:.1f} fps" if arch == "cuda"
                    else f"not measured: arch {arch}",
                    verdict(slowest.fps >= 60) if arch == "cuda" else "-"))
    return out


def write_atomic(path: Path, text: str) -> None:
    from shadie_ti.to_taichi.loader import write_atomic as write

    write(path, text)


def write_csv(path: Path, rows: list[Row], agreement: dict[str, float]) -> None:
    """One row per measurement, then one per image comparison (its `difference`)."""
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["section", "name", "contender", "median_s", "fps", "min_s", "max_s",
                         "ratio_to_vtk", "ratio_to_naive", "paper_c1060_s", "data", "step",
                         "evaluated_fraction", "difference"])
        for row in rows:
            ratio = {b: statistics.median(r) for b, r in row.ratios.items() if r}
            writer.writerow([row.section, row.name, row.contender, f"{row.median:.4f}",
                             f"{row.fps:.2f}", f"{min(row.times):.4f}", f"{max(row.times):.4f}",
                             _fmt(ratio.get("VTK")), _fmt(ratio.get("naive Taichi")),
                             _fmt(row.paper), row.data, row.step, _fmt(row.evaluated), ""])
        for name, value in agreement.items():
            writer.writerow(["agreement", name] + [""] * 11 + [f"{value:.3g}"])
    os.replace(tmp, path)


def _fmt(value: float | None) -> str:
    return "" if value is None or not math.isfinite(value) else f"{value:.4g}"


def plot(path: Path, rows: list[Row], machine: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = [r for r in rows if r.section == "table1"]
    equal = [r for r in rows if r.section == "equal"]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1.1, 1]})
    x = np.arange(len(table))
    axes[0].bar(x - 0.2, [r.median for r in table], 0.4, label="Shadie-Ti (this machine)")
    axes[0].bar(x + 0.2, [r.paper for r in table], 0.4, label="Shadie, Tesla C1060 (paper)")
    axes[0].set_xticks(x, [r.name for r in table], rotation=30, ha="right")
    axes[0].set_ylabel("frame time (s)")
    axes[0].set_title("Table 1")
    axes[0].legend()
    labels = [f"{r.name}: {r.contender}" for r in equal]
    y = np.arange(len(equal))
    axes[1].barh(y, [r.median for r in equal],
                 color=["C1" if "Shadie" in r.contender else "C7" for r in equal])
    axes[1].set_yticks(y, labels, fontsize=8)
    axes[1].invert_yaxis()
    axes[1].set_xscale("log")
    axes[1].set_xlabel("frame time (s, log scale)")
    axes[1].set_title("Equal work")
    fig.suptitle(machine, fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def update_docs(path: Path, markdown: str) -> None:
    text = path.read_text(encoding="utf-8")
    start, end = text.index(MARK_BEGIN), text.index(MARK_END)
    new = text[:start + len(MARK_BEGIN)] + "\n\n" + markdown + "\n" + text[end:]
    write_atomic(path, new)


if __name__ == "__main__":
    sys.exit(main())
