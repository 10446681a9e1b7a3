"""Material graphs: JSON format, loader/validator, evaluator and optimisable parameters.

    graph = load_graph("red_brick")    # a bundled example by name, or a path
    ev = Evaluator(graph)
    theta = ev.parameters()            # θ_g, θ_f in normalised [0, 1]
    maps = ev.maps(theta)              # basecolor, normal, roughness, metallic, height
"""

from .examples import AUTO, ExampleGraph, example_graphs, example_names, resolve_graph_path
from .evaluator import MAP_CHANNELS, MAP_DEFAULTS, Evaluator, ProxyLoader
from .loader import graph_from_json, load_graph, parse_graph, save_graph
from .memory import estimate_bytes
from .model import MAPS, MODES, Graph, Node
from .parameters import GraphParameters, ParamRef
from .placement import Placement, place
from .resample import resample_wrap
from .schema import schema

__all__ = ["AUTO", "Evaluator", "ExampleGraph", "Graph", "GraphParameters", "MAPS", "MAP_CHANNELS", "MAP_DEFAULTS", "MODES",
           "Node", "ParamRef", "Placement", "ProxyLoader", "estimate_bytes", "example_graphs", "example_names",
           "graph_from_json", "load_graph", "parse_graph", "place", "resample_wrap", "resolve_graph_path", "save_graph",
           "schema"]
