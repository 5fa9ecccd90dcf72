"""Parse: shader source -> Shadie `Module` (our own frozen nodes) or diagnostics.

Steps:
1. `ast.parse` the source; a Python syntax error becomes one `syntax`
   diagnostic (with a hint when a line looks like the broken-off continuation
   of the line before, as typeset listings produce).
2. Split the top level into declarations (`name = data3d(...)`,
   `name = float_param(...)`, ...), user functions (`def`) and the body.
3. Convert declarations: literal arguments only, options checked, parameter
   ranges widened (with the `param-range` warning), keys checked.
4. Convert the body and the functions through a whitelist: every Python
   construct outside docs/language.md is an `unsupported` error naming it. A statement
   with an error is dropped and conversion goes on, so one run reports every
   mistake it can.

Spans are converted from the AST's UTF-8 byte offsets to character columns
here, once. This module knows nothing of types beyond what declarations need.
"""

from __future__ import annotations

import ast
import contextlib
import math
import re
import warnings
from typing import Protocol

from . import messages as m
from .builtins import (
    CALLABLE,
    DATASET_KINDS,
    PARAM_KINDS,
    PREDEFINED,
)
from .declarations import Declarations, declaration_kind
from .diagnostics import Sink
from .literals import EXACT_BITS, INT_MAX, INT_MIN, fits_float32, int_text, short
from .nodes import (
    Assign,
    AugAssign,
    BinOp,
    BoolOp,
    Break,
    Call,
    Compare,
    Const,
    Continue,
    DatasetDecl,
    Expr,
    ExprStmt,
    ForLinspace,
    ForRange,
    FunctionDef,
    If,
    IfExp,
    Index,
    Module,
    Name,
    ParamDecl,
    Pass,
    Return,
    Span,
    Stmt,
    Swizzle,
    UnaryOp,
    While,
)

#: deepest expression nesting accepted; every later pass recurses over expressions
MAX_DEPTH = 200
#: blocks (if, for, while) inside one another, loops inside one another, and `elif` in one
#: chain: the generated module nests up to two Python loops per loop (Python compiles 20
#: at most) and a few blocks per block (it parses 100 levels of indentation), and every
#: pass recurses over blocks
MAX_BLOCK_DEPTH, MAX_LOOP_DEPTH, MAX_ELIFS = 24, 8, 100
#: operators on int literals that `_folded_int` evaluates exactly (`//` and `%` keep their
#: documented wrap-around: `-2147483648 // -1`)
_FOLDED_OPS = ("+", "-", "*", "**")

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.FloorDiv: "//",
           ast.Mod: "%", ast.Pow: "**"}
_BITOPS = {ast.BitOr: "|", ast.BitAnd: "&", ast.BitXor: "^", ast.LShift: "<<",
           ast.RShift: ">>", ast.MatMult: "@"}
_CMPOPS = {ast.Eq: "==", ast.NotEq: "!=", ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">",
           ast.GtE: ">="}
_SWIZZLE_SETS = ("xyzw", "rgba")


class _Located(Protocol):
    """A Python AST node with a position: statements, expressions, arguments, keywords."""

    lineno: int
    col_offset: int
    end_lineno: int | None
    end_col_offset: int | None

#: names a user function may not take besides the builtins: the loop forms and declarations
RESERVED_CALLS = frozenset(("linspace", "range") + DATASET_KINDS + PARAM_KINDS)
_CONTINUATION = re.compile(r"^(\*\*|//|[-+*/%@]|and\b|or\b|if\b|else\b|\.)")

