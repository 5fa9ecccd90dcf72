"""What the Shadie layer costs: generated kernels vs hand-written Taichi, side by side.

    python benchmarks/overhead.py [--size 512] [--volume 256] [--repeat 5] [--arch cpu]

A MIP and a transfer-function shader are rendered through `shadie_ti` and by
hand-written Taichi kernels that do the same work: the same camera and rays, the
same samples (SPEC 2's linspace over length(E - S) / step), the same trilinear
interpolation with the same edge clamp, the same early ray termination. The two
are timed alternately in one process, after a warm-up render each, and the
median frame times and their ratio (generated / hand-written) are printed, with
the largest pixel difference so the two are known to compute the same image.
The volume is the head-and-neck phantom in HU. (No `from __future__ import
annotations` here: Taichi reads kernel annotations as objects.)
"""


import argparse
import math
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np
from timing import median_seconds

import shadie_ti
from shadie_ti.runtime import camera_values, init_taichi
from shadie_ti.volumes4d import phantoms

STEP = 1.0 / 256

MIP = f"""\
ct = data3d('ct.npy')
steps = length(E - S) / {STEP!r}
m = -1000.0
for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    m = max(m, linear_query_3d(ct, P))
return (m + 1000) / 3000
"""

TF = f"""\
ct = data3d('ct.npy')
tf = data1d_rgba('tf.npy')
tf_pos = float_param(400, -1000, 2000, 'P')
tf_width = float_param(600, 10, 2000, 'W')
steps = length(E - S) / {STEP!r}
result = float3(0)
see_through = 1.0
for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    x = (linear_query_3d(ct, P) - tf_pos + tf_width) / (2 * tf_width)
    if x < 0:
        continue
    rgba = linear_query_1d_rgba(tf, x)
    result += see_through * rgba.a * rgba.rgb
    see_through *= 1 - rgba.a
    if see_through < 0.01:
        break
return result
"""


