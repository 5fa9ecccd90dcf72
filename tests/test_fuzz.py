"""Fuzzing the compiler (docs/language.md: an internal error is a bug), with a fixed seed.

Two sources of cases:

1. **Random shaders**, grammar-based: the declarations and variables of
   `test_properties` (a dataset of every kind, parameters and variables of every type,
   its three functions), then random statements (assignments, augmented assignments,
   swizzle stores, if/elif/else, linspace/range/while loops, break, continue, return)
   and random user functions, over typed random expressions built with the tables of
   `test_properties` (every operator, builtin, query, constructor, swizzle). Most are
   well typed; some expressions are mutated, and some texts get a random edit, so
   others are not.
2. **Mutations of every shipped shader** (shaders/*.py): lines deleted, duplicated,
   swapped, indented; tokens replaced by random identifiers, literals or operators;
   characters inserted; the text truncated at a random point.

The property: every case either checks clean, and then its generated module is valid
Python and (for the rendered share) renders a 4x4 image or is refused with one of the
errors documented for such an input (`documented_refusal`: a one-line DataError, a
ShaderRuntimeError that is no Taichi error; never a ValueError), or fails with
`CompileError` diagnostics of registered codes that point into the file. Any other
exception, a diagnostic of an unknown code (or "internal"), or a Taichi error on a shader
the front end accepted fails the test, which prints the reproducing source.

`FUZZ_CASES` (default 1000) cases go through the front end and the code generator,
`FUZZ_RENDERS` (default 60) of the clean ones are rendered, half here and half in
tests/test_fuzz_renders.py (so the two pytest workers share them), each half's outcomes
counted and printed, and at least `LEAST_RENDERED` of them rendered; `FUZZ_SEED`
(default 11) picks another sequence. `make fuzz` runs 100,000 cases and 500 renders.
`FUZZ_REPORT=FILE` adds each run's counts to FILE (benchmarks/results/fuzz.md).
"""

from __future__ import annotations

import builtins
import os
import random
import re
import time
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from shadie_ti.ast_types import CompileError, render_all
from shadie_ti.ast_types.messages import CODES
from shadie_ti.ast_types.types import BOOLEAN, FLOAT, FLOAT3, FLOAT4, INT, Scalar, Vec
from shadie_ti.pipeline import compile

from . import test_properties as gen
from .test_properties import Node

SEED = int(os.environ.get("FUZZ_SEED", "11"))
CASES = int(os.environ.get("FUZZ_CASES", "1000"))
#: each render compiles a kernel of its own (0.7 s for `return T` on a 2-core machine, two
#: or three for the average case): 60 in `make test`, in two halves of about 15 s each
RENDERS = int(os.environ.get("FUZZ_RENDERS", "60"))
#: the test files the renders are shared between (this one and test_fuzz_renders.py)
RENDER_PARTS = 2
SHIPPED = {p.name: p.read_text(encoding="utf-8")
           for p in sorted((Path(__file__).resolve().parent.parent / "shaders").glob("*.py"))}
#: a results file each run adds its counts to, with the date, the CPU and the commit
#: (`FUZZ_REPORT=benchmarks/results/fuzz.md`, which docs/reliability.md quotes)
REPORT = os.environ.get("FUZZ_REPORT")


def record(run: str, cases: int, outcome: str, seconds: float, failures: int) -> None:
    """One row of `REPORT` (its header first, when the file is new)."""
    if not REPORT:
        return
    from benchmarks.provenance import commit, cpu

    path = Path(REPORT)
    if not path.exists():
        path.write_text("# The compiler's fuzzer (tests/test_fuzz.py, tests/test_fuzz_renders.py)"
                        "\n\nEach row written by the run it describes (`FUZZ_REPORT=` this "
                        "file).\n\n| date | CPU | commit | run | cases | outcome | time | "
                        "failures |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n",
                        encoding="utf-8")
    with path.open("a", encoding="utf-8") as f:
        f.write(f"| {time.strftime('%Y-%m-%d')} | {cpu()} | {commit()} | {run} | {cases:,} | "
                f"{outcome} | {seconds:.0f} s | {failures} |\n")

# ====================================================================== random expressions


