"""Property-based tests of the front end (docs/language.md), with hypothesis.

Three families:

1. **Expression typing.** Random expression trees over the value types are
   typed by an *independent reference* written here from the rules of docs/language.md,
   and the compiler must agree: the reference's type for ``x = <expr>``, or a
   ``CompileError`` pointing into that line when the reference says the
   expression is ill-typed. The reference uses nothing of ``infer.py`` and
   not ``join``: only the raw coercion relation ``COERCIONS``, searched by
   brute force ("comparable" = one pair is in it, "higher" = the one the other
   coerces to, "least upper bound" = the upper bound below every other one).
   Trees are built type-directed (pick a type, build an expression of that
   type), so most are well typed, then mutated to get ill-typed ones.
2. **The lattice.** ``join`` over every pair and triple of types, against the
   brute-force least upper bound.
3. **Fuzzing.** Random textual mutations of every shipped shader (and two
   more seeds): the compiler either accepts the result, keeping every
   statement, or raises ``CompileError`` with diagnostics that point inside
   the file and render cleanly; any other exception is an internal error,
   i.e. a bug (docs/language.md).

A few plain tests pin down what the random ones found. Run with
``--hypothesis-show-statistics`` to see the share of well- and ill-typed
examples.
"""

from __future__ import annotations

import ast
import re
import warnings
from collections import Counter
from dataclasses import dataclass, replace
from itertools import product
from pathlib import Path

import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from shadie_ti.ast_types import CompileError, render_all
from shadie_ti.ast_types.builtins import BUILTINS
from shadie_ti.ast_types.types import (
    ALL_TYPES,
    BOOLEAN,
    COERCIONS,
    DATA1D,
    DATA1D_RGBA,
    DATA2D,
    DATA2D_RGBA,
    DATA3D,
    DATA4D,
    FLOAT,
    FLOAT2,
    FLOAT3,
    FLOAT4,
    INT,
    INT2,
    INT3,
    INT4,
    DataType,
    Scalar,
    Vec,
    join,
)
from shadie_ti.pipeline import compile

# ====================================================================== the reference
#
# Everything in this section is derived from docs/language.md and the raw relation
# COERCIONS only. Types are the package's values (Scalar, Vec and the
# constants), which is just vocabulary: no rule of the compiler is reused.

VALUE_TYPES = (BOOLEAN, INT, FLOAT, INT2, INT3, INT4, FLOAT2, FLOAT3, FLOAT4)
NUMERIC = tuple(t for t in VALUE_TYPES if t != BOOLEAN)  # booleans are not numbers
FLOATS = (FLOAT, FLOAT2, FLOAT3, FLOAT4)  # what elementwise maths returns
VECTORS = (INT2, INT3, INT4, FLOAT2, FLOAT3, FLOAT4)


def sub(a, b) -> bool:
    """a ⊑ b, read straight off the coercion table."""
    return (a, b) in COERCIONS


def comparable(a, b) -> bool:
    """Operators want two comparable arguments: one coerces to the other."""
    return sub(a, b) or sub(b, a)


def higher(a, b):
    """Of two comparable types, the one the other coerces to."""
    return b if sub(a, b) else a


def least_upper_bound(types, among=VALUE_TYPES):
    """The least type of `among` above every type of `types`, or None (brute force)."""
    uppers = [u for u in among if all(sub(t, u) for t in types)]
    least = [u for u in uppers if all(sub(u, v) for v in uppers)]
    return least[0] if least else None


def components(t) -> int:
    return t.size if isinstance(t, Vec) else 1


# The builtins of docs/language.md, docs/rendering.md that plain expressions can call, by rule.
ARITHMETIC = ("+", "-", "*", "/", "//", "%", "**")
OPERATOR_CALLS = ("min", "max", "pow")  # operators written as calls
EQUALITY = ("==", "!=")
ORDERING = ("<", "<=", ">", ">=")
LOGIC = ("and", "or")
ELEMENTWISE_ARITY = {
    "abs": 1, "floor": 1, "ceil": 1, "fract": 1, "sqrt": 1, "exp": 1, "log": 1, "sin": 1,
    "cos": 1, "tan": 1, "asin": 1, "acos": 1, "atan": 1, "sign": 1, "clamp": 3, "mix": 3,
    "step": 2, "smoothstep": 3, "fmod": 2,
}
#: functions with one signature: name -> (parameter types, result)
FIXED_SIGNATURES = {
    "length": ((FLOAT3,), FLOAT),
    "normalize": ((FLOAT3,), FLOAT3),
    "dot": ((FLOAT3, FLOAT3), FLOAT),
    "cross": ((FLOAT3, FLOAT3), FLOAT3),
    "distance": ((FLOAT3, FLOAT3), FLOAT),
    "reflect": ((FLOAT3, FLOAT3), FLOAT3),
    "phong": ((FLOAT3, FLOAT3, FLOAT3, FLOAT3, FLOAT, FLOAT, FLOAT), FLOAT3),
}
#: queries (docs/rendering.md): the only place where a dataset is a value
QUERIES = {
    "linear_query_1d": ((DATA1D, FLOAT), FLOAT),
    "linear_query_1d_rgba": ((DATA1D_RGBA, FLOAT), FLOAT4),
    "linear_query_2d": ((DATA2D, FLOAT2), FLOAT),
    "linear_query_2d_rgba": ((DATA2D_RGBA, FLOAT2), FLOAT4),
    **{f"{i}_query_3d": ((DATA3D, FLOAT3), FLOAT) for i in ("nearest", "linear", "cubic")},
    **{f"{i}_query_3d_cut": ((DATA3D, FLOAT3, FLOAT3, FLOAT), FLOAT)
       for i in ("nearest", "linear", "cubic")},
    **{f"{i}_gradient_3d": ((DATA3D, FLOAT3), FLOAT3) for i in ("linear", "cubic")},
    **{f"{i}_query_4d": ((DATA4D, FLOAT3, FLOAT), FLOAT) for i in ("linear", "cubic")},
    **{f"{i}_query_4d_cut": ((DATA4D, FLOAT3, FLOAT3, FLOAT, FLOAT), FLOAT)
       for i in ("linear", "cubic")},
    **{f"{i}_gradient_4d": ((DATA4D, FLOAT3, FLOAT), FLOAT3) for i in ("linear", "cubic")},
    "frame_count": ((DATA4D,), INT),
}
SCALAR_CONSTRUCTORS = {"float": FLOAT, "int": INT}
VECTOR_CONSTRUCTORS = {str(t): t for t in VECTORS}
#: the shader's own functions (see FUNCTIONS below), inlined per call site (docs/language.md)
USER_FUNCTIONS = ("add", "pick", "sample")
#: names that are not functions of an expression: calling them is an error
NOT_CALLABLE = ("foo", "len", "print", "linspace", "range", "v_float", "S")
CALLS = (OPERATOR_CALLS + tuple(ELEMENTWISE_ARITY) + tuple(FIXED_SIGNATURES) + tuple(QUERIES)
         + tuple(SCALAR_CONSTRUCTORS) + tuple(VECTOR_CONSTRUCTORS) + USER_FUNCTIONS)
