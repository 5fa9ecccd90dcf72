"""Infer: one pass over a parsed `Module` that types every expression.

Steps, in the order the pass meets them:
1. Seed the global names: predefined `S E T pi`, parameters, datasets, functions.
2. Walk the body once, top to bottom, with a chain of block scopes:
   - rule 1: a variable's type is fixed by its first assignment; later
     assignments must coerce to it;
   - rule 2: a variable first assigned in a block is local to that block;
     names that went out of scope are remembered, so a later use says so.
3. Type each expression bottom-up with the rule of its builtin kind (see
   `builtins`), inserting an explicit `Cast` wherever a value is coerced.
4. Instantiate user functions per call site with that call's argument types
   (cached by signature; a call on the stack of instances is recursion).
5. Join the `return` types into the shader's result (float, float3 or float4)
   and cast every returned value to it.

On an error the offending expression types as `None` ("unknown"), and every
rule stays silent about unknown operands, so one mistake gives one diagnostic.
"""

from __future__ import annotations

import difflib
import heapq
from dataclasses import dataclass, field, replace

from . import messages as m
from .builtins import BUILTINS, CALLABLE, DATASET_TYPES, PREDEFINED, Builtin
from .diagnostics import Sink
from .nodes import (
    Assign,
    AugAssign,
    BinOp,
    BoolOp,
    Break,
    Call,
    Cast,
    Compare,
    Const,
    Continue,
    Expr,
    ExprStmt,
    ForLinspace,
    ForRange,
    FunctionDef,
    FunctionInstance,
    If,
    IfExp,
    Index,
    Module,
    Name,
    Pass,
    Return,
    Span,
    Stmt,
    Swizzle,
    TypedModule,
    UnaryOp,
    While,
)
from .types import (
    BOOLEAN,
    BY_NAME,
    FLOAT,
    FLOAT3,
    FLOAT4,
    INT,
    UNTYPED,
    DataType,
    Scalar,
    Type,
    Vec,
    coerces,
    comparable,
    components,
    element,
    float_of,
    is_numeric,
    join,
)

RESULT_TYPES: tuple[Type, ...] = (FLOAT, FLOAT3, FLOAT4)
#: 'did you mean' notes per file: each compares a name with every visible one, so a file of
#: 10,000 undefined names among 10,000 variables would take minutes
MAX_SUGGESTIONS = 100
#: user functions calling one another, the shader body's call first: longer chains of
#: inlined calls exceed Python's recursion limit in Taichi (and then in this pass)
MAX_CALL_DEPTH = 16


def infer(module: Module, sink: Sink) -> TypedModule:
    """Type `module`, reporting into `sink`. The result is meaningful only without errors."""
    return _Inferrer(module, sink).run()


@dataclass
class _Var:
    type: Type  # UNTYPED: its first assignment had an error
    line: int
    ref: str = "var"


@dataclass
class _Scope:
    block: str  # how diagnostics name it: 'if block', 'for loop', ...
    line: int
    parent: _Scope | None
    vars: dict[str, _Var] = field(default_factory=dict)
    #: names defined in closed child blocks: name -> (block, line)
    expired: dict[str, tuple[str, int]] = field(default_factory=dict)

    def lookup(self, name: str) -> _Var | None:
        scope: _Scope | None = self
        while scope is not None:
            if name in scope.vars:
                return scope.vars[name]
            scope = scope.parent
        return None

    def expired_info(self, name: str) -> tuple[str, int] | None:
        scope: _Scope | None = self
        while scope is not None:
            if name in scope.expired:
                return scope.expired[name]
            scope = scope.parent
        return None

    def visible(self) -> set[str]:
        names: set[str] = set()
        scope: _Scope | None = self
        while scope is not None:
            names |= scope.vars.keys()
            scope = scope.parent
        return names


@dataclass
class _Body:
    """The state of one body being typed: the shader's, or one function instance's."""

    scope: _Scope
    function: str | None = None
    loops: int = 0
    returns: list[tuple[Type, Span]] = field(default_factory=list)
    saw_return: bool = False  # a `return` was met, even one whose value had an error
    data_args: dict[str, str] = field(default_factory=dict)  # arg name -> dataset name


