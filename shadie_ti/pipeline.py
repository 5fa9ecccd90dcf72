"""The compiler as one pipeline: read -> parse -> infer (-> emit, in `to_taichi`).

`compile(path, stop_after=...)` runs the passes in order, each reporting into
one `Sink`, and raises a single `CompileError` holding every diagnostic when
any pass found an error. `shadie check` is `compile(path, stop_after="infer")`
and never imports Taichi.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .ast_types import CompileError, Diagnostic, Module, Sink, TypedModule, infer, parse

STAGES = ("parse", "infer")


class ShaderFileError(OSError):
    """The shader file itself cannot be read (missing, a folder, not UTF-8)."""


@dataclass
class Compiled:
    path: str
    source: str
    module: Module | None
    typed: TypedModule | None
    diagnostics: list[Diagnostic] = field(default_factory=list)

    @property
    def warnings(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if d.severity == "warning"]


def read_source(path: str | Path) -> str:
    """The shader's text; a missing or unreadable file is one clear `ShaderFileError`."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ShaderFileError(f"{path}: error: no such file") from None
    except IsADirectoryError:
        raise ShaderFileError(f"{path}: error: is a folder, not a shader file") from None
    except OSError as err:
        raise ShaderFileError(f"{path}: error: cannot read: {err.strerror}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise ShaderFileError(
            f"{path}: error: not UTF-8 text (byte {err.start}); save the shader as UTF-8"
        ) from None


def compile(path: str | Path, *, source: str | None = None, stop_after: str = "infer"
            ) -> Compiled:  # noqa: A001 - the pipeline's one public entry point
    """Run the front end on the shader at `path` (or on `source`, named `path`).

    Returns the module, its typed form and the warnings; raises `CompileError`
    with every diagnostic when there is an error.
    """
    if stop_after not in STAGES:
        raise ValueError(f"stop_after must be one of {STAGES}, not {stop_after!r}")
    name = str(path)
    if source is None:
        source = read_source(path)
    sink = Sink()
    module = parse(source, name, sink)
    typed = None
    if module is not None and stop_after != "parse":
        typed = infer(module, sink)
    diagnostics = sink.sorted()
    if sink.has_errors:
        raise CompileError(diagnostics, source)
    return Compiled(name, source, module, typed, diagnostics)
