"""Emit: a typed Shadie module -> the Python source of a Taichi module.

Steps:
1. Lay out the parameters in two uniform fields (`_u`: f32, slot 0 is the time
   T, then float parameters component by component; `_i`: i32, int and bool
   parameters) and record the layout in the module's `SHADIE` table.
2. Translate each function instance and the shader body into a `@ti.func`,
   statement by statement, as `ast` nodes:
   - returns are lowered (Taichi 1.7 rejects `return` inside non-static
     control flow): `_s_result` / `_s_done`, a `break` out of loops, and the
     statements after a returning statement guarded by `if _s_done == 0` (past
     MAX_GUARDS of them, the body runs in a loop of one iteration instead);
   - `linspace` runs on an integer counter (docs/language.md), `range` likewise, and
     `while` is capped at 2^20 iterations;
   - every coercion is already an explicit `Cast` node and becomes `ti.cast`
     or a vector constructor; swizzle stores become component stores.
3. Wrap them in `build(_ctx)`, which binds datasets and uniforms from the
   runtime context and returns the one `@ti.kernel` over the image; the
   kernel calls the package's footer (camera, clipping, result -> RGBA).
4. `ast.unparse`, then append to every generated line of a function the
   comment `# shader line N` naming the line it came from, so a Taichi error
   can be reported at the user's line.

User names are mangled with `u_`, compiler names use `_s_`, `_f<n>_`, `_d_`;
strings only enter as constants. The output depends only on the typed module,
so it is deterministic (golden files in tests/golden). No Taichi import here.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from typing import TypeVar

from ..ast_types import nodes as n
from ..ast_types.builtins import BUILTINS
from ..ast_types.types import FLOAT, INT, UNTYPED, DataType, Scalar, Type, Vec
from ..version import __version__
from . import resident, shared_functions, skipping
from .arguments import kernel_arrays
from .module_table import FORMAT_VERSION, DatasetEntry, ModuleTable, ParamEntry
from .rays import LoopFacts, RayFinder, RaySite, parse_query

WHILE_CAP = 2**20
#: `if _s_done == 0:` guards nested in a function before its body runs in a loop instead
MAX_GUARDS = 16
LINE_TAG = "shadie_line"

_ELEMENTWISE = {
    "abs": "ti.abs", "floor": "ti.floor", "ceil": "ti.ceil", "sqrt": "ti.sqrt", "exp": "ti.exp",
    "log": "ti.log", "sin": "ti.sin", "cos": "ti.cos", "tan": "ti.tan", "asin": "ti.asin",
    "acos": "ti.acos", "fract": "_sl.fract", "atan": "_sl.atan", "sign": "_sl.sign",
    "clamp": "_sl.clamp", "mix": "_sl.mix", "step": "_sl.step", "smoothstep": "_sl.smoothstep",
    "fmod": "_sl.fmod",
}
_BINOPS = {"+": ast.Add, "-": ast.Sub, "*": ast.Mult, "/": ast.Div, "//": ast.FloorDiv,
           "%": ast.Mod, "**": ast.Pow}
_CMPOPS = {"==": ast.Eq, "!=": ast.NotEq, "<": ast.Lt, "<=": ast.LtE, ">": ast.Gt, ">=": ast.GtE}


@dataclass(frozen=True)
class ParamSlot:
    name: str
    field: str  # '_u' (f32) or '_i' (i32)
    slot: int
    size: int


def layout_params(module: n.Module) -> dict[str, ParamSlot]:
    """Slots of the parameters in the two uniform fields; `_u[0]` is the time T."""
    slots: dict[str, ParamSlot] = {}
    next_float, next_int = 1, 0
    for p in module.params:
        if p.kind in ("int_param", "bool_param"):
            slots[p.name] = ParamSlot(p.name, "_i", next_int, 1)
            next_int += 1
        else:
            size = len(p.default) if isinstance(p.default, tuple) else 1
            slots[p.name] = ParamSlot(p.name, "_u", next_float, size)
            next_float += size
    return slots


def emit(typed: n.TypedModule, skip: bool = True, count_samples: bool = False) -> str:
    """The generated module's source for a typed shader. `skip=False` leaves out
    empty-space skipping (every sample is evaluated), for comparison; `count_samples`
    makes every linspace loop count the samples it evaluates and skips (into
    `ctx.counters`: slower, for tests and benchmarks)."""
    return emit_with_table(typed, skip, count_samples)[0]


def emit_with_table(typed: n.TypedModule, skip: bool = True, count_samples: bool = False
                    ) -> tuple[str, ModuleTable]:
    """`emit`'s source and the module table it writes into it as `SHADIE`."""
    emitter = _Emitter(typed, skip, count_samples)
    text = emitter.module()
    assert emitter.table is not None
    return text, emitter.table


# ---------------------------------------------------------------------- ast helpers

_S = TypeVar("_S", bound=ast.stmt)


def _name(id_: str, ctx: ast.expr_context | None = None) -> ast.Name:
    return ast.Name(id_, ctx or ast.Load())


def _attr(dotted: str) -> ast.expr:
    head, *rest = dotted.split(".")
    node: ast.expr = _name(head)
    for part in rest:
        node = ast.Attribute(node, part, ast.Load())
    return node


def _call(func: str, *args: ast.expr) -> ast.Call:
    return ast.Call(_attr(func), list(args), [])


def _const(value: bool | int | float | str | None) -> ast.Constant:
    return ast.Constant(value)


