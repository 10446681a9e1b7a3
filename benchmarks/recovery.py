"""The recovery benchmark: synthetic targets from the graphs' own artist priors, recovered from the
graphs' defaults by each method. Prints JSON (one record per graph × target × method, and a summary).

    python benchmarks/recovery.py [--graphs red_brick paving_stones ...] [--targets 5] [--first-target 0]
                                  [--preset fast] [--methods ours match cmaes] [--out out/recovery]
                                  [--photos] [--resume]
    python benchmarks/recovery.py --methods cmaes grid --ours-time-from ours.json
    python benchmarks/recovery.py --merge part1.json part2.json [--grid docs/images/recovery.png]

`--merge` summarises the records of earlier runs (e.g. graphs split over two processes; a run's
JSON output or, for an unfinished run, its stderr lines) instead of running; `--grid` writes
target | initial | one column per method (final renders) for every record.

A target samples every optimisable parameter of the graph (generators and filters) from its artist
prior (fixed seeds), renders it with the real generators, and the method starts from the graph's
defaults. Every method is scored with one loss definition (`MaterialLoss` feature and style at the
preset's scales, real generators); `ints_exact` is the share of the generators' integer parameters
recovered exactly. `cmaes` gets the wall time `ours` took on the same target (in this run, or in the
`--ours-time-from` outputs of an earlier one). Besides the optimiser's methods (`ours`, `ours_paper`,
`ours_polish`, `exact`, `match`, `cmaes`, `grid`), `ours_joint` is ours_polish without the polish's
one-at-a-time scans and `ours_ints` its first polish (each count alone, from Stage II's result only);
`ours_single` and `exact_single` are ours and exact with one wide count scan (each count alone, from
one start) instead of the joint and one-at-a-time scans from two starts; `ours_polish_res32` scores
its polish at 32² (a quarter of the pixels, for a loaded machine); `ours_global` is the hybrid with
its Stage III on Stage II's objective, `ours_filters3` with its Stage III moving the filters only
(θ_g's rate 0); `ours_colour0.1` is ours with the colour term at γ = 0.1, `ours_fullscan` ours with its wide scans
at the preset's resolution (`hybrid_scan_res = None`); `ours_polish_hold` and
`ours_polish_hold_colour0.1` hold the nodes a noise source feeds in Stage II (`hold_noise_in_proxy_stages`),
the second with γ = 0.1; `ours_polish_prior0.2` pulls them towards the graph's values in every
gradient stage (`noise_prior_weight` 0.2); `ours_norescan` and `ours_rescan2` confirm none and
the leading two of the hybrid's placements by their count scans (`hybrid_placement_rescan`, 4 by
default), `ours_polish_rescan2` and `ours_polish_rescan4` two and four of ours_polish's
(`placement_rescan`, off by default); `ours_nocarry` is ours without finishing its near-tied
placements (`hybrid_carry_margin` 0). (The hybrid's own polish
scores its wide scans at `hybrid_scan_res`, half the preset's resolution in every preset (32² in
quick), so the earlier `*_res32` variants of ours and exact are in effect its default now.)
`--resume` continues each run from the stages its folder already holds (a stage's result does not
depend on the later stages' settings); a resumed record's seconds are the sum of its stages'. `--photos` adds the CC0
scikit-image brick, gravel and grass photos as targets (for red_brick, paving_stones and flagstones).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from diffproxy.render import render_maps
from diffproxy.graph import Evaluator, Graph, load_graph
from diffproxy.images import grid, load_image, save_png
from diffproxy.judge import ints_exact
from diffproxy.optimize import get_preset, run
from diffproxy.optimize.target import Target, load_target
from diffproxy.photolike import sample_prior
from diffproxy.search import HistoryRecord, time_to_reach
from diffproxy.perceptual import load_backbone

ROOT = Path(__file__).resolve().parent.parent
PHOTOS = {"brick": "red_brick", "gravel": "paving_stones", "grass": "flagstones"}  # CC0 scikit-image photos
# Benchmark names for a method run with preset changes.
VARIANTS = {"ours_joint": ("ours_polish", {"polish_joint": (1024,)}),
            "ours_ints": ("ours_polish", {"polish_floats": 0, "polish_joint": (1,), "polish_restart": False}),
            "ours_single": ("ours", {"hybrid_joint": (1,), "polish_restart": False}),
            "exact_single": ("exact", {"hybrid_joint": (1,), "polish_restart": False}),
            "ours_polish_res32": ("ours_polish", {"polish_res": 32}),
            "ours_global": ("ours", {"exact_loss": "global"}),
            "ours_filters3": ("ours", {"lr_exact": 0.0}),
            "ours_colour0.1": ("ours", {"colour_weight": 0.1}),
            "ours_fullscan": ("ours", {"hybrid_scan_res": None}),
            "ours_polish_hold": ("ours_polish", {"hold_noise_in_proxy_stages": True}),
            "ours_polish_hold_colour0.1": ("ours_polish", {"hold_noise_in_proxy_stages": True, "colour_weight": 0.1}),
            "ours_polish_prior0.2": ("ours_polish", {"noise_prior_weight": 0.2}),
            "ours_norescan": ("ours", {"hybrid_placement_rescan": 0}),
            "ours_rescan2": ("ours", {"hybrid_placement_rescan": 2}),
            "ours_nocarry": ("ours", {"hybrid_carry_margin": 0.0}),
            "ours_polish_rescan2": ("ours_polish", {"placement_rescan": 2}),
            "ours_polish_rescan4": ("ours_polish", {"placement_rescan": 4})}
GRAPHS = ("red_brick", "paving_stones", "ceramic_tiles", "wood_planks", "scratched_metal", "cobblestone_arcs",
          "flagstones")


def synthetic_target(graph_name: str, index: int, res: int) -> tuple[Target, dict, Graph]:
    """Sample every optimisable parameter from its prior (seed = index) and render with real generators.

    Returns the target, the generator parameters it was made with, and the graph holding them all."""
    graph = load_graph(graph_name)
    graph.set_all_modes("real")
    sample_prior(graph, 1000 + index)
    with torch.no_grad():
        img = render_maps(Evaluator(graph).maps(res=res), graph.normal_convention)
    truth = {nid: dict(graph.params(nid)) for nid in graph.generator_nodes()}
    return Target(img, f"synthetic:{graph_name}:{index}", []), truth, graph


def _relative(source: str) -> str:
    """A photo target's path relative to the repository (records stay comparable across checkouts)."""
    path = Path(source)
    return str(path.relative_to(ROOT)) if path.is_absolute() and path.is_relative_to(ROOT) else source


