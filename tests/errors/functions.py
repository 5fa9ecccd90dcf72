def grow(x):
    return grow(x + 1)  # E:12 recursion: 'grow' calls itself (grow -> grow); functions are inlined, so recursion is not possible
def nothing(x):  # E:1 no-return: function 'nothing' never returns a value
    y = x
def twice(x):
    return 2 * x
a = grow(1)
b = nothing(1)
c = twice(1, 2)  # E:5 arg-count: 'twice' takes 1 argument, got 2
d = twice(S)
e = twice  # E:5 unsupported: a function used as a value is not part of the Shadie language
for i in range(3):
    def inner(x):  # E:5 unsupported: a function inside a block is not part of the Shadie language
        return x
break  # E:1 loop-control: 'break' outside a loop
def unused(x):
    return x + nonsense  # E:16 undefined-name: undefined name 'nonsense'
def float(x):  # E:1 builtin-name: 'float' is a builtin function; give the function another name
    return 2.0
def halve(x):
    x = x * 0.5  # E:5 assign-type: cannot assign float to 'x', an int since line 20
    return x
h = halve(1) + halve(2)
return d
