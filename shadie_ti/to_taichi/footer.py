"""The footer: what turns a shader (one ray in, one colour out) into an image.

For pixel (row, col) of an H x W image: the camera's ray through the pixel
centre, clipped to the scene box (slab method); rays that miss get the
background; a hit calls the shader with the entry and exit points S and E and
turns its result into RGBA (docs/language.md): float is grey, float3 is RGB with alpha 1,
float4 is premultiplied RGBA composited over the background (alpha kept).

The camera is one f32 field (`CAMERA_SLOTS`) written by the runtime before each
launch, so moving the camera never recompiles. Imports Taichi only.
"""


import taichi as ti

from .frontend_speedups import install

install()  # before the definitions below: `kernel_impl._inside_class` is asked by each

# `x: ti.template()` tells Taichi how to pass an argument; it is no type mypy knows
# (pyproject.toml turns that check off for the modules of Taichi functions)
vec3 = ti.math.vec3
vec4 = ti.math.vec4

#: layout of the camera field (see `runtime.camera_values`)
CAMERA_SLOTS = {
    "mode": 0,            # 0: perspective, 1: orthographic axis view
    "origin": 1,          # perspective: the eye; orthographic: the image's corner ray origin
    "direction": 4,       # perspective: forward; orthographic: the ray direction
    "right": 7,           # perspective: right * tan(fov/2) * aspect; orthographic: the u edge
    "up": 10,             # perspective: up * tan(fov/2); orthographic: the v edge
    "box_lo": 13,
    "box_hi": 16,
    "background": 19,
    "region": 22,         # row offset, column offset, full height, full width (0: the image)
}
CAMERA_SIZE = 26


@ti.func
def _vec(camera: ti.template(), start: ti.template()):
    return vec3(camera[start], camera[start + 1], camera[start + 2])


@ti.func
def camera_ray(camera: ti.template(), row, col, height, width):
    origin = _vec(camera, CAMERA_SLOTS["origin"])
    forward = _vec(camera, CAMERA_SLOTS["direction"])
    right = _vec(camera, CAMERA_SLOTS["right"])
    up = _vec(camera, CAMERA_SLOTS["up"])
    sx = (ti.cast(col, ti.f32) + 0.5) / width
    sy = (ti.cast(row, ti.f32) + 0.5) / height
    direction = forward
    if camera[CAMERA_SLOTS["mode"]] > 0.5:
        origin = origin + sx * right + sy * up
    else:
        direction = (forward + (2.0 * sx - 1.0) * right + (1.0 - 2.0 * sy) * up).normalized()
    return origin, direction


@ti.func
def clip_to_box(origin, direction, lo, hi):
    """Entry and exit parameters of the ray in the box [lo, hi]; hit when t_near < t_far."""
    t_near = 0.0
    t_far = 1e30
    for axis in ti.static(range(3)):
        if ti.abs(direction[axis]) < 1e-12:
            if origin[axis] < lo[axis] or origin[axis] > hi[axis]:
                t_far = -1.0
        else:
            t0 = (lo[axis] - origin[axis]) / direction[axis]
            t1 = (hi[axis] - origin[axis]) / direction[axis]
            t_near = ti.max(t_near, ti.min(t0, t1))
            t_far = ti.min(t_far, ti.max(t0, t1))
    return t_near, t_far


@ti.func
def to_rgba(value, result: ti.template(), background):
    rgba = vec4(0.0)
    if ti.static(result == "float"):
        rgba = vec4(value, value, value, 1.0)
    elif ti.static(result == "float3"):
        rgba = vec4(value[0], value[1], value[2], 1.0)
    else:
        alpha = value[3]
        rgba = vec4(value[0] + (1.0 - alpha) * background[0],
                    value[1] + (1.0 - alpha) * background[1],
                    value[2] + (1.0 - alpha) * background[2], alpha)
    return positive_zeros(rgba)


@ti.func
def positive_zeros(rgba):
    """-0.0 as +0.0 (everything else as it is): an image holds no negative zero. A zero's
    sign shows nowhere, and it depends on the order of operations (max(-0.0, 0.0) keeps
    its first operand), so two renders that agree on every value agree on every bit
    (docs/compiled.md, "What exact means"). Written as a select: Taichi folds x + 0.0."""
    return ti.select(rgba == 0.0, vec4(0.0), rgba)


@ti.func
def jitter_of(row, col):
    """The shader's `jitter`: interleaved gradient noise (Jimenez 2014) of the pixel's
    column and row in the full image, in [0, 1): fract(52.9829189 * fract(0.06711056 *
    col + 0.00583715 * row)), in float32. It depends on nothing else (not the time, the
    camera or the parameters), so every frame and every band of a frame gets the same."""
    x = ti.cast(col, ti.f32)
    y = ti.cast(row, ti.f32)
    inner = 0.06711056 * x + 0.00583715 * y
    inner = inner - ti.floor(inner)
    outer = 52.9829189 * inner
    return outer - ti.floor(outer)


@ti.func
def pixel(shader: ti.template(), camera: ti.template(), result: ti.template(), row, col,
          height, width):
    """The colour of pixel (row, col) of the height x width image being written; when the
    camera's region says so, that image is a band of a larger one (progressive rendering
    writes a frame in slabs of rows). The shader is called as shader(S, E)."""
    return _pixel(shader, camera, result, row, col, height, width, False)


@ti.func
def pixel_jittered(shader: ti.template(), camera: ti.template(), result: ti.template(), row,
                   col, height, width):
    """`pixel` for a shader that reads `jitter`: called as shader(S, E, jitter)."""
    return _pixel(shader, camera, result, row, col, height, width, True)


@ti.func
def _pixel(shader: ti.template(), camera: ti.template(), result: ti.template(), row, col,
           height, width, jittered: ti.template()):
    region = ti.static(CAMERA_SLOTS["region"])
    full_row = row + ti.cast(camera[region], ti.i32)
    full_col = col + ti.cast(camera[region + 1], ti.i32)
    full_height = ti.select(camera[region + 2] > 0.5, ti.cast(camera[region + 2], ti.i32),
                            height)
    full_width = ti.select(camera[region + 3] > 0.5, ti.cast(camera[region + 3], ti.i32), width)
    background = _vec(camera, CAMERA_SLOTS["background"])
    origin, direction = camera_ray(camera, full_row, full_col, full_height, full_width)
    lo = _vec(camera, CAMERA_SLOTS["box_lo"])
    hi = _vec(camera, CAMERA_SLOTS["box_hi"])
    t_near, t_far = clip_to_box(origin, direction, lo, hi)
    rgba = vec4(background[0], background[1], background[2], 0.0)
    if t_near < t_far:
        S = origin + t_near * direction
        E = origin + t_far * direction
        if ti.static(jittered):
            rgba = to_rgba(shader(S, E, jitter_of(full_row, full_col)), result, background)
        else:
            rgba = to_rgba(shader(S, E), result, background)
    return rgba
