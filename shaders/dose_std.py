# Standard deviation of the dose over the breathing cycle, computed in the shader
# (paper, section 5.4): where motion moves the dose, the spread is large.
ct = data4d('../data/thorax_export')
dose = data4d('../data/thorax_export', series='4D dose', outside=0)
colormap = data1d_rgba('../data/tf/jet.png')

step = float_param(0.005, 0.001, 0.01, 'S')
min_dose = float_param(20, 0, 70, 'D')      # Gy: only points with this mean dose count
std_max = float_param(8, 0.5, 20, 'M')      # Gy at the top of the colormap
opacity = float_param(0.05, 0, 1, 'O')

steps = length(E - S) / step
frames = frame_count(dose)
result = float3(0)
see_through = 1.0

for t in linspace(jitter / steps, 1.0, steps):  # jitter: no fixed-step rings
    P = (1 - t) * S + t * E
    total = 0.0
    total_sq = 0.0
    for f in range(frames):
        d = linear_query_4d(dose, P, f)
        total += d
        total_sq += d * d
    mean = total / frames
    if mean < min_dose:
        continue
    std = sqrt(max(total_sq / frames - mean * mean, 0))
    color = linear_query_1d_rgba(colormap, std / std_max).rgb
    result += see_through * opacity * color
    see_through *= 1 - opacity
    if see_through < 0.01:
        break

# the anatomy as a faint MIP behind, at the mid-inspiration frame
m = 0.0
for t in linspace(0.0, 1.0, steps / 4):
    m = max(m, (linear_query_4d(ct, (1 - t) * S + t * E, 5) + 1000) / 2500)
return result + see_through * 0.3 * float3(m)
