"""Declarations: `name = data3d(...)`, `name = float_param(...)`, `name = tf_param(...)`
-> `DatasetDecl` and `ParamDecl` (step 3 of `parse.py`).

Literal arguments only; each declaration's arguments are bound once (`bound`) and
checked: dataset options and their values, dataset paths (lexically: nothing is
opened), transfer-function presets and ranges, parameter ranges (widened, with the
`param-range` warning, to hold the default) and keys. `Declarations` is a part of the
parser's converter (`parse._Converter`): its spans, its sink, the names and keys it has
seen.
"""

from __future__ import annotations

import ast
import difflib
import os
from typing import TYPE_CHECKING, Any

from . import messages as m
from .builtins import DATASET_KINDS, DATASET_OPTION_VALUES, DATASET_OPTIONS, PARAM_KINDS, TF_PRESETS
from .diagnostics import Sink
from .literals import (
    INT_MAX,
    INT_MIN,
    LiteralValue,
    fits_float32,
    int_text,
    literal_text,
    short,
)
from .nodes import DatasetDecl, ParamDecl, Span
from .types import BOOLEAN, FLOAT, INT, Vec

#: a longer dataset path names no file (PATH_MAX on Linux is 4096 bytes)
MAX_PATH_CHARS = 4096
#: folders of devices and system state: a dataset path in them is refused (docs/language.md,
#: "Dataset paths"); the readers refuse device files wherever they are
SYSTEM_FOLDERS = ("/dev", "/proc", "/sys")


class Declarations:
    """The converter's declaration methods (`parse._Converter` has the rest)."""

    sink: Sink
    path: str
    keys: dict[str, str]

    if TYPE_CHECKING:  # the converter's own
        def span(self, node: Any) -> Span: ...

        def segment(self, node: Any) -> str: ...

        def unsupported(self, node: Any, what: str | None = None,
                        notes: tuple[str, ...] = ()) -> None: ...

        def _claim_name(self, name: str, node: Any, kind: str) -> bool: ...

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
        args = [a for a in read if not isinstance(a, Bad)]
        kwargs = {key: (v, k) for key, (v, k) in read_kw.items() if not isinstance(v, Bad)}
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
            self.sink.report(m.TF_RANGE, self.span(call), lo=literal_text(values["lo"]),
                             hi=literal_text(values["hi"]))
            return None
        if source not in TF_PRESETS:
            problem = path_problem(source, self.path)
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

    def literal(self, node: ast.expr, func: str) -> LiteralValue | Bad:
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
            return Bad()
        if isinstance(value, int) and not isinstance(value, bool) and not (
                INT_MIN <= value <= INT_MAX):
            self.sink.report(m.INT_RANGE, self.span(node), value=int_text(value))
            return Bad()
        if isinstance(value, float) and not fits_float32(value):
            self.sink.report(m.FLOAT_RANGE, self.span(node), value=self.segment(node))
            return Bad()
        return value

    def dataset(self, node: ast.Assign, name: str, kind: str, args: list[LiteralValue],
                kwargs: dict[str, tuple[LiteralValue, ast.keyword]]) -> DatasetDecl | None:
        call = node.value
        if len(args) != 1 or not isinstance(args[0], str):
            self.sink.report(m.DECL_ARGS_PATH, self.span(call), kind=kind, name=name)
            return None
        problem = path_problem(args[0], self.path)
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
            bad_bool = isinstance(value, bool) and not (want is bool or want == (bool, str))
            if bad_bool or not isinstance(value, want):
                wanted = "True or False" if want is bool else "a string" if want is str \
                    else "a string or a number" if want == (str, int) \
                    else "True, False or a string" if want == (bool, str) else "a number"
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
                             lo=literal_text(widened_lo), hi=literal_text(widened_hi),
                             notes=(f"the default lies outside [min, max] = "
                                    f"[{literal_text(lo)}, {literal_text(hi)}]"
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


class Bad:
    """A declaration argument that was already reported."""


def path_problem(path: str, shader: str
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
                {"path": short(path), "folder": folder}
    return None


def declaration_kind(node: ast.stmt) -> str | None:
    """The declaration function an `x = data3d(...)`-style statement calls, if any."""
    if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Call)
            and isinstance(node.value.func, ast.Name)
            and node.value.func.id in DATASET_KINDS + PARAM_KINDS):
        return node.value.func.id
    return None
