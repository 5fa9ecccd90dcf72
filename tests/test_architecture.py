"""The rooms of docs/architecture.md import only what the page says they may.

Every module's imports (top level and inside functions) are read with `ast`, relative
ones resolved, and checked against the rules of the page's table."""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "shadie_ti"
STDLIB = set(sys.stdlib_module_names) | {"__future__"}

RULES = {
    # room: (our modules it may import, third-party top-level packages it may import)
    "ast_types": ({"shadie_ti", "shadie_ti.ast_types", "shadie_ti.errors"}, set()),
    "to_taichi": ({"shadie_ti", "shadie_ti.ast_types", "shadie_ti.to_taichi",
                   "shadie_ti.volumes4d.dataset", "shadie_ti.volumes4d.stream",
                   "shadie_ti.atomic", "shadie_ti.caches", "shadie_ti.errors",
                   "shadie_ti.version"},
                  {"taichi", "numpy", "scipy"}),
    "volumes4d": ({"shadie_ti", "shadie_ti.volumes4d", "shadie_ti.atomic", "shadie_ti.caches",
                   "shadie_ti.errors", "shadie_ti.forking", "shadie_ti.version"},
                  {"numpy", "scipy", "pydicom", "nibabel", "SimpleITK", "tqdm", "PIL", "skimage"}),
    # plan evaluation: a room at the level of the public API
    "dose_volume": ({"shadie_ti", "shadie_ti.dose_volume", "shadie_ti.volumes4d",
                     "shadie_ti.to_taichi", "shadie_ti.taichi_start", "shadie_ti.atomic",
                     "shadie_ti.errors"},
                    {"numpy", "taichi", "pydicom", "matplotlib"}),
}
CLIENTS = ("shadie_ti.ui", "shadie_ti.offline", "shadie_ti.notebook", "shadie_ti.cli",
           "shadie_ti.__main__")
# conveniences of the public API that reach a client lazily, inside the method
API_CONVENIENCES = {("runtime.py", "shadie_ti.offline"), ("runtime.py", "shadie_ti.notebook")}


def imports(path: Path) -> set[str]:
    module = "shadie_ti." + ".".join(path.relative_to(PACKAGE).with_suffix("").parts)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    if path.name == "__init__.py":
        module = module.removesuffix(".__init__")
        package = module
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        found |= imported_names(node, package)
    return found


def imported_names(node: ast.AST, package: str) -> set[str]:
    """The modules an import statement names (relative ones resolved against `package`);
    nothing for any other node."""
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names}
    if not isinstance(node, ast.ImportFrom):
        return set()
    if not node.level:
        return {node.module or ""}
    base = package.split(".")
    base = base[:len(base) - node.level + 1]
    name = ".".join(base + ([node.module] if node.module else []))
    found = {name}
    if not node.module:  # from . import x: x when it is a module
        folder = PACKAGE.joinpath(*name.split(".")[1:])
        found |= {f"{name}.{alias.name}" for alias in node.names
                  if (folder / f"{alias.name}.py").exists() or (folder / alias.name).is_dir()}
    return found


def allowed(name: str, ours: set[str], third: set[str]) -> bool:
    top = name.split(".")[0]
    if top == "shadie_ti":
        return name in ours or any(name.startswith(room + ".") for room in ours
                                   if room != "shadie_ti")
    return top in STDLIB or top in third


@pytest.mark.parametrize("room", sorted(RULES))
def test_each_room_imports_only_what_it_may(room):
    ours, third = RULES[room]
    bad = [(path.name, name) for path in sorted((PACKAGE / room).glob("*.py"))
           for name in sorted(imports(path)) if not allowed(name, ours, third)]
    assert bad == []


def test_nothing_below_the_clients_imports_them():
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = ".".join(("shadie_ti",) + path.relative_to(PACKAGE).with_suffix("").parts)
        if module.startswith(CLIENTS):
            continue
        for name in imports(path):
            client = next((c for c in CLIENTS if name == c or name.startswith(c + ".")), None)
            if client and (path.name, client) not in API_CONVENIENCES:
                bad.append((str(path.relative_to(PACKAGE)), name))
    assert bad == []


def test_no_client_imports_another_but_the_cli():
    """`offline` (movies) and `ui` (the viewer) share what they need through the rooms
    below (`volumes4d.files.signature`), never through each other."""
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = ".".join(("shadie_ti",) + path.relative_to(PACKAGE).with_suffix("").parts)
        own = next((c for c in CLIENTS if module == c or module.startswith(c + ".")), None)
        if own is None or own in ("shadie_ti.cli", "shadie_ti.__main__"):
            continue
        bad += [(str(path.relative_to(PACKAGE)), name) for name in sorted(imports(path))
                if any(name == c or name.startswith(c + ".") for c in CLIENTS if c != own)]
    assert bad == []


def test_the_rules_catch_a_forbidden_import(tmp_path):
    """The checker itself: a front-end module importing NumPy is caught."""
    fake = PACKAGE / "ast_types" / "types.py"
    assert "numpy" not in imports(fake)
    assert not allowed("numpy", *RULES["ast_types"])
    assert not allowed("shadie_ti.runtime", *RULES["to_taichi"])
    assert allowed("shadie_ti.ast_types.types", *RULES["to_taichi"])


# --- volumes4d: the reader registry imports the readers, never the other way round ----------

