"""Command-line conventions: bundled example graphs by name, `python -m diffproxy`, `--version`,
help text and defaults on every option, choices built from the registries, `render --param`."""

import json
from pathlib import Path

import pytest

from diffproxy import cli
from diffproxy.errors import GraphError
from diffproxy.graph import example_names, load_graph, resolve_graph_path
from diffproxy.graph.examples import EXAMPLES_DIR


def test_a_bundled_graph_name_resolves_and_a_real_path_wins(tmp_path, monkeypatch):
    assert resolve_graph_path("red_brick") == EXAMPLES_DIR / "red_brick.json"
    assert resolve_graph_path("red_brick.json") == EXAMPLES_DIR / "red_brick.json"
    assert load_graph("red_brick").name == "red brick wall"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "red_brick.json").write_text((EXAMPLES_DIR / "wood_planks.json").read_text())
    assert load_graph("red_brick.json").name == "wood planks"      # the user's own file, not the example
    assert resolve_graph_path("sub/red_brick") == Path("sub/red_brick")   # a folder means a path, never an example
    with pytest.raises(GraphError, match="'no_such_graph' does not exist and is no bundled example .*red_brick"):
        load_graph("no_such_graph")


def test_graphs_command_lists_every_example(capsys):
    assert cli.main(["graphs", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert sorted(listed) == example_names() and len(listed) >= 7
    assert listed["red_brick"]["generators"] == ["brick"] and listed["red_brick"]["description"]
    assert cli.main(["graphs"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(listed) and lines[0].split()[:2] == ["ceramic_tiles", "tile_brick"]
