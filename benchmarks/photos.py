"""The photo benchmark: every method on real photos and photo-like targets, scored by judges the
optimiser never sees (diffproxy/judge.py). Prints JSON (one record per target × method, and a summary).

    python benchmarks/photos.py [--targets photo:brick photolike:red_brick:plain ...] [--preset quick]
                                [--methods ours ours_paper match grid cmaes] [--colour-weight 0.5]
                                [--step-scale 0.5] [--out out/photos] [--json benchmarks/results/photos.json]
                                [--sheet docs/images/photos.png] [--threads 1]
    python benchmarks/photos.py --merge out/photos/records.jsonl [--keep ours match …] --json … --sheet …
    python benchmarks/photos.py --rescore out/photos [--json …] [--sheet …]

Targets (24, fixed seeds; `--list` prints them): the CC0 photos available offline (the bundled brick
photo, which is scikit-image's `brick`, and scikit-image's `gravel` and `grass`), and for every
example graph three photo-like ones (diffproxy/photolike.py): its artist prior sampled (seed 2000 + k),
rendered off-model (a light beside the camera, ambient light, tilt and 3–15° rotation, vignetting,
noise, JPEG, gamma; `PhotoLook.random`), once as is (`plain`), once turned by 90° (`rot90`) and
once with the pattern at twice or half its scale (`scale2` / `scale0.5`, alternating by graph).

Each target is made at `--judge-res` (default 128²) and area-averaged to the preset's resolution
for the optimiser; the judges compare the optimised graph rendered at `--judge-res` with it:
`colour_de` / `colour_std_de` (CIE76 ΔE of the Lab means / standard deviations), `spectrum`
(radially averaged log power spectra, decades), `judge` (Gram distance under the held-out random
VGG), `structure` (log power spectra in half-octave radius × angle cells, decades: the judge that
ordered `benchmarks/judge_validation.py`'s known pairs best; records from before it lack the field
and summarise as null) and, for photo-like targets, `ints_exact`; lower is better except
`ints_exact`. Each run saves the target and every final render at the judge's resolution
(`OUT/<target>/target.png`, `OUT/<target>/<column>/judge_render.png`); `--rescore OUT` recomputes
every image judge from those files (16-bit; runs before that saved 8-bit, so their figures move in
the third digit; `ints_exact` is carried over from the record, not recomputed) and prints the
records and summary, so a new judge needs no rerun. `feature`,
`style`, `colour` are the optimiser's own loss terms at the end, for comparison; `placement` each
generator node's placement (quarter turn, repeat) at the end.

Records go to OUT/records.jsonl as they finish; a rerun skips the (target, method, colour weight)
records already there (resumable). `cmaes` gets the wall time `ours` took on the same target at the
same colour weight. `--step-scale` multiplies every stage's step count and the init search's
sample count and `--override` replaces preset fields (a reduced but real run when the CPU is
short); both are recorded in each record.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from diffproxy.render import render_maps
from diffproxy.graph import Evaluator, Graph, load_graph, resolve_graph_path
from diffproxy.images import grid, load_image, save_png
from diffproxy.judge import HeldOutJudge, colour_delta_e, ints_exact, polar_spectrum_distance, spectrum_distance
from diffproxy.optimize import get_preset, run
from diffproxy.optimize.presets import OptimizePreset
from diffproxy.optimize.target import Target, load_target
from diffproxy.perceptual import load_backbone
from diffproxy.photolike import PhotoLook, photolike_render, sample_prior

ROOT = Path(__file__).resolve().parent.parent
ASSET_BRICK = ROOT / "diffproxy" / "assets" / "brick_photo.png"
# Which graph each CC0 photo is optimised with.
PHOTO_GRAPHS = {"brick": "red_brick", "gravel": "paving_stones", "grass": "flagstones"}
GRAPH_NAMES = ("red_brick", "paving_stones", "ceramic_tiles", "wood_planks", "scratched_metal", "cobblestone_arcs",
               "flagstones")
LOOKS = ("plain", "rot90", "scale")
# Benchmark names for a method run with preset changes: `ours_paper` is the paper's three stages alone;
# `ours_supersample2` and `match_supersample2` render 2× finer and area-average (preset field `supersample`);
# `ours_polish_hold` holds the nodes a noise source feeds in Stage II (`hold_noise_in_proxy_stages`);
# `ours_polish_prior0.2` pulls them towards the graph's values in every gradient stage (`noise_prior_weight`);
# `ours_polish_rescan2` / `_rescan4` confirm the leading two / four placements by their count scans
# (`placement_rescan`), `exact_rescan2` two of the hybrid's (`hybrid_placement_rescan`); `_rescan4_prior0.2` /
# `_rescan4_prior0.05` both (the rescan of four with the prior at that weight).
VARIANTS = {"ours_paper": ("ours", {"polish_radius": 0}), "ours_supersample2": ("ours", {"supersample": 2}),
            "match_supersample2": ("match", {"supersample": 2}),
            "ours_polish_hold": ("ours_polish", {"hold_noise_in_proxy_stages": True}),
            "ours_polish_prior0.2": ("ours_polish", {"noise_prior_weight": 0.2}),
            "ours_polish_rescan2": ("ours_polish", {"placement_rescan": 2}),
            "ours_polish_rescan4": ("ours_polish", {"placement_rescan": 4}),
            "ours_polish_rescan2_prior0.2": ("ours_polish", {"placement_rescan": 2, "noise_prior_weight": 0.2}),
            "ours_polish_rescan4_prior0.2": ("ours_polish", {"placement_rescan": 4, "noise_prior_weight": 0.2}),
            "ours_polish_rescan4_prior0.05": ("ours_polish", {"placement_rescan": 4, "noise_prior_weight": 0.05}),
            "exact_rescan2": ("exact", {"hybrid_placement_rescan": 2})}
METRICS = ("colour_de", "colour_std_de", "spectrum", "judge", "structure")


def graph_path(name: str) -> Path:
    """Where the bundled example graph `name` lives."""
    return resolve_graph_path(name)


def target_names() -> list[str]:
    names = [f"photo:{p}" for p in PHOTO_GRAPHS]
    return names + [f"photolike:{g}:{look}" for g in GRAPH_NAMES for look in LOOKS]


@dataclasses.dataclass
class BenchTarget:
    """A target at the judge's resolution, the graph it is optimised with, and its ground truth."""

    name: str
    graph: str
    image: torch.Tensor                 # [1, 3, judge_res, judge_res]
    truth: dict | None = None           # generator parameters of a photo-like target
    look: dict | None = None
    prior_seed: int | None = None       # the artist-prior seed of a photo-like target's parameters