class _Inferrer:
    def __init__(self, module: Module, sink: Sink):
        self.module = module
        self.sink = sink
        self.params = {p.name: p for p in module.params}
        self.datasets = {d.name: d for d in module.datasets}
        self.functions = {f.name: f for f in module.functions}
        self.instances: dict[str, FunctionInstance] = {}
        self.instance_results: dict[str, Type | None] = {}
        self.stack: list[str] = []  # user functions being instantiated
        self.calls: list[str] = []  # "f(int) called on line 7", for notes on errors inside
        self.body: _Body = _Body(_Scope("shader", 1, None))
        self.suggestions = 0  # 'did you mean' notes made so far (MAX_SUGGESTIONS)

    def report(self, code: m.Code | m.Message, span: Span,
               notes: tuple[str, ...] | list[str] = (), **fields: object) -> None:
        """Report into the sink; inside a function instance, say which call it is."""
        if self.calls and code.severity == "error":
            notes = tuple(notes) + (f"in {self.calls[-1]}",)
        self.sink.report(code, span, notes, **fields)

    # ------------------------------------------------------------------ driver

    def run(self) -> TypedModule:
        body = self.block(list(self.module.body))
        result = self.shader_result()
        self.check_uncalled_functions()
        typed_body = tuple(_cast_returns(body, result)) if result is not None else tuple(body)
        variables = tuple((n, v.type) for n, v in self.body.scope.vars.items()
                          if v.type is not UNTYPED)
        return TypedModule(self.module, typed_body, result or FLOAT, dict(self.instances),
                           variables)

    def check_uncalled_functions(self) -> None:
        """Check the functions no call instantiated, with arguments of unknown type.

        Unknown values keep every type rule silent, so what is reported is what is wrong
        whatever the arguments: undefined names, unsupported calls, read-only names.
        """
        # every call made an entry, instantiated or failed: "name(types)..."
        called = {key.split("(")[0] for key in self.instance_results}
        for fdef in self.module.functions:
            if fdef.name in called:
                continue
            outer = self.body
            scope = _Scope(f"function '{fdef.name}'", fdef.span.line, None)
            for pname in fdef.params:
                scope.vars[pname] = _Var(UNTYPED, fdef.span.line, ref="arg")
            self.body = _Body(scope, function=fdef.name)
            self.stack.append(fdef.name)
            self.block(list(fdef.body))
            self.stack.pop()
            self.body = outer

    def shader_result(self) -> Type | None:
        # The least of float, float3, float4 above every return type (docs/language.md); the
        # implicit `return 0` at the end is an int and joins with all three.
        returns = self.body.returns
        for rtype, span in returns:
            if not any(coerces(rtype, r) for r in RESULT_TYPES):
                self.report(m.RESULT_NOT_COLOUR, span, notes=_result_hint(rtype), got=rtype)
                return None
        candidates = list(RESULT_TYPES)
        for i, (rtype, span) in enumerate(returns):
            fits = [r for r in candidates if coerces(rtype, r)]
            if not fits:
                first = next(s for t, s in returns[:i] if not coerces(rtype, t)
                             and not coerces(t, rtype))
                other = next(t for t, s in returns[:i] if s == first)
                self.report(m.RESULT_SHADER_JOIN, span, notes=(
                    "make both the same: float4(rgb, 1.0) turns an RGB colour into RGBA",),
                    other=other, line=first.line, got=rtype)
                return None
            candidates = fits
        return candidates[0]

    # ------------------------------------------------------------------ scopes

    def open_scope(self, block: str, line: int) -> None:
        self.body.scope = _Scope(block, line, self.body.scope)

    def close_scope(self) -> None:
        scope = self.body.scope
        assert scope.parent is not None
        for name in scope.vars:
            if scope.parent.lookup(name) is None:
                scope.parent.expired[name] = (scope.block, scope.line)
        scope.parent.expired.update(
            {n: info for n, info in scope.expired.items() if scope.parent.lookup(n) is None})
        self.body.scope = scope.parent

    def scoped_block(self, stmts: tuple[Stmt, ...], block: str, line: int,
                     loop_var: tuple[Name, Type] | None = None) -> tuple[Stmt, ...]:
        self.open_scope(block, line)
        if loop_var is not None:
            var, vtype = loop_var
            self.body.scope.vars[var.id] = _Var(vtype, var.span.line)
        out = self.block(list(stmts))
        self.close_scope()
        return tuple(out)

    # ------------------------------------------------------------------ statements

    def block(self, stmts: list[Stmt]) -> list[Stmt]:
        out: list[Stmt] = []
        ended_by: str | None = None
        for stmt in stmts:
            if ended_by is not None and ended_by != "reported":
                self.report(m.UNREACHABLE, stmt.span, after=ended_by)
                ended_by = "reported"  # once per block is enough
            typed = self.statement(stmt)
            if typed is not None:
                out.append(typed)
            if ended_by is None and isinstance(stmt, (Return, Break, Continue)):
                ended_by = {Return: "return", Break: "break", Continue: "continue"}[type(stmt)]
        return out

    def statement(self, stmt: Stmt) -> Stmt | None:
        if isinstance(stmt, Assign):
            return self.assign(stmt)
        if isinstance(stmt, AugAssign):
            return self.aug_assign(stmt)
        if isinstance(stmt, If):
            test = self.condition(stmt.test)
            body = self.scoped_block(stmt.body, "if block", stmt.span.line)
            orelse = self.scoped_block(stmt.orelse, "else block of the if", stmt.span.line)
            return If(test, body, orelse, stmt.span) if test is not None else None
        if isinstance(stmt, ForLinspace):
            start = self.coerced(stmt.start, FLOAT, "linspace", 1)
            stop = self.coerced(stmt.stop, FLOAT, "linspace", 2)
            count = self.coerced(stmt.count, FLOAT, "linspace", 3)
            inner = self.loop_body(stmt, FLOAT)
            if start is None or stop is None or count is None or inner is None:
                return None
            return ForLinspace(replace(stmt.var, type=FLOAT, ref="var"), start, stop, count,
                               inner, stmt.span)
        if isinstance(stmt, ForRange):
            args = [self.coerced(a, INT, "range", i + 1) for i, a in enumerate(stmt.args)]
            typed_args = [a for a in args if a is not None]
            inner = self.loop_body(stmt, INT)
            if len(typed_args) != len(args) or inner is None:
                return None
            return ForRange(replace(stmt.var, type=INT, ref="var"), tuple(typed_args), inner,
                            stmt.span)
        if isinstance(stmt, While):
            test = self.condition(stmt.test)
            self.body.loops += 1
            body = self.scoped_block(stmt.body, "while loop", stmt.span.line)
            self.body.loops -= 1
            return While(test, body, stmt.span) if test is not None else None
        if isinstance(stmt, (Break, Continue)):
            if not self.body.loops:
                self.report(m.LOOP_CONTROL, stmt.span,
                                 what="break" if isinstance(stmt, Break) else "continue")
                return None
            return stmt
        if isinstance(stmt, Return):
            self.body.saw_return = True
            value = self.expr(stmt.value)
            if value is None or value.type is UNTYPED:
                return None
            self.body.returns.append((value.type, stmt.span))
            return Return(value, stmt.span)
        if isinstance(stmt, Pass):
            return stmt
        assert isinstance(stmt, ExprStmt), stmt
        value = self.expr(stmt.value)
        if value is not None:
            self.report(m.UNUSED_VALUE, stmt.span)
            return ExprStmt(value, stmt.span)
        return None

    def loop_body(self, stmt: ForLinspace | ForRange, vtype: Type) -> tuple[Stmt, ...] | None:
        var = stmt.var
        ok = self.check_writable(var.id, var.span)
        existing = self.body.scope.lookup(var.id)
        if ok and existing is not None:
            self.report(m.LOOP_VAR, var.span, name=var.id, line=existing.line)
            ok = False
        self.body.loops += 1
        body = self.scoped_block(stmt.body, "for loop", stmt.span.line, (var, vtype))
        self.body.loops -= 1
        return body if ok else None

    def check_writable(self, name: str, span: Span) -> bool:
        """Report and return False when `name` is predefined, a declaration or a function."""
        if self.body.scope.lookup(name) is not None:
            return True
        what = None
        notes = ["assign to a new variable instead"]
        if name in PREDEFINED:
            what = f"the predefined name {name}"
            notes.insert(0, f"{name} is {PREDEFINED[name][1]}")
        elif name in self.params:
            what = "a parameter (it changes from the viewer, not from the shader)"
        elif name in self.datasets or name in self.body.data_args:
            what = "a dataset"
        elif name in self.functions:
            what = "a function"
        if what is None:
            return True
        self.report(m.READ_ONLY, span, notes, name=name, what=what)
        return False

    def assign(self, stmt: Assign) -> Stmt | None:
        target = stmt.target
        if isinstance(target, Name):
            if not self.check_writable(target.id, target.span):
                self.expr(stmt.value)
                return None
            value = self.expr(stmt.value)
            var = self.body.scope.lookup(target.id)
            if var is None:
                vtype = value.type if value is not None else UNTYPED
                self.body.scope.vars[target.id] = _Var(vtype, stmt.span.line)
                if value is None:
                    return None
                return Assign(replace(target, type=vtype, ref="var"), value, stmt.span,
                              declares=True)
            if value is None or var.type is UNTYPED:
                return None
            if not coerces(value.type, var.type):
                self.report(m.ASSIGN_TYPE, stmt.span, name=target.id, got=value.type,
                                 want=_article(var.type), line=var.line,
                                 notes=_assign_hint(value.type, var.type))
                return None
            return Assign(replace(target, type=var.type, ref=var.ref),
                          _cast(value, var.type), stmt.span)
        typed_target = self.component_target(target)
        value = self.expr(stmt.value)
        if typed_target is None or value is None or typed_target.type is UNTYPED:
            return None
        if not coerces(value.type, typed_target.type):
            base = _target_name(target)
            var = self.body.scope.lookup(base.id)
            self.report(m.ASSIGN_TYPE, stmt.span, name=_target_text(target),
                             got=value.type, want=_article(typed_target.type),
                             line=var.line if var else stmt.span.line)
            return None
        return Assign(typed_target, _cast(value, typed_target.type), stmt.span)

    def component_target(self, target: Swizzle | Index) -> Swizzle | Index | None:
        """Type `c.xy` or `c[0]` on the left of `=`: c must be a vector variable."""
        base = _target_name(target)
        if not self.check_writable(base.id, base.span):
            return None
        if isinstance(target, Swizzle) and len(set(target.components)) != len(target.components):
            self.report(m.SWIZZLE_REPEAT, target.span, components=target.components)
            return None
        typed = self.expr(target)
        # typing a swizzle or an index gives the same node with its type
        assert typed is None or isinstance(typed, (Swizzle, Index))
        return typed

    def aug_assign(self, stmt: AugAssign) -> Stmt | None:
        target = stmt.target
        if isinstance(target, Name) and not self.check_writable(target.id, target.span):
            self.expr(stmt.value)
            return None
        typed_target = self.expr(target)
        value = self.expr(stmt.value)
        if typed_target is None or value is None:
            return None
        combined = self.binop(BinOp(stmt.op, typed_target, value, stmt.span))
        if combined is None:
            return None
        ttype = typed_target.type
        if combined.type != ttype:
            base = _target_name(target)
            var = self.body.scope.lookup(base.id)
            self.report(m.ASSIGN_TYPE, stmt.span, name=_target_text(target),
                             got=combined.type, want=_article(ttype),
                             line=var.line if var else stmt.span.line,
                             notes=_assign_hint(combined.type, ttype))
            return None
        return AugAssign(typed_target, stmt.op, _cast(value, ttype), stmt.span)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ expressions

    def condition(self, node: Expr) -> Expr | None:
        typed = self.expr(node)
        if typed is None or typed.type is UNTYPED:
            return None
        if typed.type != BOOLEAN:
            self.report(m.CONDITION_TYPE, node.span, got=typed.type,
                             notes=_condition_hint(node, typed.type))
            return None
        return typed

    def coerced(self, node: Expr, want: Type, func: str, index: int) -> Expr | None:
        typed = self.expr(node)
        if typed is None:
            return None
        if not coerces(typed.type, want):
            self.report(m.ARG_TYPE, node.span, index=index, func=func, want=want,
                             got=typed.type, notes=_coerce_hint(typed.type, want))
            return None
        return _cast(typed, want)

    def expr(self, node: Expr, allow_data: bool = False) -> Expr | None:
        """The typed copy of `node`, or None after reporting an error in it."""
        if isinstance(node, Const):
            t = BOOLEAN if isinstance(node.value, bool) else INT if isinstance(node.value, int) \
                else FLOAT
            return replace(node, type=t)
        if isinstance(node, Name):
            return self.name(node, allow_data)
        if isinstance(node, BinOp):
            left, right = self.expr(node.left), self.expr(node.right)
            if left is None or right is None:
                return None
            return self.binop(replace(node, left=left, right=right))
        if isinstance(node, UnaryOp):
            operand = self.expr(node.operand)
            if operand is None:
                return None
            if node.op == "not":
                if operand.type != BOOLEAN:
                    self.report(m.CONDITION_TYPE, node.operand.span, got=operand.type,
                                     notes=_condition_hint(node.operand, operand.type))
                    return None
                return replace(node, operand=operand, type=BOOLEAN)
            if not is_numeric(operand.type):
                self.report(m.NOT_NUMERIC, node.span, op=node.op, got=operand.type)
                return None
            return replace(node, operand=operand, type=operand.type)
        if isinstance(node, BoolOp):
            values = [self.condition(v) for v in node.values]
            conditions = tuple(v for v in values if v is not None)
            if len(conditions) != len(values):
                return None
            return replace(node, values=conditions, type=BOOLEAN)
        if isinstance(node, Compare):
            return self.compare(node)
        if isinstance(node, IfExp):
            test = self.condition(node.test)
            body, orelse = self.expr(node.body), self.expr(node.orelse)
            if test is None or body is None or orelse is None:
                return None
            rtype = join(body.type, orelse.type)
            if rtype is None or isinstance(rtype, DataType):
                self.report(m.OPERAND_TYPE, node.span, op="a if c else b", left=body.type,
                                 right=orelse.type)
                return None
            return replace(node, test=test, body=_cast(body, rtype),
                           orelse=_cast(orelse, rtype), type=rtype)
        if isinstance(node, Call):
            return self.call(node)
        if isinstance(node, Swizzle):
            return self.swizzle(node)
        if isinstance(node, Index):
            return self.index(node)
        raise AssertionError(f"unexpected node {node!r}")  # parse builds no other nodes

    def name(self, node: Name, allow_data: bool) -> Expr | None:
        var = self.body.scope.lookup(node.id)
        if var is not None:
            if var.type is UNTYPED:
                return None
            return replace(node, type=var.type, ref=var.ref)
        if node.id in self.body.data_args:
            dataset = self.body.data_args[node.id]
            return self.name(Name(dataset, node.span), allow_data)
        if node.id in self.params:
            return replace(node, type=self.params[node.id].type, ref="param")
        if node.id in self.datasets:
            if not allow_data:
                self.report(m.DATA_VALUE, node.span, name=node.id)
                return None
            return replace(node, type=BY_NAME[DATASET_TYPES[self.datasets[node.id].kind]],
                           ref="data")
        if node.id in PREDEFINED:
            return replace(node, type=PREDEFINED[node.id][0], ref="predefined")
        if node.id in self.module.poisoned:
            return None  # its own statement had the error, reported by parse
        if node.id in self.functions:
            self.report(m.UNSUPPORTED, node.span, what="a function used as a value",
                             notes=(f"call it: {node.id}(...)",))
            return None
        expired = self.body.scope.expired_info(node.id)
        if expired is not None:
            block, line = expired
            self.report(m.BLOCK_LOCAL, node.span, name=node.id, block=block, line=line,
                             notes=(f"a variable first assigned inside a block is local to it; "
                                    f"assign '{node.id}' before that block to use it here",))
            return None
        notes: tuple[str, ...] = ()
        if self.suggestions < MAX_SUGGESTIONS:
            self.suggestions += 1
            candidates = (self.body.scope.visible() | self.params.keys()
                          | self.datasets.keys() | PREDEFINED.keys())
            notes = _did_you_mean(node.id, candidates)
        self.report(m.UNDEFINED_NAME, node.span, name=node.id, notes=notes)
        return None

    def binop(self, node: BinOp) -> Expr | None:
        """Rule (1) of the operators: two comparable numbers, the result is the higher type."""
        left, right = node.left, node.right
        if left.type is UNTYPED or right.type is UNTYPED:
            return None
        for operand in (left, right):
            if not is_numeric(_type_of(operand)):
                self.report(m.NOT_NUMERIC, operand.span, op=node.op, got=operand.type)
                return None
        if not comparable(left.type, right.type):
            self.report(m.OPERAND_TYPE, node.span, op=node.op, left=left.type,
                             right=right.type, notes=_operand_hint(left.type, right.type))
            return None
        rtype = join(left.type, right.type)
        assert rtype is not None
        if node.op == "/":
            # (1a) true division: the operands are lifted to float first
            rtype = float_of(rtype)
        return replace(node, left=_cast(left, rtype), right=_cast(right, rtype), type=rtype)

    def compare(self, node: Compare) -> Expr | None:
        left, right = self.expr(node.left), self.expr(node.right)
        if left is None or right is None:
            return None
        if node.op in ("==", "!="):
            # (2) equality is an operator: comparable operands, one boolean result
            # (datasets never get here: `name` refuses them outside call arguments)
            if not comparable(left.type, right.type):
                self.report(m.OPERAND_TYPE, node.span, op=node.op, left=left.type,
                                 right=right.type, notes=_operand_hint(left.type, right.type))
                return None
            common = join(left.type, right.type)
            return replace(node, left=_cast(left, common), right=_cast(right, common),
                           type=BOOLEAN)
        # (3) ordering is a function of two floats; ints coerce, nothing else does
        if not (coerces(left.type, FLOAT) and coerces(right.type, FLOAT)):
            self.report(m.VECTOR_ORDER, node.span, op=node.op, left=left.type,
                             right=right.type, notes=(
                                 "compare components (v.x < 1) or lengths (length(v) < 1)",))
            return None
        if left.type == INT and right.type == INT:
            return replace(node, left=left, right=right, type=BOOLEAN)
        return replace(node, left=_cast(left, FLOAT), right=_cast(right, FLOAT), type=BOOLEAN)

    def swizzle(self, node: Swizzle) -> Expr | None:
        value = self.expr(node.value)
        if value is None:
            return None
        vtype = value.type
        if not isinstance(vtype, Vec):
            self.report(m.SWIZZLE_NOT_VECTOR, node.span,
                        ("a float has no components",) if vtype in (INT, FLOAT) else (),
                        components=node.components, got=vtype)
            return None
        letters = "xyzw" if node.components[0] in "xyzw" else "rgba"
        have = letters[: vtype.size]
        bad = [c for c in node.components if c not in have]
        if bad:
            self.report(m.SWIZZLE_NO_COMPONENT, node.span, got=vtype, letter=bad[0],
                        have=" ".join("." + c for c in have))
            return None
        n = len(node.components)
        rtype: Type = Scalar(vtype.elem) if n == 1 else Vec(vtype.elem, n)
        return replace(node, value=value, type=rtype)

    def index(self, node: Index) -> Expr | None:
        value = self.expr(node.value)
        if value is None:
            return None
        vtype = value.type
        if not isinstance(vtype, Vec):
            self.report(m.INDEX_NOT_VECTOR, node.span, got=vtype)
            return None
        i = node.index + vtype.size if node.index < 0 else node.index
        if not 0 <= i < vtype.size:
            self.report(m.INDEX_RANGE, node.span, index=node.index, got=vtype,
                        last=vtype.size - 1)
            return None
        return replace(node, value=value, index=i, type=Scalar(vtype.elem))

    # ------------------------------------------------------------------ calls

    def call(self, node: Call) -> Expr | None:
        name = node.func
        var = self.body.scope.lookup(name)
        if var is not None or name in self.params or name in self.datasets \
                or name in PREDEFINED or name in self.body.data_args:
            what = (f"{_article(var.type)} variable" if var is not None and var.type else
                    f"{_article(self.params[name].type)} parameter" if name in self.params else
                    "a dataset" if name in self.datasets or name in self.body.data_args else
                    "a predefined name" if name in PREDEFINED else "a variable")
            notes = ((f"the builtin '{name}' is hidden by this name; rename the {what[2:]}",)
                     if name in CALLABLE else ())
            self.report(m.NOT_CALLABLE, node.func_span, notes, name=name, what=what)
            for arg in node.args:
                self.expr(arg, allow_data=True)
            return None
        args = [self.expr(a, allow_data=True) for a in node.args]
        if any(a is None or a.type is UNTYPED for a in args):
            return None
        if name in self.functions:
            return self.user_call(node, self.functions[name], args)  # type: ignore[arg-type]
        builtin = BUILTINS.get(name)
        if builtin is None or name not in CALLABLE:
            self.suggestions += 1
            self.report(m.UNKNOWN_FUNCTION, node.func_span, name=name,
                        notes=_did_you_mean(name, CALLABLE | self.functions.keys())
                        if self.suggestions <= MAX_SUGGESTIONS else ())
            return None
        for i, a in enumerate(args):
            wanted = builtin.params[i][1] if i < builtin.arity else None
            if isinstance(a.type, DataType) and not isinstance(wanted, DataType):  # type: ignore[union-attr]
                self.report(m.DATA_VALUE, a.span, name=a.id)  # type: ignore[union-attr]
                return None
        if builtin.kind == "operator":
            return self.call_operator(node, builtin, args)  # type: ignore[arg-type]
        if builtin.kind == "elementwise":
            return self.call_elementwise(node, builtin, args)  # type: ignore[arg-type]
        if builtin.kind == "constructor":
            return self.call_constructor(node, builtin, args)  # type: ignore[arg-type]
        return self.call_function(node, builtin, args)  # type: ignore[arg-type]

    def check_arity(self, node: Call, name: str, args: list, want: int) -> bool:
        if len(args) != want:
            self.report(m.ARG_COUNT, node.span, func=name, want=_plural(want, "argument"),
                             got=len(args))
            return False
        return True

    def call_operator(self, node: Call, builtin: Builtin, args: list[Expr]) -> Expr | None:
        # `min`, `max` and `pow` are operators written as calls (docs/language.md)
        if not self.check_arity(node, builtin.name, args, 2):
            return None
        op = "**" if builtin.name == "pow" else builtin.name
        typed = self.binop(BinOp(op, args[0], args[1], node.span))
        if typed is None:
            return None
        assert isinstance(typed, BinOp)
        return replace(typed, op=builtin.name)

    def call_function(self, node: Call, builtin: Builtin, args: list[Expr]) -> Expr | None:
        # (4) one signature: each argument coerces to its parameter's type
        if not self.check_arity(node, builtin.name, args, builtin.arity):
            return None
        cast_args = []
        for i, (arg, (pname, want)) in enumerate(zip(args, builtin.params), 1):
            assert want is not None and arg.type is not UNTYPED
            if not coerces(arg.type, want):
                self.report(m.ARG_TYPE, arg.span, index=i, func=builtin.name,
                                 want=f"{want} ({pname})", got=arg.type,
                                 notes=_coerce_hint(arg.type, want))
                return None
            cast_args.append(_cast(arg, want))
        assert builtin.result is not None  # a function of one signature has its result
        return replace(node, args=tuple(cast_args), type=builtin.result)

    def call_elementwise(self, node: Call, builtin: Builtin, args: list[Expr]) -> Expr | None:
        # (5) elementwise: T is the join of the arguments lifted to float; T is float or floatN
        if not self.check_arity(node, builtin.name, args, builtin.arity):
            return None
        common: Type | None = None
        for i, arg in enumerate(args, 1):
            assert arg.type is not UNTYPED
            lifted = float_of(arg.type)
            if not (lifted == FLOAT or (isinstance(lifted, Vec) and lifted.elem == "float")):
                self.report(m.ARG_TYPE, arg.span, index=i, func=builtin.name,
                                 want="float or floatN", got=arg.type)
                return None
            joined = lifted if common is None else join(common, lifted)
            if joined is None:
                self.report(m.ARG_TYPE, arg.span, index=i, func=builtin.name,
                                 want=f"{common} like the arguments before it", got=arg.type)
                return None
            common = joined
        assert common is not None
        return replace(node, args=tuple(_cast(a, common) for a in args), type=common)

    def call_constructor(self, node: Call, builtin: Builtin, args: list[Expr]) -> Expr | None:
        # (6) constructors: a scalar from one scalar; a vector from one scalar (broadcast),
        # one vector of its size (conversion), or parts adding up to its size
        target = builtin.result
        assert isinstance(target, (Scalar, Vec))  # a constructor makes a scalar or a vector
        elem = element(target)
        for i, arg in enumerate(args, 1):
            ok = arg.type in (INT, FLOAT, BOOLEAN) if isinstance(target, Scalar) else \
                is_numeric(_type_of(arg))
            if not ok:
                want = "a number or a boolean" if isinstance(target, Scalar) else \
                    "numbers or vectors"
                self.report(m.ARG_TYPE, arg.span, index=i, func=builtin.name, want=want,
                                 got=arg.type)
                return None
        if isinstance(target, Scalar):
            if not self.check_arity(node, builtin.name, args, 1):
                return None
            return replace(node, args=tuple(args), type=target)
        total = sum(components(_type_of(a)) for a in args)
        if not ((len(args) == 1 and total in (1, target.size)) or total == target.size):
            self.report(m.ARG_COUNT, node.span, func=builtin.name, want=(
                f"1 or {target.size} components"), got=f"{total}")
            return None
        cast_args = []
        for arg in args:
            size = components(_type_of(arg))
            part = elem if size == 1 else Vec(elem.name, size)
            cast_args.append(_cast(arg, part))
        return replace(node, args=tuple(cast_args), type=target)

    def user_call(self, node: Call, fdef: FunctionDef, args: list[Expr]) -> Expr | None:
        if not self.check_arity(node, fdef.name, args, len(fdef.params)):
            return None
        if fdef.name in self.stack:
            chain = " -> ".join(self.stack[self.stack.index(fdef.name):] + [fdef.name])
            self.report(m.RECURSION, node.span, name=fdef.name, chain=chain)
            return None
        if len(self.stack) >= MAX_CALL_DEPTH:  # each call is inlined into its caller
            self.report(m.NESTING, node.span, what="function calls", limit=MAX_CALL_DEPTH,
                        notes=("a function calling a function calling ...: Taichi inlines "
                               "them all into one, and this chain is too long for it",))
            return None
        types = tuple(a.type for a in args)
        bound = tuple((p, a.id) for p, a in zip(fdef.params, args)  # type: ignore[union-attr]
                      if isinstance(a.type, DataType))
        key = f"{fdef.name}({', '.join(map(str, types))})" + "".join(
            f"[{p}={d}]" for p, d in bound)
        if key not in self.instance_results:
            self.calls.append(f"{key} called on line {node.span.line}")
            self.instance_results[key] = self.instantiate(key, fdef, types, bound)
            self.calls.pop()
        result = self.instance_results[key]
        if result is None:
            return None
        return replace(node, args=tuple(args), type=result, instance=key)

    def instantiate(self, key: str, fdef: FunctionDef, types: tuple[Type, ...],
                    bound: tuple[tuple[str, str], ...]) -> Type | None:
        outer = self.body
        scope = _Scope(f"function '{fdef.name}'", fdef.span.line, None)
        for pname, ptype in zip(fdef.params, types):
            if not isinstance(ptype, DataType):
                scope.vars[pname] = _Var(ptype, fdef.span.line, ref="arg")
        self.body = _Body(scope, function=fdef.name, data_args=dict(bound))
        self.stack.append(fdef.name)
        body = self.block(list(fdef.body))
        self.stack.pop()
        returns, saw_return = self.body.returns, self.body.saw_return
        self.body = outer
        if not returns and saw_return:
            return None  # every return had an error, already reported
        if not returns:
            self.report(m.NO_RETURN, fdef.span, name=fdef.name,
                             notes=("end it with 'return <value>'",))
            return None
        result: Type | None = returns[0][0]
        for rtype, span in returns[1:]:
            joined = join(result, rtype)  # type: ignore[arg-type]
            if joined is None:
                self.report(m.RESULT_FUNCTION_JOIN, span, name=fdef.name, first=result,
                            line=returns[0][1].line, got=rtype)
                return None
            result = joined
        assert result is not None
        self.instances[key] = FunctionInstance(
            key, fdef.name, fdef.params, types, bound, tuple(_cast_returns(body, result)), result)
        return result