def _assign(target: str | ast.expr, value: ast.expr) -> ast.Assign:
    node = _name(target, ast.Store()) if isinstance(target, str) else target
    return ast.Assign([node], value, lineno=0)


def _tuple_assign(targets: tuple[str, ...], value: ast.expr) -> ast.Assign:
    store = ast.Tuple([_name(t, ast.Store()) for t in targets], ast.Store())
    return ast.Assign([store], value, lineno=0)


def _tagged(stmt: _S, line: int) -> _S:
    """Tag `stmt`, and the statements inside it that have no line yet, with `line`."""
    for node in ast.walk(stmt):
        if isinstance(node, ast.stmt) and (node is stmt or not hasattr(node, LINE_TAG)):
            setattr(node, LINE_TAG, line)
    return stmt


def _ti_type(t: Type) -> str:
    if isinstance(t, Vec):
        return f"ti.math.{'vec' if t.elem == 'float' else 'ivec'}{t.size}"
    return "ti.f32" if t == FLOAT else "ti.i32"


def _zero(t: Type) -> ast.expr:
    if isinstance(t, Vec):
        return _call(_ti_type(t), _const(0.0 if t.elem == "float" else 0))
    return _const(0.0 if t == FLOAT else 0)


def _user(id_: str) -> str:
    return f"u_{id_}"


def _contains_return(stmt: n.Stmt) -> bool:
    if isinstance(stmt, n.Return):
        return True
    if isinstance(stmt, n.If):
        return any(map(_contains_return, stmt.body + stmt.orelse))
    if isinstance(stmt, (n.ForLinspace, n.ForRange, n.While)):
        return any(map(_contains_return, stmt.body))
    return False


