# The equal-work compositing of the benchmark: transparent up to 500 HU (the paper's
# idiom for transparent samples), then an opacity ramp to 0.5 at 1500 HU, the same as
# VTK's opacity transfer function; the ray stops when less than 1 % shows through.
ct = data3d('phantom.npy')
samples = float_param(512, 2, 8192, 'N')

result = float3(0)
see_through = 1.0
for t in linspace(0.0, 1.0, samples):
    v = linear_query_3d(ct, (1 - t) * S + t * E)
    if v <= 500:
        continue
    a = min((v - 500) / 1000, 1) * 0.5
    result += see_through * a * float3(1, 0.9, 0.8)
    see_through *= 1 - a
    if see_through < 0.01:
        break
return result
