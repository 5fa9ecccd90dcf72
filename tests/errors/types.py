# Type errors: each line independent, each reported.
v = int3(1, 2, 3)
a = v + 0.5  # E:5 operand-type: '+' cannot combine int3 and float
b = S < E  # E:5 vector-order: '<' orders numbers only, not float3 and float3
c = length(float4(1))  # E:12 arg-type: argument 1 of 'length' must be float3 (v), not float4
d = S.w  # E:5 swizzle: float3 has no component 'w' (it has .x .y .z)
e = S[3]  # E:5 index: index 3 is out of range for float3 (0 to 2)
f = dot(S)  # E:5 arg-count: 'dot' takes 2 arguments, got 1
if T > 1:
    g = 1.0
h = g * 2  # E:5 block-local: 'g' is local to the if block on line 9 and does not exist here
S = E  # E:1 read-only: cannot assign to 'S': the predefined name S is read-only
length(S)  # W:1 unused-value: this expression's value is not used
return T > 1  # E:1 result-type: a shader returns float (grey), float3 (RGB) or float4 (RGBA), not boolean
