"""How many times a loop can run per ray, when the shader says: the `long-loop` warning.

A loop's count is bounded here by interval arithmetic over what is known before any
data is read: literals, the declared ranges of parameters, the ray's points (`S` and
`E` lie in the unit scene cube, so `length(E - S)` is at most sqrt(3)) and `jitter` in
[0, 1), and variables assigned once at the top level of the shader from those. Time,
data and anything else is unknown, and a loop whose count is unknown gets no warning
(it may be fine; the check cannot tell). Nested loops multiply.

When a loop's count can exceed `LOOP_LIMIT` iterations per ray, `check` warns, naming
the bound and what reaches it (a literal, or a parameter at the end of its range): at
512x512 rays that is 26 billion steps or more, hours on a CPU.

No Taichi, no NumPy: the front end's room (docs/architecture.md).
"""

from __future__ import annotations

import math

from . import nodes as n

#: iterations of one loop (nested loops: their product) per ray that `check` warns above
LOOP_LIMIT = 100_000

Interval = tuple[float, float]
UNKNOWN: Interval = (-math.inf, math.inf)


def _iv(lo: float, hi: float) -> Interval:
    if math.isnan(lo) or math.isnan(hi):
        return UNKNOWN
    return (lo, hi)


def _mul(a: Interval, b: Interval) -> Interval:
    products = []
    for x in a:
        for y in b:
            if (x == 0 and math.isinf(y)) or (y == 0 and math.isinf(x)):
                products.append(0.0)
            else:
                products.append(x * y)
    return _iv(min(products), max(products))


def _div(a: Interval, b: Interval) -> Interval:
    if b[0] <= 0 <= b[1]:
        return UNKNOWN
    return _mul(a, (1 / b[1], 1 / b[0]))


class Bounds:
    """Intervals of expressions from parameters, literals and the ray's points."""

    def __init__(self, module: n.Module):
        self.known: dict[str, Interval] = {}
        #: for each name, the parameters its bound comes from (a parameter: itself)
        self.params: dict[str, set[str]] = {}
        self.ranges: dict[str, tuple[float, float]] = {}
        for p in module.params:
            if isinstance(p.default, tuple) or p.min is None or p.max is None:
                continue
            self.known[p.name] = (float(p.min), float(p.max))
            self.params[p.name] = {p.name}
            self.ranges[p.name] = (float(p.min), float(p.max))

    def define(self, name: str, value: n.Expr) -> None:
        """A variable assigned once at the top level, before the loops that read it."""
        self.known[name] = self.expr(value)
        self.params[name] = set().union(*(self.params.get(x.id, set()) for x in _names(value)))

    def expr(self, e: n.Expr) -> Interval:
        if isinstance(e, n.Const):
            value = float(e.value)
            return (value, value)
        if isinstance(e, n.Name):
            if e.ref == "predefined":
                return {"jitter": (0.0, 1.0), "pi": (math.pi, math.pi)}.get(e.id, UNKNOWN)
            return self.known.get(e.id, UNKNOWN)
        if isinstance(e, n.Cast):
            return self.expr(e.value)
        if isinstance(e, n.UnaryOp) and e.op in "+-":
            lo, hi = self.expr(e.operand)
            return (lo, hi) if e.op == "+" else (-hi, -lo)
        if isinstance(e, n.BinOp):
            a, b = self.expr(e.left), self.expr(e.right)
            if e.op == "+":
                return _iv(a[0] + b[0], a[1] + b[1])
            if e.op == "-":
                return _iv(a[0] - b[1], a[1] - b[0])
            if e.op == "*":
                return _mul(a, b)
            if e.op == "/":
                return _div(a, b)
            if e.op == "min":
                return (min(a[0], b[0]), min(a[1], b[1]))
            if e.op == "max":
                return (max(a[0], b[0]), max(a[1], b[1]))
            return UNKNOWN
        if isinstance(e, n.Call):
            return self.call(e)
        return UNKNOWN

    def call(self, e: n.Call) -> Interval:
        if e.func in ("length", "distance") and all(_ray_point(a) for a in _points(e)):
            return (0.0, math.sqrt(3.0))  # two points of the unit cube
        args = [self.expr(a) for a in e.args]
        if e.func == "abs" and len(args) == 1:
            lo, hi = args[0]
            return (0.0 if lo <= 0 <= hi else min(abs(lo), abs(hi)), max(abs(lo), abs(hi)))
        if e.func == "clamp" and len(args) == 3:
            return (max(args[0][0], args[1][0]), min(args[0][1], args[2][1]))
        if e.func in ("floor", "ceil", "round") and len(args) == 1:
            return (_floor(args[0][0]), _ceil(args[0][1]))
        if e.func == "sqrt" and len(args) == 1 and args[0][0] >= 0:
            return (math.sqrt(args[0][0]), math.sqrt(args[0][1]))
        if e.func in ("float", "int") and len(args) == 1:
            return args[0]
        return UNKNOWN

    def reason(self, e: n.Expr) -> str:
        """What lets `e` grow that large: the parameters it reads, or its literals."""
        names = sorted(set().union(*(self.params.get(x.id, set()) for x in _names(e))))
        if not names:
            return "as written"
        ranges = ", ".join(f"'{name}' in [{self.ranges[name][0]:g}, {self.ranges[name][1]:g}]"
                           for name in names)
        return f"within the declared range{'s' if len(names) > 1 else ''} of {ranges}"


