# The equal-work MIP of the benchmark: `samples` trilinear samples a ray, like VTK's
# ray caster at a sample distance of half a voxel (benchmarks/table1.py).
ct = data3d('phantom.npy')
samples = float_param(512, 2, 8192, 'N')

m = -1000.0
for t in linspace(0.0, 1.0, samples):
    m = max(m, linear_query_3d(ct, (1 - t) * S + t * E))
return (m + 1000) / 3000