def prior_seed(graph_name: str) -> int:
    """The artist-prior seed of the example graph's photo-like targets (one sample per graph, every look)."""
    return 2000 + GRAPH_NAMES.index(graph_name)


def _photo(name: str, folder: Path) -> Path:
    if name == "brick":
        return ASSET_BRICK          # the bundled demo photo is scikit-image's brick
    import skimage.data

    path = folder / f"{name}.png"
    if not path.exists():
        save_png(path, getattr(skimage.data, name)() / 255.0)
    return path


def make_target(name: str, res: int, folder: Path) -> BenchTarget:
    """The benchmark target called `name` (see `target_names`) at `res`²."""
    kind, *rest = name.split(":")
    if kind == "photo":
        return BenchTarget(name, PHOTO_GRAPHS[rest[0]], load_target(_photo(rest[0], folder), res).image)
    graph_name, look_name = rest
    k = GRAPH_NAMES.index(graph_name)
    graph = load_graph(graph_path(graph_name))
    graph.set_all_modes("real")
    seed = prior_seed(graph_name)
    sample_prior(graph, seed)
    rot90 = 1 if look_name == "rot90" else 0
    scale = (2 if k % 2 == 0 else 0.5) if look_name == "scale" else 1
    look = PhotoLook.random(3000 + 10 * k + LOOKS.index(look_name), rot90=rot90, pattern_scale=scale)
    image = photolike_render(graph, res, look, seed=4000 + k)
    truth = {nid: dict(graph.params(nid)) for nid in graph.generator_nodes()}
    return BenchTarget(name, graph_name, image, truth, look.to_json(), seed)