def expr_of(rng: random.Random, t, depth: int, leaves: dict, functions: dict) -> Node:
    """An expression of docs/language.md type `t` (the rules of `test_properties.typed_expr`, drawn
    with `rng`), over `leaves` and the user `functions` (name -> (parameter types, result))."""
    ways = gen.productions(t, depth)
    if depth > 0 and any(result == t for _, result in functions.values()):
        ways = ways + ["user"]
    way = rng.choice(ways)

    def sub(u):
        return expr_of(rng, u, depth - 1, leaves, functions)

    if way == "leaf":
        return rng.choice(leaves[t])
    if way in ("ifexp", "pick"):
        a, b = rng.choice(gen.IFEXP_PAIRS[t])
        args = (sub(BOOLEAN), sub(a), sub(b))
        return Node("ifexp", args=args) if way == "ifexp" else Node("call", "pick", args)
    if way in ("arith", "add", "divide"):
        if way != "divide":
            op = "add" if way == "add" else rng.choice(
                [o for o in gen.ARITHMETIC if o != "/"] + list(gen.OPERATOR_CALLS))
            top = t
        else:
            op = "/"
            top = rng.choice([h for h in gen.NUMERIC
                              if gen.least_upper_bound((h,), among=gen.FLOATS) == t])
        other = rng.choice(gen.lower(top))
        pair = (top, other) if rng.random() < 0.5 else (other, top)
        return Node("infix" if op in gen.ARITHMETIC else "call", op,
                    tuple(sub(u) for u in pair))
    if way == "neg":
        return Node("neg", args=(sub(t),))
    if way == "not":
        return Node("not", args=(sub(BOOLEAN),))
    if way in ("equality", "ordering", "logic"):
        ops, pairs = {"equality": (gen.EQUALITY, gen.EQUALITY_PAIRS),
                      "ordering": (gen.ORDERING, gen.ORDERING_PAIRS),
                      "logic": (gen.LOGIC, [(BOOLEAN, BOOLEAN)])}[way]
        a, b = rng.choice(pairs)
        return Node("infix", rng.choice(ops), (sub(a), sub(b)))
    if way == "elementwise":
        name = rng.choice(sorted(gen.ELEMENTWISE_ARITY))
        types = [rng.choice(gen.lower(t)) for _ in range(gen.ELEMENTWISE_ARITY[name])]
        if gen.least_upper_bound(types, among=gen.FLOATS) != t:
            types[rng.randrange(len(types))] = t
        return Node("call", name, tuple(sub(u) for u in types))
    if way in ("fixed", "query", "sample", "user"):
        if way == "sample":
            name, params = "sample", (gen.DATA3D, FLOAT3)
        elif way == "user":
            name = rng.choice(sorted(n for n, (_, r) in functions.items() if r == t))
            params = functions[name][0]
        else:
            table = gen.FIXED_SIGNATURES if way == "fixed" else gen.QUERIES
            name = rng.choice([n for n, (_, r) in table.items() if r == t])
            params = table[name][0]
        return Node("call", name, tuple(sub(rng.choice(gen.lower(p, gen.VALUE_TYPES)))
                                        for p in params))
    if way == "swizzle":
        n = gen.components(t)
        size = rng.randint(max(n, 2), 4)
        base = Vec(t.elem if isinstance(t, Vec) else t.name, size)
        letters = rng.choice(gen.SWIZZLE_SETS)[:size]
        return Node("swizzle", "".join(rng.choice(letters) for _ in range(n)), (sub(base),))
    if way == "index":
        size = rng.randint(2, 4)
        return Node("index", str(rng.randrange(size)), (sub(Vec(t.name, size)),))
    assert way == "constructor", way
    if isinstance(t, Scalar):
        return Node("call", t.name, (sub(rng.choice((BOOLEAN, INT, FLOAT))),))
    form = rng.choice(("broadcast", "convert", "parts"))
    if form == "broadcast":
        types = [rng.choice((INT, FLOAT))]
    elif form == "convert":
        types = [Vec(rng.choice(("int", "float")), t.size)]
    else:
        types, left = [], t.size
        while left:
            n = rng.randint(1, left - 1 if not types else left)
            elem = rng.choice(("int", "float"))
            types.append(Scalar(elem) if n == 1 else Vec(elem, n))
            left -= n
    return Node("call", str(t), tuple(sub(u) for u in types))


