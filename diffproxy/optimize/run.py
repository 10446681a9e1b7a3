"""`diffproxy.optimize.run`: one optimisation of a graph towards a target, start to finish."""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from ..errors import DiffproxyError
from ..export import DEFAULT_NORMAL_CONVENTION, check_convention
from ..graph import Graph, ProxyLoader, load_graph
from ..perceptual import Backbone, load_backbone
from ..output_folder import check_folder_path
from ..progress import RunProgress
from ..render import NormalConvention
from ..search import RunDir
from ..validation import check_device, check_seed, check_time_budget
from .method import RunContext
from .methods import DEFAULT_METHOD, METHODS
from .outputs import write_outputs
from .presets import OptimizePreset, get_preset, preset_changes
from .problem import Problem
from .summary import StageSummary
from .target import Target, load_target


@dataclass
class OptimizeResult:
    """What a run produced: the optimised graph, per-stage summaries, losses and timings."""

    method: str
    preset: str
    graph: Graph
    initial_params: dict[str, dict[str, Any]]
    final_params: dict[str, dict[str, Any]]
    stages: dict[str, StageSummary]
    initial_loss: dict[str, float]
    final_loss: dict[str, float]
    seconds: float
    backbone: str
    out_dir: Path | None = None
    status: str = "complete"
    notices: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """The summary (`result.json`, `optimize --json`): everything but the graph object, the
        folder and the per-step histories (`loss_history.csv` holds those)."""
        summary = {k: v for k, v in self.__dict__.items() if k not in ("graph", "out_dir")}
        summary["stages"] = {k: s.without_history() for k, s in self.stages.items()}
        return summary


#: The run key's field for `OptimizePreset.digest()`: the preset's name alone does not say how it was run.
PRESET_SETTINGS = "preset_settings"


def run_key(graph: Graph, target: Target, method: str, preset: OptimizePreset, seed: int) -> dict[str, Any]:
    """What identifies a run: the graph's content, the target's content (SHA-256 of its file or map
    files), the method, the preset's name, a digest of all its settings (so an override such as
    `--no-polish` or `--colour-weight`, or a preset changed between versions, makes another run)
    beside the fields changed from the named preset (readable in the run folder), and the seed.
    The target's path is not part of it: a moved target resumes, a changed one does not."""
    digest = hashlib.sha256(json.dumps(graph.to_json(), sort_keys=True).encode()).hexdigest()[:16]
    content = target.sha256 or hashlib.sha256(target.image.cpu().numpy().tobytes()).hexdigest()
    return {"graph": digest, "target": content, "method": method, "preset": preset.name,
            PRESET_SETTINGS: preset.digest(), "preset_changes": preset_changes(preset), "seed": seed}



def _params(graph: Graph) -> dict[str, dict[str, Any]]:
    return {nid: dict(graph.params(nid)) for nid in graph.order}


def run(graph: Graph | str | Path, target: Target | str | Path, preset: str | OptimizePreset = "fast",
        method: str = DEFAULT_METHOD, out_dir: str | Path | None = None, seed: int = 0, device: str = "cpu",
        resume: bool = False, force: bool = False, progress: bool = True, backbone: Backbone | None = None,
        time_budget: float | None = None, proxy_loader: ProxyLoader | None = None,
        normal_convention: NormalConvention = DEFAULT_NORMAL_CONVENTION) -> OptimizeResult:
    """Optimise `graph` so its render matches `target` and return the result.

    `method`: a name in `methods.METHODS` (each with its description; "cmaes" runs for
    `time_budget` seconds). With `out_dir` every stage is checkpointed there, the run can be resumed, and the folder receives
    the optimised graph, maps (normal.png in `normal_convention`), renders, loss history, timings
    and `report.html`.
    """
    if method not in METHODS:
        raise DiffproxyError(f"unknown method '{method}' (known: {', '.join(METHODS)})")
    check_convention(normal_convention)                 # before the run, not when its maps are written
    seed = check_seed(seed)
    check_device(device)
    if out_dir is not None:
        check_folder_path(out_dir)
    if time_budget is not None:
        time_budget = check_time_budget(time_budget)
    preset = get_preset(preset)
    graph = (load_graph(graph) if not isinstance(graph, Graph) else graph).copy()
    target = target if isinstance(target, Target) else load_target(target, preset.res, graph.normal_convention)
    torch.manual_seed(seed)
    backbone = backbone or load_backbone("auto", device=device)
    folder = out_dir if out_dir is not None else Path(_tmpdir())
    rundir = RunDir(folder, run_key(graph, target, method, preset, seed), resume, force)
    try:
        return _run(graph, target, preset, method, rundir, out_dir, seed, device, progress, backbone,
                    time_budget, proxy_loader, normal_convention)
    finally:
        rundir.close()
        if out_dir is None:
            shutil.rmtree(folder, ignore_errors=True)   # checkpoints of a folder-less run are not kept