INFIX = ARITHMETIC + EQUALITY + ORDERING + LOGIC
SWIZZLE_SETS = ("xyzw", "rgba")


@dataclass(frozen=True)
class Node:
    """One node of a generated expression.

    kind is 'leaf' (op is the source text, `type` its type), 'infix' (op is a
    binary operator), 'call' (op is the function), 'not', 'neg', 'ifexp'
    (args are condition, then-value, else-value), 'swizzle' (op is the
    letters), 'index' (op is the index) or 'method' (`v.xy()`: a swizzle
    called like a method, which is no Shadie construct).
    """

    kind: str
    op: str = ""
    args: tuple[Node, ...] = ()
    type: object = None  # leaves only

    def source(self) -> str:
        a = [arg.source() for arg in self.args]
        if self.kind == "leaf":
            return self.op
        if self.kind == "infix":
            return f"({a[0]} {self.op} {a[1]})"
        if self.kind == "call":
            return f"{self.op}({', '.join(a)})"
        if self.kind == "not":
            return f"(not {a[0]})"
        if self.kind == "neg":
            return f"(-{a[0]})"
        if self.kind == "ifexp":
            return f"({a[1]} if {a[0]} else {a[2]})"
        base = a[0] if self.args[0].kind != "leaf" or self.args[0].op.isidentifier() \
            else f"({a[0]})"  # `1.x` is not Python, `(1).x` is
        if self.kind == "swizzle":
            return f"{base}.{self.op}"
        if self.kind == "method":
            return f"{base}.{self.op}()"
        assert self.kind == "index"
        return f"{base}[{self.op}]"


def reference_type(node: Node):
    """The type docs/language.md gives `node`, or None when it is ill-typed."""
    if node.kind == "leaf":
        return node.type
    args = [reference_type(a) for a in node.args]
    if any(a is None for a in args):
        return None  # an ill-typed part makes the whole ill-typed
    op = node.op
    if node.kind == "call" and (op in QUERIES or op == "sample"):
        # sample(d, p) is `return linear_query_3d(d, p)`: a query with a dataset argument
        params, result = QUERIES["linear_query_3d" if op == "sample" else op]
        ok = len(args) == len(params) and all(sub(a, p) for a, p in zip(args, params))
        return result if ok else None
    if any(isinstance(a, DataType) for a in args):
        return None  # a dataset is only ever queried (docs/rendering.md)
    if node.kind == "call" and op == "add":  # `return a + b`
        return _binary_type("+", args)
    if node.kind == "call" and op == "pick":  # `if c: return a` then `return b`
        if len(args) != 3 or args[0] != BOOLEAN:
            return None
        return least_upper_bound(args[1:])
    if node.kind == "method":
        return None  # docs/language.md has no method calls
    if node.kind == "neg":
        return args[0] if args[0] in NUMERIC else None
    if node.kind == "not":
        return BOOLEAN if args[0] == BOOLEAN else None
    if node.kind == "ifexp":
        cond, then, other = args
        # docs/language.md gives no rule of its own: the two values meet at their least upper
        # bound, as the returns of a shader do (so `int2(1, 2) if c else 0.5` is a float2)
        return least_upper_bound((then, other)) if cond == BOOLEAN else None
    if node.kind == "swizzle":
        (base,) = args
        if not isinstance(base, Vec) or not 1 <= len(op) <= 4:
            return None
        if not any(set(op) <= set(letters[:base.size]) for letters in SWIZZLE_SETS):
            return None  # out of range, or letters of both sets
        return Scalar(base.elem) if len(op) == 1 else Vec(base.elem, len(op))
    if node.kind == "index":
        (base,) = args
        if not isinstance(base, Vec) or not op.isdigit() or int(op) >= base.size:
            return None  # a constant int in range, not v[1.0] or v[i]
        return Scalar(base.elem)
    if node.kind == "infix" or op in OPERATOR_CALLS:
        return _binary_type(op, args)
    if op in ELEMENTWISE_ARITY:
        if len(args) != ELEMENTWISE_ARITY[op] or BOOLEAN in args:
            return None
        # float or floatN: the least of them above every argument
        return least_upper_bound(args, among=FLOATS)
    if op in FIXED_SIGNATURES:
        params, result = FIXED_SIGNATURES[op]
        ok = len(args) == len(params) and all(sub(a, p) for a, p in zip(args, params))
        return result if ok else None
    if op in SCALAR_CONSTRUCTORS:
        ok = len(args) == 1 and args[0] in (BOOLEAN, INT, FLOAT)
        return SCALAR_CONSTRUCTORS[op] if ok else None
    if op in VECTOR_CONSTRUCTORS:
        target = VECTOR_CONSTRUCTORS[op]
        total = sum(components(a) for a in args)
        ok = all(a in NUMERIC for a in args) and (
            total == target.size or (len(args) == 1 and total == 1))  # parts, or broadcast
        return target if ok else None
    assert op in NOT_CALLABLE, f"the reference does not know {op!r}"
    return None


