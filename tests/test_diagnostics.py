"""Diagnostics: positions, codes, messages and their rendering (docs/language.md).

Error files in tests/errors/ carry their expectations inline, as mypy's test data
does: a line ending in `# E:COL code: message` (or `# W:` for a warning) must get
exactly that diagnostic at that line and character column, and no line without
one may get any.
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest

from shadie_ti.ast_types import CompileError, render, render_all
from shadie_ti.pipeline import compile

from .helpers import check_source

ERRORS = Path(__file__).parent / "errors"
EXPECT = re.compile(r"#\s*([EW]):(\d+) ([a-z-]+): (.*)$")


def diagnostics_of(path: Path):
    try:
        return compile(path).diagnostics
    except CompileError as err:
        return err.diagnostics


def expectations(path: Path) -> list[tuple[int, int, str, str, str]]:
    found = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        match = EXPECT.search(line)
        if match:
            kind, col, code, message = match.groups()
            severity = "error" if kind == "E" else "warning"
            found.append((number, int(col), severity, code, message.strip()))
    return found


@pytest.mark.parametrize("path", sorted(ERRORS.glob("*.py")), ids=lambda p: p.name)
def test_error_file(path):
    got = [(d.span.line, d.span.col, d.severity, d.code, d.message)
           for d in diagnostics_of(path)]
    # unreachable-code warnings after a deliberate mistake are not the point of these files
    got = [g for g in got if g[3] != "unreachable"]
    assert got == expectations(path)


def test_three_independent_mistakes_all_reported_with_lines():
    diagnostics = diagnostics_of(ERRORS / "three_mistakes.py")
    assert [(d.span.line, d.code) for d in diagnostics] == [
        (6, "assign-type"), (7, "condition-type"), (9, "undefined-name")]


def rendered(source: str) -> str:
    source = textwrap.dedent(source)
    try:
        diagnostics = compile("shaders/demo.py", source=source).diagnostics
    except CompileError as err:
        diagnostics = err.diagnostics
    return render_all(diagnostics, source)


def test_render_assign_type_as_in_the_spec():
    text = rendered("""\
        ct = data3d('ct')
        m = 0.0
        for t in linspace(0, 1, 100):
            P = (1 - t) * S + t * E
            m = P
        return m
        """)
    assert text.splitlines() == [
        "shaders/demo.py:5:5: error[assign-type]: "
        "cannot assign float3 to 'm', a float since line 2",
        "    m = P",
        "    ^~~~~",
        "    note: a variable keeps the type of its first assignment; start it as float3(0) or "
        "assign a component such as .x",
    ]


def test_render_param_range_warning_underlines_the_call():
    text = rendered("step = float_param(0.002, 0.01, 0.005, 'S')\nreturn step\n")
    lines = text.splitlines()
    assert lines[0] == ("shaders/demo.py:1:8: warning[param-range]: "
                        "float_param range widened to [0.002, 0.01]")
    assert lines[1] == "    step = float_param(0.002, 0.01, 0.005, 'S')"
    assert lines[2] == "           ^" + "~" * (len("float_param(0.002, 0.01, 0.005, 'S')") - 1)


def test_caret_columns_are_characters_not_bytes():
    text = rendered("größe = 1.0\nx = größe + S.w\nreturn x\n")
    header, line, caret = text.splitlines()[:3]
    assert header.startswith("shaders/demo.py:2:13: error[swizzle]")
    assert line == "    x = größe + S.w"
    # the caret sits under 'S' and spans 'S.w', counted in characters
    assert caret == "    " + " " * line[4:].index("S.w") + "^~~"


def test_caret_of_an_indented_line_and_a_name():
    text = rendered("""\
        for t in linspace(0, 1, 10):
            if t > 0.5:
                v = t + dose
        return 0
        """)
    assert text.splitlines()[:3] == [
        "shaders/demo.py:3:17: error[undefined-name]: undefined name 'dose'",
        "    v = t + dose",
        "            ^~~~",
    ]


def test_tabs_are_expanded_so_the_caret_lines_up():
    text = rendered("if T > 1:\n\tx = q\nreturn 0\n")
    header, line, caret = text.splitlines()[:3]
    assert header == "shaders/demo.py:2:6: error[undefined-name]: undefined name 'q'"
    assert caret.index("^") == line.index("q")


def test_syntax_error_of_a_broken_line_gives_the_hint():
    source = "density = T\nx = (density - 150 + 100)\n    / (2 * 100)\nreturn x\n"
    text = rendered(source)
    assert text.splitlines()[0] == "shaders/demo.py:3:5: error[syntax]: unexpected indent"
    assert text.splitlines()[1] == "    / (2 * 100)"
    assert "join the two lines, or wrap the whole expression in parentheses" in text
    assert "line 2" in text
    # joined, it checks clean
    check_source(source.replace(")\n    /", ") /"))


def test_syntax_error_without_indent_also_gives_the_hint():
    text = rendered("x = (T - 1)\n/ 2\nreturn x\n")
    assert text.splitlines()[0].startswith("shaders/demo.py:2:1: error[syntax]")
    assert "wrap the whole expression in parentheses" in text


def test_an_ordinary_syntax_error_gets_no_continuation_hint():
    text = rendered("if T > 1\n    x = 1\nreturn 0\n")
    assert "error[syntax]" in text and "parentheses" not in text


@pytest.mark.parametrize("source", [
    "x = (1 +\n",                 # never closed
    "if T > 1:\nreturn 0\n",      # expected an indented block
    "x = 1 +* 2\n",
    "x = T\n  y = 2\n",
    "x = 'abc\n",
    "return 0\n\x00\n",
])
def test_no_compiler_internals_leak_into_diagnostics(source):
    text = rendered(source)
    assert text.startswith("shaders/demo.py:")
    for leak in ("Traceback", "shadie_ti", "ast.py", "<unknown>", 'File "'):
        assert leak not in text


def test_all_errors_of_a_file_in_one_run_in_line_order():
    diagnostics = diagnostics_of(ERRORS / "types.py")
    lines = [d.span.line for d in diagnostics]
    assert lines == sorted(lines) and len(diagnostics) >= 10


def test_render_without_source_is_the_header_and_notes():
    first = diagnostics_of(ERRORS / "three_mistakes.py")[0]
    lines = render(first, None).splitlines()
    assert lines[0].endswith(
        "error[assign-type]: cannot assign float3 to 'm', a float since line 3")
    assert len(lines) == 1 + len(first.notes)


def test_compile_error_message_is_the_first_error_rendered():
    with pytest.raises(CompileError) as info:
        check_source("x = q\n")
    assert str(info.value).startswith("shader.py:1:5: error[undefined-name]")


# --- every message is in the registry (shadie_ti/ast_types/messages.py) ---------------------

PACKAGE = Path(__file__).resolve().parent.parent / "shadie_ti"


def test_a_diagnostic_of_a_code_not_in_the_registry_cannot_be_made():
    from shadie_ti.ast_types import Diagnostic
    from shadie_ti.ast_types.messages import CODES
    from shadie_ti.ast_types.nodes import Span

    span = Span("a.py", 1, 1, 1, 2)
    assert Diagnostic("syntax", "error", "x", span).code in CODES
    with pytest.raises(ValueError, match="not a code of the registry"):
        Diagnostic("no-such-code", "error", "x", span)


def test_every_code_whose_text_varies_has_its_wordings_in_the_registry():
    from shadie_ti.ast_types import messages as m

    varied = {c.name for c in m.CODES.values() if c.template == m.VARIES}
    worded = {message.code.name for message in m.MESSAGES}
    # `syntax` alone also takes Python's own text, for a file Python cannot parse
    assert varied - worded == set()
    assert all(message.code is m.CODES[message.code.name] for message in m.MESSAGES)


def _literal_text(node) -> bool:
    import ast

    return isinstance(node, ast.JoinedStr) or (isinstance(node, ast.Constant)
                                               and isinstance(node.value, str))


def test_no_module_makes_a_diagnostic_from_a_message_of_its_own():
    """Scanned with `ast`: a `Diagnostic(...)` is made by the sink alone (from a registered
    code); every `report(...)` names a constant of the registry, never a text, and passes
    `message=` (Python's text for `syntax`) only from a variable, never a literal."""
    import ast

    from shadie_ti.ast_types import messages as m

    registered = {name for name, value in vars(m).items()
                  if isinstance(value, (m.Code, m.Message))}
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        where = str(path.relative_to(PACKAGE))
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.Call):
                continue
            func = node.func
            called = func.id if isinstance(func, ast.Name) else \
                func.attr if isinstance(func, ast.Attribute) else None
            if called == "Diagnostic" and where != "ast_types/diagnostics.py":
                bad.append((where, node.lineno, "Diagnostic(...) outside the sink"))
            if called != "report" or not node.args:
                continue
            code = node.args[0]
            if _literal_text(code):
                bad.append((where, node.lineno, "a text in place of a code"))
            if (isinstance(code, ast.Attribute) and isinstance(code.value, ast.Name)
                    and code.value.id in ("m", "messages") and code.attr not in registered):
                bad.append((where, node.lineno, f"{code.attr} is not in the registry"))
            for keyword in node.keywords:
                if keyword.arg == "message" and (
                        _literal_text(keyword.value) or not (
                            isinstance(code, ast.Attribute) and code.attr == "SYNTAX")):
                    bad.append((where, node.lineno, "message= given at the call site"))
    assert bad == []


def test_the_scan_catches_a_message_written_at_the_call_site(tmp_path, monkeypatch):
    module = tmp_path / "shadie_ti"
    module.mkdir()
    (module / "bad.py").write_text(
        "def f(sink, span):\n"
        "    sink.report(m.DECL_OPTION, span, message=f'unknown option {1}')\n",
        encoding="utf-8")
    import sys

    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", module)
    with pytest.raises(AssertionError):
        test_no_module_makes_a_diagnostic_from_a_message_of_its_own()
