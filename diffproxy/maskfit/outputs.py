"""What a fit leaves in its folder: parameters, fitted masks, target, overlay, history and report.

`params.json` holds raw units (`SPACE.validate` loads it); `mask.png` is the real mask at the
target's (working) resolution and `mask_2x.png` at twice that; `history.csv` has one row per real
evaluation or proxy step; `fit.json` the summary; `report.html` shows it all.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..generators.base import MAX_RES
from ..images import atomic_write_bytes, save_png
from ..perceptual import fallback_note, is_fallback
from ..report import Figure, Report, Table, plot_curves, write_report
from ..search import HistoryRecord

if TYPE_CHECKING:
    from .problem import MaskProblem
    from .run import FitResult

HISTORY_FIELDS = ("step", "seconds", "phase", "kind", "loss", "best", "iou", "coverage_error")
BOTH, TARGET_ONLY, FIT_ONLY = (1.0, 1.0, 1.0), (0.95, 0.25, 0.25), (0.25, 0.55, 1.0)


def overlay(target: np.ndarray, fitted: np.ndarray) -> np.ndarray:
    """RGB comparison of two masks: white where both are foreground, red target only, blue fit only."""
    t, f = target > 0.5, fitted > 0.5
    out = np.zeros(t.shape + (3,), np.float32)
    out[t & f], out[t & ~f], out[~t & f] = BOTH, TARGET_ONLY, FIT_ONLY
    return out


def _history_csv(history: list[HistoryRecord]) -> bytes:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=HISTORY_FIELDS, extrasaction="ignore")
    writer.writeheader()
    rows = (r.to_json() for r in history)
    writer.writerows({k: ("" if r.get(k) is None else r[k]) for k in HISTORY_FIELDS} for r in rows)
    return buf.getvalue().encode()


def write_outputs(result: "FitResult", problem: "MaskProblem") -> None:
    out = Path(result.out_dir)
    params = problem.space.validate(result.params)
    atomic_write_bytes(out / "params.json", (json.dumps(params, indent=2) + "\n").encode())
    save_png(out / "mask.png", result.fitted)
    save_png(out / "mask_2x.png", problem.render([params], min(2 * result.res, MAX_RES))[0])
    save_png(out / "target.png", result.target)
    save_png(out / "overlay.png", overlay(result.target, result.fitted))
    atomic_write_bytes(out / "history.csv", _history_csv(result.history))
    summary = result.to_json() | {"generator": problem.generator.name, "time_budget": problem.budget,
                                  "source": problem.target.source}
    atomic_write_bytes(out / "fit.json", (json.dumps(summary, indent=2) + "\n").encode())
    real = [(r.seconds, r.best) for r in result.history if r.kind == "real"]
    proxied = [(r.seconds, r.loss) for r in result.history if r.kind == "proxy"]
    positive = all(y > 0 for _, y in real + proxied)
    plot_curves(out / "loss_curve.png", {"real, best so far": real, "proxy (its resolution)": proxied},
                xlabel="seconds", ylabel="loss", logy=positive)
    write_report(out / "report.html", _report(result, problem, summary))


def _report(result: "FitResult", problem: "MaskProblem", summary: dict) -> Report:
    rows = [(s.name, result.params[s.name], "fixed" if s.is_fixed else f"[{s.artist_low:g}, {s.artist_high:g}]")
            for s in problem.space]
    keys = ("method", "status", "stopped", "backbone", "generator", "loss", "iou", "coverage_error", "seconds",
            "time_budget", "evaluations", "res", "render_seed", "source")
    return Report(
        title=f"diffproxy fit-mask: {problem.target.source} ({result.method})",
        summary={k: summary[k] for k in keys},
        figure_rows=[("Masks", [Figure("target.png", "target"), Figure("mask.png", "fitted (real generator)"),
                                Figure("overlay.png", "white both, red target only, blue fit only")]),
                     ("Fitted at 2×", [Figure("mask_2x.png", f"{min(2 * result.res, MAX_RES)}²", wide=True)]),
                     ("Loss", [Figure("loss_curve.png", "loss against time", wide=True)])],
        tables=[Table("Fitted parameters (raw units)", ("parameter", "value", "artist range"), rows)],
        notes=result.notices,
        links=[("parameters (JSON)", "params.json"), ("fit summary (JSON)", "fit.json"), ("history (CSV)", "history.csv")],
        warning=fallback_note(result.backbone) if is_fallback(result.backbone) else None,
    )
