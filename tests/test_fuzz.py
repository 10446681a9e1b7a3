"""Fuzzing the graph loader and the `--param` parser: any input gives a result or one of our errors.

Hypothesis runs a fixed, derandomised budget of examples (no example database), so CI stays fast and
every run tries the same inputs.
"""

import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from diffproxy import generators
from diffproxy.commands.params_arg import parse_param_options
from diffproxy.errors import DiffproxyError, GraphError, ParamError
from diffproxy.graph import Graph, graph_from_json, parse_graph
from diffproxy.graph.examples import EXAMPLES_DIR

FUZZ = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])
GRAPH = json.loads((EXAMPLES_DIR / "red_brick.json").read_text())

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20)


def _loads_or_refuses(load) -> None:
    try:
        assert isinstance(load(), Graph)
    except GraphError as e:
        assert str(e) and "\n" not in str(e)


@FUZZ
@given(st.text(max_size=200))
def test_any_text_is_a_graph_or_a_graph_error(text):
    _loads_or_refuses(lambda: parse_graph(text, source="fuzz"))


@FUZZ
@given(json_values)
def test_any_json_document_is_a_graph_or_a_graph_error(doc):
    _loads_or_refuses(lambda: graph_from_json(doc, source="fuzz"))


def _paths(doc, prefix=()):
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, prefix + (i,))


PATHS = [p for p in _paths(GRAPH) if p]


@FUZZ
@given(st.sampled_from(PATHS), json_values)
def test_a_valid_graph_with_one_value_replaced_loads_or_names_the_fault(path, value):
    doc = json.loads(json.dumps(GRAPH))
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    parent[path[-1]] = value
    _loads_or_refuses(lambda: graph_from_json(doc, source="fuzz"))


SPACE = generators.get("brick").space


@FUZZ
@given(st.lists(st.one_of(st.sampled_from(SPACE.names), st.text(max_size=10)).flatmap(
    lambda name: st.tuples(st.just(name), st.sampled_from(["=", ":", "=="]), st.text(max_size=12))), max_size=4))
def test_param_options_parse_to_valid_params_or_a_param_error(items):
    options = [f"{name}{sep}{text}" for name, sep, text in items]
    try:
        params = parse_param_options(SPACE, options)
    except ParamError as e:
        assert str(e) and isinstance(e, DiffproxyError)
        return
    assert SPACE.validate(params) == params
