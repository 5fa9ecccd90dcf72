"""What README.md and docs/ say of the code, checked against the code: every option a
`shadie COMMAND ... --option` line names is an option of that command, and every
environment variable the docs name is read (ours by shadie_ti, Taichi's by Taichi, the
test knobs by the tests or the Makefile). A renamed option or a variable the code no
longer reads fails here, not in a user's hands."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: `shadie NAME`, not `shadie mip.py` (the viewer of a shader)
COMMAND = re.compile(r"\bshadie ([a-z][a-z-]*)\b(?![.\w])")
OPTION = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*)")
VARIABLE = re.compile(r"\b((?:SHADIE|TI)_[A-Z0-9_]+|[A-Z]+_FUZZ_[A-Z_]+|FUZZ_[A-Z_]+|"
                      r"MEMORY_FORMATS)\b")


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def _source(folder: str, pattern: str = "*.py") -> str:
    return "\n".join(_text(p) for p in sorted((ROOT / folder).rglob(pattern)))


def command_options() -> dict[str, set[str]]:
    """Each `shadie` command's option strings, from the parser the CLI runs."""
    import argparse

    from shadie_ti.cli import _parser

    parser = _parser()
    found: dict[str, set[str]] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found[name] = {o for a in sub._actions for o in a.option_strings}
    return found


def documented_options() -> list[tuple[str, int, str, str]]:
    """(file, line, command, option) for each option after a `shadie COMMAND` on a line,
    up to the next command, a comment (`#`), the end of its inline code span or of the
    line."""
    out = []
    for path in DOCS:
        for number, line in enumerate(_text(path).splitlines(), 1):
            commands = list(COMMAND.finditer(line))
            spans = [m.span() for m in re.finditer(r"`[^`]*`", line)]
            for n, match in enumerate(commands):
                end = commands[n + 1].start() if n + 1 < len(commands) else len(line)
                end = min([end, *(b for a, b in spans if a < match.start() < b)])
                segment = line[match.end():end].split(" # ", 1)[0]
                for option in OPTION.findall(segment):
                    out.append((path.name, number, match.group(1), option))
    return out


def test_every_option_the_docs_give_a_command_is_one_of_its_options():
    options = command_options()
    named = documented_options()
    assert len(named) > 40  # the docs show their commands with options
    wrong = [f"{file}:{line}: shadie {command} {option}" for file, line, command, option in
             named if command in options and option not in options[command] | {"--help"}]
    assert wrong == [], wrong


def test_every_command_the_docs_name_exists():
    options = command_options()
    named = {m.group(1) for path in DOCS for m in COMMAND.finditer(_text(path))}
    # words after "shadie " that are prose, not commands
    prose = {"ti", "command", "commands", "is", "and", "to", "reads", "itself", "the"}
    assert sorted(named - set(options) - prose) == []


def _taichi_reads(name: str) -> bool:
    """Whether Taichi reads TI_NAME: each of its settings `key` is read from TI_KEY
    (`taichi.lang.misc`), the settings named in its compiled core; or the name itself."""
    import taichi

    folder = Path(taichi.__file__).parent
    key = name[len("TI_"):].lower().encode()
    for path in folder.rglob("*"):
        if path.suffix in (".py", ".so") and path.is_file():
            data = path.read_bytes()
            if key in data or name.encode() in data:
                return True
    return False


@pytest.mark.parametrize("name", sorted({m for path in DOCS
                                         for m in VARIABLE.findall(_text(path))}))
def test_every_environment_variable_the_docs_name_is_read(name):
    ours = _source("shadie_ti")
    if name.startswith("SHADIE_"):
        assert f'"{name}"' in ours, f"{name}: named in the docs, read nowhere in shadie_ti"
    elif name.startswith("TI_"):
        assert f'"{name}"' in ours or _taichi_reads(name), f"{name}: Taichi reads no such"
    else:  # a knob of the tests and `make fuzz`
        assert name in _source("tests") + _text(ROOT / "Makefile"), name
