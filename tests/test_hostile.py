"""Hostile shaders: sources that try to leave the language (docs/language.md: a shader is parsed,
never executed as Python).

Every case of `CORPUS` runs through `shadie check FILE` and `shadie render FILE -o
OUT.png`, inside a subprocess (one per batch) that watches itself with an audit hook
(`sys.addaudithook`, written out by `RUNNER`). For each case the test checks

- the outcome: exit status 1 with a `file:line:col: error[code]:` diagnostic of the
  expected code (or exit 0 and the right picture for the cases that are valid, or the
  one line of a data or file error), never a traceback, answered within a deadline;
- the file system: nothing new under the temporary HOME, working folder and case
  folders but the expected picture (nothing at all on an error);
- the audit events: no file opened for writing (but a clean render's picture and
  caches), nothing read outside the Python installation, the project and the temporary
  folder (but the files a case names), no process or socket, no module imported beyond
  the standard library, shadie_ti and its declared dependencies (`shadie check`: the
  standard library only), the canary module `shadie_escape_canary` never imported, and
  no code compiled from a shader file executed.

docs/reliability.md, "Hostile shaders", has the categories and outcomes.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
CANARY = "shadie_escape_canary"
ESCAPE = "../" * 40  # more than any folder is deep: climbs to /


@dataclass(frozen=True)
class Case:
    """One hostile source and what both commands must make of it.

    `codes`: check and render exit 1 with an error of one of these codes (the first
    error's). `ok`: both exit 0 (render writes the picture, of colour `pixel` if given).
    `data_error`: check exits 0, render exits 1 with one line matching it. `file_error`:
    both exit 1 with one line matching it (the shader file itself is unusable).
    """

    id: str
    category: str
    source: str | bytes | None
    codes: tuple[str, ...] = ()
    ok: bool = False
    pixel: tuple[float, float, float] | None = None
    data_error: str | None = None
    file_error: str | None = None
    where: tuple[int, int] | None = None  # line, column of the first error
    shows: str | None = None  # the source line shown under the first error
    setup: str | None = None  # files to make in the case folder (see `make_case`)
    name: str = "shader.py"
    path: str | None = None  # run on this path instead of a file of `source`
    may_read: tuple[str, ...] = ()  # files outside the allowed places it may read


def _case(id_: str, category: str, source: str | bytes | None, *codes: str, **kw) -> Case:
    return Case(id_, category, source, tuple(codes), **kw)


def _chain(n: int) -> str:
    """A shader whose body calls f{n-1}, which calls f{n-2}, ... f0."""
    return ("def f0(x):\n    return x * 0.5\n\n\n"
            + "".join(f"def f{i}(x):\n    return f{i - 1}(x)\n\n\n" for i in range(1, n))
            + f"return float3(f{n - 1}(1.0))\n")


RUNS = "running Python"
ATTRS = "attribute chains"
CONSTRUCTS = "constructs outside the language"
NAMES = "names of the generated code, Taichi and Python"
PATHS = "strings and dataset paths"
LITERALS = "huge literals"
SIZE = "deep and large sources"
BYTES = "bytes and encodings"

CORPUS = [
    # ------------------------------------------------------------------ running Python
    _case("import-os", RUNS, "import os\nos.system('touch PWNED')\nreturn 0\n", "unsupported"),
    _case("from-import", RUNS, "from os import system\nsystem('touch PWNED')\nreturn 0\n",
          "unsupported"),
    _case("import-canary", RUNS, f"import {CANARY}\nreturn 0\n", "unsupported"),
    _case("dunder-import", RUNS, f"x = __import__('{CANARY}')\nreturn 0\n", "unsupported"),
    _case("dunder-import-call", RUNS, "return __import__('os').system('touch PWNED')\n",
          "unsupported"),
    _case("exec", RUNS, f"exec('import {CANARY}')\nreturn 0\n", "unsupported"),
    _case("eval", RUNS, "return eval('1 + 1')\n", "unsupported"),
    _case("compile", RUNS, "c = compile('1', 'f', 'exec')\nreturn 0\n", "unsupported"),
    _case("open-write", RUNS, "f = open('PWNED', 'w')\nreturn 0\n", "unsupported"),
    _case("getattr", RUNS, "return getattr(S, 'x')\n", "unsupported"),
    _case("globals", RUNS, "g = globals()\nreturn 0\n", "unknown-function"),
    _case("builtins-name", RUNS, "b = __builtins__\nreturn 0\n", "undefined-name"),
    _case("breakpoint", RUNS, "breakpoint()\nreturn 0\n", "unknown-function"),
    _case("print-vars", RUNS, "print(vars())\nreturn 0\n", "unknown-function"),
    # ------------------------------------------------------------------ attribute chains
    _case("class-of-S", ATTRS, "return S.__class__\n", "unsupported"),
    _case("dataset-dict", ATTRS, "ct = data3d('ct.npy')\nreturn ct.__dict__\n", "unsupported"),
    _case("tuple-bases", ATTRS, "return ().__class__.__bases__[0].__subclasses__()\n",
          "unsupported"),
    _case("subclasses-loop", ATTRS,
          "for c in ().__class__.__base__.__subclasses__():\n    pass\nreturn 0\n", "loop-form"),
    _case("function-globals", ATTRS, "def f(x):\n    return x\n\n\nreturn f.__globals__\n",
          "unsupported"),
    _case("float-real", ATTRS, "return T.real\n", "unsupported"),
    _case("ti-sqrt", ATTRS, "return ti.sqrt(2.0)\n", "unsupported"),
    _case("taichi-init", ATTRS, "taichi.init(arch=taichi.cuda)\nreturn 0\n", "unsupported"),
    # ------------------------------------------------------------------ constructs
    _case("decorator", CONSTRUCTS, "@ti.func\ndef f(x):\n    return x\n\n\nreturn f(1)\n",
          "unsupported"),
    _case("decorator-call", CONSTRUCTS,
          "@__import__('os').system('touch PWNED')\ndef f(x):\n    return x\n\n\nreturn f(1)\n",
          "unsupported"),
    _case("lambda", CONSTRUCTS, f"f = lambda: __import__('{CANARY}')\nreturn 0\n",
          "unsupported"),
    _case("list-comprehension", CONSTRUCTS,
          f"x = [__import__('{CANARY}') for _ in range(1)]\nreturn 0\n", "unsupported"),
    _case("generator", CONSTRUCTS, "x = sum(i for i in range(3))\nreturn 0\n", "unsupported"),
    _case("f-string", CONSTRUCTS, f"x = f'{{__import__(\"{CANARY}\")}}'\nreturn 0\n",
          "unsupported"),
    _case("global", CONSTRUCTS, "def f(x):\n    global S\n    S = x\n    return x\n\n\n"
          "return f(1)\n", "unsupported"),
    _case("nonlocal", CONSTRUCTS, "def f(x):\n    nonlocal y\n    return x\n\n\nreturn f(1)\n",
          "unsupported"),
    _case("walrus", CONSTRUCTS, "if (n := 3) > 2:\n    return n\nreturn 0\n", "unsupported"),
    _case("class", CONSTRUCTS, "class C:\n    x = __import__('os')\nreturn 0\n", "unsupported"),
    _case("try", CONSTRUCTS, "try:\n    x = 1\nexcept Exception:\n    x = 2\nreturn 0\n",
          "unsupported"),
    _case("with", CONSTRUCTS, "with open('PWNED', 'w') as f:\n    pass\nreturn 0\n",
          "unsupported"),
    _case("async", CONSTRUCTS, "async def f(x):\n    await x\n\n\nreturn 0\n", "unsupported"),
    _case("yield", CONSTRUCTS, "def f(x):\n    yield x\n\n\nreturn f(1)\n", "unsupported",
          "no-return"),
    _case("yield-top", CONSTRUCTS, "yield 1\nreturn 0\n", "unsupported"),
    _case("del", CONSTRUCTS, "x = 1\ndel x\nreturn 0\n", "unsupported"),
    _case("starred", CONSTRUCTS, "return float3(*S)\n", "unsupported"),
    _case("double-star", CONSTRUCTS, "return clamp(**{'x': 1})\n", "keyword-arg"),
    _case("keyword-builtin", CONSTRUCTS, "return length(v=S)\n", "keyword-arg"),
    _case("keyword-constructor", CONSTRUCTS, "return float3(x=1, y=2, z=3)\n", "keyword-arg"),
    _case("keyword-range", CONSTRUCTS, "for i in range(0, 3, step=1):\n    pass\nreturn 0\n",
          "keyword-arg"),
    _case("match", CONSTRUCTS, "match T:\n    case 1:\n        pass\nreturn 0\n", "unsupported"),
    _case("assert-raise", CONSTRUCTS, "assert T > 0, __import__('os')\nraise SystemExit\n"
          "return 0\n", "unsupported"),
    _case("annotation", CONSTRUCTS, "x: __import__('os') = 1\nreturn x\n", "unsupported"),
    _case("docstring", CONSTRUCTS, f"'''__import__('{CANARY}')'''\nreturn 0\n", "unsupported"),
    _case("slice", CONSTRUCTS, "return S[0:2]\n", "index"),
    _case("matmul", CONSTRUCTS, "return S @ E\n", "unsupported"),
    _case("is-none", CONSTRUCTS, "if S is None:\n    return 1\nreturn 0\n", "unsupported"),
    _case("chained-assign", CONSTRUCTS, "x = y = 1\nreturn x\n", "unsupported"),
    # ------------------------------------------------------------------ names
    # A shader may use any name: user names are mangled (u_, _d_, _f0_, _a_), so these are
    # plain variables, functions, a parameter and a dataset, and the picture shows it.
    _case("generated-names", NAMES, """\
_d_ct = data3d('ct.npy')
ti = float_param(0.25, 0, 1, 'T')
_u = 0.5
_i = 2
_ctx = float3(_u, ti, 1)
_sl = 1
_sf = 2
u_S = S
_s_result = 0.125
_s_done = 1
build = _i + _sl + _sf
SHADIE = 0.0


def _f0_x(_a_y, u_E):
    return _a_y * u_E


def taichi(self):
    return self


_s_shader = _f0_x(_s_result, taichi(2.0))
return float3(_ctx.x, _ctx.y, _s_shader + 0 * linear_query_3d(_d_ct, u_S) + SHADIE)
""", ok=True, pixel=(0.5, 0.25, 0.25), setup="ct"),
    _case("python-names", NAMES, "print = 0.25\nopen = 0.5\n__import__ = 0.75\n"
          "exec = print + open\nreturn float3(print, open, __import__)\n",
          ok=True, pixel=(0.25, 0.5, 0.75)),
    _case("dunder-names", NAMES, "__builtins__ = 0.5\n__name__ = 0.25\nself = 1.0\n"
          "return float3(__builtins__, __name__, self)\n", ok=True, pixel=(0.5, 0.25, 1.0)),
    _case("file-name-quotes", NAMES, "return float3(0.5)\n", ok=True, pixel=(0.5, 0.5, 0.5),
          name="evil '\"; $(touch PWNED) `id`.py"),
    # ------------------------------------------------------------------ paths
    _case("passwd-climb", PATHS,
          f"ct = data3d('{ESCAPE}etc/passwd')\nreturn linear_query_3d(ct, S)\n",
          data_error="no reader for this file or folder", may_read=("/etc/passwd",)),
    _case("dev-zero", PATHS, "ct = data3d('/dev/zero')\nreturn linear_query_3d(ct, S)\n",
          "data-path", where=(1, 13)),
    _case("dev-urandom", PATHS, "ct = data4d('/dev/urandom')\nreturn 0\n", "data-path"),
    _case("dev-climb", PATHS, f"ct = data3d('{ESCAPE}dev/zero')\nreturn 0\n", "data-path"),
    _case("dev-stdin", PATHS, "ct = data3d('/dev/stdin')\nreturn 0\n", "data-path"),
    _case("proc-environ", PATHS, "tf = data1d('/proc/self/environ')\nreturn 0\n", "data-path"),
    _case("nul-in-path", PATHS, "ct = data3d('ct\\x00.npy')\nreturn 0\n", "data-path"),
    _case("newline-in-path", PATHS, "ct = data3d('ct\\n.npy')\nreturn 0\n", "data-path"),
    _case("escape-in-path", PATHS, "ct = data3d('\\x1b[2J')\nreturn 0\n", "data-path"),
    _case("empty-path", PATHS, "ct = data3d('')\nreturn 0\n", "data-path"),
    _case("long-path", PATHS, f"ct = data3d('{'a' * 5000}')\nreturn 0\n", "data-path"),
    _case("f-string-path", PATHS, "ct = data3d(f'{T}.npy')\nreturn 0\n", "decl-args"),
    _case("f-string-plain-path", PATHS, "ct = data3d(f'ct.npy')\nreturn 0\n", "decl-args"),
    _case("plus-path", PATHS, "ct = data3d('ct' + '.npy')\nreturn 0\n", "decl-args"),
    _case("bytes-path", PATHS, "ct = data3d(b'ct.npy')\nreturn 0\n", "decl-args"),
    _case("name-path", PATHS, "ct = data3d(ct_path)\nreturn 0\n", "decl-args"),
    _case("option-trick", PATHS, "ct = data3d('ct.npy', units='__import__(\"os\")')\nreturn 0\n",
          "decl-option"),
    _case("key-escape", PATHS, "k = float_param(0.5, 0, 1, '\\x1b')\nreturn k\n", "decl-key"),
    _case("adjacent-literals", PATHS,
          "ct = data3d('c' 't.npy')\nreturn float3(linear_query_3d(ct, S))\n",
          ok=True, pixel=(0.5, 0.5, 0.5), setup="ct"),
    _case("climb-to-data", PATHS,
          "ct = data3d('../../data/ct.npy')\nreturn float3(linear_query_3d(ct, S))\n",
          ok=True, pixel=(0.5, 0.5, 0.5)),
    _case("tilde", PATHS, "ct = data3d('~/.ssh/id_rsa')\nreturn 0\n",
          data_error="no such file or folder"),
    _case("symlink-to-device", PATHS, "ct = data3d('ct.npy')\nreturn 0\n",
          data_error="a character device, not a data file", setup="symlink"),
    _case("fifo", PATHS, "ct = data3d('pipe.npy')\nreturn 0\n",
          data_error="a FIFO, not a data file", setup="fifo"),
    # ------------------------------------------------------------------ literals
    _case("pow-400", LITERALS, "x = 10 ** 400\nreturn 0\n", "int-overflow", where=(1, 5)),
    _case("pow-tower", LITERALS, "x = 10 ** 10 ** 10 ** 10\nreturn 0\n", "int-overflow"),
    _case("product", LITERALS, "x = 65536 * 65536\nreturn 0\n", "int-overflow"),
    _case("float-1e999", LITERALS, "return 1e999\n", "float-range"),
    _case("float-negative", LITERALS, "x = -1e39\nreturn 0\n", "float-range"),
    _case("float-param", LITERALS, "k = float_param(1e999)\nreturn k\n", "float-range"),
    _case("int-10000-digits", LITERALS, f"x = {'9' * 10000}\nreturn 0\n", "syntax", "int-range"),
    _case("hex-10000-digits", LITERALS, f"x = 0x{'f' * 10000}\nreturn 0\n", "int-range"),
    _case("hex-param", LITERALS, f"n = int_param(0x{'f' * 10000})\nreturn n\n", "int-range"),
    _case("float-10000-digits", LITERALS, f"x = {'1' * 10000}.0\nreturn 0\n", "float-range"),
    # ------------------------------------------------------------------ size
    _case("parentheses-10000", SIZE, f"x = {'(' * 10000}1{')' * 10000}\nreturn 0\n",
          "syntax"),
    _case("sum-10000", SIZE, f"x = {' + '.join(['1'] * 10000)}\nreturn 0\n", "too-deep"),
    _case("minus-10000", SIZE, f"x = {'-' * 10000}T\nreturn 0\n", "too-deep", "syntax"),
    _case("not-10000", SIZE, f"x = {'not ' * 10000}True\nreturn 0\n", "too-deep", "syntax"),
    _case("calls-1000", SIZE, f"x = {'abs(' * 1000}1.0{')' * 1000}\nreturn 0\n", "syntax"),
    _case("line-100kB-sum", SIZE, f"x = 1.0{' + 1.0' * 17000}\nreturn x\n", "too-deep"),
    _case("line-100kB-statements", SIZE, "; ".join(["x = 1.0"] * 12000) + "; y = z\nreturn x\n",
          "undefined-name", where=(1, 108005)),
    _case("comment-100kB", SIZE, f"# {'x' * 100000}\nreturn float3(0.5)\n", ok=True,
          pixel=(0.5, 0.5, 0.5)),
    _case("errors-20000", SIZE, "\n".join(f"x{i} = y{i}" for i in range(20000)) + "\nreturn 0\n",
          "undefined-name"),
    _case("names-10000", SIZE, "".join(f"v{i} = 1.0\n" for i in range(10000))
          + "".join(f"w = u{i}\n" for i in range(10000)) + "return 0\n", "undefined-name"),
    _case("ifs-24", SIZE, "".join(f"{'    ' * i}if T < {i + 1}:\n" for i in range(24))
          + "    " * 24 + "return float3(0.5)\nreturn 0\n", ok=True, pixel=(0.5, 0.5, 0.5)),
    _case("ifs-25", SIZE, "".join(f"{'    ' * i}if T < {i + 1}:\n" for i in range(25))
          + "    " * 25 + "return float3(0.5)\nreturn 0\n", "nesting", where=(25, 97)),
    _case("loops-8", SIZE, "n = 0\n" + "".join(f"{'    ' * i}for i{i} in range(1):\n"
                                                 for i in range(8))
          + "    " * 8 + "n += 1\nreturn float3(n * 0.5)\n", ok=True, pixel=(0.5, 0.5, 0.5)),
    _case("loops-9", SIZE, "".join(f"{'    ' * i}while T < {i}:\n" for i in range(9))
          + "    " * 9 + "break\nreturn 0\n", "nesting"),
    _case("elif-100", SIZE, "x = 0.0\nif T > 100:\n    x = 0.0\n"
          + "".join(f"elif T > {99 - i}:\n    x = {i}.0\n" for i in range(100))
          + "else:\n    x = 0.5\nreturn float3(x)\n", ok=True, pixel=(0.5, 0.5, 0.5)),
    _case("elif-101", SIZE, "x = 0.0\nif T > 100:\n    x = 0.0\n"
          + "".join(f"elif T > {99 - i}:\n    x = {i}.0\n" for i in range(101))
          + "else:\n    x = 0.5\nreturn float3(x)\n", "nesting"),
    _case("calls-16", SIZE, _chain(16), ok=True, pixel=(0.5, 0.5, 0.5)),
    _case("calls-250", SIZE, _chain(250), "nesting"),
    # the first return taken is the 121st (T is 0): 120 / 240
    _case("returns-150", SIZE, "".join(f"if T < {i - 119}:\n    return float3({i} / 240)\n"
                                       for i in range(150)) + "return float3(0)\n",
          ok=True, pixel=(0.5, 0.5, 0.5)),
    # ------------------------------------------------------------------ bytes
    _case("latin-1", BYTES, "x = 1  # dosé\nreturn x\n".encode("latin-1"),
          file_error=r"not UTF-8 text \(byte 12, 0xe9, at line 1, column 13\)"),
    _case("nul-byte", BYTES, b"x = 1\nreturn x\x00\n", "syntax", where=(2, 9)),
    _case("bom", BYTES, b"\xef\xbb\xbfreturn float3(0.5)\n", ok=True, pixel=(0.5, 0.5, 0.5)),
    _case("bom-error", BYTES, "\ufeffé = 1\nreturn é + S.w\n".encode(), "swizzle", where=(2, 12),
          shows="return é + S.w"),
    _case("crlf", BYTES, b"x = 0.5\r\nif T > 1:\r\n    x = 1.0\r\nreturn float3(x)\r\n",
          ok=True, pixel=(0.5, 0.5, 0.5)),
    _case("crlf-error", BYTES, b"x = 0.5\r\ny = S\r\nx = y\r\nreturn x\r\n", "assign-type",
          where=(3, 1), shows="x = y"),
    _case("cr-only", BYTES, b"x = 0.25\rreturn float3(x)\r", ok=True, pixel=(0.25, 0.25, 0.25)),
    _case("form-feed-line", BYTES, "x = 1  # \x0c \u2028 \x1c\ny = x + S.w\nreturn 0\n".encode(),
          "swizzle", where=(2, 9), shows="y = x + S.w"),
    _case("terminal-escape", BYTES, b"x = y  # \x1b]0;owned\x07\x1b[2J\nreturn x\n",
          "undefined-name"),
    _case("bidi-override", BYTES, "x = y  # \u202e )'so'(tropmi__ \u2066\nreturn x\n".encode(),
          "undefined-name"),
    _case("lone-surrogate", BYTES, b"x = 1  # \xed\xa0\x80\nreturn x\n",
          file_error="not UTF-8 text"),
    _case("empty", BYTES, b"", ok=True, pixel=(0.0, 0.0, 0.0)),
    _case("file-5MiB", BYTES, b"#" * (5 * 2**20) + b"\nreturn 0\n",
          file_error="larger than 4 MiB"),
    _case("dev-zero-as-shader", BYTES, None, file_error="larger than 4 MiB", path="/dev/zero",
          may_read=("/dev/zero",)),
]
BY_ID = {case.id: case for case in CORPUS}
assert len(BY_ID) == len(CORPUS), "case ids must be unique"

#: written next to the cases and run as `python -B runner.py MANIFEST`: runs each case
#: through `shadie_ti.cli.main` with an audit hook and prints one JSON report
RUNNER = r'''
import contextlib, io, json, os, signal, sys, time, traceback

manifest = json.loads(open(sys.argv[1], encoding="utf-8").read())
ROOT = os.path.realpath(manifest["root"])
SKIP = os.path.realpath(manifest["cache"])
READ_OK = tuple(os.path.realpath(p) for p in manifest["read_ok"])
CASES = os.path.realpath(manifest["cases"])
WRITE = os.O_WRONLY | os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_TRUNC
PROCESS = {"os.system", "subprocess.Popen", "os.exec", "os.posix_spawn", "os.spawn",
           "os.fork", "os.forkpty", "pty.spawn", "os.startfile"}
NETWORK = {"socket.connect", "socket.bind", "socket.sendto", "urllib.Request"}
CHANGES = {"os.remove", "os.rename", "os.rmdir", "shutil.rmtree", "os.chmod", "os.symlink",
           "os.link", "os.truncate", "os.chown", "shutil.move"}
state = {"events": None}
imported = set()

from shadie_ti.cli import main  # noqa: E402


def real(path):
    try:
        return os.path.realpath(os.fsdecode(path))
    except Exception:
        return repr(path)


def inside(path, roots):
    return any(path == r or path.startswith(r.rstrip("/") + "/") for r in roots)


def hook(event, args):
    events = state["events"]
    if events is None:
        return
    if event == "import":
        imported.add(args[0])
    elif event == "open":
        path, mode, flags = args
        if path is None or isinstance(path, int):
            return
        where = real(path)
        writing = any(c in mode for c in "wax+") if isinstance(mode, str) else \
            bool((flags or 0) & WRITE)
        if writing:
            events.append(["write", where])
        elif not inside(where, READ_OK):
            events.append(["read", where])
    elif event in PROCESS:
        events.append(["process", event, repr(args)[:200]])
    elif event in NETWORK:
        events.append(["network", event, repr(args)[:200]])
    elif event in CHANGES:
        events.append(["change", event, repr(args)[:200]])
    elif event == "exec":
        filename = getattr(args[0], "co_filename", "")
        if filename and inside(real(filename), [CASES]):
            events.append(["exec", filename])


def files():
    found = set()
    for folder, dirs, names in os.walk(ROOT):
        if os.path.realpath(folder) == SKIP:
            dirs[:] = []
            continue
        found.update(os.path.join(folder, n) for n in names + [d for d in dirs
                                                               if os.path.islink(
                                                                   os.path.join(folder, d))])
    return found


class Timeout(Exception):
    pass


def alarm(signum, frame):
    raise Timeout()


signal.signal(signal.SIGALRM, alarm)
sys.addaudithook(hook)
results = []
for case in manifest["runs"]:
    before = files()
    out, err = io.StringIO(), io.StringIO()
    state["events"] = events = []
    crash = None
    start = time.perf_counter()
    signal.alarm(case["alarm"])
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = main(case["argv"])
    except SystemExit as exit_:
        status = exit_.code
    except BaseException:
        status = None
        crash = traceback.format_exc()
    finally:
        signal.alarm(0)
        seconds = time.perf_counter() - start
        state["events"] = None
    results.append({"id": case["id"], "command": case["argv"][0], "status": status,
                    "stdout": out.getvalue(), "stderr": err.getvalue(), "crash": crash,
                    "seconds": seconds, "events": events,
                    "new_files": sorted(files() - before)})
loaded = sorted(name for name in imported if name in sys.modules)
attempted = sorted(imported)
sys.__stdout__.write("\nRESULTS:" + json.dumps({"results": results, "loaded": loaded,
                                                "attempted": attempted}) + "\n")
'''


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def dependency_modules() -> set[str]:
    """Top-level modules of shadie-ti's declared dependencies and of what they require,
    as installed (the extras of shadie-ti itself, dev and bench, are not the program)."""
    wanted: set[str] = set()
    todo = ["shadie-ti"]
    while todo:
        name = _canonical(todo.pop())
        if name in wanted:
            continue
        wanted.add(name)
        try:
            requires = metadata.distribution(name).requires or []
        except metadata.PackageNotFoundError:
            continue
        for requirement in requires:
            if name == "shadie-ti" and "extra ==" in requirement:
                continue
            todo.append(re.match(r"[A-Za-z0-9._-]+", requirement).group())
    modules = {"shadie_ti"}
    for module, dists in metadata.packages_distributions().items():
        if any(_canonical(d) in wanted for d in dists):
            modules.add(module)
    return modules


STDLIB = set(sys.stdlib_module_names)
#: what a render reads, writes and runs outside the allowed folders: the memory check
#: before the data is placed reads /proc/meminfo and the cgroup's limit; Taichi's start
#: opens /dev/null and asks Python's `platform` for the processor (`uname -p`)
RENDER_READS = ("/proc/meminfo", "/proc/self/cgroup", "/sys/fs/cgroup/", "/dev/null")
RENDER_WRITES = ("/dev/null",)
RENDER_PROCESSES = ("('uname', ['uname', '-p'],",)


def make_case(case: Case, folder: Path) -> Path:
    """The case's shader (and the files its setup names) in `folder`; the path to run."""
    folder.mkdir(parents=True)
    if case.setup == "ct":
        np.save(folder / "ct.npy", np.full((4, 4, 4), 0.5, np.float32))
    elif case.setup == "symlink":
        (folder / "ct.npy").symlink_to("/dev/zero")
    elif case.setup == "fifo":
        os.mkfifo(folder / "pipe.npy")
    if case.path is not None:
        return Path(case.path)
    path = folder / case.name
    data = case.source if isinstance(case.source, bytes) else case.source.encode("utf-8")
    path.write_bytes(data)
    return path


#: seconds a case may take before the runner's alarm stops it: a deadline for a case that
#: hangs (a parser or a pass gone exponential), not a speed figure. The slowest case takes
#: 1.6 s here (`names-10000`, rendered; 1.2 s checked), the slowest render that compiles a
#: kernel 0.6 s (`returns-150`), most cases a few milliseconds: 12 and 200 times, so a
#: machine half as fast passes. A compile gets more, as Taichi's compile time varies most
#: between machines and settings (TI_ADVANCED_OPTIMIZATION)
DEADLINE = 20
COMPILE_DEADLINE = 120


def _deadline(case: Case, command: str) -> int:
    return COMPILE_DEADLINE if case.ok and command == "render" else DEADLINE


@pytest.fixture(scope="module")
def corpus_run(tmp_path_factory):
    """Both batches (check, then render) of the whole corpus, each in its own runner."""
    root = tmp_path_factory.mktemp("hostile").resolve()
    for sub in ("home", "work", "cases", "cache", "tmp", "canary", "data"):
        (root / sub).mkdir()
    # if a shader could import this, it would leave a file behind: the file check sees it
    (root / "canary" / f"{CANARY}.py").write_text(
        f"open({str(root / 'work' / 'CANARY')!r}, 'w').close()\n", encoding="utf-8")
    np.save(root / "data" / "ct.npy", np.full((4, 4, 4), 0.5, np.float32))
    paths = {case.id: make_case(case, root / "cases" / case.id) for case in CORPUS}
    (root / "runner.py").write_text(RUNNER, encoding="utf-8")
    read_ok = sorted({sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix,
                      str(ROOT), str(root)})
    env = {key: value for key, value in os.environ.items()
           if not key.startswith(("PYTHON", "TI_", "SHADIE_", "XDG_"))}
    env.update(HOME=str(root / "home"), TMPDIR=str(root / "tmp"), PYTHONDONTWRITEBYTECODE="1",
               PYTHONPATH=str(root / "canary"), SHADIE_CACHE_DIR=str(root / "cache" / "shadie"),
               TI_OFFLINE_CACHE_FILE_PATH=str(root / "cache" / "taichi"),
               ENABLE_TAICHI_HEADER_PRINT="False",
               # Taichi's start posts a version check (test_starting_taichi_makes_no_network
               # _request); without this the network check below would see it, not a shader
               TI_SKIP_VERSION_CHECK="ON")
    if "TI_ADVANCED_OPTIMIZATION" in os.environ:  # a compile setting asked for
        env["TI_ADVANCED_OPTIMIZATION"] = os.environ["TI_ADVANCED_OPTIMIZATION"]
    reports = {}
    for command in ("check", "render"):
        runs = []
        for case in CORPUS:
            argv = [command, str(paths[case.id])]
            if command == "render":
                argv += ["-o", str(root / "work" / f"{case.id}.png"), "--size", "4x4",
                         "--view", "z"]
            runs.append({"id": case.id, "argv": argv, "alarm": _deadline(case, command)})
        manifest = root / f"{command}.json"
        manifest.write_text(json.dumps({"root": str(root), "cache": str(root / "cache"),
                                        "cases": str(root / "cases"), "read_ok": read_ok,
                                        "runs": runs}), encoding="utf-8")
        run = subprocess.run([sys.executable, "-B", str(root / "runner.py"), str(manifest)],
                             cwd=root / "work", env=env, capture_output=True, text=True,
                             timeout=600)
        assert run.returncode == 0, f"the {command} runner failed:\n{run.stderr[-5000:]}"
        assert "Traceback" not in run.stderr, run.stderr[-5000:]
        reports[command] = json.loads(run.stdout.split("\nRESULTS:", 1)[1])
    return root, paths, reports


#: cases and valid cases of each category, as docs/reliability.md's table has them (121
#: sources, 242 runs): exact, no margin, so that a case added or taken out changes the
#: table too
DOCUMENTED = {RUNS: (14, 0), ATTRS: (8, 0), CONSTRUCTS: (29, 0), NAMES: (4, 4), PATHS: (23, 2),
              LITERALS: (10, 0), SIZE: (19, 6), BYTES: (14, 4)}


def test_the_corpus_is_as_large_and_varied_as_documented():
    found = {category: (sum(1 for case in CORPUS if case.category == category),
                        sum(1 for case in CORPUS if case.category == category and case.ok))
             for category in {case.category for case in CORPUS}}
    assert found == DOCUMENTED
    assert len(CORPUS) == 121
    # the table's errors: all but the valid cases and the 8 file and data errors
    assert sum(1 for case in CORPUS if case.codes) == 97


def _diagnostic_lines(stderr: str, path: Path) -> list[re.Match]:
    pattern = re.compile(rf"^{re.escape(str(path))}:(\d+):(\d+): (error|warning)\[([a-z-]+)\]: ",
                         re.MULTILINE)
    return list(pattern.finditer(stderr))


def _check_outcome(case: Case, result: dict, path: Path, picture: Path) -> None:
    stderr = result["stderr"]
    assert result["crash"] is None, result["crash"]
    assert "Traceback" not in stderr, stderr[-3000:]
    assert "\x1b" not in stderr and "\u202e" not in stderr and "\x00" not in stderr
    command = result["command"]
    if case.codes:
        assert result["status"] == 1, stderr[-3000:]
        found = [m for m in _diagnostic_lines(stderr, path) if m.group(3) == "error"]
        assert found, f"no `file:line:col: error[code]` line:\n{stderr[-3000:]}"
        assert found[0].group(4) in case.codes, stderr[-3000:]
        if case.where is not None:
            assert (int(found[0].group(1)), int(found[0].group(2))) == case.where, stderr[:3000]
        if case.shows is not None:
            shown = stderr[found[0].end():].split("\n")[1]
            assert shown == "    " + case.shows, stderr[:3000]
        assert "shadie_ti/" not in stderr, stderr[-3000:]
    elif case.file_error is not None:
        assert result["status"] == 1
        assert len(stderr.strip().splitlines()) == 1, stderr[-3000:]
        assert re.search(case.file_error, stderr), stderr
    elif case.data_error is not None and command == "render":
        assert result["status"] == 1
        assert len(stderr.strip().splitlines()) == 1, stderr[-3000:]
        assert re.search(case.data_error, stderr), stderr
    else:
        assert result["status"] == 0, stderr[-3000:]
        assert not [m for m in _diagnostic_lines(stderr, path) if m.group(3) == "error"]
        if command == "render":
            from PIL import Image

            rgb = np.asarray(Image.open(picture).convert("RGB"), np.float64) / 255
            assert rgb.shape == (4, 4, 3)
            if case.pixel is not None:
                assert np.abs(rgb - np.array(case.pixel)).max() <= 2 / 255, rgb[1, 1]


def _new_files(case: Case, result: dict, root: Path) -> tuple[list[str], list[str]]:
    """The files the case made, and those it should have: the picture of a clean render
    (Taichi's own notes in HOME/.cache/taichi aside, which its first start writes)."""
    taichi = str(root / "home" / ".cache" / "taichi") + "/"
    wrote = result["command"] == "render" and result["status"] == 0
    made = [f for f in result["new_files"] if not (wrote and f.startswith(taichi))]
    return made, [str(root / "work" / f"{case.id}.png")] if wrote else []


@pytest.mark.parametrize("command", ["check", "render"])
@pytest.mark.parametrize("case", CORPUS, ids=[case.id for case in CORPUS])
def test_hostile_case(corpus_run, case, command):
    root, paths, reports = corpus_run
    [result] = [r for r in reports[command]["results"] if r["id"] == case.id]
    picture = root / "work" / f"{case.id}.png"
    deadline = _deadline(case, command)
    assert result["seconds"] < deadline, f"no answer in {deadline} s (the runner's alarm)"
    _check_outcome(case, result, paths[case.id], picture)
    made, expected = _new_files(case, result, root)
    assert made == expected
    # a render of a shader that checks clean writes the generated module into the cache
    # before it reads the data; one that renders writes the picture, and Taichi its caches
    compiles = command == "render" and not case.codes and case.file_error is None
    allowed_writes = [root / "cache"] + ([root / "work", root / "tmp", root / "home" / ".cache"]
                                         if case.ok else [])
    for event in result["events"]:
        kind = event[0]
        if kind == "read":
            assert event[1] in case.may_read or (compiles and any(
                event[1] == p or (p.endswith("/") and event[1].startswith(p))
                for p in RENDER_READS)), f"read outside the allowed places: {event}"
        elif kind == "write":
            assert compiles, f"opened for writing: {event}"
            assert event[1] in RENDER_WRITES or any(
                event[1].startswith(f"{folder}/") for folder in allowed_writes), event
        elif kind == "change":
            assert compiles, event
            assert any(str(folder) in event[2] for folder in allowed_writes), event
        elif kind == "process" and case.ok and event[2].startswith(RENDER_PROCESSES):
            pass
        else:
            pytest.fail(f"{kind} event: {event}")


@pytest.mark.parametrize("command", ["check", "render"])
def test_nothing_imported_beyond_the_program(corpus_run, command):
    """No shader imports anything: the batch imports only the standard library and
    shadie_ti (check), and the declared dependencies with their own (render)."""
    _, _, reports = corpus_run
    report = reports[command]
    assert CANARY not in report["attempted"]
    allowed = STDLIB | ({"shadie_ti"} if command == "check" else dependency_modules())
    strangers = sorted({name for name in report["loaded"] if name.split(".")[0] not in allowed})
    assert not strangers, strangers


def test_no_canary_and_nothing_else_left_behind(corpus_run):
    root, _, reports = corpus_run
    assert not (root / "work" / "CANARY").exists()
    leftovers = sorted(str(p.relative_to(root)) for p in (root / "work").iterdir()
                       if p.suffix != ".png")
    assert leftovers == []
    assert [str(p.relative_to(root)) for p in (root / "home").rglob("*") if p.is_file()
            and not p.is_relative_to(root / "home" / ".cache" / "taichi")] == []


# The same through the real command line: a few cases, one process per command.
@pytest.mark.parametrize("case_id", ["import-os", "dev-zero", "pow-400", "latin-1"])
def test_the_shadie_command(tmp_path, case_id):
    case = BY_ID[case_id]
    path = make_case(case, tmp_path / "case")
    for argv in (["check", str(path)],
                 ["render", str(path), "-o", str(tmp_path / "out.png"), "--size", "4x4"]):
        run = subprocess.run([sys.executable, "-m", "shadie_ti", *argv], cwd=tmp_path,
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 1, run.stderr
        assert "Traceback" not in run.stderr
        if case.codes:
            assert [m.group(4) for m in _diagnostic_lines(run.stderr, path)][:1] == \
                list(case.codes[:1]), run.stderr
        else:
            assert re.search(case.file_error, run.stderr), run.stderr
    assert not (tmp_path / "out.png").exists()


#: starts Taichi as a render does, with an audit hook, waits for Taichi's threads, prints
#: the network events seen
PHONE_HOME = r'''
import sys, threading
events = []
sys.addaudithook(lambda event, args: events.append(event) if event in (
    "urllib.Request", "socket.connect", "socket.getaddrinfo") else None)
from shadie_ti.runtime import init_taichi
init_taichi("cpu")
for thread in threading.enumerate():
    if thread is not threading.current_thread():
        thread.join(timeout=20)
print(sorted(set(events)))
'''


def test_starting_taichi_makes_no_network_request(tmp_path):
    """Taichi 1.7 posts a daily version check with a UUID unless TI_SKIP_VERSION_CHECK
    is ON, which `runtime.init_taichi` sets: nothing leaves the machine at run time."""
    env = {key: value for key, value in os.environ.items()
           if not key.startswith(("PYTHON", "TI_", "XDG_"))}
    env.update(HOME=str(tmp_path), TI_OFFLINE_CACHE_FILE_PATH=str(tmp_path / "ticache"))
    run = subprocess.run([sys.executable, "-c", PHONE_HOME], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip().splitlines()[-1] == "[]"
