"""What the loop analyses (`rays.py`, `skipping.py`) may ask of the code generator
(`emit._Emitter`): the `Emitter` protocol. An analysis that needs something more of it
adds it here first, so the dependency stays visible and type-checked. No Taichi here.
"""

from __future__ import annotations

import ast
from typing import Protocol

from ..ast_types import nodes as n
from ..ast_types.types import Type


class Emitter(Protocol):
    #: datasets whose whole value range a skip bound reads (the module table's
    #: 'whole_ranges')
    whole_ranges: set[str]

    def fresh(self, stem: str) -> str:
        """A new name for a generated temporary (`_s_<stem><n>`)."""
        ...

    def expr(self, e: n.Expr) -> ast.expr:
        """The Taichi expression of a typed shader expression."""
        ...

    def cast_value(self, value: ast.expr, src: Type, dst: Type, copy: bool = False
                   ) -> ast.expr:
        """`value` of type `src` converted to `dst`."""
        ...

    def frame_report(self, dataset: str, pair: str) -> ast.stmt:
        """The statement that reports the 4D frame pair `pair` of `dataset` (the frame a
        render showed)."""
        ...
