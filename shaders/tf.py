# Front-to-back volume rendering through a transfer function (paper, section 4.4).
ct = data3d('../data/head_ct')
tf = data1d_rgba('../data/tf/bone.png')

step = float_param(0.004, 0.001, 0.01, 'S')
tf_pos = float_param(400, -1000, 2000, 'P')     # HU at the middle of the table
tf_width = float_param(600, 10, 2000, 'W')      # HU covered by half the table

steps = length(E - S) / step
result = float3(0)
see_through = 1.0

for t in linspace(jitter / steps, 1.0, steps):  # jitter: no fixed-step rings
    P = (1 - t) * S + t * E
    x = (cubic_query_3d(ct, P) - tf_pos + tf_width) / (2 * tf_width)
    if x < 0:
        continue
    rgba = linear_query_1d_rgba(tf, x)
    result += see_through * rgba.a * rgba.rgb
    see_through *= 1 - rgba.a
    if see_through < 0.01:
        break

return result
