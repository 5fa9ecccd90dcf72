"""Change detectors for the code generator: its output, compared exactly with files a
person reviewed once.

`tests/golden/<case>.py -> <case>.ti.py`. A failure says the generated code changed, not
that it is wrong, and a pass says it did not change, not that it is right: whether the
code computes what the language means is tested by rendering against independent
references (tests/test_shaders_render.py, test_render.py, test_queries.py). After a
deliberate change to the generator, refresh the files with `pytest tests/test_golden.py
--update-golden` and review the diff like any other change.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from shadie_ti.pipeline import compile
from shadie_ti.to_taichi import emit

GOLDEN = Path(__file__).parent / "golden"
CASES = sorted(p for p in GOLDEN.glob("*.py") if not p.name.endswith(".ti.py"))


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_generated_code_unchanged_since_reviewed(case, request):
    generated = emit(compile(case).typed)
    expected_path = case.with_suffix(".ti.py")
    if request.config.getoption("--update-golden"):
        expected_path.write_text(generated, encoding="utf-8")
    assert expected_path.exists(), f"run with --update-golden to create {expected_path.name}"
    assert generated == expected_path.read_text(encoding="utf-8")


def test_there_are_at_least_four_cases():
    assert len(CASES) >= 4


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_generation_is_deterministic(case):
    assert emit(compile(case).typed) == emit(compile(case).typed)


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_every_shader_line_with_code_is_cited(case):
    """Each generated statement line of the functions names the shader line it came from."""
    generated = emit(compile(case).typed)
    tree = ast.parse(generated)
    lines = generated.splitlines()
    build = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "build")
    for func in build.body:
        if not (isinstance(func, ast.FunctionDef) and func.decorator_list
                and ast.unparse(func.decorator_list[0]) == "ti.func"):
            continue
        for node in ast.walk(func):
            if isinstance(node, ast.stmt) and node is not func and not isinstance(
                    node, ast.Return):
                assert "# shader line " in lines[node.lineno - 1], lines[node.lineno - 1]
    cited = {int(line.rsplit(" ", 1)[1]) for line in lines if "# shader line " in line}
    source = case.read_text().splitlines()
    declaration = re.compile(r"^\w+ = (data\w+|\w+_param)\(")
    body_lines = {i for i, text in enumerate(source, 1) if text.strip()
                  and not text.lstrip().startswith(("#", "def "))
                  and not declaration.match(text)}
    assert body_lines <= cited, sorted(body_lines - cited)


def test_user_names_are_mangled():
    source = "ti = 1.0\n_sl = 2.0\nself = ti + _sl\n__import__ = self\nreturn __import__\n"
    generated = emit(compile("names.py", source=source).typed)
    assert "u_ti = 1.0" in generated and "u___import__ = u_self" in generated
    assert "\n        ti = " not in generated


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_golden_case_runs(case, tmp_path):
    """The generated modules are not only text: each one compiles in Taichi and renders
    (finite pixels of the right shape; what they show is tested elsewhere)."""
    import numpy as np

    import shadie_ti

    datasets = {}
    for decl in compile(case).module.datasets:
        path = tmp_path / f"{decl.name}.npy"
        shape = {"data3d": (8, 9, 10), "data4d": (3, 8, 9, 10), "data1d_rgba": (16, 4)}[decl.kind]
        np.save(path, np.random.default_rng(0).uniform(0, 1, shape).astype(np.float32))
        datasets[decl.name] = path
    frame = shadie_ti.load(case, datasets=datasets).render(6, 5, yaw=10, pitch=5, time=0.5)
    assert frame.rgba.shape == (5, 6, 4)
    assert np.isfinite(frame.rgba).all()


def test_every_builtin_has_an_implementation():
    """The code generator serves the whole signature table: each callable builtin maps to a
    Taichi function of the library (or to Taichi itself, or to a constructor)."""
    from shadie_ti.ast_types.builtins import BUILTINS, CALLABLE
    from shadie_ti.to_taichi import lib
    from shadie_ti.to_taichi.emit import _ELEMENTWISE

    for name in sorted(CALLABLE):
        kind = BUILTINS[name].kind
        if kind == "elementwise":
            module, _, function = _ELEMENTWISE[name].partition(".")
            assert function and hasattr({"ti": __import__("taichi"), "_sl": lib}[module],
                                        function), name
        elif kind in ("function", "query"):
            assert callable(getattr(lib, name, None)), name
        else:
            assert kind in ("operator", "constructor"), name
