"""The module table, `SHADIE`, of a generated (or hand-written) `.ti.py` module: what the
runtime reads of it, key by key (docs/compiled.md). `emit.py` writes it; the runtime checks
it with `problem(table)` before it reads it, so a hand-written module that lacks a key,
or holds one of another type, is one line naming the key instead of a KeyError inside
`Shader.__init__`. Imports the standard library only.
"""

from __future__ import annotations

#: key -> (the types it may hold, whether a module must have it)
TABLE: dict[str, tuple[tuple[type, ...], bool]] = {
    "format": ((int,), True),
    "compiler": ((str,), False),
    "result": ((str,), True),
    "datasets": ((list,), True),
    "params": ((list,), True),
    "skipping": ((list,), False),
    "whole_ranges": ((list,), False),
    "time": ((bool,), False),
    "frames_known": ((dict,), False),
}
#: the keys of each entry of 'datasets' ('tables' may be left out: none)
DATASET: dict[str, tuple[type, ...]] = {"name": (str,), "kind": (str,), "path": (str,),
                                       "options": (dict,)}
#: the keys of each entry of 'params'
PARAM: dict[str, tuple[type, ...]] = {
    "name": (str,), "kind": (str,), "type": (str,), "default": (int, float, list, tuple),
    "min": (int, float, type(None)), "max": (int, float, type(None)),
    "key": (str, type(None)), "field": (str,), "slot": (int,)}


def _kinds(types: tuple[type, ...]) -> str:
    return " or ".join("None" if t is type(None) else t.__name__ for t in types)


def _entry(item: object, where: str, keys: dict[str, tuple[type, ...]]) -> str | None:
    if not isinstance(item, dict):
        return f"{where} is not a dict"
    for key, types in keys.items():
        if key not in item:
            return f"{where} has no {key!r}"
        if not isinstance(item[key], types) or isinstance(item[key], bool) and bool not in types \
                and key != "default":
            return f"{where}[{key!r}] is {type(item[key]).__name__}, not {_kinds(types)}"
    return None


def problem(table: object) -> str | None:
    """What is wrong with a module table, in one line naming the key; None if nothing."""
    if not isinstance(table, dict):
        return "SHADIE is not a dict"
    for key, (types, required) in TABLE.items():
        if key not in table:
            if required:
                return f"SHADIE has no {key!r} (docs/compiled.md lists the keys)"
            continue
        if not isinstance(table[key], types) or isinstance(table[key], bool) and \
                bool not in types:
            return f"SHADIE[{key!r}] is {type(table[key]).__name__}, not {_kinds(types)}"
    for n, item in enumerate(table["datasets"]):
        found = _entry(item, f"SHADIE['datasets'][{n}]", DATASET)
        if found:
            return found
    for n, item in enumerate(table["params"]):
        found = _entry(item, f"SHADIE['params'][{n}]", PARAM)
        if found:
            return found
    return None
