# The planned dose on the ITV and on a margin around it, drawn as smooth surfaces from
# the RT Structure Set's signed distance (mm from the ITV's surface, negative inside):
# the margin (5 mm, as a PTV is grown) is a translucent shell, the ITV inside it opaque,
# both coloured by the dose they receive and lit. A margin colder than the ITV shows
# where the tumour, as it breathes, would leave the high dose. A faint MIP of the CT
# lies behind.
ct = data3d('../data/thorax_export', series='CT 4D 0%')
dose = data3d('../data/thorax_export', series='planned dose', outside=0)
itv = data3d('../data/thorax_export', roi='ITV')
colormap = data1d_rgba('../data/tf/jet.png')

margin = float_param(5, 0, 20, 'M')           # mm around the ITV
shell_opacity = float_param(0.45, 0, 1, 'O')
dose_low = float_param(40, 0, 80, 'L')        # Gy at the bottom of the colormap
dose_high = float_param(66, 1, 90, 'H')       # Gy at the top
step = float_param(0.003, 0.001, 0.01, 'S')
light = float3_param(2, -2, 2, min=-4, max=4)

steps = length(E - S) / step


def crossing(level, t):
    # where the distance falls below `level` between the sample before t and t
    outside_t = max(t - step / length(E - S), 0.0)
    inside_t = t
    for i in range(12):
        mid = (outside_t + inside_t) / 2
        if cubic_query_3d(itv, (1 - mid) * S + mid * E) < level:
            inside_t = mid
        else:
            outside_t = mid
    return (1 - inside_t) * S + inside_t * E


def shade(Q):
    N = normalize(cubic_gradient_3d(itv, Q))  # the distance grows outwards
    gy = linear_query_3d(dose, Q)
    rgb = linear_query_1d_rgba(colormap, (gy - dose_low) / (dose_high - dose_low)).rgb
    lit = phong(normalize(light - Q), N, normalize(S - E), rgb, 0.8, 30, 0.3)
    return 0.25 * rgb + lit  # an ambient share: the side away from the light is not black


m = 0.0
result = float3(0)
see_through = 1.0
in_shell = False

for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    m = max(m, (linear_query_3d(ct, P) + 1000) / 2500)
    d = cubic_query_3d(itv, P)
    if not in_shell and d < margin:
        in_shell = True
        result += see_through * shell_opacity * shade(crossing(margin, t))
        see_through *= 1 - shell_opacity
    if d < 0:
        result += see_through * shade(crossing(0.0, t))
        see_through = 0.0
        break

return result + see_through * 0.3 * float3(m)