def _binary_type(op: str, args):
    if len(args) != 2:  # `min(x)`, `pow(x, y, z)`
        return None
    a, b = args
    if op in ORDERING:  # a function of two floats (ints coerce)
        return BOOLEAN if sub(a, FLOAT) and sub(b, FLOAT) else None
    if op in LOGIC:
        return BOOLEAN if a == b == BOOLEAN else None
    if not comparable(a, b):
        return None
    if op in EQUALITY:  # an operator on comparable types, one boolean
        return BOOLEAN
    if a not in NUMERIC or b not in NUMERIC:
        return None
    result = higher(a, b)
    if op == "/":  # true division: the float type of the same shape
        result = least_upper_bound((result,), among=FLOATS)
    return result


# ====================================================================== the shader around it

#: the prelude declares a dataset of every kind (the files are not read before rendering),
#: three functions, then a parameter and a variable of (nearly) every type
DATASETS = {
    "tbl": ("data1d('tbl.npy')", DATA1D),
    "tf": ("data1d_rgba('tf.png')", DATA1D_RGBA),
    "img": ("data2d('img.npy')", DATA2D),
    "photo": ("data2d_rgba('photo.png')", DATA2D_RGBA),
    "ct": ("data3d('ct.npy')", DATA3D),
    "lung": ("data4d('lung')", DATA4D),
}
FUNCTIONS = '''\
def add(a, b):
    return a + b


def pick(c, a, b):
    if c:
        return a
    return b


def sample(d, p):
    return linear_query_3d(d, p)
'''
PARAMS = {
    "p_float": ("float_param(0.5, 0, 1)", FLOAT),
    "p_int": ("int_param(2, 0, 5)", INT),
    "p_bool": ("bool_param(True)", BOOLEAN),
    "p_float2": ("float2_param(0.5, 0.25)", FLOAT2),
    "p_float3": ("float3_param(0.5, 0.25, 0.125)", FLOAT3),
    "p_float4": ("float4_param(0.5, 0.25, 0.125, 1)", FLOAT4),
}
VARIABLES = {
    "v_boolean": ("False", BOOLEAN),
    "v_int": ("3", INT),
    "v_float": ("1.5", FLOAT),
    "v_int2": ("int2(1, 2)", INT2),
    "v_int3": ("int3(1, 2, 3)", INT3),
    "v_int4": ("int4(1, 2, 3, 4)", INT4),
    "v_float2": ("float2(1, 2)", FLOAT2),
    "v_float3": ("float3(1.5, 2, 3)", FLOAT3),
    "v_float4": ("float4(0.5, 1, 2, 3)", FLOAT4),
    # non-ASCII names: columns are characters, not UTF-8 bytes (docs/language.md)
    "α": ("0.25", FLOAT),
    "ω_3": ("int3(7, 8, 9)", INT3),
}
PREDEFINED = {"S": FLOAT3, "E": FLOAT3, "T": FLOAT, "pi": FLOAT}
LITERALS = {
    BOOLEAN: ("True", "False"),
    INT: ("0", "1", "2", "7"),
    FLOAT: ("0.5", "2.5", "1e-3"),
    INT2: ("int2(1, 2)",),
    INT3: ("int3(1, 2, 3)",),
    INT4: ("int4(4, 3, 2, 1)",),
    FLOAT2: ("float2(0.5, 1.0)",),
    FLOAT3: ("float3(0.5, 1.0, 2.0)",),
    FLOAT4: ("float4(0.25, 0.5, 1.0, 1.0)",),
}
#: every leaf of every type: literals, parameters, variables and predefined names
LEAVES = {t: [Node("leaf", text, type=t) for text in LITERALS.get(t, ())] for t in ALL_TYPES}
for _names in (DATASETS, PARAMS, VARIABLES):
    for _name, (_, _t) in _names.items():
        LEAVES[_t].append(Node("leaf", _name, type=_t))
for _name, _t in PREDEFINED.items():
    LEAVES[_t].append(Node("leaf", _name, type=_t))

PRELUDE = ("".join(f"{name} = {text}\n" for name, (text, _) in DATASETS.items()) + "\n"
           + FUNCTIONS + "\n"
           + "".join(f"{name} = {text}\n" for name, (text, _) in {**PARAMS, **VARIABLES}.items()))
