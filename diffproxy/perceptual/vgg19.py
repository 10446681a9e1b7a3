"""VGG19 convolutional trunk in torchvision's exact layer layout.

torchvision is not a dependency, but its `vgg19` state dict is the common format for the ImageNet
weights, so the `features` Sequential here has the same module indices (`features.0.weight` …
`features.34.bias`) and such a dict loads as is. Pooling is a flag: max pooling for the ImageNet
weights as trained, 2×2 average pooling as MATch/DiffMat use for texture statistics.
"""

from __future__ import annotations

from functools import partial

from torch import Tensor, nn
from torch.nn.utils import skip_init

from ..errors import ImageError
from .backbone import Backbone

BLOCK_DEPTHS = (2, 2, 4, 4, 4)
BLOCK_WIDTHS = (64, 128, 256, 512, 512)
POOLINGS = ("max", "avg")


def _layout() -> tuple[tuple[str, int, int], ...]:
    """(layer name, in channels, out channels) per module of `features`, in torchvision order."""
    entries, c_in = [], 3
    for block, (depth, width) in enumerate(zip(BLOCK_DEPTHS, BLOCK_WIDTHS), start=1):
        for i in range(1, depth + 1):
            entries += [(f"conv{block}_{i}", c_in, width), (f"relu{block}_{i}", width, width)]
            c_in = width
        entries.append((f"pool{block}", width, width))
    return tuple(entries)


LAYOUT = _layout()
LAYER_INDEX = {name: i for i, (name, _, _) in enumerate(LAYOUT)}
CONV_INDICES = tuple(i for i, (name, _, _) in enumerate(LAYOUT) if name.startswith("conv"))
OUTPUT_LAYERS = tuple(name for name, _, _ in LAYOUT if not name.startswith("conv"))


def feature_shapes() -> dict[str, tuple[int, ...]]:
    """Expected state-dict keys and shapes of the trunk, as torchvision names them."""
    shapes = {}
    for i in CONV_INDICES:
        _, c_in, c_out = LAYOUT[i]
        shapes[f"features.{i}.weight"] = (c_out, c_in, 3, 3)
        shapes[f"features.{i}.bias"] = (c_out,)
    return shapes


def vgg19_features(pooling: str = "max", initialise: bool = True) -> nn.Sequential:
    """The 37-module trunk (conv3×3-ReLU blocks and 2×2 pools).

    `initialise=False` skips PyTorch's default init (20 M weights) for callers that overwrite
    every weight anyway; the values are then undefined until they do.
    """
    if pooling not in POOLINGS:
        raise ValueError(f"pooling must be one of {POOLINGS}, got {pooling!r}")
    modules: list[nn.Module] = []
    for name, c_in, c_out in LAYOUT:
        if name.startswith("conv"):
            make = nn.Conv2d if initialise else partial(skip_init, nn.Conv2d)
            modules.append(make(c_in, c_out, kernel_size=3, padding=1))
        elif name.startswith("relu"):
            modules.append(nn.ReLU())
        else:
            modules.append(nn.MaxPool2d(2, 2) if pooling == "max" else nn.AvgPool2d(2, 2))
    return nn.Sequential(*modules)


class VGG19Backbone(Backbone):
    """VGG19 trunk returning the named ReLU and pooling outputs; runs only as deep as asked.

    Built empty: its creators (`load_backbone`, `random_vgg19`) fill every weight.
    """

    def __init__(self, name: str, pooling: str = "max") -> None:
        super().__init__(name, OUTPUT_LAYERS)
        self.pooling = pooling
        self.features = vgg19_features(pooling, initialise=False)

    def extract(self, x: Tensor, layers: tuple[str, ...]) -> dict[str, Tensor]:
        wanted = {LAYER_INDEX[l]: l for l in layers}
        if not wanted:
            return {}
        last = max(wanted)
        pools = sum(1 for name, _, _ in LAYOUT[:last] if name.startswith("pool"))
        if min(x.shape[-2:]) < 2**pools:
            raise ImageError(
                f"a {x.shape[-1]}×{x.shape[-2]} image is too small for layer '{wanted[last]}' of "
                f"'{self.name}' (needs at least {2**pools} px)")
        out = {}
        for i, module in enumerate(self.features[: last + 1]):
            x = module(x)
            if i in wanted:
                out[wanted[i]] = x
        return out
