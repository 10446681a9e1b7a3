"""The shipped proxies at a glance: one row per model card in diffproxy/models/ (markdown, or JSON).

    python benchmarks/model_cards.py [--json]

Figures come from the cards: training (steps, images, wall time, device) and, where `diffproxy
proxy-eval NAME --export` has been run, its held-out fidelity (n samples) and inversion results;
otherwise the trainer's last held-out evaluation (64 samples).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

MODELS = Path(__file__).resolve().parent.parent / "diffproxy" / "models"


def row(card: dict) -> dict:
    evaluation = card.get("evaluation") or {}
    fidelity = evaluation.get("fidelity") or card.get("fidelity") or {}
    inversion = evaluation.get("inversion") or {}
    return {"generator": card["generator"], "preset": card.get("preset"), "steps": card.get("steps"),
            "images": card.get("samples_seen"), "wall_s": card.get("wall_time_s"), "device": card.get("device"),
            "count_pairs": card.get("network", {}).get("count_pairs"),
            "l1": fidelity.get("l1"), "ssim": fidelity.get("ssim"), "iou": fidelity.get("iou"),
            "n": fidelity.get("n"), "discrete_exact": inversion.get("discrete_exact_share"),
            "all_discrete_exact": inversion.get("all_discrete_exact_share"),
            "continuous_error": inversion.get("continuous_mean_abs_error"), "inversion_n": inversion.get("n"),
            "size_mb": round((MODELS / f"{card['generator']}.safetensors").stat().st_size / 2 ** 20, 2)}


def fmt(v, digits: int = 3) -> str:
    if v is None:
        return "–"
    return f"{v:.{digits}f}" if isinstance(v, float) else f"{v:,}" if isinstance(v, int) else str(v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows = [row(json.loads(p.read_text())) for p in sorted(MODELS.glob("*.json"))]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print("| proxy | images seen | held-out L1 | SSIM | IoU | n | inversion: discrete exact | all exact | "
          "continuous |Δθ| | MB |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['generator']} | {fmt(r['images'])} | {fmt(r['l1'])} | {fmt(r['ssim'])} | {fmt(r['iou'])} | "
              f"{fmt(r['n'])} | {fmt(r['discrete_exact'])} | {fmt(r['all_discrete_exact'])} | "
              f"{fmt(r['continuous_error'])} | {r['size_mb']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