# ---------------------------------------------------------------------- helpers


def _type_of(expr: Expr) -> Type:
    """The type of an expression inference has typed (every typed expression has one)."""
    assert expr.type is not UNTYPED, expr
    return expr.type


def _cast(expr: Expr, want: Type | None) -> Expr:
    """`expr` coerced to `want`, as an explicit node (int literals fold to float literals)."""
    if want is None or expr.type == want:
        return expr
    if isinstance(expr, Const) and expr.type == INT and want == FLOAT:
        return Const(float(expr.value), expr.span, FLOAT)
    return Cast(expr, expr.span, want)


def _cast_returns(stmts: tuple[Stmt, ...] | list[Stmt], result: Type) -> list[Stmt]:
    out: list[Stmt] = []
    for s in stmts:
        if isinstance(s, Return):
            s = Return(_cast(s.value, result), s.span)
        elif isinstance(s, If):
            s = replace(s, body=tuple(_cast_returns(s.body, result)),
                        orelse=tuple(_cast_returns(s.orelse, result)))
        elif isinstance(s, (ForLinspace, ForRange, While)):
            s = replace(s, body=tuple(_cast_returns(s.body, result)))
        out.append(s)
    return out


def _target_name(target: Expr) -> Name:
    while isinstance(target, (Swizzle, Index)):
        target = target.value
    assert isinstance(target, Name), target  # the parser accepts only these targets
    return target


