# First hit of a density threshold, shown as its position in RGB (paper, section 4.2),
# refined by bisection between the last sample below the threshold and the first above.
ct = data3d('../data/head_ct')

thr = float_param(300, -1000, 2000, 'T')
step = float_param(0.004, 0.001, 0.01, 'S')

steps = length(E - S) / step

for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    if cubic_query_3d(ct, P) > thr:
        below = max(t - 1 / (steps - 1), 0)
        above = t
        for i in range(10):
            mid = (below + above) / 2
            if cubic_query_3d(ct, (1 - mid) * S + mid * E) > thr:
                above = mid
            else:
                below = mid
        return (1 - above) * S + above * E

return 0
