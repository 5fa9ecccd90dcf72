"""Empty-space skipping derived from the shader: which runs of samples can be skipped.

A march loop is stepped in *chunks*: the samples of one voxel ray whose base
voxels lie in one brick of `lib.BRICK`^3 voxels. Before a chunk, a condition is
evaluated that is true only when running the loop body for every sample of the
chunk would change nothing: then the chunk is skipped. The condition is derived
here, from the loop body, by an abstract interpretation over intervals:

1. Values: a query of a voxel ray is bounded over the chunk by its dataset's
   brick table (`lib.chunk_range`; a 4D query whose frame changes, by every frame's:
   `lib.chunk_range_any_frame`); other queries by the dataset's whole range;
   invariant expressions (that read nothing the loop assigns) are points, as are
   the variables from outside the loop (while no sample has an effect they keep
   their value, so by induction the point holds for the whole chunk); the loop
   variable is bounded by the chunk's first and last t. Arithmetic (`+ - * / min
   max abs floor ceil sqrt clamp`, `a if c else b`, simple user functions) maps
   intervals to intervals with the `lib.iv_*` helpers, which compute each bound by
   the same f32 operation as the sample does, so the bounds hold for the f32
   values the samples compute. Comparisons give two booleans: always, never.
2. Statements, in order, along each path through the body, with the condition
   "every sample that takes this path has no effect":
   - an assignment to an iteration-local variable has no effect; its interval
     is remembered;
   - `m = max(m, e)` has none when e's upper bound is at most m (`min`
     likewise), `x += e` when e is exactly 0, `x *= e` when it is exactly 1;
     any other assignment to a variable from outside the loop has an effect;
   - `if c: A else: B` then the rest R: (c never true, or A;R has none) and
     (c never false, or B;R has none);
   - `continue`, or the end of the body: nothing happened; `break` and `return`
     are effects; a nested loop that assigns only iteration-local variables has
     none (what it assigns is then unknown, unless it only sums: `_Analysis.sums`
     bounds each sum turn by turn).
3. When the loop is followed by nothing but `return R`, and a variable m is only
   ever updated by `m = max(m, e)` in the loop (or only by min), read nowhere else
   in it, and is the only thing R reads that the loop changes, the result decides:
   - an update is also invisible when R is the same over every value m can take
     after it, [m, max(m, hi(e))]: `clamp((m - low) / w, 0, 1)` is 0 for every
     m <= low, so samples below `low` are skipped though they would raise m. Later
     updates can only raise m, so the final R is the same (docs/compiled.md);
   - if the loop changes nothing else, the ray stops (early termination) once R is
     the same over [m, inf]: `clamp(m / w, 0, 1)` once m >= w.
4. The plan: the condition, the statements that compute its intervals at the
   start of each chunk, the voxel ray whose bricks define the chunks (the first one
   the condition reads), the brick tables it needs, and the stopping condition. No
   plan when the condition is never provable, reads no voxel ray, or grows past a
   budget.
5. In a chunk that is stepped, a query assigned once to a variable that only `if`
   tests read is not made where the chunk's bounds of it decide all those tests
   (with every other variable the loop assigns unknown): its samples take the lower
   bound, which takes the same branches (`elisions`).

What is proven is exact: a skipped chunk is one whose samples would not have
changed any variable (or, by 3, the result), and a query not made one whose value
would not have changed a branch, so the image is the same with or
without skipping (the tests render every shipped shader and random shaders both
ways). No Taichi here.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field

from ..ast_types import nodes as n
from ..ast_types.nodes import walk_expr, walk_statements
from ..ast_types.types import BOOLEAN, FLOAT, INT
from .emitter import Emitter
from .rays import (
    LoopFacts,
    LoopRays,
    VoxelRay,
    parse_query,
    target_name,
)

#: interval statements one loop's condition may compute at the start of each chunk
MAX_PRELUDE = 160
#: statement visits of the analysis (each `if` analyses what follows it twice)
MAX_VISITS = 4000

_ELEMENTWISE = {"abs": "iv_abs", "floor": "iv_floor", "ceil": "iv_ceil", "sqrt": "iv_sqrt"}
_BINARY = {"+": "iv_add", "-": "iv_sub", "*": "iv_mul", "/": "iv_div", "min": "iv_min",
           "max": "iv_max"}

Cond = bool | ast.expr  # a runtime boolean, or a constant known here


@dataclass
class SkipPlan:
    lead: VoxelRay
    prelude: list[ast.stmt]
    condition: ast.expr
    tables: set[tuple[str, str]] = field(default_factory=set)  # (dataset, method)
    #: statements and condition that end the loop: the result can no longer change
    stop_prelude: list[ast.stmt] = field(default_factory=list)
    stop: ast.expr | None = None


class _GiveUp(Exception):
    pass


@dataclass(frozen=True)
class _Scope:
    """Abstract values of variables along one path: ast names of vec2 intervals, or
    (always, never) pairs for booleans, or None for unknown."""

    values: tuple[tuple[str, object], ...] = ()
    function: bool = False  # inside an inlined user function: only its own names are known

    def get(self, name: str) -> tuple[bool, object]:
        for key, value in reversed(self.values):
            if key == name:
                return True, value
        return False, None

    def with_(self, name: str, value: object) -> _Scope:
        return _Scope(self.values + ((name, value),), self.function)


def plan(emitter: Emitter, loop: n.ForLinspace, facts: LoopFacts, rays: LoopRays,
         linspace: tuple[str, str, str, str], first: str, end: str,
         instances: dict[str, n.FunctionInstance], result: n.Expr | None = None,
         level: str = "_s_level") -> SkipPlan | None:
    """The skip plan of `loop` (its chunk is samples `first`..`end`-1), or None.
    `result` is the expression returned right after the loop, if that is all that
    follows it. `level` names the loop's level variable: chunk bounds read the macro
    tables where it is not 0 and the brick tables where it is, so the same
    condition tests a macro brick first, then its bricks."""
    analysis = _Analysis(emitter, facts, rays, linspace, first, end, instances)
    analysis.level = level
    analysis.saturating = _saturating(loop.body, facts, result)
    try:
        condition = analysis.block(loop.body, _Scope())
    except _GiveUp:
        return None
    if isinstance(condition, bool) or analysis.lead is None:
        return None
    found = SkipPlan(analysis.lead, _needed(analysis.prelude, condition), condition,
                     analysis.tables)
    if analysis.saturating is not None and _only_effect(
            emitter, loop, facts, rays, linspace, first, end, instances, analysis.saturating):
        name, op = analysis.saturating[:2]
        current = ast.Name(f"u_{name}", ast.Load())
        bounds = _lib("iv_at_least" if op == "max" else "iv_at_most", current)
        stopping = _Analysis(emitter, facts, rays, linspace, first, end, instances)
        stopping.saturating = analysis.saturating
        try:
            stop = stopping.unchanged_result(stopping.temp(bounds))
        except _GiveUp:
            return found
        if stop is not False:
            found.stop = ast.Constant(True) if stop is True else stop
            found.stop_prelude = _needed(stopping.prelude, found.stop)
    return found


@dataclass
class Elision:
    """Step 5 for one query: the statement `x = query(...)` (`stmt`), the interval
    statements each brick's chunk computes (`prelude`), and the condition under which its
    samples take `low` (the interval's lower bound) for x instead of querying."""

    stmt: n.Assign
    prelude: list[ast.stmt]
    condition: ast.expr
    low: ast.expr
    tables: set[tuple[str, str]] = field(default_factory=set)


def elisions(emitter: Emitter, loop: n.ForLinspace, facts: LoopFacts, rays: LoopRays,
             linspace: tuple[str, str, str, str], first: str, end: str,
             instances: dict[str, n.FunctionInstance], level: str,
             computed: list[ast.stmt] | None = None) -> list[Elision]:
    """Step 5: the queries of `loop` whose value no sample of a chunk needs, where the
    chunk's bounds say so. A variable x assigned once in the body, by a scalar query of a
    voxel ray, and read only by the tests of `if` statements: over a chunk where every
    such test is decided by x's bounds alone (always true or never true, whatever every
    other variable the loop assigns holds), any value within the bounds takes the same
    branches, so the samples take the lower bound and the query is not made. A loop
    that marches a CT for its MIP and a distance map for a surface queries the distance
    only near the surface (`dose_margin.py`). `computed`: the skip plan's prelude, which
    each chunk computes before: an interval it holds is read from it, not made again."""
    found: list[Elision] = []
    for stmt in walk_statements(loop.body):
        if not (isinstance(stmt, n.Assign) and isinstance(stmt.target, n.Name)
                and isinstance(stmt.value, n.Call) and stmt.value.type == FLOAT):
            continue
        name, call = stmt.target.id, stmt.value
        parsed = parse_query(call.func)
        site = rays.sites.get(id(call))
        if name not in facts.declared or facts.counts[name] != 1 or parsed is None \
                or parsed[1] == "gradient" or site is None \
                or (parsed[2] and site.pair is None):
            continue
        tests = _reading_tests(loop.body, stmt, name)
        if not tests:
            continue
        analysis = _Analysis(emitter, facts, rays, linspace, first, end, instances)
        analysis.level = level
        for before in computed or ():
            assert isinstance(before, ast.Assign) and isinstance(before.targets[0], ast.Name)
            analysis.cache[ast.dump(before.value)] = ast.Name(before.targets[0].id, ast.Load())
        try:
            bounds = analysis.query(call, *parsed)
            scope = _Scope()
            for other in sorted(facts.assigned):
                scope = scope.with_(other, None)  # whatever the loop makes of them
            scope = scope.with_(name, bounds)
            decided: Cond = True
            for test in tests:
                known = analysis.condition(test, scope)
                decided = _and(decided, _or(*known) if known is not None else False)
        except _GiveUp:
            continue
        if decided is False:
            continue
        condition = ast.Constant(True) if decided is True else decided
        low = _bound(bounds, 0)
        prelude = _needed(analysis.prelude, ast.Tuple([condition, low], ast.Load()))
        found.append(Elision(stmt, prelude, condition, low, analysis.tables))
    return found


def _reading_tests(body: tuple[n.Stmt, ...], assign: n.Assign, name: str
                   ) -> list[n.Expr] | None:
    """The tests of the `if` statements of `body` that read `name`, or None when anything
    else reads it (an expression, a `while` test, the query's own arguments)."""
    tests: list[n.Expr] = []
    for stmt in walk_statements(body):
        exprs = [assign.value] if stmt is assign else _statement_exprs_shallow(stmt)
        for e in exprs:
            if any(isinstance(x, n.Name) and x.id == name for x in walk_expr(e)):
                if not isinstance(stmt, n.If) or stmt is assign:
                    return None
                tests.append(e)
    return tests


def _needed(prelude: list[ast.stmt], condition: ast.expr) -> list[ast.stmt]:
    """The statements of `prelude` that `condition` reads, directly or through others:
    paths the analysis followed to a constant leave intervals nothing reads."""
    wanted = {x.id for x in ast.walk(condition) if isinstance(x, ast.Name)}
    kept: list[ast.stmt] = []
    for stmt in reversed(prelude):
        assert isinstance(stmt, ast.Assign) and isinstance(stmt.targets[0], ast.Name)
        if stmt.targets[0].id in wanted:
            kept.append(stmt)
            wanted |= {x.id for x in ast.walk(stmt.value) if isinstance(x, ast.Name)}
    return kept[::-1]


def _saturating(body: tuple[n.Stmt, ...], facts: LoopFacts, result: n.Expr | None
                ) -> tuple[str, str, n.Expr] | None:
    """(m, 'max' or 'min', R) when step 3 applies to the loop, else None."""
    if result is None:
        return None
    changed = {x.id for x in walk_expr(result) if isinstance(x, n.Name)
               and x.ref in ("var", "arg") and x.id in facts.assigned}
    if len(changed) != 1:
        return None
    [name] = changed
    if name in facts.declared:
        return None
    ops = set()
    for stmt in walk_statements(body):
        if isinstance(stmt, n.AugAssign) and target_name(stmt.target) == name:
            return None
        if isinstance(stmt, n.Assign) and target_name(stmt.target) == name:
            other = _reduced(stmt)
            if other is None:
                return None
            ops.add(stmt.value.op)  # type: ignore[union-attr]
            exprs = [other]
        else:
            exprs = _statement_exprs_shallow(stmt)
        for e in exprs:
            if any(isinstance(x, n.Name) and x.id == name for x in walk_expr(e)):
                return None  # read elsewhere in the loop: its exact value matters there
    if len(ops) != 1:
        return None
    return name, ops.pop(), result


def _reduced(stmt: n.Assign) -> n.Expr | None:
    """For `m = max(m, e)` or `m = min(e, m)`: e."""
    target, value = stmt.target, stmt.value
    if not (isinstance(target, n.Name) and target.type == FLOAT and isinstance(value, n.BinOp)
            and value.op in ("max", "min")):
        return None
    if _is_name(value.left, target.id):
        return value.right
    if _is_name(value.right, target.id):
        return value.left
    return None


def _statement_exprs_shallow(stmt: n.Stmt) -> list[n.Expr]:
    """The expressions of `stmt` itself (not of the statements nested in it)."""
    if isinstance(stmt, (n.Assign, n.AugAssign)):
        return [stmt.target, stmt.value]
    if isinstance(stmt, (n.If, n.While)):
        return [stmt.test]
    if isinstance(stmt, n.ForLinspace):
        return [stmt.start, stmt.stop, stmt.count]
    if isinstance(stmt, n.ForRange):
        return list(stmt.args)
    if isinstance(stmt, (n.Return, n.ExprStmt)):
        return [stmt.value]
    return []


def _only_effect(emitter: Emitter, loop, facts, rays, linspace, first, end, instances,
                 saturating) -> bool:
    """Every path through the body changes nothing but m's reductions."""
    probe = _Analysis(emitter, facts, rays, linspace, first, end, instances)
    probe.saturating = saturating
    probe.reductions_are_free = True
    try:
        return probe.block(loop.body, _Scope()) is True
    except _GiveUp:
        return False


def _and(a: Cond, b: Cond) -> Cond:
    if a is False or b is False:
        return False
    if a is True:
        return b
    if b is True:
        return a
    return ast.BoolOp(ast.And(), [a, b])


def _or(a: Cond, b: Cond) -> Cond:
    if a is True or b is True:
        return True
    if a is False:
        return b
    if b is False:
        return a
    return ast.BoolOp(ast.Or(), [a, b])


def _not(a: Cond) -> Cond:
    return (not a) if isinstance(a, bool) else ast.UnaryOp(ast.Not(), a)


def _lib(name: str, *args: ast.expr) -> ast.Call:
    return ast.Call(ast.Attribute(ast.Name("_sl", ast.Load()), name, ast.Load()), list(args), [])


def _bound(iv: ast.expr, which: int) -> ast.expr:
    return ast.Subscript(iv, ast.Constant(which), ast.Load())


def _compare(left: ast.expr, op: ast.cmpop, right: ast.expr) -> ast.expr:
    return ast.Compare(left, [op], [right])


class _Analysis:
    def __init__(self, emitter: Emitter, facts: LoopFacts, rays: LoopRays,
                 linspace: tuple[str, str, str, str], first: str, end: str,
                 instances: dict[str, n.FunctionInstance]):
        self.emitter = emitter
        self.facts = facts
        self.rays = rays
        self.linspace = linspace
        self.first, self.end = first, end
        self.instances = instances
        self.prelude: list[ast.stmt] = []
        self.lead: VoxelRay | None = None
        self.tables: set[tuple[str, str]] = set()
        self.cache: dict[str, ast.expr] = {}
        self.visits = 0
        #: (m, op, R) of step 3, and whether m's reductions count as no effect at all
        self.saturating: tuple[str, str, n.Expr] | None = None
        self.reductions_are_free = False
        #: the loop's level variable (macro bricks where not 0, bricks where 0)
        self.level = "_s_level"

    def temp(self, value: ast.expr, stem: str = "iv") -> ast.expr:
        key = ast.dump(value)
        if key in self.cache:
            return self.cache[key]
        if len(self.prelude) >= MAX_PRELUDE:
            raise _GiveUp
        name = self.emitter.fresh(stem)
        self.prelude.append(ast.Assign([ast.Name(name, ast.Store())], value, lineno=0))
        self.cache[key] = ast.Name(name, ast.Load())
        return self.cache[key]

    # ------------------------------------------------------------------ statements (step 2)

    def block(self, stmts: tuple[n.Stmt, ...], scope: _Scope) -> Cond:
        self.visits += 1
        if self.visits > MAX_VISITS:
            raise _GiveUp
        if not stmts:
            return True
        stmt, rest = stmts[0], stmts[1:]
        if isinstance(stmt, n.Assign):
            name = target_name(stmt.target)
            if name in self.facts.declared:
                value = self.abstract(stmt.value, scope) if isinstance(stmt.target, n.Name) \
                    else None
                return self.block(rest, scope.with_(name, value))
            return _and(self.reduction(stmt, scope), self.block(rest, scope))
        if isinstance(stmt, n.AugAssign):
            name = target_name(stmt.target)
            if name in self.facts.declared:
                value = None
                if isinstance(stmt.target, n.Name):
                    value = self.abstract(n.BinOp(stmt.op, stmt.target, stmt.value, stmt.span,
                                                  type=stmt.target.type), scope)
                return self.block(rest, scope.with_(name, value))
            return _and(self.neutral_update(stmt, scope), self.block(rest, scope))
        if isinstance(stmt, n.If):
            test = self.condition(stmt.test, scope) or (False, False)
            always, never = test
            taken = self.block(stmt.body + rest, scope)
            other = self.block(stmt.orelse + rest, scope)
            if taken is False and other is False:
                return False  # a non-empty chunk cannot be both always and never
            return _and(_or(never, taken), _or(always, other))
        if isinstance(stmt, n.Continue):
            return True
        if isinstance(stmt, (n.Break, n.Return)):
            return False
        if isinstance(stmt, (n.ForLinspace, n.ForRange, n.While)):
            if not self.pure_loop(stmt):
                return False
            summed = self.sums(stmt, scope) if isinstance(stmt, n.ForRange) else None
            if summed is not None:
                return self.block(rest, summed)
            for inner in walk_statements(stmt.body):
                if isinstance(inner, (n.Assign, n.AugAssign)):
                    scope = scope.with_(target_name(inner.target), None)
            return self.block(rest, scope)
        assert isinstance(stmt, (n.Pass, n.ExprStmt))
        return self.block(rest, scope)

    def sums(self, loop: n.ForRange, scope: _Scope) -> _Scope | None:
        """Step 2 for a nested `for i in range(...)` that only sums (`dose_std.py`'s loop
        over the frames): its body assignments of its own variables and `x += e` or
        `x -= e` of float variables of the iteration known before it, no e reading any of
        those x. Each x after the loop is bounded by adding e's bounds once a turn, turn
        by turn (`lib.iv_repeat_add`), with e's bounds those over every turn (the loop's
        own variables unknown; a 4D query whose frame they give bounded over every
        frame). None for any other loop (what it assigns is then unknown)."""
        if not all(self.point(a, scope) for a in loop.args):
            return None
        sums = {target_name(s.target) for s in loop.body if isinstance(s, n.AugAssign)}
        inner = scope.with_(loop.var.id, None)
        added: dict[str, tuple[str, ast.expr, ast.expr]] = {}
        for stmt in loop.body:
            target = getattr(stmt, "target", None)
            if any(isinstance(x, n.Name) and x.id in sums for e in _statement_exprs_shallow(stmt)
                   if e is not target for x in walk_expr(e)):
                return None  # a sum read in the loop: its bound per turn is not enough
            if isinstance(stmt, n.Assign) and isinstance(stmt.target, n.Name) and stmt.declares:
                inner = inner.with_(stmt.target.id, self.abstract(stmt.value, inner))
                continue
            if not (isinstance(stmt, n.AugAssign) and isinstance(stmt.target, n.Name)
                    and stmt.op in ("+", "-") and stmt.target.type == FLOAT):
                return None
            name = stmt.target.id
            known, before = scope.get(name)
            each = self.number(stmt.value, inner)
            if name in added or not known or not isinstance(before, ast.expr) or each is None:
                return None
            added[name] = (stmt.op, before, each)
        args = [self.emitter.expr(a) for a in loop.args]
        start, stop, stride = ((ast.Constant(0), args[0], ast.Constant(1)) if len(args) == 1
                               else (args[0], args[1], ast.Constant(1)) if len(args) == 2
                               else tuple(args))
        turns = self.temp(_lib("range_count", start, stop, stride), "turns")
        after = scope
        for inner_stmt in walk_statements(loop.body):
            if isinstance(inner_stmt, n.Assign):
                after = after.with_(target_name(inner_stmt.target), None)
        after = after.with_(loop.var.id, None)
        for name, (op, before, each) in added.items():
            helper = "iv_repeat_add" if op == "+" else "iv_repeat_sub"
            after = after.with_(name, self.temp(_lib(helper, before, each, turns)))
        return after

    def pure_loop(self, loop: n.Stmt) -> bool:
        """A nested loop that only assigns iteration-local variables and never returns."""
        for inner in walk_statements((loop,)):
            if isinstance(inner, n.Return):
                return False
            if isinstance(inner, (n.Assign, n.AugAssign)) and \
                    target_name(inner.target) not in self.facts.declared:
                return False
        return True

    def reduction(self, stmt: n.Assign, scope: _Scope) -> Cond:
        """`m = max(m, e)` (or min) changes nothing when e cannot beat m; by step 3 its
        change is invisible when the result is the same over what m can become."""
        other = _reduced(stmt)
        if other is None:
            return False
        saturating = self.saturating is not None and stmt.target.id == self.saturating[0]  # type: ignore[union-attr]
        if saturating and self.reductions_are_free:
            return True
        bounds = self.number(other, scope)
        if bounds is None:
            return False
        current = self.emitter.expr(stmt.target)
        op = stmt.value.op  # type: ignore[union-attr]
        unchanged = _unbeaten(op, _bound(bounds, 1 if op == "max" else 0), current,
                              _is_name(stmt.value.left, stmt.target.id))  # type: ignore
        after = _lib("iv_after_max" if op == "max" else "iv_after_min", current, bounds)
        if not saturating:
            return unchanged
        return _or(unchanged, self.unchanged_result(self.temp(after)))

    def unchanged_result(self, bounds: ast.expr) -> Cond:
        """The result R is one value while m ranges over `bounds` (step 3)."""
        assert self.saturating is not None
        name, _, result = self.saturating
        value = self.number(result, _Scope().with_(name, bounds))
        if value is None:
            return False
        return _compare(_bound(value, 0), ast.Eq(), _bound(value, 1))

    def neutral_update(self, stmt: n.AugAssign, scope: _Scope) -> Cond:
        """`x += e` changes nothing when e is exactly 0 and x is not -0.0 (-0.0 + 0.0 is
        +0.0; `x -= e` likewise), `x *= e` when e is exactly 1."""
        if stmt.target.type != FLOAT or not isinstance(stmt.target, n.Name):
            return False
        neutral = {"+": 0.0, "-": 0.0, "*": 1.0, "/": 1.0}.get(stmt.op)
        bounds = self.number(stmt.value, scope) if neutral is not None else None
        if bounds is None:
            return False
        exact = _and(_compare(_bound(bounds, 0), ast.Eq(), ast.Constant(neutral)),
                     _compare(_bound(bounds, 1), ast.Eq(), ast.Constant(neutral)))
        if neutral == 0.0:
            exact = _and(exact, _lib("not_negative_zero", self.emitter.expr(stmt.target)))
        return exact

    # ------------------------------------------------------------------ values (step 1)

    def abstract(self, e: n.Expr, scope: _Scope) -> object:
        if e.type == BOOLEAN:
            return self.condition(e, scope)
        return self.number(e, scope)

    def point(self, e: n.Expr, scope: _Scope) -> bool:
        """`e` has one value over the whole chunk, known at its start: it reads no
        variable of the iteration (variables from outside the loop keep their values
        while no sample has an effect)."""
        for x in walk_expr(e):
            if isinstance(x, n.Name) and x.ref in ("var", "arg"):
                if scope.function or x.id in self.facts.declared or x.id == self.facts.var \
                        or scope.get(x.id)[0]:
                    return False
        return True

    def name(self, e: n.Name, scope: _Scope) -> object:
        known, value = scope.get(e.id)
        if known or scope.function:
            return value
        if e.id == self.facts.var and self.facts.counts[e.id] == 0:
            names = (*self.linspace, self.first, self.end)
            return self.temp(_lib("iv_linspace", *(ast.Name(x, ast.Load()) for x in names)))
        return None  # assigned on a path this analysis does not follow (a nested loop)

    def number(self, e: n.Expr, scope: _Scope) -> ast.expr | None:
        if e.type not in (FLOAT, INT):
            return None
        if self.point(e, scope):
            return self.temp(_lib("iv_point", self.emitter.expr(e)))
        if isinstance(e, n.Name):
            value = self.name(e, scope)
            return value if isinstance(value, ast.expr) else None
        if e.type != FLOAT:
            return None  # integer arithmetic over intervals is not needed here
        if isinstance(e, n.Cast):
            return self.number(e.value, scope) if e.value.type in (FLOAT, INT) else None
        if isinstance(e, n.BinOp) and e.op in _BINARY:
            left, right = self.number(e.left, scope), self.number(e.right, scope)
            if left is None or right is None:
                return None
            return self.temp(_lib(_BINARY[e.op], left, right))
        if isinstance(e, n.UnaryOp) and e.op in ("-", "+"):
            inner = self.number(e.operand, scope)
            if inner is None or e.op == "+":
                return inner
            return self.temp(_lib("iv_neg", inner))
        if isinstance(e, n.IfExp):
            test = self.condition(e.test, scope) or (False, False)
            body, orelse = self.number(e.body, scope), self.number(e.orelse, scope)
            if body is None or orelse is None:
                return None
            always, never = (ast.Constant(x) if isinstance(x, bool) else x for x in test)
            return self.temp(_lib("iv_select", always, never, body, orelse))
        if isinstance(e, n.Call):
            return self.call(e, scope)
        return None

    def call(self, e: n.Call, scope: _Scope) -> ast.expr | None:
        if e.instance is not None:
            return self.inline(e, scope)
        if e.func in _ELEMENTWISE and len(e.args) == 1:
            inner = self.number(e.args[0], scope)
            return None if inner is None else self.temp(_lib(_ELEMENTWISE[e.func], inner))
        if e.func == "clamp":
            parts = [self.number(a, scope) for a in e.args]
            if any(p is None for p in parts):
                return None
            return self.temp(_lib("iv_clamp", *parts))  # type: ignore[arg-type]
        parsed = parse_query(e.func)
        if parsed is None or parsed[1] == "gradient":
            return None
        return self.query(e, *parsed)

    def query(self, e: n.Call, method: str, what: str, is_4d: bool) -> ast.expr:
        data = e.args[0]
        assert isinstance(data, n.Name)
        dataset = ast.Name(f"_d_{data.id}", ast.Load())
        site = self.rays.sites.get(id(e))
        if site is not None:
            ray = site.ray
            self.lead = self.lead or ray
            self.tables.add((data.id, method))
            ends = [ast.Name(x, ast.Load()) for x in (ray.start, ray.step, ray.inside,
                                                     self.first, self.end)]
            level = ast.Name(self.level, ast.Load())
            if is_4d and site.pair is None:  # its frame changes: every frame's range
                bounds = self.temp(_lib("chunk_range_any_frame", dataset,
                                        ast.Constant(method), level, *ends))
            else:
                pair = ast.Name(site.pair, ast.Load()) if site.pair else \
                    ast.Call(ast.Attribute(ast.Attribute(ast.Name("ti", ast.Load()), "math",
                                                         ast.Load()), "vec3", ast.Load()),
                             [ast.Constant(0.0)], [])
                bounds = self.temp(_lib("chunk_range", dataset, ast.Constant(method), level,
                                        *ends, pair))
        else:  # the module table lists the dataset ('whole_ranges'): a uniform of its own
            self.emitter.whole_ranges.add(data.id)
            bounds = self.temp(_lib("dataset_range", dataset))
        if what == "cut":
            bounds = self.temp(_lib("with_outside", dataset, bounds))
        return bounds

    def inline(self, e: n.Call, scope: _Scope) -> ast.expr | None:
        """A user function made of assignments and one final return, over intervals."""
        instance = self.instances[e.instance]  # type: ignore[index]
        *steps, last = instance.body
        if not isinstance(last, n.Return) or not all(
                isinstance(s, n.Assign) and isinstance(s.target, n.Name) for s in steps):
            return None
        if not all(t in (FLOAT, INT, BOOLEAN) for t in instance.param_types):
            return None  # vector or data arguments
        inner = _Scope(function=True)
        for pname, arg in zip(instance.params, e.args):
            inner = inner.with_(pname, self.abstract(arg, scope))
        for s in steps:
            assert isinstance(s, n.Assign) and isinstance(s.target, n.Name)
            inner = inner.with_(s.target.id, self.abstract(s.value, inner))
        return self.number(last.value, inner)

    def condition(self, e: n.Expr, scope: _Scope) -> tuple[Cond, Cond] | None:
        """(always, never) for a boolean expression, or None when nothing is known."""
        if e.type != BOOLEAN:
            return None
        if self.point(e, scope):
            value = self.temp(self.emitter.expr(e), "c")
            return value, ast.UnaryOp(ast.Not(), value)
        if isinstance(e, n.Name):
            known = self.name(e, scope)
            return known if isinstance(known, tuple) else None
        if isinstance(e, n.UnaryOp) and e.op == "not":
            inner = self.condition(e.operand, scope)
            return None if inner is None else (inner[1], inner[0])
        if isinstance(e, n.BoolOp):
            parts = [self.condition(v, scope) or (False, False) for v in e.values]
            always, never = parts[0]
            for a, b in parts[1:]:
                if e.op == "and":
                    always, never = _and(always, a), _or(never, b)
                else:
                    always, never = _or(always, a), _and(never, b)
            return always, never
        if isinstance(e, n.Compare) and e.left.type in (FLOAT, INT):
            left, right = self.number(e.left, scope), self.number(e.right, scope)
            if left is None or right is None:
                return None
            return _comparison(e.op, left, right)
        return None


def _comparison(op: str, a: ast.expr, b: ast.expr) -> tuple[Cond, Cond]:
    lo_a, hi_a, lo_b, hi_b = _bound(a, 0), _bound(a, 1), _bound(b, 0), _bound(b, 1)
    if op in (">", ">="):
        always, never = _comparison("<" if op == ">" else "<=", b, a)
        return always, never
    if op == "<":
        return _compare(hi_a, ast.Lt(), lo_b), _compare(lo_a, ast.GtE(), hi_b)
    if op == "<=":
        return _compare(hi_a, ast.LtE(), lo_b), _compare(lo_a, ast.Gt(), hi_b)
    equal = _and(_and(_compare(lo_a, ast.Eq(), hi_a), _compare(lo_b, ast.Eq(), hi_b)),
                 _compare(lo_a, ast.Eq(), lo_b))
    apart = _or(_compare(hi_a, ast.Lt(), lo_b), _compare(hi_b, ast.Lt(), lo_a))
    return (equal, apart) if op == "==" else (apart, equal)


def _unbeaten(op: str, bound: ast.expr, current: ast.expr, first: bool) -> ast.expr:
    """`m = max(m, e)` (op 'max', `first`: m is the first operand) leaves m's bits as they
    are when e's upper `bound` is below m, or equal to it and the tie keeps m: Taichi's
    max keeps its first operand on a tie (and a NaN e leaves m), so with m first a tie
    at a non-zero m is m itself, and one at zero too unless m is -0.0 (where CUDA's max
    orders -0.0 below +0.0); with m second, only a non-zero tie is m. `min` likewise."""
    strict, loose = (ast.Lt(), ast.LtE()) if op == "max" else (ast.Gt(), ast.GtE())
    sign_kept = _lib("not_negative_zero" if op == "max" else "not_positive_zero", current)
    tie_kept = sign_kept if first else _compare(current, ast.NotEq(), ast.Constant(0.0))
    return ast.BoolOp(ast.And(), [_compare(bound, loose, current),
                                  ast.BoolOp(ast.Or(), [_compare(bound, strict, current),
                                                        tie_kept])])


def _is_name(e: n.Expr, name: str) -> bool:
    return isinstance(e, n.Name) and e.id == name
