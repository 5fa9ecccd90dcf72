"""The compiler as one pipeline: read -> parse -> infer -> emit.

`compile(path, stop_after=...)` runs the passes in order, each reporting into
one `Sink`, and raises a single `CompileError` holding every diagnostic when
any pass found an error. `shadie check` is `compile(path, stop_after="infer")`
and never imports the back end; `shadie compile`, `load` and `compile_source` are
`compile(path, stop_after="emit")`, whose `Compiled.generated` is the Taichi module's
source (`to_taichi.emit`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from .ast_types import CompileError, Diagnostic, Module, Sink, TypedModule, infer, parse
from .errors import ShaderError

if TYPE_CHECKING:
    from .to_taichi.module_table import ModuleTable

STAGES = ("parse", "infer", "emit")
#: a shader is a short text file; reading stops here, so `/dev/zero` or a huge file given as
#: the shader is one clear error, not a hang
MAX_SOURCE_BYTES = 4 * 2**20


class ShaderFileError(OSError, ShaderError):
    """The shader file itself cannot be read (missing, a folder, not UTF-8, too large)."""


@dataclass
class Compiled:
    path: str
    source: str
    module: Module
    #: None after `stop_after="parse"`
    typed: TypedModule | None
    diagnostics: list[Diagnostic] = field(default_factory=list)
    #: the generated Taichi module's source, after `stop_after="emit"`
    generated: str | None = None
    #: the module table it holds (`to_taichi.module_table.ModuleTable`), after "emit"
    table: ModuleTable | None = None

    @property
    def warnings(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if d.severity == "warning"]


def read_source(path: str | Path) -> str:
    """The shader's text; a missing or unreadable file is one clear `ShaderFileError`."""
    path = Path(path)
    try:
        with path.open("rb") as file:
            data = file.read(MAX_SOURCE_BYTES + 1)
    except FileNotFoundError:
        raise ShaderFileError(f"{path}: error: no such file") from None
    except IsADirectoryError:
        raise ShaderFileError(f"{path}: error: is a folder, not a shader file") from None
    except OSError as err:
        raise ShaderFileError(f"{path}: error: cannot read: {err.strerror or err}") from None
    if len(data) > MAX_SOURCE_BYTES:
        raise ShaderFileError(f"{path}: error: larger than {MAX_SOURCE_BYTES // 2**20} MiB, "
                              "which no shader is")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        column = len(data[data.rfind(b"\n", 0, err.start) + 1:err.start].decode(
            "utf-8", "replace")) + 1
        raise ShaderFileError(
            f"{path}: error: not UTF-8 text (byte {err.start}, 0x{data[err.start]:02x}, at "
            f"line {line}, column {column}); save the shader as UTF-8"
        ) from None


def compile(path: str | Path, *, source: str | None = None, stop_after: str = "infer",
            skip: bool = True, count_samples: bool = False
            ) -> Compiled:  # noqa: A001 - the pipeline's one public entry point
    """Run the passes on the shader at `path` (or on `source`, named `path`) up to
    `stop_after` ("parse", "infer" or "emit").

    Returns the module, its typed form, the warnings and (after "emit") the generated
    module, emitted with `skip` (empty-space skipping) and `count_samples` (loops that
    count their samples); raises `CompileError` with every diagnostic when there is an
    error.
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
        if typed is not None and not sink.has_errors:
            _warn_long_loops(typed, sink)
    diagnostics = sink.sorted()
    if sink.has_errors:
        raise CompileError(diagnostics, source)
    assert module is not None  # parse makes no module only for a file with errors
    generated = table = None
    if stop_after == "emit":
        # imported here so that a plain `check` loads no code generator
        from .to_taichi.emit import emit_with_table

        assert typed is not None  # no error, so inference made the typed module
        generated, table = emit_with_table(typed, skip=skip, count_samples=count_samples)
    return Compiled(name, source, module, typed, diagnostics, generated, table)


def _warn_long_loops(typed, sink: Sink) -> None:
    """`long-loop` warnings (ast_types/bounds.py)."""
    from .ast_types import messages
    from .ast_types.bounds import LOOP_LIMIT, long_loops

    for loop, count, why in long_loops(typed):
        sink.report(messages.LONG_LOOP, loop.span,
                    (f"the warning starts above {LOOP_LIMIT:,} iterations per ray; a "
                     "render runs in pieces, so Ctrl-C still stops it",),
                    count=f"{count:,.0f}" if count < 1e15 else f"{count:.3g}", why=why,
                    total=f"{count * 512 * 512:,.3g}")