#: where an error inside one of the functions may point
_FIRST = PRELUDE[:PRELUDE.index(FUNCTIONS)].count("\n") + 1
FUNCTION_LINES = range(_FIRST, _FIRST + FUNCTIONS.count("\n"))
EXPR_LINE = PRELUDE.count("\n") + 1  # the line of `x = <expr>`
EXPR_COL = len("x = ") + 1  # where the expression starts (1-based)


def shader_for(expr: str) -> str:
    return f"{PRELUDE}x = {expr}\nreturn 0\n"


def compile_source(source: str):
    return compile("shader.py", source=source, stop_after="infer")


# ====================================================================== generating trees

def lower(t, types=NUMERIC):
    """The types of `types` that coerce to t (a dataset parameter takes its own kind only)."""
    return [t] if isinstance(t, DataType) else [s for s in types if sub(s, t)]


#: (a, b) pairs whose least upper bound is t: the branches of `a if c else b`
IFEXP_PAIRS = {t: [(a, b) for a, b in product(VALUE_TYPES, repeat=2)
                   if least_upper_bound((a, b)) == t] for t in VALUE_TYPES}
#: pairs that `==` accepts, and pairs that `<` accepts
EQUALITY_PAIRS = [(a, b) for a, b in product(VALUE_TYPES, repeat=2) if comparable(a, b)]
ORDERING_PAIRS = [(a, b) for a, b in product(VALUE_TYPES, repeat=2)
                  if sub(a, FLOAT) and sub(b, FLOAT)]


def productions(t, depth: int) -> list[str]:
    """The ways to build an expression of type t; 'leaf' first so shrinking simplifies."""
    if depth <= 0 or isinstance(t, DataType):
        return ["leaf"]
    ways = ["leaf", "ifexp", "pick"]
    if t in NUMERIC:
        ways += ["arith", "add", "neg", "constructor"]
    if any(r == t for _, r in QUERIES.values()):
        ways += ["query"]
    if t == FLOAT:
        ways += ["sample"]
    if t in FLOATS:
        ways += ["divide", "elementwise"]
    if t in (INT, FLOAT) or isinstance(t, Vec):
        ways += ["swizzle"]
    if t in (INT, FLOAT):
        ways += ["index"]
    if t in (FLOAT, FLOAT3):
        ways += ["fixed"]
    if t == BOOLEAN:
        ways += ["equality", "ordering", "logic", "not"]
    return ways


@st.composite
def typed_expr(draw, t, depth: int = 3) -> Node:
    """An expression whose docs/language.md type is t, at most `depth` operators deep."""
    way = draw(st.sampled_from(productions(t, depth)))
    sub_expr = lambda u: typed_expr(u, depth - 1)  # noqa: E731 - a local shorthand

    if way == "leaf":
        return draw(st.sampled_from(LEAVES[t]))
    if way in ("ifexp", "pick"):  # `a if c else b`, or the function that does the same
        a, b = draw(st.sampled_from(IFEXP_PAIRS[t]))
        args = (draw(sub_expr(BOOLEAN)), draw(sub_expr(a)), draw(sub_expr(b)))
        return Node("ifexp", args=args) if way == "ifexp" else Node("call", "pick", args)
    if way in ("arith", "add", "divide"):
        if way != "divide":
            op = "add" if way == "add" else draw(st.sampled_from(
                [o for o in ARITHMETIC if o != "/"] + list(OPERATOR_CALLS)))
            top = t
        else:  # `/` lifts the higher type to float: int3 / int is a float3
            op = "/"
            top = draw(st.sampled_from([h for h in NUMERIC if
                                        least_upper_bound((h,), among=FLOATS) == t]))
        other = draw(st.sampled_from(lower(top)))
        pair = (top, other) if draw(st.booleans()) else (other, top)
        args = tuple(draw(sub_expr(u)) for u in pair)
        return Node("infix" if op in ARITHMETIC else "call", op, args)
    if way == "neg":
        return Node("neg", args=(draw(sub_expr(t)),))
    if way == "not":
        return Node("not", args=(draw(sub_expr(BOOLEAN)),))
    if way in ("equality", "ordering", "logic"):
        ops, pairs = {"equality": (EQUALITY, EQUALITY_PAIRS),
                      "ordering": (ORDERING, ORDERING_PAIRS),
                      "logic": (LOGIC, [(BOOLEAN, BOOLEAN)])}[way]
        op = draw(st.sampled_from(ops))
        a, b = draw(st.sampled_from(pairs))
        return Node("infix", op, (draw(sub_expr(a)), draw(sub_expr(b))))
    if way == "elementwise":
        name = draw(st.sampled_from(sorted(ELEMENTWISE_ARITY)))
        types = [draw(st.sampled_from(lower(t))) for _ in range(ELEMENTWISE_ARITY[name])]
        if least_upper_bound(types, among=FLOATS) != t:  # make one argument set the shape
            types[draw(st.integers(0, len(types) - 1))] = t
        return Node("call", name, tuple(draw(sub_expr(u)) for u in types))
    if way in ("fixed", "query", "sample"):
        if way == "sample":  # the user function around linear_query_3d
            name, params = "sample", (DATA3D, FLOAT3)
        else:
            table = FIXED_SIGNATURES if way == "fixed" else QUERIES
            name = draw(st.sampled_from([n for n, (_, r) in table.items() if r == t]))
            params, _ = table[name]
        types = [draw(st.sampled_from(lower(p))) for p in params]
        return Node("call", name, tuple(draw(sub_expr(u)) for u in types))
    if way == "swizzle":
        n = components(t)
        size = draw(st.integers(max(n, 2), 4))  # .x reads any vector; .xyz one of 3 or more
        base = Vec(t.elem if isinstance(t, Vec) else t.name, size)
        letters = draw(st.sampled_from(SWIZZLE_SETS))[:size]
        picked = "".join(draw(st.sampled_from(letters)) for _ in range(n))  # repeats are fine
        return Node("swizzle", picked, (draw(sub_expr(base)),))
    if way == "index":
        size = draw(st.integers(2, 4))
        i = draw(st.integers(0, size - 1))
        return Node("index", str(i), (draw(sub_expr(Vec(t.name, size))),))
    assert way == "constructor"
    if isinstance(t, Scalar):  # float(x) or int(x) of a boolean or a number
        x = draw(sub_expr(draw(st.sampled_from((BOOLEAN, INT, FLOAT)))))
        return Node("call", t.name, (x,))
    form = draw(st.sampled_from(("broadcast", "convert", "parts")))
    if form == "broadcast":
        types = [draw(st.sampled_from((INT, FLOAT)))]
    elif form == "convert":
        types = [Vec(draw(st.sampled_from(("int", "float"))), t.size)]
    else:  # parts adding up to t.size components, e.g. float4(v3, w), int3(1, v2)
        types, left = [], t.size
        while left:
            n = draw(st.integers(1, left - 1 if not types else left))
            elem = draw(st.sampled_from(("int", "float")))
            types.append(Scalar(elem) if n == 1 else Vec(elem, n))
            left -= n
    return Node("call", str(t), tuple(draw(sub_expr(u)) for u in types))


