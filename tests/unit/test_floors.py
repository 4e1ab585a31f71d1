"""The floors of the code base (docs/architecture.md), checked by reading the source.

- core (``brooks/`` but ``brooks/launch``, ``brooks/cli.py``): imports no service, viewer or launch
  code;
- a service (``services/<name>/``, ``viewer/``): imports the core and itself, never another
  service, the viewer or the launch floor;
- launch (``brooks/launch/``, ``brooks/cli.py``, ``brooks/__main__.py``): may import anything.

Imports inside functions and ``importlib.import_module("...")`` with a literal count too. Also:
one installed import name (``brooks``), every package folder listed in pyproject.toml, and the
docstring coverage of public functions and classes, and one basename per test module.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SOURCES = ("brooks", "services", "viewer")
DOC_COVERAGE = 0.90  # share of public functions, classes and methods with a docstring


def source_files() -> list[Path]:
    return sorted(p for top in SOURCES for p in (ROOT / top).rglob("*.py"))


def module_name(path: Path) -> str:
    """The installed dotted name of a source file (services/ -> brooks.services, ...)."""
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    if parts[0] in ("services", "viewer"):
        parts.insert(0, "brooks")
    return ".".join(parts)


def floor(module: str) -> str:
    """``core``, ``launch``, ``service:<name>`` (viewer included) or ``outside``."""
    parts = module.split(".")
    if parts[0] != "brooks":
        return "outside"
    if len(parts) == 1:
        return "core"
    if parts[1] == "launch" or parts[1] in ("cli", "__main__"):
        return "launch"
    if parts[1] == "services":
        return f"service:{parts[2]}" if len(parts) > 2 else "core"
    if parts[1] == "viewer":
        return "service:viewer"
    return "core"


def imports(path: Path) -> list[tuple[int, str]]:
    """Every module ``path`` imports, anywhere in it, with its line."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            out.append((node.lineno, node.args[0].value))
    return out


def allowed(src: str, dst: str) -> bool:
    if src == "launch" or dst in ("outside", "core"):
        return True
    return src == dst  # a service imports itself; core imports no floor above it


def test_no_floor_imports_a_floor_above_or_beside_it():
    bad = []
    for path in source_files():
        src = floor(module_name(path))
        for line, mod in imports(path):
            top = mod.split(".")[0]
            if top in ("services", "viewer"):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {mod} (install name)")
            elif not allowed(src, floor(mod)):
                bad.append(f"{path.relative_to(ROOT)}:{line} ({src}) imports {mod}")
    assert not bad, "imports across floors:\n" + "\n".join(bad)


def test_the_check_sees_a_service_importing_another():
    """The rule above can fail: the classifier puts these on different floors."""
    assert allowed(floor("brooks.launch.table"), floor("brooks.services.sim"))
    assert not allowed(floor("brooks.services.arbiter.service"), floor("brooks.services.sim.x"))
    assert not allowed(floor("brooks.viewer.actions"), floor("brooks.services.behaviours.x"))
    assert not allowed(floor("brooks.ticks"), floor("brooks.launch.up"))
    assert not allowed(floor("brooks.services.mapper.core"), floor("brooks.viewer.state"))
    assert allowed(floor("brooks.services.mapper.core"), floor("brooks.mapfile"))


def test_every_package_folder_is_installed_under_brooks():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {module_name(p) for p in source_files() if p.name == "__init__.py"}
    assert found == listed, f"pyproject packages: missing {found - listed}, extra {listed - found}"
    assert {n.split(".")[0] for n in listed} == {"brooks"}
    for name, folder in cfg["package-dir"].items():
        assert (ROOT / folder / "__init__.py").exists(), f"{name} -> {folder}"


def docstrings() -> tuple[int, list[str]]:
    """(public definitions, the ones without a docstring)."""
    total, missing = 0, []

    def visit(body, path, prefix):
        nonlocal total
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                if node.name.startswith("_"):
                    continue
                total += 1
                if not ast.get_docstring(node):
                    missing.append(f"{path.relative_to(ROOT)}:{node.lineno} {prefix}{node.name}")
                if isinstance(node, ast.ClassDef):
                    visit(node.body, path, f"{prefix}{node.name}.")

    for path in source_files():
        tree = ast.parse(path.read_text())
        visit(tree.body, path, "")
    return total, missing


def test_public_functions_and_classes_say_what_they_are():
    total, missing = docstrings()
    share = 1 - len(missing) / total
    assert share >= DOC_COVERAGE, (
        f"docstring coverage {share:.1%} < {DOC_COVERAGE:.0%}; missing:\n" + "\n".join(missing)
    )


def test_every_module_says_what_it_is():
    bare = [
        str(p.relative_to(ROOT))
        for p in source_files()
        if p.name != "__init__.py" and not ast.get_docstring(ast.parse(p.read_text()))
    ]
    assert not bare, f"modules without a docstring: {bare}"


def test_test_modules_have_unique_basenames():
    """pytest (rootdir imports, no __init__.py) refuses two test modules of one basename and stops
    the whole run at collection: tests/unit/test_x.py beside tests/integration/test_x.py."""
    seen: dict[str, list[str]] = {}
    for p in sorted((ROOT / "tests").rglob("test_*.py")):
        seen.setdefault(p.name, []).append(str(p.relative_to(ROOT)))
    twice = {name: paths for name, paths in seen.items() if len(paths) > 1}
    assert not twice, f"test modules sharing a basename: {twice}"