def run_jobs(args: argparse.Namespace) -> list[dict]:
    """Run every method on every target; one record per (graph, target, method)."""
    preset = get_preset(args.preset)
    backbone = load_backbone("auto")
    records = []
    earlier = {(r["graph"], r["target"]): r["seconds"] for f in args.ours_time_from or ()
               for r in read_records(Path(f)) if r["method"] == "ours"}
    jobs = [(g, i) for g in args.graphs for i in range(args.first_target, args.first_target + args.targets)]
    if args.photos:
        import skimage.data

        for name, graph_name in PHOTOS.items():
            path = Path(args.out) / "photos" / f"{name}.png"
            save_png(path, getattr(skimage.data, name)() / 255.0)
            jobs.append((graph_name, str(path)))
    for graph_name, which in jobs:
        if isinstance(which, int):
            target, truth, _ = synthetic_target(graph_name, which, preset.res)
        else:
            target, truth = load_target(which, preset.res), {}
        ours_seconds = earlier.get((graph_name, _relative(target.source)))
        for method in args.methods:
            t0 = time.perf_counter()
            out = record_dir(Path(args.out), {"graph": graph_name, "target": target.source, "method": method})
            base, changes = VARIANTS.get(method, (method, {}))
            r = run(graph_name, target, preset=dataclasses.replace(preset, **changes),
                    method=base, out_dir=out, resume=args.resume, force=not args.resume, backbone=backbone,
                    progress=False, time_budget=ours_seconds if method == "cmaes" else None)
            seconds = (sum(s.seconds for s in r.stages.values()) if args.resume
                       else time.perf_counter() - t0)
            if method == "ours":
                ours_seconds = seconds
            rec = {"graph": graph_name, "target": _relative(target.source), "method": method, "seconds": seconds,
                   "feature": r.final_loss["feature"], "style": r.final_loss["style"],
                   "initial_feature": r.initial_loss["feature"], "initial_style": r.initial_loss["style"],
                   "ints_exact": ints_exact(r.graph, r.final_params, truth) if truth else None, "backbone": r.backbone,
                   "preset": preset.name, "placement": r.graph.placements_json()}
            records.append(rec)
            print(json.dumps(rec), file=sys.stderr, flush=True)
    return records


