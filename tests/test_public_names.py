"""Tests use diffproxy's public names only: a private name (one leading underscore) may change
with its module, so a test that reaches for one tests the implementation, not the contract.

Counted: an import of a private module or name from diffproxy, and an attribute `x._name` where
`_name` is a private name that diffproxy defines (a function, class, method, module variable or
instance attribute), whatever `x` is. A subclass calling its diffproxy base's hook through
`super()` is the contract of that hook, not a reach inside, and is allowed; so is calling a hook of
another package (argparse's `_get_help_string`) that diffproxy overrides.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_names_defined(package: Path) -> set[str]:
    """Every private name diffproxy's modules define, less the methods of classes based on another
    package's class (a base written `package.Class`): those override that package's hooks."""
    names = set()
    for path in package.rglob("*.py"):
        tree = ast.parse(path.read_text())
        hooks = {id(item) for node in ast.walk(tree)
                 if isinstance(node, ast.ClassDef) and any(isinstance(b, ast.Attribute) for b in node.bases)
                 for item in node.body if isinstance(item, ast.FunctionDef)}
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and id(node) not in hooks:
                names.add(node.name)
            elif isinstance(node, (ast.Name, ast.Attribute)) and isinstance(node.ctx, ast.Store):
                names.add(node.id if isinstance(node, ast.Name) else node.attr)
    return {n for n in names if private(n)}


def private_uses(source: str, defined: set[str]) -> list[str]:
    """The private diffproxy names `source` imports or reads, as 'line N: what'."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "diffproxy":
            found += [(node.lineno, f"from {node.module} import {a.name}") for a in node.names
                      if any(private(p) for p in node.module.split(".")) or private(a.name)]
        elif isinstance(node, ast.Import):
            found += [(node.lineno, f"import {a.name}") for a in node.names
                      if a.name.split(".")[0] == "diffproxy" and any(private(p) for p in a.name.split("."))]
        elif isinstance(node, ast.Attribute) and node.attr in defined:
            through_super = (isinstance(node.value, ast.Call) and isinstance(node.value.func, ast.Name)
                             and node.value.func.id == "super")
            if not through_super:
                found.append((node.lineno, f".{node.attr}"))
    return [f"line {line}: {what}" for line, what in sorted(found)]


def test_no_test_uses_a_private_diffproxy_name():
    defined = private_names_defined(ROOT / "diffproxy")
    offences = {path.name: uses for path in sorted((ROOT / "tests").glob("*.py"))
                if (uses := private_uses(path.read_text(), defined))}
    assert not offences, offences


def test_the_check_sees_private_imports_and_attributes():
    source = ("from diffproxy.batch import run\nfrom diffproxy.generators.base import _hidden\n"
              "import diffproxy._internal\nrun._cache['cpu'] = 1\nbar._bar.n\nsuper()._render(p)\n"
              "parser._actions\nfrom os import _exit\n")
    assert private_uses(source, {"_cache", "_bar", "_render"}) == [
        "line 2: from diffproxy.generators.base import _hidden", "line 3: import diffproxy._internal",
        "line 4: ._cache", "line 5: ._bar"]