def scaled_preset(preset: OptimizePreset, step_scale: float, overrides: dict) -> OptimizePreset:
    """The preset with every stage's steps and the init search's samples times `step_scale`, then
    the fields in `overrides` (lists become tuples) replaced."""
    scaled = {k: max(1, round(getattr(preset, k) * step_scale))
              for k in ("stage1_steps", "stage2_steps", "stage3_steps", "init_samples")}
    known = {f.name for f in dataclasses.fields(preset)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise SystemExit(f"error: --override names unknown preset field(s) {', '.join(unknown)}")
    fixed = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    return dataclasses.replace(preset, **{**scaled, **fixed})


def parse_overrides(items: list[str]) -> dict:
    """FIELD=JSON pairs, e.g. polish_joint=[1024] polish_restart=false."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"error: --override '{item}' is not FIELD=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            raise SystemExit(f"error: --override '{item}': VALUE must be JSON (a number, true/false, [1, 2])") from None
    return out


def final_render(graph: Graph, res: int) -> torch.Tensor:
    graph = graph.copy()
    graph.set_all_modes("real")
    with torch.no_grad():
        return render_maps(Evaluator(graph).maps(res=res), graph.normal_convention).clamp(0, 1)


def judge_record(judge: HeldOutJudge, render: torch.Tensor, target: torch.Tensor) -> dict[str, float]:
    de, std_de = colour_delta_e(render, target)
    return {"colour_de": float(de[0]), "colour_std_de": float(std_de[0]),
            "spectrum": float(spectrum_distance(render, target)[0]), "judge": float(judge(render, target)[0]),
            "structure": float(polar_spectrum_distance(render, target)[0])}


def label(method: str, colour_weight: float) -> str:
    """A record's column name: the method, with its colour weight when there is one."""
    return method if colour_weight == 0 else f"{method}+colour{colour_weight:g}"


def slug(text: str) -> str:
    return text.replace(":", "_").replace("+", "_")


def _png(img: torch.Tensor) -> np.ndarray:
    return img[0].permute(1, 2, 0).cpu().numpy()


def run_jobs(args: argparse.Namespace) -> list[dict]:
    """Run every method on every target; one record per (target, method), appended to records.jsonl."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "records.jsonl"
    records = read_records(log) if log.exists() else []
    done = {(r["target"], r["method"]) for r in records}
    overrides = parse_overrides(args.override)
    preset = scaled_preset(dataclasses.replace(get_preset(args.preset), colour_weight=args.colour_weight),
                           args.step_scale, overrides)
    backbone = load_backbone("auto")
    judge = HeldOutJudge()
    for name in args.targets:
        target = make_target(name, args.judge_res, out / "photos")
        small = F.interpolate(target.image, size=(preset.res, preset.res), mode="area")
        save_png(out / slug(name) / "target.png", _png(target.image), bits=16)
        for method in args.methods:
            column = label(method, args.colour_weight)
            if (name, column) in done:
                continue
            ours_seconds = _ours_seconds(records + (read_records(log) if log.exists() else []), name,
                                         args.colour_weight)
            if method == "cmaes" and ours_seconds is None:
                print(f"notice: {name}: no ours record at colour weight {args.colour_weight:g} yet, so no "
                      f"equal-time budget: cmaes skipped (rerun to fill it in)", file=sys.stderr, flush=True)
                continue
            base, changes = VARIANTS.get(method, (method, {}))
            t0 = time.perf_counter()
            r = run(graph_path(target.graph), Target(small, name, []), preset=dataclasses.replace(preset, **changes),
                    method=base, out_dir=out / slug(name) / slug(column), force=True, backbone=backbone,
                    progress=False, time_budget=ours_seconds if method == "cmaes" else None)
            seconds = time.perf_counter() - t0
            render = final_render(r.graph, args.judge_res)
            save_png(out / slug(name) / slug(column) / "judge_render.png", _png(render), bits=16)
            rec = {"target": name, "graph": target.graph, "method": column, "base_method": method,
                   "colour_weight": args.colour_weight, **judge_record(judge, render, target.image),
                   "seconds": seconds, "feature": r.final_loss["feature"], "style": r.final_loss["style"],
                   "colour": r.final_loss["colour"],
                   "ints_exact": ints_exact(r.graph, r.final_params, target.truth) if target.truth else None,
                   "placement": r.graph.placements_json(),
                   "preset": preset.name, "step_scale": args.step_scale, "overrides": overrides,
                   "judge_res": args.judge_res,
                   "backbone": r.backbone, "judge_backbone": judge.name}
            records.append(rec)
            with log.open("a") as f:
                f.write(json.dumps(rec) + "\n")
            print(json.dumps(rec), file=sys.stderr, flush=True)
    return records


def rescore(folder: Path, judge: HeldOutJudge) -> list[dict]:
    """The records of a run folder with every image judge recomputed from the renders it saved
    (`target.png` and each column's `judge_render.png`: 16-bit, or 8-bit in runs before that), so a
    new judge needs no rerun; each rescored record says so (`judged_from`: "png"). `ints_exact`
    compares parameters, not images: it is carried over from the record, not recomputed."""
    log = folder / "records.jsonl"
    if not log.exists():
        raise SystemExit(f"error: --rescore: {log} not found (a photos.py run folder has one)")
    records = []
    for r in read_records(log):
        paths = [folder / slug(r["target"]) / "target.png", folder / slug(r["target"]) / slug(r["method"]) / "judge_render.png"]
        missing = [str(p) for p in paths if not p.exists()]
        if missing:
            raise SystemExit(f"error: --rescore: {r['target']} / {r['method']}: {missing[0]} not found")
        target, render = (torch.from_numpy(load_image(p, "RGB")).permute(2, 0, 1)[None] for p in paths)
        if target.shape != render.shape:
            raise SystemExit(f"error: --rescore: {r['target']} / {r['method']}: the render is "
                             f"{tuple(render.shape[-2:])}, the target {tuple(target.shape[-2:])}")
        records.append({**r, **judge_record(judge, render, target), "judged_from": "png",
                        "judge_backbone": judge.name})
    return records


def _ours_seconds(records: list[dict], target: str, colour_weight: float) -> float | None:
    """The wall time of `ours` on `target` at `colour_weight` (another process may have written it)."""
    return next((r["seconds"] for r in records if r["target"] == target
                 and r["method"] == label("ours", colour_weight)), None)


def read_records(path: Path) -> list[dict]:
    """Records of a finished run's JSON, or of a run folder's records.jsonl (one record a line)."""
    text = path.read_text()
    try:
        return json.loads(text)["records"]
    except (json.JSONDecodeError, KeyError, TypeError):
        return [json.loads(line) for line in text.splitlines() if line.strip()]


def complete_targets(records: list[dict]) -> list[dict]:
    """Only targets that every method finished, so that each mean compares the same targets."""
    methods = {r["method"] for r in records}
    done: dict = {}
    for r in records:
        done.setdefault(r["target"], set()).add(r["method"])
    return [r for r in records if done[r["target"]] == methods]


def summaries(records: list[dict]) -> dict:
    """`all_targets`: the methods run on every target, over all of them; `photos`: the methods run on
    every real photo, over the photos. A method run on fewer targets is in the records only."""
    def covering(rs: list[dict]) -> list[dict]:
        targets = {r["target"] for r in rs}
        everywhere = {m for m in {r["method"] for r in rs} if {r["target"] for r in rs if r["method"] == m} == targets}
        return [r for r in rs if r["method"] in everywhere]

    core = covering(records)
    photos = covering([r for r in records if _kind(r["target"]) == "photo"])
    return {"all_targets": summarize(core) if core else {}, "photos": summarize(photos) if photos else {}}


def _kind(target: str) -> str:
    """photo, plain, rot90 or scale."""
    return "photo" if target.startswith("photo:") else target.rsplit(":", 1)[-1]


def _mean(records: list[dict], metric: str) -> float | None:
    """The metric's mean over the records, or None where one lacks it (a record from before that judge)."""
    return float(np.mean([r[metric] for r in records])) if all(metric in r for r in records) else None


def summarize(records: list[dict]) -> dict:
    """Means per method (overall and per target kind), and per metric how often each method beats match."""
    methods = list(dict.fromkeys(r["method"] for r in records))
    by = {(r["target"], r["method"]): r for r in records}
    targets = list(dict.fromkeys(r["target"] for r in records))
    summary: dict = {"targets": len(targets)}
    for method in methods:
        rs = [r for r in records if r["method"] == method]
        ints = [r["ints_exact"] for r in rs if r["ints_exact"] is not None and _kind(r["target"]) == "plain"]
        row = {m: _mean(rs, m) for m in METRICS + ("feature", "style", "seconds")}
        row["colour_de_max"] = float(max(r["colour_de"] for r in rs))
        row["colour_de_le_5"] = sum(r["colour_de"] <= 5 for r in rs) / len(rs)
        row["ints_exact_plain"] = float(np.mean(ints)) if ints else None
        row["per_kind"] = {k: {m: _mean([r for r in rs if _kind(r["target"]) == k], m) for m in METRICS}
                           for k in dict.fromkeys(_kind(r["target"]) for r in rs)}
        rival = label("match", rs[0]["colour_weight"])
        rival = rival if rival in methods else "match"
        pairs = [(by[(t, method)], by[(t, rival)]) for t in targets if (t, method) in by and (t, rival) in by]
        if rs[0]["base_method"] != "match" and pairs:
            wins = {m: sum(a[m] < b[m] for a, b in pairs) / len(pairs) if all(m in a and m in b for a, b in pairs)
                    else None for m in METRICS}
            wins["all_three"] = sum(all(a[m] < b[m] for m in ("colour_de", "spectrum", "judge"))
                                    for a, b in pairs) / len(pairs)
            row[f"beats_{rival}"] = wins
        summary[method] = row
    return summary


def write_sheet(records: list[dict], root: Path, path: Path, cell: int) -> None:
    """One row per target: target | each method's final render at the judge's resolution, `cell` px
    (grey where a method was not run on that target)."""
    from PIL import Image

    methods = list(dict.fromkeys(r["method"] for r in records))
    targets = list(dict.fromkeys(r["target"] for r in records))

    def small(p: Path) -> np.ndarray:
        im = Image.fromarray((load_image(p) * 255 + 0.5).astype(np.uint8)).resize((cell, cell), Image.LANCZOS)
        return np.asarray(im, dtype=np.float32) / 255.0

    have = {(r["target"], r["method"]) for r in records}
    blank = np.full((cell, cell, 3), 0.5, np.float32)
    cells = []
    for t in targets:
        cells.append(small(root / slug(t) / "target.png"))
        cells += [small(root / slug(t) / slug(m) / "judge_render.png") if (t, m) in have else blank for m in methods]
    save_png(path, grid(cells, cols=1 + len(methods)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", nargs="+", help="default: every target (see --list)")
    ap.add_argument("--list", action="store_true", help="print the target names and exit")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--methods", nargs="+", default=["ours", "ours_paper", "match", "grid", "cmaes"])
    ap.add_argument("--colour-weight", type=float, default=None, help="γ of the colour term (default: the preset's)")
    ap.add_argument("--step-scale", type=float, default=1.0)
    ap.add_argument("--override", nargs="+", default=[], metavar="FIELD=JSON",
                    help="preset fields to replace after --step-scale, e.g. polish_joint=[1024] polish_sweeps=1")
    ap.add_argument("--judge-res", type=int, default=128)
    ap.add_argument("--out", default=str(ROOT / "out" / "photos"))
    ap.add_argument("--json", metavar="PATH", help="also write the JSON output here")
    ap.add_argument("--sheet", metavar="PNG", help="write the contact sheet (target | each method)")
    ap.add_argument("--sheet-cell", type=int, default=64)
    ap.add_argument("--merge", nargs="+", metavar="FILE", help="summarise earlier records (records.jsonl or JSON "
                    "outputs) instead of running; the sheet reads their renders from --out")
    ap.add_argument("--rescore", metavar="RUN_DIR", help="recompute every judge from a run folder's saved renders "
                    "(its records.jsonl is left as it is; the sheet reads the renders from RUN_DIR)")
    ap.add_argument("--keep", nargs="+", metavar="COLUMN", help="with --merge: only these columns (e.g. ours "
                    "ours+colour0.5 match), in this order, over the targets that all of them finished")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    if args.list:
        print("\n".join(target_names()))
        return 0
    if args.rescore and (args.keep or args.targets):
        print("error: --rescore recomputes every record of RUN_DIR: it takes no --keep or --targets (summarise "
              "a subset with --merge on its --json output)", file=sys.stderr)
        return 2
    args.targets = args.targets or target_names()
    unknown = sorted(set(args.targets) - set(target_names()))
    if unknown:
        print(f"error: unknown target(s) {', '.join(unknown)} (see --list)", file=sys.stderr)
        return 2
    if args.colour_weight is None:
        args.colour_weight = get_preset(args.preset).colour_weight
    torch.set_num_threads(args.threads)
    warnings.simplefilter("ignore", UserWarning)
    if args.rescore:
        records = rescore(Path(args.rescore), HeldOutJudge())
        args.out = args.rescore
    elif args.merge:
        records = [r for f in args.merge for r in read_records(Path(f))]
        if args.keep:
            records = complete_targets([r for r in records if r["method"] in args.keep])
            records.sort(key=lambda r: args.keep.index(r["method"]))     # stable: targets stay in run order
    else:
        records = run_jobs(args)
    if args.sheet and records:
        write_sheet(records, Path(args.out), Path(args.sheet), args.sheet_cell)
    text = json.dumps({"records": records, "summary": summaries(records)}, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
