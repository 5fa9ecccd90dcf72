"""A shader's parameters as the API sees them: `Param` (what was declared) and
`checked_value` (a value a caller gives, checked against it: the API, `--set`, movies and
the viewer take values through it). Imports the standard library only."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

ParamValue = float | int | bool | tuple[float, ...]


@dataclass
class Param:
    """A declared parameter: its range and key, and the value renders use by default."""

    name: str
    kind: str
    type: str
    default: ParamValue
    min: float | None
    max: float | None
    key: str | None
    field: str
    slot: int

    @property
    def size(self) -> int:
        return len(self.default) if isinstance(self.default, (tuple, list)) else 1


def checked_value(param: Param, value: object) -> ParamValue:
    if param.size > 1:
        wrong = f"parameter '{param.name}' takes {param.size} numbers, not {value!r}"
        if not isinstance(value, Iterable):
            raise ValueError(wrong)
        try:
            items = tuple(float(v) for v in value)
        except TypeError:
            raise ValueError(wrong) from None
        if len(items) != param.size:
            raise ValueError(f"parameter '{param.name}' takes {param.size} numbers, "
                             f"not {len(items)}")
        return items
    if param.kind == "bool_param":
        if isinstance(value, str):
            lowered = value.strip().lower()
            if lowered not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                raise ValueError(f"parameter '{param.name}' is a boolean, not {value!r}")
            return lowered in ("true", "1", "yes", "on")
        return bool(value)
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"parameter '{param.name}' takes a number, not {value!r}") from None
    if param.kind == "int_param":
        if not math.isfinite(number) or abs(number) >= 2**31:
            raise ValueError(f"parameter '{param.name}' is a 32-bit int, not {value!r}")
        if number != int(number):
            raise ValueError(f"parameter '{param.name}' is an int, not {value!r}")
        return int(number)
    return number


def param_values(params: Mapping[str, Param], overrides: Mapping[str, object] | None,
                 shader: str) -> dict[str, ParamValue]:
    """Every parameter's value: its default, or the override given for it, checked; a
    ValueError for a name the shader (`shader`, its file name) does not declare."""
    values = {name: p.default for name, p in params.items()}
    for name, value in (overrides or {}).items():
        if name not in params:
            known = ", ".join(params) or "none"
            raise ValueError(f"{shader} has no parameter '{name}' (its parameters: {known})")
        values[name] = checked_value(params[name], value)
    return values
