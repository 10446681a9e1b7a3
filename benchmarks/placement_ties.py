"""Where the placement rescan's choice leads: run a method on one recovery target, then finish the
run once from every rescanned placement (the rest of its stages from that placement's scanned
result) and print, per placement, its scan loss, its loss at the preset's resolution, and the final
feature / style / integers exact. Prints JSON.

    python benchmarks/placement_ties.py --graph paving_stones [--target 0] [--preset quick]
                                        [--method ours] [--out out/placement_ties] [--start sample]
                                        [--placements 0/1 90/1]

`--start sample` finishes each placement from its best prior sample (the init search's θ_g under
it) instead of its scanned result; `--placements` finishes only those (rotate/repeat). The first
run is the method's own either way. Every run has the carry off (`hybrid_carry_margin` 0, whatever
the method): with it on, a finish would also finish the other near-tied starts and keep the lowest,
so it would not say where its own placement leads.

Why: two placements that draw nearly the same pattern (a square tiling turned by 90°) come out of
the rescan within a fraction of a percent of each other, and which one the run keeps decides what
the later stages can reach. This says whether the full-resolution score or only finishing both
tells them apart (docs/RESULTS.md). Each finish resumes a copy of the first run's folder after
its init search's scans (their saved results: `methods.RESCAN_STATE`), so it costs the rest of
the run, not the rescan again.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
import time
import warnings
from pathlib import Path
from typing import get_args

import torch

from diffproxy.judge import ints_exact
from diffproxy.optimize import get_preset, run
from diffproxy.optimize.init_search import ScannedPlacement, StartKind
from diffproxy.optimize.methods import CARRY_STATE, RESCAN_STATE
from diffproxy.perceptual import load_backbone

sys.path.insert(0, str(Path(__file__).resolve().parent))
from recovery import VARIANTS, synthetic_target  # noqa: E402


def forced_copy(base: Path, dest: Path, keep: dict, start: StartKind) -> None:
    """A copy of the run folder `base` that resumes after Stage I with the rescan's saved results,
    every placement but `keep` made unchoosable and `keep`'s result replaced by its `start`
    (`ScannedPlacement.start_params`), which the resumed rescan then puts in the graph."""
    shutil.copytree(base, dest)
    (dest / ".diffproxy.lock").unlink(missing_ok=True)
    state = json.loads((dest / "run.json").read_text())
    state["completed"] = [s for s in state["completed"] if s["stage"] == "stage1"]
    state.pop(CARRY_STATE, None)

    def forced(r: ScannedPlacement) -> ScannedPlacement:
        if r.placement.to_json() != {k: keep[k] for k in ("rotate", "repeat")}:
            return dataclasses.replace(r, full_loss=math.inf)
        return dataclasses.replace(r, params=r.start_params(start))
    state[RESCAN_STATE] = [forced(ScannedPlacement.from_json(r)).to_json() for r in state[RESCAN_STATE]]
    (dest / "run.json").write_text(json.dumps(state, indent=2))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graph", required=True)
    ap.add_argument("--target", type=int, default=0)
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--method", default="ours")
    ap.add_argument("--out", default="out/placement_ties")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--start", choices=get_args(StartKind), default="scanned")
    ap.add_argument("--placements", nargs="+", metavar="ROTATE/REPEAT")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    warnings.simplefilter("ignore", UserWarning)
    base_method, changes = VARIANTS.get(args.method, (args.method, {}))
    preset = dataclasses.replace(get_preset(args.preset), **{**changes, "hybrid_carry_margin": 0.0})
    target, truth, _ = synthetic_target(args.graph, args.target, preset.res)
    backbone = load_backbone("auto")
    root = Path(args.out) / args.graph / str(args.target)
    kw = dict(preset=preset, method=base_method, backbone=backbone, progress=False)

    def record(r, seconds: float) -> dict:
        return {"feature": r.final_loss["feature"], "style": r.final_loss["style"],
                "ints_exact": ints_exact(r.graph, r.final_params, truth), "seconds": seconds,
                "placement": r.graph.placements_json(),
                "stages": {k: s.best_loss for k, s in r.stages.items()}}

    t0 = time.perf_counter()
    base = root / "run"
    if (base / "run.json").exists():
        first = run(args.graph, target, out_dir=base, resume=True, **kw)
    else:
        first = run(args.graph, target, out_dir=base, force=True, **kw)
    out = {"graph": args.graph, "target": target.source, "method": args.method, "preset": preset.name,
           "initial_feature": first.initial_loss["feature"], "initial_style": first.initial_loss["style"],
           "run": record(first, time.perf_counter() - t0), "rescanned": first.stages["init_search"].rescanned,
           "finished_from": []}
    print(json.dumps(out["run"]), file=sys.stderr, flush=True)
    chosen = {tuple(map(int, p.split("/"))) for p in args.placements} if args.placements else None
    for scanned in out["rescanned"] or []:
        if chosen is not None and (scanned["rotate"], scanned["repeat"]) not in chosen:
            continue
        name = f"rotate{scanned['rotate']}_repeat{scanned['repeat']}" + ("_sample" if args.start == "sample" else "")
        dest = root / name
        shutil.rmtree(dest, ignore_errors=True)
        forced_copy(root / "run", dest, scanned, args.start)
        t0 = time.perf_counter()
        r = run(args.graph, target, out_dir=dest, resume=True, **kw)
        out["finished_from"].append({**scanned, **record(r, time.perf_counter() - t0)})
        print(json.dumps(out["finished_from"][-1]), file=sys.stderr, flush=True)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
