"""Regenerate the generated parts of the language reference, `docs/language.md`.

    python -m shadie_ti.docs docs/language.md           # rewrite the generated parts
    python -m shadie_ti.docs --check docs/language.md   # exit 1 if they are out of date

The page is hand-written except for the sections between marker comments,

    <!-- BEGIN GENERATED: builtins -->
    ...
    <!-- END GENERATED: builtins -->

which are rebuilt from the compiler's own tables, so the page cannot drift from
the compiler:

- ``dataset-options``: `builtins.DATASET_OPTIONS`, the keyword options of datasets;
- ``builtins``: `builtins.BUILTINS`, one table per kind of builtin;
- ``diagnostics``: `messages.CODES`, each code with its example shader and the
  output of `shadie check` on it, produced by really compiling the example.

Text outside the markers is left exactly as it is. This module only reads the
front end (`ast_types`, `pipeline`): it must not import Taichi.
"""

from __future__ import annotations

import argparse
import difflib
import re
import sys
from collections.abc import Callable
from pathlib import Path

from .ast_types import CompileError, Diagnostic, render_all
from .ast_types.builtins import BUILTINS, DATASET_OPTION_VALUES, DATASET_OPTIONS
from .ast_types.messages import CODES
from .pipeline import compile

#: the file name the diagnostics examples are compiled under, as users see it
EXAMPLE_PATH = "example.py"

_MARKER = re.compile(
    r"(?P<begin><!-- BEGIN GENERATED: (?P<name>[a-z-]+) -->\n)(?P<body>.*?)"
    r"(?P<end><!-- END GENERATED: (?P=name) -->)",
    re.DOTALL,
)

# The order and headings of the builtins tables, with the rule each kind follows
# (the same rules `infer` applies; see the `builtins` module docstring).
_KINDS = {
    "operator": ("Operators", (
        "Two *comparable* arguments (one coerces to the other); the result is the higher "
        "type, elementwise on vectors. `/` always gives floats; `==` and `!=` give one "
        "boolean.")),
    "function": ("Functions", (
        "One fixed signature: every argument is coerced to its parameter's type, "
        "so `length(1)` is `length(float3(1))`.")),
    "elementwise": ("Elementwise maths", (
        "`T` is `float`, `float2`, `float3` or `float4`: the join of the argument types, "
        "ints lifted to floats. Scalars broadcast, so `clamp(rgb, 0, 1)` is a `float3`.")),
    "query": ("Queries", (
        "The first argument is a dataset. `P` is a point in scene units (the unit cube), "
        "`x` and `uv` are positions in [0, 1] along a table or image, `frame` is a float "
        "frame number of a 4D dataset.")),
    "constructor": ("Constructors", (
        "Build a value of the named type from numbers, vectors and (for `float` and "
        "`int`) booleans.")),
}

_NOTE = ("_Generated from `shadie_ti/ast_types/{source}` by `python -m shadie_ti.docs "
         "docs/language.md` (`make docs`); edit the table there, not here._")


def _cell(text: str) -> str:
    """Text made safe for one Markdown table cell."""
    return text.replace("|", "\\|").replace("\n", " ")


def dataset_options_section() -> str:
    """The table of dataset keyword options."""
    lines = [_NOTE.format(source="builtins.py"), "",
             "| option | value | meaning |", "| --- | --- | --- |"]
    for option, (python_type, meaning) in DATASET_OPTIONS.items():
        allowed = DATASET_OPTION_VALUES.get(option)
        if allowed:
            value = " or ".join(f"`{v!r}`" for v in allowed)
        elif python_type is bool:
            value = "`True` or `False`"
        elif python_type is str:
            value = "a string"
        elif isinstance(python_type, tuple) and str in python_type:
            value = "a string or a number"
        else:
            value = "a number"
        lines.append(f"| `{option}=` | {value} | {_cell(meaning)} |")
    return "\n".join(lines) + "\n"


def builtins_section() -> str:
    """One table per kind of builtin: signature and one-line description."""
    unknown = {b.kind for b in BUILTINS.values()} - _KINDS.keys()
    if unknown:
        raise ValueError(f"builtin kinds without a docs heading: {sorted(unknown)}")
    parts = [_NOTE.format(source="builtins.py")]
    for kind, (heading, rule) in _KINDS.items():
        parts += ["", f"### {heading}", "", rule, "",
                  "| signature | description |", "| --- | --- |"]
        for builtin in BUILTINS.values():
            if builtin.kind == kind:
                parts.append(f"| `{_cell(builtin.signature())}` | {_cell(builtin.doc)} |")
    return "\n".join(parts) + "\n"


