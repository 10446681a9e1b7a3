"""The flash-lit Cook-Torrance GGX renderer: one pixel computed by hand, conventions, gradients."""

import pytest
import torch

from diffproxy.errors import ImageError
from diffproxy.render import render_svbrdf


def maps(res: int = 2, basecolor=(0.8, 0.5, 0.2), normal=(0.6, 0.4, 0.95), roughness=0.6, metallic=0.25,
         dtype=torch.float64):
    def const(values, c):
        return torch.tensor(values, dtype=dtype).view(1, c, 1, 1).expand(1, c, res, res).clone()
    return const(basecolor, 3), const(normal, 3), const([roughness], 1), const([metallic], 1)


def test_one_pixel_by_hand():
    """2×2 image: pixel (row 0, column 1) is the surface point p = (7.5, 7.5, 0).

    to camera      (−7.5, −7.5, 25), d² = 737.5, d = 27.156951, ω = (−0.276172, −0.276172, 0.920575)
    normal (DX)    rgb (0.6, 0.4, 0.95) → 2·rgb − 1 = (0.2, −0.2, 0.9), green negated → n = (0.2, 0.2, 0.9)
    n·ω            (−1.5 − 1.5 + 22.5) / 27.156951 = 0.718048
    irradiance     E = 0.718048 · 3300 / 737.5 = 3.212961
    albedo         (0.8, 0.5, 0.2)^2.2 = (0.612066, 0.217638, 0.028991)
    metallic 0.25  f0 = 0.04 + 0.25·(albedo − 0.04) = (0.183016, 0.084409, 0.037248)
                   diffuse albedo = 0.75·albedo = (0.459049, 0.163228, 0.021743)
    roughness 0.6  α = 0.36, α² = 0.1296
                   D = 0.1296 / (π·(0.718048²·(0.1296 − 1) + 1)²) = 0.1296 / (π·0.551228²) = 0.135767
    diffuse        E·diffuse albedo/π = (0.469478, 0.166936, 0.022237)
    specular       E·f0·D/4 = (0.019959, 0.009205, 0.004062)
    sum            (0.489436, 0.176141, 0.026299)
    sRGB out       sum^(1/2.2) = (0.722691, 0.454161, 0.191334)
    """
    out = render_svbrdf(*maps())
    torch.testing.assert_close(out[0, :, 0, 1], torch.tensor([0.722691, 0.454161, 0.191334], dtype=torch.float64),
                               atol=2e-6, rtol=0)
    # the other pixels are mirror images of it in position; with this tilted normal only the one at
    # (−7.5, −7.5), opposite in x and y, is not brighter or darker in the same way
    assert out[0, 0, 1, 0] != out[0, 0, 0, 1]


def test_opengl_is_directx_with_green_flipped():
    bc, n, r, m = maps(8)
    n = torch.rand(1, 3, 8, 8, dtype=torch.float64) * 0.4 + torch.tensor([0.3, 0.3, 0.6], dtype=n.dtype).view(1, 3, 1, 1)
    flipped = n.clone()
    flipped[:, 1] = 1 - n[:, 1]
    torch.testing.assert_close(render_svbrdf(bc, n, r, m, "opengl"), render_svbrdf(bc, flipped, r, m, "directx"))


def test_flat_surface_is_brightest_below_the_flash_and_symmetric():
    bc, n, r, m = maps(16, normal=(0.5, 0.5, 1.0))
    out = render_svbrdf(bc, n, r, m)[0, 0]
    assert out[7:9, 7:9].min() > out[0, 0]
    torch.testing.assert_close(out, out.flip(0))
    torch.testing.assert_close(out, out.flip(1))