def mutated_expr(rng: random.Random, node: Node, leaves: dict, functions: dict) -> Node:
    """`node` with one subtree replaced or one operator, call, swizzle or index changed
    (the mutations of `test_properties.mutated`)."""
    path = rng.choice(list(gen.paths(node)))
    old = gen.get(node, path)
    if old.kind == "leaf" or rng.random() < 0.4:
        new = expr_of(rng, rng.choice(gen.ALL_TYPES), 1, leaves, functions)
    elif old.kind in ("infix", "call") and len(old.args) == 2 and rng.random() < 0.5:
        op = rng.choice(gen.INFIX + gen.CALLS)
        new = Node("infix" if op in gen.INFIX else "call", op, old.args)
    elif old.kind == "call":
        new = Node("call", rng.choice(gen.CALLS + gen.NOT_CALLABLE), old.args)
    elif old.kind in ("not", "neg"):
        new = Node("neg" if old.kind == "not" else "not", args=old.args)
    elif old.kind == "swizzle":
        new = Node("swizzle", "".join(rng.choice("xyzwrgba") for _ in range(rng.randint(1, 5))),
                   old.args)
    elif old.kind == "index":
        new = Node("index", rng.choice(("0", "1", "2", "3", "4", "v_int", "1.0", "-1")),
                   old.args)
    else:
        new = expr_of(rng, rng.choice(gen.VALUE_TYPES), 1, leaves, functions)
    return gen.put(node, path, new)


# ====================================================================== random statements

NUMERIC = gen.NUMERIC
RESULTS = (FLOAT, FLOAT3, FLOAT4)
#: the prelude's leaves without its body variables: what a function body may read
FUNCTION_LEAVES = {t: [leaf for leaf in gen.LEAVES[t] if leaf.op not in gen.VARIABLES]
                   for t in gen.ALL_TYPES}


@dataclass
class _Scope:
    variables: dict  # name -> type, visible in this block and the blocks inside it
    parent: _Scope | None = None

    def all(self) -> dict:
        out = dict(self.parent.all()) if self.parent else {}
        out.update(self.variables)
        return out


