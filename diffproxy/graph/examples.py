"""The example graphs shipped inside the package, and the one resolver that lets a graph's *name*
(`red_brick`) stand wherever a graph file's path does, so the examples work from an installed wheel
as well as from a checkout."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

EXAMPLES_DIR = Path(__file__).resolve().parent.parent / "assets" / "graphs"
# The graph name that means "choose": `optimize auto` and `batch --graphs auto` rank the bundled
# examples against each photo instead of taking one graph.
AUTO = "auto"


@dataclass(frozen=True)
class ExampleGraph:
    """One bundled graph: its name (the file stem), title, generator types and description."""

    name: str
    title: str
    generators: tuple[str, ...]
    description: str
    path: Path


def example_names() -> list[str]:
    return sorted(p.stem for p in EXAMPLES_DIR.glob("*.json"))


def resolve_graph_path(name_or_path: str | os.PathLike) -> Path:
    """An existing file wins; otherwise a bare example name (no folder, `.json` optional) means the
    bundled graph. Anything else is returned unchanged, for the loader to report as missing."""
    path = Path(name_or_path)
    if path.exists() or path.parent != Path("."):
        return path
    bundled = EXAMPLES_DIR / f"{path.stem}.json"
    return bundled if path.suffix in ("", ".json") and bundled.is_file() else path


def example_graphs() -> list[ExampleGraph]:
    """Every bundled graph, loaded and validated (so a broken example fails here, not in a user's run)."""
    from .loader import load_graph

    out = []
    for name in example_names():
        g = load_graph(EXAMPLES_DIR / f"{name}.json")
        types = tuple(dict.fromkeys(g.nodes[nid].type for nid in g.generator_nodes()))
        out.append(ExampleGraph(name, g.name, types, g.description, EXAMPLES_DIR / f"{name}.json"))
    return out
