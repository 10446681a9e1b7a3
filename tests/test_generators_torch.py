"""The exact differentiable generators (`render_torch`): the same images as `render`, batched,
float32, tileable, and gradients that agree with central finite differences."""

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from diffproxy import generators
from diffproxy.errors import ParamError
from diffproxy.generators import torch_params
from diffproxy.generators.torch_params import CACHED_TABLE_RES, cached_by_counts, tensors_by_counts

TORCH_NAMES = sorted(n for n in generators.names() if generators.get(n).has_torch)
EQUAL_ATOL = 1e-3


def continuous(g) -> list[str]:
    return [s.name for s in g.space if s.kind == "float"]


@pytest.mark.parametrize("name", TORCH_NAMES)
def test_matches_the_numpy_render(name):
    g = generators.get(name)
    for i, p in enumerate(g.space.sample(6, seed=3)):
        want = g.render(p, 256, seed=i)
        got = g.render_torch(p, 256, seed=i)
        assert got.dtype == torch.float32 and got.shape == (256, 256)
        assert np.abs(got.numpy() - want).max() <= EQUAL_ATOL, p


@pytest.mark.parametrize("name", TORCH_NAMES)
def test_float64_renders_the_same_image_in_float64(name):
    g = generators.get(name)
    for p in g.space.sample(2, seed=5):
        wide = g.render_torch(p, 64, seed=1, dtype=torch.float64)
        assert wide.dtype == torch.float64
        assert (wide - g.render_torch(p, 64, seed=1).double()).abs().max() <= EQUAL_ATOL, p


def test_render_torch_refuses_other_dtypes():
    with pytest.raises(ParamError, match="dtype"):
        generators.get("brick").render_torch({}, 32, dtype=torch.float16)


@pytest.mark.parametrize("name", TORCH_NAMES)
def test_batch_matches_single_and_mixes_counts(name):
    g = generators.get(name)
    samples = g.space.sample(5, seed=8)
    batch = {s.name: torch.tensor([float(p[s.name]) for p in samples]) for s in g.space}
    out = g.render_torch(batch, 64, seed=2)
    assert out.shape == (5, 64, 64)
    for b, p in enumerate(samples):
        torch.testing.assert_close(out[b], g.render_torch(p, 64, seed=2), atol=1e-6, rtol=0)


@pytest.mark.parametrize("name", ["brick", "tile_brick", "arc_pavement"])
def test_a_group_rendered_in_chunks_equals_one_call(name, monkeypatch):
    # Shared counts, one group of 3; chunks of one image each (RENDER_CHUNK_PIXELS below 48²) give
    # the same images and the same gradients as the whole group in one `_render_torch` call.
    g = generators.get(name)
    samples = g.space.sample(3, seed=4)
    counts = {s.name: samples[0][s.name] for s in g.space if s.kind != "float"}
    floats = continuous(g)

    def render() -> tuple[torch.Tensor, list[torch.Tensor]]:
        leaves = {s.name: torch.tensor([float(p[s.name]) for p in samples], requires_grad=s.name in floats)
                  if s.kind == "float" else counts[s.name] for s in g.space}
        out = g.render_torch(leaves, 48, seed=1)
        (out * torch.linspace(0.0, 1.0, 48)).sum().backward()
        return out.detach(), [leaves[n].grad for n in floats]

    whole, whole_grads = render()
    monkeypatch.setattr(torch_params, "RENDER_CHUNK_PIXELS", 1)
    chunked, chunked_grads = render()
    torch.testing.assert_close(chunked, whole, atol=1e-6, rtol=0)
    for a, b in zip(chunked_grads, whole_grads):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


def test_count_tables_are_kept_up_to_the_cached_resolution():
    builds = []

    @cached_by_counts
    def table(res: int, n: int, device: torch.device) -> torch.Tensor:
        builds.append((res, n))
        return torch.zeros(res, device=device)

    cpu = torch.device("cpu")
    assert table(64, 3, cpu) is table(64, 3, cpu) and builds == [(64, 3)]
    assert table(64, 4, cpu) is not table(64, 3, cpu)  # other counts, another table
    big = CACHED_TABLE_RES * 2
    assert table(big, 3, cpu) is not table(big, 3, cpu)  # above the cap: built every time
    assert builds == [(64, 3), (64, 4), (big, 3), (big, 3)]


@dataclass(frozen=True)
class _Draws:
    index: np.ndarray
    u: np.ndarray


def test_count_draws_come_back_as_device_tensors_kept_per_counts():
    draws = []

    def draw(seed: int, n: int) -> tuple:
        draws.append((seed, n))
        u = np.linspace(0.0, 1.0, n)
        return u, {7: u * 2.0}, _Draws(np.arange(n), u)

    twin = tensors_by_counts(draw)
    cpu = torch.device("cpu")
    u, by_salt, record = twin(1, 3, cpu)
    assert twin(1, 3, cpu)[0] is u and draws == [(1, 3)]  # the same counts: kept
    twin(1, 4, cpu)
    assert draws == [(1, 3), (1, 4)]
    assert u.dtype == torch.float32 and record.index.dtype == torch.int32 and record.u.dtype == torch.float32
    torch.testing.assert_close(by_salt[7], torch.tensor([0.0, 1.0, 2.0]))
    assert torch.equal(record.index, torch.tensor([0, 1, 2], dtype=torch.int32))
    with pytest.raises(TypeError):  # shared between callers: read-only
        by_salt[7] = u
    assert twin.__name__ == "draw_torch"