def _history(root: Path, record: dict, stages: tuple[str, ...]) -> list[tuple[str, HistoryRecord]]:
    """(stage, record) of the run's `loss_history.csv` rows in `stages`."""
    with (record_dir(root, record) / "loss_history.csv").open() as f:
        return [(h["stage"], HistoryRecord.from_json({k: v for k, v in h.items() if k not in ("method", "stage")}))
                for h in csv.DictReader(f) if h["stage"] in stages]


def _best_so_far(records: list[HistoryRecord]) -> list[HistoryRecord]:
    """CMA-ES's records with their best so far (folders written before the `best` column kept it as the loss)."""
    return [r if r.best is not None else dataclasses.replace(r, best=r.loss) for r in records]


def _never_as_none(seconds: float) -> float | None:
    return None if math.isinf(seconds) else seconds


def cmaes_time_ratio(root: Path, records: list[dict]) -> list[dict]:
    """Per target, both ways round, on the Stage II objective (feature + α·style, real generators):

    when CMA-ES first reached ours' final loss, as a multiple of ours' wall time (None: never,
    within its budget of ours' time); and when ours' real-generator loss (known from its polish on:
    polish and Stage III steps, Stage III's alone where the polish scores at a coarser resolution;
    seconds counted from the start of its run) first reached
    CMA-ES's final loss, as a fraction of CMA-ES's time (None: never).
    """
    out = []
    by_target: dict = {}
    for r in records:
        by_target.setdefault((r["graph"], r["target"]), {})[r["method"]] = r
    for (graph, target), rs in by_target.items():
        if "ours" not in rs or "cmaes" not in rs:
            continue
        preset = get_preset(rs["ours"].get("preset", "fast"))
        alpha = preset.style_weight
        goal = rs["ours"]["feature"] + alpha * rs["ours"]["style"]
        history = _best_so_far([h for _, h in _history(root, rs["cmaes"], ("cmaes",))])
        reached = _never_as_none(time_to_reach(history, goal))
        cmaes_final = history[-1].best if history else None
        ours_real = [HistoryRecord(h.step, h.seconds, h.loss if stage == "polish"
                                   else h.terms["feature"] + alpha * h.terms["style"])
                     for stage, h in _history(root, rs["ours"], ("polish", "stage3")
                                              if preset.polish_res in (None, preset.res) else ("stage3",))]
        ours_real.append(HistoryRecord(len(ours_real), rs["ours"]["seconds"], goal))
        ours_reached = (_never_as_none(time_to_reach(ours_real, cmaes_final, "loss"))
                        if cmaes_final is not None else None)
        out.append({"graph": graph, "target": target, "ours_seconds": rs["ours"]["seconds"],
                    "cmaes_budget": rs["cmaes"]["seconds"], "ours_total": goal, "cmaes_total": cmaes_final,
                    "cmaes_seconds_to_reach_ours": reached,
                    "ratio": reached / rs["ours"]["seconds"] if reached is not None else None,
                    "ours_seconds_to_reach_cmaes": ours_reached,
                    "ours_fraction_of_cmaes_time": (ours_reached / rs["cmaes"]["seconds"]
                                                    if ours_reached is not None else None)})
    return out


def summarize(records: list[dict]) -> dict:
    """Means per method over the synthetic targets, and ours/match ratios (overall and per graph)."""
    methods = list(dict.fromkeys(r["method"] for r in records))
    summary: dict = {}
    for method in methods:
        rs = [r for r in records if r["method"] == method and r["target"].startswith("synthetic")]
        ints = [r["ints_exact"] for r in rs if r["ints_exact"] is not None]
        if rs:
            summary[method] = {"feature": float(np.mean([r["feature"] for r in rs])),
                               "style": float(np.mean([r["style"] for r in rs])),
                               "ints_exact": float(np.mean(ints)) if ints else None,
                               "seconds": float(np.mean([r["seconds"] for r in rs])), "n": len(rs)}
    for ours in ("ours", "ours_paper", "ours_polish", "exact"):
        if ours in summary and "match" in summary:
            summary[f"{ours}_over_match"] = {k: summary[ours][k] / summary["match"][k] for k in ("feature", "style")}
    per_graph = {}
    for g in dict.fromkeys(r["graph"] for r in records):
        row = {}
        for method in methods:
            rs = [r for r in records if r["graph"] == g and r["method"] == method
                  and r["target"].startswith("synthetic")]
            ints = [r["ints_exact"] for r in rs if r["ints_exact"] is not None]
            if rs:
                row[method] = {"feature": float(np.mean([r["feature"] for r in rs])),
                               "style": float(np.mean([r["style"] for r in rs])),
                               "ints_exact": float(np.mean(ints)) if ints else None, "n": len(rs)}
        per_graph[g] = row
    summary["per_graph"] = per_graph
    return summary