def example_diagnostics(source: str, path: str = EXAMPLE_PATH) -> list[Diagnostic]:
    """Every diagnostic (errors and warnings) of compiling `source` as `path`."""
    try:
        return compile(path, source=source, stop_after="infer").diagnostics
    except CompileError as err:
        return err.diagnostics


def example_output(source: str, path: str = EXAMPLE_PATH) -> str:
    """What `shadie check` prints for `source` saved as `path`."""
    return render_all(example_diagnostics(source, path), source)


def diagnostics_section() -> str:
    """Every diagnostic code: an index table, then each code with a real example."""
    parts = [_NOTE.format(source="messages.py"), "",
             "| code | severity | what it means |", "| --- | --- | --- |"]
    for code in CODES.values():
        parts.append(f"| [`{code.name}`](#code-{code.name}) | {code.severity} | "
                     f"{_cell(code.summary)} |")
    for code in CODES.values():
        output = example_output(code.example) or "(no output)"
        parts += [
            "", f'<a id="code-{code.name}"></a>', "",
            f"### `{code.name}` ({code.severity})", "",
            code.summary, "",
            "```python", code.example.rstrip("\n"), "```", "",
            f"`shadie check {EXAMPLE_PATH}` prints:", "",
            "```text", output, "```",
        ]
    return "\n".join(parts) + "\n"


#: the generated sections by marker name
SECTIONS: dict[str, Callable[[], str]] = {
    "dataset-options": dataset_options_section,
    "builtins": builtins_section,
    "diagnostics": diagnostics_section,
}


def _check_markers(text: str) -> None:
    found = [match.group("name") for match in _MARKER.finditer(text)]
    for name in found:
        if name not in SECTIONS:
            raise ValueError(f"unknown generated section {name!r} (known: {', '.join(SECTIONS)})")
    for name in SECTIONS:
        if found.count(name) != 1:
            raise ValueError(f"the page must hold the generated section {name!r} exactly once "
                             f"(found {found.count(name)}), between "
                             f"<!-- BEGIN GENERATED: {name} --> and <!-- END GENERATED: {name} -->")
    begins = len(re.findall(r"<!-- BEGIN GENERATED:", text))
    ends = len(re.findall(r"<!-- END GENERATED:", text))
    if begins != len(found) or ends != len(found):
        raise ValueError("unmatched BEGIN GENERATED / END GENERATED markers")


def _refresh_outputs(text: str) -> str:
    """Rebuild every ```text output block that follows a ```python shader block (the
    output of checking that shader), so shown outputs are generated and cannot drift."""
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    shader: list[str] | None = None  # the source of the last shader block, if it just ended
    while i < len(lines):
        line = lines[i]
        if line.startswith("```python shader"):
            end = lines.index("```", i + 1)
            out.extend(lines[i:end + 1])
            shader = lines[i + 1:end]
            i = end + 1
            continue
        if line == "```text output" and shader is not None:
            end = lines.index("```", i + 1)
            out.append(line)
            out.extend(example_output("\n".join(shader) + "\n").split("\n"))
            out.append("```")
            i = end + 1
            shader = None
            continue
        if line.strip():
            shader = None
        out.append(line)
        i += 1
    return "\n".join(out)


def update(text: str) -> str:
    """`text` with every generated section and every example's output block rebuilt;
    everything else unchanged."""
    _check_markers(text)
    text = _MARKER.sub(
        lambda match: match.group("begin") + SECTIONS[match.group("name")]()
        + match.group("end"), text)
    return _refresh_outputs(text)


def hand_written(text: str) -> str:
    """`text` with the bodies of the generated sections removed (markers kept)."""
    _check_markers(text)
    return _MARKER.sub(lambda match: match.group("begin") + match.group("end"), text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m shadie_ti.docs",
        description="Regenerate the generated sections of the language reference in place.")
    parser.add_argument("page", type=Path, help="the page, normally docs/language.md")
    parser.add_argument("--check", action="store_true",
                        help="change nothing; exit 1 if the generated sections are out of date")
    args = parser.parse_args(argv)
    try:
        text = args.page.read_text(encoding="utf-8")
        new = update(text)
    except (OSError, ValueError) as err:
        print(f"{args.page}: error: {err}", file=sys.stderr)
        return 2
    if new == text:
        return 0
    if args.check:
        diff = difflib.unified_diff(text.splitlines(keepends=True), new.splitlines(keepends=True),
                                    str(args.page), f"{args.page} (regenerated)", n=1)
        sys.stderr.writelines(list(diff)[:60])
        print(f"{args.page}: out of date; run `python -m shadie_ti.docs {args.page}`",
              file=sys.stderr)
        return 1
    args.page.write_text(new, encoding="utf-8")
    print(f"{args.page}: generated sections updated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
