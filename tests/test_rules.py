"""Every type rule of docs/language.md (and the typing side of the statements): one case
that passes and one that fails, as one table.

An expectation is either a dict of variable types (the case must check clean and
give those types), "-> T" (the shader's result type), or "!code" (the compile
must fail, and the first diagnostic must have that code).
"""

import pytest

from shadie_ti.ast_types import CompileError

from .helpers import check_source

V3 = "v = int3(1, 2, 3)\n"

RULES = [
    # --- coercion edges: int ⊑ float, int ⊑ intN, float ⊑ floatN, intN ⊑ floatN
    ("int-to-float", "x = 1.0\nx = 2\n", {"x": "float"}),
    ("float-to-int refused", "x = 1\nx = 2.0\n", "!assign-type"),
    ("int-to-intN", "x = int3(1, 2, 3)\nx = 5\n", {"x": "int3"}),
    ("float-to-intN refused", "x = int3(1, 2, 3)\nx = 5.0\n", "!assign-type"),
    ("float-to-floatN", "x = float3(0)\nx = 1.5\n", {"x": "float3"}),
    ("float3-to-float4 refused", "x = float4(0)\nx = S\n", "!assign-type"),
    ("intN-to-floatN", "x = float3(0)\nx = int3(1, 2, 3)\n", {"x": "float3"}),
    ("floatN-to-intN refused", "x = int3(1, 2, 3)\nx = float3(0)\n", "!assign-type"),
    ("int-to-floatN by transitivity", "x = float4(0)\nx = 3\n", {"x": "float4"}),
    ("boolean is not a number", "x = 1 + True\n", "!not-numeric"),
    ("boolean converts explicitly", "x = float(True) + 1\n", {"x": "float"}),
    # --- operators: two comparable arguments, the higher type
    ("op int+float", "x = 1 + 2.5\n", {"x": "float"}),
    ("op float*float3", "x = 2.0 * S\n", {"x": "float3"}),
    ("op int3+int", V3 + "x = v + 1\n", {"v": "int3", "x": "int3"}),
    ("op int3+float not comparable", V3 + "x = v + 1.5\n", "!operand-type"),
    ("op float3+float4 not comparable", "x = S + float4(0)\n", "!operand-type"),
    ("op int2*float2", "x = int2(1, 2) * float2(0.5, 1)\n", {"x": "float2"}),
    ("op % on floats", "x = T % 2\n", {"x": "float"}),
    ("op on booleans refused", "x = True * False\n", "!not-numeric"),
    ("true division int/int", "x = 1 / 2\n", {"x": "float"}),
    ("true division int3/int", V3 + "x = v / 2\n", {"v": "int3", "x": "float3"}),
    ("floor division int//int", "x = 7 // 2\n", {"x": "int"}),
    ("floor division float", "x = 7.0 // 2\n", {"x": "float"}),
    ("unary minus keeps type", V3 + "x = -v\n", {"v": "int3", "x": "int3"}),
    ("unary minus on boolean", "x = -(T > 1)\n", "!not-numeric"),
    # --- min, max, pow are operators written as calls
    ("max of ints", "x = max(1, 2)\n", {"x": "int"}),
    ("max broadcasts", "x = max(S, 0)\n", {"x": "float3"}),
    ("min of float3 and float2", "x = min(S, float2(0, 0))\n", "!operand-type"),
    ("max takes two", "x = max(1, 2, 3)\n", "!arg-count"),
    ("pow of int and float", "x = pow(2, 0.5)\n", {"x": "float"}),
    ("power operator", "x = 2 ** 3\n", {"x": "int"}),
    ("pow of vectors", "x = pow(S, float4(1))\n", "!operand-type"),
    # --- equality is an operator on comparable types, returning one boolean
    ("vector equality", "x = S == float3(0)\n", {"x": "boolean"}),
    ("equality broadcasts", "x = S == 0\n", {"x": "boolean"}),
    ("equality int float", "x = 1 == 1.0\n", {"x": "boolean"}),
    ("equality float3 float4", "x = S == float4(0)\n", "!operand-type"),
    ("equality boolean int", "x = True == 1\n", "!operand-type"),
    ("equality of booleans", "x = (T > 1) != (T < 2)\n", {"x": "boolean"}),
    # --- ordering is a function of two floats: no vectors
    ("ordering scalars", "x = 1 < 2.5\n", {"x": "boolean"}),
    ("ordering vectors", "x = S < E\n", "!vector-order"),
    ("ordering booleans", "x = True < False\n", "!vector-order"),
    ("chained comparison", "x = 0 < T <= 1\n", {"x": "boolean"}),
    # --- functions have one signature and coerce their arguments to it
    ("length(1) is length(float3(1))", "x = length(1)\n", {"x": "float"}),
    ("length of int3", V3 + "x = length(v)\n", {"v": "int3", "x": "float"}),
    ("dot broadcasts", "x = dot(S, 1)\n", {"x": "float"}),
    ("length of float4", "x = length(float4(0))\n", "!arg-type"),
    ("length of boolean", "x = length(T > 1)\n", "!arg-type"),
    ("length takes one", "x = length(S, E)\n", "!arg-count"),
    ("phong", "x = phong(S, E, S, float3(1), 1, 20, 0.5)\n", {"x": "float3"}),
    ("no keyword arguments", "x = clamp(T, lo=0, hi=1)\n", "!keyword-arg"),
    ("unknown function", "x = lenght(S)\n", "!unknown-function"),
    # --- elementwise maths on float or floatN, same type out
    ("abs of int is float", "x = abs(-1)\n", {"x": "float"}),
    ("sqrt of float3", "x = sqrt(S)\n", {"x": "float3"}),
    ("clamp broadcasts bounds", "x = clamp(S, 0, 1)\n", {"x": "float3"}),
    ("mix with scalar t", "x = mix(S, E, 0.5)\n", {"x": "float3"}),
    ("abs of int3", V3 + "x = abs(v)\n", {"v": "int3", "x": "float3"}),
    ("clamp float3 with float4", "x = clamp(S, float4(0), 1)\n", "!arg-type"),
    ("abs of boolean", "x = abs(T > 1)\n", "!arg-type"),
    ("smoothstep arity", "x = smoothstep(0, 1)\n", "!arg-count"),
    # --- constructors
    ("broadcast", "x = float3(1)\n", {"x": "float3"}),
    ("from parts", "x = float4(S.xy, 0, 1)\n", {"x": "float4"}),
    ("float4(v3, w)", "x = float4(S, 1)\n", {"x": "float4"}),
    ("int() truncates", "x = int(2.7)\n", {"x": "int"}),
    ("too many parts", "x = float3(S, 1)\n", "!arg-count"),
    ("vector into float()", "x = float(S)\n", "!arg-type"),
    ("boolean into float3", "x = float3(T > 1)\n", "!arg-type"),
    # --- rule 1: the type is fixed by the first assignment
    ("rule 1: int into float variable", "m = 0.0\nm = 1\n", {"m": "float"}),
    ("rule 1: float3 into float variable", "m = 0.0\nm = S\n", "!assign-type"),
    ("augmented assignment keeps type", "m = 0.0\nm += 1\nc = float3(0)\nc *= 2\n",
     {"m": "float", "c": "float3"}),
    ("augmented int /= int is float", "i = 4\ni /= 2\n", "!assign-type"),
    ("augmented on undefined name", "m += 1\n", "!undefined-name"),
    # --- rule 2: a variable first assigned inside a block is local to it
    ("rule 2: assigned before the block",
     "c = 0.0\nif T > 1:\n    c = 1.0\nreturn c\n", "-> float"),
    ("rule 2: used after its if block", "if T > 1:\n    c = 1.0\nreturn c\n", "!block-local"),
    ("rule 2: used after its else block",
     "if T > 1:\n    pass\nelse:\n    c = 1.0\nreturn c\n", "!block-local"),
    ("rule 2: loop variable after the loop",
     "for t in linspace(0, 1, 4):\n    pass\nreturn t\n", "!block-local"),
    ("rule 2: same name in two blocks",
     "if T > 1:\n    c = 1.0\nelse:\n    c = S\nreturn 0\n", "-> float"),
    ("loop variable reuses a variable",
     "t = 0.5\nfor t in linspace(0, 1, 4):\n    pass\n", "!loop-var"),
    # --- swizzles and indexing
    ("swizzle read xy", "x = S.xy\n", {"x": "float2"}),
    ("swizzle read reversed", "x = S.zyx\n", {"x": "float3"}),
    ("swizzle read repeats", "x = S.xxyy\n", {"x": "float4"}),
    ("swizzle rgba", "c = float4(S, 1)\nx = c.rgb\ny = c.a\n",
     {"c": "float4", "x": "float3", "y": "float"}),
    ("swizzle of int vector", V3 + "x = v.zy\n", {"v": "int3", "x": "int2"}),
    ("swizzle beyond size", "x = S.w\n", "!swizzle"),
    ("swizzle mixed sets", "x = S.xg\n", "!swizzle"),
    ("swizzle of scalar", "x = T.x\n", "!swizzle"),
    ("swizzle store", "c = float3(0)\nc.x = 1\nc.yz = float2(1, 2)\nc.xy = 0.5\n",
     {"c": "float3"}),
    ("swizzle store repeats", "c = float3(0)\nc.xx = float2(1, 2)\n", "!swizzle"),
    ("swizzle store type", "c = float3(0)\nc.x = S\n", "!assign-type"),
    ("swizzle store to predefined", "S.x = 1\n", "!read-only"),
    ("index read", "x = S[0]\ny = S[-1]\n", {"x": "float", "y": "float"}),
    ("index out of range", "x = S[3]\n", "!index"),
    ("index not constant", "i = 0\nx = S[i]\n", "!index"),
    ("index store", "c = float3(0)\nc[2] = 1\n", {"c": "float3"}),
    # --- conditions are boolean: no truthiness
    ("if boolean", "if T > 1 and not T > 2:\n    pass\n", "-> float"),
    ("if float", "if T:\n    pass\n", "!condition-type"),
    ("while int", "while 1:\n    break\n", "!condition-type"),
    ("conditional expression", "x = 1.0 if T > 1 else 0\n", {"x": "float"}),
    ("conditional expression test", "x = 1 if T else 0\n", "!condition-type"),
    ("conditional expression branches", "x = S if T > 1 else float4(0)\n", "!operand-type"),
    ("and of numbers", "x = T > 1 and 1\n", "!condition-type"),
    ("not of number", "x = not 1\n", "!condition-type"),
    # --- loops
    ("linspace with float count",
     "for t in linspace(0, 1, 10.5):\n    x = t\n    y = x * 2\n", "-> float"),
    ("linspace arity", "for t in linspace(0, 1):\n    pass\n", "!arg-count"),
    ("linspace count of float3", "for t in linspace(0, 1, S):\n    pass\n", "!arg-type"),
    ("range of ints", "n = 0\nfor i in range(1, 9, 2):\n    n += i\n", {"n": "int"}),
    ("range of float", "for i in range(2.5):\n    pass\n", "!arg-type"),
    ("loop over a list", "for t in [0, 1]:\n    pass\n", "!loop-form"),
    ("linspace outside a for", "x = linspace(0, 1, 3)\n", "!loop-form"),
    ("while loop", "i = 0\nwhile i < 10:\n    i += 1\n", {"i": "int"}),
    ("break outside a loop", "break\n", "!loop-control"),
    ("continue inside if inside loop",
     "for i in range(3):\n    if i == 1:\n        continue\n", "-> float"),
    # --- the shader's result: the join of its returns among float, float3, float4
    ("result int is grey float", "return 1\n", "-> float"),
    ("result float3", "return S\n", "-> float3"),
    ("result float4", "return float4(S, 1)\n", "-> float4"),
    ("result joins float and float3", "if T > 1:\n    return 1\nreturn S\n", "-> float3"),
    ("result int3 lifts to float3", "return int3(1, 2, 3)\n", "-> float3"),
    ("no return returns 0", "x = 1\n", "-> float"),
    ("result boolean", "return T > 1\n", "!result-type"),
    ("result float2", "return S.xy\n", "!result-type"),
    ("result float3 and float4",
     "if T > 1:\n    return S\nreturn float4(1)\n", "!result-type"),
    ("bare return", "return\n", "!return-value"),
    # --- read-only names
    ("assign to S", "S = E\n", "!read-only"),
    ("augment T", "T += 1\n", "!read-only"),
    ("assign to pi", "pi = 3\n", "!read-only"),
    ("assign to a parameter", "k = float_param(1, 0, 2)\nk = 2\n", "!read-only"),
    ("assign to a dataset", "ct = data3d('ct')\nct = 1\n", "!read-only"),
    ("dataset as a value", "ct = data3d('ct')\nx = ct\n", "!data-value"),
    ("dataset into a query", "ct = data3d('ct')\nx = linear_query_3d(ct, S)\n", {"x": "float"}),
    ("wrong dataset kind", "ct = data4d('ct')\nx = linear_query_3d(ct, S)\n", "!arg-type"),
    ("4D query", "ct = data4d('ct')\nx = cubic_query_4d_cut(ct, S, E, -1, T)\n"
                 "n = frame_count(ct)\n", {"x": "float", "n": "int"}),
    ("variable shadows a builtin", "step = float_param(0.005, 0.001, 0.01)\nx = step * 2\n",
     {"x": "float"}),
    ("calling a variable", "step = 1.0\nx = step(0.5, T)\n", "!not-callable"),
    # --- user functions: inlined per call site with that call's argument types
    ("function per call site", "def f(x):\n    return x * 2\na = f(1)\nb = f(S)\n",
     {"a": "int", "b": "float3"}),
    ("function sees declarations",
     "k = float_param(1, 0, 2)\ndef f(x):\n    return x * k\na = f(1)\n", {"a": "float"}),
    ("function takes a dataset",
     "ct = data3d('ct')\ndef at(vol, p):\n    return linear_query_3d(vol, p)\na = at(ct, S)\n",
     {"a": "float"}),
    ("function does not see body variables",
     "k = 2.0\ndef f(x):\n    return x * k\na = f(1)\n", "!undefined-name"),
    ("function arity", "def f(x):\n    return x\na = f(1, 2)\n", "!arg-count"),
    ("recursion", "def f(x):\n    return f(x - 1)\na = f(1)\n", "!recursion"),
    ("mutual recursion",
     "def f(x):\n    return g(x)\ndef g(x):\n    return f(x)\na = f(1)\n", "!recursion"),
    ("function without return", "def f(x):\n    y = x\na = f(1)\n", "!no-return"),
    ("function returns that do not join",
     "def f(x):\n    if x > 0:\n        return S\n    return float4(1)\na = f(1)\n",
     "!result-type"),
    # --- declarations
    ("parameter range ok", "k = float_param(0.5, 0, 1, 'K')\nx = k\n", {"x": "float"}),
    ("parameter range widened", "k = float_param(0.002, 0.01, 0.005, 'S')\n",
     "!param-range"),
    ("parameter not literal", "k = float_param(T, 0, 1)\n", "!decl-args"),
    ("int_param takes ints", "n = int_param(2.5, 0, 10)\n", "!decl-args"),
    ("declaration in a block", "if T > 1:\n    k = float_param(1, 0, 2)\n", "!decl-place"),
    ("declaration in an expression", "x = 2 * float_param(1, 0, 2)\n", "!decl-place"),
    ("unknown dataset option", "ct = data3d('ct', smooth=True)\n", "!decl-option"),
    ("periodic on 3D", "ct = data3d('ct', periodic=False)\n", "!decl-option"),
    ("dataset options", "ct = data4d('ct', scale=2, offset=-1024, units='normalized', "
                        "outside=-1000, dtype='float16', prefilter=True, periodic=False)\n"
                        "x = linear_query_4d(ct, S, 0)\n", {"x": "float"}),
    ("long key", "k = float_param(1, 0, 2, 'KK')\n", "!decl-key"),
    ("duplicate key", "a = float_param(1, 0, 2, 'K')\nb = float_param(1, 0, 2, 'K')\n",
     "!decl-key"),
    ("vector parameter", "c = float3_param(1, 0.5, 0, min=0, max=1, key='C')\nx = c.x\n",
     {"x": "float"}),
    ("bool parameter", "b = bool_param(True, 'B')\nx = 1 if b else 0\n", {"x": "int"}),
    # --- other rules
    ("undefined name", "return pos\n", "!undefined-name"),
    ("int literal range", "x = 3000000000\n", "!int-range"),
    ("most negative int", "x = -2147483648\n", {"x": "int"}),
]


@pytest.mark.parametrize("source, expect", [pytest.param(s, e, id=i) for i, s, e in RULES])
def test_rule(source, expect):
    if isinstance(expect, str) and expect.startswith("!"):
        try:
            diagnostics = check_source(source).diagnostics  # warnings only
        except CompileError as err:
            diagnostics = err.diagnostics
        assert diagnostics, "expected a diagnostic"
        assert diagnostics[0].code == expect[1:], [d.code for d in diagnostics]
        return
    result = check_source(source)
    assert not result.diagnostics, result.diagnostics
    if isinstance(expect, dict):
        types = {n: str(t) for n, t in result.typed.variables}
        assert {k: types.get(k) for k in expect} == expect
    else:
        assert expect == f"-> {result.typed.result}"


def test_warning_cases_compile_with_their_warning():
    # "!param-range" is a warning: the shader still compiles, with the warning on it
    result = check_source("k = float_param(0.002, 0.01, 0.005, 'S')\nreturn k\n")
    [warning] = result.diagnostics
    assert warning.code == "param-range" and warning.severity == "warning"
    [param] = result.module.params
    assert (param.min, param.max, param.default) == (0.002, 0.01, 0.002)