def hand_written_kernels(volume: np.ndarray, table: np.ndarray, box_lo, box_hi):
    """The same two renderers written directly in Taichi, as an expert would."""
    import taichi as ti

    nx, ny, nz = volume.shape
    ct = ti.field(ti.f32, shape=volume.shape)
    ct.from_numpy(volume)
    tf = ti.Vector.field(4, ti.f32, shape=len(table))
    tf.from_numpy(table)
    camera = ti.field(ti.f32, shape=24)
    lo = ti.math.vec3(*box_lo)
    hi = ti.math.vec3(*box_hi)
    scale = ti.math.vec3(nx / (box_hi[0] - box_lo[0]), ny / (box_hi[1] - box_lo[1]),
                         nz / (box_hi[2] - box_lo[2]))
    n_table = len(table)
    step = STEP

    @ti.func
    def sample(p):
        u = (p - lo) * scale - 0.5
        base = ti.floor(u)
        f = u - base
        i = ti.cast(base, ti.i32)
        value = 0.0
        for a, b, c in ti.static(ti.ndrange(2, 2, 2)):
            w = (f[0] if a else 1 - f[0]) * (f[1] if b else 1 - f[1]) * (f[2] if c else 1 - f[2])
            value += w * ct[ti.min(ti.max(i[0] + a, 0), nx - 1),
                            ti.min(ti.max(i[1] + b, 0), ny - 1),
                            ti.min(ti.max(i[2] + c, 0), nz - 1)]
        return value

    @ti.func
    def ray(row, col, height, width):
        eye = ti.math.vec3(camera[1], camera[2], camera[3])
        forward = ti.math.vec3(camera[4], camera[5], camera[6])
        right = ti.math.vec3(camera[7], camera[8], camera[9])
        up = ti.math.vec3(camera[10], camera[11], camera[12])
        sx = (col + 0.5) / width * 2.0 - 1.0
        sy = 1.0 - (row + 0.5) / height * 2.0
        d = (forward + sx * right + sy * up).normalized()
        t0 = (lo - eye) / d
        t1 = (hi - eye) / d
        near = ti.max(ti.min(t0, t1).max(), 0.0)
        far = ti.max(t0, t1).min()
        return eye, d, near, far

    @ti.func
    def steps(S, E):
        """SPEC 2's linspace over length(E - S) / step: n, the count and the step in t."""
        n = (E - S).norm() / step
        count = ti.cast(ti.floor(n), ti.i32) if n >= 1 else 0
        h = 1.0 / (n - 1.0) if n > 1 else 0.0
        return n, count, h

    @ti.func
    def point(S, E, n, h, k):
        t = k * h
        if k > 0 and k == n - 1.0:
            t = 1.0
        return (1 - t) * S + t * E

    @ti.kernel
    def mip(out: ti.types.ndarray(dtype=ti.math.vec4, ndim=2)):
        for row, col in ti.ndrange(out.shape[0], out.shape[1]):
            eye, d, near, far = ray(row, col, out.shape[0], out.shape[1])
            color = ti.math.vec4(0.0)
            if near < far:
                S, E = eye + near * d, eye + far * d
                n, count, h = steps(S, E)
                m = -1000.0
                for k in range(count):
                    m = ti.max(m, sample(point(S, E, n, h, k)))
                g = (m + 1000.0) / 3000.0
                color = ti.math.vec4(g, g, g, 1.0)
            out[row, col] = color

    @ti.kernel
    def transfer(out: ti.types.ndarray(dtype=ti.math.vec4, ndim=2), tf_pos: ti.f32,
                 tf_width: ti.f32):
        for row, col in ti.ndrange(out.shape[0], out.shape[1]):
            eye, d, near, far = ray(row, col, out.shape[0], out.shape[1])
            color = ti.math.vec4(0.0)
            if near < far:
                S, E = eye + near * d, eye + far * d
                n, count, h = steps(S, E)
                result = ti.math.vec3(0.0)
                see_through = 1.0
                for k in range(count):
                    x = (sample(point(S, E, n, h, k)) - tf_pos + tf_width) / (2 * tf_width)
                    if x >= 0:
                        u = ti.min(ti.max(x * n_table - 0.5, 0.0), n_table - 1.0)
                        i = ti.cast(ti.floor(u), ti.i32)
                        f = u - i
                        rgba = (1 - f) * tf[i] + f * tf[ti.min(i + 1, n_table - 1)]
                        result += see_through * rgba[3] * rgba.xyz
                        see_through *= 1 - rgba[3]
                        if see_through < 0.01:
                            break
                color = ti.math.vec4(result, 1.0)
            out[row, col] = color

    return camera, mip, transfer


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512, help="image width and height")
    parser.add_argument("--volume", type=int, default=256, help="volume edge in voxels")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--arch", default="cpu")
    args = parser.parse_args(argv)
    arch = init_taichi(args.arch)
    n = args.volume
    print(f"# overhead: {args.size}x{args.size} image, {n}^3 head phantom, step {STEP:.5f}, "
          f"trilinear, arch {arch}")
    grid = phantoms.centred_grid((n, n, n), (240.0, 240.0, 240.0))
    volume = phantoms.head_ct(grid)
    table = phantoms.colormap("bone")
    folder = Path(tempfile.mkdtemp(prefix="shadie-bench-"))
    np.save(folder / "ct.npy", volume)
    np.save(folder / "tf.npy", table)
    (folder / "mip.py").write_text(MIP)
    (folder / "tf.py").write_text(TF)
    shaders = {"MIP": shadie_ti.load(folder / "mip.py", arch=args.arch),
               "TF": shadie_ti.load(folder / "tf.py", arch=args.arch)}
    scene = shaders["MIP"].scene
    camera, mip, transfer = hand_written_kernels(volume, table, scene.box_lo, scene.box_hi)
    view = dict(yaw=30.0, pitch=15.0, distance=2.5, fov=40.0)
    camera.from_numpy(camera_values(args.size, args.size, pan=(0, 0), view=None, scene=scene,
                                    background=(0, 0, 0), **view))
    size = args.size
    hand = {
        "MIP": lambda out: mip(out),
        "TF": lambda out: transfer(out, 400.0, 600.0),
    }
    print("| shader | generated (s) | hand-written (s) | ratio | max pixel difference |")
    print("| --- | --- | --- | --- | --- |")
    for name, shader in shaders.items():
        frame = shader.render(size, size, **view)  # warm-up: compiles (or loads the cache)
        reference = np.zeros((size, size, 4), np.float32)
        hand[name](reference)
        difference = float(np.abs(frame.rgba[..., :3] - reference[..., :3]).max())
        generated_times, hand_times = [], []
        run_generated = lambda shader=shader: shader.render(size, size, **view)  # noqa: E731
        run_hand = lambda kernel=hand[name]: kernel(  # noqa: E731
            np.zeros((size, size, 4), np.float32))
        for _ in range(args.repeat):  # alternate, so drift affects both alike
            generated_times.append(median_seconds(run_generated, 1))
            hand_times.append(median_seconds(run_hand, 1))
        g, h = statistics.median(generated_times), statistics.median(hand_times)
        print(f"| {name} | {g:.3f} | {h:.3f} | {g / h:.3f} | {difference:.2e} |")
        if not math.isfinite(difference) or difference > 1e-3:
            print(f"warning: {name}: the two renderers disagree", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
