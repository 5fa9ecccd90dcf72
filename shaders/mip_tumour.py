# The tumour volume (ITV) volume-rendered, with a MIP of the CT around it, so the
# tumour can be found at a glance (paper, section 5.2).
ct = data3d('../data/thorax_export', series='CT 4D 0%')
itv = data3d('../data/thorax_export', roi='ITV')   # mm from the ITV's surface, < 0 inside
# the tumour's colours: the hot colormap's table over -200..200 HU (a PNG as the source)
tf = tf_param('../data/tf/hot.png', -200, 200, 'F')

step = float_param(0.004, 0.001, 0.01, 'S')
exposure = float_param(-1, -4, 2, 'X')
tumour_opacity = float_param(0.2, 0, 1, 'O')

steps = length(E - S) / step
m = 0.0
result = float3(0)
see_through = 1.0

for t in linspace(jitter / steps, 1.0, steps):  # jitter: no fixed-step rings
    P = (1 - t) * S + t * E
    density = cubic_query_3d(ct, P)
    if linear_query_3d(itv, P) > 0:
        m = max(m, (density + 1000) / 3000)
        continue
    rgba = linear_query_1d_rgba(tf, density)
    alpha = tumour_opacity * rgba.a
    result += see_through * alpha * rgba.rgb
    see_through *= 1 - alpha

if result == float3(0):
    return m * pow(2, exposure)
return result + see_through * m * pow(2, exposure)
