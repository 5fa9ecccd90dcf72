# Breathing thorax with its 4D dose as a colormap and a cut plane facing the viewer
# (paper, section 5.1). Press C and the arrow keys to sweep the cut through the lungs.
ct = data4d('../data/thorax_export')
dose = data4d('../data/thorax_export', series='4D dose', outside=0)
colormap = data1d_rgba('../data/tf/jet.png')
tf = tf_param('ct_bone', -1000, 2000, 'F')  # the points: a preset, the viewer, --set

step = float_param(0.004, 0.001, 0.01, 'S')
breaths = float_param(0.25, 0, 2, 'B')          # breathing cycles per second
dose_threshold = float_param(10, 0, 70, 'D')    # Gy: below this, no dose shown
dose_max = float_param(60, 1, 80, 'M')          # Gy at the top of the colormap
dose_opacity = float_param(0.25, 0, 1, 'O')
cut = float_param(0, -1, 1, 'C')                # 0 cuts through the centre; -1 keeps all
light = float3_param(2, -2, 2, min=-4, max=4)

frame = T * breaths * frame_count(ct)
steps = length(E - S) / step
V = normalize(S - E)
result = float3(0)
see_through = 1.0

for t in linspace(jitter / steps, 1.0, steps):  # jitter: no fixed-step rings
    P = (1 - t) * S + t * E
    density = cubic_query_4d_cut(ct, P, V, cut, frame)
    rgba = linear_query_1d_rgba(tf, density)  # by value, in HU
    color = float3(0)
    alpha = rgba.a
    if alpha > 0:
        # anatomy: the transfer function's colour, lit
        N = -normalize(cubic_gradient_4d(ct, P, frame))
        color = phong(normalize(light - P), N, V, rgba.rgb, 1, 50, 0.3)
    gy = linear_query_4d_cut(dose, P, V, cut, frame)
    if gy > dose_threshold:
        # dose: a glowing colour-mapped cloud, denser where the dose is higher
        level = min(gy / dose_max, 1)
        glow = dose_opacity * level * level
        result += see_through * glow * linear_query_1d_rgba(colormap, level).rgb
        see_through *= 1 - glow
    result += see_through * alpha * color
    see_through *= 1 - alpha
    if see_through < 0.01:
        break

return result