def _run(graph: Graph, target: Target, preset: OptimizePreset, method: str, rundir: RunDir,
         out_dir: str | Path | None, seed: int, device: str, progress: bool, backbone: Backbone,
         time_budget: float | None, proxy_loader: ProxyLoader | None,
         normal_convention: NormalConvention) -> OptimizeResult:
    initial_graph = graph.copy()
    problem = Problem(graph, target.image, preset, backbone, device, proxy_loader)
    bar = RunProgress(enabled=progress, desc=method)
    ctx = RunContext(problem, rundir, bar, seed, time_budget)
    stages = METHODS[method].plan(ctx)
    if METHODS[method].needs_proxies:
        _check_proxies(problem)
    bar.plan([(s.name, s.units) for s in stages], done=[s.name for s in stages if rundir.done(s.name) is not None])

    t0 = time.perf_counter()
    summaries: dict[str, StageSummary] = {}
    status = "complete"
    renders: dict[str, torch.Tensor] = {}
    with torch.no_grad():
        graph.set_all_modes("real")
        renders["initial"] = problem.render(res=preset.res).cpu()
    initial_loss = problem.score()
    try:
        for name, _, stage in stages:
            done = rundir.done(name)
            if done is not None:
                summaries[name] = StageSummary.from_json(done)
                restored = ctx.stage_graph(name)
                graph.set_params_from(restored)
                for nid in graph.generator_nodes():
                    graph.set_placement(nid, restored.placement(nid))
                continue
            bar.begin(name)
            summaries[name] = stage()
            bar.end(name)
            with torch.no_grad():
                renders[name] = problem.render(res=preset.res).cpu()
            rundir.complete(name, summaries[name].to_json(), graph.to_json())
    except KeyboardInterrupt:
        status = "interrupted"
    finally:
        bar.close()
    graph.set_all_modes("real")
    final_loss = problem.score()
    result = OptimizeResult(method, preset.name, graph, _params(initial_graph), _params(graph), summaries,
                            initial_loss, final_loss, time.perf_counter() - t0, problem.loss.backbone_name,
                            Path(out_dir) if out_dir is not None else None, status, target.notices)
    rundir.set(status=status)
    if out_dir is not None:
        write_outputs(result, problem, target, initial_graph, renders, normal_convention, rundir.folder)
    if status == "interrupted":
        raise KeyboardInterrupt
    return result


def _check_proxies(problem: Problem) -> None:
    """Fail before any work if a proxy that the method needs cannot be loaded."""
    theta = problem.evaluator.parameters()
    for nid in dict.fromkeys(r.node for r in theta.refs_g):
        problem.graph.set_mode(nid, "proxy")
        try:
            problem.evaluator.proxy(nid)
        except DiffproxyError as e:
            raise DiffproxyError(f"{e} (or run with method 'exact' or 'match', which need no proxies)") from None


def _tmpdir() -> str:
    return tempfile.mkdtemp(prefix="diffproxy-run-")
