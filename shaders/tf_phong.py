# Transfer function with Phong shading and an opacity scale (paper, section 4.5).
ct = data3d('../data/head_ct')
tf = data1d_rgba('../data/tf/bone.png')

step = float_param(0.004, 0.001, 0.01, 'S')
tf_pos = float_param(400, -1000, 2000, 'P')
tf_width = float_param(600, 10, 2000, 'W')
opacity = float_param(0.5, 0, 1, 'O')
light = float3_param(2, -2, 2, min=-4, max=4)


def transfer(density):
    # table position of a density; below 0 is transparent
    return (density - tf_pos + tf_width) / (2 * tf_width)


steps = length(E - S) / step
V = normalize(S - E)
result = float3(0)
see_through = 1.0

for t in linspace(jitter / steps, 1.0, steps):  # jitter: no fixed-step rings
    P = (1 - t) * S + t * E
    x = transfer(cubic_query_3d(ct, P))
    if x < 0:
        continue
    rgba = linear_query_1d_rgba(tf, x)
    alpha = rgba.a * opacity
    N = -normalize(cubic_gradient_3d(ct, P))
    L = normalize(light - P)
    result += see_through * alpha * phong(L, N, V, rgba.rgb, 1, 50, 0.5)
    see_through *= 1 - alpha
    if see_through < 0.01:
        break

return result
