"""What a user would pick or write instead of Shadie-Ti, for the side-by-side timings.

- `VtkRayCaster`: VTK's CPU ray caster, `vtkFixedPointVolumeRayCastMapper`, on all
  cores, offscreen, with trilinear interpolation, the sample distance given in voxels
  and automatic sample-distance adjustment off, an orthographic camera that maps the
  image onto the volume's z face. MIP, or compositing through an opacity ramp
  (opacity per sample, early ray termination as VTK does it, VTK's own space leaping).
- `naive_kernels`: a ray caster written directly in Taichi as a careful user would:
  one general camera ray per pixel (origin and direction from the same camera
  numbers as Shadie-Ti's), clipped to the box, `n` samples from entry to exit, the
  voxel coordinate clamped once per sample, then 8 unclamped fetches from a 3D field.
  A MIP and the same compositing as the benchmark's shader.
- `numpy_mip`: the vectorised NumPy/SciPy way: the sample points of a band of rows at
  a time, `scipy.ndimage.map_coordinates(order=1)`, `max` along the ray.

All take the volume as float32 (X, Y, Z) in HU and give an image of the same size
(row 0 at the top). No `from __future__ import annotations` here: Taichi reads
kernel annotations as objects.
"""

import os

import numpy as np

#: the compositing the benchmark's own shader does (`benchmarks/shaders/composite.py`):
#: transparent up to THRESHOLD HU, then an opacity ramp to OPACITY at RAMP_TOP HU
THRESHOLD, RAMP_TOP, OPACITY = 500.0, 1500.0, 0.5
COLOR = (1.0, 0.9, 0.8)
TERMINATE = 0.01


class VtkRayCaster:
    """VTK's fixed-point CPU ray caster on `volume`, viewed along +z, `width` x `height`."""

    def __init__(self, volume: np.ndarray, width: int, height: int, blend: str,
                 sample_distance: float = 0.5, threads: int | None = None):
        import vtk
        from vtk.util import numpy_support

        vtk.vtkObject.GlobalWarningDisplayOff()  # "bad X server connection": it renders offscreen
        nx, ny, nz = volume.shape
        image = vtk.vtkImageData()
        image.SetDimensions(nx, ny, nz)
        image.SetSpacing(1.0, 1.0, 1.0)
        scalars = numpy_support.numpy_to_vtk(np.ascontiguousarray(volume).ravel(order="F"),
                                             deep=True, array_type=vtk.VTK_FLOAT)
        image.GetPointData().SetScalars(scalars)
        mapper = vtk.vtkFixedPointVolumeRayCastMapper()
        mapper.SetInputData(image)
        mapper.AutoAdjustSampleDistancesOff()
        mapper.SetSampleDistance(sample_distance)
        mapper.SetImageSampleDistance(1.0)
        mapper.SetNumberOfThreads(threads or os.cpu_count() or 1)
        prop = vtk.vtkVolumeProperty()
        prop.SetInterpolationTypeToLinear()
        color = vtk.vtkColorTransferFunction()
        opacity = vtk.vtkPiecewiseFunction()
        if blend == "mip":
            mapper.SetBlendModeToMaximumIntensity()
            color.AddRGBPoint(-1000.0, 0.0, 0.0, 0.0)
            color.AddRGBPoint(2000.0, 1.0, 1.0, 1.0)
            opacity.AddPoint(-1000.0, 1.0)
            opacity.AddPoint(3000.0, 1.0)
        else:
            mapper.SetBlendModeToComposite()
            color.AddRGBPoint(-1000.0, *COLOR)
            color.AddRGBPoint(3000.0, *COLOR)
            opacity.AddPoint(-1000.0, 0.0)
            opacity.AddPoint(THRESHOLD, 0.0)
            opacity.AddPoint(RAMP_TOP, OPACITY)
            opacity.AddPoint(3000.0, OPACITY)
            # opacity per sample, not per unit length: the same as the shader's
            prop.SetScalarOpacityUnitDistance(sample_distance)
        prop.SetColor(color)
        prop.SetScalarOpacity(opacity)
        actor = vtk.vtkVolume()
        actor.SetMapper(mapper)
        actor.SetProperty(prop)
        renderer = vtk.vtkRenderer()
        renderer.AddVolume(actor)
        window = vtk.vtkRenderWindow()
        window.SetOffScreenRendering(1)
        window.AddRenderer(renderer)
        window.SetSize(width, height)
        camera = renderer.GetActiveCamera()
        camera.ParallelProjectionOn()
        centre = ((nx - 1) / 2, (ny - 1) / 2, (nz - 1) / 2)
        camera.SetFocalPoint(*centre)
        camera.SetPosition(centre[0], centre[1], -3.0 * nz)
        camera.SetViewUp(0.0, -1.0, 0.0)  # row 0 at y = 0, as Shadie-Ti's view='z'
        camera.SetParallelScale(ny / 2)
        renderer.ResetCameraClippingRange()
        self.window, self.actor = window, actor
        self.size = (width, height)

    def render(self) -> None:
        self.actor.Modified()
        self.window.Render()

    def image(self) -> np.ndarray:
        """The last frame as float RGB in [0, 1], (H, W, 3), row 0 at the top."""
        import vtk
        from vtk.util import numpy_support

        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(self.window)
        grab.ReadFrontBufferOff()
        grab.Update()
        width, height = self.size
        pixels = numpy_support.vtk_to_numpy(grab.GetOutput().GetPointData().GetScalars())
        return pixels.reshape(height, width, -1)[::-1, :, :3] / 255.0