def paths(node: Node, at: tuple[int, ...] = ()):
    """Every position in the tree, as the tuple of argument indices leading to it."""
    yield at
    for i, arg in enumerate(node.args):
        yield from paths(arg, at + (i,))


def get(node: Node, path):
    for i in path:
        node = node.args[i]
    return node


def put(node: Node, path, new: Node) -> Node:
    if not path:
        return new
    args = list(node.args)
    args[path[0]] = put(args[path[0]], path[1:], new)
    return replace(node, args=tuple(args))


@st.composite
def mutated(draw, node: Node) -> Node:
    """`node` with one subtree replaced or one operator, name, swizzle or index changed."""
    path = draw(st.sampled_from(list(paths(node))))
    old = get(node, path)
    how = draw(st.sampled_from(("replace", "perturb")))
    if how == "replace" or old.kind == "leaf":
        new = draw(typed_expr(draw(st.sampled_from(ALL_TYPES)), depth=1))
    elif old.kind in ("infix", "call") and len(old.args) == 2 and draw(st.booleans()):
        op = draw(st.sampled_from(INFIX + tuple(c for c in CALLS if c != old.op)))
        new = replace(old, kind="infix" if op in INFIX else "call", op=op)
    elif old.kind == "call":  # another function: maybe another rule, maybe another arity
        new = replace(old, op=draw(st.sampled_from(CALLS + NOT_CALLABLE)))
    elif old.kind in ("not", "neg"):
        new = replace(old, kind="neg" if old.kind == "not" else "not")
    elif old.kind == "ifexp":  # swap the condition with a value
        c, a, b = old.args
        new = replace(old, args=(a, c, b) if draw(st.booleans()) else (b, a, c))
    elif old.kind == "swizzle" and draw(st.booleans()):
        new = replace(old, kind="method")  # `v.xy` -> `v.xy()`
    elif old.kind == "swizzle":
        new = replace(old, op=draw(st.text("xyzwrgba", min_size=1, max_size=5)))
    elif old.kind == "index":  # maybe out of range, maybe not a constant int
        new = replace(old, op=draw(st.sampled_from(("0", "1", "2", "3", "4", "v_int", "1.0"))))
    else:
        new = draw(typed_expr(draw(st.sampled_from(VALUE_TYPES)), depth=1))
    return put(node, path, new)


# ====================================================================== 1. expression typing

def check_expression(node: Node) -> str:
    """Compile `x = <node>` and compare with the reference: the type, or an error there.
    Returns which the reference said: "well-typed" or "ill-typed"."""
    expected = reference_type(node)
    if isinstance(expected, DataType):
        expected = None  # `x = ct`: a dataset is no value a variable can hold
    expr = node.source()
    source = shader_for(expr)
    event("well-typed" if expected is not None else "ill-typed")
    if expected is not None:
        try:
            compiled = compile_source(source)
        except CompileError as err:
            raise AssertionError(f"x = {expr}\nshould be {expected}, but:\n"
                                 + render_all(err.diagnostics, source)) from None
        inferred = dict(compiled.typed.variables)["x"]
        assert inferred == expected, \
            f"x = {expr}\ninferred {inferred}, docs/language.md gives {expected}"
        return "well-typed"
    try:
        compiled = compile_source(source)
    except CompileError as err:
        diagnostics = err.diagnostics
    else:
        raise AssertionError(f"x = {expr}\nis ill-typed by docs/language.md, but compiled "
                             "without an error "
                             f"(variables: {dict(compiled.typed.variables)})")
    errors = [d for d in diagnostics if d.severity == "error"]
    assert errors, f"x = {expr}: CompileError without an error"
    line_end = len(f"x = {expr}") + 1
    # an error inside a function instance may point into the function (but see
    # test_error_in_a_function_cites_the_call)
    calls_function = any(get(node, p).op in USER_FUNCTIONS for p in paths(node))
    for d in errors:
        s = d.span
        if calls_function and s.line in FUNCTION_LINES:
            continue
        assert s.line == s.end_line == EXPR_LINE, \
            f"x = {expr}: error outside its line: {render_all([d], source)}"
        assert EXPR_COL <= s.col < s.end_col <= line_end, \
            f"x = {expr}: error span {s.col}..{s.end_col} outside the expression: " \
            + render_all([d], source)
    return "ill-typed"