class _Emitter:
    def __init__(self, typed: n.TypedModule, skip: bool = True, count_samples: bool = False):
        self.typed = typed
        self.skip = skip
        self.count_samples = count_samples
        #: query calls of voxel rays: id(call) -> (site, the sample index of its loop)
        self.sites: dict[int, tuple[RaySite, str]] = {}
        #: per enclosing loop, the flag its `break` sets (chunked loops) or None
        self.break_flags: list[str | None] = []
        #: (dataset, method) of the brick tables the skip plans read
        self.tables: set[tuple[str, str]] = set()
        #: lines of the loops that skip empty space
        self.skipping: list[int] = []
        #: queries a chunk may not need (skipping.py, step 5): id(assign) -> the names of
        #: the chunk's flag and of the value its samples take instead
        self.elided: dict[int, tuple[str, str]] = {}
        #: the datasets whose whole-range bound (`lib.dataset_range`) a skip test reads
        self.whole_ranges: set[str] = set()
        #: parameters read by the function being emitted (its prologue loads them)
        self.params_read: set[str] = set()
        #: the shader reads T somewhere
        self.reads_time = False
        self.reads_jitter = False
        self.instance_calls: list[ast.Call] = []  # each gets u_jitter when the shader reads it
        #: what the function returns right after the loop being emitted, if nothing else
        #: follows it (skipping.py, step 3)
        self.result_after: n.Expr | None = None
        self.module_node = typed.module
        self.slots = layout_params(typed.module)
        self.param_decls = {p.name: p for p in typed.module.params}
        self.instance_names = {key: f"_f{i}_{inst.name}"
                               for i, (key, inst) in enumerate(sorted(typed.instances.items()))}
        self.counter = 0
        #: the module table, once `module()` made it
        self.table: ModuleTable | None = None

    def fresh(self, stem: str) -> str:
        self.counter += 1
        return f"_s_{stem}{self.counter}"

    # ------------------------------------------------------------------ module

    def module(self) -> str:
        m = self.module_node
        functions = []
        for key, inst in sorted(self.typed.instances.items()):
            functions.append(self.function(self.instance_names[key], inst.params,
                                           inst.param_types, inst.body, inst.result))
        functions.append(self.function("_s_shader", (), (), self.typed.body, self.typed.result))
        tables = {d.name: sorted(method for name, method in self.tables if name == d.name)
                  for d in m.datasets}
        declarations = tuple(DatasetEntry(d.name, d.kind, d.path, d.option_dict,
                                          tuple(tables[d.name])) for d in m.datasets)
        #: the kernels' array parameters (arguments.py)
        self.arrays = [parameter for parameter, *_ in kernel_arrays(declarations)]
        known = resident.known_frames(self.typed)
        probe, sites = self.probe(known) if known else (None, {})
        if self.reads_jitter:  # the footer passes the pixel's jitter (footer.pixel_jittered)
            for function in functions:
                function.args.args.insert(2, ast.arg("u_jitter"))
            for call in self.instance_calls:
                call.args.insert(2, _name("u_jitter"))
        # the user functions compiled once rather than at each call (shared_functions.py)
        signatures = {}
        for key, inst in self.typed.instances.items():
            types = [_ti_type(t) for t in inst.param_types if not isinstance(t, DataType)]
            signatures[self.instance_names[key]] = shared_functions.Signature(
                ("ti.math.vec3", "ti.math.vec3", *(("ti.f32",) if self.reads_jitter else ()),
                 *types), _ti_type(inst.result))
        shared_functions.mark(
            {f.name: f for f in functions[:-1]}, [functions[-1], *([probe] if probe else [])],
            signatures, kernel_arrays(declarations),
            {d.name for d in m.datasets if d.kind in ("data3d", "data4d")}, LINE_TAG)
        self.table = table = ModuleTable(
            format=FORMAT_VERSION, compiler=f"shadie-ti {__version__}",
            result=str(self.typed.result), datasets=declarations,
            params=tuple(ParamEntry(p.name, p.kind, str(p.type), p.default, p.min, p.max,
                                    p.key, self.slots[p.name].field, self.slots[p.name].slot)
                         for p in m.params),
            skipping=tuple(sorted(self.skipping)),
            whole_ranges=tuple(sorted(self.whole_ranges)), time=self.reads_time,
            # the 4D frames `_s_probe` computes, per dataset: slots of ctx.wanted
            frames_known=sites)
        build_body: list[ast.stmt] = [
            _assign("_u", _attr("_ctx.uniforms")),
            _assign("_i", _attr("_ctx.int_uniforms")),
        ]
        for d in m.datasets:
            build_body.append(_assign(f"_d_{d.name}", ast.Subscript(
                _attr("_ctx.datasets"), _const(d.name), ast.Load())))
        if self.count_samples:
            build_body.append(_assign("_s_counts", _attr("_ctx.counters")))
        build_body.append(_assign("_s_frames", _attr("_ctx.frames")))
        build_body.extend(functions)
        if probe is not None:
            build_body += [_assign("_s_wanted", _attr("_ctx.wanted")), probe,
                           _assign(ast.Attribute(_name("_ctx"), "probe", ast.Store()),
                                   _name("_s_probe"))]
        build_body.append(self.kernel())
        build_body.append(ast.Return(_name("_s_render")))
        build = ast.FunctionDef("build", ast.arguments([], [ast.arg("_ctx")], None, [], [], None,
                                                       []), build_body, [], None, lineno=0)
        tree = ast.Module([
            ast.Expr(_const(f"Generated by shadie-ti {__version__} from "
                            f"{_display_path(m.path)}: the `shadie compile` form "
                            "(docs/compiled.md). Edits are lost when the shader is "
                            "compiled again.")),
            ast.Import([ast.alias("taichi", "ti")]),
            ast.ImportFrom("shadie_ti.to_taichi", [ast.alias("footer", "_sf"),
                                                   ast.alias("lib", "_sl")], 0),
            _assign("SHADIE", _literal(table.to_dict())),
            build,
        ], [])
        ast.fix_missing_locations(tree)
        return _with_line_comments(tree)

    def kernel(self) -> ast.FunctionDef:
        """`_s_render(out, arrays...)`: one launch over the image; the footer does the
        camera work. Its first statement binds the shader's arrays to its parameters
        (`fields.Context.bind`)."""
        src = (
            "@ti.kernel\n"
            f"def _s_render(out: ti.types.ndarray(dtype=ti.math.vec4, ndim=2), "
            f"{self.array_parameters()}):\n"
            f"    ti.static(_ctx.bind({', '.join(self.arrays)}))\n"
            "    for row, col in ti.ndrange(out.shape[0], out.shape[1]):\n"
            f"        out[row, col] = _sf.{'pixel_jittered' if self.reads_jitter else 'pixel'}"
            f"(_s_shader, _ctx.camera, "
            f"{str(self.typed.result)!r}, row, col, out.shape[0], out.shape[1])\n")
        kernel = ast.parse(src).body[0]
        assert isinstance(kernel, ast.FunctionDef)
        return kernel

    def array_parameters(self) -> str:
        return ", ".join(f"{name}: _sl.ARRAY" for name in self.arrays)

    def probe(self, known: dict[str, resident.KnownFrames]
              ) -> tuple[ast.FunctionDef, dict[str, list[int]]]:
        """`_s_probe()`: the frame pair of every 4D query whose frame depends only on T
        and parameters (resident.py), into `ctx.wanted`, computed as the shader does."""
        self.params_read = set()
        statements: list[ast.stmt] = []
        assigned: set[int] = set()
        sites: dict[str, list[int]] = {}
        writes: list[ast.stmt] = []
        for d in self.module_node.datasets:
            if d.name not in known:
                continue
            for a in known[d.name].assignments:
                if id(a) not in assigned:
                    assigned.add(id(a))
                    statements += [_tagged(x, a.span.line) for x in self.block((a,), loops=0)]
            for frame in known[d.name].frames:
                sites.setdefault(d.name, []).append(len(writes))
                pair = _call("_sl.frame_pair", _name(f"_d_{d.name}"), self.expr(frame))
                writes.append(_tagged(ast.Expr(_call("_sl.store3", _name("_s_wanted"),
                                                     _const(len(writes)), pair)),
                                      frame.span.line))
        loads: list[ast.stmt] = [_assign(_user(p), self.param_value(p))
                                 for p in sorted(self.params_read)]
        line = min((getattr(w, LINE_TAG) for w in writes), default=1)
        header = ast.parse(f"def _s_probe({self.array_parameters()}):\n"
                           f"    ti.static(_ctx.bind({', '.join(self.arrays)}))\n").body[0]
        assert isinstance(header, ast.FunctionDef)
        body = header.body + [_tagged(x, line) for x in loads] + statements + writes
        kernel = ast.FunctionDef("_s_probe", header.args, body, [_attr("ti.kernel")], None,
                                 lineno=0)
        return kernel, sites

    def function(self, name: str, params: tuple[str, ...], types: tuple[Type, ...],
                 body: tuple[n.Stmt, ...], result: Type) -> ast.FunctionDef:
        """One `@ti.func`: the shader body (`_s_shader(u_S, u_E)`) or a function instance."""
        args = [ast.arg("u_S"), ast.arg("u_E")]
        prologue: list[ast.stmt] = []
        for pname, ptype in zip(params, types):
            if isinstance(ptype, DataType):
                continue  # bound to a dataset at this call site: inlined by inference
            args.append(ast.arg(f"_a_{pname}"))
            # a copy, so assigning to the parameter never touches the caller's variable
            prologue.append(_assign(_user(pname), self.cast_value(
                _name(f"_a_{pname}"), ptype, ptype, copy=True)))
        self.params_read = set()
        if _guard_count(body) <= MAX_GUARDS:
            statements = self.block(body, loops=0)
        else:
            # A guard per return would nest deeper than Python parses (100 levels): run the
            # body in a loop of one iteration instead, which a return leaves with `break`.
            self.break_flags.append(None)
            try:
                inner = self.block(body, loops=1)
            finally:
                self.break_flags.pop()
            once = ast.For(_name(self.fresh("once"), ast.Store()), _call("range", _const(1)),
                           inner, [])
            statements = [_tagged(once, body[0].span.line)]
        for pname in sorted(self.params_read):
            prologue.append(_assign(_user(pname), self.param_value(pname)))
        prologue += [_assign("_s_result", _zero(result)), _assign("_s_done", _const(0))]
        line = body[0].span.line if body else 1
        for stmt in prologue:
            _tagged(stmt, line)
        statements = prologue + statements
        statements.append(ast.Return(_name("_s_result")))
        return ast.FunctionDef(name, ast.arguments([], args, None, [], [], None, []),
                               statements, [_attr("ti.func")], None, lineno=0)

    def param_value(self, name: str) -> ast.expr:
        slot = self.slots[name]
        decl = self.param_decls[name]
        read = [ast.Subscript(_name(slot.field), _const(slot.slot + i), ast.Load())
                for i in range(slot.size)]
        if decl.kind == "bool_param":
            return ast.Compare(read[0], [ast.NotEq()], [_const(0)])
        if slot.size > 1:
            return _call(f"ti.math.vec{slot.size}", *read)
        return read[0]

    # ------------------------------------------------------------------ statements

    def block(self, stmts: tuple[n.Stmt, ...], loops: int) -> list[ast.stmt]:
        out: list[ast.stmt] = []
        # Where the next statement goes: after a statement that may return (outside loops),
        # inside `if _s_done == 0:`. A loop, not recursion: a thousand returns in a row
        # must not exhaust Python's stack.
        target, guard_line = out, None
        for i, stmt in enumerate(stmts):
            if guard_line is not None:
                not_done = ast.Compare(_name("_s_done"), [ast.Eq()], [_const(0)])
                guard = _tagged(ast.If(not_done, [], []), guard_line)
                target.append(guard)
                target, guard_line = guard.body, None
            # the loop's skip plan may read what is returned right after it (what follows
            # that return never runs: the compiler warns of it)
            after = stmts[i + 1] if i + 1 < len(stmts) else None
            if isinstance(stmt, n.ForLinspace) and loops == 0 and isinstance(after, n.Return):
                self.result_after = after.value
            target.extend(self.statement(stmt, loops))
            if isinstance(stmt, n.Return):
                break  # what follows in this block never runs
            if not _contains_return(stmt):
                continue
            is_loop = isinstance(stmt, (n.ForLinspace, n.ForRange, n.While))
            if loops and not is_loop:
                continue  # the return inside already left the loop with `break`
            if loops:
                # a return in an inner loop ends this loop too
                done = ast.Compare(_name("_s_done"), [ast.NotEq()], [_const(0)])
                target.append(_tagged(ast.If(done, self.breaking(), []), stmt.span.line))
            else:
                guard_line = stmt.span.line
        return out

    def statement(self, stmt: n.Stmt, loops: int) -> list[ast.stmt]:
        line = stmt.span.line
        out: list[ast.stmt]
        if isinstance(stmt, n.Assign) and id(stmt) in self.elided:
            flag, low = self.elided[id(stmt)]  # the chunk decided every test that reads it
            out = self.assign(stmt.target, _name(low)) + [ast.If(
                _name(flag), self.count(2, _const(1)) or [ast.Pass()],
                self.assign(stmt.target, self.expr(stmt.value)))]
        elif isinstance(stmt, n.Assign):
            out = self.assign(stmt.target, self.expr(stmt.value))
        elif isinstance(stmt, n.AugAssign):
            # x op= v is x = x op v: one path for the operators, int // and % included
            combined = n.BinOp(stmt.op, stmt.target, stmt.value, stmt.span,
                               type=stmt.target.type)
            out = self.assign(stmt.target, self.expr(combined))
        elif isinstance(stmt, n.If):
            body = self.block(stmt.body, loops) or [ast.Pass()]
            orelse = self.block(stmt.orelse, loops)
            out = [ast.If(self.expr(stmt.test), body, orelse)]
        elif isinstance(stmt, n.ForLinspace):
            out = self.linspace(stmt, loops)
        elif isinstance(stmt, n.ForRange):
            out = self.range_loop(stmt, loops)
        elif isinstance(stmt, n.While):
            counter = self.fresh("w")
            guard = ast.If(ast.UnaryOp(ast.Not(), self.expr(stmt.test)), [ast.Break()], [])
            step = ast.AugAssign(_name(counter, ast.Store()), ast.Add(), _const(1))
            body = [_tagged(guard, line), _tagged(step, line)] + self.loop_body(stmt.body, loops)
            out = [_assign(counter, _const(0)),
                   ast.While(ast.Compare(_name(counter), [ast.Lt()], [_const(WHILE_CAP)]),
                             body, [])]
        elif isinstance(stmt, n.Break):
            out = self.breaking()
        elif isinstance(stmt, n.Continue):
            out = [ast.Continue()]
        elif isinstance(stmt, n.Return):
            out = [_assign("_s_result", self.expr(stmt.value)), _assign("_s_done", _const(1))]
            if loops:
                out += self.breaking()
        else:
            assert isinstance(stmt, (n.Pass, n.ExprStmt))
            out = [ast.Pass()]  # an expression statement has no effect: nothing to run
        return [_tagged(s, line) for s in out]

    def assign(self, target: n.Expr, value: ast.expr) -> list[ast.stmt]:
        if isinstance(target, n.Name):
            return [_assign(_user(target.id), value)]
        if isinstance(target, n.Index):
            base = _name(_user(_base_name(target).id), ast.Store())
            return [_assign(ast.Subscript(base, _const(target.index), ast.Store()), value)]
        assert isinstance(target, n.Swizzle)
        base_id = _user(_base_name(target).id)
        indices = target.indices
        if len(indices) == 1:
            return [_assign(ast.Subscript(_name(base_id, ast.Store()), _const(indices[0]),
                                          ast.Store()), value)]
        tmp = self.fresh("v")
        out: list[ast.stmt] = [_assign(tmp, value)]
        for k, i in enumerate(indices):
            out.append(_assign(ast.Subscript(_name(base_id, ast.Store()), _const(i), ast.Store()),
                               ast.Subscript(_name(tmp), _const(k), ast.Load())))
        return out

    def breaking(self) -> list[ast.stmt]:
        """`break` out of the innermost loop; in a chunked loop, say so to the chunk loop."""
        flag = self.break_flags[-1] if self.break_flags else None
        return ([_assign(flag, _const(1))] if flag else []) + [ast.Break()]

    def frame_report(self, dataset: str, pair: str) -> ast.stmt:
        """`ctx.frames[i] = frame` for a 4D frame that serves the whole loop: the viewer
        shows which frame of the breathing cycle is on screen."""
        index = [d.name for d in self.module_node.datasets].index(dataset)
        slot = ast.Subscript(_name("_s_frames"), _const(index), ast.Store())
        return ast.Assign([slot], _call("_sl.frame_position", _name(pair)), lineno=0)

    def count(self, which: int, amount: ast.expr) -> list[ast.stmt]:
        """With `count_samples`: add `amount` to counter 0 (samples evaluated), 1 (skipped)
        or 2 (queries not made: skipping.py, step 5)."""
        if not self.count_samples:
            return []
        slot = ast.Subscript(_name("_s_counts"), _const(which), ast.Load())
        return [ast.Expr(_call("ti.atomic_add", slot, amount))]

    def loop_body(self, body: tuple[n.Stmt, ...], loops: int, flag: str | None = None
                  ) -> list[ast.stmt]:
        self.break_flags.append(flag)
        try:
            return self.block(body, loops + 1)
        finally:
            self.break_flags.pop()

    def linspace(self, stmt: n.ForLinspace, loops: int) -> list[ast.stmt]:
        """`linspace` (docs/language.md) on an integer counter, its moving query points as
        voxel rays
        (rays.py), stepped chunk by chunk with empty-space skipping where the body lets
        it (skipping.py)."""
        # K = floor(n) iterations (0 when n < 1 or not finite), t_k = a + k*(b-a)/(n-1); for
        # whole n the last t is b exactly, as numpy.linspace.
        result, self.result_after = self.result_after, None
        a, b, count, step, total = (self.fresh(s) for s in ("a", "b", "n", "h", "c"))
        line = stmt.span.line
        head: list[ast.stmt] = [_assign(a, self.expr(stmt.start)),
                                _assign(b, self.expr(stmt.stop)),
                _assign(count, self.expr(stmt.count)),
                _assign(step, _call("_sl.linspace_step", _name(a), _name(b), _name(count))),
                _assign(total, _call("_sl.linspace_count", _name(count)))]
        facts = LoopFacts.of(stmt.var.id, stmt.body)
        rays = RayFinder(self, facts, a, step, total).run(stmt.body)
        head += rays.hoisted
        plan = None
        first, end = self.fresh("k"), self.fresh("end")
        level = self.fresh("level") if self.skip and rays.rays else ""
        if self.skip and rays.rays:
            plan = skipping.plan(self, stmt, facts, rays, (a, b, count, step), first, end,
                                 self.typed.instances, result, level=level)
        elided = skipping.elisions(self, stmt, facts, rays, (a, b, count, step), first, end,
                                   self.typed.instances, level, plan.prelude) if plan else []
        for elision in elided:
            self.elided[id(elision.stmt)] = (self.fresh("elide"), self.fresh("low"))
        index = self.fresh("kk") if plan else self.fresh("k")
        for call_id, site in rays.sites.items():
            self.sites[call_id] = (site, index)
        t = _call("_sl.linspace_at", _name(a), _name(b), _name(count), _name(step), _name(index))
        flag = self.fresh("stop") if plan and _breaks(stmt.body) else None
        body: list[ast.stmt] = [_tagged(_assign(_user(stmt.var.id), t), line)]
        body += self.count(0, _const(1))
        body += self.loop_body(stmt.body, loops, flag)
        if plan is None:
            plain = ast.For(_name(index, ast.Store()), _call("range", _name(total)), body, [])
            return [_tagged(s, line) for s in head] + [plain]
        return self.chunked_loop(plan, line, head, body, index, first, end, level, total, flag,
                                 elided)

    def chunked_loop(self, plan: skipping.SkipPlan, line: int, head: list[ast.stmt],
                     body: list[ast.stmt], index: str, first: str, end: str, level: str,
                     total: str, flag: str | None, elided: list[skipping.Elision]
                     ) -> list[ast.stmt]:
        """A linspace loop with a skip plan: chunk by chunk, a chunk skipped where the
        plan's condition holds over it (`linspace`); in a chunk that is stepped, the
        queries it does not need (`elided`) are not made."""
        self.skipping.append(line)
        for dataset, method in plan.tables | {t for e in elided for t in e.tables}:
            self.tables.add((dataset, method))
        # Two levels in one loop: a chunk is a macro brick's samples while `level` is 1,
        # a brick's while it is 0. A macro chunk the condition cannot skip is entered
        # (level 0, its first brick next); past its end the loop goes back to level 1.
        lead = plan.lead
        ray = (_name(f"_d_{lead.dataset}"), *(_name(x) for x in (lead.start, lead.step,
                                                                 lead.inverse)))
        faces, spacing = self.fresh("faces"), self.fresh("spacing")
        mfaces, mspacing, mend = self.fresh("mfaces"), self.fresh("mspacing"), self.fresh("mend")
        up = ast.Compare(_name(level), [ast.NotEq()], [_const(0)])
        chunk: list[ast.stmt] = [ast.If(
            ast.BoolOp(ast.And(), [ast.Compare(_name(level), [ast.Eq()], [_const(0)]),
                                   ast.Compare(_name(first), [ast.GtE()], [_name(mend)])]),
            [_assign(level, _const(1))], [])]
        if plan.stop is not None:  # the result can no longer change: stop the ray
            rest = ast.BinOp(_name(total), ast.Sub(), _name(first))
            chunk += plan.stop_prelude + [ast.If(plan.stop, self.count(1, rest) + [ast.Break()],
                                                 [])]
        chunk.append(ast.If(up, [
            _assign(end, _call("_sl.chunk_end", _name(mfaces), _name(first), _name(total))),
            _assign(mfaces, _call("_sl.chunk_advance", _name(mfaces), _name(mspacing),
                                  _name(end))),
            _assign(mend, _name(end))], [
            _assign(end, _call("_sl.chunk_end", _name(faces), _name(first), _name(mend))),
            _assign(faces, _call("_sl.chunk_advance", _name(faces), _name(spacing),
                                 _name(end)))]))
        chunk += plan.prelude
        skipped = ast.BinOp(_name(end), ast.Sub(), _name(first))
        chunk.append(ast.If(plan.condition, self.count(1, skipped) + [
            _assign(first, _name(end)), ast.Continue()], []))
        chunk.append(ast.If(up, [  # not provably empty: step its bricks
            _assign(level, _const(0)),
            _tuple_assign((faces, spacing), _call("_sl.chunk_steps", *ray, _name(first),
                                                  _attr("_sl.BRICK_BITS"))),
            ast.Continue()], []))
        for elision in elided:  # (level 0 here: the bounds of this brick's samples)
            decided, low = self.elided[id(elision.stmt)]
            chunk += elision.prelude + [_assign(decided, elision.condition),
                                        _assign(low, elision.low)]
        chunk.append(ast.For(_name(index, ast.Store()), _call("range", _name(first), _name(end)),
                             body, []))
        if flag:
            head.append(_assign(flag, _const(0)))
            stop = ast.BoolOp(ast.Or(), [ast.Compare(_name(flag), [ast.NotEq()], [_const(0)]),
                                         ast.Compare(_name("_s_done"), [ast.NotEq()],
                                                     [_const(0)])])
            chunk.append(ast.If(stop, [ast.Break()], []))
        chunk.append(_assign(first, _name(end)))
        head += [
            _tuple_assign((mfaces, mspacing), _call("_sl.chunk_steps", *ray, _const(0),
                                                    _attr("_sl.MACRO_BRICK_BITS"))),
            _tuple_assign((faces, spacing), ast.Tuple([_name(mfaces), _name(mspacing)],
                                                      ast.Load())),
            _assign(level, _const(1)), _assign(mend, _const(0)), _assign(end, _const(0)),
            _assign(first, _const(0))]
        loop = ast.While(ast.Compare(_name(first), [ast.Lt()], [_name(total)]),
                         [_tagged(s, line) for s in chunk], [])
        return [_tagged(s, line) for s in head] + [_tagged(loop, line)]

    def range_loop(self, stmt: n.ForRange, loops: int) -> list[ast.stmt]:
        args = [self.expr(x) for x in stmt.args]
        start, stop, stride = (
            (_const(0), args[0], _const(1)) if len(args) == 1 else
            (args[0], args[1], _const(1)) if len(args) == 2 else tuple(args))
        s0, s1, s2, j = (self.fresh(x) for x in ("start", "stop", "stride", "j"))
        head = [_assign(s0, start), _assign(s1, stop), _assign(s2, stride)]
        value = ast.BinOp(_name(s0), ast.Add(), ast.BinOp(_name(j), ast.Mult(), _name(s2)))
        body: list[ast.stmt] = [_tagged(_assign(_user(stmt.var.id), value), stmt.span.line)]
        body += self.loop_body(stmt.body, loops)
        loop = ast.For(_name(j, ast.Store()), _call("range", _call(
            "_sl.range_count", _name(s0), _name(s1), _name(s2))), body, [])
        return head + [loop]

    # ------------------------------------------------------------------ expressions

    def expr(self, e: n.Expr) -> ast.expr:
        if isinstance(e, n.Const):
            return _const(int(e.value) if isinstance(e.value, bool) else e.value)
        if isinstance(e, n.Name):
            return self.name(e)
        if isinstance(e, n.Cast):
            assert e.value.type is not UNTYPED
            return self.cast_value(self.expr(e.value), e.value.type, e.type)
        if isinstance(e, n.BinOp):
            left, right = self.expr(e.left), self.expr(e.right)
            if e.op in ("min", "max"):
                return _call(f"ti.{e.op}", left, right)
            is_int = e.type is not UNTYPED and _element_name(e.type) == "int"
            if e.op in ("/", "//", "%", "pow", "**") and _python_constant(left):
                # Taichi folds operations on Python numbers in Python, where 0.0 / 0.0 raises:
                # make the left side a Taichi value, so IEEE arithmetic applies (NaN, inf)
                assert e.left.type is not UNTYPED
                left = _call("ti.cast", left, _attr(_ti_type(e.left.type)))
            if e.op in ("pow", "**"):
                return _call("_sl.int_pow" if is_int else "ti.pow", left, right)
            safe_divisor = isinstance(e.right, n.Const) and e.right.value not in (0, -1)
            if e.op in ("//", "%") and is_int and not safe_divisor:
                # integer division by zero traps the CPU: the library defines it instead
                return _call("_sl.int_floordiv" if e.op == "//" else "_sl.int_mod", left, right)
            return ast.BinOp(left, _BINOPS[e.op](), right)
        if isinstance(e, n.UnaryOp):
            op = {"-": ast.USub(), "+": ast.UAdd(), "not": ast.Not()}[e.op]
            return ast.UnaryOp(op, self.expr(e.operand))
        if isinstance(e, n.BoolOp):
            return ast.BoolOp(ast.And() if e.op == "and" else ast.Or(),
                              [self.expr(v) for v in e.values])
        if isinstance(e, n.Compare):
            left, right = self.expr(e.left), self.expr(e.right)
            if isinstance(e.left.type, Vec):
                equal = _call("_sl.vec_equal", left, right)
                return equal if e.op == "==" else ast.UnaryOp(ast.Not(), equal)
            return ast.Compare(left, [_CMPOPS[e.op]()], [right])
        if isinstance(e, n.IfExp):
            return ast.IfExp(self.expr(e.test), self.expr(e.body), self.expr(e.orelse))
        if isinstance(e, n.Call):
            return self.call(e)
        if isinstance(e, n.Swizzle):
            value = self.expr(e.value)
            if len(e.indices) == 1:
                return ast.Subscript(value, _const(e.indices[0]), ast.Load())
            return ast.Attribute(value, "".join("xyzw"[i] for i in e.indices), ast.Load())
        assert isinstance(e, n.Index), e
        return ast.Subscript(self.expr(e.value), _const(e.index), ast.Load())

    def name(self, e: n.Name) -> ast.expr:
        if e.ref == "data":
            return _name(f"_d_{e.id}")
        if e.ref == "predefined":
            if e.id == "T":
                self.reads_time = True
                return ast.Subscript(_name("_u"), _const(0), ast.Load())
            if e.id == "pi":
                return _const(3.141592653589793)
            if e.id == "jitter":
                self.reads_jitter = True
        if e.ref == "param":
            self.params_read.add(e.id)
        return _name(_user(e.id))  # variables, arguments, parameters (loaded in the prologue), S, E

    def cast_value(self, value: ast.expr, src: Type, dst: Type, copy: bool = False) -> ast.expr:
        """`value` of type `src` as a `dst` (the explicit coercions of inference)."""
        if src == dst:
            if not copy:
                return value
            return _call(_ti_type(dst), value) if isinstance(dst, Vec) else \
                _call("ti.cast", value, _attr(_ti_type(dst)))
        if isinstance(dst, Scalar):
            if dst == INT and src == FLOAT:
                return _call("_sl.truncate", value)
            return _call("ti.cast", value, _attr(_ti_type(dst)))
        assert isinstance(dst, Vec)
        if isinstance(src, Vec):  # intN <-> floatN of the same size
            if dst.elem == "int":
                return _call("_sl.truncate", value)
            return _call("ti.cast", value, _attr("ti.f32"))
        elem = Scalar(dst.elem)
        return _call(_ti_type(dst), self.cast_value(value, src, elem))  # broadcast

    def call(self, e: n.Call) -> ast.expr:
        if e.instance is not None:
            args = [_name("u_S"), _name("u_E")] + [
                self.expr(a) for a in e.args if not isinstance(a.type, DataType)]
            call = ast.Call(_name(self.instance_names[e.instance]), args, [])
            self.instance_calls.append(call)
            return call
        if id(e) in self.sites:
            return self.ray_call(e, *self.sites[id(e)])
        args = [self.expr(a) for a in e.args]
        kind = BUILTINS[e.func].kind  # the one table inference also typed this call by
        if kind == "elementwise":
            return _call(_ELEMENTWISE[e.func], *args)
        if kind == "constructor":
            assert e.type is not UNTYPED
            if isinstance(e.type, Scalar):  # float(x), int(x)
                [arg] = e.args
                assert arg.type is not UNTYPED
                return self.cast_value(args[0], arg.type, e.type, copy=True)
            assert isinstance(e.type, Vec)
            if len(e.args) == 1 and e.args[0].type == e.type:
                return _call(_ti_type(e.type), args[0])
            return _call(_ti_type(e.type), *args)
        assert kind in ("function", "query"), e.func  # operators are BinOp nodes
        return _call(f"_sl.{e.func}", *args)


    def ray_call(self, e: n.Call, site: RaySite, index: str) -> ast.expr:
        """A query at sample `index` of a voxel ray (lib.ray_query and its kin)."""
        parsed = parse_query(e.func)
        assert parsed is not None
        method, what, is_4d = parsed
        data = e.args[0]
        assert isinstance(data, n.Name)
        dataset = _name(f"_d_{data.id}")
        point = _call("_sl.ray_point", _name(site.ray.start), _name(site.ray.step), _name(index))
        if site.pair:
            pair: ast.expr = _name(site.pair)
        elif is_4d:
            pair = _call("_sl.frame_pair", dataset, self.expr(e.args[-1]))
        else:
            pair = _call("ti.math.vec3", _const(0.0))
        ray = [point, _name(site.ray.inside), pair, _const(method)]
        if what == "cut":
            scene = [self.expr(a) for a in e.args[1:4]]
            return _call("_sl.ray_query_cut", dataset, *scene, *ray)
        return _call("_sl.ray_gradient" if what == "gradient" else "_sl.ray_query", dataset, *ray)


