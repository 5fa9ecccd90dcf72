# An unobstructed view into the lungs: skip the chest wall by rendering only after
# the ray has crossed above tau1 (soft tissue) and then below tau2 (lung)
# (paper, section 5.3). Shown at one breathing phase, lit so vessels stand out.
ct = data4d('../data/thorax_export')
tf = tf_param('ct_lung', -1000, 1000, 'L')  # the points: a preset, the viewer, --set

phase_index = float_param(0, 0, 9, 'F')
tau1 = float_param(-300, -1000, 500, 'A')
tau2 = float_param(-600, -1000, 500, 'B')
step = float_param(0.004, 0.001, 0.01, 'S')
light = float3_param(2, -2, 2, min=-4, max=4)

steps = length(E - S) / step
V = normalize(S - E)
phase = 0
result = float3(0)
see_through = 1.0

for t in linspace(jitter / steps, 1.0, steps):  # jitter: no fixed-step rings
    P = (1 - t) * S + t * E
    density = cubic_query_4d(ct, P, phase_index)
    if phase == 0 and density > tau1: phase = 1
    if phase == 1 and density < tau2: phase = 2
    if phase == 2:
        rgba = linear_query_1d_rgba(tf, density)  # by value, in HU
        if rgba.a > 0:
            N = -normalize(linear_gradient_4d(ct, P, phase_index))
            color = phong(normalize(light - P), N, V, rgba.rgb, 0.9, 30, 0.4)
            result += see_through * rgba.a * color
            see_through *= 1 - rgba.a
            if see_through < 0.01:
                break

return result
