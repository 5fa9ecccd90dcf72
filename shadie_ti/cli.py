"""The `shadie` command: parse arguments, call the library, render diagnostics,
map them to exit codes (0 fine, 1 errors, 2 usage). Everything it does is
callable from Python. `shadie check` must not import Taichi.
"""

from __future__ import annotations

import argparse
import json
import sys

from . import __version__
from .ast_types import CompileError, render_all
from .ast_types.nodes import Module
from .pipeline import ShaderFileError, compile


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="shadie", description="Shadie-Ti: Python-syntax volume shaders on Taichi.")
    parser.add_argument("--version", action="version", version=f"shadie {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    check = sub.add_parser("check", help="type-check shaders; diagnostics on stderr",
                           description="Type-check shader files. Exit 0 when fine (warnings "
                                       "allowed), 1 on errors, 2 on usage errors.")
    check.add_argument("files", nargs="+", metavar="FILE")
    check.add_argument("--json", action="store_true",
                       help="print declarations, result type and diagnostics as JSON on stdout")
    check.add_argument("--summary", action="store_true",
                       help="print each shader's declarations and result type on stdout")
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    return check_command(args.files, as_json=args.json, summary=args.summary)


def check_command(files: list[str], *, as_json: bool = False, summary: bool = False) -> int:
    status = 0
    reports = []
    for path in files:
        report: dict = {"file": path, "ok": False, "result": None, "datasets": [], "params": [],
                        "diagnostics": []}
        reports.append(report)
        try:
            compiled = compile(path, stop_after="infer")
        except ShaderFileError as err:
            print(err, file=sys.stderr)
            report["diagnostics"].append({"code": "file", "severity": "error",
                                          "message": str(err)})
            status = 1
            continue
        except CompileError as err:
            print(render_all(err.diagnostics, err.source), file=sys.stderr)
            report["diagnostics"] = [d.to_json() for d in err.diagnostics]
            status = 1
            continue
        if compiled.diagnostics:
            print(render_all(compiled.diagnostics, compiled.source), file=sys.stderr)
        assert compiled.module is not None and compiled.typed is not None
        report.update(ok=True, result=str(compiled.typed.result),
                      diagnostics=[d.to_json() for d in compiled.diagnostics],
                      **declarations_json(compiled.module))
        if summary:
            print(summary_text(path, compiled.module, str(compiled.typed.result)))
    if as_json:
        json.dump({"version": 1, "files": reports}, sys.stdout, indent=2)
        print()
    return status


def declarations_json(module: Module) -> dict:
    return {
        "datasets": [{"name": d.name, "kind": d.kind, "path": d.path,
                      "options": d.option_dict, "line": d.span.line} for d in module.datasets],
        "params": [{"name": p.name, "kind": p.kind, "type": str(p.type),
                    "default": list(p.default) if isinstance(p.default, tuple) else p.default,
                    "min": p.min, "max": p.max, "key": p.key, "line": p.span.line}
                   for p in module.params],
    }


def summary_text(path: str, module: Module, result: str) -> str:
    lines = [f"{path}: ok, returns {result}"]
    for d in module.datasets:
        options = "".join(f", {k}={v!r}" for k, v in d.options)
        lines.append(f"  dataset    {d.name} = {d.kind}({d.path!r}{options})")
    for p in module.params:
        default = p.default if not isinstance(p.default, tuple) else \
            ", ".join(repr(c) for c in p.default)
        rng = f" in [{p.min!r}, {p.max!r}]" if p.min is not None else ""
        key = f" key '{p.key}'" if p.key else ""
        lines.append(f"  parameter  {p.name} = {default}{rng}{key}  ({p.kind})")
    if module.functions:
        lines.append("  functions  " + ", ".join(f"{f.name}({', '.join(f.params)})"
                                                   for f in module.functions))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