def _guard_count(stmts: tuple[n.Stmt, ...]) -> int:
    """The `if _s_done == 0:` guards `block` nests for `stmts` outside loops: one for each
    statement that may return and has statements after it."""
    count = 0
    for i, stmt in enumerate(stmts):
        if isinstance(stmt, n.If):
            count += _guard_count(stmt.body) + _guard_count(stmt.orelse)
        if i + 1 < len(stmts) and _contains_return(stmt) and not isinstance(stmt, n.Return):
            count += 1
    return count


def _breaks(body: tuple[n.Stmt, ...]) -> bool:
    """`body` has a `break` of its own loop or a `return`."""
    for stmt in body:
        if isinstance(stmt, (n.Break, n.Return)):
            return True
        if isinstance(stmt, n.If) and _breaks(stmt.body + stmt.orelse):
            return True
        if isinstance(stmt, (n.ForLinspace, n.ForRange, n.While)) and _contains_return(stmt):
            return True
    return False


def _python_constant(node: ast.expr) -> bool:
    """`node` is arithmetic on number literals only, which Taichi would evaluate in Python."""
    if isinstance(node, ast.Constant):
        return True
    if isinstance(node, ast.UnaryOp):
        return _python_constant(node.operand)
    if isinstance(node, ast.BinOp):
        return _python_constant(node.left) and _python_constant(node.right)
    return False


