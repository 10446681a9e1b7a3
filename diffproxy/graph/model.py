"""The in-memory material graph: resolved nodes plus the JSON document they came from.

The document stays the single source of truth for everything a user can change (parameter
values, generator modes), so saving writes back exactly what was loaded, plus the changes.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Literal, Mapping

from ..errors import DiffproxyError, GraphError
from ..params import ParamSpace, ParamSpec, Params, Value
from .placement import Placement

GENERATOR = "generator"
FILTER = "filter"
GeneratorMode = Literal["real", "proxy", "exact"]
MODES: tuple[GeneratorMode, ...] = ("real", "proxy", "exact")
MAPS = ("basecolor", "normal", "roughness", "metallic", "height")


def check_mode(node: "Node", mode: Any, where: str) -> None:
    """Raise a `GraphError` (prefixed by `where`) unless `mode` is a mode that `node` can run in:
    one of `MODES`, and "exact" only for a generator that has an exact torch version."""
    if mode not in MODES:
        raise GraphError(f"{where}: mode must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "exact" and not node.definition.has_torch:
        raise GraphError(f"{where}: generator '{node.type}' has no exact differentiable version, so it "
                         f"cannot run in mode 'exact'; use 'real' or 'proxy'")


def is_optimisable(spec: ParamSpec, kind: str) -> bool:
    """Floats everywhere, ints only on generator nodes (continuous through a proxy, rounded for the
    real generator); bools, choices and fixed parameters are always constants."""
    allowed = ("float", "int") if kind == GENERATOR else ("float",)
    return spec.kind in allowed and not spec.is_fixed


@dataclass(frozen=True)
class Node:
    """One resolved node: what it is and how it is wired. Its values live in the `Graph`."""

    id: str
    type: str
    kind: str                      # GENERATOR or FILTER
    space: ParamSpace
    inputs: Mapping[str, str]      # slot -> id of the node feeding it
    optimize: tuple[str, ...]      # optimisable parameter names, in `space` order
    definition: Any                # the Generator instance or the FilterDef


class Graph:
    """A validated material graph. Build it with `diffproxy.graph.load_graph` / `graph_from_json`."""

    def __init__(self, doc: dict[str, Any], nodes: dict[str, Node], order: tuple[str, ...], source: str):
        self._doc = doc
        self.nodes = nodes
        self.order = order          # topological: every node after the nodes feeding it
        self.source = source
        self._params = {nid: n.space.validate(doc["nodes"][nid].get("params")) for nid, n in nodes.items()}

    # -- graph-level fields -------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self._doc.get("name") or self.source

    @property
    def description(self) -> str:
        return self._doc.get("description", "")

    @property
    def resolution(self) -> int:
        return int(self._doc["resolution"])

    @property
    def seed(self) -> int:
        return int(self._doc.get("seed", 0))

    @property
    def normal_convention(self) -> str:
        return self._doc.get("normal_convention", "directx")

    @property
    def outputs(self) -> dict[str, str]:
        """Map name (basecolor, normal, ...) -> node id, for the maps the graph defines."""
        return dict(self._doc["outputs"])

    def generator_nodes(self) -> list[str]:
        return [nid for nid in self.order if self.nodes[nid].kind == GENERATOR]

    # -- per-node values ----------------------------------------------------------------------
    def _node(self, node_id: str) -> Node:
        try:
            return self.nodes[node_id]
        except KeyError:
            raise GraphError(f"graph '{self.name}' has no node '{node_id}' "
                             f"(nodes: {', '.join(self.nodes)})") from None

    def params(self, node_id: str) -> Params:
        """The node's parameters in raw units, completed with defaults."""
        self._node(node_id)
        return dict(self._params[node_id])

    def mode(self, node_id: str) -> GeneratorMode:
        """'real', 'proxy' or 'exact' for a generator node."""
        node = self._node(node_id)
        if node.kind != GENERATOR:
            raise GraphError(f"node '{node_id}' is a filter ({node.type}); only generator nodes have a mode")
        return self._doc["nodes"][node_id].get("mode", "real")

    def generator_seed(self, node_id: str) -> int:
        """The node's own seed, else the graph's."""
        return int(self._doc["nodes"][node_id].get("seed", self.seed))

    def placement(self, node_id: str) -> Placement:
        """How the generator node's pattern is laid on the map (identity when the field is absent)."""
        self.mode(node_id)
        return Placement.from_json(self._doc["nodes"][node_id].get("placement"),
                                   f"graph '{self.name}': node '{node_id}'")

    def placements_json(self) -> dict[str, dict[str, int]]:
        """Every generator node's placement as JSON (what a report or a benchmark record shows)."""
        return {nid: self.placement(nid).to_json() for nid in self.generator_nodes()}

    def set_placement(self, node_id: str, placement: Placement) -> None:
        """Turn and/or repeat a generator node's pattern; the identity removes the field."""
        self.mode(node_id)
        Placement.from_json(placement.to_json(), f"graph '{self.name}': node '{node_id}'")
        if placement.is_identity:
            self._doc["nodes"][node_id].pop("placement", None)
        else:
            self._doc["nodes"][node_id]["placement"] = placement.to_json()

    def proxy_name(self, node_id: str) -> str:
        """What to load for the node's proxy: its `proxy` field, else the generator name."""
        return self._doc["nodes"][node_id].get("proxy", self._node(node_id).type)

    def set_params(self, node_id: str, values: Mapping[str, Any]) -> None:
        """Change parameter values (raw units); each is checked against the node's space."""
        node = self._node(node_id)
        stored = self._doc["nodes"][node_id].setdefault("params", {})
        for name, value in values.items():
            try:
                spec = node.space[name]
                checked = spec.check(value)
            except DiffproxyError as e:
                raise GraphError(f"graph '{self.name}': node '{node_id}', field 'params.{name}': {e}") from None
            self._params[node_id][name] = checked
            stored[name] = _json_value(spec, checked)

    def set_params_from(self, other: "Graph") -> None:
        """Every node's parameters from `other`, a copy of this graph at other values (a stage's
        result, a search's start)."""
        for nid in self.order:
            self.set_params(nid, other.params(nid))

    def set_mode(self, node_id: str, mode: GeneratorMode) -> None:
        """Switch a generator node between its real generator, its proxy and its exact version."""
        self.mode(node_id)
        check_mode(self.nodes[node_id], mode, f"node '{node_id}'")
        self._doc["nodes"][node_id]["mode"] = mode

    def set_all_modes(self, mode: GeneratorMode) -> None:
        for nid in self.generator_nodes():
            self.set_mode(nid, mode)

    # -- serialisation ------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """The graph document (a deep copy), as written by `save_graph`."""
        return copy.deepcopy(self._doc)

    def copy(self) -> "Graph":
        return Graph(copy.deepcopy(self._doc), self.nodes, self.order, self.source)

    def __repr__(self) -> str:
        return f"<graph {self.name}: {len(self.nodes)} nodes, {self.resolution}²>"


def _json_value(spec: ParamSpec, value: Value) -> Value | str:
    """How a checked value is written: choices by name, the rest as their Python type."""
    return spec.choices[int(value)] if spec.kind == "choice" else value
