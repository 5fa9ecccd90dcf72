"""Shadie's own syntax tree: frozen nodes, each with a `span`.

`parse` builds these from Python's `ast`; `infer` returns copies with `type`
filled in and with every implicit coercion made an explicit `Cast` node, so
the code generator never has to decide a type. Nothing here imports Taichi.

Spans are 1-based lines and 1-based *character* columns (not UTF-8 bytes);
`end_col` is one past the last character, so `end_col - col` is the width.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .types import UNTYPED, Type


@dataclass(frozen=True, slots=True)
class Span:
    file: str
    line: int
    col: int
    end_line: int
    end_col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


# --------------------------------------------------------------------------- expressions


@dataclass(frozen=True, slots=True)
class Const:
    value: bool | int | float
    span: Span
    type: Type = UNTYPED


@dataclass(frozen=True, slots=True)
class Name:
    id: str
    span: Span
    type: Type = UNTYPED
    #: what the name refers to once inferred: 'var', 'arg', 'param', 'data', 'predefined'
    ref: str | None = None


@dataclass(frozen=True, slots=True)
class BinOp:
    """`+ - * / // % **` and the operators written as calls, `min max pow`."""

    op: str
    left: Expr
    right: Expr
    span: Span
    type: Type = UNTYPED


@dataclass(frozen=True, slots=True)
class UnaryOp:
    op: str  # '-', '+', 'not'
    operand: Expr
    span: Span
    type: Type = UNTYPED


@dataclass(frozen=True, slots=True)
class BoolOp:
    op: str  # 'and', 'or'
    values: tuple[Expr, ...]
    span: Span
    type: Type = UNTYPED


@dataclass(frozen=True, slots=True)
class Compare:
    """One comparison; `a < b < c` is parsed as `a < b and b < c`."""

    op: str  # '==', '!=', '<', '<=', '>', '>='
    left: Expr
    right: Expr
    span: Span
    type: Type = UNTYPED


@dataclass(frozen=True, slots=True)
class IfExp:
    test: Expr
    body: Expr
    orelse: Expr
    span: Span
    type: Type = UNTYPED


@dataclass(frozen=True, slots=True)
class Call:
    """A call of a builtin (function, elementwise, query, constructor) or a user function."""

    func: str
    args: tuple[Expr, ...]
    span: Span
    func_span: Span
    type: Type = UNTYPED
    #: for user functions, the key of the inferred instance in `TypedModule.instances`
    instance: str | None = None


@dataclass(frozen=True, slots=True)
class Swizzle:
    value: Expr
    components: str  # as written: 'xyz', 'rgb', 'x'
    span: Span
    type: Type = UNTYPED

    @property
    def indices(self) -> tuple[int, ...]:
        return tuple("xyzw".index(c) if c in "xyzw" else "rgba".index(c) for c in self.components)


@dataclass(frozen=True, slots=True)
class Index:
    value: Expr
    index: int
    span: Span
    type: Type = UNTYPED


@dataclass(frozen=True, slots=True)
class Cast:
    """An explicit coercion inserted by inference (int -> float, float -> float3, ...)."""

    value: Expr
    span: Span
    type: Type


Expr = Const | Name | BinOp | UnaryOp | BoolOp | Compare | IfExp | Call | Swizzle | Index | Cast
#: what may stand left of `=`: a name, or a swizzle / constant index of a name
Target = Name | Swizzle | Index


# --------------------------------------------------------------------------- statements


@dataclass(frozen=True, slots=True)
class Assign:
    target: Target
    value: Expr
    span: Span
    #: set by inference: True when this assignment introduces the variable
    declares: bool = False


@dataclass(frozen=True, slots=True)
class AugAssign:
    target: Target
    op: str
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class If:
    test: Expr
    body: tuple[Stmt, ...]
    orelse: tuple[Stmt, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class ForLinspace:
    """`for var in linspace(start, stop, count)`: an integer counter, floor(count) steps
    (docs/language.md)."""

    var: Name
    start: Expr
    stop: Expr
    count: Expr
    body: tuple[Stmt, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class ForRange:
    """`for var in range(stop)`, `range(start, stop)` or `range(start, stop, step)`."""

    var: Name
    args: tuple[Expr, ...]
    body: tuple[Stmt, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class While:
    test: Expr
    body: tuple[Stmt, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Break:
    span: Span


@dataclass(frozen=True, slots=True)
class Continue:
    span: Span


@dataclass(frozen=True, slots=True)
class Return:
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Pass:
    span: Span


@dataclass(frozen=True, slots=True)
class ExprStmt:
    value: Expr
    span: Span


Stmt = (Assign | AugAssign | If | ForLinspace | ForRange | While | Break | Continue | Return | Pass
        | ExprStmt)


# --------------------------------------------------------------------------- top level


@dataclass(frozen=True, slots=True)
class DatasetDecl:
    """`name = data3d('path', scale=..., ...)`."""

    name: str
    kind: str  # 'data1d', ..., 'data4d', 'data1d_rgba', 'data2d_rgba'
    path: str
    options: tuple[tuple[str, bool | int | float | str], ...]
    span: Span

    @property
    def option_dict(self) -> dict[str, bool | int | float | str]:
        return dict(self.options)


@dataclass(frozen=True, slots=True)
class ParamDecl:
    """`name = float_param(default, min, max, key)` and the other parameter forms.

    `default`, `min` and `max` are as the user wrote them, except that the range has
    already been widened to hold all three (docs/language.md). Vector defaults are tuples.
    """

    name: str
    kind: str  # 'float_param', 'int_param', 'bool_param', 'float2_param', ...
    default: bool | int | float | tuple[float, ...]
    min: float | int | None
    max: float | int | None
    key: str | None
    span: Span
    type: Type = UNTYPED


@dataclass(frozen=True, slots=True)
class FunctionDef:
    name: str
    params: tuple[str, ...]
    body: tuple[Stmt, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Module:
    """A parsed shader: declarations and functions separated from the body."""

    path: str
    source: str
    datasets: tuple[DatasetDecl, ...]
    params: tuple[ParamDecl, ...]
    functions: tuple[FunctionDef, ...]
    body: tuple[Stmt, ...]
    #: names whose defining statement had an error (reported by parse): uses stay silent
    poisoned: frozenset[str] = frozenset()


@dataclass(frozen=True, slots=True)
class FunctionInstance:
    """A user function inferred for one set of argument types (inlined per call site)."""

    key: str
    name: str
    params: tuple[str, ...]
    param_types: tuple[Type, ...]
    #: for data-typed parameters, the dataset each is bound to at this call site
    bound_data: tuple[tuple[str, str], ...]
    body: tuple[Stmt, ...]
    result: Type


@dataclass(frozen=True, slots=True)
class TypedModule:
    """What `infer` returns: the module with every expression typed."""

    module: Module
    body: tuple[Stmt, ...]
    result: Type
    instances: dict[str, FunctionInstance] = field(default_factory=dict)
    #: names of body variables and the type each was given by its first assignment
    variables: tuple[tuple[str, Type], ...] = ()


# walking the tree: the one place that knows which fields hold children ----------------


def children(e: Expr) -> list[Expr]:
    """The expressions directly inside `e`, in source order."""
    if isinstance(e, BinOp | Compare):
        return [e.left, e.right]
    if isinstance(e, UnaryOp):
        return [e.operand]
    if isinstance(e, BoolOp):
        return list(e.values)
    if isinstance(e, IfExp):
        return [e.test, e.body, e.orelse]
    if isinstance(e, Call):
        return list(e.args)
    if isinstance(e, Swizzle | Index | Cast):
        return [e.value]
    return []


def walk_expr(e: Expr):
    """`e` and every expression inside it, parents before children, in source order."""
    yield e
    for child in children(e):
        yield from walk_expr(child)


def walk_statements(body: tuple[Stmt, ...]):
    """Every statement of `body`, nested blocks included, in order."""
    for stmt in body:
        yield stmt
        if isinstance(stmt, If):
            yield from walk_statements(stmt.body)
            yield from walk_statements(stmt.orelse)
        elif isinstance(stmt, ForLinspace | ForRange | While):
            yield from walk_statements(stmt.body)
