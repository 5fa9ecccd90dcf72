"""Three costs of Taichi 1.7's Python front end, taken away without changing what it makes.

Before Taichi compiles a kernel it transforms the Python AST of the kernel and of every
`@ti.func` call in it (each call is inlined: transformed again). Measured on the shipped
shaders, most of that transform (`Kernel.materialize`, paid on every compile and every
load from the offline cache, in the Python thread) went to two things:

1. `ASTTransformerContext.get_pos_info`, the source position of every node visited (the
   text an error would show), wraps the source line and a caret line with a new
   `textwrap.TextWrapper` each time: a third of the transform. Here the wrapping of a
   line is remembered, and a line of at most 80 printable characters is not wrapped at
   all (it would come back as it is, its trailing blanks dropped); and the whole text of
   a node is remembered, keyed by its place and its lines (a function inlined at several
   places is transformed again at each: a fifth of what was left); the text is the
   same.
2. `kernel_impl._get_tree_and_ctx` reads the function's source with `inspect` (the
   tokenizer) and cleans it line by line for every call site: a fifth. Here the source
   of each code object is read once; the tree is still parsed afresh for each call,
   since the transform writes into it.
3. `kernel_impl._inside_class`, asked by every `@ti.func` and `@ti.kernel` as it is
   defined (is the decorator's caller a class body?), reads the caller's line with
   `inspect.getframeinfo`, which looks the module up among all loaded ones: 3 ms a
   definition, 0.4 s to import the query library. Here the line is read with
   `linecache` from the frame's own file, the line `getframeinfo` reads.

`install()` applies the three (idempotent), and `before_import()` the third already while
Taichi is imported (its own import defines some ninety functions), only to the Taichi
minor version they were read from (pyproject.toml pins taichi < 1.8);
tests/test_frontend_speedups.py holds the texts, the answers and the kernels equal to
Taichi's own.
"""

from __future__ import annotations

import ast
import functools
import linecache
import sys
import textwrap

TAICHI_VERSION = (1, 7)
_WRAPPER = textwrap.TextWrapper(width=80)
#: Taichi's own functions, as they were before `install` (the tests compare with them)
ORIGINALS: dict[str, object] = {}


@functools.lru_cache(maxsize=8192)
def wrapped(text: str) -> tuple[str, ...]:
    """`textwrap.TextWrapper(width=80).wrap(text)`, remembered."""
    if len(text) <= 80 and text.isprintable():
        stripped = text.rstrip()
        return (stripped,) if stripped.strip() else ()
    return tuple(_WRAPPER.wrap(text))


def get_pos_info(self, node) -> str:
    """`ASTTransformerContext.get_pos_info` of Taichi 1.7.4 with `wrapped` for its wraps,
    and each text remembered: a function inlined at many places is transformed again at
    each, its nodes at the same places of the same lines (the key holds those lines)."""
    lineno, end_lineno = node.lineno, node.end_lineno
    if lineno == end_lineno:
        last = lineno
    elif node.__class__.__name__ in ("For", "While", "FunctionDef", "If"):
        last = max(node.body[0].lineno - 1, lineno)
    else:
        last = end_lineno
    return _position_text(
        f'File "{self.file}", line {lineno + self.lineno_offset}, in '
        f'{self.func.func.__name__}:\n', self.indent + node.col_offset,
        self.indent + node.end_col_offset, lineno, end_lineno, last,
        tuple(self.src[lineno - 1:last]))


@functools.lru_cache(maxsize=16384)
def _position_text(msg: str, col_offset: int, end_col_offset: int, lineno: int,
                   end_lineno: int, last: int, lines: tuple[str, ...]) -> str:
    """The text of `get_pos_info`: the node spans `lineno`..`end_lineno` (1-based), shown
    over its `lines` (those of `lineno`..`last`)."""

    def gen_line(code: str, hint: str) -> str:
        hint += " " * (len(code) - len(hint))
        code_lines, hint_lines = wrapped(code), wrapped(hint)
        if not code_lines:
            return "\n\n"
        return "".join(c + "\n" + h + "\n" for c, h in zip(code_lines, hint_lines))

    if lineno == end_lineno:
        hint = " " * col_offset + "^" * (end_col_offset - col_offset)
        return msg + gen_line(lines[0], hint)
    for i in range(lineno - 1, last):
        line = lines[i - lineno + 1]
        end = len(line)
        while end > 0 and (line[end - 1].isspace() or not line[end - 1].isprintable()):
            end -= 1
        first = 0
        while first < len(line) and (line[first].isspace() or not line[first].isprintable()):
            first += 1
        if i == lineno - 1:
            hint = " " * col_offset + "^" * (end - col_offset)
        elif i == end_lineno - 1:
            hint = " " * first + "^" * (end_col_offset - first)
        elif first < end:
            hint = " " * first + "^" * (end - first)
        else:
            hint = ""
        msg += gen_line(line, hint)
    return msg


