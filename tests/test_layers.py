"""The import layers of the package, read from the source (lazy imports inside functions count).

core imports nothing above it and has no import circle; io imports no plugins; no production
module imports the test fakes (flint.testing) or the speed harness (flint.bench, whose only
importer outside itself is the bench command).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH_COMMAND = "flint.plugins.commands.bench"


def _module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[0] == "plugins":  # plugins/<dist>/<package>/...
        parts = parts[2:]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _production_files() -> list[Path]:
    files = sorted((REPO / "flint").rglob("*.py"))
    files += sorted(p for p in (REPO / "plugins").glob("*/flint_*/**/*.py"))
    return [p for p in files if p.name != "testing.py"]


def _type_checking_lines(tree: ast.Module) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def imports_of(path: Path, *, top_level_only: bool = False) -> set[str]:
    """Modules ``path`` imports at run time (``if TYPE_CHECKING:`` blocks excluded)."""
    tree = ast.parse(path.read_text())
    skip = _type_checking_lines(tree)
    nodes = tree.body if top_level_only else ast.walk(tree)
    found: set[str] = set()
    for node in nodes:
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


def _inside(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


GRAPH = {_module_name(p): imports_of(p) for p in _production_files()}


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if _inside(m, "flint.core")))
def test_core_imports_nothing_above_it(module: str) -> None:
    above = {m for m in GRAPH[module] if _inside(m, "flint") and not _inside(m, "flint.core")}
    assert not above, f"{module} imports {sorted(above)}"


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if _inside(m, "flint.io")))
def test_io_imports_no_plugins(module: str) -> None:
    bad = {m for m in GRAPH[module] if _inside(m, "flint.plugins") or _inside(m, "flint_")}
    assert not bad, f"{module} imports {sorted(bad)}"


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_production_code_imports_neither_test_fakes_nor_the_bench(module: str) -> None:
    assert not any(_inside(m, "flint.testing") for m in GRAPH[module]), module
    if not (_inside(module, "flint.bench") or module == BENCH_COMMAND):
        assert not any(_inside(m, "flint.bench") for m in GRAPH[module]), module


def test_core_has_no_import_circle() -> None:
    core = {
        _module_name(p): {m for m in imports_of(p, top_level_only=True) if _inside(m, "flint.core")}
        for p in sorted((REPO / "flint" / "core").glob("*.py"))
    }
    deps = {m: {d for d in ds if d in core and d != m} for m, ds in core.items()}

    def reaches(start: str, target: str, seen: set[str]) -> bool:
        for d in deps[start]:
            if d == target or (d not in seen and reaches(d, target, seen | {d})):
                return True
        return False

    circles = sorted(m for m in deps if reaches(m, m, {m}))
    assert not circles, f"import circle through {circles}"


def test_the_layer_check_sees_lazy_imports(tmp_path: Path) -> None:
    mod = tmp_path / "m.py"
    mod.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from flint.plugins import x\n"
        "def f():\n    from flint.testing import make_frame\n"
    )
    found = imports_of(mod)
    assert "flint.testing" in found and "flint.plugins" not in found
