import numpy as np  # E:1 unsupported: 'import' is not part of the Shadie language
from math import sqrt  # E:1 unsupported: 'import' is not part of the Shadie language
f = lambda x: x  # E:5 unsupported: 'lambda' is not part of the Shadie language
xs = [t * 2 for t in range(3)]  # E:6 unsupported: a list comprehension is not part of the Shadie language
label = 'lung'  # E:9 unsupported: a string is not part of the Shadie language
y = np.sin(T)  # E:5 unsupported: calling '.sin(...)' is not part of the Shadie language
class Beam:  # E:1 unsupported: a class definition is not part of the Shadie language
    pass
with T:  # E:1 unsupported: a 'with' statement is not part of the Shadie language
    pass
try:  # E:1 unsupported: 'try' is not part of the Shadie language
    pass
except:
    pass
global g  # E:1 unsupported: 'global' is not part of the Shadie language
z = float3(*S)  # E:12 unsupported: a starred expression is not part of the Shadie language
if (n := 3) > 2:  # E:5 unsupported: the walrus operator ':=' is not part of the Shadie language
    pass
@cache  # E:2 unsupported: a decorator is not part of the Shadie language
def f2(x):
    return x
a, b = 1, 2  # E:1 unsupported: assigning to several names at once is not part of the Shadie language
c = 5 | 2  # E:5 unsupported: the operator '|' is not part of the Shadie language
d = T is 1  # E:5 unsupported: the operator 'is' is not part of the Shadie language
del c  # E:1 unsupported: 'del' is not part of the Shadie language
assert T > 0  # E:1 unsupported: 'assert' is not part of the Shadie language
q = f"{T}"  # E:5 unsupported: an f-string is not part of the Shadie language
r = {1: 2}  # E:5 unsupported: a dict is not part of the Shadie language
"""a docstring"""  # E:1 unsupported: a string is not part of the Shadie language
w = S.x()  # E:5 unsupported: calling '.x(...)' is not part of the Shadie language
v = S.norm  # E:5 unsupported: attribute access '.norm' is not part of the Shadie language
return 0
