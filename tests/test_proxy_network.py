"""The proxy network: the paper's parameter count, shapes and range, determinism, gradients reaching θ,
tileable (circular) synthesis, the up-sampling filter, and the equalised-lr parametrisation."""

import math

import pytest
import torch
import torch.nn.functional as F

from diffproxy.proxy import PRESETS, NetworkConfig, ProxyConfigError, ProxyNetwork, get_preset
from diffproxy.proxy.fourier import fourier_features
from diffproxy.proxy.layers import EqualizedLinear, ModulatedConv2d, upsample_2x
from diffproxy.proxy.network import count_parameters

torch.set_num_threads(1)

TINY = {
    "stylegan2": NetworkConfig("stylegan2", 32, 32, cbase=512, cmax=32),
    "fourier": NetworkConfig("fourier", 32, 32, frequencies=8, width=32, depth=3, refine=1),
}


@pytest.mark.parametrize("c_dim", [10, 3])
def test_paper_preset_has_the_published_parameter_count(c_dim):
    net = ProxyNetwork(c_dim, get_preset("paper").network)
    assert count_parameters(net) == 23_712_327 + 512 * c_dim
    if c_dim == 10:
        assert count_parameters(net) == 23_717_447
        assert count_parameters(net.mapping) == 1_056_256
        assert count_parameters(net.synthesis) == 22_661_191


def test_presets_are_selectable_and_unknown_names_are_listed():
    assert {"paper", "cpu", "sg2-small"} <= set(PRESETS)
    assert get_preset("paper").network.res == 256
    with pytest.raises(ProxyConfigError, match="unknown preset 'huge'.*paper"):
        get_preset("huge")


def test_bad_network_configs_name_the_field():
    with pytest.raises(ProxyConfigError, match="res must be a power of two"):
        NetworkConfig("stylegan2", 48, 32, cbase=512, cmax=32)
    with pytest.raises(ProxyConfigError, match="padding"):
        NetworkConfig("stylegan2", 32, 32, cbase=512, cmax=32, padding="reflect")
    with pytest.raises(ProxyConfigError, match="frequencies"):
        NetworkConfig("fourier", 32, 32, width=8, depth=2)


@pytest.mark.parametrize("arch", sorted(TINY))
def test_output_shape_range_and_determinism(arch):
    torch.manual_seed(0)
    net = ProxyNetwork(5, TINY[arch]).eval()
    theta = torch.rand(3, 5)
    with torch.no_grad():
        out = net(theta)
        again = net(theta)
        single = net(theta[1:2])
    assert out.shape == (3, 1, 32, 32)
    assert out.min() >= 0 and out.max() <= 1 and out.std() > 0
    assert torch.equal(out, again)
    torch.testing.assert_close(single[0], out[1], atol=1e-5, rtol=0)
    assert not torch.allclose(out[0], out[2]), "different θ must give different images"


@pytest.mark.parametrize("arch", sorted(TINY))
def test_gradients_reach_theta_finite_and_nonzero(arch):
    torch.manual_seed(1)
    net = ProxyNetwork(5, TINY[arch])
    theta = torch.rand(2, 5, requires_grad=True)
    net(theta, clamp=False).square().mean().backward()
    assert torch.isfinite(theta.grad).all()
    assert (theta.grad.abs() > 0).all()


def test_circular_stylegan_synthesis_lives_on_the_torus():
    """Rolling the 4×4 constant by one cell rolls the 32² output by 8 px exactly; zero padding cannot."""
    theta = torch.rand(2, 5)
    shifts = {}
    for padding in ("circular", "zero"):
        torch.manual_seed(2)
        net = ProxyNetwork(5, NetworkConfig("stylegan2", 32, 32, cbase=512, cmax=32, padding=padding))
        with torch.no_grad():
            before = net(theta, clamp=False)
            net.synthesis.const.copy_(torch.roll(net.synthesis.const, (1, 2), (1, 2)))
            after = net(theta, clamp=False)
        shifts[padding] = (torch.roll(before, (8, 16), (2, 3)) - after).abs().max().item()
    assert shifts["circular"] < 1e-4
    assert shifts["zero"] > 1e-2