# What to call the Python constructs the language leaves out, for `unsupported`.
_CONSTRUCT_NAMES: dict[type, str] = {
    ast.Import: "'import'", ast.ImportFrom: "'import'", ast.ClassDef: "a class definition",
    ast.With: "a 'with' statement", ast.AsyncWith: "'async with'", ast.Try: "'try'",
    ast.Raise: "'raise'", ast.Assert: "'assert'", ast.Global: "'global'",
    ast.Nonlocal: "'nonlocal'", ast.Delete: "'del'", ast.AsyncFunctionDef: "'async def'",
    ast.AsyncFor: "'async for'", ast.Lambda: "'lambda'", ast.ListComp: "a list comprehension",
    ast.SetComp: "a set comprehension", ast.DictComp: "a dict comprehension",
    ast.GeneratorExp: "a generator expression", ast.Starred: "a starred expression",
    ast.NamedExpr: "the walrus operator ':='", ast.Await: "'await'", ast.Yield: "'yield'",
    ast.YieldFrom: "'yield from'", ast.JoinedStr: "an f-string", ast.FormattedValue: "an f-string",
    ast.List: "a list", ast.Tuple: "a tuple", ast.Dict: "a dict", ast.Set: "a set",
    ast.Slice: "a slice", ast.AnnAssign: "an annotated assignment",
}
if hasattr(ast, "Match"):
    _CONSTRUCT_NAMES[ast.Match] = "'match'"
if hasattr(ast, "TryStar"):
    _CONSTRUCT_NAMES[ast.TryStar] = "'try'"
if hasattr(ast, "TypeAlias"):
    _CONSTRUCT_NAMES[ast.TypeAlias] = "a type alias"


def parse(source: str, path: str, sink: Sink) -> Module | None:
    """Parse shader `source` (read from `path`); None if Python cannot parse it."""
    try:
        source.encode("utf-8")
    except UnicodeEncodeError as err:  # a str from Python with a lone surrogate: not text
        line = source.count("\n", 0, err.start) + 1
        col = err.start - (source.rfind("\n", 0, err.start) + 1) + 1
        sink.report(m.NOT_A_CHARACTER, Span(path, line, col, line, col + 1),
                    char=source[err.start])
        return None
    nul = source.find("\x00")
    if nul >= 0:  # Python stops with no position; say where it is
        line = source.count("\n", 0, nul) + 1
        col = nul - (source.rfind("\n", 0, nul) + 1) + 1
        sink.report(m.NUL_CHARACTER, Span(path, line, col, line, col + 1),
                    ("a shader is text: remove the NUL, or save the file as UTF-8 text",))
        return None
    try:
        with warnings.catch_warnings():
            # Python's own SyntaxWarnings (`1if`, '\c' in a path) are not the user's concern
            warnings.simplefilter("ignore")
            tree = ast.parse(source, filename=path)
    except (RecursionError, MemoryError):  # Python's parser gives up on deep nesting
        sink.report(m.TOO_DEEP, Span(path, 1, 1, 1, 2), limit=MAX_DEPTH)
        return None
    except SyntaxError as err:
        _report_syntax_error(err, source, path, sink)
        return None
    except ValueError as err:  # a NUL byte, on Pythons that do not call it a SyntaxError
        sink.report(m.SYNTAX, Span(path, 1, 1, 1, 2), message=str(err))
        return None
    return _Converter(source, path, sink).module(tree)


def _report_syntax_error(err: SyntaxError, source: str, path: str, sink: Sink) -> None:
    lines = _split_lines(source)
    line = err.lineno or 1
    text = lines[line - 1] if 1 <= line <= len(lines) else ""
    col = err.offset or 1
    stripped = text.lstrip()
    indent = len(text) - len(stripped)
    if isinstance(err, IndentationError) or col <= indent:
        col = indent + 1
    end_offset = err.end_offset
    end_col = len(text.rstrip()) + 1 if end_offset is None or end_offset in (-1, 0) or \
        (err.end_lineno or line) != line else max(end_offset, col + 1)
    if isinstance(err, IndentationError):
        end_col = len(text.rstrip()) + 1
    notes = []
    previous = next((n for n in range(line - 1, 0, -1) if lines[n - 1].strip()), None)
    if (previous is not None and _CONTINUATION.match(stripped)
            and not lines[previous - 1].rstrip().endswith(":")):
        notes.append(
            f"this line looks like the rest of the expression on line {previous}: join the "
            "two lines, or wrap the whole expression in parentheses so it may span lines")
    message = err.msg.replace("(<unknown>, line", "(line")
    span = Span(path, line, col, line, max(end_col, col + 1))
    sink.report(m.SYNTAX, span, notes, message=message)


