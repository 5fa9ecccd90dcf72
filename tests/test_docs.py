"""The language reference, docs/language.md, cannot rot.

(a) its generated sections are what `python -m shadie_ti.docs` makes now;
(b) every diagnostic code's example really produces that code, and only it;
(c) every builtin (and every declaration kind, option and predefined name) is on
    the page;
(d) every Python block of the hand-written part is a whole shader, marked
    ```` ```python shader ````, that type-checks without any diagnostic; a block marked
    ```` ```python shader expect=code1,code2 ```` must give exactly those codes, and a
    ```` ```text output ```` block right after it must be exactly what
    `shadie check` prints for it.
"""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from shadie_ti import docs
from shadie_ti.ast_types.builtins import (
    BUILTINS,
    DATASET_KINDS,
    DATASET_OPTIONS,
    PARAM_KINDS,
    PREDEFINED,
)
from shadie_ti.ast_types.messages import CODES

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "language.md"
TEXT = PAGE.read_text(encoding="utf-8")
HAND_WRITTEN = docs.hand_written(TEXT)


# ---------------------------------------------------------------------- (a) up to date


def test_generated_sections_are_up_to_date():
    assert docs.update(TEXT) == TEXT, (
        "docs/language.md is out of date: run `python -m shadie_ti.docs docs/language.md`")


def test_check_mode_passes_on_the_page_and_never_imports_taichi():
    code = ("import sys; from shadie_ti import docs; rc = docs.main(['--check', sys.argv[1]]); "
            "assert 'taichi' not in sys.modules, 'shadie_ti.docs imported taichi'; "
            "sys.exit(rc)")
    run = subprocess.run([sys.executable, "-c", code, str(PAGE)], cwd=ROOT,
                         capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stderr


def test_check_mode_fails_on_a_stale_page_and_regenerating_fixes_it(tmp_path):
    stale = tmp_path / "language.md"
    hand = "Intro, kept as it is.\n"
    stale.write_text(hand + docs.hand_written(TEXT).split("\n", 1)[1], encoding="utf-8")
    before = stale.read_text(encoding="utf-8")
    assert docs.main(["--check", str(stale)]) == 1
    assert stale.read_text(encoding="utf-8") == before  # --check changes nothing
    assert docs.main([str(stale)]) == 0
    assert docs.main(["--check", str(stale)]) == 0
    after = stale.read_text(encoding="utf-8")
    assert after.startswith(hand)
    assert docs.hand_written(after) == before


def test_missing_or_unknown_markers_are_reported(tmp_path, capsys):
    page = tmp_path / "language.md"
    page.write_text("no markers at all\n", encoding="utf-8")
    assert docs.main(["--check", str(page)]) == 2
    assert "exactly once" in capsys.readouterr().err
    page.write_text(TEXT + "<!-- BEGIN GENERATED: bogus -->\n<!-- END GENERATED: bogus -->\n",
                    encoding="utf-8")
    assert docs.main([str(page)]) == 2
    assert "unknown generated section 'bogus'" in capsys.readouterr().err


# ---------------------------------------------------------------------- (b) code examples


@pytest.mark.parametrize("name", list(CODES))
def test_code_example_produces_its_code(name):
    code = CODES[name]
    diagnostics = docs.example_diagnostics(code.example)
    assert (name, code.severity) in [(d.code, d.severity) for d in diagnostics], \
        docs.example_output(code.example)


# Examples that, besides their own code, produce follow-on errors (the compiler drops
# the broken statement, so a later use of its name is reported too). These are
# compiler findings, not documentation choices: strict, so a fix makes them fail here
# and the entry must then be removed.
@pytest.mark.parametrize("name", list(CODES))
def test_code_example_produces_only_its_code(name):
    code = CODES[name]
    diagnostics = docs.example_diagnostics(code.example)
    assert [d.code for d in diagnostics] == [name], docs.example_output(code.example)


@pytest.mark.parametrize("name", list(CODES))
def test_code_is_documented_with_its_real_output(name):
    code = CODES[name]
    section = TEXT.split(f'<a id="code-{name}"></a>', 1)[1].split("<a id=", 1)[0]
    assert f"### `{name}` ({code.severity})" in section
    assert docs.example_output(code.example) in section


# ---------------------------------------------------------------------- (c) names on the page


@pytest.mark.parametrize("name", list(BUILTINS))
def test_every_builtin_is_on_the_page(name):
    signature = BUILTINS[name].signature()
    assert f"`{signature}`" in TEXT
    if name.isidentifier():
        assert re.search(rf"\b{name}\b", TEXT)


@pytest.mark.parametrize("name", DATASET_KINDS + PARAM_KINDS + tuple(PREDEFINED))
def test_every_declaration_kind_and_predefined_name_is_explained_by_hand(name):
    assert f"`{name}" in HAND_WRITTEN


@pytest.mark.parametrize("option", list(DATASET_OPTIONS))
def test_every_dataset_option_is_on_the_page(option):
    assert f"`{option}=`" in TEXT


# ---------------------------------------------------------------------- (d) examples


@dataclass
class Block:
    line: int
    info: str
    text: str


def fenced_blocks(text: str) -> list[Block]:
    """The ``` fenced blocks of `text`, in order, with their 1-based opening line."""
    blocks = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        match = re.match(r"^```(.*)$", lines[i])
        if match:
            start = i
            i += 1
            while i < len(lines) and lines[i] != "```":
                i += 1
            assert i < len(lines), f"docs/language.md:{start + 1}: unclosed code block"
            blocks.append(Block(start + 1, match.group(1).strip(),
                                "\n".join(lines[start + 1:i]) + "\n"))
        i += 1
    return blocks


BLOCKS = fenced_blocks(HAND_WRITTEN)
SHADERS = [(block, BLOCKS[i + 1] if i + 1 < len(BLOCKS) and BLOCKS[i + 1].info == "text output"
            else None)
           for i, block in enumerate(BLOCKS) if block.info.split()[:1] == ["python"]]


def test_the_hand_written_part_has_examples():
    assert len(SHADERS) >= 20


def test_every_output_block_follows_a_shader():
    for i, block in enumerate(BLOCKS):
        if block.info == "text output":
            assert i > 0 and BLOCKS[i - 1].info.startswith("python shader"), \
                f"docs/language.md:{block.line}: an output block must follow a shader block"


@pytest.mark.parametrize("block, output", SHADERS, ids=[f"line{b.line}" for b, _ in SHADERS])
def test_hand_written_example(block, output):
    words = block.info.split()
    where = f"docs/language.md:{block.line}"
    assert words[:2] == ["python", "shader"], (
        f"{where}: mark every Python block `python shader` so the tests check it")
    expected: list[str] = []
    for word in words[2:]:
        assert word.startswith("expect="), f"{where}: unknown block option {word!r}"
        expected += word.removeprefix("expect=").split(",")
    assert all(code in CODES for code in expected), f"{where}: unknown code in {expected}"
    got = [d.code for d in docs.example_diagnostics(block.text)]
    assert got == expected, f"{where}:\n{docs.example_output(block.text)}"
    if expected:
        assert output is not None, f"{where}: show what `shadie check` prints after it"
    if output is not None:
        assert output.text.rstrip("\n") == docs.example_output(block.text), where
