"""The cost of placing datasets by their affine at query time, against resampling at load.

    python benchmarks/placement.py [--size 256] [--repeat 5]

Shadie-Ti keeps every dataset on its own grid and maps each query point with a
3x4 scene-to-voxel matrix that is a compile-time constant (docs/rendering.md).
This renders a MIP of a dose grid placed three ways in the same CT, side by side:
- axis-aligned (own origin and spacing: three multiply-adds per query),
- oblique (rotated 25 degrees: nine),
- resampled at load onto the CT grid with SciPy (`affine_transform`, order 1),
and prints the median frame times, their ratios, and the resampling's load time
and memory, which the per-query placement avoids.
"""

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import shadie_ti
from shadie_ti.runtime import init_taichi
from shadie_ti.volumes4d.writers import write_mha

SHADER = """\
ct = data3d('ct.mha')
dose = data3d('{dose}', outside=0)
m = 0.0
for t in linspace(0.0, 1.0, length(E - S) * 256):
    m = max(m, linear_query_3d(dose, (1 - t) * S + t * E))
return m / 60
"""


def affine(spacing, origin, degrees=0.0):
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    matrix = np.eye(4)
    matrix[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.diag(spacing)
    matrix[:3, 3] = origin
    return matrix


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    init_taichi("cpu")
    folder = Path(tempfile.mkdtemp(prefix="shadie-placement-"))
    ct_shape, ct_affine = (256, 256, 160), affine((1.5, 1.5, 2.0), (-192.0, -192.0, -160.0))
    write_mha(folder / "ct.mha", np.zeros(ct_shape, np.int16), ct_affine)
    rng = np.random.default_rng(0)
    dose = rng.uniform(0, 60, (60, 50, 40)).astype(np.float32)
    placements = {"axis-aligned": affine((4.0, 4.0, 4.0), (-100.0, -80.0, -60.0)),
                  "oblique": affine((4.0, 4.0, 4.0), (-100.0, -80.0, -60.0), 25.0)}
    for name, matrix in placements.items():
        write_mha(folder / f"{name}.mha", dose, matrix)
    from scipy.ndimage import affine_transform

    start = time.perf_counter()
    # CT voxel -> dose voxel, then resample the dose onto the CT grid
    to_dose = np.linalg.inv(placements["oblique"]) @ ct_affine
    resampled = affine_transform(dose, to_dose[:3, :3], to_dose[:3, 3], output_shape=ct_shape,
                                 order=1, mode="constant", cval=0.0).astype(np.float32)
    resample_seconds = time.perf_counter() - start
    write_mha(folder / "resampled.mha", resampled, ct_affine)
    times = {}
    view = dict(yaw=30.0, pitch=20.0)
    shaders = {}
    for name in ("axis-aligned", "oblique", "resampled"):
        (folder / f"{name}.py").write_text(SHADER.format(dose=f"{name}.mha"))
        shaders[name] = shadie_ti.load(folder / f"{name}.py")
        shaders[name].render(args.size, args.size, **view)  # warm-up
        times[name] = []
    for _ in range(args.repeat):
        for name, shader in shaders.items():
            start = time.perf_counter()
            shader.render(args.size, args.size, **view)
            times[name].append(time.perf_counter() - start)
    base = statistics.median(times["axis-aligned"])
    print(f"# placement cost: MIP of a 60x50x40 dose grid in a {ct_shape} CT, "
          f"{args.size}x{args.size}, median of {args.repeat}")
    print("| placement | frame (s) | vs axis-aligned |")
    print("| --- | --- | --- |")
    for name in shaders:
        median = statistics.median(times[name])
        print(f"| {name} | {median:.3f} | {median / base:.2f} |")
    print(f"resampling onto the CT grid at load: {resample_seconds:.2f} s, "
          f"{resampled.nbytes / 2**20:.0f} MiB instead of {dose.nbytes / 2**20:.1f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
