"""Diagnostics as values: what a pass reports, how it is collected and rendered.

Each pass is handed a `Sink` and appends to it; the pipeline raises one
`CompileError` at the end, so users see every mistake of a file at once.
Rendering follows docs/language.md:

    shaders/mip.py:9:5: error[assign-type]: cannot assign float3 to 'm', a float since line 4
        m = P
        ^~~~~

Columns are characters (spans are converted from the AST's UTF-8 byte offsets
by `parse`), tabs are shown as spaces so the caret lines up.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from ..errors import ShaderError
from .messages import CODES, Code, Message
from .nodes import Span


@dataclass(frozen=True, slots=True)
class Diagnostic:
    code: str
    severity: str
    message: str
    span: Span
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        # every code users see is in the registry, documented with its example
        if self.code not in CODES:
            raise ValueError(f"{self.code!r} is not a code of the registry (messages.CODES)")

    @property
    def header(self) -> str:
        """`file:line:col: severity[code]: message`, the first line of `render`."""
        span = self.span
        return f"{span.file}:{span.line}:{span.col}: {self.severity}[{self.code}]: {self.message}"

    def to_json(self) -> dict:
        return {
            "code": self.code, "severity": self.severity, "message": self.message,
            "file": self.span.file, "line": self.span.line, "col": self.span.col,
            "end_line": self.span.end_line, "end_col": self.span.end_col,
            "notes": list(self.notes),
        }


@dataclass
class Sink:
    """Collects diagnostics of one compilation, in the order they were found."""

    diagnostics: list[Diagnostic] = field(default_factory=list)
    #: (code, span, message) of every diagnostic, so a repeat is found at once, not by a
    #: scan that makes a file of 20,000 mistakes quadratic
    _seen: set[tuple[str, Span, str]] = field(default_factory=set, repr=False)

    def report(self, code: Code | Message, span: Span,
               notes: tuple[str, ...] | list[str] = (), **fields: object) -> None:
        """A diagnostic of `code` (a code of the registry, or one of its wordings), its
        template filled with `fields`."""
        message = code.template.format(**fields)
        diagnostic = Diagnostic(code.name, code.severity, message, span, tuple(notes))
        # a function inlined at several call sites can meet the same mistake more than once
        key = (diagnostic.code, span, message)
        if key not in self._seen:
            self._seen.add(key)
            self.diagnostics.append(diagnostic)

    @property
    def errors(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if d.severity == "error"]

    @property
    def has_errors(self) -> bool:
        return any(d.severity == "error" for d in self.diagnostics)

    def sorted(self) -> list[Diagnostic]:
        """By position; stable, so diagnostics at one place keep the order they were found."""
        return sorted(self.diagnostics, key=lambda d: (d.span.file, d.span.line, d.span.col))


class CompileError(ShaderError):
    """A shader with errors. `diagnostics` holds all of them (and the warnings)."""

    def __init__(self, diagnostics: list[Diagnostic], source: str | None = None):
        self.diagnostics = diagnostics
        self.source = source
        first = next((d for d in diagnostics if d.severity == "error"), diagnostics[0])
        super().__init__(render(first, source) if source is not None else
                         f"{first.span}: {first.severity}[{first.code}]: {first.message}")


def render(diag: Diagnostic, source: str | None, source_lines: list[str] | None = None) -> str:
    """The diagnostic as users see it: header, source line, caret underline, notes.
    `source_lines` is `source` split into lines, when the caller has it already."""
    span = diag.span
    lines = [diag.header]
    text = _source_line(source, span.line, source_lines)
    if text is not None and text.strip():
        shown = text.expandtabs(8) if "\t" in text else text
        # columns are in the unexpanded line; expand the prefix the same way
        start = len(text[: span.col - 1].expandtabs(8))
        if span.end_line == span.line:
            stop = len(text[: max(span.end_col - 1, span.col)].expandtabs(8))
        else:
            stop = len(shown.rstrip())
        indent = len(shown) - len(shown.lstrip())
        start = max(start, indent)
        width = max(stop - start, 1)
        lines.append("    " + shown[indent:].rstrip())
        lines.append("    " + " " * (start - indent) + "^" + "~" * (width - 1))
    lines.extend(f"    note: {note}" for note in diag.notes)
    return "\n".join(lines)


def render_all(diagnostics: list[Diagnostic], source: str | None) -> str:
    lines = split_lines(source) if source is not None else None
    return "\n".join(render(d, source, lines) for d in diagnostics)


#: what ends a line for Python's tokenizer (not str.splitlines, which also splits at form
#: feeds and U+2028, so the line shown would not be the line numbered)
_LINE_END = re.compile(r"\r\n|\r|\n")
#: control characters (tab aside) and the bidirectional overrides: shown as U+FFFD, one
#: character each so the caret stays in place, never sent to the terminal as they are
_UNSHOWN = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e"
                      "\u2066-\u2069]")


def split_lines(source: str) -> list[str]:
    """`source`'s lines as Python numbers them."""
    return _LINE_END.split(source)


def _source_line(source: str | None, line: int, lines: list[str] | None = None) -> str | None:
    if source is None:
        return None
    if lines is None:
        lines = split_lines(source)
    if 1 <= line <= len(lines):
        return _UNSHOWN.sub("\ufffd", lines[line - 1])
    return None
