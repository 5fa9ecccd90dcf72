"""The sample data the benchmarks run on, written once into a folder, and where a shipped
shader's `../data/NAME` datasets lie in it."""

from __future__ import annotations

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
