"""User functions compiled once, not once per call site: Taichi's real functions.

A `@ti.func` is inlined: a shader function called at two places is transformed,
optimised and compiled twice (docs/compiled.md, "What inlining costs"). The code
generator marks the user functions that would be inlined at two or more places and read a
dataset or loop (`emit.py`: `_Emitter.real_functions`) with `@_ctx.function`; on the CPU
that is `@ti.real_func`, compiled once and called, elsewhere `@ti.func` as before (Taichi
1.7's SPIR-V back end cannot compile real functions, and on CUDA they are not measured).

A real function cannot read its kernel's arguments, so it takes the device arrays it
reads as parameters of its own, typed from the arrays (`ArrayPassing.array_type`), and
binds them on entry (`enter`) as the kernel binds its own (`fields.Context.bind`); a call
passes the caller's (`argument`). Two more parameters make Taichi's offline cache safe:
Taichi keys a kernel by its frontend AST, with each real function's body listed in the
order of the functions' addresses in memory and call sites naming a function by the
order it was met, so two shaders whose functions' bodies were swapped could share a key.
Every real function therefore takes its number as an argument (`_s_id`, a constant at
each call) and writes it into its body (`_s_label`): each body and each call site says
which function it is.

`install()` mends one fault of Taichi 1.7.4 real functions: a `@ti.func` called from
one (every query of the library) is built into the kernel's AST, not the function's
(`Func.__call__` asks `current_kernel` for the builder instead of `compiling_callable`,
as every other part of the front end does), which crashes the compiler or the process.
"""

from __future__ import annotations

import inspect
import os
import textwrap

#: the line of `Func.__call__` that `install` corrects, and what it becomes
_WRONG_BUILDER = "ast_builder=impl.get_runtime().current_kernel.ast_builder(),"
_RIGHT_BUILDER = "ast_builder=impl.get_runtime().compiling_callable.ast_builder(),"
#: set to 0, every user function is inlined (`@ti.func`), as before real functions
ENVIRONMENT = "SHADIE_REAL_FUNCTIONS"
_installed: bool | None = None


def install() -> bool:
    """Correct `Func.__call__` in the Taichi this process imported (idempotent); whether
    real functions can be used (Taichi 1.7, with the line found as it was read)."""
    global _installed
    if _installed is not None:
        return _installed
    import taichi as ti
    from taichi.lang import kernel_impl

    from .frontend_speedups import TAICHI_VERSION  # the minor version both were read from

    _installed = False
    if tuple(ti.__version__[:2]) != TAICHI_VERSION:
        return False
    source = textwrap.dedent(inspect.getsource(kernel_impl.Func.__call__))
    if source.count(_WRONG_BUILDER) != 1:
        return False
    namespace: dict[str, object] = {}
    code = compile(source.replace(_WRONG_BUILDER, _RIGHT_BUILDER),
                   kernel_impl.__file__, "exec")
    exec(code, vars(kernel_impl), namespace)  # noqa: S102 - Taichi's own source, one line changed
    kernel_impl.Func.__call__ = namespace["__call__"]
    _installed = True
    return True


def wanted(arch) -> bool:
    """Whether a shader's real functions are compiled as such on `arch` (a Taichi arch):
    the CPU's LLVM back ends, unless `SHADIE_REAL_FUNCTIONS=0`."""
    import taichi as ti

    if os.environ.get(ENVIRONMENT, "1").strip() == "0":
        return False
    return arch in (ti.x64, ti.arm64) and install()


class ArrayPassing:
    """The device arrays of a kernel (`refs`, `fields.Context`'s order) as the real
    functions it calls take them: what the generated code's `_ctx.function`,
    `_ctx.array_type`, `_ctx.enter`, `_ctx.leave` and `_ctx.argument` do."""

    def __init__(self, refs, real: bool):
        self.refs = refs
        self.real = real
        self._saved: list[list] = []

    def function(self, fn):
        """The decorator of a function the generator marked: compiled once (a real
        function) where `real`, else inlined."""
        import taichi as ti

        return ti.real_func(fn) if self.real else ti.func(fn)

    def array_type(self, index: int):
        """The annotation of array parameter `index`: its element type and dimensions
        (a real function's parameters are typed), or a template (inlined: the caller's
        array itself)."""
        import taichi as ti

        if not self.real:
            return ti.template()
        array = self.refs[index].array
        n = getattr(array, "n", None)
        dtype = array.dtype if n is None else ti.types.vector(n, array.dtype)
        return ti.types.ndarray(dtype=dtype, ndim=len(array.shape))

    def enter(self, indices: tuple[int, ...], arguments: tuple) -> None:
        """A marked function's first statement while Taichi compiles it: its array
        parameters stand for the arrays `indices`; any other array it read would be an
        error naming it (`DeviceArray`), not a read of the kernel's argument."""
        self._saved.append([ref._argument for ref in self.refs])
        for ref in self.refs:
            ref._argument = None
        for index, argument in zip(indices, arguments, strict=True):
            self.refs[index]._argument = argument

    def leave(self) -> None:
        """Its last statement before `return`: the caller's arrays again."""
        for ref, argument in zip(self.refs, self._saved.pop()):
            ref._argument = argument

    def argument(self, index: int):
        """At a call: what array `index` stands for in the caller."""
        argument = self.refs[index]._argument
        if argument is None:
            raise RuntimeError(f"a function call passes array {index}, which its caller "
                               f"does not take (emit.py: array_needs)")
        return argument