def _target_text(target: Expr) -> str:
    if isinstance(target, Swizzle):
        return f"{_target_text(target.value)}.{target.components}"
    if isinstance(target, Index):
        return f"{_target_text(target.value)}[{target.index}]"
    assert isinstance(target, Name)
    return target.id


def _article(t: Type | None) -> str:
    """'a float', 'an int3'."""
    return f"{'an' if str(t)[0] in 'aeiou' else 'a'} {t}"


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _did_you_mean(name: str, candidates: set[str] | frozenset[str]) -> tuple[str, ...]:
    # a ratio of 0.7 needs lengths within a factor of 1.9; the filter and the cap keep a
    # file of thousands of names from comparing each mistake with all of them (the 300
    # nearest in length: `sorted(...)[:300]`, without sorting them all: a file of 10,000
    # names and 100 mistakes took 2.7 s of sorting)
    n, lo, hi = len(name), 0.5 * len(name), 2 * len(name)
    near = heapq.nsmallest(300, ((abs(len(c) - n), c) for c in candidates
                                 if lo <= len(c) <= hi))
    close = difflib.get_close_matches(name, [c for _, c in near], n=1, cutoff=0.7)
    return (f"did you mean '{close[0]}'?",) if close else ()


def _condition_hint(node: Expr, got: Type | None) -> tuple[str, ...]:
    name = node.id if isinstance(node, Name) else ("x" if got in (INT, FLOAT) else "v")
    if got in (INT, FLOAT):
        return (f"Shadie has no truthiness: write the test out, e.g. '{name} != 0'",)
    if isinstance(got, Vec):
        return (f"write the test out, e.g. '{name} != {got}(0)'",)
    return ()


