"""The order of a 4D dataset's phases when each phase is a volume of its own: a DICOM
series per phase in one folder (as 4D CT is archived), a folder per phase, an RT Dose
file per phase (docs/data.md, "4D from several series").

`order(phases)` sorts them by the first rule that tells every phase apart:

1. a standard attribute every phase has, with a different value in each:
   NominalPercentageOfRespiratoryPhase, NominalPercentageOfCardiacPhase, TriggerTime,
   TemporalPositionIndex (in that order);
2. a percentage in every SeriesDescription (`CT 4D 30%`, `Phase 30 %`), all different;
3. the phases' names in natural order (`phase_2` before `phase_10`): subfolder or file
   names, or SeriesNumber where the names are series of one folder.

It says which rule ordered them (`shadie info` shows it). No DICOM reading here: the
readers hand over what each phase's header said. Imports the standard library only.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

#: the standard attributes that order phases, in the order they are asked
PHASE_KEYS = ("NominalPercentageOfRespiratoryPhase", "NominalPercentageOfCardiacPhase",
              "TriggerTime", "TemporalPositionIndex")
_PERCENT = re.compile(r"(\d+(?:\.\d+)?)\s*%")
_DIGITS = re.compile(r"(\d+)")


@dataclass(frozen=True)
class Phase:
    """One phase: what names it, and what its header says of its place in the cycle."""

    name: str  # a subfolder's or file's name, or a series' label
    description: str = ""
    attributes: dict[str, float] = field(default_factory=dict)
    #: where names are series of one folder: their SeriesNumber, the fallback order
    number: int | None = None


def description_percent(text: str) -> float | None:
    """The percentage a SeriesDescription names (`CT 4D 30%` -> 30.0), if exactly one."""
    found = _PERCENT.findall(text or "")
    return float(found[0]) if len(found) == 1 else None


def natural_key(name: str) -> tuple:
    """Sort key putting `f2` before `f10`: digit runs compare as numbers, text without
    case; ties (`f01` and `f1`, `F3` and `f3`) are broken by the name itself, so the
    order is total."""
    parts = _DIGITS.split(name)  # text, digits, text, ...: always text at even indices
    return tuple(int(part) if i % 2 else part.casefold() for i, part in enumerate(parts)), name


def order(phases: Sequence[Phase]) -> tuple[list[int], str, list[float | None]]:
    """The phases' indices in order, the rule that ordered them (an attribute's keyword,
    'SeriesDescription %', 'SeriesNumber' or 'name'), and each phase's value under it (in
    the new order; None for names)."""
    count = len(phases)

    def told_apart(values: Sequence[float | None]) -> list[float] | None:
        known = [float(v) for v in values if v is not None]
        return known if len(known) == count and len(set(known)) == count else None

    rules: list[tuple[str, list[float | None]]] = [
        *((k, [p.attributes.get(k) for p in phases]) for k in PHASE_KEYS),
        ("SeriesDescription %", [description_percent(p.description) for p in phases]),
        ("SeriesNumber", [None if p.number is None else float(p.number) for p in phases])]
    for key, values in rules:
        known = told_apart(values)
        if known is not None:
            ranked = sorted(range(count), key=known.__getitem__)
            return ranked, key, [known[i] for i in ranked]
    ranked = sorted(range(count), key=lambda i: natural_key(phases[i].name))
    return ranked, "name", [None] * count


def describe(key: str, value: float | None) -> str:
    """A phase's value as `shadie info` shows it."""
    if value is None:
        return ""
    if key == "TriggerTime":
        return f"{value:g} ms"
    if key.startswith("Nominal") or key == "SeriesDescription %":
        return f"{value:g} %"
    return f"{value:g}"
