# A MIP: linspace with a float count, max as an operator, a cubic query.
ct = data3d('ct')
window = float_param(1500, 100, 3000, 'W')
steps = length(E - S) / 0.002
m = -1000.0
for t in linspace(0.0, 1.0, steps):
    P = (1 - t) * S + t * E
    m = max(m, cubic_query_3d(ct, P))
return clamp((m + 1000) / (window + 1000), 0, 1)
