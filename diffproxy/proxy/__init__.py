"""Differentiable proxies: networks Ĝ(θ) trained to imitate non-differentiable generators.

`load(name_or_path)` gives a frozen proxy (shipped model name, weights file, checkpoint or run
folder); `Trainer` trains one; `evaluate_proxy` and `inversion_benchmark` measure it.
"""

from .config import NetworkConfig, ProxyConfigError, TrainConfig
from .evaluate import evaluate_proxy
from .inversion import inversion_benchmark
from .loading import FrozenProxy, export, load
from .network import ProxyNetwork
from .presets import PRESETS, Preset, get_preset
from .train import NonFiniteLossError, Trainer

__all__ = ["FrozenProxy", "NetworkConfig", "NonFiniteLossError", "PRESETS", "Preset", "ProxyConfigError",
           "ProxyNetwork", "TrainConfig", "Trainer", "evaluate_proxy", "export", "get_preset",
           "inversion_benchmark", "load"]
