"""Graph loading: every kind of bad input names the node and field at fault; saving round-trips."""

import copy
import json

import pytest

from diffproxy import filters
from diffproxy.errors import GraphError
from diffproxy.graph import GraphParameters, graph_from_json, load_graph, parse_graph, save_graph, schema


def base_doc() -> dict:
    return {
        "resolution": 32,
        "seed": 0,
        "nodes": {
            "bricks": {"type": "brick", "params": {"bricks_x": 6, "gap": 0.1}, "optimize": True},
            "dark": {"type": "levels", "inputs": {"input": "bricks"}, "params": {"out_high": 0.8},
                     "optimize": True},
            "mix": {"type": "blend", "inputs": {"foreground": "dark", "background": "bricks"},
                    "params": {"mode": "multiply", "opacity": 0.5}, "optimize": ["opacity"]},
        },
        "outputs": {"basecolor": "mix", "roughness": "dark", "height": "bricks"},
    }


def test_valid_graph_resolves_nodes_order_and_optimise_lists():
    g = graph_from_json(base_doc())
    assert g.order == ("bricks", "dark", "mix")
    assert g.nodes["bricks"].kind == "generator" and g.nodes["mix"].kind == "filter"
    assert g.nodes["mix"].optimize == ("opacity",)
    assert "bricks_x" in g.nodes["bricks"].optimize            # ints are optimisable on generators
    assert g.params("mix")["mode"] == filters.get("blend").space["mode"].choices.index("multiply")
    assert g.mode("bricks") == "real"


def test_schema_is_valid_json_schema():
    import jsonschema
    jsonschema.Draft202012Validator.check_schema(schema())


def _set(doc, path, value):
    *head, last = path
    for k in head:
        doc = doc[k]
    if value is DELETE:
        del doc[last]
    else:
        doc[last] = value


DELETE = object()

BAD = [
    (("nodes", "dark", "type"), "nope", r"node 'dark', field 'type': unknown type 'nope'"),
    (("nodes", "mix", "inputs", "background"), DELETE, r"node 'mix', field 'inputs': missing input 'background'"),
    (("nodes", "mix", "inputs", "extra"), "bricks", r"node 'mix', field 'inputs.extra': 'blend' has no input 'extra'"),
    (("nodes", "bricks", "inputs"), {"input": "dark"}, r"node 'bricks', field 'inputs': generator 'brick' takes no"),
    (("nodes", "dark", "inputs", "input"), "ghost", r"node 'dark', field 'inputs.input': points to missing node 'ghost'"),
    (("nodes", "dark", "inputs", "input"), "mix", r"node '(dark|mix)', field 'inputs\.\w+': the graph has a cycle"),
    (("nodes", "dark", "inputs", "input"), "dark", r"node 'dark', field 'inputs.input': the graph has a cycle \(dark <- dark\)"),
    (("nodes", "bricks", "params", "gap"), "wide", r"node 'bricks', field 'params.gap': .*expected a float"),
    (("nodes", "bricks", "params", "bricks_x"), 2.5, r"node 'bricks', field 'params.bricks_x': .*expected an integer"),
    (("nodes", "mix", "params", "mode"), "sideways", r"node 'mix', field 'params.mode': .*not one of"),
    (("nodes", "mix", "inputs"), 5, r"node 'mix', field 'inputs': 5 is not of type 'object'"),
    (("nodes", "bricks", "params", "gap"), [0.1], r"node 'bricks', field 'params.gap'"),
    (("resolution",), "big", r"field 'resolution': 'big' is not of type 'integer'"),
    (("resolution",), 4, r"field 'resolution': 4 is less than the minimum"),
    (("nodes", "bricks", "optimize"), "yes", r"node 'bricks', field 'optimize': expected true, false or a list"),
    (("nodes", "bricks", "mode"), "fast", r"node 'bricks', field 'mode'"),
    (("nodes", "bricks", "params", "gap"), 2.0, r"node 'bricks', field 'params.gap': .*outside its range"),
    (("nodes", "dark", "params", "out_high"), 1.5, r"node 'dark', field 'params.out_high': .*outside its range"),
    (("nodes", "bricks", "params", "nonsense"), 1, r"node 'bricks', field 'params.nonsense': unknown parameter"),
    (("outputs", "normal"), "ghost", r"field 'outputs.normal': points to missing node 'ghost'"),
    (("outputs", "albedo"), "mix", r"field 'outputs.albedo': unknown field"),
    (("nodes", "bricks", "colour"), 1, r"node 'bricks', field 'colour': unknown field"),
    (("nodes", "dark", "mode"), "proxy", r"node 'dark', field 'mode': applies to generator nodes only"),
    (("nodes", "mix", "optimize"), ["mode"], r"node 'mix', field 'optimize': parameter 'mode' is a choice"),
    (("nodes", "mix", "optimize"), ["colour"], r"node 'mix', field 'optimize': unknown parameter 'colour'"),
    (("nodes", "bricks", "optimize"), ["offset_random"], r"node 'bricks', field 'optimize': .*'offset_random' is fixed"),
    (("nodes", "dark", "type"), DELETE, r"node 'dark': 'type' is a required property"),
    (("outputs",), DELETE, r"'outputs' is a required property"),
    (("nodes",), {}, r"field 'nodes'"),
    (("nodes", "bad id"), {"type": "invert"}, r"node id 'bad id'"),
]