def _split_lines(source: str) -> list[str]:
    return re.split(r"\r\n|\r|\n", source)


def _folded_int(op: str, left: Expr, right: Expr) -> int | float | None:
    """The exact value of `left op right` when both are int literals (or such arithmetic),
    None otherwise; a power too large to compute is infinity of its sign."""
    if op not in _FOLDED_OPS:
        return None
    a, b = _int_value(left), _int_value(right)
    if a is None or b is None:
        return None
    if op == "+":
        return a + b
    if op == "-":
        return a - b
    if op == "*":
        return a * b
    if b < 0:  # truncated towards zero (docs/language.md): 0, or +-1 for a base of +-1
        return (-1 if a == -1 and b % 2 else 1) if abs(a) == 1 else 0
    if abs(a) <= 1 or b * a.bit_length() <= EXACT_BITS:
        return a ** b
    return math.inf if a > 0 or b % 2 == 0 else -math.inf


def _int_value(node: Expr) -> int | None:
    """The value of an int literal, or of arithmetic on them that `_folded_int` checked."""
    if isinstance(node, Const) and type(node.value) is int:
        return node.value
    if isinstance(node, UnaryOp) and node.op in ("-", "+"):
        value = _int_value(node.operand)
        return None if value is None else (-value if node.op == "-" else value)
    if isinstance(node, BinOp):
        folded = _folded_int(node.op, node.left, node.right)
        return folded if isinstance(folded, int) else None
    return None


