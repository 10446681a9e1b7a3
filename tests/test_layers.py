"""The layer table in docs/architecture.md is true: no module imports a layer below its own.

Every `import` of a diffproxy module, at module level or inside a function, counts: a lazy
import is still a dependency.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "diffproxy"


def layer_table() -> list[list[str]]:
    """The table's rows, top to bottom: each row's module paths (files or folders, relative to ROOT)."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("## Layers", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in section.splitlines():
        if line.startswith("| `"):
            first = line.split("|")[1]
            rows.append(re.findall(r"`([^`]+)`", first))
    return rows


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str, rows: list[list[str]]) -> int | None:
    """The row whose path holds `module` (the longest match wins), or None if no row names it."""
    best, best_len = None, -1
    for i, paths in enumerate(rows):
        for p in paths:
            name = p.rstrip("/").removesuffix(".py").replace("/", ".")
            if (module == name or module.startswith(name + ".")) and len(name) > best_len:
                best, best_len = i, len(name)
    return best


def imports(path: Path) -> set[str]:
    """The diffproxy modules `path` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text())
    here = module_name(path).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "diffproxy"}
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            if target.split(".")[0] != "diffproxy":
                continue
            found.add(target)
            found |= {f"{target}.{a.name}" for a in node.names
                      if (PACKAGE.parent / (target.replace(".", "/") + f"/{a.name}.py")).exists()
                      or (PACKAGE.parent / target.replace(".", "/") / a.name).is_dir()}
    return found


def test_every_module_has_a_row():
    rows = layer_table()
    missing = [module_name(p) for p in PACKAGE.rglob("*.py")
               if layer_of(module_name(p), rows) is None and module_name(p) != "diffproxy"]
    assert not missing, f"modules with no row in the layer table: {missing}"


def test_no_import_goes_down_the_layer_table():
    rows = layer_table()
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        source = module_name(path)
        mine = layer_of(source, rows)
        if mine is None:
            continue
        for target in sorted(imports(path)):
            theirs = layer_of(target, rows)
            if theirs is not None and theirs > mine:
                wrong.append(f"{source} (row {mine}) imports {target} (row {theirs})")
    assert not wrong, "imports against the layer table:\n" + "\n".join(wrong)