def test_prelude_types():
    """The variables around the generated expressions have the types the tests assume."""
    compiled = compile_source(shader_for("0"))
    got = dict(compiled.typed.variables)
    assert got == {**{n: t for n, (_, t) in VARIABLES.items()}, "x": INT}
    assert not compiled.diagnostics, render_all(compiled.diagnostics, compiled.source)


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(VALUE_TYPES).flatmap(lambda t: st.tuples(st.just(t), typed_expr(t))))
def test_well_typed_expressions(case):
    """Type-directed trees: the reference agrees with the target, and so must the compiler."""
    target, node = case
    assert reference_type(node) == target, f"test generator bug: {node.source()}"
    check_expression(node)


def counted_search(check, strategy, examples: int, least: dict[str, float],
                   what: str) -> Counter:
    """Run `check` on `examples` draws of `strategy` (hypothesis, shrinking a failure); it
    returns the example's outcome. Prints the outcomes' counts, and fails when an outcome
    of `least` is a smaller share of the examples than it gives (the generator must make
    every kind, or the property says little)."""
    outcomes: Counter = Counter()

    @settings(max_examples=examples, deadline=None, database=None)
    @given(strategy)
    def one(drawn):
        outcome = check(drawn)
        event(outcome)
        outcomes[outcome] += 1

    one()
    total = sum(outcomes.values())
    print(f"\n{what}: {total} examples: "
          + ", ".join(f"{n} {outcome}" for outcome, n in outcomes.most_common()))
    for outcome, share in least.items():
        assert outcomes[outcome] >= share * total, \
            f"{what}: {outcomes[outcome]} of {total} {outcome}, under {share:.0%}: {outcomes}"
    return outcomes


def test_mutated_expressions():
    """One mutation of a well-typed tree: well- or ill-typed as the reference decides.
    Both kinds are made (about half each, measured: at least a quarter each)."""
    counted_search(check_expression,
                   st.sampled_from(VALUE_TYPES).flatmap(typed_expr).flatmap(mutated), 400,
                   {"well-typed": 0.25, "ill-typed": 0.25}, "mutated expressions")


@pytest.mark.parametrize("expr, expected", [
    ("a * b", FLOAT3),  # the brief's example, with a = 1 and b = float3(1, 2, 3)
    ("length(1)", FLOAT),
    ("int3(1, 2, 3) / 2", FLOAT3),
    ("int3(1, 2, 3) // 2", INT3),
    ("float3(0.5, 1.0, 2.0) == float3(0)", BOOLEAN),
    ("mix(1, float3(1, 2, 3), 0.5)", FLOAT3),
    ("float4(float3(1, 2, 3), 1)", FLOAT4),
    ("int2(1, 2) * 2.5", None),  # an int vector and a float do not mix
    ("S < T", None),  # vectors cannot be ordered
    ("float3(1, 2, 3) + float4(1)", None),  # no float3 ⊑ float4
    ("True + 1", None),  # no boolean ⊑ int
])
def test_reference_examples(expr, expected):
    """A few cases of docs/language.md worked out by hand, straight against the compiler."""
    source = f"a = 1\nb = float3(1, 2, 3)\nx = {expr}\nreturn 0\n"
    if expected is None:
        with pytest.raises(CompileError):
            compile_source(source)
    else:
        assert dict(compile_source(source).typed.variables)["x"] == expected


def test_error_in_a_function_cites_the_call():
    """An error that only a call's argument types cause must lead the user to that call.

    Functions are instantiated per call site (docs/language.md), so `add(True, 1)` is
    wrong at line 5 although the failing `+` is on line 2: some diagnostic must
    point at line 5 or name it, or a shader calling `add` from several places
    gives no clue which call is wrong.
    """
    source = "def add(a, b):\n    return a + b\n\n\nx = add(True, 1)\nreturn 0\n"
    with pytest.raises(CompileError) as info:
        compile_source(source)
    diagnostics = info.value.diagnostics
    cites = [d for d in diagnostics if d.span.line == 5
             or any("line 5" in text for text in (d.message,) + d.notes)]
    assert cites, "no diagnostic cites the call on line 5:\n" + render_all(diagnostics, source)


def test_reference_tables_match_the_builtins():
    """The reference's lists of docs/language.md are the kinds and arities of the builtin table."""
    kinds = {name: b.kind for name, b in BUILTINS.items()}
    assert {n for n, k in kinds.items() if k == "elementwise"} == set(ELEMENTWISE_ARITY)
    for name, arity in ELEMENTWISE_ARITY.items():
        assert BUILTINS[name].arity == arity, name
    for table, kind in ((FIXED_SIGNATURES, "function"), (QUERIES, "query")):
        for name, (params, result) in table.items():
            want = "function" if name == "frame_count" else kind
            assert kinds[name] == want and BUILTINS[name].arg_types == params, name
            assert BUILTINS[name].result == result, name
    assert {n for n, k in kinds.items() if k == "query"} <= set(QUERIES)
    assert {n for n, k in kinds.items() if k == "constructor"} == \
        set(SCALAR_CONSTRUCTORS) | set(VECTOR_CONSTRUCTORS)
    assert {n for n, k in kinds.items() if k == "operator"} == \
        set(ARITHMETIC + OPERATOR_CALLS + EQUALITY)