VOLUMES4D = sorted(p for p in (PACKAGE / "volumes4d").glob("*.py") if p.name != "__init__.py")
# imports the module in a fresh interpreter with empty `shadie_ti` and `shadie_ti.volumes4d`
# packages, so their `__init__` (which imports the registry) does not run first: a reader
# that reached back into the registry would meet a half-made module and fail
IMPORT_ALONE = """
import importlib, sys, types
from pathlib import Path
root = Path(sys.argv[1])
for name, folder in (("shadie_ti", root), ("shadie_ti.volumes4d", root / "volumes4d")):
    package = types.ModuleType(name)
    package.__path__ = [str(folder)]
    sys.modules[name] = package
importlib.import_module(sys.argv[2])
"""


def _split_imports(path: Path) -> tuple[set[str], set[str]]:
    """The modules `path` imports when it is imported (module and class bodies), and those
    it imports only inside a function."""
    package = "shadie_ti." + ".".join(path.relative_to(PACKAGE).parent.parts)
    top: set[str] = set()
    in_functions: set[str] = set()

    def visit(node: ast.AST, inside: bool) -> None:
        (in_functions if inside else top).update(imported_names(node, package))
        for child in ast.iter_child_nodes(node):
            visit(child, inside or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                     ast.Lambda)))

    visit(ast.parse(path.read_text(encoding="utf-8")), False)
    return top, in_functions


@pytest.mark.parametrize("path", VOLUMES4D, ids=lambda p: p.stem)
def test_each_volumes4d_module_imports_alone(path):
    import subprocess

    module = f"shadie_ti.volumes4d.{path.stem}"
    done = subprocess.run([sys.executable, "-c", IMPORT_ALONE, str(PACKAGE), module],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_no_volumes4d_import_inside_a_function_dodges_a_cycle():
    """A function-level import of one of our modules is fine to keep a heavy library out
    of the import (nibabel, pydicom), never to hide a cycle: the module imported must not
    import, at its top, the module that imports it. The registry is imported by no
    reader at all."""
    names = {f"shadie_ti.volumes4d.{p.stem}": p for p in VOLUMES4D}
    top = {name: _split_imports(path)[0] & set(names) for name, path in names.items()}

    def reaches(start: str, goal: str) -> bool:
        seen, todo = set(), [start]
        while todo:
            name = todo.pop()
            if name == goal:
                return True
            if name not in seen:
                seen.add(name)
                todo += top.get(name, ())
        return False

    dodges = [(name, other) for name, path in names.items()
              for other in sorted(_split_imports(path)[1] & set(names)) if reaches(other, name)]
    assert dodges == []
    registry = "shadie_ti.volumes4d.registry"
    readers = sorted(top[registry])
    assert [r for r in readers if reaches(r, registry)] == []
    assert not any(registry in _split_imports(names[r])[1] for r in readers)
    assert "shadie_ti.volumes4d.frame_folders" in readers


def test_the_camera_models_import_without_the_renderer():
    """`ui.camera` (documented as "no Taichi, no window") and `offline.camera_path` share
    the camera's defaults through `shadie_ti.camera`, not through the runtime (which once
    loaded 24 of our modules, every reader included, for two constants)."""
    code = ("import sys, shadie_ti.ui.camera, shadie_ti.offline.camera_path; "
            "ours = sorted(m for m in sys.modules if m.startswith('shadie_ti')); "
            "print(ours); assert 'taichi' not in sys.modules; "
            "assert 'shadie_ti.runtime' not in ours and len(ours) <= 8, ours")
    import subprocess

    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=PACKAGE.parent, timeout=60)
    assert run.returncode == 0, run.stderr


def test_docs_architecture_names_every_module():
    """docs/architecture.md's "Every module" table lists exactly the package's files."""
    text = (PACKAGE.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    table = text.split("## Every module", 1)[1]
    listed = set(re.findall(r"^\| `([\w/]+\.py)` \|", table, re.M))
    files = {p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py")
             if "__pycache__" not in p.parts}
    assert listed == files, (sorted(files - listed), sorted(listed - files))


def _module_name(path: Path) -> str:
    return ("shadie_ti." + ".".join(path.relative_to(PACKAGE).with_suffix("").parts)
            ).removesuffix(".__init__")


def _edges(path: Path, modules: set[str]) -> set[str]:
    """The modules of ours that importing `path` imports, top level or inside functions:
    `from . import x` imports the module x (its package is being imported already), `from
    .. import name` the package itself."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if not node.level:
                base = node.module or ""
            else:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1]
                                + ([node.module] if node.module else []))
            names = {f"{base}.{alias.name}" for alias in node.names}
            found |= (names & modules) or {base}
            found |= {base} if names - modules else set()
    return {name for name in found if name in modules and name != module}


def test_no_import_cycle_anywhere():
    """No module of the package imports, at its top or inside a function, a module that
    imports it back (through any chain): each room can be read, tested and changed from
    the bottom up."""
    paths = {_module_name(p): p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts}
    graph = {name: _edges(path, set(paths)) for name, path in paths.items()}
    # the two documented conveniences of the API (`Shader.movie`, `Shader.interact`) that
    # reach their client inside the method: not yet moved out (issue 22's note)
    for module, client in API_CONVENIENCES:
        graph[f"shadie_ti.{module.removesuffix('.py')}"] = {
            name for name in graph[f"shadie_ti.{module.removesuffix('.py')}"]
            if not (name == client or name.startswith(client + "."))}
    cycles, index, low, stack, on = [], {}, {}, [], set()

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, cycles


def test_no_private_name_crosses_a_module():
    """`from x import _name` names another module's private helper: a room's inside."""
    crossing = []
    for path in PACKAGE.rglob("*.py"):
        if "__pycache__" in path.parts:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "")
                                                     .startswith("shadie_ti")):
                crossing += [f"{path.relative_to(PACKAGE)}: {alias.name}" for alias in node.names
                             if alias.name.startswith("_") and not alias.name.startswith("__")]
    assert not crossing, crossing