class ProgramWriter:
    """A random shader: the `test_properties` prelude, random functions, a random body."""

    def __init__(self, rng: random.Random, mutation_rate: float = 0.04):
        self.rng = rng
        self.mutation_rate = mutation_rate
        self.functions: dict = {}  # name -> (parameter types, result)
        self.counter = 0
        self.lines: list[str] = []

    def fresh(self, stem: str) -> str:
        self.counter += 1
        return f"{stem}{self.counter}"

    def expr(self, t, leaves: dict, scope: _Scope, depth: int | None = None) -> str:
        merged = {u: list(leaves.get(u, ())) for u in gen.ALL_TYPES}
        for name, u in scope.all().items():
            merged.setdefault(u, []).append(Node("leaf", name, type=u))
        node = expr_of(self.rng, t, self.rng.randint(0, 3) if depth is None else depth,
                       merged, self.functions)
        if self.rng.random() < self.mutation_rate:
            node = mutated_expr(self.rng, node, merged, self.functions)
        return node.source()

    def block(self, indent: str, depth: int, loops: int, leaves: dict, scope: _Scope,
              result) -> None:
        for _ in range(self.rng.randint(1, 4)):
            self.statement(indent, depth, loops, leaves, scope, result)

    def statement(self, indent: str, depth: int, loops: int, leaves: dict, scope: _Scope,
                  result) -> None:
        rng, out = self.rng, self.lines
        kinds = ["assign", "assign", "reassign", "augment", "store", "return", "pass", "expr"]
        if depth < 3:
            kinds += ["if", "linspace", "range", "while", "march", "march"]
        if loops:
            kinds += ["break", "continue"]
        kind = rng.choice(kinds)
        variables = scope.all()
        numeric = [n for n, t in variables.items() if t in NUMERIC]
        vectors = [n for n, t in variables.items() if isinstance(t, Vec)]
        if kind == "reassign" and variables:
            name = rng.choice(sorted(variables))
            value = self.expr(rng.choice(gen.lower(variables[name], gen.VALUE_TYPES)), leaves,
                              scope)
            out.append(f"{indent}{name} = {value}")
        elif kind == "augment" and numeric:
            name = rng.choice(sorted(numeric))
            op = rng.choice(("+=", "-=", "*=") + (("/=",) if variables[name] in gen.FLOATS
                                                  else ()))
            out.append(f"{indent}{name} {op} {self.expr(rng.choice(gen.lower(variables[name])), leaves, scope)}")  # noqa: E501
        elif kind == "store" and vectors:
            name = rng.choice(sorted(vectors))
            t = variables[name]
            n = rng.randint(1, t.size)
            letters = rng.sample("xyzw"[:t.size], n)
            value_type = Scalar(t.elem) if n == 1 else Vec(t.elem, n)
            out.append(f"{indent}{name}.{''.join(letters)} = "
                       f"{self.expr(rng.choice(gen.lower(value_type)), leaves, scope)}")
        elif kind == "return":
            out.append(f"{indent}return {self.expr(result, leaves, scope)}")
        elif kind == "pass":
            out.append(f"{indent}pass")
        elif kind == "expr":
            out.append(f"{indent}{self.expr(rng.choice(gen.VALUE_TYPES), leaves, scope, 1)}")
        elif kind == "if":
            out.append(f"{indent}if {self.expr(BOOLEAN, leaves, scope)}:")
            self.block(indent + "    ", depth + 1, loops, leaves, _Scope({}, scope), result)
            for _ in range(rng.randint(0, 2)):
                if rng.random() < 0.5:
                    out.append(f"{indent}elif {self.expr(BOOLEAN, leaves, scope)}:")
                else:
                    out.append(f"{indent}else:")
                    self.block(indent + "    ", depth + 1, loops, leaves, _Scope({}, scope),
                               result)
                    break
                self.block(indent + "    ", depth + 1, loops, leaves, _Scope({}, scope), result)
        elif kind == "linspace":
            var = self.fresh("t")
            count = rng.choice(("1", "2.5", "4", "8", "p_int", "0", "-3", "1e30"))
            start, stop = self.expr(FLOAT, leaves, scope, 1), self.expr(FLOAT, leaves, scope, 1)
            out.append(f"{indent}for {var} in linspace({start}, {stop}, {count}):")
            self.block(indent + "    ", depth + 1, loops + 1, leaves, _Scope({var: FLOAT}, scope),
                       result)
        elif kind == "range":
            var = self.fresh("i")
            args = rng.choice(("3", "0, 4", "4, 0, -1", "1, 8, 3", "p_int", "-2, 2"))
            out.append(f"{indent}for {var} in range({args}):")
            self.block(indent + "    ", depth + 1, loops + 1, leaves, _Scope({var: INT}, scope),
                       result)
        elif kind == "while":
            counter = self.fresh("w")
            out.append(f"{indent}{counter} = 0")
            scope.variables[counter] = INT
            extra = f" and {self.expr(BOOLEAN, leaves, scope, 1)}" if rng.random() < 0.5 else ""
            out.append(f"{indent}while {counter} < {rng.randint(0, 3)}{extra}:")
            out.append(f"{indent}    {counter} += 1")
            self.block(indent + "    ", depth + 1, loops + 1, leaves, _Scope({}, scope), result)
        elif kind == "march":
            self.march(indent, depth, loops, leaves, scope, result)
        elif kind in ("break", "continue"):
            if rng.random() < 0.5:
                out.append(f"{indent}if {self.expr(BOOLEAN, leaves, scope, 1)}:")
                out.append(f"{indent}    {kind}")
            else:
                out.append(f"{indent}{kind}")
        else:  # a new variable
            t = rng.choice(gen.VALUE_TYPES)
            name = self.fresh(rng.choice(("n", "c", "acc", "ρ")))
            out.append(f"{indent}{name} = {self.expr(t, leaves, scope)}")
            scope.variables[name] = t

    def march(self, indent: str, depth: int, loops: int, leaves: dict, scope: _Scope,
              result) -> None:
        """A ray march: the loop shape the voxel rays and empty-space skipping look for,
        `P = (1 - t) * S + t * E` and an accumulation of queries at P (rays.py,
        skipping.py), with random statements around."""
        rng, out = self.rng, self.lines
        t, p, acc = self.fresh("t"), self.fresh("P"), self.fresh("m")
        out.append(f"{indent}{acc} = {rng.choice(('0.0', '-1000.0', '1e30', 'p_float'))}")
        scope.variables[acc] = FLOAT
        count = rng.choice(("16", "length(E - S) / 0.05", "p_int * 4", "32.5"))
        out.append(f"{indent}for {t} in linspace({rng.choice(('0', '0.0', 'jitter / 8'))}, "
                   f"{rng.choice(('1', '1.0', 'p_float'))}, {count}):")
        inner = _Scope({t: FLOAT, p: FLOAT3}, scope)
        body = indent + "    "
        point = rng.choice(("(1 - t) * S + t * E", "S + t * (E - S)", "mix(S, E, t)"))
        out.append(f"{body}{p} = {point.replace('t', t)}")
        query = rng.choice((
            f"linear_query_3d(ct, {p})", f"cubic_query_3d(ct, {p})",
            f"nearest_query_3d(ct, {p})", f"linear_query_4d(lung, {p}, T)",
            f"cubic_query_4d(lung, {p}, p_float)", f"length(linear_gradient_3d(ct, {p}))",
            f"linear_query_3d_cut(ct, {p}, float3(0, 0, 1), p_float)",
            f"sample(ct, {p})", f"{self.expr(FLOAT, leaves, inner, 2)}"))
        if rng.random() < 0.5:
            self.block(body, depth + 1, loops + 1, leaves, inner, result)
        update = rng.choice(("max", "min", "add", "clamped"))
        if update in ("max", "min"):
            out.append(f"{body}{acc} = {update}({acc}, {query})")
        elif update == "add":
            out.append(f"{body}{acc} += {query} * 0.01")
        else:
            out.append(f"{body}v{acc} = clamp(({query} - p_float) / 100, 0, 1)")
            out.append(f"{body}{acc} += (1 - {acc}) * v{acc}")
            out.append(f"{body}if {acc} > 0.99:")
            out.append(f"{body}    break")
        if not loops and result in RESULTS and rng.random() < 0.4:
            value = rng.choice((f"clamp(({acc} - 100) / 400, 0, 1)", f"{acc} / 1000",
                                f"clamp({acc} / p_float, 0, 1)"))
            out.append(f"{indent}return " + (value if result == FLOAT else
                                            f"{result}({value})"))

    def function(self) -> None:
        name = self.fresh("fn")
        params = tuple(self.rng.choice(gen.VALUE_TYPES + (gen.DATA3D,))
                       for _ in range(self.rng.randint(0, 3)))
        result = self.rng.choice((INT,) + gen.VALUE_TYPES)
        names = [f"a{i}" for i in range(len(params))]
        self.lines.append(f"def {name}({', '.join(names)}):")
        leaves = {t: list(FUNCTION_LEAVES[t]) for t in gen.ALL_TYPES}
        for arg, t in zip(names, params):
            leaves[t].append(Node("leaf", arg, type=t))
        self.block("    ", 1, 0, leaves, _Scope({}), result)
        self.lines.append(f"    return {self.expr(result, leaves, _Scope({}))}")
        self.lines += ["", ""]
        self.functions[name] = (params, result)

    def program(self) -> str:
        self.lines, self.functions = [], {}
        for _ in range(self.rng.choice((0, 0, 1, 2))):
            self.function()
        result = self.rng.choice(RESULTS)
        self.block("", 0, 0, gen.LEAVES, _Scope({}), result)
        self.lines.append(f"return {self.expr(result, gen.LEAVES, _Scope({}), 1)}")
        return gen.PRELUDE + "\n" + "\n".join(self.lines) + "\n"