@pytest.mark.parametrize("path, value, message", BAD, ids=[f"{'.'.join(p)}={v!r}"[:60] for p, v, _ in BAD])
def test_bad_graph_names_node_and_field(path, value, message):
    doc = base_doc()
    _set(doc, path, value)
    with pytest.raises(GraphError, match=message):
        graph_from_json(doc, source="wall.json")


def test_fixed_sources_cannot_be_optimised():
    source = next(n for n in filters.names() if not filters.get(n).optimizable)
    doc = base_doc()
    doc["nodes"]["grain"] = {"type": source, "optimize": True}
    with pytest.raises(GraphError, match=rf"node 'grain', field 'optimize': '{source}' is a fixed source"):
        graph_from_json(doc)


def test_malformed_json_gives_line_and_column():
    text = '{\n  "resolution": 32,\n  "nodes": {"a": {"type": "brick"}}\n  "outputs": {}\n}'
    with pytest.raises(GraphError, match=r"graph 'x.json': malformed JSON at line 4, column 3"):
        parse_graph(text, source="x.json")


def test_nan_parameter_in_json_text_is_named():
    text = json.dumps(base_doc()).replace('"gap": 0.1', '"gap": NaN')
    with pytest.raises(GraphError, match=r"node 'bricks', field 'params.gap': .*not finite"):
        parse_graph(text)


def test_duplicate_node_id_is_an_error():
    text = '{"resolution": 32, "nodes": {"a": {"type": "brick"}, "a": {"type": "brick"}}, "outputs": {"height": "a"}}'
    with pytest.raises(GraphError, match="key 'a' appears twice"):
        parse_graph(text)


def test_top_level_must_be_an_object_and_file_must_exist(tmp_path):
    with pytest.raises(GraphError, match="top level must be a JSON object"):
        parse_graph("[1, 2]")
    with pytest.raises(GraphError, match="does not exist"):
        load_graph(tmp_path / "missing.json")


def test_loading_does_not_alias_the_callers_document():
    doc = base_doc()
    g = graph_from_json(doc)
    g.set_params("mix", {"opacity": 0.25})
    assert doc["nodes"]["mix"]["params"]["opacity"] == 0.5


def test_unchanged_graph_saves_exactly_what_was_loaded(tmp_path):
    path = tmp_path / "g.json"
    path.write_text(json.dumps(base_doc(), indent=2))
    save_graph(load_graph(path), tmp_path / "again.json")
    assert json.loads((tmp_path / "again.json").read_text()) == base_doc()


def test_changed_parameters_round_trip_exactly(tmp_path):
    g = graph_from_json(base_doc())
    theta = GraphParameters(g)
    with pytest.raises(GraphError, match="outside its range"):
        g.set_params("bricks", {"gap": 5.0})
    with __import__("torch").no_grad():
        theta.theta_f.uniform_(0.0, 1.0)
        theta.theta_g.uniform_(0.0, 1.0)
    theta.write_to(g)
    written = theta.to_raw()
    path = save_graph(g, tmp_path / "changed.json")
    again = load_graph(path)
    for nid, values in written.items():
        for name, value in values.items():
            assert again.params(nid)[name] == value and type(again.params(nid)[name]) is type(value)
    assert again.to_json() == g.to_json()
    save_graph(again, tmp_path / "twice.json")
    assert (tmp_path / "twice.json").read_text() == path.read_text()


def test_set_mode_and_set_params_errors_name_the_node():
    g = graph_from_json(base_doc())
    g.set_mode("bricks", "proxy")
    assert g.to_json()["nodes"]["bricks"]["mode"] == "proxy"
    with pytest.raises(GraphError, match="node 'dark' is a filter"):
        g.set_mode("dark", "proxy")
    with pytest.raises(GraphError, match="mode must be one of"):
        g.set_mode("bricks", "fake")
    with pytest.raises(GraphError, match="node 'mix', field 'params.nope'"):
        g.set_params("mix", {"nope": 1})
    with pytest.raises(GraphError, match="has no node 'ghost'"):
        g.params("ghost")
    original = copy.deepcopy(g.to_json())
    g.set_params("mix", {"mode": filters.get("blend").space["mode"].choices.index("screen")})
    assert g.to_json()["nodes"]["mix"]["params"]["mode"] == "screen" != original["nodes"]["mix"]["params"]["mode"]


def test_set_params_from_takes_every_node_s_values_from_a_copy():
    g = load_graph("red_brick")
    other = g.copy()
    other.set_params("bricks", {"bricks_x": 7})
    other.set_params("worn", {"opacity": 0.25})
    assert g.params("bricks")["bricks_x"] != 7
    g.set_params_from(other)
    assert all(g.params(nid) == other.params(nid) for nid in g.order)
