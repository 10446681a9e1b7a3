"""Perceptual losses: VGG19 features and Gram statistics, with measured offline fallbacks.

`load_backbone("auto")` gives the torchvision ImageNet VGG19 when its weights can be found or
downloaded, otherwise the fallback chosen by benchmarks/perceptual_fallback.py; its `.name` says
which, and every result records it. `PerceptualLoss(backbone)(x, target)` returns the feature and
style terms.
"""

from .backbone import IMAGENET_MEAN, IMAGENET_STD, REQUIRED_LAYERS, Backbone
from .calibration import LayerScales, calibration_images
from .fallback import FALLBACK, build_fallback, random_vgg19
from .gabor import GaborPyramid
from .gram import gram
from .load import fallback_note, is_fallback, load_backbone
from .losses import FEATURE_LAYERS, STYLE_LAYERS, PerceptualFeatures, PerceptualLoss
from .vgg19 import LAYER_INDEX, VGG19Backbone, vgg19_features
from .weights import ENV_VAR, IMAGENET_URL, hub_cache_path, read_state_dict, vgg19_trunk_state

__all__ = [
    "Backbone", "ENV_VAR", "FALLBACK", "FEATURE_LAYERS", "GaborPyramid", "IMAGENET_MEAN", "IMAGENET_STD",
    "IMAGENET_URL", "LAYER_INDEX", "LayerScales", "PerceptualFeatures", "PerceptualLoss", "REQUIRED_LAYERS",
    "STYLE_LAYERS", "VGG19Backbone", "build_fallback", "calibration_images", "fallback_note", "gram", "is_fallback", "hub_cache_path",
    "load_backbone", "random_vgg19", "read_state_dict", "vgg19_features", "vgg19_trunk_state",
]