# ====================================================================== 2. join

def brute_force_join(a, b):
    return least_upper_bound((a, b), among=ALL_TYPES)


def test_join_of_pairs():
    for a, b in product(ALL_TYPES, repeat=2):
        j = join(a, b)
        assert j == join(b, a), f"join({a}, {b}) is not commutative"
        assert j == brute_force_join(a, b), f"join({a}, {b}) = {j}"
        if j is not None:
            assert sub(a, j) and sub(b, j), f"join({a}, {b}) = {j} is no upper bound"
            assert all(sub(j, u) for u in ALL_TYPES if sub(a, u) and sub(b, u)), \
                f"join({a}, {b}) = {j} is not the least upper bound"
        if comparable(a, b):
            assert j == higher(a, b), f"join({a}, {b}) is not the higher type"
    for a in ALL_TYPES:
        assert join(a, a) == a


def test_join_of_triples():
    for a, b, c in product(ALL_TYPES, repeat=3):
        ab, bc = join(a, b), join(b, c)
        left = join(ab, c) if ab is not None else None
        right = join(a, bc) if bc is not None else None
        if left is not None and right is not None:
            assert left == right, f"join is not associative on {a}, {b}, {c}"
            assert left == least_upper_bound((a, b, c), among=ALL_TYPES), (a, b, c)


# ====================================================================== 3. fuzzing shaders

SHADER_DIR = Path(__file__).resolve().parent.parent / "shaders"
SHADERS = {p.name: p.read_text(encoding="utf-8") for p in sorted(SHADER_DIR.glob("*.py"))}
#: more seeds, for the corners the shipped shaders do not reach
SEEDS = {
    **SHADERS,
    "corners.py": """\
# functions, every loop form, swizzle stores, one-line statements
ct = data3d('ct.npy')
level = int_param(2, 0, 5, 'L')


def shade(d, p, k):
    g = linear_gradient_3d(d, p)
    if length(g) > k:
        return normalize(g)
    elif k < 0:
        return float3(0)
    return g * 0.5


c = float4(0.0)
n = 0
for i in range(level, 10, 2):
    n += i
while n > 0:
    n -= 1
    if n == 3: break
for t in linspace(0, 1, 8.5):
    c.rgb += shade(ct, (1 - t) * S + t * E, 0.25); c.a = max(c.a, t)
    if not (c.a < 1 or c.r >= 2):
        continue
c.xy = c.yx
c[3] = (c.w +
        T * pi)
return c if c != float4(0) else float4(S.zyx, 1)
""",
    "unicode.py": """\
# names and comments with accents: columns count characters (docs/language.md)
dosé = float_param(0.5, 0, 1, 'D')
α = 1.5  # é
β = float3(α, dosé, 2) * 2
return β.zyx
""",
}

#: what a mutation inserts: operators, brackets, names, numbers, indentation, ...
TOKENS = (
    "+", "-", "*", "/", "//", "%", "**", "==", "<", ">=", "=", "+=", "and", "or", "not",
    "(", ")", "[", "]", ",", ".", ":", ";", "\\", "'", '"', "#", "@", "|",
    "x", "P", "S", "T", "pi", "t", "ct", "result", "undefined_name", "length", "float3",
    "linspace", "range", "phong", "data3d", "float_param", "__import__", "ti", "self",
    "0", "1", "-1", "2.5", "1e309", "99999999999", "0x10", "1j", "True", "None", "'text'",
    "if", "else", "elif", "for", "in", "while", "break", "continue", "return", "pass", "def",
    "lambda", "import", "class", "global", "yield", "with", "()", ".x()", ".xy", "[0]",
    "    ", "\t", "\n", " ", "é", "\u00a0", "→",
)
TOKEN_RE = re.compile(r"\w+|\*\*|//|[-+*/<>=!]=|\S|\n|^[ \t]+", re.MULTILINE)


@st.composite
def text_mutation(draw, text: str) -> str:
    """`text` with one random line, character or token mutation."""
    lines = text.split("\n")
    line = lambda: draw(st.integers(0, len(lines) - 1))  # noqa: E731
    how = draw(st.sampled_from((
        "delete line", "duplicate line", "swap lines", "indent line", "dedent line",
        "delete char", "insert char", "replace char",
        "delete token", "insert token", "replace token",
    )))
    if how.endswith("line") or how.endswith("lines"):
        i = line()
        if how == "delete line":
            del lines[i]
        elif how == "duplicate line":
            lines.insert(i, lines[i])
        elif how == "swap lines":
            j = line()
            lines[i], lines[j] = lines[j], lines[i]
        elif how == "indent line":
            lines[i] = draw(st.sampled_from(("    ", "  ", "\t", " "))) + lines[i]
        else:
            lines[i] = lines[i].lstrip()
        return "\n".join(lines)
    if how.endswith("char"):
        p = draw(st.integers(0, max(len(text) - 1, 0)))
        c = draw(st.sampled_from([t for t in TOKENS if len(t) == 1]) | st.characters(
            codec="utf-8", exclude_categories=("Cs",)))
        if how == "delete char":
            return text[:p] + text[p + 1:]
        if how == "insert char":
            return text[:p] + c + text[p:]
        return text[:p] + c + text[p + 1:]
    spans = [m.span() for m in TOKEN_RE.finditer(text)] or [(0, 0)]
    a, b = draw(st.sampled_from(spans))
    token = draw(st.sampled_from(TOKENS))
    if how == "delete token":
        return text[:a] + text[b:]
    if how == "insert token":
        return text[:a] + token + " " + text[a:]
    return text[:a] + token + text[b:]


