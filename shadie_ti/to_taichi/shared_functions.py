"""The code generator's last pass over a module's functions: which user functions are
compiled once rather than inlined at each call site, and their rewrite for it.

A function instance is marked when it would be inlined at two or more places (counted
through the functions that call it: a function inlined twice inlines its callees twice)
and is worth a call: it queries a volume (3D or 4D) or loops, itself or through a
function it calls. Arithmetic and table lookups (a transfer function) stay inlined
wherever they are called: they compile fast, and a call would cost more than they do.
The marked ones are written as `real_functions.py` says: `@_ctx.function`, typed
parameters, the arrays they read as parameters, and a number that labels them in
Taichi's offline-cache key. No Taichi here: `shadie check` runs the generator without it.
"""

from __future__ import annotations

import ast
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

#: the names a generated function reads context arrays by (`emit._Emitter.module`'s
#: `build`), and the `kernel_arrays` entry each stands for
CONTEXT_NAMES = {"_u": "uniforms", "_i": "int_uniforms", "_s_frames": "frames",
                 "_s_counts": "counters", "_s_wanted": "wanted"}
DATASET_PREFIX = "_d_"


@dataclass(frozen=True)
class Signature:
    """A function instance's Taichi types: of each argument in order (`u_S`, `u_E`, ...)
    and of its result, as source text (`ti.math.vec3`)."""

    arguments: tuple[str, ...]
    result: str


def mark(instances: dict[str, ast.FunctionDef], roots: Sequence[ast.FunctionDef],
         signatures: dict[str, Signature], arrays: Sequence[tuple[str, str, str, int]],
         volumes: set[str], line_tag: str) -> list[str]:
    """Mark and rewrite, in place, the instances (by name) compiled once; `roots` are the
    functions and kernels that call them and are not instances (`_s_shader`, `_s_probe`);
    `arrays` the kernels' arrays (`arguments.kernel_arrays`); `volumes` the names of the
    3D and 4D datasets (queries of others are table lookups); the statements added carry
    the shader line of the function's first one (attribute `line_tag`). The names marked,
    in the order of their labels."""
    everything = [*instances.values(), *roots]
    calls = {id(f): Counter(_called(f, instances)) for f in everything}
    direct = {name: _reads(f) for name, f in instances.items()}
    needs: dict[str, frozenset[str]] = {}
    heavy: dict[str, bool] = {}

    def needs_of(name: str) -> frozenset[str]:
        if name not in needs:
            found = set(direct[name])
            for callee in calls[id(instances[name])]:
                found |= needs_of(callee)
            needs[name] = frozenset(found)
        return needs[name]

    def heavy_of(name: str) -> bool:
        if name not in heavy:
            f = instances[name]
            heavy[name] = (any(n[len(DATASET_PREFIX):] in volumes for n in needs_of(name)
                               if n.startswith(DATASET_PREFIX))
                           or _loops(f) or any(heavy_of(c) for c in calls[id(f)]))
        return heavy[name]

    copies: dict[str, int] = {}
    marked: dict[str, bool] = {}

    def copies_of(name: str) -> int:
        """How many times the instance would be inlined into the kernels."""
        if name not in copies:
            total = 0
            for caller in everything:
                count = calls[id(caller)].get(name, 0)
                if count:
                    caller_name = caller.name if caller.name in instances else None
                    weight = 1 if caller_name is None or marked_of(caller_name) \
                        else copies_of(caller_name)
                    total += count * weight
            copies[name] = total
        return copies[name]

    def marked_of(name: str) -> bool:
        if name not in marked:
            marked[name] = heavy_of(name) and copies_of(name) >= 2
        return marked[name]

    chosen = [name for name in sorted(instances) if marked_of(name)]
    passed = {name: _arrays_read(needs_of(name), arrays) for name in chosen}
    for label, name in enumerate(chosen):
        _rewrite(instances[name], label, signatures[name],
                 [arrays[i][0] for i in passed[name]], passed[name], line_tag)
    for f in everything:
        for node in ast.walk(f):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                    and node.func.id in passed:
                name = node.func.id
                node.args.append(ast.Constant(chosen.index(name)))
                node.args += [_expr(f"ti.static(_ctx.argument({i}))") for i in passed[name]]
    return chosen


def _arrays_read(needs: frozenset[str], arrays: Sequence[tuple[str, str, str, int]]
                 ) -> list[int]:
    """The indices in `arrays` of what a function reads: every array of each dataset it
    names, and the context arrays it names."""
    context = {CONTEXT_NAMES[n] for n in needs if n in CONTEXT_NAMES}
    return [i for i, (_, what, dataset, _) in enumerate(arrays)
            if (DATASET_PREFIX + dataset in needs if dataset else what in context)]


def _called(f: ast.FunctionDef, instances: dict[str, ast.FunctionDef]) -> list[str]:
    return [node.func.id for node in ast.walk(f) if isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name) and node.func.id in instances]


def _reads(f: ast.FunctionDef) -> set[str]:
    """The datasets (`_d_NAME`) and context arrays (`CONTEXT_NAMES`) a function reads."""
    return {node.id for node in ast.walk(f) if isinstance(node, ast.Name)
            and (node.id.startswith(DATASET_PREFIX) or node.id in CONTEXT_NAMES)}


def _loops(f: ast.FunctionDef) -> bool:
    return any(isinstance(node, (ast.For, ast.While)) for node in ast.walk(f))


def _expr(text: str) -> ast.expr:
    return ast.parse(text, mode="eval").body


def _rewrite(f: ast.FunctionDef, label: int, signature: Signature, parameters: list[str],
             indices: list[int], line_tag: str) -> None:
    """`@_ctx.function`, typed, taking `parameters` (arrays `indices`) after `_s_id`,
    binding them first and unbinding them before its one `return`."""
    assert len(f.args.args) == len(signature.arguments), (f.name, signature)
    for arg, annotation in zip(f.args.args, signature.arguments):
        arg.annotation = _expr(annotation)
    f.args.args.append(ast.arg("_s_id", _expr("ti.i32")))
    f.args.args += [ast.arg(p, _expr(f"_ctx.array_type({i})"))
                    for p, i in zip(parameters, indices)]
    f.returns = _expr(signature.result)
    f.decorator_list = [_expr("_ctx.function")]
    line = getattr(f.body[0], line_tag, None) if f.body else None
    enter = ast.Expr(_expr(f"ti.static(_ctx.enter(({''.join(f'{i}, ' for i in indices)}), "
                           f"({''.join(f'{p}, ' for p in parameters)})))"))
    # labels the function in Taichi's offline-cache key (real_functions.py)
    labelled = ast.Assign([ast.Name("_s_label", ast.Store())], ast.Constant(label))
    leave = ast.Expr(_expr("ti.static(_ctx.leave())"))
    assert isinstance(f.body[-1], ast.Return), f.name
    f.body = [enter, labelled, *f.body[:-1], leave, f.body[-1]]
    if line is not None:
        for stmt in (enter, labelled, leave):
            setattr(stmt, line_tag, line)
