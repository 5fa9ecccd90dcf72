"""The rooms of docs/architecture.md import only what the page says they may.

Every module's imports (top level and inside functions) are read with `ast`, relative
ones resolved, and checked against the rules of the page's table."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "shadie_ti"
STDLIB = set(sys.stdlib_module_names) | {"__future__"}

RULES = {
    # room: (our modules it may import, third-party top-level packages it may import)
    "ast_types": ({"shadie_ti", "shadie_ti.ast_types"}, set()),
    "to_taichi": ({"shadie_ti", "shadie_ti.ast_types", "shadie_ti.to_taichi",
                   "shadie_ti.volumes4d.dataset"}, {"taichi", "numpy", "scipy"}),
    "volumes4d": ({"shadie_ti", "shadie_ti.volumes4d"},
                  {"numpy", "scipy", "pydicom", "nibabel", "SimpleITK", "tqdm", "PIL"}),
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
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
                found.add(name)
                if not node.module:  # from . import x: x when it is a module
                    folder = PACKAGE.joinpath(*name.split(".")[1:])
                    found |= {f"{name}.{alias.name}" for alias in node.names
                              if (folder / f"{alias.name}.py").exists()
                              or (folder / alias.name).is_dir()}
            else:
                found.add(node.module or "")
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


def test_the_rules_catch_a_forbidden_import(tmp_path):
    """The checker itself: a front-end module importing NumPy is caught."""
    fake = PACKAGE / "ast_types" / "types.py"
    assert "numpy" not in imports(fake)
    assert not allowed("numpy", *RULES["ast_types"])
    assert not allowed("shadie_ti.runtime", *RULES["to_taichi"])
    assert allowed("shadie_ti.ast_types.types", *RULES["to_taichi"])
