# Tumour-cell survival under the linear-quadratic model (paper, section 5.4):
# after n fractions of dose d, the surviving fraction is exp(-n (alpha d + beta d^2)).
# The planned dose is split evenly over the fractions; survival is shown as a colormap
# inside the ITV, over a faint MIP of the CT for orientation.
ct = data3d('../data/thorax_export', series='CT 4D 0%')
dose = data3d('../data/thorax_export', series='planned dose', outside=0)
itv = data3d('../data/thorax_export', roi='ITV')   # mm from the ITV's surface, < 0 inside
colormap = data1d_rgba('../data/tf/jet.png')

fractions = int_param(30, 1, 40, 'N')    # the planned dose in 30 fractions (2 Gy each at 60 Gy)
alpha = float_param(0.3, 0.01, 1, 'A')      # 1/Gy
beta = float_param(0.03, 0.001, 0.3, 'B')   # 1/Gy^2
step = float_param(0.004, 0.001, 0.01, 'S')
opacity = float_param(0.1, 0, 1, 'O')


def log10_survival(total_dose, n):
    d = total_dose / n
    return -n * (alpha * d + beta * d * d) / log(10)


steps = length(E - S) / step
result = float3(0)
see_through = 1.0
m = 0.0

for t in linspace(jitter / steps, 1.0, steps):  # jitter: no fixed-step rings
    P = (1 - t) * S + t * E
    m = max(m, (linear_query_3d(ct, P) + 1000) / 2500)
    if linear_query_3d(itv, P) > 0:
        continue
    # map log10 survival from 0 (all survive) to -12 (none) across the colormap
    s = log10_survival(linear_query_3d(dose, P), fractions)
    color = linear_query_1d_rgba(colormap, clamp(-s / 12, 0, 1)).rgb
    result += see_through * opacity * color
    see_through *= 1 - opacity

return result + see_through * 0.3 * float3(m)
