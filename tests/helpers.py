"""Helpers for the front-end tests: compile a snippet, get its types or errors."""

from __future__ import annotations

import textwrap

from shadie_ti.ast_types import CompileError
from shadie_ti.pipeline import Compiled, compile


def check_source(source: str, path: str = "shader.py") -> Compiled:
    """Compile `source` (dedented); raises CompileError on errors."""
    return compile(path, source=textwrap.dedent(source), stop_after="infer")


def error_codes(source: str) -> list[str]:
    """The codes of every diagnostic (errors and warnings) of `source`, in order."""
    try:
        compiled = check_source(source)
    except CompileError as err:
        return [d.code for d in err.diagnostics]
    return [d.code for d in compiled.diagnostics]


def variable_types(source: str) -> dict[str, str]:
    compiled = check_source(source)
    assert compiled.typed is not None
    return {name: str(t) for name, t in compiled.typed.variables}
