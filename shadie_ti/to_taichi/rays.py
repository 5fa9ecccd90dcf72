"""Voxel rays: the queries of a march loop whose point moves along a straight line.

In `for t in linspace(a, b, n)` with `P = (1 - t) * S + t * E`, every sample's
point is base + k * slope for the loop's integer counter k (t = a + k * h), with
base and slope the same for the whole loop. A query of a 3D/4D dataset at such a
point becomes a *voxel ray*: its start and increment in the dataset's padded voxel
coordinates, computed once before the loop (`lib.voxel_ray`), and each sample
costs three multiply-adds instead of a scene point and a matrix. The value equals
the scene-space computation up to float rounding (docs/compiled.md).

Steps, for one linspace loop:
1. `LoopFacts`: the names the body assigns (anywhere in it), the names it
   declares (its iteration-local variables) and how often each is assigned.
2. Walk the body's statements in order, keeping the affine value of each local
   that is assigned exactly once, at the top level of the body.
3. `affine(expr)`: an expression is invariant when it reads no name the body
   assigns; the loop variable is a + k * h; sums, differences, negations,
   products and quotients by invariants, broadcasts, constructors and swizzles of
   affine values are affine. Anything else is not.
4. Every query call (value, gradient, cut; 3D or 4D) whose point is affine and not
   invariant gets a `RaySite`; sites of one dataset with the same base and slope
   share one voxel ray. A 4D query whose frame is invariant gets its frame pair
   hoisted too.

No Taichi import here: the results are `ast` nodes for the code generator.
"""

from __future__ import annotations

import ast
from collections import Counter
from dataclasses import dataclass, field

from ..ast_types import nodes as n
from ..ast_types.nodes import walk_expr, walk_statements
from ..ast_types.types import UNTYPED, Scalar, Vec
from .emitter import Emitter


@dataclass
class LoopFacts:
    """What a loop body does to names (step 1)."""

    var: str
    assigned: set[str]
    declared: set[str]
    counts: Counter

    @classmethod
    def of(cls, var: str, body: tuple[n.Stmt, ...]) -> LoopFacts:
        counts: Counter = Counter()
        declared: set[str] = set()
        for stmt in walk_statements(body):
            if isinstance(stmt, (n.Assign, n.AugAssign)):
                name = target_name(stmt.target)
                counts[name] += 1
                if isinstance(stmt, n.Assign) and stmt.declares:
                    declared.add(name)
            elif isinstance(stmt, (n.ForLinspace, n.ForRange)):
                counts[stmt.var.id] += 1
                declared.add(stmt.var.id)
        return cls(var, set(counts) | {var}, declared, counts)

    def invariant(self, e: n.Expr) -> bool:
        """`e` reads no name the loop assigns (nor the loop variable)."""
        return not any(isinstance(x, n.Name) and x.ref in ("var", "arg") and x.id in self.assigned
                       for x in walk_expr(e))


@dataclass(frozen=True)
class Affine:
    """base + k * slope; `slope` None for an invariant value."""

    base: ast.expr
    slope: ast.expr | None


@dataclass
class VoxelRay:
    """A dataset's voxel ray: the names the hoisted `lib.voxel_ray` assigns."""

    dataset: str
    base: ast.expr
    slope: ast.expr
    start: str
    step: str
    inside: str
    inverse: str


@dataclass
class RaySite:
    ray: VoxelRay
    method: str           # 'nearest', 'linear', 'cubic'
    what: str             # 'query', 'gradient' or 'cut'
    pair: str | None      # the hoisted frame pair of a 4D query with an invariant frame


@dataclass
class LoopRays:
    """The voxel rays of one loop, and the statements that compute them before it."""

    rays: list[VoxelRay] = field(default_factory=list)
    sites: dict[int, RaySite] = field(default_factory=dict)  # id(call) -> site
    hoisted: list[ast.stmt] = field(default_factory=list)
    pairs: dict[tuple[str, str], str] = field(default_factory=dict)


