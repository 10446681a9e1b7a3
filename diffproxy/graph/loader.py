"""Load, validate and save material graphs.

Validation runs in three passes, each naming the node and field at fault: JSON syntax (line and
column), structure (the JSON Schema), then meaning against the generator and filter registries
(node types, input slots, parameter values, the optimise list, cycles, outputs).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping

from .. import filters, generators
from ..errors import DiffproxyError, GraphError
from ..images import atomic_write_bytes
from ..params import ParamSpace
from .examples import example_names, resolve_graph_path
from .model import FILTER, GENERATOR, Graph, Node, check_mode, is_optimisable
from .placement import Placement
from .schema import check_structure

GENERATOR_ONLY_FIELDS = ("mode", "seed", "proxy", "placement")


def load_graph(path: str | os.PathLike) -> Graph:
    """Read and validate a graph JSON file, or a bundled example given by name (`red_brick`)."""
    p = resolve_graph_path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise GraphError(f"graph file '{p}' does not exist and is no bundled example "
                         f"(examples: {', '.join(example_names())})") from None
    except (OSError, UnicodeDecodeError) as e:
        raise GraphError(f"cannot read graph file '{p}': {e}") from None
    return parse_graph(text, source=str(p))


def parse_graph(text: str, source: str = "<string>") -> Graph:
    """Parse and validate graph JSON text; `source` names it in error messages."""
    try:
        doc = json.loads(text, object_pairs_hook=_no_duplicate_keys)
    except json.JSONDecodeError as e:
        raise GraphError(f"graph '{source}': malformed JSON at line {e.lineno}, column {e.colno}: {e.msg}") from None
    except _DuplicateKey as e:
        raise GraphError(f"graph '{source}': key '{e.args[0]}' appears twice in the same object") from None
    except RecursionError:
        raise GraphError(f"graph '{source}': JSON nested too deeply to be a material graph") from None
    try:
        return graph_from_json(doc, source)
    except RecursionError:
        raise GraphError(f"graph '{source}': nested too deeply to be a material graph") from None


def save_graph(graph: Graph, path: str | os.PathLike) -> Path:
    """Write the graph as indented JSON, atomically; `load_graph` reads back exactly the same graph."""
    text = json.dumps(graph.to_json(), indent=2, ensure_ascii=False) + "\n"
    atomic_write_bytes(path, text.encode("utf-8"))
    return Path(path)


def graph_from_json(doc: Any, source: str = "<graph>") -> Graph:
    """Validate a parsed graph document and resolve its nodes."""
    check_structure(doc, source)
    doc = json.loads(json.dumps(doc))           # a private deep copy of plain JSON values
    nodes = {nid: _resolve_node(nid, spec, doc["nodes"], source) for nid, spec in doc["nodes"].items()}
    order = _topological_order(nodes, source)
    for map_name, nid in doc["outputs"].items():
        if nid not in nodes:
            raise GraphError(f"graph '{source}': field 'outputs.{map_name}': points to missing node '{nid}'")
    return Graph(doc, nodes, order, source)


class _DuplicateKey(Exception):
    pass


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


def _definition(nid: str, type_name: str, source: str) -> tuple[str, Any, ParamSpace]:
    """(kind, definition, space) of a node type; generators take precedence over filters."""
    if type_name in generators.names():
        gen = generators.get(type_name)
        return GENERATOR, gen, gen.space
    try:
        fdef = filters.get(type_name)
    except DiffproxyError:
        raise GraphError(f"graph '{source}': node '{nid}', field 'type': unknown type '{type_name}' "
                         f"(generators: {', '.join(generators.names())}; "
                         f"filters: {', '.join(filters.names())})") from None
    return FILTER, fdef, fdef.space


def _resolve_node(nid: str, spec: Mapping[str, Any], all_nodes: Mapping[str, Any], source: str) -> Node:
    at = f"graph '{source}': node '{nid}'"
    kind, definition, space = _definition(nid, spec["type"], source)
    for name, value in spec.get("params", {}).items():
        try:
            space[name].check(value)
        except DiffproxyError as e:
            raise GraphError(f"{at}, field 'params.{name}': {e}") from None
    inputs = dict(spec.get("inputs", {}))
    if kind == GENERATOR:
        if inputs:
            raise GraphError(f"{at}, field 'inputs': generator '{spec['type']}' takes no inputs")
        Placement.from_json(spec.get("placement"), at)
    else:
        for field in GENERATOR_ONLY_FIELDS:
            if field in spec:
                raise GraphError(f"{at}, field '{field}': applies to generator nodes only "
                                 f"('{spec['type']}' is a filter)")
        _check_slots(at, definition, inputs)
    for slot, src in inputs.items():
        if src not in all_nodes:
            raise GraphError(f"{at}, field 'inputs.{slot}': points to missing node '{src}'")
    node = Node(nid, spec["type"], kind, space, inputs, _optimise_list(at, kind, definition, space, spec), definition)
    if "mode" in spec:
        check_mode(node, spec["mode"], f"{at}, field 'mode'")
    return node


def _check_slots(at: str, fdef: Any, inputs: Mapping[str, str]) -> None:
    for slot in fdef.inputs:
        if slot not in inputs:
            raise GraphError(f"{at}, field 'inputs': missing input '{slot}' of '{fdef.name}' "
                             f"(inputs: {', '.join(fdef.inputs) or 'none'}; "
                             f"optional: {', '.join(fdef.optional) or 'none'})")
    for slot in inputs:
        if slot not in fdef.inputs and slot not in fdef.optional:
            known = ", ".join((*fdef.inputs, *fdef.optional)) or "none"
            raise GraphError(f"{at}, field 'inputs.{slot}': '{fdef.name}' has no input '{slot}' (inputs: {known})")


def _optimise_list(at: str, kind: str, definition: Any, space: ParamSpace, spec: Mapping[str, Any]) -> tuple[str, ...]:
    flag = spec.get("optimize", False)
    if flag is False:
        return ()
    if kind == FILTER and not definition.optimizable:
        raise GraphError(f"{at}, field 'optimize': '{definition.name}' is a fixed source and is never optimised")
    if flag is True:
        return tuple(s.name for s in space if is_optimisable(s, kind))
    for name in flag:
        try:
            s = space[name]
        except DiffproxyError as e:
            raise GraphError(f"{at}, field 'optimize': {e}") from None
        if not is_optimisable(s, kind):
            why = "fixed (its artist range is a single value)" if s.is_fixed else f"a {s.kind} parameter"
            raise GraphError(f"{at}, field 'optimize': parameter '{name}' is {why} and cannot be optimised")
    return tuple(s.name for s in space if s.name in flag)


def _topological_order(nodes: Mapping[str, Node], source: str) -> tuple[str, ...]:
    """Kahn's algorithm in document order; a cycle is reported as the chain of nodes in it."""
    pending = {nid: set(n.inputs.values()) for nid, n in nodes.items()}
    order: list[str] = []
    done: set[str] = set()
    while True:
        ready = [nid for nid, deps in pending.items() if deps <= done]
        if not ready:
            break
        for nid in ready:
            order.append(nid)
            done.add(nid)
            del pending[nid]
    if pending:
        cycle = _find_cycle(nodes, set(pending))
        feeder = cycle[1 % len(cycle)]
        slot = next(s for s, src in nodes[cycle[0]].inputs.items() if src == feeder)
        chain = " <- ".join(cycle + [cycle[0]])
        raise GraphError(f"graph '{source}': node '{cycle[0]}', field 'inputs.{slot}': "
                         f"the graph has a cycle ({chain})")
    return tuple(order)


def _find_cycle(nodes: Mapping[str, Node], candidates: set[str]) -> list[str]:
    """Follow inputs from a node left over by Kahn's algorithm until a node repeats."""
    start = min(candidates, key=list(nodes).index)
    path: list[str] = [start]
    while True:
        nxt = next(src for src in nodes[path[-1]].inputs.values() if src in candidates)
        if nxt in path:
            return path[path.index(nxt):]
        path.append(nxt)