class _Converter(Declarations):
    """Python AST -> Shadie nodes for one file, reporting into `sink`."""

    def __init__(self, source: str, path: str, sink: Sink):
        self.source = source
        self.path = path
        self.sink = sink
        self.line_bytes = [line.encode("utf-8") for line in _split_lines(source)]
        #: per non-ASCII line, the character column of each byte offset (built when needed:
        #: decoding the line's prefix for every span is quadratic on a 100 kB line)
        self.char_cols: dict[int, list[int]] = {}
        self.names: dict[str, int] = {}  # declared or def'd name -> line
        self.keys: dict[str, str] = {}  # parameter key -> parameter name
        self.function_depth = 0
        self.depth = 0  # nesting of the expression being converted
        self.too_deep_reported = False
        #: nesting of the block being converted: blocks, loops, elif branches
        self.block_depth = self.loop_depth = self.elif_depth = 0
        self.nesting_reported = False
        #: names whose assignment or declaration was dropped for an error: their later
        #: uses stay silent instead of adding an `undefined-name` to the real mistake
        self.poisoned: set[str] = set()

    # ------------------------------------------------------------------ spans

    def _char_col(self, line: int, byte_col: int) -> int:
        if not 1 <= line <= len(self.line_bytes):
            return byte_col + 1
        data = self.line_bytes[line - 1]
        if data.isascii():
            return min(byte_col, len(data)) + 1
        cols = self.char_cols.get(line)
        if cols is None:
            cols = []
            for i, char in enumerate(data.decode("utf-8", "replace")):
                cols.extend([i] * len(char.encode("utf-8")))
            cols.append(len(cols) and cols[-1] + 1)
            self.char_cols[line] = cols
        return cols[min(byte_col, len(cols) - 1)] + 1

    def span(self, node: _Located) -> Span:
        line = node.lineno
        end_line = node.end_lineno or line
        col = self._char_col(line, node.col_offset)
        end_col = self._char_col(end_line, node.end_col_offset or node.col_offset)
        return Span(self.path, line, col, end_line, end_col)

    def head_span(self, node: ast.stmt) -> Span:
        """A compound statement's first line only (`for t in ...:`), for readable carets."""
        span = self.span(node)
        if span.end_line == span.line:
            return span
        text = self.line_bytes[span.line - 1].decode("utf-8", "replace").rstrip()
        return Span(self.path, span.line, span.col, span.line, len(text) + 1)

    def segment(self, node: _Located) -> str:
        """The source text of `node` (its first line), shortened for a message."""
        line, end_line = node.lineno, node.end_lineno or node.lineno
        if not 1 <= line <= len(self.line_bytes):
            return "?"
        data = self.line_bytes[line - 1]
        end = node.end_col_offset if end_line == line else len(data)
        return short(data[node.col_offset:end].decode("utf-8", "replace"))

    # ------------------------------------------------------------------ errors

    def unsupported(self, node: _Located, what: str | None = None,
                    notes: tuple[str, ...] = ()) -> None:
        if what is None:
            what = _CONSTRUCT_NAMES.get(type(node), f"'{type(node).__name__}'")
        self.sink.report(m.UNSUPPORTED, self.span(node), notes, what=what)

    # ------------------------------------------------------------------ top level

    def module(self, tree: ast.Module) -> Module:
        datasets: list[DatasetDecl] = []
        params: list[ParamDecl] = []
        functions: list[FunctionDef] = []
        body: list[Stmt] = []
        for node in tree.body:
            kind = declaration_kind(node)
            if kind is not None and isinstance(node, ast.Assign):
                decl = self.declaration(node, kind)
                if decl is None:
                    self.poisoned.update(t.id for t in node.targets if isinstance(t, ast.Name))
                if isinstance(decl, DatasetDecl):
                    datasets.append(decl)
                elif isinstance(decl, ParamDecl):
                    params.append(decl)
            elif isinstance(node, ast.FunctionDef):
                function = self.function(node)
                if function is not None:
                    functions.append(function)
            else:
                body.extend(self.statements([node]))
        return Module(self.path, self.source, tuple(datasets), tuple(params), tuple(functions),
                      tuple(body), frozenset(self.poisoned))

    def _claim_name(self, name: str, node: _Located, kind: str) -> bool:
        if name in PREDEFINED:
            self.sink.report(m.BUILTIN_NAME, self.span(node), name=name, kind=kind,
                             what=f"the predefined name {name} ({PREDEFINED[name][1]})")
            self.poisoned.add(name)
            return False
        if kind == "function" and (name in CALLABLE or name in RESERVED_CALLS):
            self.sink.report(m.BUILTIN_NAME, self.span(node), name=name, kind=kind,
                             what="a builtin function")
            return False
        if name in self.names:
            self.sink.report(m.DUPLICATE, self.span(node), name=name, line=self.names[name])
            return False
        self.names[name] = node.lineno
        return True

    def function(self, node: ast.FunctionDef) -> FunctionDef | None:
        for decorator in node.decorator_list:
            self.unsupported(decorator, "a decorator")
        args = node.args
        for extra, what in ((args.vararg, "*args"), (args.kwarg, "**kwargs")):
            if extra is not None:
                self.unsupported(extra, what)
        for arg in args.posonlyargs + args.kwonlyargs:
            self.unsupported(arg, "a positional-only or keyword-only parameter")
        for default in args.defaults + [d for d in args.kw_defaults if d is not None]:
            self.unsupported(default, "a default parameter value")
        for arg in args.args:
            if arg.annotation is not None:
                self.unsupported(arg.annotation, "a type annotation")
        if node.returns is not None:
            self.unsupported(node.returns, "a return type annotation")
        if getattr(node, "type_params", None):
            self.unsupported(node, "a generic function")
        names = [a.arg for a in args.args]
        for i, name in enumerate(names):
            if name in names[:i]:
                self.sink.report(m.DUPLICATE, self.span(args.args[i]), name=name,
                                 line=node.lineno)
        claimed = self._claim_name(node.name, node, "function")
        self.function_depth += 1
        body = self.statements(node.body)
        self.function_depth -= 1
        if not claimed:
            return None
        # A function with errors in its head is still returned (they are reported, so the
        # compile fails), so its calls are checked instead of reported as unknown.
        return FunctionDef(node.name, tuple(names), tuple(body), self.head_span(node))

    # ------------------------------------------------------------------ statements

    def statements(self, nodes: list[ast.stmt]) -> list[Stmt]:
        out: list[Stmt] = []
        for node in nodes:
            stmt = self.statement(node)
            if stmt is not None:
                out.append(stmt)
        return out

    @contextlib.contextmanager
    def deeper(self, loop: bool = False, elif_: bool = False):
        """Convert a block one level deeper (an `elif` branch is no deeper, but counts)."""
        depths = (self.block_depth, self.loop_depth, self.elif_depth)
        if elif_:
            self.elif_depth += 1
        else:
            self.block_depth += 1
            self.loop_depth += loop
        try:
            yield
        finally:
            self.block_depth, self.loop_depth, self.elif_depth = depths

    def may_nest(self, node: ast.stmt) -> bool:
        """Whether compound statement `node` is within the nesting limits here (reported
        once per file when not)."""
        if self.elif_depth > MAX_ELIFS:
            what, limit = "elif branches", MAX_ELIFS
        elif self.block_depth >= MAX_BLOCK_DEPTH:
            what, limit = "blocks (if, for, while)", MAX_BLOCK_DEPTH
        elif isinstance(node, (ast.For, ast.While)) and self.loop_depth >= MAX_LOOP_DEPTH:
            what, limit = "loops", MAX_LOOP_DEPTH
        else:
            return True
        if not self.nesting_reported:
            self.nesting_reported = True
            self.sink.report(m.NESTING, self.head_span(node), what=what, limit=limit, notes=(
                "move the inner part into a function: each function counts on its own",))
        return False

    def statement(self, node: ast.stmt) -> Stmt | None:
        span = self.span(node)
        if isinstance(node, (ast.If, ast.For, ast.While)) and not self.may_nest(node):
            return None
        if isinstance(node, ast.Assign):
            return self.assignment(node, span)
        if isinstance(node, ast.AugAssign):
            op = _BINOPS.get(type(node.op))
            if op is None:
                self.unsupported(node, f"the operator '{_BITOPS[type(node.op)]}='")
                return None
            target = self.target(node.target)
            value = self.expr(node.value)
            if target is None or value is None:
                return None
            return AugAssign(target, op, value, span)
        if isinstance(node, ast.If):
            test = self.expr(node.test)
            with self.deeper():
                body = self.statements(node.body)
            # `elif` is an If alone in `orelse`, at the column of its `if`
            elif_ = (len(node.orelse) == 1 and isinstance(node.orelse[0], ast.If)
                     and node.orelse[0].col_offset == node.col_offset)
            with self.deeper(elif_=elif_):
                orelse = self.statements(node.orelse)
            if test is None:
                return None
            return If(test, tuple(body), tuple(orelse), self.head_span(node))
        if isinstance(node, ast.For):
            with self.deeper(loop=True):
                return self.for_loop(node)
        if isinstance(node, ast.While):
            if node.orelse:
                self.unsupported(node.orelse[0], "'else' after a loop")
            test = self.expr(node.test)
            with self.deeper(loop=True):
                body = self.statements(node.body)
            if test is None:
                return None
            return While(test, tuple(body), self.head_span(node))
        if isinstance(node, ast.Break):
            return Break(span)
        if isinstance(node, ast.Continue):
            return Continue(span)
        if isinstance(node, ast.Pass):
            return Pass(span)
        if isinstance(node, ast.Return):
            if node.value is None:
                self.sink.report(m.RETURN_VALUE, span,
                                 notes=("write 'return 0' (or the value to show)",))
                return None
            value = self.expr(node.value)
            return Return(value, span) if value is not None else None
        if isinstance(node, ast.Expr):
            if isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
                self.unsupported(node, "a string", notes=(
                    "strings are only allowed as arguments of declarations; "
                    "write notes as # comments",))
                return None
            value = self.expr(node.value)
            return ExprStmt(value, span) if value is not None else None
        if isinstance(node, ast.FunctionDef):
            if self.function_depth:
                self.unsupported(node, "a function inside a function",
                                 notes=("define every function at the top level",))
            else:
                self.unsupported(node, "a function inside a block",
                                 notes=("define every function at the top level",))
            return None
        self.unsupported(node)
        return None

    def assignment(self, node: ast.Assign, span: Span) -> Stmt | None:
        """`x = e` inside the shader's body or a function (declarations are refused
        there)."""
        kind = declaration_kind(node)
        if kind is not None:
            self.sink.report(m.DECL_PLACE, span, func=kind, what=(
                "dataset" if kind in DATASET_KINDS else "parameter"),
                notes=("declarations belong at the top level of the file, "
                       "outside any block or function",))
            self.poisoned.update(t.id for t in node.targets if isinstance(t, ast.Name))
            return None
        if len(node.targets) != 1:
            self.unsupported(node, "assigning to several targets at once")
            return None
        target = self.target(node.targets[0])
        if isinstance(node.targets[0], (ast.Tuple, ast.List)):
            return None  # `a, b = 1, 2`: one error is enough, not another for the tuple
        value = self.expr(node.value)
        if target is None or value is None:
            if isinstance(node.targets[0], ast.Name):
                self.poisoned.add(node.targets[0].id)
            return None
        return Assign(target, value, span)

    def for_loop(self, node: ast.For) -> Stmt | None:
        head = self.head_span(node)
        if node.orelse:
            self.unsupported(node.orelse[0], "'else' after a loop")
        if not isinstance(node.target, ast.Name):
            self.sink.report(m.LOOP_FORM_TARGET, self.span(node.target))
            self.statements(node.body)
            return None
        it = node.iter
        form = it.func.id if (isinstance(it, ast.Call) and isinstance(it.func, ast.Name)) else None
        if form not in ("linspace", "range"):
            self.sink.report(m.LOOP_FORM_ITERABLE, self.span(it),
                             ("march a ray with 'for t in linspace(0.0, 1.0, steps):'",))
            self.statements(node.body)
            return None
        assert isinstance(it, ast.Call)
        if it.keywords:
            self.sink.report(m.KEYWORD_ARG, self.span(it.keywords[0]), func=form)
        args = [self.expr(a) for a in it.args]
        want = "3 arguments (a, b, n)" if form == "linspace" else "1 to 3 arguments"
        if (form == "linspace" and len(args) != 3) or (form == "range" and not 1 <= len(args) <= 3):
            self.sink.report(m.ARG_COUNT, self.span(it), func=form, want=want,
                             got=len(args))
            args.append(None)
        var = Name(node.target.id, self.span(node.target))
        body = tuple(self.statements(node.body))
        if any(a is None for a in args) or it.keywords:
            return None
        if form == "linspace":
            return ForLinspace(var, args[0], args[1], args[2], body, head)  # type: ignore[arg-type]
        return ForRange(var, tuple(args), body, head)  # type: ignore[arg-type]

    def target(self, node: ast.expr) -> Name | Swizzle | Index | None:
        if isinstance(node, ast.Name):
            return Name(node.id, self.span(node))
        if isinstance(node, (ast.Attribute, ast.Subscript)) and isinstance(node.value, ast.Name):
            target = self.expr(node)
            assert target is None or isinstance(target, (Swizzle, Index))
            return target
        if isinstance(node, (ast.Tuple, ast.List)):
            self.unsupported(node, "assigning to several names at once",
                             notes=("write one assignment per line",))
            return None
        if isinstance(node, (ast.Attribute, ast.Subscript)):
            self.unsupported(node, "assigning to a part of an expression",
                             notes=("swizzle stores take a variable: 'c.xy = ...'",))
            return None
        self.unsupported(node, "assigning to " + _CONSTRUCT_NAMES.get(type(node), "this"))
        return None

    # ------------------------------------------------------------------ expressions

    def expr(self, node: ast.expr) -> Expr | None:
        """Convert one expression; None (after reporting) if it leaves the language."""
        self.depth += 1
        try:
            if self.depth > MAX_DEPTH:
                if not self.too_deep_reported:
                    self.sink.report(m.TOO_DEEP, self.span(node), limit=MAX_DEPTH)
                    self.too_deep_reported = True
                return None
            return self._expr(node)
        finally:
            self.depth -= 1
            if self.depth == 0:
                self.too_deep_reported = False

    def _expr(self, node: ast.expr) -> Expr | None:
        span = self.span(node)
        if isinstance(node, ast.Constant):
            return self.constant(node, span)
        if isinstance(node, ast.Name):
            return Name(node.id, span)
        if isinstance(node, ast.BinOp):
            op = _BINOPS.get(type(node.op))
            left, right = self.expr(node.left), self.expr(node.right)
            if op is None:
                self.unsupported(node, f"the operator '{_BITOPS[type(node.op)]}'")
                return None
            if left is None or right is None:
                return None
            folded = _folded_int(op, left, right)
            if folded is not None and not INT_MIN <= folded <= INT_MAX:
                self.sink.report(m.INT_OVERFLOW, span, notes=(
                    "ints are 32-bit in the kernels, so this would wrap around; write a "
                    "float literal (2.0 instead of 2) for a float",),
                    expr=short(self.segment(node)), value=int_text(folded))
                return None
            return BinOp(op, left, right, span)
        if isinstance(node, ast.UnaryOp):
            if (isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant)
                    and isinstance(node.operand.value, (int, float))
                    and not isinstance(node.operand.value, bool)):
                # a negative literal: folded first, so -2147483648 is in range
                value = -node.operand.value
                if isinstance(value, int) and not INT_MIN <= value <= INT_MAX:
                    self.sink.report(m.INT_RANGE, span, value=int_text(value))
                    return None
                if isinstance(value, float) and not fits_float32(value):
                    self.sink.report(m.FLOAT_RANGE, span, value=self.segment(node),
                                     notes=("for minus infinity write -1.0 / 0",))
                    return None
                return Const(value, span)
            operand = self.expr(node.operand)
            if isinstance(node.op, ast.Invert):
                self.unsupported(node, "the operator '~'", notes=("for a condition use 'not'",))
                return None
            if operand is None:
                return None
            op = {ast.USub: "-", ast.UAdd: "+", ast.Not: "not"}[type(node.op)]
            return UnaryOp(op, operand, span)
        if isinstance(node, ast.BoolOp):
            values = [self.expr(v) for v in node.values]
            if any(v is None for v in values):
                return None
            op = "and" if isinstance(node.op, ast.And) else "or"
            return BoolOp(op, tuple(values), span)  # type: ignore[arg-type]
        if isinstance(node, ast.Compare):
            return self.compare(node)
        if isinstance(node, ast.IfExp):
            test, body, orelse = self.expr(node.test), self.expr(node.body), self.expr(node.orelse)
            if test is None or body is None or orelse is None:
                return None
            return IfExp(test, body, orelse, span)
        if isinstance(node, ast.Call):
            return self.call(node)
        if isinstance(node, ast.Attribute):
            return self.swizzle(node, span)
        if isinstance(node, ast.Subscript):
            base = self.expr(node.value)
            index = node.slice
            literal = index.value if isinstance(index, ast.Constant) else None
            if (isinstance(index, ast.UnaryOp) and isinstance(index.op, ast.USub)
                    and isinstance(index.operand, ast.Constant)):
                literal = -index.operand.value if isinstance(index.operand.value, int) else None
            if not isinstance(literal, int) or isinstance(literal, bool):
                self.sink.report(m.INDEX_NOT_CONSTANT, self.span(index), (
                    "use a swizzle such as v.x, or an if/else over the components",))
                return None
            if base is None:
                return None
            return Index(base, literal, span)
        self.unsupported(node)
        return None

    def constant(self, node: ast.Constant, span: Span) -> Expr | None:
        """A literal: a bool, an int within int32, a float within float32."""
        value = node.value
        if isinstance(value, float) and not fits_float32(value):
            self.sink.report(m.FLOAT_RANGE, span, value=self.segment(node),
                             notes=("for infinity write 1.0 / 0",))
            return None
        if isinstance(value, bool) or isinstance(value, float):
            return Const(value, span)
        if isinstance(value, int):
            if not INT_MIN <= value <= INT_MAX:
                self.sink.report(m.INT_RANGE, span, value=int_text(value))
                return None
            return Const(value, span)
        if isinstance(value, str):
            self.unsupported(node, "a string", notes=(
                "strings are only allowed as arguments of declarations",))
        elif isinstance(value, complex):
            self.unsupported(node, "a complex number")
        elif value is None:
            self.unsupported(node, "None")
        elif value is Ellipsis:
            self.unsupported(node, "'...'")
        else:
            self.unsupported(node, "a bytes literal")
        return None

    def swizzle(self, node: ast.Attribute, span: Span) -> Expr | None:
        """`v.xyz`, `c.rgb`: the only attributes there are."""
        base = self.expr(node.value)
        attr = node.attr
        if not (1 <= len(attr) <= 4 and set(attr) <= set("xyzwrgba")):
            hint = (f"call '{attr}(...)' directly: Shadie has no modules"
                    if isinstance(node.value, ast.Name) and node.value.id in (
                        "math", "np", "numpy", "ti", "taichi", "scipy")
                    else "only swizzles are allowed: .x .y .z .w or .r .g .b .a, "
                         "one to four letters")
            self.unsupported(node, f"attribute access '.{attr}'", notes=(hint,))
            return None
        if not any(set(attr) <= set(letters) for letters in _SWIZZLE_SETS):
            self.sink.report(m.SWIZZLE_MIXED, span,
                             ("use one set per swizzle: '.xyz' or '.rgb'",), components=attr)
            return None
        if base is None:
            return None
        return Swizzle(base, attr, span)

    def compare(self, node: ast.Compare) -> Expr | None:
        operands = [self.expr(node.left)] + [self.expr(c) for c in node.comparators]
        ops = []
        for op in node.ops:
            if type(op) not in _CMPOPS:
                word = {ast.Is: "is", ast.IsNot: "is not", ast.In: "in",
                        ast.NotIn: "not in"}[type(op)]
                self.unsupported(node, f"the operator '{word}'",
                                 notes=("compare values with == or !=",))
                return None
            ops.append(_CMPOPS[type(op)])
        checked = [o for o in operands if o is not None]
        if len(checked) != len(operands):
            return None
        span = self.span(node)
        parts = [Compare(op, a, b, Span(span.file, a.span.line, a.span.col, b.span.end_line,
                                         b.span.end_col))
                 for op, a, b in zip(ops, checked, checked[1:])]
        if len(parts) == 1:
            return parts[0]
        return BoolOp("and", tuple(parts), span)

    def call(self, node: ast.Call) -> Expr | None:
        span = self.span(node)
        func = node.func
        if not isinstance(func, ast.Name):
            if isinstance(func, ast.Attribute):
                modules = ("math", "np", "numpy", "ti", "taichi", "scipy")
                hint = (f"call '{func.attr}(...)' directly: Shadie has no modules"
                        if isinstance(func.value, ast.Name) and func.value.id in modules
                        else "Shadie values have no methods; call a builtin function instead")
                self.unsupported(func, f"calling '.{func.attr}(...)'", notes=(hint,))
            else:
                self.unsupported(func, "calling the result of an expression")
            return None
        name = func.id
        if name in DATASET_KINDS or name in PARAM_KINDS:
            self.sink.report(m.DECL_PLACE, span, func=name, what=(
                "dataset" if name in DATASET_KINDS else "parameter"))
            return None
        if name in ("linspace", "range"):
            self.sink.report(m.LOOP_FORM_OUTSIDE, span, (f"write 'for t in {name}(...):'",),
                             name=name)
            return None
        ok = True
        for arg in node.args:
            if isinstance(arg, ast.Starred):
                self.unsupported(arg)
                ok = False
        if node.keywords:
            self.sink.report(m.KEYWORD_ARG, self.span(node.keywords[0]), func=name,
                             notes=("pass the arguments by position",))
            ok = False
        args = [self.expr(a) for a in node.args if not isinstance(a, ast.Starred)]
        if not ok or any(a is None for a in args):
            return None
        return Call(name, tuple(args), span, self.span(func))  # type: ignore[arg-type]
