"""The shader's parameters as the viewer's controls (no Taichi, no window).

Each scalar parameter is one control; a vector parameter is one control per
component (`light.x`, `light.y`, ...), so keys and arrows reach every number. A
parameter's declared key selects its (first) control; Tab cycles; Up/Down change the
selected control by a step of 1/100 of its range, Left/Right by 1/1000 (ints by 1,
booleans toggle). Values are clamped to the declared range, typed ones too.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..params import ParamValue

COARSE, FINE = 100.0, 1000.0


@dataclass(frozen=True)
class Control:
    param: str
    component: int | None  # None for a scalar parameter
    kind: str              # 'float', 'int', 'bool'
    lo: float | None
    hi: float | None
    key: str | None

    @property
    def label(self) -> str:
        return self.param if self.component is None else f"{self.param}.{'xyzw'[self.component]}"


def controls_of(params) -> list[Control]:
    """The controls for `Shader.params` (a dict of `runtime.Param`), in declaration order."""
    out = []
    for p in params.values():
        kind = {"int_param": "int", "bool_param": "bool"}.get(p.kind, "float")
        key = p.key.lower() if p.key else None
        if p.size == 1:
            out.append(Control(p.name, None, kind, p.min, p.max, key))
        else:
            out += [Control(p.name, i, kind, p.min, p.max, key if i == 0 else None)
                    for i in range(p.size)]
    return out


class Values:
    """The current parameter values, clamped, and which control is selected."""

    def __init__(self, params, values: Mapping[str, ParamValue]):
        self.params = params
        self.controls = controls_of(params)
        self.values = dict(values)
        self.selected = 0

    def get(self, control: Control) -> float | int | bool:
        value = self.values[control.param]
        if isinstance(value, tuple):  # a vector parameter: a control per component
            assert control.component is not None
            return value[control.component]
        return value

    def set(self, control: Control, value: float | int | bool) -> bool:
        """Set a control's value (clamped); True when it changed."""
        if control.kind == "bool":
            value = bool(value)
        else:
            if control.lo is not None and control.hi is not None:
                value = min(max(value, control.lo), control.hi)
            value = int(round(value)) if control.kind == "int" else float(value)
        if control.component is None:
            changed = self.values[control.param] != value
            self.values[control.param] = value
        else:
            current = self.values[control.param]
            assert isinstance(current, tuple)  # a control with a component is a vector's
            vector = list(current)
            changed = vector[control.component] != value
            vector[control.component] = value
            self.values[control.param] = tuple(vector)
        return changed

    def select_key(self, key: str) -> bool:
        for i, control in enumerate(self.controls):
            if control.key == key:
                self.selected = i
                return True
        return False

    def cycle(self) -> None:
        if self.controls:
            self.selected = (self.selected + 1) % len(self.controls)

    def step(self, direction: int, fine: bool) -> bool:
        """Up/Down (fine: Left/Right) on the selected control; True when it changed."""
        if not self.controls:
            return False
        control = self.controls[self.selected]
        value = self.get(control)
        if control.kind == "bool":
            return self.set(control, not value)
        if control.kind == "int":
            return self.set(control, int(value) + direction)
        span = (control.hi - control.lo) if control.lo is not None and control.hi is not None \
            and control.hi > control.lo else 1.0
        return self.set(control, float(value) + direction * span / (FINE if fine else COARSE))

    def keep_from(self, old: Values) -> None:
        """After a reload: the values of parameters that still exist with the same shape."""
        for name, param in self.params.items():
            before = old.params.get(name)
            if before is None or before.kind != param.kind or before.size != param.size:
                continue
            self.values[name] = old.values[name]
            for control in self.controls:
                if control.param == name:
                    self.set(control, self.get(control))  # clamp to the new range
        if old.controls and old.selected < len(old.controls):
            label = old.controls[old.selected].label
            for i, control in enumerate(self.controls):
                if control.label == label:
                    self.selected = i