@st.composite
def mutated_shader(draw) -> tuple[str, str]:
    name = draw(st.sampled_from(sorted(SEEDS)))
    text = SEEDS[name]
    for _ in range(draw(st.integers(1, 3))):
        text = draw(text_mutation(text))
    return name, text


def check_diagnostics(diagnostics, source: str) -> None:
    """Every diagnostic points into the file and renders as plain text, not a traceback."""
    n_lines = max(len(source.splitlines()), 1)
    for d in diagnostics:
        s = d.span
        last = n_lines + 1 if d.code == "syntax" else n_lines  # an error at end of file
        assert d.severity in ("error", "warning"), d
        assert 1 <= s.line <= last and s.line <= s.end_line <= last, \
            f"{d.code} at line {s.line}..{s.end_line} of a {n_lines}-line file"
        assert s.col >= 1 and (s.end_line > s.line or s.end_col >= s.col), d
    text = render_all(diagnostics, source)
    assert isinstance(text, str)
    assert "Traceback" not in text and "shadie_ti/" not in text, text


DECLARATIONS = ("data1d", "data1d_rgba", "data2d", "data2d_rgba", "data3d", "data4d",
                "tf_param", "float_param", "int_param", "bool_param", "float2_param",
                "float3_param", "float4_param")


def check_nothing_dropped(compiled) -> None:
    """A shader compiled without errors keeps every statement it has.

    The parser drops a statement it has reported an error for; one it drops
    silently turns a broken shader into a valid one that computes something
    else. Python's own parse of the same text is the count to meet.
    """
    decls = defs = body = 0
    for node in ast.parse(compiled.source).body:
        if isinstance(node, ast.FunctionDef):
            defs += 1
        elif (isinstance(node, ast.Assign) and isinstance(node.value, ast.Call)
              and isinstance(node.value.func, ast.Name) and node.value.func.id in DECLARATIONS):
            decls += 1
        else:
            body += 1
    module = compiled.module
    assert len(module.datasets) + len(module.params) == decls, "a declaration was dropped"
    assert len(module.functions) == defs, "a function was dropped"
    assert len(compiled.typed.body) == body, \
        f"{body - len(compiled.typed.body)} top-level statement(s) dropped without an error"


def check_mutated_shader(case: tuple[str, str]) -> str:
    """A mutated seed is rejected with a CompileError of proper diagnostics, or accepted
    whole: which, as the outcome. Any other exception is the internal error looked for."""
    name, source = case
    # Python's own SyntaxWarnings are kept out of the test log here; that they
    # escape at all is test_python_warnings_do_not_leak's business
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        try:
            compiled = compile(f"shaders/{name}", source=source, stop_after="infer")
        except CompileError as err:
            assert any(d.severity == "error" for d in err.diagnostics), \
                "CompileError without an error"
            check_diagnostics(err.diagnostics, source)
            return "rejected"
        check_diagnostics(compiled.diagnostics, source)
        check_nothing_dropped(compiled)
        return "accepted"


def test_mutated_shaders_never_crash():
    """About a third of the mutants are accepted and two thirds rejected (measured): at
    least a sixth of each."""
    counted_search(check_mutated_shader, mutated_shader(), 600,
                   {"accepted": 1 / 6, "rejected": 1 / 6}, "mutated shaders")


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_seeds_compile(name):
    """The unmutated seeds (the shipped shaders and two more) are valid, and whole."""
    check_nothing_dropped(compile(f"shaders/{name}", source=SEEDS[name], stop_after="infer"))


@pytest.mark.parametrize("source", [
    "return S.x()\n",  # a swizzle called like a method
    "x = 1.0\nx = S.xy(1, 2)\nreturn x\n",
])
def test_no_statement_vanishes(source):
    """What the language lacks is an error (docs/language.md), never a statement quietly
    left out."""
    try:
        compiled = compile_source(source)
    except CompileError as err:
        check_diagnostics(err.diagnostics, source)
    else:
        check_nothing_dropped(compiled)


@pytest.mark.parametrize("form, n", [("sum", 1500), ("sum", 5000), ("negation", 1500)])
def test_long_expressions_are_no_internal_error(form, n):
    """A long generated expression (`1 + 1 + ... + 1`, `- - ... - 1`) compiles, or is
    one clear diagnostic: a RecursionError from the front end is an internal error."""
    expr = " + ".join(["1"] * n) if form == "sum" else "-" * n + "1"
    source = f"x = {expr}\nreturn 0\n"
    try:
        compile_source(source)
    except CompileError as err:
        check_diagnostics(err.diagnostics, source)


@pytest.mark.parametrize("source", [
    "x = 1if True else 2\nreturn x\n",  # SyntaxWarning: invalid decimal literal
    "ct = data3d('data\\ct')\nreturn 0\n",  # a Windows path: invalid escape sequence '\c'
])
def test_python_warnings_do_not_leak(source):
    """The compiler speaks in diagnostics (docs/language.md): `ast.parse`'s own warnings must not
    reach the user as raw Python warnings, outside `shadie check`'s report."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            compile_source(source)
        except CompileError:
            pass
    assert not caught, [f"{w.category.__name__}: {w.message}" for w in caught]