@pytest.mark.parametrize("name", TORCH_NAMES)
def test_tileable_on_the_torus(name):
    g = generators.get(name)
    for p in g.space.sample(3, seed=1):
        img = g.render_torch(p, 128).double()
        for a in (img, img.T):
            steps = (a[:, 1:] - a[:, :-1]).abs().mean(dim=0)
            seam = (a[:, 0] - a[:, -1]).abs().mean()
            assert seam <= steps.max() + 0.01, p


def interior(spec, value: float, step: float) -> float:
    """`value` moved at least two finite-difference steps inside the parameter's full range."""
    return min(max(value, spec.low + 2 * step), spec.high - 2 * step)


# PPTBF is checked per parameter in tests/test_pptbf_torch.py: its lattice is snapped (zoom, aspect,
# rotation: gradient 0 by design) and its image jumps under larp (docs/pptbf.md), so a sweep over
# every continuous parameter of prior samples does not apply to it
SWEPT = [n for n in TORCH_NAMES if n != "pptbf"]


@pytest.mark.parametrize("name", SWEPT)
def test_gradients_match_central_differences(name):
    g = generators.get(name)
    names = continuous(g)
    assert names, f"{name} has no continuous parameter"
    weights = torch.rand(48, 48, generator=torch.Generator().manual_seed(0))
    checked = 0
    for p in g.space.sample(2, seed=4):
        for pname in names:
            spec = g.space[pname]
            # A fine step: at 48² edges and bevels are sub-pixel (brick, tile_brick), so a step of 1e-3
            # of the range moves them across kinks of the box filter (and brick's hard steps) and
            # measures those, not the slope; float32 rounding at 1e-5 stays well inside the tolerance.
            step = 1e-5 * (spec.high - spec.low)
            x = torch.tensor(interior(spec, float(p[pname]), step), dtype=torch.float32, requires_grad=True)

            def loss(v, p=p, pname=pname):
                return (g.render_torch({**p, pname: v}, 48, seed=1).double() * weights).mean()

            loss(x).backward()
            with torch.no_grad():
                fd = (loss(x + step) - loss(x - step)) / (2 * step)
            assert x.grad is not None and torch.isfinite(x.grad), (pname, p)
            assert abs(x.grad.item() - fd.item()) <= 0.05 * abs(fd.item()) + 2e-3, (pname, x.grad.item(), fd.item(), p)
            checked += abs(fd.item()) > 1e-4
    assert checked, f"{name}: no continuous parameter changed the image"


@pytest.mark.parametrize("name", TORCH_NAMES)
def test_bad_torch_input_is_named(name):
    g = generators.get(name)
    pname = continuous(g)[0]
    with pytest.raises(ParamError, match=pname):
        g.render_torch({pname: torch.tensor(g.space[pname].high + 1.0)}, 32)
    with pytest.raises(ParamError, match=pname):
        g.render_torch({pname: torch.tensor(float("nan"))}, 32)
    with pytest.raises(ParamError, match="lengths"):
        g.render_torch({pname: torch.zeros(2), continuous(g)[-1]: torch.zeros(3)} if len(continuous(g)) > 1
                       else {pname: torch.zeros(2), g.space.names[0]: torch.zeros(3)}, 32)
    with pytest.raises(ParamError, match="unknown"):
        g.render_torch({"no_such_parameter": 1.0}, 32)


def test_a_generator_without_a_torch_version_says_so():
    missing = [n for n in generators.names() if not generators.get(n).has_torch]
    for n in missing:
        with pytest.raises(ParamError, match="no exact torch version"):
            generators.get(n).render_torch(None, 32)
    assert "stripes" in TORCH_NAMES


def test_padded_by_item_pads_each_table_to_the_largest_with_its_fill_and_leaves_a_full_one_alone():
    small, large = [torch.ones(2, 3), torch.ones(2)], [torch.full((3, 2), 2.0), torch.full((3,), 2.0)]
    group = torch.tensor([1, 0, 1])
    grid, per_row = torch_params.padded_by_item([small, large], group, fills=(-1.0, 0.0))
    assert grid.shape == (3, 3, 3) and per_row.shape == (3, 3)
    torch.testing.assert_close(grid[1], torch.tensor([[1.0, 1, 1], [1, 1, 1], [-1, -1, -1]]))
    torch.testing.assert_close(grid[0], torch.tensor([[2.0, 2, -1], [2, 2, -1], [2, 2, -1]]))
    torch.testing.assert_close(per_row[1], torch.tensor([1.0, 1, 0]))
    alone, = torch_params.padded_by_item([[large[0]]], torch.tensor([0, 0]), fills=(5.0,))
    assert alone.data_ptr() == large[0].data_ptr() and alone.shape == (2, 3, 2)   # a view: nothing padded


@pytest.mark.parametrize("grad", [False, True])
def test_compose_in_chunks_gives_whole_images_per_chunk_with_or_without_a_gradient(grad, monkeypatch):
    monkeypatch.setattr(torch_params, "RENDER_CHUNK_PIXELS", 2 * 16)   # two 4² images per chunk
    assert torch_params.images_per_chunk(4) == 2 and torch_params.images_per_chunk(8) == 1
    assert torch_params.chunk_starts(5 * 4, 4) == [0, 8, 16, 20]
    source = torch.arange(5 * 4 * 4, dtype=torch.float32).view(20, 4).requires_grad_(grad)
    seen = []

    def chunk(k, rows, out):
        seen.append((k, rows.start, rows.stop, out is None))
        return source[rows] * 2.0 if out is None else out.copy_(source[rows].detach() * 2.0)

    images = torch_params.compose_in_chunks(20, 4, source, grad, chunk)
    assert seen == [(0, 0, 8, grad), (1, 8, 16, grad), (2, 16, 20, grad)]
    torch.testing.assert_close(images, (source.detach() * 2.0).view(5, 4, 4))
    assert images.requires_grad == grad
