"""DVHs of a planning export at clinical size: ours (`shadie_ti.dvh`) against
dicompyler-core's (`benchmarks/dicompyler_peer.py`) on the same files.

    python -m benchmarks.dvh [--rounds 3] [--folder /tmp/dvh_export] [--small]

`write_export` writes a real-format export with the project's writers: a CT series of
512x512x100 (0.98 mm, 3 mm slices; `--small`: 128x128x30), an RT Structure Set of seven
ROIs contoured slice by slice from masks on that grid (BODY, two lungs, heart, spinal
cord, oesophagus, PTV), and an RT Dose of 200x200x100 (2.5 mm, its planes on the CT's
slices; `--small`: 200x200x30) of four crossing beams around the PTV. Then, in one
process, the contenders interleaved round by round (ours, the peer, ours, ...): every ROI's
DVH, seconds per round and their ratio; and `shadie dvh FOLDER --json` in a fresh process
(Python's start, imports, Taichi's start, the kernel from Taichi's offline cache, the
reads: what a user waits for). The numbers of both for each ROI are printed side by side.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

CLINICAL = {"ct": (512, 512, 100), "fov": 500.0, "slice": 3.0, "dose": (200, 200, 100),
            "dose_spacing": 2.5}
SMALL = {"ct": (128, 128, 30), "fov": 500.0, "slice": 3.0, "dose": (200, 200, 30),
         "dose_spacing": 2.5}


def write_export(folder: Path, size: dict = CLINICAL) -> Path:
    """The export of the module docstring in `folder` (CT*.dcm, RS.dcm, RD.dcm)."""
    from shadie_ti.volumes4d.writers import (
        RoiSpec,
        uid,
        write_dicom_series,
        write_rt_dose,
        write_rt_struct,
    )

    folder.mkdir(parents=True, exist_ok=True)
    nx, ny, nz = size["ct"]
    pixel = size["fov"] / nx
    ct = np.diag([pixel, pixel, size["slice"], 1.0])
    ct[:3, 3] = (-(nx - 1) / 2 * pixel, -(ny - 1) / 2 * pixel, -(nz - 1) / 2 * size["slice"])
    x = ct[0, 3] + pixel * np.arange(nx)
    y = ct[1, 3] + pixel * np.arange(ny)
    z = ct[2, 3] + size["slice"] * np.arange(nz)
    X, Y = np.meshgrid(x, y, indexing="ij")

    def ellipsoid(cx, cy, cz, ax, ay, az):
        return ((X[..., None] - cx) / ax) ** 2 + ((Y[..., None] - cy) / ay) ** 2 + \
            ((z[None, None, :] - cz) / az) ** 2 <= 1

    def cylinder(cx, cy, r, z0, z1):
        inside = (X - cx) ** 2 + (Y - cy) ** 2 <= r * r
        return inside[..., None] & ((z >= z0) & (z <= z1))[None, None, :]

    half = nz * size["slice"] / 2
    body = np.repeat((((X / 210) ** 2 + (Y / 140) ** 2) <= 1)[..., None], nz, axis=2)
    rois = [("BODY", "EXTERNAL", (0, 255, 0), body),
            ("LUNG_L", "ORGAN", (0, 128, 255), ellipsoid(90, -10, 10, 65, 85, 120)),
            ("LUNG_R", "ORGAN", (0, 200, 255), ellipsoid(-90, -10, 10, 70, 85, 125)),
            ("HEART", "ORGAN", (255, 0, 255), ellipsoid(15, -45, -40, 55, 45, 50)),
            ("SPINAL_CORD", "ORGAN", (255, 255, 0), cylinder(0, 85, 7, -half, half)),
            ("ESOPHAGUS", "ORGAN", (160, 82, 45), cylinder(8, 55, 9, -120, 120)),
            ("PTV", "PTV", (255, 0, 0), ellipsoid(55, -20, 20, 30, 30, 30))]
    study, frame = uid(7), uid(7, 100)
    hu = np.where(body, 0.0, -1000.0).astype(np.float32)
    write_dicom_series(folder, hu, ct, study=study, series=uid(7, 200),
                       frame_of_reference=frame, description="CT")
    write_rt_struct(folder / "RS.dcm", [RoiSpec(n, k, c, mask=m) for n, k, c, m in rois], ct,
                    study=study, series=uid(7, 300), frame_of_reference=frame,
                    image_series=uid(7, 200), slices=nz, label="RS")
    dx, dy, dz = size["dose"]
    spacing = size["dose_spacing"]
    dose = np.diag([spacing, spacing, size["slice"], 1.0])
    dose[:3, 3] = (-(dx - 1) / 2 * spacing, -(dy - 1) / 2 * spacing, ct[2, 3])
    write_rt_dose(folder / "RD.dcm", beams(dose, (dx, dy, dz), (55.0, -20.0, 20.0)), dose,
                  study=study, series=uid(7, 301), frame_of_reference=frame)
    return folder


def beams(affine: np.ndarray, shape, target, gy: float = 60.0) -> np.ndarray:
    """Four coplanar beams (gantry 0, 90, 180, 270) of 70 mm through `target`: error-
    function penumbra of 4 mm, 0.5 %/mm attenuation, `gy` at the target."""
    from scipy.special import erf

    i, j, k = (np.arange(n, dtype=np.float64) for n in shape)
    X = affine[0, 3] + affine[0, 0] * i[:, None, None] - target[0]
    Y = affine[1, 3] + affine[1, 1] * j[None, :, None] - target[1]
    Z = affine[2, 3] + affine[2, 2] * k[None, None, :] - target[2]
    total = np.zeros(shape)
    width, sigma = 35.0, 4.0
    for across, depth in ((X, Y), (Y, X), (X, -Y), (Y, -X)):
        profile = 0.25 * (erf((width - np.abs(across)) / sigma) + 1) * \
            (erf((width - np.abs(Z)) / sigma) + 1)
        total = total + gy / 4 * profile * np.exp(-0.005 * (depth + 150))
    at = tuple(int(np.argmin(np.abs(axis))) for axis in (X[:, 0, 0], Y[0, :, 0], Z[0, 0, :]))
    return (total * gy / total[at]).astype(np.float32)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--folder", type=Path, default=Path("/tmp/shadie_dvh_export"))
    parser.add_argument("--small", action="store_true")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "dvh.md",
                        help="the results file the docs quote (with the date, CPU, commit)")
    args = parser.parse_args(argv)
    lines: list[str] = []

    def say(text: str) -> None:
        print(text)
        lines.append(text)

    sys.path.insert(0, str(ROOT))
    from benchmarks.dicompyler_peer import peer_dvh, roi_numbers
    from shadie_ti import dvh

    size = SMALL if args.small else CLINICAL
    if not (args.folder / "RD.dcm").exists():
        start = time.perf_counter()
        write_export(args.folder, size)
        print(f"wrote {args.folder} in {time.perf_counter() - start:.1f} s")
    rs, rd = args.folder / "RS.dcm", args.folder / "RD.dcm"
    numbers = roi_numbers(rs)
    ours_s, peer_s = [], []
    ours = peer = None
    for _ in range(args.rounds):
        start = time.perf_counter()
        ours = dvh(rd, rs)
        ours_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        peer = {name: peer_dvh(rs, rd, number) for name, number in numbers.items()}
        peer_s.append(time.perf_counter() - start)
    assert ours is not None and peer is not None
    say("round  ours s  dicompyler-core s  ratio")
    for n, (a, b) in enumerate(zip(ours_s, peer_s)):
        say(f"{n:5d}  {a:6.2f}  {b:17.2f}  {b / a:5.1f}")
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "shadie_ti", "dvh", str(args.folder),
                           "--json"], capture_output=True, text=True, cwd=ROOT)
    cli = time.perf_counter() - start
    assert done.returncode == 0, done.stderr
    json.loads(done.stdout)
    say(f"shadie dvh FOLDER --json in a fresh process: {cli:.2f} s")
    say("ROI          volume cc (ours, peer)   mean Gy        D95 Gy         max Gy")
    for r in ours.rois:
        p = peer[r.name]
        say(f"{r.name:12s} {r.volume_cc:9.2f} {p['volume_cc']:9.2f}   "
            f"{r.stats.mean:6.2f} {p['mean']:6.2f}  {r.D(95):6.2f} {p['D']['95']:6.2f}  "
            f"{r.stats.maximum:6.2f} {p['max']:6.2f}")
    if args.out:
        from benchmarks.provenance import stamp

        command = "python -m benchmarks.dvh " + " ".join(argv if argv is not None
                                                         else sys.argv[1:])
        body = "\n".join(lines)
        args.out.write_text(f"# DVHs: ours against dicompyler-core\n\n{stamp(command.strip())}"
                            f"\n\n```\n{body}\n```\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
