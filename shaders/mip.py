# Maximum-intensity projection of the head-and-neck CT (paper, section 4.1).
# Each pixel shows the densest tissue its ray meets, in Hounsfield units mapped to grey.
ct = data3d('../data/head_ct')

window_low = float_param(-200, -1000, 1000, 'L')
window_high = float_param(1500, 0, 3000, 'H')

steps = length(E - S) / 0.002
m = -1000.0

for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    m = max(m, cubic_query_3d(ct, P))

return clamp((m - window_low) / (window_high - window_low), 0, 1)