def test_fourier_features_are_integer_frequencies_of_x_and_y():
    f = fourier_features(16, 3)  # sin kx, cos kx, sin ky, cos ky for k = 1, 2, 3
    t = (torch.arange(16) + 0.5) / 16
    assert f.shape == (12, 16, 16)
    torch.testing.assert_close(f[0], torch.sin(2 * math.pi * t).expand(16, 16))      # sin(2πx) along columns
    torch.testing.assert_close(f[8], torch.sin(2 * math.pi * 3 * t)[:, None].expand(16, 16))  # sin(2π·3y)


def test_fourier_synthesis_is_translation_equivariant_on_the_torus():
    torch.manual_seed(3)
    net = ProxyNetwork(5, TINY["fourier"])
    theta = torch.rand(2, 5)
    with torch.no_grad():
        before = net(theta, clamp=False)
        net.synthesis.features.copy_(torch.roll(net.synthesis.features, (5, -3), (1, 2)))
        after = net(theta, clamp=False)
    torch.testing.assert_close(torch.roll(before, (5, -3), (2, 3)), after, atol=1e-4, rtol=0)


def test_upsampling_is_zero_insertion_and_the_1331_filter_with_wraparound():
    x = torch.randn(1, 2, 6, 6)
    zero_inserted = torch.zeros(1, 2, 12, 12)
    zero_inserted[:, :, ::2, ::2] = x
    taps = torch.tensor([1.0, 3.0, 3.0, 1.0]) / 4  # gain 2 per axis
    k = (taps[:, None] * taps[None, :]).expand(2, 1, 4, 4)
    expected = F.conv2d(F.pad(zero_inserted, (2, 1, 2, 1), mode="circular"), k, groups=2)
    torch.testing.assert_close(upsample_2x(x, "circular"), expected, atol=1e-5, rtol=0)


def test_equalized_lr_parametrisation():
    layer = EqualizedLinear(64, 32, lr_multiplier=0.01)
    assert 80 < layer.weight.std().item() < 120  # stored N(0, 1)/lr_multiplier
    x = torch.randn(4096, 64)
    assert 0.8 < layer(x).std().item() < 1.2  # runtime weight: unit-variance outputs
    conv = ModulatedConv2d(16, 8, w_dim=4)
    torch.testing.assert_close(conv.affine(torch.zeros(1, 4)), torch.ones(1, 16))  # style bias starts at 1


def test_modulated_conv_is_demodulated_to_unit_weight_norm():
    torch.manual_seed(4)
    conv = ModulatedConv2d(8, 4, w_dim=6, activation=False)
    w = torch.randn(3, 6)
    x = torch.randn(3, 8, 10, 10)
    s = conv.affine(w)
    fused = conv.weight[None] * s[:, None, :, None, None]
    fused = fused / fused.square().sum(dim=(2, 3, 4), keepdim=True).add(1e-8).sqrt()
    expected = torch.stack([F.conv2d(F.pad(x[b:b + 1], (1, 1, 1, 1), mode="circular"), fused[b])[0]
                            for b in range(3)])
    torch.testing.assert_close(conv(x, w), expected, atol=1e-4, rtol=1e-4)


