# The threshold surface of the CT, lit with Phong shading (paper, section 4.3).
# The first sample above the threshold is refined by bisection, so the surface is
# smooth instead of terraced by the step.
ct = data3d('../data/head_ct')

thr = float_param(300, -1000, 2000, 'T')
step = float_param(0.004, 0.001, 0.01, 'S')
light = float3_param(2, -2, 2, min=-4, max=4)
color = float3_param(0.9, 0.85, 0.7, min=0, max=1)

steps = length(E - S) / step
V = normalize(S - E)

for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    if cubic_query_3d(ct, P) > thr:
        # the crossing lies between the previous sample and this one
        below = max(t - 1 / (steps - 1), 0)
        above = t
        for i in range(10):
            mid = (below + above) / 2
            if cubic_query_3d(ct, (1 - mid) * S + mid * E) > thr:
                above = mid
            else:
                below = mid
        Q = (1 - above) * S + above * E
        N = -normalize(cubic_gradient_3d(ct, Q))
        L = normalize(light - Q)
        return phong(L, N, V, color, 1, 20, 0.2)

return 0
