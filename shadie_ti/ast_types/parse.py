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
import difflib
import math
import os
import re
import struct
import warnings
from typing import Protocol

from . import messages as m
from .builtins import (
    CALLABLE,
    DATASET_KINDS,
    DATASET_OPTION_VALUES,
    DATASET_OPTIONS,
    PARAM_KINDS,
    PREDEFINED,
    TF_PRESETS,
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
#: blocks (if, for, while) inside one another, loops inside one another, and `elif` in one
#: chain: the generated module nests up to two Python loops per loop (Python compiles 20
#: at most) and a few blocks per block (it parses 100 levels of indentation), and every
#: pass recurses over blocks
MAX_BLOCK_DEPTH, MAX_LOOP_DEPTH, MAX_ELIFS = 24, 8, 100
#: a longer dataset path names no file (PATH_MAX on Linux is 4096 bytes)
MAX_PATH_CHARS = 4096
#: folders of devices and system state: a dataset path in them is refused (docs/language.md,
#: "Dataset paths"); the readers refuse device files wherever they are
SYSTEM_FOLDERS = ("/dev", "/proc", "/sys")
#: operators on int literals that `_folded_int` evaluates exactly (`//` and `%` keep their
#: documented wrap-around: `-2147483648 // -1`)
_FOLDED_OPS = ("+", "-", "*", "**")
#: powers of literals are computed exactly up to this size (`10 ** 400` is 1329 bits)
_EXACT_BITS = 4096

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.FloorDiv: "//",
           ast.Mod: "%", ast.Pow: "**"}
_BITOPS = {ast.BitOr: "|", ast.BitAnd: "&", ast.BitXor: "^", ast.LShift: "<<",
           ast.RShift: ">>", ast.MatMult: "@"}
_CMPOPS = {ast.Eq: "==", ast.NotEq: "!=", ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">",
           ast.GtE: ">="}
_SWIZZLE_SETS = ("xyzw", "rgba")
#: what a declaration's argument may be
LiteralValue = bool | int | float | str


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


def _literal_text(value: object) -> str:
    return repr(value)


def _short(text: str, limit: int = 40) -> str:
    """`text` for a message: a 10,000-digit literal is shown by its two ends."""
    return text if len(text) <= limit else f"{text[:limit // 2]}...{text[-(limit // 4):]}"


def _int_text(value: int | float) -> str:
    """An int for a message; one too long to print (Python refuses str() of an int of
    over 4300 digits) by its size, and infinity (`_folded_int`) as too large to compute."""
    if isinstance(value, float):
        return f"a number of more than {_EXACT_BITS} bits"
    if value.bit_length() <= 128:
        return str(value)
    return f"about {'-' if value < 0 else ''}10^{int(math.log10(abs(value)))}"


def _fits_float32(value: float) -> bool:
    """`value` is a finite number a 32-bit float holds (3.4028235e38 rounds to the largest)."""
    if math.isinf(value):
        return False
    try:
        struct.pack("<f", value)
    except OverflowError:
        return False
    return True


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
    if abs(a) <= 1 or b * a.bit_length() <= _EXACT_BITS:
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