def record_dir(root: Path, record: dict) -> Path:
    """The run folder of a record: ROOT/graph/target index (or photo name)/method."""
    source = record["target"]
    which = source.rsplit(":", 1)[-1] if source.startswith("synthetic:") else Path(source).stem
    return root / record["graph"] / which / record["method"]


def write_grid(records: list[dict], root: Path, path: Path) -> None:
    """One row per target: target | initial | each method's final render (64² renders upscaled ×2)."""
    methods = list(dict.fromkeys(r["method"] for r in records))
    rows: dict = {}
    for r in records:
        rows.setdefault((r["graph"], r["target"]), {})[r["method"]] = record_dir(root, r)
    images = []
    for (_graph, _target), outs in rows.items():
        first = outs[methods[0]] / "renders"
        cells = [first / "target.png", first / "initial.png"] + [outs[m] / "renders" / "final.png" for m in methods]
        for cell in cells:
            im = load_image(cell)
            im = im[..., :3] if im.ndim == 3 else im
            images.append(im.repeat(2, 0).repeat(2, 1) if im.shape[0] <= 64 else im)
    save_png(path, grid(images, cols=2 + len(methods)))


def complete_targets(records: list[dict]) -> list[dict]:
    """Only targets that every method finished, so that each mean compares the same targets."""
    methods = set(r["method"] for r in records)
    done: dict = {}
    for r in records:
        done.setdefault((r["graph"], r["target"]), set()).add(r["method"])
    return [r for r in records if done[(r["graph"], r["target"])] == methods]


def read_records(path: Path) -> list[dict]:
    """Records of a finished run's JSON, or of the per-record lines an unfinished run wrote to stderr."""
    text = path.read_text()
    try:
        return json.loads(text)["records"]
    except (json.JSONDecodeError, KeyError, TypeError):
        return [json.loads(line) for line in text.splitlines() if line.startswith('{"graph"')]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graphs", nargs="+", default=list(GRAPHS))
    ap.add_argument("--targets", type=int, default=5)
    ap.add_argument("--first-target", type=int, default=0, help="index of the first synthetic target (default 0)")
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--methods", nargs="+", default=["ours", "match", "cmaes"])
    ap.add_argument("--out", default=str(ROOT / "out" / "recovery"))
    ap.add_argument("--photos", action="store_true")
    ap.add_argument("--resume", action="store_true", help="continue runs from the stages their folders hold")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--merge", nargs="+", metavar="JSON", help="summarise earlier outputs instead of running")
    ap.add_argument("--grid", metavar="PNG", help="write the render grid of every record")
    ap.add_argument("--ours-time-from", nargs="+", metavar="JSON",
                    help="earlier outputs whose `ours` wall time per target is cmaes's budget (ours not rerun)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    warnings.simplefilter("ignore", UserWarning)
    if args.merge:
        records = [r for f in args.merge for r in read_records(Path(f))]
    else:
        records = run_jobs(args)
    records = complete_targets(records)
    if args.grid:
        write_grid(records, Path(args.out), Path(args.grid))
    presets = sorted({r.get("preset", args.preset) for r in records})
    summary = summarize(records)
    ratios = cmaes_time_ratio(Path(args.out), records)
    fractions = [r["ours_fraction_of_cmaes_time"] for r in ratios if r["ours_fraction_of_cmaes_time"] is not None]
    if ratios:
        summary["cmaes_vs_ours"] = {
            "targets": len(ratios),
            "ours_better_at_equal_time": sum(r["ours_total"] < r["cmaes_total"] for r in ratios),
            "cmaes_reached_ours": sum(r["ratio"] is not None for r in ratios),
            "ours_reached_cmaes": len(fractions),
            "median_ours_fraction_of_cmaes_time": float(np.median(fractions)) if fractions else None,
            "per_target": ratios}
    print(json.dumps({"preset": ",".join(presets), "records": records, "summary": summary}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
