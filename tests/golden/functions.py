# Functions inlined per call site, with a dataset argument, a 4D cut query and float4.
ct = data4d('lung/ct', periodic=True)
tf = data1d_rgba('tf.png')
cut = float_param(-1, -1, 1, 'C')


def sample(vol, p, f):
    return cubic_query_4d_cut(vol, p, normalize(S - E), cut, f)


def shade(x):
    return linear_query_1d_rgba(tf, x / 400)


frame = T * frame_count(ct) / 4
a = sample(ct, S, frame)
b = sample(ct, 0.5 * (S + E), frame + 1)
color = shade(a) + shade(b)
g = cubic_gradient_4d(ct, E, frame)
return float4(color.rgb * max(dot(normalize(g), float3(0, 0, 1)), 0), color.a / 2)
