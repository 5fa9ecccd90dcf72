"""Reading a planning export against the same data in one file each: the 4D CT as ten
DICOM series against a 4D MHA, the ITV as a signed distance from the RT Structure Set
against a NIfTI mask, the dose per phase as ten RT Dose files against a 4D MHA.

    python -m benchmarks.exports [--rounds 3] [--data data]

One process, the contenders interleaved round by round (A B C ... A B C ...), each read
in full (the values summed); seconds per read, per round.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: label -> (path in the sample data, declaration kind, options)
CONTENDERS = {
    "4D CT, 10 DICOM series (export)": ("thorax_export", "data4d", {}),
    "4D CT, 4D MHA": ("thorax_4dct.mha", "data4d", {}),
    "ITV, signed distance from RS.dcm": ("thorax_export", "data3d", {"roi": "ITV"}),
    "ITV, NIfTI mask": ("thorax_itv.nii.gz", "data3d", {}),
    "4D dose, 10 RT Dose files": ("thorax_export", "data4d", {"series": "4D dose"}),
    "4D dose, 4D MHA": ("thorax_dose4d.mha", "data4d", {}),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--data", type=Path, default=ROOT / "data")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from benchmarks.sample import ensure_sample_data
    from shadie_ti.volumes4d import read_dataset

    ensure_sample_data(args.data)
    times: dict[str, list[float]] = {label: [] for label in CONTENDERS}
    for _ in range(args.rounds):
        for label, (name, kind, options) in CONTENDERS.items():
            start = time.perf_counter()
            np.asarray(read_dataset(args.data / name, kind, dict(options)).values).sum()
            times[label].append(time.perf_counter() - start)
    width = max(map(len, CONTENDERS))
    for label, seconds in times.items():
        print(f"{label:{width}s}  " + "  ".join(f"{s:.2f}" for s in seconds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