class _Converter:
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
        return _short(data[node.col_offset:end].decode("utf-8", "replace"))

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
            kind = _declaration_kind(node)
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

    def declaration(self, node: ast.Assign, kind: str) -> DatasetDecl | ParamDecl | None:
        call = node.value
        assert isinstance(call, ast.Call)
        what = "dataset" if kind in DATASET_KINDS else "parameter"
        if len(node.targets) != 1 or not isinstance(node.targets[0], ast.Name):
            self.sink.report(m.DECL_PLACE, self.span(node), func=kind, what=what)
            return None
        name = node.targets[0].id
        read = [self.literal(a, kind) for a in call.args]
        read_kw = {k.arg: (self.literal(k.value, kind), k) for k in call.keywords
                   if k.arg is not None}
        for k in call.keywords:
            if k.arg is None:
                self.unsupported(k.value, "'**' unpacking")
                return None
        args = [a for a in read if not isinstance(a, _Bad)]
        kwargs = {key: (v, k) for key, (v, k) in read_kw.items() if not isinstance(v, _Bad)}
        if len(args) != len(read) or len(kwargs) != len(read_kw):
            return None
        if not self._claim_name(name, node.targets[0], what):
            return None
        if kind == "tf_param":
            return self.transfer(node, name, args, kwargs)
        if kind in DATASET_KINDS:
            return self.dataset(node, name, kind, args, kwargs)
        return self.parameter(node, name, kind, args, kwargs)

    def transfer(self, node: ast.Assign, name: str, args: list[LiteralValue],
                 kwargs: dict[str, tuple[LiteralValue, ast.keyword]]) -> DatasetDecl | None:
        """`tf = tf_param(source, lo, hi, key)`: a transfer function over [lo, hi] whose
        points start from `source` (a preset, or a .json, .png or .npy file), a dataset
        of kind 'tf_param' queried as a 1D RGBA table by value (docs/language.md)."""
        call = node.value
        kind, names = "tf_param", ["source", "lo", "hi", "key"]
        values = self.bound(call, kind, names, names, names[:3], args, kwargs)
        if values is None:
            return None
        source = values["source"]
        if not isinstance(source, str):
            self.sink.report(m.DECL_ARGS_VALUE_TYPE, self.span(call), field="source", kind=kind,
                             want="a preset name or a file name", value=source)
            return None
        for field in ("lo", "hi"):
            if not isinstance(values[field], (int, float)) or isinstance(values[field], bool):
                self.sink.report(m.DECL_ARGS_VALUE_TYPE, self.span(call), field=field,
                                 kind=kind, want="a number", value=values[field])
                return None
        lo, hi = float(values["lo"]), float(values["hi"])
        if not lo < hi:
            self.sink.report(m.TF_RANGE, self.span(call), lo=_literal_text(values["lo"]),
                             hi=_literal_text(values["hi"]))
            return None
        if source not in TF_PRESETS:
            problem = _path_problem(source, self.path)
            if not source.lower().endswith((".json", ".png", ".npy")):
                self.sink.report(m.TF_SOURCE, self.span(call), source=source,
                                 presets=", ".join(TF_PRESETS))
                return None
            if problem is not None:
                message, notes, fields = problem
                self.sink.report(message, self.span(call), notes, **fields)
                return None
        usable, key = self.param_key(values.get("key"), call, name)
        if not usable:
            return None
        if key:
            self.keys[key] = name
        options: list[tuple[str, bool | int | float | str]] = [("lo", lo), ("hi", hi)]
        if key:
            options.append(("key", key))
        return DatasetDecl(name, kind, source, tuple(options), self.span(node))

    def literal(self, node: ast.expr, func: str) -> LiteralValue | _Bad:
        value: LiteralValue
        if isinstance(node, ast.Constant) and isinstance(node.value, (bool, int, float, str)):
            value = node.value
        elif (isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd))
              and isinstance(node.operand, ast.Constant)
              and isinstance(node.operand.value, (int, float))
              and not isinstance(node.operand.value, bool)):
            value = -node.operand.value if isinstance(node.op, ast.USub) else node.operand.value
        else:
            self.sink.report(m.DECL_ARGS_NOT_LITERAL, self.span(node), notes=(
                "declarations are read before the shader runs, so they cannot use names or "
                "expressions",), func=func)
            return _Bad()
        if isinstance(value, int) and not isinstance(value, bool) and not (
                INT_MIN <= value <= INT_MAX):
            self.sink.report(m.INT_RANGE, self.span(node), value=_int_text(value))
            return _Bad()
        if isinstance(value, float) and not _fits_float32(value):
            self.sink.report(m.FLOAT_RANGE, self.span(node), value=self.segment(node))
            return _Bad()
        return value

    def dataset(self, node: ast.Assign, name: str, kind: str, args: list[LiteralValue],
                kwargs: dict[str, tuple[LiteralValue, ast.keyword]]) -> DatasetDecl | None:
        call = node.value
        if len(args) != 1 or not isinstance(args[0], str):
            self.sink.report(m.DECL_ARGS_PATH, self.span(call), kind=kind, name=name)
            return None
        problem = _path_problem(args[0], self.path)
        if problem is not None:
            assert isinstance(call, ast.Call)  # as `declaration` checked
            message, notes, fields = problem
            self.sink.report(message, self.span(call.args[0]), notes, **fields)
            return None
        options: list[tuple[str, bool | int | float | str]] = []
        for key, (value, kw) in kwargs.items():
            if key not in DATASET_OPTIONS:
                close = difflib.get_close_matches(key, DATASET_OPTIONS, n=1)
                hints = [f"did you mean '{close[0]}'?"] if close else []
                hints.append("options: " + ", ".join(DATASET_OPTIONS))
                self.sink.report(m.DECL_OPTION_UNKNOWN, self.span(kw), hints, key=key,
                                 kind=kind)
                continue
            want, _ = DATASET_OPTIONS[key]
            bad_bool = isinstance(value, bool) and want is not bool
            if bad_bool or not isinstance(value, want):
                wanted = "True or False" if want is bool else "a string" if want is str \
                    else "a string or a number" if want == (str, int) else "a number"
                self.sink.report(m.DECL_OPTION_TYPE, self.span(kw.value), key=key,
                                 want=wanted, value=value)
                continue
            allowed = DATASET_OPTION_VALUES.get(key)
            if allowed and value not in allowed:
                self.sink.report(m.DECL_OPTION_VALUE, self.span(kw.value), key=key,
                                 allowed=", ".join(map(repr, allowed)), value=value)
                continue
            if key == "periodic" and kind != "data4d":
                self.sink.report(m.DECL_OPTION_PERIODIC, self.span(kw), kind=kind)
                continue
            if key == "prefilter" and kind not in ("data3d", "data4d"):
                self.sink.report(m.DECL_OPTION_PREFILTER, self.span(kw), kind=kind)
                continue
            if key in ("roi", "segment") and kind != "data3d":
                self.sink.report(m.DECL_OPTION_ROI, self.span(kw), key=key, kind=kind)
                continue
            if key in ("mask", "spacing") and "roi" not in kwargs:
                self.sink.report(m.DECL_OPTION_NEEDS_ROI, self.span(kw), key=key)
                continue
            if key == "spacing" and not (isinstance(value, (int, float)) and value > 0):
                self.sink.report(m.DECL_OPTION_TYPE, self.span(kw.value), key=key,
                                 want="a positive number of mm", value=value)
                continue
            options.append((key, value))
        chosen = dict(options)
        if chosen.get("dtype") == "int16" and chosen.get("prefilter"):
            # B-spline coefficients are not whole numbers: int16 would round them
            self.sink.report(m.DECL_OPTION_INT16_PREFILTER, self.span(kwargs["dtype"][1].value))
            options = [(k, v) for k, v in options if k != "dtype"]
        return DatasetDecl(name, kind, args[0], tuple(options), self.span(node))

    def parameter(self, node: ast.Assign, name: str, kind: str, args: list[LiteralValue],
                  kwargs: dict[str, tuple[LiteralValue, ast.keyword]]) -> ParamDecl | None:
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
        numbers = names[:size] if size > 1 else ["default"]
        values = self.bound(call, kind, names, allowed_kw, numbers, args, kwargs,
                            ", min=, max=, key=" if size > 1 else "")
        if values is None:
            return None
        usable, key = self.param_key(values.get("key"), call, name)
        if not usable:
            return None
        # Every value must be of the parameter's kind.
        if kind == "bool_param":
            flag = values["default"]
            if not isinstance(flag, bool):
                self.sink.report(m.DECL_ARGS_BOOL_DEFAULT, self.span(call), value=flag)
                return None
            if key:
                self.keys[key] = name
            return ParamDecl(name, kind, flag, None, None, key, self.span(node), BOOLEAN)
        want_int = kind == "int_param"
        numeric: dict[str, int | float] = {}
        for field in numbers + ["min", "max"]:
            if field not in values:
                continue
            value = values[field]
            if not isinstance(value, (int, float)) or isinstance(value, bool) or (
                    want_int and not isinstance(value, int)):
                want = "an int" if want_int else "a number"
                self.sink.report(m.DECL_ARGS_VALUE_TYPE, self.span(call), field=field,
                                 kind=kind, want=want, value=value)
                return None
            numeric[field] = value
        components = [numeric[n] for n in numbers]
        lo, hi = numeric.get("min"), numeric.get("max")
        if lo is None or hi is None:
            # No range given: a slider around the default (documented in docs/language.md).
            lo = min(0, 2 * min(components)) if lo is None else lo
            hi = max(1, 2 * max(components)) if hi is None else hi
            if want_int:  # the slider of an int stays within the ints the kernels hold
                lo, hi = max(lo, INT_MIN), min(hi, INT_MAX)
        widened_lo = min([lo, hi, *components])
        widened_hi = max([lo, hi, *components])
        if (widened_lo, widened_hi) != (lo, hi):
            self.sink.report(m.PARAM_RANGE, self.span(call), func=kind,
                             lo=_literal_text(widened_lo), hi=_literal_text(widened_hi),
                             notes=(f"the default lies outside [min, max] = "
                                    f"[{_literal_text(lo)}, {_literal_text(hi)}]"
                                    if lo <= hi else "min is greater than max",))
        if key:
            self.keys[key] = name
        default: float | tuple[float, ...] = \
            tuple(float(c) for c in components) if size > 1 else components[0]
        ptype = INT if want_int else (FLOAT if size == 1 else Vec("float", size))
        return ParamDecl(name, kind, default, widened_lo, widened_hi, key, self.span(node),
                         ptype)

    def bound(self, call: ast.expr, kind: str, names: list[str], keywords: list[str],
              required: list[str], args: list[LiteralValue],
              kwargs: dict[str, tuple[LiteralValue, ast.keyword]], more: str = ""
              ) -> dict[str, LiteralValue] | None:
        """A declaration's arguments by name: positional ones in the order of `names`,
        then the `keywords` it may take, each once, with every `required` one given; a
        diagnostic and None otherwise (`more`: further keywords the message names)."""
        if len(args) > len(names):
            self.sink.report(m.DECL_ARGS_TOO_MANY, self.span(call), kind=kind,
                             most=len(names), names=", ".join(names), got=len(args))
            return None
        values: dict[str, LiteralValue] = dict(zip(names, args))
        for option, (value, kw) in kwargs.items():
            if option not in keywords or option in values:
                why = "given twice" if option in values else "not an option"
                self.sink.report(m.DECL_ARGS_KEYWORD, self.span(kw), key=option, why=why,
                                 kind=kind, names=", ".join(names) + more)
                return None
            values[option] = value
        missing = [n for n in required if n not in values]
        if missing:
            self.sink.report(m.DECL_ARGS_MISSING, self.span(call), kind=kind,
                             missing=" and ".join(missing))
            return None
        return values

    def param_key(self, raw_key: LiteralValue | None, call: ast.expr, name: str
                  ) -> tuple[bool, str | None]:
        """A parameter's key: (False, None) after a diagnostic when it is not one
        printable character free of other parameters, else (True, the key or None)."""
        if raw_key is not None and not (isinstance(raw_key, str) and len(raw_key) == 1):
            self.sink.report(m.DECL_KEY_LENGTH, self.span(call), name=name, key=raw_key)
            return False, None
        key = raw_key if isinstance(raw_key, str) else None
        if isinstance(key, str) and not key.isprintable():  # it is printed, in the panel too
            self.sink.report(m.DECL_KEY_PRINTABLE, self.span(call), name=name, key=key)
            return False, None
        if isinstance(key, str) and key in self.keys:
            self.sink.report(m.DECL_KEY_TAKEN, self.span(call), key=key, other=self.keys[key])
            return False, None
        return True, key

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
                    expr=_short(self.segment(node)), value=_int_text(folded))
                return None
            return BinOp(op, left, right, span)
        if isinstance(node, ast.UnaryOp):
            if (isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant)
                    and isinstance(node.operand.value, (int, float))
                    and not isinstance(node.operand.value, bool)):
                # a negative literal: folded first, so -2147483648 is in range
                value = -node.operand.value
                if isinstance(value, int) and not INT_MIN <= value <= INT_MAX:
                    self.sink.report(m.INT_RANGE, span, value=_int_text(value))
                    return None
                if isinstance(value, float) and not _fits_float32(value):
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
        if isinstance(value, float) and not _fits_float32(value):
            self.sink.report(m.FLOAT_RANGE, span, value=self.segment(node),
                             notes=("for infinity write 1.0 / 0",))
            return None
        if isinstance(value, bool) or isinstance(value, float):
            return Const(value, span)
        if isinstance(value, int):
            if not INT_MIN <= value <= INT_MAX:
                self.sink.report(m.INT_RANGE, span, value=_int_text(value))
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