def test_count_features_follow_the_integer_parameters():
    from diffproxy.params import ParamSpace, ParamSpec
    from diffproxy.proxy.network import count_inputs

    space = ParamSpace((ParamSpec("rows", "int", 1, 16, 4, artist_low=2, artist_high=10),
                        ParamSpec("gap", "float", 0.0, 1.0, 0.1),
                        ParamSpec("fixed_count", "int", 1, 16, 3, artist_low=3, artist_high=3)))
    assert count_inputs(space) == ((0, 2.0, 8.0),)
    cfg = NetworkConfig("fourier", 16, 16, frequencies=4, width=16, depth=2, count_harmonics=2)
    net = ProxyNetwork.for_space(space, cfg)
    theta = torch.tensor([[0.125, 0.5, 0.0]], requires_grad=True)  # rows = 3
    feats = net.synthesis.counts(theta)  # harmonics ½, 1, 2 → sin ×3 then cos ×3, along x then along y
    assert feats.shape == (1, 12, 16, 16)
    t = (torch.arange(16) + 0.5) / 16
    torch.testing.assert_close(feats[0, 1, 0], torch.sin(2 * math.pi * 3 * t), atol=1e-5, rtol=0)  # 2π·1·3·x
    torch.testing.assert_close(feats[0, 6 + 2, :, 0], torch.sin(2 * math.pi * 6 * t), atol=1e-5, rtol=0)  # y, h=2
    net(theta, clamp=False).square().mean().backward()
    assert theta.grad[0, 0].abs() > 0, "the count gets a gradient through its features"


def test_count_pairs_give_the_skewed_waves_of_two_counts():
    from diffproxy.params import ParamSpace, ParamSpec

    space = ParamSpace((ParamSpec("stripes", "int", 0, 8, 1), ParamSpec("shift", "int", 0, 8, 1)))
    cfg = NetworkConfig("fourier", 16, 16, frequencies=4, width=16, depth=2, count_harmonics=1, count_pairs="equal")
    net = ProxyNetwork.for_space(space, cfg)
    theta = torch.tensor([[0.375, 0.25]], requires_grad=True)  # stripes = 3, shift = 2
    feats = net.synthesis.counts(theta)
    # 2 counts × harmonics (½, 1): 16 separable channels, then 2 ordered pairs × 2 signs × 2 harmonics × sin/cos
    assert feats.shape == (1, 16 + 16, 16, 16)
    t = (torch.arange(16) + 0.5) / 16
    y, x = t[:, None], t[None, :]
    # pair (stripes, shift), sign −1, harmonic 1: combo 1, harmonic index 1 → sin channel 16 + 1·2 + 1
    torch.testing.assert_close(feats[0, 16 + 3], torch.sin(2 * math.pi * (3 * y - 2 * x)), atol=1e-5, rtol=0)
    torch.testing.assert_close(feats[0, 16 + 8 + 3], torch.cos(2 * math.pi * (3 * y - 2 * x)), atol=1e-5, rtol=0)
    net(theta, clamp=False).square().mean().backward()
    assert (theta.grad[0].abs() > 0).all()
    plain = NetworkConfig("fourier", 16, 16, frequencies=4, width=16, depth=2, count_harmonics=1)
    assert ProxyNetwork.for_space(space, plain).synthesis.counts(theta).shape[1] == 16, "pairs are opt-in"
    assert NetworkConfig.from_json({**cfg.to_json(), "count_pairs": True}).count_pairs == "equal", "old configs"
    mixed = ProxyNetwork.for_space(space, NetworkConfig("fourier", 16, 16, frequencies=4, width=16, depth=2,
                                                        count_harmonics=1, count_pairs="mixed"))
    feats = mixed.synthesis.counts(theta)
    assert feats.shape[1] == 16 + 2 * 2 * 2 * 2 * 2, "ordered pairs × signs × (h, h') × sin/cos"
    # pair (stripes, shift), sign +1, h = ½ on y and 1 on x: the 2nd combo → a staggered wave
    torch.testing.assert_close(feats[0, 16 + 1], torch.sin(2 * math.pi * (1.5 * y + 2 * x)), atol=1e-5, rtol=0)
    with pytest.raises(ProxyConfigError, match="count_pairs"):
        NetworkConfig("fourier", 16, 16, frequencies=4, width=16, depth=2, count_pairs="all")