def parse_query(func: str) -> tuple[str, str, bool] | None:
    """'cubic_gradient_4d' -> ('cubic', 'gradient', True); None for tables and others."""
    parts = func.split("_")
    if len(parts) < 3 or parts[0] not in ("nearest", "linear", "cubic"):
        return None
    if parts[2] not in ("3d", "4d") or parts[1] not in ("query", "gradient"):
        return None
    cut = parts[3:] == ["cut"]
    what = "cut" if cut else parts[1]
    return parts[0], what, parts[2] == "4d"


class RayFinder:
    """Steps 2-4 for one loop; `emitter` translates invariant expressions (emit.py)."""

    def __init__(self, emitter: Emitter, facts: LoopFacts, start: str, step: str, count: str):
        self.emitter = emitter
        self.facts = facts
        self.start, self.step, self.count = start, step, count
        self.env: dict[str, Affine] = {}
        self.found = LoopRays()
        self._rays: dict[tuple[str, str, str], VoxelRay] = {}

    def run(self, body: tuple[n.Stmt, ...]) -> LoopRays:
        for stmt in body:
            for e in statement_exprs(stmt):
                self.visit_calls(e)
            if isinstance(stmt, n.Assign) and isinstance(stmt.target, n.Name):
                name = stmt.target.id
                if self.facts.counts[name] == 1 and name != self.facts.var:
                    value = self.affine(stmt.value)
                    if value is not None:
                        self.env[name] = value
        return self.found

    def visit_calls(self, e: n.Expr) -> None:
        for x in walk_expr(e):
            if isinstance(x, n.Call) and x.instance is None:
                self.consider(x)

    def consider(self, call: n.Call) -> None:
        parsed = parse_query(call.func)
        if parsed is None:
            return
        method, what, is_4d = parsed
        data, point = call.args[0], call.args[1]
        assert isinstance(data, n.Name)
        value = self.affine(point)
        if value is None or value.slope is None:
            return
        ray = self.voxel_ray(data.id, value)
        pair = None
        if is_4d:
            frame = call.args[-1]
            if self.facts.invariant(frame):
                pair = self.frame_pair(data.id, frame)
        self.found.sites[id(call)] = RaySite(ray, method, what, pair)

    def voxel_ray(self, dataset: str, value: Affine) -> VoxelRay:
        assert value.slope is not None
        key = (dataset, ast.dump(value.base), ast.dump(value.slope))
        if key not in self._rays:
            names = tuple(self.emitter.fresh(s) for s in ("u", "du", "in", "inv"))
            ray = VoxelRay(dataset, value.base, value.slope, *names)
            self._rays[key] = ray
            self.found.rays.append(ray)
            target = ast.Tuple([ast.Name(x, ast.Store()) for x in names], ast.Store())
            call = ast.Call(_dotted("_sl.voxel_ray"), [
                ast.Name(f"_d_{dataset}", ast.Load()), value.base, value.slope,
                ast.Name(self.count, ast.Load())], [])
            self.found.hoisted.append(ast.Assign([target], call, lineno=0))
        return self._rays[key]

    def frame_pair(self, dataset: str, frame: n.Expr) -> str:
        emitted = self.emitter.expr(frame)
        key = (dataset, ast.dump(emitted))
        if key not in self.found.pairs:
            name = self.emitter.fresh("fr")
            self.found.pairs[key] = name
            self.found.hoisted.append(ast.Assign([ast.Name(name, ast.Store())], ast.Call(
                _dotted("_sl.frame_pair"), [ast.Name(f"_d_{dataset}", ast.Load()), emitted], []),
                lineno=0))
            self.found.hoisted.append(self.emitter.frame_report(dataset, name))
        return self.found.pairs[key]

    # ------------------------------------------------------------------ step 3

    def affine(self, e: n.Expr) -> Affine | None:
        if self.facts.invariant(e):
            return Affine(self.emitter.expr(e), None)
        if isinstance(e, n.Name):
            if e.id == self.facts.var and self.facts.counts[e.id] == 0:
                return Affine(ast.Name(self.start, ast.Load()), ast.Name(self.step, ast.Load()))
            return self.env.get(e.id)
        if isinstance(e, n.BinOp) and e.op in ("+", "-", "*", "/"):
            left, right = self.affine(e.left), self.affine(e.right)
            if left is None or right is None:
                return None
            return combine(e.op, left, right)
        if isinstance(e, n.UnaryOp) and e.op in ("-", "+"):
            inner = self.affine(e.operand)
            if inner is None or e.op == "+":
                return inner
            return Affine(_neg(inner.base), _neg(inner.slope) if inner.slope else None)
        if isinstance(e, n.Cast):
            inner = self.affine(e.value)
            if inner is None or e.value.type is UNTYPED:
                return None
            cast = self.emitter.cast_value
            return Affine(cast(inner.base, e.value.type, e.type),
                          cast(inner.slope, e.value.type, e.type) if inner.slope else None)
        if isinstance(e, n.Call) and e.func in ("float2", "float3", "float4") \
                and all(isinstance(a.type, Scalar) for a in e.args) and len(e.args) > 1:
            parts = [self.affine(a) for a in e.args]
            if any(p is None for p in parts):
                return None
            ctor = f"ti.math.vec{len(parts)}"
            return Affine(
                ast.Call(_dotted(ctor), [p.base for p in parts], []),  # type: ignore[union-attr]
                ast.Call(_dotted(ctor), [p.slope or ast.Constant(0.0)  # type: ignore[union-attr]
                                         for p in parts], []))
        vector = e.value.type if isinstance(e, n.Swizzle) else None
        if isinstance(vector, Vec) and vector.elem == "float":
            assert isinstance(e, n.Swizzle)
            inner = self.affine(e.value)
            if inner is None:
                return None
            return Affine(_swizzle(inner.base, e.indices),
                          _swizzle(inner.slope, e.indices) if inner.slope else None)
        return None


