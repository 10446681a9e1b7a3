"""The model card: everything needed to rebuild, trust and reproduce a proxy, as one JSON object.

It names the generator, the parameter space (fingerprint and full JSON, so a proxy can never be
paired with a changed generator), the generator seed the images were rendered with, the
architecture, the training recipe and progress, the device and perceptual backbone, and the
fidelity figures measured on held-out parameters.
"""

from __future__ import annotations

import datetime
from typing import Any, Mapping

from .. import generators
from ..errors import CheckpointError, ParamError
from ..params import ParamSpace
from .checkpoint import CARD_FORMAT
from .config import NetworkConfig, ProxyConfigError, TrainConfig


def make_card(*, generator: str, space: ParamSpace, seed: int, preset: str, network: NetworkConfig,
              train: TrainConfig | None = None, steps: int = 0, samples_seen: int = 0, wall_time_s: float = 0.0,
              device: str = "cpu", backbone: str | None = None, fidelity: Mapping[str, Any] | None = None,
              data: Mapping[str, Any] | None = None) -> dict[str, Any]:
    return {
        "format": CARD_FORMAT,
        "generator": generator,
        "fingerprint": space.fingerprint(),
        "space": space.to_json(),
        "seed": int(seed),
        "res": network.res,
        "preset": preset,
        "network": network.to_json(),
        "train": train.to_json() if train is not None else None,
        "steps": int(steps),
        "samples_seen": int(samples_seen),
        "wall_time_s": round(float(wall_time_s), 1),
        "device": device,
        "backbone": backbone,
        "fidelity": dict(fidelity) if fidelity else None,
        "data": dict(data) if data else None,
        "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def card_network(card: Mapping[str, Any], where: str) -> NetworkConfig:
    try:
        return NetworkConfig.from_json(card["network"])
    except (KeyError, TypeError, ProxyConfigError) as e:
        raise CheckpointError(f"'{where}': the model card's network config is unusable ({e})") from None


def card_space(card: Mapping[str, Any], where: str) -> ParamSpace:
    """The parameter space a proxy was trained on, checked against the registered generator.

    A registered generator whose fingerprint differs is an error (the normalisation would shift
    silently); an unregistered one falls back to the space stored in the card.
    """
    name, fingerprint = card.get("generator"), card.get("fingerprint")
    if name in generators.names():
        space = generators.get(name).space
        if space.fingerprint() != fingerprint:
            raise CheckpointError(
                f"'{where}' was trained on parameter space {fingerprint} of generator '{name}', but the "
                f"registered '{name}' has {space.fingerprint()}: its ranges changed, retrain the proxy")
        return space
    try:
        space = ParamSpace.from_json(card["space"])
    except (KeyError, TypeError, ParamError) as e:
        raise CheckpointError(f"'{where}': generator '{name}' is not registered and the card's space is unusable "
                              f"({e})") from None
    if space.fingerprint() != fingerprint:
        raise CheckpointError(f"'{where}': the card's parameter space does not match its fingerprint {fingerprint}")
    return space