# ====================================================================== text mutations

OPERATORS = ("+", "-", "*", "/", "//", "%", "**", "==", "!=", "<", "<=", ">", ">=", "and", "or",
             "not", "if", "else", "=", "+=", "(", ")", ",", ".", ":", "[", "]")


def random_token(rng: random.Random) -> str:
    """A token of `test_properties.TOKENS`, or a random identifier, literal or operator."""
    kind = rng.random()
    if kind < 0.4:
        return rng.choice(gen.TOKENS)
    if kind < 0.6:
        return rng.choice(("q", "zz", "ct", "t", "_", "S", "x")) + str(rng.randrange(100))
    if kind < 0.8:
        return rng.choice((str(rng.randint(-10, 10)), str(rng.randint(0, 2**40)),
                           f"{rng.uniform(-5, 5):.3g}", f"1e{rng.randint(-60, 60)}", "1e999",
                           "0x7fffffff", "0b101", "1_000", ".5", "5.", "2**31"))
    return rng.choice(OPERATORS)


def text_mutation(rng: random.Random, text: str) -> str:
    """`text` with one random line, character or token edit, or truncated."""
    lines = text.split("\n")
    i = rng.randrange(len(lines))
    how = rng.choice(("delete line", "duplicate line", "swap lines", "indent line",
                      "dedent line", "delete char", "insert char", "replace char",
                      "delete token", "insert token", "replace token", "replace token",
                      "truncate"))
    if how == "delete line":
        del lines[i]
    elif how == "duplicate line":
        lines.insert(i, lines[i])
    elif how == "swap lines":
        j = rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    elif how == "indent line":
        lines[i] = rng.choice(("    ", "  ", "\t", " ")) + lines[i]
    elif how == "dedent line":
        lines[i] = lines[i].lstrip()
    elif how == "truncate":
        return text[:rng.randrange(len(text) + 1)]
    elif how.endswith("char"):
        p = rng.randrange(max(len(text), 1))
        c = rng.choice([t for t in gen.TOKENS if len(t) == 1] + [chr(rng.randrange(32, 0x3000))])
        return {"delete char": text[:p] + text[p + 1:], "insert char": text[:p] + c + text[p:],
                "replace char": text[:p] + c + text[p + 1:]}[how]
    else:
        spans = [m.span() for m in gen.TOKEN_RE.finditer(text)] or [(0, 0)]
        a, b = rng.choice(spans)
        token = random_token(rng)
        return {"delete token": text[:a] + text[b:],
                "insert token": text[:a] + token + " " + text[a:],
                "replace token": text[:a] + token + text[b:]}[how]
    return "\n".join(lines)


