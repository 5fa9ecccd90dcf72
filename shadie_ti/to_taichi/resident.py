"""Which frames of a 4D dataset a render reads, known before it runs.

A 4D query `linear_query_4d(ct, P, frame)` blends the two frames around `frame`.
When every 4D query of a dataset has a frame that depends only on `T`, parameters
and literals (through builtin arithmetic and variables assigned once, at the top of
the shader body, from such values), one pair of frames serves the whole image, and
the runtime can keep only the frames a render needs on the device (frames on demand,
docs/data.md): the code generator emits a one-thread kernel, `_s_probe`, that
computes each such frame from the uniforms and writes it to `ctx.wanted`, so the
runtime knows the frames before it launches the render.

A frame that depends on anything else (`S`, `E`, a sample, a query, a user function,
a variable assigned in a loop or a branch) makes the dataset's frames unknown: all of
them stay resident. No Taichi here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..ast_types import nodes as n
from ..ast_types.builtins import BUILTINS
from .rays import parse_query, statement_exprs, target_name, walk_expr, walk_statements

#: predefined names whose value is the same for every pixel of a render
_UNIFORM_PREDEFINED = {"T", "pi"}


@dataclass(frozen=True)
class KnownFrames:
    """For one dataset: the frame expressions of its 4D queries (in order, without
    repeats) and the top-level assignments they read, in body order."""

    dataset: str
    frames: tuple[n.Expr, ...]
    assignments: tuple[n.Assign, ...]


def known_frames(typed: n.TypedModule) -> dict[str, KnownFrames]:
    """The 4D datasets whose frames are known before a render, with how to compute them."""
    body = typed.body
    assigned: dict[str, int] = {}
    for stmt in walk_statements(body):
        if isinstance(stmt, (n.Assign, n.AugAssign)):
            name = target_name(stmt.target)
            assigned[name] = assigned.get(name, 0) + (
                2 if isinstance(stmt, n.AugAssign) or not isinstance(stmt.target, n.Name) else 1)
        elif isinstance(stmt, (n.ForLinspace, n.ForRange)):
            assigned[stmt.var.id] = 2  # a loop variable changes
    uniform: dict[str, n.Assign] = {}
    for stmt in body:  # the top level only: nothing in a loop or a branch
        if isinstance(stmt, n.Assign) and isinstance(stmt.target, n.Name) \
                and assigned.get(stmt.target.id) == 1 and _uniform(stmt.value, uniform):
            uniform[stmt.target.id] = stmt

    sites: dict[str, list[n.Expr]] = {}
    unknown: set[str] = set()
    for stmt in walk_statements(body):
        for expr in statement_exprs(stmt):
            for e in walk_expr(expr):
                dataset, frame = _query_4d(e)
                if dataset is not None and frame is not None:
                    if _uniform(frame, uniform):
                        sites.setdefault(dataset, []).append(frame)
                    else:
                        unknown.add(dataset)
    for instance in typed.instances.values():  # in a function: not followed, all resident
        for stmt in walk_statements(instance.body):
            for expr in statement_exprs(stmt):
                for e in walk_expr(expr):
                    dataset, _ = _query_4d(e)
                    if dataset is not None:
                        unknown.add(dataset)
                        for name, bound in instance.bound_data:
                            if name == dataset:
                                unknown.add(bound)

    found = {}
    for dataset, frames in sites.items():
        if dataset in unknown:
            continue
        distinct: list[n.Expr] = []
        for frame in frames:
            if all(_key(frame) != _key(other) for other in distinct):
                distinct.append(frame)
        needed: set[str] = set()
        for frame in distinct:
            needed |= _reads(frame, uniform)
        assignments = tuple(s for name, s in uniform.items() if name in needed)
        found[dataset] = KnownFrames(dataset, tuple(distinct), assignments)
    return found


def _query_4d(e: n.Expr) -> tuple[str | None, n.Expr | None]:
    if not isinstance(e, n.Call):
        return None, None
    parsed = parse_query(e.func)
    if parsed is None or not parsed[2]:
        return None, None
    data = e.args[0]
    assert isinstance(data, n.Name)
    return data.id, e.args[-1]


def _uniform(e: n.Expr, uniform: dict[str, n.Assign]) -> bool:
    for x in walk_expr(e):
        if isinstance(x, n.Name):
            if x.ref in ("param", "data") or (x.ref == "predefined"
                                              and x.id in _UNIFORM_PREDEFINED):
                continue  # a dataset itself is only read by queries (rejected) or frame_count
            if x.ref == "var" and x.id in uniform:
                continue
            return False
        if isinstance(x, n.Call):
            builtin = BUILTINS.get(x.func)
            if builtin is None or builtin.kind == "query":
                return False
    return True


def _reads(e: n.Expr, uniform: dict[str, n.Assign]) -> set[str]:
    """The uniform variables `e` reads, through the assignments of others."""
    out: set[str] = set()
    todo = [e]
    while todo:
        for x in walk_expr(todo.pop()):
            if isinstance(x, n.Name) and x.ref == "var" and x.id not in out:
                out.add(x.id)
                todo.append(uniform[x.id].value)
    return out


def _key(e: object) -> object:
    """Equal for the same expression written twice (spans differ)."""
    if isinstance(e, tuple):
        return tuple(_key(x) for x in e)
    if not dataclasses.is_dataclass(e) or isinstance(e, type):
        return e
    return (type(e).__name__,) + tuple(_key(getattr(e, f.name)) for f in dataclasses.fields(e)
                                       if f.name not in ("span", "type"))