def _assign_hint(got: Type | None, want: Type | None) -> tuple[str, ...]:
    if got == FLOAT and want == INT:
        return ("use int(...) to truncate, or make the variable a float from its first "
                "assignment (0.0 instead of 0)",)
    if isinstance(got, Vec) and want in (INT, FLOAT):
        return ("a variable keeps the type of its first assignment; start it as "
                f"{got}(0) or assign a component such as .x",)
    return ()


def _operand_hint(left: Type, right: Type) -> tuple[str, ...]:
    if isinstance(left, Vec) and isinstance(right, Vec) and left.size != right.size:
        return ("vectors of different sizes do not mix; use a swizzle such as .xyz",)
    if BOOLEAN in (left, right):
        return ("booleans are not numbers; use float(b) to make one a number",)
    if {INT, FLOAT} & {left, right} or any(isinstance(t, Vec) for t in (left, right)):
        return ("an int vector and a float do not mix: write float3(v) to make it a float "
                "vector first",)
    return ()


def _coerce_hint(got: Type | None, want: Type) -> tuple[str, ...]:
    if isinstance(got, Vec) and isinstance(want, Vec) and got.size != want.size:
        return (f"use a swizzle or a constructor to make a {want}",)
    if got == FLOAT and want == INT:
        return ("use int(...) to truncate a float",)
    return ()


def _result_hint(rtype: Type) -> tuple[str, ...]:
    if rtype == BOOLEAN:
        return ("return a number instead: 1.0 if c else 0.0",)
    if isinstance(rtype, Vec) and rtype.size == 2:
        return ("return float3(v, 0.0) to show two components as red and green",)
    return ()