def _floor(x: float) -> float:
    return float(math.floor(x)) if math.isfinite(x) else x


def _ceil(x: float) -> float:
    return float(math.ceil(x)) if math.isfinite(x) else x


def _names(e: n.Expr):
    if isinstance(e, n.Name):
        yield e
    for child in n.children(e):
        yield from _names(child)


def _points(e: n.Call) -> list[n.Expr]:
    """The points whose distance `length(a - b)` or `distance(a, b)` measures."""
    if e.func == "distance":
        return list(e.args)
    [arg] = e.args if len(e.args) == 1 else (None,)
    if isinstance(arg, n.BinOp) and arg.op == "-":
        return [arg.left, arg.right]
    return [n.Const(0, e.span)]  # not a difference of points: not bounded here


def _ray_point(e: n.Expr) -> bool:
    """S or E (the ray's entry and exit, inside the unit cube)."""
    while isinstance(e, n.Cast):
        e = e.value
    return isinstance(e, n.Name) and e.ref == "predefined" and e.id in ("S", "E")


def _count(loop: n.ForLinspace | n.ForRange, bounds: Bounds) -> tuple[float, n.Expr]:
    """The largest number of iterations of `loop` (inf when unknown), and its count's
    expression."""
    if isinstance(loop, n.ForLinspace):
        hi = bounds.expr(loop.count)[1]
        return _floor(hi), loop.count
    args = [bounds.expr(a) for a in loop.args]
    if len(args) == 1:
        return max(0.0, args[0][1]), loop.args[0]
    start, stop = args[0], args[1]
    step = args[2] if len(args) == 3 else (1.0, 1.0)
    if step[0] <= 0 <= step[1] or not all(map(math.isfinite, (*start, *stop, *step))):
        return math.inf, loop.args[1]
    if step[0] > 0:
        return max(0.0, _ceil((stop[1] - start[0]) / step[0])), loop.args[1]
    return max(0.0, _ceil((start[1] - stop[0]) / -step[1])), loop.args[1]


def long_loops(typed: n.TypedModule) -> list[tuple[n.Stmt, float, str]]:
    """(loop, its largest iteration count per ray with the loops around it, what reaches
    it) for every loop whose count can exceed `LOOP_LIMIT`."""
    bounds = Bounds(typed.module)
    assigned: dict[str, int] = {}
    for stmt in n.walk_statements(typed.body):
        if isinstance(stmt, n.Assign | n.AugAssign) and isinstance(stmt.target, n.Name):
            assigned[stmt.target.id] = assigned.get(stmt.target.id, 0) + 1
    found: list[tuple[n.Stmt, float, str]] = []

    def visit(body: tuple[n.Stmt, ...], outer: float, top: bool) -> None:
        for stmt in body:
            if top and isinstance(stmt, n.Assign) and isinstance(stmt.target, n.Name) \
                    and assigned.get(stmt.target.id) == 1:
                bounds.define(stmt.target.id, stmt.value)
            if isinstance(stmt, n.ForLinspace | n.ForRange):
                count, expr = _count(stmt, bounds)
                total = outer * count if math.isfinite(count) else math.inf
                if math.isfinite(total) and total > LOOP_LIMIT:
                    found.append((stmt, total, bounds.reason(expr)))
                visit(stmt.body, total if math.isfinite(total) else outer, False)
            elif isinstance(stmt, n.If):
                visit(stmt.body, outer, False)
                visit(stmt.orelse, outer, False)
            elif isinstance(stmt, n.While):
                visit(stmt.body, outer, False)

    visit(typed.body, 1.0, True)
    for instance in typed.instances.values():
        visit(instance.body, 1.0, False)
    return found
