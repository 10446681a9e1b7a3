"""`auto`: which graph fits a photo, decided cheaply before the expensive optimisation.

Each candidate graph gets Stage I (its filters fitted by the style loss) and the init search (the
best of the artist prior's samples under every placement, through the proxies): the stages that
find the pattern family and colours, at a small share of a full run's time. They are ranked by
Stage II's objective (feature + α·style) on the real generators, so every graph is scored by the
same judge on the same target.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from ..errors import DiffproxyError
from ..graph import Graph, ProxyLoader, load_graph
from ..perceptual import Backbone
from .presets import OptimizePreset
from .target import Target

SCORING_METHOD = "ours"


@dataclass(frozen=True)
class GraphScore:
    """One candidate's score after Stage I and the init search (lower is better)."""

    name: str
    source: str
    loss: float
    feature: float
    style: float
    placement: dict[str, dict[str, int]]
    seconds: float

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def scoring_preset(preset: OptimizePreset) -> OptimizePreset:
    """`preset` with everything after the init search switched off."""
    return dataclasses.replace(preset, name=f"{preset.name}-scoring", stage2_steps=0, stage3_steps=0, polish_radius=0)


def rank_graphs(graphs: Sequence[Graph | str | Path], target: Target, preset: OptimizePreset, backbone: Backbone,
                seed: int = 0, device: str = "cpu", progress: bool = True,
                proxy_loader: ProxyLoader | None = None) -> list[GraphScore]:
    """Score every graph against `target` and return them best first.

    A graph that cannot be scored (a proxy missing, a graph that does not load) is left out with a
    notice on stderr; when none can be scored, a `DiffproxyError` lists why for each.
    """
    from .run import run   # run imports this module's caller, not this module: no cycle at import

    cheap = scoring_preset(preset)
    scores: list[GraphScore] = []
    failures: list[str] = []
    for item in graphs:
        graph = item if isinstance(item, Graph) else load_graph(item)
        t0 = time.perf_counter()
        try:
            result = run(graph, target, preset=cheap, method=SCORING_METHOD, seed=seed, device=device,
                         progress=progress, backbone=backbone, proxy_loader=proxy_loader)
        except DiffproxyError as e:
            failures.append(f"{graph.name}: {e}")
            print(f"notice: graph '{graph.name}' left out of the ranking: {e}", file=sys.stderr)
            continue
        feature, style = result.final_loss["feature"], result.final_loss["style"]
        placement = {nid: result.graph.placement(nid).to_json() for nid in result.graph.generator_nodes()}
        scores.append(GraphScore(graph.name, graph.source, feature + preset.style_weight * style, feature, style,
                                 placement, time.perf_counter() - t0))
    if not scores:
        raise DiffproxyError(f"no graph could be scored against '{target.source}': " + "; ".join(failures)
                             if failures else f"no graphs to score against '{target.source}'")
    return sorted(scores, key=lambda s: (math.isnan(s.loss), s.loss))
