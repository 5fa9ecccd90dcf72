"""The module table, `SHADIE`, of a generated (or hand-written) `.ti.py` module: what the
runtime reads of it, key by key (docs/compiled.md). `emit.py` writes it; the runtime checks
it with `problem(table)` before it reads it, so a hand-written module that lacks a key,
or holds one of another type, is one line naming the key instead of a KeyError inside
`Shader.__init__`; `ModuleTable.read` makes the checked table the runtime reads by
attribute. Imports the standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: 3: a dataset's outside value and whole range are an array its kernels take (arguments.py),
#: not constants compiled in; 2: the kernels take the shader's arrays as arguments; 1 read
#: fields
FORMAT_VERSION = 3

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


class ModuleTableError(ValueError):
    """A module table that lacks a key or holds one of another type (`problem`)."""


@dataclass(frozen=True)
class DatasetEntry:
    """One declared dataset, as the kernels take it: its name, kind, declared path and
    options, and the brick tables its empty-space skipping reads (by query method)."""

    name: str
    kind: str
    path: str
    options: dict
    tables: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "path": self.path,
                "options": self.options, "tables": list(self.tables)}


@dataclass(frozen=True)
class ParamEntry:
    """One declared parameter and where its value lies: `field` ('_u' the float
    uniforms, '_i' the int ones), from `slot`."""

    name: str
    kind: str
    type: str
    #: a number, a boolean, or a vector's components
    default: float | int | bool | tuple[float, ...]
    min: float | None
    max: float | None
    key: str | None
    field: str
    slot: int

    def to_dict(self) -> dict:
        default = list(self.default) if isinstance(self.default, tuple) else self.default
        return {"name": self.name, "kind": self.kind, "type": self.type, "default": default,
                "min": self.min, "max": self.max, "key": self.key, "field": self.field,
                "slot": self.slot}


@dataclass(frozen=True)
class ModuleTable:
    """The module table as the runtime reads it: `emit.py` makes one and writes
    `to_dict()` into the module as `SHADIE`; `read` checks a module's `SHADIE` (format and
    every key) and makes one again. `shadie check --json` reports it too."""

    format: int
    result: str
    datasets: tuple[DatasetEntry, ...]
    params: tuple[ParamEntry, ...]
    compiler: str = ""
    #: lines of the march loops that skip empty space (docs/compiled.md)
    skipping: tuple[int, ...] = ()
    #: datasets whose whole range a skip bound reads (a uniform: `lib.dataset_range`)
    whole_ranges: tuple[str, ...] = ()
    #: whether the shader reads T
    time: bool = True
    #: per 4D dataset whose frames the probe kernel computes, its slots of `ctx.wanted`
    frames_known: dict[str, list[int]] = field(default_factory=dict)

    @classmethod
    def read(cls, table: object) -> ModuleTable:
        """The table of a module's `SHADIE`; a `ModuleTableError` naming the key that is
        missing or of another type."""
        if isinstance(table, dict) and table.get("format") != FORMAT_VERSION:
            raise ModuleTableError(
                f"a module of format {table.get('format')!r}; this shadie-ti runs format "
                f"{FORMAT_VERSION} (its kernels take the shader's arrays as arguments, "
                f"docs/compiled.md): write it again from `shadie compile`")
        wrong = problem(table)
        if wrong:
            raise ModuleTableError(wrong)
        assert isinstance(table, dict)
        return cls(
            format=table["format"], result=table["result"],
            datasets=tuple(DatasetEntry(d["name"], d["kind"], d["path"], d["options"],
                                        tuple(d.get("tables", ()))) for d in table["datasets"]),
            params=tuple(ParamEntry(p["name"], p["kind"], p["type"],
                                    tuple(p["default"]) if isinstance(p["default"], list)
                                    else p["default"], p["min"], p["max"], p["key"],
                                    p["field"], p["slot"]) for p in table["params"]),
            compiler=table.get("compiler", ""), skipping=tuple(table.get("skipping", ())),
            whole_ranges=tuple(table.get("whole_ranges", ())), time=table.get("time", True),
            frames_known={k: list(v) for k, v in table.get("frames_known", {}).items()})

    def to_dict(self) -> dict:
        """The table as `SHADIE` holds it (plain data: a module's literal)."""
        table = {"format": self.format, "compiler": self.compiler, "result": self.result,
                 "datasets": [d.to_dict() for d in self.datasets],
                 "params": [p.to_dict() for p in self.params],
                 "skipping": list(self.skipping), "whole_ranges": list(self.whole_ranges),
                 "time": self.time}
        if self.frames_known:
            table["frames_known"] = self.frames_known
        return table

    def dataset(self, name: str) -> DatasetEntry:
        return next(d for d in self.datasets if d.name == name)
