"""The optimiser's loss caches its target's features and scores the init search on the feature layers
only, with the same values as the uncached loss."""

import torch

from diffproxy.optimize.losses import MaterialLoss, grayscale
from diffproxy.perceptual import FEATURE_LAYERS


def _images(backbone):
    g = torch.Generator().manual_seed(3)
    target, renders = torch.rand(1, 3, 32, 32, generator=g), torch.rand(3, 3, 32, 32, generator=g)
    return MaterialLoss(backbone, target, 32, (32, 16)), target, renders


def test_cached_target_features_give_the_uncached_losses_exactly(backbone):
    loss, target, renders = _images(backbone)
    for reduction in ("none", "mean"):
        cached = loss.terms(renders, reduction=reduction)
        fresh = loss.loss(renders, target, reduction=reduction)
        assert cached["feature"].shape == fresh["feature"].shape
        assert torch.equal(cached["feature"], fresh["feature"]) and torch.equal(cached["style"], fresh["style"])
    assert torch.equal(loss.gray_feature(renders),
                       loss.loss(grayscale(renders), grayscale(target), reduction="none")["feature"])


def test_the_backbone_sees_the_target_once_and_the_gray_score_stops_at_the_feature_layers(backbone, monkeypatch):
    loss, _, renders = _images(backbone)
    calls = []
    extract = type(backbone).extract

    def recording(self, x, layers):
        calls.append((x.shape[0], layers))
        return extract(self, x, layers)

    monkeypatch.setattr(type(backbone), "extract", recording)
    loss.terms(renders)
    loss.terms(renders)
    assert [b for b, _ in calls] == [1, 1, 3, 3, 3, 3]      # the target at two scales once, then renders only
    calls.clear()
    loss.gray_feature(renders)
    loss.gray_feature(renders)
    assert {l for _, layers in calls for l in layers} == set(FEATURE_LAYERS)
    assert [b for b, _ in calls] == [1, 1, 3, 3, 3, 3]
