# Three independent mistakes: all three are reported in one run.
ct = data3d('ct')
m = 0.0
for t in linspace(0.0, 1.0, 200):
    P = (1 - t) * S + t * E
    m = max(m, P)  # E:5 assign-type: cannot assign float3 to 'm', a float since line 3
    if m:  # E:8 condition-type: a condition must be a boolean, not float
        break
return m + dnsity  # E:12 undefined-name: undefined name 'dnsity'
