"""The front end: shader source -> typed Shadie AST, or diagnostics.

`parse` (Python AST -> our nodes), `infer` (types), `diagnostics` (values and
rendering), `messages` (the registry of codes), `types` (the lattice),
`builtins` (the signature table). Nothing in this package imports Taichi.
"""

from .diagnostics import CompileError, Diagnostic, Sink, render, render_all
from .infer import infer
from .nodes import Module, TypedModule
from .parse import parse

__all__ = ["CompileError", "Diagnostic", "Module", "Sink", "TypedModule", "infer", "parse",
           "render", "render_all"]