def naive_kernels(volume: np.ndarray, box_lo, box_hi, samples: int):
    """A Taichi MIP and compositing written by hand: `(camera field, mip, composite)`.

    Both take the image (an (H, W, 4) float32 array) and read the camera from the
    camera field that `shadie_ti.runtime.camera_values` fills, so they cast the same
    rays as Shadie-Ti.
    """
    import taichi as ti

    nx, ny, nz = volume.shape
    ct = ti.field(ti.f32, shape=volume.shape)
    ct.from_numpy(np.ascontiguousarray(volume, dtype=np.float32))
    from shadie_ti.to_taichi.footer import CAMERA_SIZE

    camera = ti.field(ti.f32, shape=CAMERA_SIZE)
    lo = ti.math.vec3(*[float(v) for v in box_lo])
    hi = ti.math.vec3(*[float(v) for v in box_hi])
    scale = ti.math.vec3(nx / float(box_hi[0] - box_lo[0]), ny / float(box_hi[1] - box_lo[1]),
                         nz / float(box_hi[2] - box_lo[2]))
    top = ti.math.vec3(nx - 1.001, ny - 1.001, nz - 1.001)
    n = samples
    threshold, ramp, opacity, terminate = THRESHOLD, RAMP_TOP - THRESHOLD, OPACITY, TERMINATE
    color = ti.math.vec3(*COLOR)

    @ti.func
    def sample(p):
        u = ti.min(ti.max((p - lo) * scale - 0.5, 0.0), top)  # clamp once
        i = ti.cast(u, ti.i32)
        f = u - i
        x, y, z = i[0], i[1], i[2]
        c00 = ct[x, y, z] * (1 - f[2]) + ct[x, y, z + 1] * f[2]
        c01 = ct[x, y + 1, z] * (1 - f[2]) + ct[x, y + 1, z + 1] * f[2]
        c10 = ct[x + 1, y, z] * (1 - f[2]) + ct[x + 1, y, z + 1] * f[2]
        c11 = ct[x + 1, y + 1, z] * (1 - f[2]) + ct[x + 1, y + 1, z + 1] * f[2]
        return ((c00 * (1 - f[1]) + c01 * f[1]) * (1 - f[0])
                + (c10 * (1 - f[1]) + c11 * f[1]) * f[0])

    @ti.func
    def ray(row, col, height, width):
        """Entry and exit of the pixel's ray in the box (orthographic or perspective)."""
        origin = ti.math.vec3(camera[1], camera[2], camera[3])
        forward = ti.math.vec3(camera[4], camera[5], camera[6])
        right = ti.math.vec3(camera[7], camera[8], camera[9])
        up = ti.math.vec3(camera[10], camera[11], camera[12])
        sx = (col + 0.5) / width
        sy = (row + 0.5) / height
        d = forward
        if camera[0] > 0.5:
            origin = origin + sx * right + sy * up
        else:
            d = (forward + (2 * sx - 1) * right + (1 - 2 * sy) * up).normalized()
        inv = 1.0 / ti.select(ti.abs(d) < 1e-12, 1e-12, d)
        t0 = (lo - origin) * inv
        t1 = (hi - origin) * inv
        near = ti.max(ti.min(t0, t1).max(), 0.0)
        far = ti.max(t0, t1).min()
        return origin + near * d, origin + far * d, near < far

    @ti.kernel
    def mip(out: ti.types.ndarray(dtype=ti.math.vec4, ndim=2)):
        for row, col in ti.ndrange(out.shape[0], out.shape[1]):
            S, E, hit = ray(row, col, out.shape[0], out.shape[1])
            value = 0.0
            if hit:
                m = -1000.0
                for k in range(n):
                    m = ti.max(m, sample(S + (k / (n - 1.0)) * (E - S)))
                value = (m + 1000.0) / 3000.0
            out[row, col] = ti.math.vec4(value, value, value, 1.0)

    @ti.kernel
    def composite(out: ti.types.ndarray(dtype=ti.math.vec4, ndim=2)):
        for row, col in ti.ndrange(out.shape[0], out.shape[1]):
            S, E, hit = ray(row, col, out.shape[0], out.shape[1])
            result = ti.math.vec3(0.0)
            if hit:
                see_through = 1.0
                for k in range(n):
                    v = sample(S + (k / (n - 1.0)) * (E - S))
                    if v > threshold:
                        a = ti.min((v - threshold) / ramp, 1.0) * opacity
                        result += see_through * a * color
                        see_through *= 1 - a
                        if see_through < terminate:
                            break
            out[row, col] = ti.math.vec4(result, 1.0)

    return camera, mip, composite


def numpy_mip(volume: np.ndarray, starts: np.ndarray, ends: np.ndarray, samples: int,
              band: int = 8) -> np.ndarray:
    """MIP by `map_coordinates`: `starts`/`ends` are the rays' entry and exit points in
    voxel coordinates (H, W, 3); a band of rows at a time to bound memory."""
    from scipy.ndimage import map_coordinates

    height, width, _ = starts.shape
    out = np.empty((height, width), np.float32)
    t = np.linspace(0.0, 1.0, samples, dtype=np.float32)[None, None, :, None]
    for top in range(0, height, band):
        s, e = starts[top:top + band, :, None, :], ends[top:top + band, :, None, :]
        points = s + t * (e - s)  # (band, W, samples, 3)
        values = map_coordinates(volume, points.reshape(-1, 3).T, order=1, mode="nearest")
        out[top:top + band] = values.reshape(points.shape[:3]).max(axis=2)
    return out
