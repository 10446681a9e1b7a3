"""The exact torch PPTBF (`render_torch`): equal to `render` at the ends of the ranges, finite
gradients there, central-difference gradients on every continuous parameter whose image is
continuous, and zero gradients for the parameters that act through a rounding (docs/pptbf.md,
"Exact torch version", says which parameter has which and why)."""

import numpy as np
import pytest
import torch

from diffproxy import generators
from diffproxy.generators.pptbf import STEPWISE

GEN = generators.get("pptbf")
CONTINUOUS = [s.name for s in GEN.space if s.kind == "float"]
# where the image jumps under the parameter (docs/pptbf.md): larp makes cells non-convex, so the
# border polygon's chords leave the true border and the cellular window jumps where the nearest
# cell changes; under turbulence, central differences at 10⁻³, 2.5·10⁻⁴ and 5·10⁻⁵ of the range
# disagree with each other (jumps measured, their source not isolated)
JUMPS = ("window_larp", "distortion_amplitude", "distortion_gain")
SMOOTH = tuple(s.name for s in GEN.space if s.kind == "float" and s.name not in STEPWISE + JUMPS)
TURBULENT = {"distortion_amplitude": 0.05}
EXTREMES = [
    dict(jmin=1, jmax=1, frequency=0, thickness=0.001, window_sigwcell=0.01, threshold=0.0),
    dict(jmin=16, jmax=16, frequency=16, window_blend=1.0, window_larp=1.0, window_norm=3.0, threshold=1.0),
    dict(tiling=17, zoom=1.0, window_blend=0.0, window_norm=0.0, window_smoothness=2.0, jitter=1.0),
    dict(tiling=2, zoom=20.0, window_larp=0.0, window_norm=2.0, window_smoothness=0.0, jitter=0.0,
         distortion_amplitude=0.25, distortion_gain=4.0, feature_aniso=5.0, phase=1.0),
    dict(feature_mixture=3, tiling=10, curvature=1.0, orientation=0.5),
    dict(feature_mixture=0, window_shape=0, tiling=14, sigcos=0.0),
]


def leaves(params: dict) -> dict:
    """`params` with every continuous value a 0-d tensor that records its gradient."""
    full = GEN.space.validate(params)
    return {k: torch.tensor(float(v), requires_grad=True) if k in CONTINUOUS else v for k, v in full.items()}


@pytest.mark.parametrize("params", EXTREMES)
def test_ends_of_the_ranges_match_numpy_with_finite_gradients(params):
    want = GEN.render(params, 64, seed=3)
    values = leaves(params)
    got = GEN.render_torch(values, 64, seed=3)
    assert np.abs(got.detach().numpy() - want).max() <= 1e-3
    (got * torch.linspace(0, 1, 64)).sum().backward()
    grads = {name: values[name].grad for name in CONTINUOUS if values[name].grad is not None}
    assert "jitter" in grads or params.get("jitter") == 0.0  # unused settings (frequency 0 …) get none
    for name, grad in grads.items():
        assert torch.isfinite(grad), name


def assert_central_differences(base: dict, names: tuple[str, ...]) -> None:
    """Autograd against a central difference at 2.5·10⁻⁴ of each range, at 0.37 of it (off the kinks
    at norm 2 and smoothness 1), on a centred random weighting of a 48² mask (its mean is the
    threshold whatever the rest)."""
    weights = torch.rand(48, 48, generator=torch.Generator().manual_seed(0), dtype=torch.float64) - 0.5
    for name in names:
        spec = GEN.space[name]
        step = 2.5e-4 * (spec.high - spec.low)
        x = torch.tensor(spec.low + 0.37 * (spec.high - spec.low), requires_grad=True)

        def loss(v, name=name):
            return (GEN.render_torch({**base, name: v}, 48, seed=1).double() * weights).sum() / 48

        loss(x).backward()
        with torch.no_grad():
            fd = (loss(x + step) - loss(x - step)) / (2 * step)
        assert abs(x.grad.item() - fd.item()) <= 0.05 * abs(fd.item()) + 2e-3, (name, x.grad.item(), fd.item())


def test_continuous_parameters_match_central_differences():
    assert len(SMOOTH) == 15
    assert_central_differences(TURBULENT, SMOOTH)


def test_stepwise_parameters_have_a_zero_gradient():
    values = leaves({"distortion_amplitude": 0.05})
    GEN.render_torch(values, 32).sum().backward()
    for name in STEPWISE:
        assert values[name].grad is not None and values[name].grad.item() == 0.0, name
    assert values["jitter"].grad.abs().item() > 0


def test_threshold_gradient_is_the_growth_of_the_foreground():
    t = torch.tensor(0.4, requires_grad=True)
    GEN.render_torch({"threshold": t}, 64).mean().backward()
    assert t.grad.item() == pytest.approx(1.0, abs=0.15)
