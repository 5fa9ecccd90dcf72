# Transfer function with Phong shading and an opacity scale (paper, section 4.5).
ct = data3d('../data/head_ct')
# the transfer function's points: a preset, shaped in the viewer, or --set tf=FILE.json
tf = tf_param('ct_bone', -1000, 2000, 'F')

step = float_param(0.004, 0.001, 0.01, 'S')
threshold = float_param(150, -1000, 2000, 'L')  # HU below which nothing is seen (skipped)
opacity = float_param(0.5, 0, 1, 'O')
light = float3_param(2, -2, 2, min=-4, max=4)


def shade(rgba, P, V):
    # the transfer function's colour lit by one light, its normal from the CT's gradient
    N = -normalize(cubic_gradient_3d(ct, P))
    L = normalize(light - P)
    return phong(L, N, V, rgba.rgb, 1, 50, 0.5)


steps = length(E - S) / step
V = normalize(S - E)
result = float3(0)
see_through = 1.0

for t in linspace(jitter / steps, 1.0, steps):  # jitter: no fixed-step rings
    P = (1 - t) * S + t * E
    density = cubic_query_3d(ct, P)
    if density < threshold:
        continue
    rgba = linear_query_1d_rgba(tf, density)
    alpha = rgba.a * opacity
    result += see_through * alpha * shade(rgba, P, V)
    see_through *= 1 - alpha
    if see_through < 0.01:
        break

return result
