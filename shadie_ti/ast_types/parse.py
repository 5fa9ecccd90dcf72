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
   construct outside SPEC 2 is an `unsupported` error naming it. A statement
   with an error is dropped and conversion goes on, so one run reports every
   mistake it can.

Spans are converted from the AST's UTF-8 byte offsets to character columns
here, once. This module knows nothing of types beyond what declarations need.
"""

from __future__ import annotations

import ast
import difflib
import re
import warnings

from . import messages as m
from .builtins import (
    CALLABLE,
    DATASET_KINDS,
    DATASET_OPTION_VALUES,
    DATASET_OPTIONS,
    PARAM_KINDS,
    PREDEFINED,
)
from .diagnostics import Sink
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
from .types import BOOLEAN, FLOAT, INT, Vec

INT_MIN, INT_MAX = -(2**31), 2**31 - 1
#: deepest expression nesting accepted; every later pass recurses over expressions
MAX_DEPTH = 200

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.FloorDiv: "//",
           ast.Mod: "%", ast.Pow: "**"}
_BITOPS = {ast.BitOr: "|", ast.BitAnd: "&", ast.BitXor: "^", ast.LShift: "<<",
           ast.RShift: ">>", ast.MatMult: "@"}
_CMPOPS = {ast.Eq: "==", ast.NotEq: "!=", ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">",
           ast.GtE: ">="}
_SWIZZLE_SETS = ("xyzw", "rgba")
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
        with warnings.catch_warnings():
            # Python's own SyntaxWarnings (`1if`, '\c' in a path) are not the user's concern
            warnings.simplefilter("ignore")
            tree = ast.parse(source, filename=path)
    except RecursionError:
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
    end_col = len(text.rstrip()) + 1 if err.end_offset in (None, -1, 0) or \
        (err.end_lineno or line) != line else max(err.end_offset, col + 1)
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


def _literal_text(value: object) -> str:
    return repr(value)


class _Converter:
    """Python AST -> Shadie nodes for one file, reporting into `sink`."""

    def __init__(self, source: str, path: str, sink: Sink):
        self.source = source
        self.path = path
        self.sink = sink
        self.line_bytes = [line.encode("utf-8") for line in _split_lines(source)]
        self.names: dict[str, int] = {}  # declared or def'd name -> line
        self.keys: dict[str, str] = {}  # parameter key -> parameter name
        self.function_depth = 0
        self.depth = 0  # nesting of the expression being converted
        self.too_deep_reported = False
        #: names whose assignment or declaration was dropped for an error: their later
        #: uses stay silent instead of adding an `undefined-name` to the real mistake
        self.poisoned: set[str] = set()

    # ------------------------------------------------------------------ spans

    def _char_col(self, line: int, byte_col: int) -> int:
        if 1 <= line <= len(self.line_bytes):
            return len(self.line_bytes[line - 1][:byte_col].decode("utf-8", "replace")) + 1
        return byte_col + 1

    def span(self, node: ast.AST) -> Span:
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

    # ------------------------------------------------------------------ errors

    def unsupported(self, node: ast.AST, what: str | None = None,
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
            kind = _declaration_kind(node)
            if kind is not None:
                decl = self.declaration(node, kind)  # type: ignore[arg-type]
                if decl is None:
                    self.poisoned.update(t.id for t in node.targets  # type: ignore[union-attr]
                                         if isinstance(t, ast.Name))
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

    def _claim_name(self, name: str, node: ast.AST, kind: str) -> bool:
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

    def declaration(self, node: ast.Assign, kind: str) -> DatasetDecl | ParamDecl | None:
        call = node.value
        assert isinstance(call, ast.Call)
        what = "dataset" if kind in DATASET_KINDS else "parameter"
        if len(node.targets) != 1 or not isinstance(node.targets[0], ast.Name):
            self.sink.report(m.DECL_PLACE, self.span(node), func=kind, what=what)
            return None
        name = node.targets[0].id
        args = [self.literal(a, kind) for a in call.args]
        kwargs = {k.arg: (self.literal(k.value, kind), k) for k in call.keywords
                  if k.arg is not None}
        for k in call.keywords:
            if k.arg is None:
                self.unsupported(k.value, "'**' unpacking")
                return None
        if any(isinstance(a, _Bad) for a in args) or any(
                isinstance(v, _Bad) for v, _ in kwargs.values()):
            return None
        if not self._claim_name(name, node.targets[0], what):
            return None
        if kind in DATASET_KINDS:
            return self.dataset(node, name, kind, args, kwargs)
        return self.parameter(node, name, kind, args, kwargs)

    def literal(self, node: ast.expr, func: str) -> object:
        value: object
        if isinstance(node, ast.Constant) and isinstance(node.value, (bool, int, float, str)):
            value = node.value
        elif (isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd))
              and isinstance(node.operand, ast.Constant)
              and isinstance(node.operand.value, (int, float))
              and not isinstance(node.operand.value, bool)):
            value = -node.operand.value if isinstance(node.op, ast.USub) else node.operand.value
        else:
            self.sink.report(m.DECL_ARGS, self.span(node), message=(
                f"arguments of {func} must be literals (numbers, strings, True or False)"),
                notes=("declarations are read before the shader runs, so they cannot "
                       "use names or expressions",))
            return _Bad()
        if isinstance(value, int) and not isinstance(value, bool) and not (
                INT_MIN <= value <= INT_MAX):
            self.sink.report(m.INT_RANGE, self.span(node), value=value)
            return _Bad()
        return value

    def dataset(self, node: ast.Assign, name: str, kind: str, args: list,
                kwargs: dict) -> DatasetDecl | None:
        call = node.value
        if len(args) != 1 or not isinstance(args[0], str):
            self.sink.report(m.DECL_ARGS, self.span(call), message=(
                f"{kind} takes one path string, as in {name} = {kind}('data/ct'), "
                "then keyword options"))
            return None
        options = []
        for key, (value, kw) in kwargs.items():
            if key not in DATASET_OPTIONS:
                close = difflib.get_close_matches(key, DATASET_OPTIONS, n=1)
                notes = [f"did you mean '{close[0]}'?"] if close else []
                notes.append("options: " + ", ".join(DATASET_OPTIONS))
                self.sink.report(m.DECL_OPTION, self.span(kw), notes,
                                 message=f"unknown option '{key}' for {kind}")
                continue
            want, _ = DATASET_OPTIONS[key]
            bad_bool = isinstance(value, bool) and want is not bool
            if bad_bool or not isinstance(value, want):
                wanted = {bool: "True or False", str: "a string"}.get(want, "a number")  # type: ignore[call-overload]
                self.sink.report(m.DECL_OPTION, self.span(kw.value),
                                 message=f"option '{key}' must be {wanted}, not {value!r}")
                continue
            allowed = DATASET_OPTION_VALUES.get(key)
            if allowed and value not in allowed:
                self.sink.report(m.DECL_OPTION, self.span(kw.value), message=(
                    f"option '{key}' must be one of {', '.join(map(repr, allowed))}, "
                    f"not {value!r}"))
                continue
            if key == "periodic" and kind != "data4d":
                self.sink.report(m.DECL_OPTION, self.span(kw),
                                 message=f"option 'periodic' applies to data4d only, not {kind}")
                continue
            if key == "prefilter" and kind not in ("data3d", "data4d"):
                self.sink.report(m.DECL_OPTION, self.span(kw), message=(
                    f"option 'prefilter' applies to data3d and data4d only, not {kind}"))
                continue
            options.append((key, value))
        return DatasetDecl(name, kind, args[0], tuple(options), self.span(node))

    def parameter(self, node: ast.Assign, name: str, kind: str, args: list,
                  kwargs: dict) -> ParamDecl | None:
        call = node.value
        size = {"float2_param": 2, "float3_param": 3, "float4_param": 4}.get(kind, 1)
        if kind == "bool_param":
            names = ["default", "key"]
        elif size > 1:
            names = ["xyzw"[i] for i in range(size)]
        else:
            names = ["default", "min", "max", "key"]
        allowed_kw = (["default", "key"] if kind == "bool_param" else
                      ["min", "max", "key"] if size > 1 else names)
        values: dict[str, object] = {}
        if len(args) > len(names):
            self.sink.report(m.DECL_ARGS, self.span(call), message=(
                f"{kind} takes at most {len(names)} arguments ({', '.join(names)}), "
                f"got {len(args)}"))
            return None
        values.update(zip(names, args))
        for key, (value, kw) in kwargs.items():
            if key not in allowed_kw or key in values:
                why = "given twice" if key in values else "not an option"
                self.sink.report(m.DECL_ARGS, self.span(kw), message=(
                    f"'{key}' is {why} of {kind} (it takes {', '.join(names)}"
                    + (", min=, max=, key=" if size > 1 else "") + ")"))
                return None
            values[key] = value
        numbers = names[:size] if size > 1 else ["default"]
        missing = [n for n in numbers if n not in values]
        if missing:
            self.sink.report(m.DECL_ARGS, self.span(call), message=(
                f"{kind} needs {' and '.join(missing)}"))
            return None
        key = values.get("key")
        if key is not None and not (isinstance(key, str) and len(key) == 1):
            self.sink.report(m.DECL_KEY, self.span(call), message=(
                f"the key of '{name}' must be one character, as in 'T', not {key!r}"))
            return None
        if isinstance(key, str) and key in self.keys:
            self.sink.report(m.DECL_KEY, self.span(call), message=(
                f"key '{key}' is already used by parameter '{self.keys[key]}'"))
            return None
        # Every value must be of the parameter's kind.
        if kind == "bool_param":
            if not isinstance(values["default"], bool):
                self.sink.report(m.DECL_ARGS, self.span(call), message=(
                    f"bool_param's default must be True or False, not {values['default']!r}"))
                return None
            if key:
                self.keys[key] = name
            return ParamDecl(name, kind, values["default"], None, None, key, self.span(node),
                             BOOLEAN)  # type: ignore[arg-type]
        want_int = kind == "int_param"
        for field in numbers + ["min", "max"]:
            if field not in values:
                continue
            value = values[field]
            ok = (isinstance(value, int) if want_int else isinstance(value, (int, float))) \
                and not isinstance(value, bool)
            if not ok:
                want = "an int" if want_int else "a number"
                self.sink.report(m.DECL_ARGS, self.span(call), message=(
                    f"{field} of {kind} must be {want}, not {value!r}"))
                return None
        components = [values[n] for n in numbers]
        lo, hi = values.get("min"), values.get("max")
        if lo is None or hi is None:
            # No range given: a slider around the default (documented in docs/language.md).
            lo = min(0, 2 * min(components)) if lo is None else lo  # type: ignore[type-var]
            hi = max(1, 2 * max(components)) if hi is None else hi  # type: ignore[type-var]
        widened_lo = min([lo, hi] + components)  # type: ignore[type-var]
        widened_hi = max([lo, hi] + components)  # type: ignore[type-var]
        if (widened_lo, widened_hi) != (lo, hi):
            self.sink.report(m.PARAM_RANGE, self.span(call), func=kind,
                             lo=_literal_text(widened_lo), hi=_literal_text(widened_hi),
                             notes=(f"the default lies outside [min, max] = "
                                    f"[{_literal_text(lo)}, {_literal_text(hi)}]"
                                    if lo <= hi else  # type: ignore[operator]
                                    "min is greater than max",))
        if key:
            self.keys[key] = name
        default = tuple(float(c) for c in components) if size > 1 else components[0]
        ptype = INT if want_int else (FLOAT if size == 1 else Vec("float", size))
        return ParamDecl(name, kind, default, widened_lo, widened_hi, key,  # type: ignore[arg-type]
                         self.span(node), ptype)

    # ------------------------------------------------------------------ statements

    def statements(self, nodes: list[ast.stmt]) -> list[Stmt]:
        out: list[Stmt] = []
        for node in nodes:
            stmt = self.statement(node)
            if stmt is not None:
                out.append(stmt)
        return out

    def statement(self, node: ast.stmt) -> Stmt | None:
        span = self.span(node)
        if isinstance(node, ast.Assign):
            kind = _declaration_kind(node)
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
            body = self.statements(node.body)
            orelse = self.statements(node.orelse)
            if test is None:
                return None
            return If(test, tuple(body), tuple(orelse), self.head_span(node))
        if isinstance(node, ast.For):
            return self.for_loop(node)
        if isinstance(node, ast.While):
            if node.orelse:
                self.unsupported(node.orelse[0], "'else' after a loop")
            test = self.expr(node.test)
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

    def for_loop(self, node: ast.For) -> Stmt | None:
        head = self.head_span(node)
        if node.orelse:
            self.unsupported(node.orelse[0], "'else' after a loop")
        if not isinstance(node.target, ast.Name):
            self.sink.report(m.LOOP_FORM, self.span(node.target),
                             message="a for loop has one loop variable, as in 'for t in ...'")
            self.statements(node.body)
            return None
        it = node.iter
        form = it.func.id if (isinstance(it, ast.Call) and isinstance(it.func, ast.Name)) else None
        if form not in ("linspace", "range"):
            self.sink.report(m.LOOP_FORM, self.span(it), message=(
                "a for loop runs over linspace(a, b, n) or range(...)"),
                notes=("march a ray with 'for t in linspace(0.0, 1.0, steps):'",))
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
            return target  # type: ignore[return-value]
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
            value = node.value
            if isinstance(value, bool) or isinstance(value, float):
                return Const(value, span)
            if isinstance(value, int):
                if not INT_MIN <= value <= INT_MAX:
                    self.sink.report(m.INT_RANGE, span, value=value)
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
            return BinOp(op, left, right, span)
        if isinstance(node, ast.UnaryOp):
            if (isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant)
                    and type(node.operand.value) in (int, float)):
                # a negative literal: folded first, so -2147483648 is in range
                value = -node.operand.value
                if isinstance(value, int) and not INT_MIN <= value <= INT_MAX:
                    self.sink.report(m.INT_RANGE, span, value=value)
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
            value = self.expr(node.value)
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
                self.sink.report(m.SWIZZLE, span, message=(
                    f"'.{attr}' mixes the letter sets xyzw and rgba"),
                    notes=("use one set per swizzle: '.xyz' or '.rgb'",))
                return None
            if value is None:
                return None
            return Swizzle(value, attr, span)
        if isinstance(node, ast.Subscript):
            value = self.expr(node.value)
            index = node.slice
            literal = index.value if isinstance(index, ast.Constant) else None
            if (isinstance(index, ast.UnaryOp) and isinstance(index.op, ast.USub)
                    and isinstance(index.operand, ast.Constant)):
                literal = -index.operand.value if isinstance(index.operand.value, int) else None
            if not isinstance(literal, int) or isinstance(literal, bool):
                self.sink.report(m.INDEX, self.span(index), message=(
                    "a vector index must be a constant int, as in v[0]"),
                    notes=("use a swizzle such as v.x, or an if/else over the components",))
                return None
            if value is None:
                return None
            return Index(value, literal, span)
        self.unsupported(node)
        return None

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
        if any(o is None for o in operands):
            return None
        span = self.span(node)
        parts = [Compare(op, a, b, Span(span.file, a.span.line, a.span.col, b.span.end_line,
                                         b.span.end_col))  # type: ignore[union-attr]
                 for op, a, b in zip(ops, operands, operands[1:])]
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
            self.sink.report(m.LOOP_FORM, span, message=(
                f"{name}(...) may only be used as the range of a for loop"),
                notes=(f"write 'for t in {name}(...):'",))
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


class _Bad:
    """A declaration argument that was already reported."""


def _declaration_kind(node: ast.stmt) -> str | None:
    """The declaration function an `x = data3d(...)`-style statement calls, if any."""
    if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Call)
            and isinstance(node.value.func, ast.Name)
            and node.value.func.id in DATASET_KINDS + PARAM_KINDS):
        return node.value.func.id
    return None
