"""Parsing `--param name=value` options against a parameter space, and `--param node.name=value`
options against a material graph's nodes."""

from __future__ import annotations

from typing import Sequence

from ..errors import GraphError, ParamError
from ..graph import Graph
from ..params import ParamSpace, ParamSpec, Params, Value


def parse_param_value(spec: ParamSpec, text: str) -> Value | str:
    """The text of one value, typed for its parameter (range checks are the space's own)."""
    text = text.strip()
    if spec.kind == "bool":
        if text.lower() not in ("true", "false", "1", "0"):
            raise ParamError(f"parameter '{spec.name}': expected true/false, got '{text}'")
        return text.lower() in ("true", "1")
    if spec.kind == "choice" and text in spec.choices:
        return text
    try:
        return float(text)
    except ValueError:
        raise ParamError(f"parameter '{spec.name}': '{text}' is not a number") from None


def parse_param_options(space: ParamSpace, items: Sequence[str] | None) -> Params:
    """Turn ["bricks_x=8", "gap=0.1"] into a validated, default-completed dict."""
    raw: dict[str, object] = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        if not sep:
            raise ParamError(f"--param expects name=value, got '{item}'")
        spec = space[name.strip()]
        raw[spec.name] = parse_param_value(spec, text)
    return space.validate(raw)


def apply_graph_param_options(graph: Graph, items: Sequence[str] | None) -> None:
    """Set ["bricks.bricks_x=8", "mortar.color_r=0.4"] on the graph's nodes; a bad item names its
    node and parameter."""
    for item in items or ():
        target, sep, text = item.partition("=")
        nid, dot, name = target.strip().partition(".")
        if not sep or not dot or not nid or not name:
            raise ParamError(f"--param expects node.param=value, got '{item}'")
        if nid not in graph.nodes:
            raise GraphError(f"--param '{item}': graph '{graph.name}' has no node '{nid}' "
                             f"(nodes: {', '.join(graph.nodes)})")
        try:
            value = parse_param_value(graph.nodes[nid].space[name], text)
        except ParamError as e:
            raise ParamError(f"--param '{item}': node '{nid}': {e}") from None
        graph.set_params(nid, {name: value})
