# Returns inside nested loops, a while loop, a function returning from a loop.
limit = int_param(6, 0, 100)


def first_product(n):
    for i in range(1, 10):
        for j in range(1, 10):
            if i * j > n:
                return float3(i, j, i * j)
    return float3(-1)


x = first_product(limit)
if x.z > 20:
    return x
k = 0
while k < 100:
    k += 1
    if k % 7 == 3:
        continue
    if k > 10:
        break
return x * k
