# Front-to-back volume rendering through a transfer function (paper, section 4.4).
ct = data3d('../data/head_ct')
# the transfer function's points: a preset, shaped in the viewer, or --set tf=FILE.json
tf = tf_param('ct_bone', -1000, 2000, 'F')

step = float_param(0.004, 0.001, 0.01, 'S')
threshold = float_param(150, -1000, 2000, 'L')  # HU below which nothing is seen (skipped)

steps = length(E - S) / step
result = float3(0)
see_through = 1.0

for t in linspace(jitter / steps, 1.0, steps):  # jitter: no fixed-step rings
    P = (1 - t) * S + t * E
    density = cubic_query_3d(ct, P)
    if density < threshold:
        continue
    rgba = linear_query_1d_rgba(tf, density)  # by value, in HU
    result += see_through * rgba.a * rgba.rgb
    see_through *= 1 - rgba.a
    if see_through < 0.01:
        break

return result