def test_metal_has_no_diffuse_and_a_colour_tinted_highlight():
    bc, n, r, m = maps(16, basecolor=(0.9, 0.6, 0.2), normal=(0.5, 0.5, 1.0), roughness=0.7, metallic=1.0)
    linear = render_svbrdf(bc, n, r, m)[0, :, 0, 0] ** 2.2
    # only the specular term is left and f0 = albedo, so the channels keep the albedo's ratios
    albedo = bc[0, :, 0, 0] ** 2.2
    torch.testing.assert_close(linear / linear[0], albedo / albedo[0])
    black = render_svbrdf(torch.zeros_like(bc), n, r, m)
    assert black.max() <= 1e-6 ** (1 / 2.2) + 1e-9


def test_gray_basecolor_broadcasts_and_batches_of_one_broadcast():
    bc, n, r, m = maps(4)
    gray = bc[:, :1]
    two = torch.cat([r, 0.5 * r])
    out = render_svbrdf(gray, n, two, m)
    assert out.shape == (2, 3, 4, 4)
    torch.testing.assert_close(out[0], render_svbrdf(gray.expand(1, 3, 4, 4), n, r, m)[0])


def test_gradients_reach_every_map_and_are_finite():
    g = torch.Generator().manual_seed(0)
    res = 4
    ts = [0.2 + 0.6 * torch.rand(1, 3, res, res, generator=g, dtype=torch.float64),
          torch.tensor([0.5, 0.5, 0.9], dtype=torch.float64).view(1, 3, 1, 1)
          + 0.1 * (torch.rand(1, 3, res, res, generator=g, dtype=torch.float64) - 0.5),
          0.3 + 0.5 * torch.rand(1, 1, res, res, generator=g, dtype=torch.float64),
          0.1 + 0.8 * torch.rand(1, 1, res, res, generator=g, dtype=torch.float64)]
    ts = [t.requires_grad_() for t in ts]
    assert torch.autograd.gradcheck(render_svbrdf, tuple(ts), eps=1e-6, atol=1e-6, rtol=1e-4)
    render_svbrdf(*ts).sum().backward()
    for t in ts:
        assert t.grad.isfinite().all() and t.grad.abs().sum() > 0
    # extremes of the maps keep finite gradients too (roughness 0, black, metal, grazing normals)
    ext = [torch.zeros(1, 3, res, res), torch.full((1, 3, res, res), 0.5), torch.zeros(1, 1, res, res),
           torch.ones(1, 1, res, res)]
    ext = [t.requires_grad_() for t in ext]
    render_svbrdf(*ext).sum().backward()
    assert all(t.grad.isfinite().all() for t in ext)


def test_bad_maps_are_named():
    bc, n, r, m = maps(4)
    with pytest.raises(ImageError, match="roughness must be"):
        render_svbrdf(bc, n, r.expand(1, 3, 4, 4), m)
    with pytest.raises(ImageError, match="normal is \\(2, 2\\), basecolor is \\(4, 4\\)"):
        render_svbrdf(bc, n[..., :2, :2], r, m)
    with pytest.raises(ImageError, match="normal_convention 'vulkan'"):
        render_svbrdf(bc, n, r, m, "vulkan")


def test_a_light_beside_the_camera_tends_to_the_flash_and_ambient_adds_diffuse_light():
    m = maps(res=8)
    flash = render_svbrdf(*m)
    assert torch.allclose(render_svbrdf(*m, light_offset=(1e-4, 0.0)), flash, atol=1e-4)
    moved = render_svbrdf(*m, light_offset=(10.0, 0.0))
    assert moved[..., 4:].mean() > moved[..., :4].mean()          # the right half is nearer the light
    grey = maps(res=8, basecolor=(0.5, 0.5, 0.5), metallic=0.0)
    lit = render_svbrdf(*grey, light_intensity=0.0, ambient=0.5)
    # no point light: radiance = ambient · diffuse albedo (linear), sRGB-encoded with the renderer's gamma
    assert torch.allclose(lit, torch.full_like(lit, (0.5 * 0.5 ** 2.2) ** (1 / 2.2)), atol=1e-5)