class _Bad:
    """A declaration argument that was already reported."""


def _path_problem(path: str, shader: str
                  ) -> tuple[m.Message, tuple[str, ...], dict[str, object]] | None:
    """Why the dataset path `path` of the shader at `shader` can name no data file (the
    message, its notes and its fields), or None.

    Lexical only (nothing is opened): the readers refuse device files where they are.
    """
    if not path.strip():
        return m.DATA_PATH_EMPTY, (
            "name the file or folder, relative to the shader's folder: data3d('data/ct')",), {}
    control = next((c for c in path if ord(c) < 32 or 127 <= ord(c) < 160), None)
    if control is not None:
        return m.DATA_PATH_CONTROL, (), {"char": control}
    if len(path) > MAX_PATH_CHARS:
        return m.DATA_PATH_TOO_LONG, (), {"length": len(path), "limit": MAX_PATH_CHARS}
    full = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(shader)), path))
    for folder in SYSTEM_FOLDERS:
        if full == folder or full.startswith(folder + os.sep):
            return m.DATA_PATH_SYSTEM, ("datasets are read from regular files and folders",), \
                {"path": _short(path), "folder": folder}
    return None


def _declaration_kind(node: ast.stmt) -> str | None:
    """The declaration function an `x = data3d(...)`-style statement calls, if any."""
    if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Call)
            and isinstance(node.value.func, ast.Name)
            and node.value.func.id in DATASET_KINDS + PARAM_KINDS):
        return node.value.func.id
    return None