def _element_name(t: Type) -> str:
    return t.elem if isinstance(t, Vec) else str(t)


def _base_name(e: n.Expr) -> n.Name:
    while not isinstance(e, n.Name):
        assert isinstance(e, (n.Swizzle, n.Index)), e  # an assignment target
        e = e.value
    return e


def _literal(value: object) -> ast.expr:
    if isinstance(value, dict):
        return ast.Dict([_literal(k) for k in value], [_literal(v) for v in value.values()])
    if isinstance(value, list):
        return ast.List([_literal(v) for v in value], ast.Load())
    if isinstance(value, (int, float)) and not isinstance(value, bool) and value < 0:
        return ast.UnaryOp(ast.USub(), _const(-value))
    if value is None or isinstance(value, (bool, int, float, str)):
        return _const(value)
    raise TypeError(f"not a literal: {value!r}")


def _display_path(path: str) -> str:
    return path.replace("\\", "/").rsplit("/", 1)[-1]


def _statements(node: ast.AST):
    """The statements under `node`, in source order. Unparsing keeps statements as they
    are (it may print a negative constant as a negation, which parses differently)."""
    for name in ("body", "orelse"):
        for stmt in getattr(node, name, ()):
            yield stmt
            yield from _statements(stmt)


def _with_line_comments(tree: ast.Module) -> str:
    """Unparse `tree`, appending `# shader line N` to each line made from shader line N."""
    source = ast.unparse(tree)
    reparsed = ast.parse(source)
    lines = source.split("\n")
    comments: dict[int, int] = {}
    for original, copy in zip(_statements(tree), _statements(reparsed), strict=True):
        line = getattr(original, LINE_TAG, None)
        if line is not None:
            comments.setdefault(copy.lineno, line)
    out = []
    for number, text in enumerate(lines, 1):
        if number in comments:
            text = f"{text}  # shader line {comments[number]}"
        out.append(text)
    return "\n".join(out) + "\n"


# The shader line a generated line came from, for mapping Taichi errors back.
LINE_COMMENT = re.compile(r"# shader line (\d+)$")


