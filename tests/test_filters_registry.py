"""The filter registry and the properties every node shares: coverage by the gradcheck and
tileability cases, the call contract, gray/colour broadcasting, and per-sample batching."""

import pytest
import torch

from diffproxy import filters
from diffproxy.errors import GraphError, ParamError
from diffproxy.filters import FilterDef
from filter_cases import CASES, make_inputs

NAMES = filters.names()
WITH_INPUTS = [n for n in NAMES if filters.get(n).inputs]
SOURCES = [n for n in NAMES if not filters.get(n).inputs]


def test_the_issue_nodes_and_noises_are_registered():
    wanted = {"blend", "levels", "curve", "gradient_map", "hsl", "uniform_color", "grayscale", "invert", "blur",
              "sharpen", "warp", "directional_warp", "transform_2d", "normal", "emboss", "histogram_scan",
              "soft_threshold", "ambient_occlusion", "channel_combine", "channel_split",
              "perlin", "clouds", "white_noise", "cells", "linear_gradient"}
    assert wanted <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_every_differentiable_node_has_a_gradcheck_case(name):
    fdef = filters.get(name)
    if fdef.inputs or fdef.float_params:
        assert any(c.node == name for c in CASES), f"no gradcheck case for '{name}'"


@pytest.mark.parametrize("name", NAMES)
def test_every_float_parameter_is_gradchecked_somewhere(name):
    checked = {p for c in CASES if c.node == name for p in filters.get(name).float_params if p not in c.on_kink}
    assert checked == set(filters.get(name).float_params)


@pytest.mark.parametrize("name", WITH_INPUTS)
def test_every_filter_has_a_tileability_case(name):
    assert any(c.node == name and c.tileable for c in CASES), f"no roll case for '{name}'"


def test_cases_name_registered_nodes_and_parameters():
    for c in CASES:
        fdef = filters.get(c.node)
        fdef.space.validate(c.params)
        assert set(c.inputs) <= set(fdef.inputs + fdef.optional)
        assert set(fdef.inputs) <= set(c.inputs)


@pytest.mark.parametrize("name", NAMES)
def test_definition_is_consistent(name):
    fdef = filters.get(name)
    assert isinstance(fdef, FilterDef) and fdef.name == name and fdef.doc
    assert fdef.optimizable == (name not in ("perlin", "clouds", "white_noise", "cells", "linear_gradient"))
    if not fdef.optimizable:
        assert not fdef.inputs and "seed" in fdef.space
    for s in fdef.space:
        assert s.kind in ("float", "int", "choice", "bool")


def test_unknown_node_is_a_graph_error_listing_the_known_ones():
    with pytest.raises(GraphError, match=r"unknown filter 'bogus' \(known: .*blend.*levels"):
        filters.get("bogus")


def test_call_names_missing_unknown_and_malformed_inputs():
    blend = filters.get("blend")
    x = torch.rand(1, 3, 8, 8)
    with pytest.raises(GraphError, match="filter 'blend': missing input 'background'"):
        blend({"foreground": x})
    with pytest.raises(GraphError, match="filter 'blend': unknown input 'alpha'"):
        blend({"foreground": x, "background": x, "alpha": x})
    with pytest.raises(GraphError, match="input 'mask' must be a"):
        blend({"foreground": x, "background": x, "mask": x[0]})
    with pytest.raises(ParamError, match="unknown parameter 'strength'"):
        blend({"foreground": x, "background": x}, {"strength": 1.0})
    with pytest.raises(ParamError, match="'opacity'.*outside"):
        blend({"foreground": x, "background": x}, {"opacity": 2.0})
    with pytest.raises(GraphError, match="'mode' is a choice, not a tensor"):
        blend({"foreground": x, "background": x}, {"mode": torch.tensor(1.0)})


def test_choice_accepts_its_name():
    x, y = torch.full((1, 1, 8, 8), 0.25), torch.full((1, 1, 8, 8), 0.5)
    out = filters.get("blend")({"foreground": x, "background": y}, {"mode": "multiply"})
    torch.testing.assert_close(out, torch.full_like(x, 0.125))


@pytest.mark.parametrize("name", WITH_INPUTS)
@pytest.mark.parametrize("channels", [1, 3])
def test_gray_and_colour_inputs_give_images_in_range(name, channels):
    fdef = filters.get(name)
    g = torch.Generator().manual_seed(3)
    inputs = {s: torch.rand(2, channels, 16, 16, generator=g) for s in fdef.inputs + fdef.optional}
    out = fdef(inputs, None, 16)
    assert out.shape[0] == 2 and out.shape[1] in (1, 3) and out.shape[-2:] == (16, 16)
    assert out.isfinite().all() and out.min() >= 0.0 and out.max() <= 1.0


@pytest.mark.parametrize("case", [c for c in CASES if filters.get(c.node).float_params], ids=lambda c: c.id)
def test_batched_parameters_match_single_runs(case):
    """[B]-shaped float parameters apply sample by sample."""
    fdef = filters.get(case.node)
    names = fdef.float_params
    base = fdef.complete_params(case.params)
    batch = {**base, **{n: torch.stack([base[n], base[n] * 0.9]) for n in names}}
    inputs = make_inputs(case, torch.float32, res=16, batch=2, seed=2)
    out = fdef(inputs, batch, 16)
    for i in range(2):
        single = {**base, **{n: batch[n][i] for n in names}}
        one = fdef({k: v[i:i + 1] for k, v in inputs.items()}, single, 16)
        torch.testing.assert_close(out[i:i + 1].expand_as(one), one, atol=1e-5, rtol=1e-4)