def cases(seed: int, count: int):
    """(name, source) of the fuzz cases: alternately a random shader (a quarter of them
    edited once more) and a shipped shader with one to three edits."""
    rng = random.Random(seed)
    writer = ProgramWriter(rng)
    names = sorted(SHIPPED)
    for k in range(count):
        if k % 2 == 0:
            source = writer.program()
            if rng.random() < 0.25:
                source = text_mutation(rng, source)
            yield f"random{k}.py", source
        else:
            name = names[(k // 2) % len(names)]
            source = SHIPPED[name]
            for _ in range(rng.randint(1, 3)):
                source = text_mutation(rng, source)
            yield name, source


# ====================================================================== the property


@dataclass
class Failure:
    name: str
    source: str
    what: str

    def __str__(self) -> str:
        return f"--- {self.name}: {self.what}\n--- source:\n{self.source}"


def check_case(name: str, source: str, failures: list[Failure]):
    """Front end and code generator on one case: the compiled shader when it checks clean,
    None when it is rejected properly; a failure is recorded otherwise."""
    from shadie_ti.to_taichi import emit

    try:
        compiled = compile(name, source=source, stop_after="infer")
    except CompileError as err:
        problem = bad_diagnostics(err.diagnostics, source, rejected=True)
        if problem:
            failures.append(Failure(name, source, problem))
        return None
    except Exception:  # noqa: BLE001 - any other exception is the internal error looked for
        failures.append(Failure(name, source, traceback.format_exc()))
        return None
    problem = bad_diagnostics(compiled.diagnostics, source, rejected=False)
    if problem:
        failures.append(Failure(name, source, problem))
        return None
    try:
        generated = emit(compiled.typed)
        builtins.compile(generated, f"<generated from {name}>", "exec")
    except Exception:  # noqa: BLE001
        failures.append(Failure(name, source, "code generator: " + traceback.format_exc()))
        return None
    return compiled


def bad_diagnostics(diagnostics, source: str, rejected: bool) -> str | None:
    """Why these diagnostics are not a proper report, or None."""
    if rejected and not any(d.severity == "error" for d in diagnostics):
        return "CompileError without an error"
    lines = max(len(re.split(r"\r\n|\r|\n", source)), 1)
    for d in diagnostics:
        if d.code not in CODES or d.code == "internal" or CODES[d.code].severity != d.severity:
            return f"diagnostic of an unknown code: {d}"
        s = d.span
        if not (1 <= s.line <= s.end_line <= lines + 1 and s.col >= 1):
            return f"diagnostic outside the file ({lines} lines): {d}"
    try:
        text = render_all(diagnostics, source)
    except Exception:  # noqa: BLE001
        return "rendering the diagnostics failed: " + traceback.format_exc()
    if "Traceback" in text or "shadie_ti/" in text:
        return "a traceback in the diagnostics:\n" + text
    return None


def report(failures: list[Failure], total: int) -> str:
    shown = "\n\n".join(str(f) for f in failures[:3])
    return f"{len(failures)} of {total} cases failed (seed {SEED}); the first:\n\n{shown}"


def test_front_end_and_code_generator_never_fail_internally():
    """FUZZ_CASES cases: each checks clean (and emits valid Python) or is rejected with
    proper diagnostics. Runs in-process, without Taichi."""
    failures: list[Failure] = []
    clean = total = 0
    start = time.perf_counter()
    for name, source in cases(SEED, CASES):
        total += 1
        clean += check_case(name, source, failures) is not None
    seconds = time.perf_counter() - start
    print(f"\nfuzz: {total} cases in {seconds:.1f} s, {clean} clean, {len(failures)} failures")
    record(f"check part, FUZZ_CASES={CASES} FUZZ_SEED={SEED}", total, f"{clean:,} clean",
           seconds, len(failures))
    assert not failures, report(failures, total)
    # the generator must make both kinds, or the property says little
    assert 0.2 * total < clean < 0.9 * total, (clean, total)


# ====================================================================== rendering

#: the files of the prelude's datasets, and what replaces a shipped shader's of each kind
DATA_FILES = {"data1d": "tbl.npy", "data1d_rgba": "tf.png", "data2d": "img.npy",
              "data2d_rgba": "photo.png", "data3d": "ct.npy", "data4d": "lung.npy",
              "tf_param": "tf.png"}  # a transfer function's points: the PNG's table


@pytest.fixture(scope="module")
def fuzz_data(tmp_path_factory):
    from PIL import Image

    folder = tmp_path_factory.mktemp("fuzz")
    rng = np.random.default_rng(SEED)
    np.save(folder / "tbl.npy", rng.random(16).astype(np.float32))
    np.save(folder / "img.npy", rng.random((6, 5)).astype(np.float32))
    np.save(folder / "ct.npy", (rng.random((8, 9, 10)) * 1000 - 500).astype(np.float32))
    np.save(folder / "lung.npy", (rng.random((3, 8, 9, 10)) * 40).astype(np.float32))
    for stem, shape in (("tf", (1, 16, 4)), ("photo", (5, 6, 4))):
        pixels = (rng.random(shape) * 255).astype(np.uint8)
        Image.fromarray(pixels, "RGBA").save(folder / f"{stem}.png")
    return folder


#: what `shadie_ti.load` and `Shader.render` document for a shader that checked clean, its
#: datasets given as files of their kinds and a valid camera (runtime.py `load`): a
#: DataError (data that does not fit its declaration) and a ShaderRuntimeError that is no
#: Taichi error (a limit of the binding, such as too many arrays), each one line
#: `PATH: error: why`. The ValueError `load` documents is for a dataset value of no
#: accepted type or an undeclared name, which these inputs never give: a ValueError here
#: is internal (a NumPy shape error, say), as is any other exception.
ONE_LINE_ERROR = re.compile(r"\S[^\n]*: error: [^\n]+")
RENDERED = "rendered"


def documented_refusal(err: Exception) -> str | None:
    """The outcome `err` is (its class's name) when it is documented for a fuzz render,
    else None."""
    from shadie_ti.runtime import ShaderRuntimeError
    from shadie_ti.volumes4d import DataError

    text = str(err)
    if type(err) is DataError and ONE_LINE_ERROR.fullmatch(text):
        return "DataError"
    if (type(err) is ShaderRuntimeError and ONE_LINE_ERROR.fullmatch(text)
            and "error[taichi]" not in text  # the front end accepted what Taichi rejects
            and "build() failed" not in text):  # a hand-written module's: ours never fails
        return "ShaderRuntimeError"
    return None


def render_case(folder: Path, k: int, name: str, compiled, rng: random.Random,
                failures: list[Failure]) -> str:
    """Render a clean case at 4x4 on the small data: its outcome, `RENDERED` or the
    documented error's class (`documented_refusal`); any other exception is a failure,
    recorded, and the outcome "failed"."""
    import shadie_ti

    path = folder / f"case{k}_{Path(name).stem}.py"
    path.write_text(compiled.source, encoding="utf-8")
    datasets = {d.name: folder / DATA_FILES[d.kind] for d in compiled.module.datasets}
    shader = None
    try:
        shader = shadie_ti.load(path, datasets=datasets)
        frame = shader.render(4, 4, view=rng.choice((None, "z", "-x")), yaw=rng.uniform(0, 360),
                              time=rng.uniform(0, 4))
        assert frame.rgba.shape == (4, 4, 4)
    except Exception as err:  # noqa: BLE001 - sorted: documented, or the internal error looked for
        refusal = documented_refusal(err)
        if refusal is None:
            failures.append(Failure(name, compiled.source, "render: " + traceback.format_exc()))
            return "failed"
        return refusal
    finally:
        if shader is not None:
            shader.close()
    return RENDERED


#: of the clean cases rendered, the share that must render (not be refused): 60 of 60 with
#: seed 11 and 100 of 100 with seed 12 did, measured; fewer means the cases or the data
#: stopped fitting, and the renders test little
LEAST_RENDERED = 0.9


def render_clean_cases(folder: Path, part: int, parts: int = RENDER_PARTS) -> Counter:
    """Part `part` of the FUZZ_RENDERS clean cases (from their own sequence; every
    `parts`-th of them), rendered at 4x4: each renders or is refused with a documented
    error (`documented_refusal`), and at least `LEAST_RENDERED` of them render. Prints
    the outcomes and returns their counts."""
    wanted = RENDERS // parts + (1 if part < RENDERS % parts else 0)
    failures: list[Failure] = []
    outcomes: Counter = Counter()
    rng = random.Random(SEED + 1 + part)
    rendered = shipped = eligible = 0
    start = time.perf_counter()
    for k, (name, source) in enumerate(cases(SEED + 1, 40 * RENDERS)):
        if rendered == wanted:
            break
        # Taichi compiles every case anew (about a second each, a shipped shader several):
        # small random shaders, and a shipped one for a fifth of the renders
        is_shipped = not name.startswith("random")
        if (is_shipped and 5 * shipped > rendered) or (not is_shipped and len(source) > 1800):
            continue
        compiled = check_case(name, source, failures)
        if compiled is None:
            continue
        eligible += 1
        if eligible % parts != part:
            continue  # the other part's
        rendered += 1
        shipped += is_shipped
        outcomes[render_case(folder, k, name, compiled, rng, failures)] += 1
    seconds = time.perf_counter() - start
    said = ", ".join(f"{n} {what}" for what, n in outcomes.most_common())
    print(f"\nfuzz: {rendered} clean cases (part {part + 1} of {parts}) in {seconds:.1f} s: "
          + said)
    record(f"render part {part + 1} of {parts}, FUZZ_RENDERS={RENDERS} FUZZ_SEED={SEED}",
           rendered, said, seconds, len(failures))
    assert rendered == wanted
    assert not failures, report(failures, rendered)
    assert outcomes[RENDERED] >= LEAST_RENDERED * rendered, \
        f"only {outcomes[RENDERED]} of {rendered} clean cases rendered: {dict(outcomes)}"
    return outcomes


def test_clean_cases_render(fuzz_data):
    """The first half of the FUZZ_RENDERS renders (the second: test_fuzz_renders.py)."""
    render_clean_cases(fuzz_data, 0)


# ====================================================================== regressions

def _nested(n: int, head: str, inner: str) -> str:
    return "".join(f"{'    ' * i}{head.format(i=i)}\n" for i in range(n)) + "    " * n + inner


#: minimal cases of the internal errors found (by the hostile corpus, test_hostile.py, and
#: by probing the limits it sets), each checked and, when clean, rendered
REGRESSIONS: list[tuple[str, str]] = [
    # parse: the int-range message printed the value, and str() refuses 4300 digits
    ("hex-literal", "x = 0x" + "f" * 5000 + "\nreturn 0\n"),
    # parse: Python's parser runs out of stack on 10,000 unary minus: MemoryError
    ("minus-10000", "x = " + "-" * 10000 + "T\nreturn 0\n"),
    # infer: a chain of 250 functions, each calling the next: RecursionError (60: in Taichi)
    ("call-chain", "def f0(x):\n    return x\n\n\n" + "".join(
        f"def f{i}(x):\n    return f{i - 1}(x)\n\n\n" for i in range(1, 250))
     + "return f249(1.0)\n"),
    # emit: a guard per return nested 120 deep, past Python's 100 levels of indentation
    ("returns-120", "".join(f"if T > {i}:\n    return {i}\n" for i in range(120)) + "return 0\n"),
    # emit: 21 nested loops, past the 20 blocks Python compiles in one function
    ("loops-21", "n = 0\n" + _nested(21, "for i{i} in range(1):", "n += 1\nreturn n\n")),
    # an elif chain of 600: RecursionError in the compiler (300: in Taichi)
    ("elif-600", "x = 0\nif T > 600:\n    x = 1\n" + "".join(
        f"elif T > {i}:\n    x = {i}\n" for i in range(599, 0, -1)) + "return x\n"),
    # an int literal product Taichi itself rejects: 'exceeded the range of default_ip'
    ("literal-product", "x = 65536 * 65536\nreturn 0\n"),
]


@pytest.mark.parametrize("source", [s for _, s in REGRESSIONS], ids=[i for i, _ in REGRESSIONS])
def test_regression(fuzz_data, source):
    failures: list[Failure] = []
    compiled = check_case("regression.py", source, failures)
    if compiled is not None:
        render_case(fuzz_data, 0, "regression.py", compiled, random.Random(0), failures)
    assert not failures, report(failures, 1)
