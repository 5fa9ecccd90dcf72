"""The sample data the benchmarks run on, written once into a folder, and where a shipped
shader's `../data/NAME` datasets lie in it."""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path

STAMP = ".sample-data-complete"  # the Makefile's stamp too: a folder written whole


def ensure_sample_data(data: Path, small: bool = False) -> None:
    """Write the sample data into `data` unless a complete copy is there."""
    if (data / STAMP).exists():
        return
    from shadie_ti.volumes4d.sample_data import write_sample_data

    print(f"writing the sample data to {data}", flush=True)
    write_sample_data(data, small=small)
    (data / STAMP).touch()


def shipped_datasets(shader: Path, data: Path) -> dict[str, str]:
    """The shader's `../data/NAME` datasets (and transfer-function files), read from
    data/NAME (`load(datasets=...)`, a movie's spec)."""
    from shadie_ti.pipeline import compile

    return {d.name: str(data / d.path.removeprefix("../data/"))
            for d in compile(shader).module.datasets if d.path.startswith("../data/")}


def shader_arguments(description: str, argv: list[str] | None, rounds: int,
                     flags: Sequence[tuple[str, str]] = ()) -> argparse.Namespace:
    """The options of a benchmark over the shipped shaders (`--shaders`, `--rounds`,
    `--size`, `--data`, and each of `flags`, (name, help), a switch), parsed, with the
    sample data written into `--data` if need be."""
    root = Path(__file__).resolve().parent.parent
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--shaders", nargs="+")
    parser.add_argument("--rounds", type=int, default=rounds)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--data", type=Path, default=root / "data")
    for name, text in flags:
        parser.add_argument(name, action="store_true", help=text)
    args = parser.parse_args(argv)
    ensure_sample_data(args.data)
    return args


def write_result(name: str, text: str) -> Path:
    """benchmarks/results/NAME, and the text printed."""
    out = Path(__file__).resolve().parent / "results" / name
    out.write_text(text, encoding="utf-8")
    print(text)
    return out


def frames_in_turn(shaders: dict, order: tuple, rounds: int, size: int, view: dict,
                   alternate: bool = False) -> tuple[dict, list[float], str]:
    """Frames of two loaded shaders (`shaders[order[0]]`, `shaders[order[1]]`) at `size`
    squared, in turn, `rounds` times (`alternate`: which goes first changes each round):
    each one's seconds, the ratio order[0] / order[1] round by round, and how their
    pictures at 128x128 compare ('identical', or the largest difference)."""
    import numpy as np

    frames: dict = {key: [] for key in order}
    for turn in range(rounds):
        for key in (order[::-1] if alternate and turn % 2 else order):
            start = time.perf_counter()
            shaders[key].render(size, size, **view)
            frames[key].append(time.perf_counter() - start)
    ratios = [a / b for a, b in zip(frames[order[0]], frames[order[1]])]
    one, two = (shaders[key].render(128, 128, **view).rgba for key in order)
    same = "identical" if np.array_equal(one, two, equal_nan=True) else \
        f"within {np.nanmax(np.abs(one - two)):.1g}"
    return frames, ratios, same
