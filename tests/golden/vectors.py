# Swizzle reads and stores, constant indexing, casts, constructors, every parameter kind.
on = bool_param(True, 'O')
n = int_param(3, 1, 8, 'N')
gain = float2_param(0.5, 2.0, min=0, max=4)
tint = float4_param(1, 0.5, 0.25, 1, min=0, max=1, key='C')
c = float4(0)
c.xz = gain
c.w = n
c[1] = T / 2
v = int3(1, 2, 3) * n
w = float3(v) + S.zyx
same = w == float3(0) or S != E
if on and not same:
    c.rgb = w * 0.1 + c.xyz
return c * tint if T < 10 else float4(float3(int(T)), 1)
