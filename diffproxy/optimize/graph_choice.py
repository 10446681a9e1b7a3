"""`auto`: which graph fits a photo, decided cheaply before the expensive optimisation.

Each candidate graph gets Stage I (its filters fitted by the style loss) and the init search (the
best of the artist prior's samples under every placement, through the proxies): the stages that
find the pattern family and colours, at a small share of a full run's time. They are ranked by
Stage II's objective (feature + α·style) on the real generators, so every graph is scored by the
same judge on the same target.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from ..errors import DiffproxyError
from ..graph import Graph, ProxyLoader, load_graph
from ..output_folder import safe_name
from ..perceptual import Backbone
from .methods import DEFAULT_METHOD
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
        scores.append(GraphScore(graph.name, graph.source, feature + preset.style_weight * style, feature, style,
                                 result.graph.placements_json(), time.perf_counter() - t0))
    if not scores:
        raise DiffproxyError(f"no graph could be scored against '{target.source}': " + "; ".join(failures)
                             if failures else f"no graphs to score against '{target.source}'")
    return sorted(scores, key=lambda s: (math.isnan(s.loss), s.loss))


RANKING_FILE = "ranking.json"


def ranked(path: Path, target: str | Path, candidates: Sequence[str | Path], preset: OptimizePreset,
           backbone: Backbone, seed: int = 0, device: str = "cpu", progress: bool = True,
           proxy_loader: ProxyLoader | None = None, reuse: bool = False) -> list[GraphScore]:
    """The ranking of `candidates` against the photo at `target`, written to `path` (JSON); with
    `reuse`, one stored there for the same target (by content: its SHA-256) and candidates is
    returned instead."""
    from ..images import atomic_write_bytes, ensure_writable_dir
    from .target import load_target

    names = [str(g) for g in candidates]
    if not names:
        raise DiffproxyError("auto: no candidate graphs to choose from")
    photo = load_target(target, preset.res)
    if reuse:
        stored = _stored_ranking(path, photo.sha256, names)
        if stored is not None:
            return stored
    ranking = rank_graphs(names, photo, preset, backbone, seed, device, progress, proxy_loader)
    ensure_writable_dir(path.parent)
    doc = {"target": str(target), "target_sha256": photo.sha256, "candidates": names, "preset": preset.name,
           "ranking": [s.to_json() for s in ranking]}
    atomic_write_bytes(path, (json.dumps(doc, indent=2) + "\n").encode())
    return ranking


def optimize_auto(target: str | Path, out_dir: str | Path, graphs: Sequence[str | Path], top: int = 1,
                  preset: OptimizePreset | str = "fast", method: str = DEFAULT_METHOD, seed: int = 0, device: str = "cpu",
                  resume: bool = False, force: bool = False, progress: bool = True,
                  time_budget: float | None = None, proxy_loader: ProxyLoader | None = None,
                  backbone: Backbone | None = None, normal_convention: str = "opengl") -> tuple[list[GraphScore], list]:
    """Rank `graphs` against the photo, then optimise the best `top` of them, each in
    OUT/<graph name>/; the ranking goes to OUT/ranking.json.

    With `resume`, a ranking already in OUT for the same target and candidates is reused.
    """
    from ..perceptual import load_backbone
    from .presets import get_preset
    from .run import run

    if isinstance(top, bool) or not isinstance(top, int) or top < 1:
        raise DiffproxyError(f"--top must be a positive integer, got {top!r}")
    preset = get_preset(preset)
    out = Path(out_dir)
    backbone = backbone or load_backbone("auto", device=device)
    ranking = ranked(out / RANKING_FILE, target, graphs, preset, backbone, seed, device, progress, proxy_loader,
                     reuse=resume)
    results = [run(score.source, target, preset=preset, method=method, out_dir=out / safe_name(score.name, "graph"),
                   seed=seed, device=device, resume=resume, force=force, progress=progress, backbone=backbone,
                   time_budget=time_budget, proxy_loader=proxy_loader, normal_convention=normal_convention)
               for score in ranking[:top]]
    return ranking, results


def _stored_ranking(path: Path, target_sha256: str, candidates: list[str]) -> list[GraphScore] | None:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if doc.get("target_sha256") != target_sha256 or doc.get("candidates") != candidates:
        return None
    return [GraphScore(**s) for s in doc["ranking"]]