@functools.lru_cache(maxsize=4096)
def _source(code, func) -> tuple[str | None, list[str], int, str]:
    """The file, source lines (as Taichi cleans them), first line, and the dedented text to
    parse of `func`, whose code is `code` (the key), read as Taichi reads them."""
    from taichi.lang._wrap_inspect import getsourcefile, getsourcelines

    file = getsourcefile(func)
    lines, start = getsourcelines(func)
    src = [textwrap.fill(line, tabsize=4, width=9999) for line in lines]
    return file, src, start, textwrap.dedent("\n".join(src))


def _get_tree_and_ctx(self, excluded_parameters=(), is_kernel=True, arg_features=None,
                      args=None, ast_builder=None, is_real_function=False):
    """`kernel_impl._get_tree_and_ctx` of Taichi 1.7.4, the source read once per code."""
    from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    from taichi.lang.kernel_impl import _get_global_vars

    file, src, start_lineno, text = _source(self.func.__code__, self.func)
    tree = ast.parse(text)
    tree.body[0].decorator_list = []
    global_vars = _get_global_vars(self.func)
    if is_kernel or is_real_function:
        # inject template parameters into globals
        for i in self.template_slot_locations:
            global_vars[self.arguments[i].name] = args[i]
    return tree, ASTTransformerContext(
        excluded_parameters=excluded_parameters, is_kernel=is_kernel, func=self,
        arg_features=arg_features, global_vars=global_vars, argument_data=args,
        src=list(src), start_lineno=start_lineno, file=file, ast_builder=ast_builder,
        is_real_function=is_real_function)


def inside_class(level_of_class_stackframe: int) -> bool:
    """`kernel_impl._inside_class` of Taichi 1.7.4, the caller's line read by `linecache`."""
    from taichi.lang.kernel_impl import _KERNEL_CLASS_STACKFRAME_STMT_RES

    try:
        frame = sys._getframe(level_of_class_stackframe)
    except ValueError:
        return False
    line = linecache.getline(frame.f_code.co_filename, frame.f_lineno).strip()
    return any(pattern.match(line) for pattern in _KERNEL_CLASS_STACKFRAME_STMT_RES)


#: Taichi's `_inside_class`, where `before_import` put the third in place while Taichi
#: was being imported
_EARLY: dict[str, object] = {}


class _KernelImplFinder:
    """Finds `taichi.lang.kernel_impl` as Python would, and puts the third in place the
    moment that module has run: Taichi's own import defines some ninety `@ti.func` and
    `@ti.kernel` after it (0.26-0.31 s to import Taichi, 0.11-0.18 s so)."""

    NAME = "taichi.lang.kernel_impl"

    def find_spec(self, name, path, target=None):
        if name != self.NAME:
            return None
        import importlib.machinery

        _remove_finder()
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            from taichi._lib import core  # (kernel_impl has imported it)

            if (core.get_version_major(), core.get_version_minor()) == TAICHI_VERSION:
                _EARLY["inside_class"] = module._inside_class
                module._inside_class = inside_class

        spec.loader.exec_module = exec_module
        return spec


def _remove_finder() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _KernelImplFinder)]


def before_import() -> None:
    """Called before Taichi is imported (`taichi_start.import_taichi`): the third is put in
    place as Taichi's import runs, for the functions it defines itself. Nothing where
    Taichi is imported already."""
    if "taichi" not in sys.modules and not any(
            isinstance(f, _KernelImplFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _KernelImplFinder())


def install() -> bool:
    """Put the three in place in the Taichi this process imported; whether they are."""
    import taichi as ti
    from taichi.lang import kernel_impl
    from taichi.lang.ast import ast_transformer_utils

    _remove_finder()
    if ORIGINALS:
        return True
    if tuple(ti.__version__[:2]) != TAICHI_VERSION:
        return False
    context = ast_transformer_utils.ASTTransformerContext
    ORIGINALS.update(get_pos_info=context.get_pos_info,
                     get_tree_and_ctx=kernel_impl._get_tree_and_ctx,
                     inside_class=_EARLY.get("inside_class", kernel_impl._inside_class))
    context.get_pos_info = get_pos_info
    kernel_impl._get_tree_and_ctx = _get_tree_and_ctx
    kernel_impl._inside_class = inside_class
    return True
