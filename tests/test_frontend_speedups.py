"""The three costs of Taichi's front end taken away (shadie_ti/to_taichi/frontend_speedups.py)
give what Taichi's own functions give: the same position texts, the same trees and
source, the same answer to "is this defined in a class body". Every other test compiles
its kernels with them in place."""

from __future__ import annotations

import ast
import textwrap

from hypothesis import given
from hypothesis import strategies as st

import shadie_ti.to_taichi.lib  # noqa: F401 - installs the speedups, as every render does
from shadie_ti.to_taichi import frontend_speedups as fs
from shadie_ti.to_taichi import lib

LINE = st.text(alphabet=" \tab^()=,.:#é\x0b", max_size=140)


@given(LINE)
def test_wrapped_is_textwraps_wrap(text):
    assert list(fs.wrapped(text)) == textwrap.TextWrapper(width=80).wrap(text)


def _contexts(function):
    """Taichi's tree and context of a `@ti.func`, by Taichi's own function and ours."""
    func = function.func
    theirs = fs.ORIGINALS["get_tree_and_ctx"](func, is_kernel=False)
    ours = fs._get_tree_and_ctx(func, is_kernel=False)
    return theirs, ours


def test_the_tree_and_source_are_taichis():
    assert fs.ORIGINALS, "installed at the import of the query library"
    for function in (lib.chunk_range, lib._cubic, lib.phong, lib.linspace_count):
        (tree, ctx), (tree2, ctx2) = _contexts(function)
        assert ast.dump(tree) == ast.dump(tree2)
        assert (ctx.src, ctx.file, ctx.lineno_offset) == (ctx2.src, ctx2.file,
                                                          ctx2.lineno_offset)


def test_the_position_of_every_node_is_taichis():
    original = fs.ORIGINALS["get_pos_info"]
    checked = 0
    for function in (lib.chunk_range, lib._cubic_gradient, lib._gradient_plane, lib.iv_div,
                     lib.frame_pair):
        (tree, ctx), _ = _contexts(function)
        nodes = [n for n in ast.walk(tree) if isinstance(n, (ast.stmt, ast.expr))]
        for node in nodes + nodes:  # the second time, the texts remembered
            assert fs.get_pos_info(ctx, node) == original(ctx, node)
            checked += 1
        # the same places in other lines (a comment changed): the texts of the new lines
        ctx.src = [line + "  # changed" if line.strip() else line for line in ctx.src]
        for node in nodes:
            assert fs.get_pos_info(ctx, node) == original(ctx, node)
    assert checked > 1000


def _ask(check):
    """`check` asked as `func` asks it (three frames up: the caller of the decorator)."""
    return (lambda: check(3))()


def _base(answers: list, *found: bool) -> type:
    answers.extend(found)
    return object


def test_inside_class_is_taichis():
    original = fs.ORIGINALS["inside_class"]
    answers: list[bool] = []

    class Probe(_base(answers, _ask(fs.inside_class), _ask(original))):  # a class line
        here = (_ask(fs.inside_class), _ask(original))  # a line of a class body

    assert answers == [True, True]
    assert Probe.here[0] == Probe.here[1]
    assert _ask(fs.inside_class) is _ask(original) is False
    assert fs.inside_class(10_000) is False  # no such frame


def test_inside_class_is_ours_while_taichi_is_imported():
    """`taichi_start.import_taichi` puts the third in place as Taichi's import runs (its
    own ninety functions ask it): in a fresh process, Taichi's `_inside_class` is ours
    before `install`, and the one `ORIGINALS` keeps is Taichi's."""
    import subprocess
    import sys

    probe = textwrap.dedent("""\
        import sys
        from shadie_ti.taichi_start import import_taichi
        import_taichi()
        from taichi.lang import kernel_impl
        from shadie_ti.to_taichi import frontend_speedups as fs
        assert kernel_impl._inside_class is fs.inside_class
        assert not fs.ORIGINALS and not any(isinstance(f, fs._KernelImplFinder)
                                            for f in sys.meta_path)
        fs.install()
        assert fs.ORIGINALS["inside_class"].__module__ == "taichi.lang.kernel_impl"
        print("ok")
        """)
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=120)
    assert done.stdout.strip() == "ok", done.stderr
