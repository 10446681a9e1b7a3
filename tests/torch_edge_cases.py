"""Edge cases of an exact torch generator: every continuous parameter at either end of its range
(alone and all together) and every combination of counts at their ends give a finite image with
finite gradients into every continuous parameter."""

from __future__ import annotations

import itertools

import torch

from diffproxy.generators import Generator


def range_end_cases(g: Generator) -> list[dict[str, float]]:
    """Parameter sets (missing names take defaults) at the ends of the ranges."""
    floats = [s for s in g.space if s.kind == "float"]
    counts = [s for s in g.space if s.kind != "float"]
    cases = [{s.name: end} for s in floats for end in (s.low, s.high)]
    cases += [{s.name: s.low for s in floats}, {s.name: s.high for s in floats}]
    cases += [dict(zip([s.name for s in counts], ends)) for ends in itertools.product(*[(s.low, s.high) for s in counts])]
    return cases


def assert_finite_at_range_ends(g: Generator, res: int) -> None:
    """Render all `range_end_cases` as one batch and back-propagate a weighted sum of it."""
    cases = range_end_cases(g)
    batch = {s.name: torch.tensor([float(c.get(s.name, s.default)) for c in cases]) for s in g.space}
    leaves = {s.name: batch[s.name].requires_grad_() for s in g.space if s.kind == "float"}
    img = g.render_torch(batch, res, seed=3)
    assert torch.isfinite(img).all(), [c for c, ok in zip(cases, torch.isfinite(img).flatten(1).all(1)) if not ok]
    (img * torch.rand(img.shape, generator=torch.Generator().manual_seed(0))).sum().backward()
    for name, leaf in leaves.items():
        assert leaf.grad is not None, name
        bad = ~torch.isfinite(leaf.grad)
        assert not bad.any(), (name, [cases[i] for i in bad.nonzero().flatten().tolist()])