def combine(op: str, left: Affine, right: Affine) -> Affine | None:
    if op in ("+", "-"):
        base = ast.BinOp(left.base, ast.Add() if op == "+" else ast.Sub(), right.base)
        if right.slope is None:
            slope = left.slope
        elif left.slope is None:
            slope = right.slope if op == "+" else _neg(right.slope)
        else:
            slope = ast.BinOp(left.slope, ast.Add() if op == "+" else ast.Sub(), right.slope)
        return Affine(base, slope)
    if op == "*":
        if left.slope is not None and right.slope is not None:
            return None  # quadratic in k
        if left.slope is None:
            return Affine(ast.BinOp(left.base, ast.Mult(), right.base),
                          ast.BinOp(left.base, ast.Mult(), right.slope) if right.slope else None)
        return Affine(ast.BinOp(left.base, ast.Mult(), right.base),
                      ast.BinOp(left.slope, ast.Mult(), right.base))
    assert op == "/"
    if right.slope is not None:
        return None
    return Affine(ast.BinOp(left.base, ast.Div(), right.base),
                  ast.BinOp(left.slope, ast.Div(), right.base) if left.slope else None)


# ---------------------------------------------------------------------- tree walking


def target_name(target: n.Expr) -> str:
    while isinstance(target, (n.Swizzle, n.Index)):
        target = target.value
    assert isinstance(target, n.Name), target  # the only targets the parser accepts
    return target.id


def statement_exprs(stmt: n.Stmt) -> list[n.Expr]:
    """The expressions of `stmt` and of the statements nested in it."""
    out: list[n.Expr] = []
    for s in walk_statements((stmt,)):
        if isinstance(s, (n.Assign, n.AugAssign)):
            out += [s.target, s.value]
        elif isinstance(s, (n.If, n.While)):
            out.append(s.test)
        elif isinstance(s, n.ForLinspace):
            out += [s.start, s.stop, s.count]
        elif isinstance(s, n.ForRange):
            out += list(s.args)
        elif isinstance(s, (n.Return, n.ExprStmt)):
            out.append(s.value)
    return out


def _dotted(name: str) -> ast.expr:
    head, *rest = name.split(".")
    node: ast.expr = ast.Name(head, ast.Load())
    for part in rest:
        node = ast.Attribute(node, part, ast.Load())
    return node


def _neg(e: ast.expr) -> ast.expr:
    return ast.UnaryOp(ast.USub(), e)


def _swizzle(e: ast.expr, indices: tuple[int, ...]) -> ast.expr:
    if len(indices) == 1:
        return ast.Subscript(e, ast.Constant(indices[0]), ast.Load())
    return ast.Attribute(e, "".join("xyzw"[i] for i in indices), ast.Load())

