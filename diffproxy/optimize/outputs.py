"""Everything a finished (or interrupted) run leaves in its folder, and its HTML report."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from ..export import EXPORT_FILES, export_material
from ..graph import Graph, save_graph
from ..images import atomic_write_bytes, ensure_writable_dir, save_png, tile
from ..output_folder import OutputFolder
from ..perceptual import fallback_note, is_fallback
from ..render import NormalConvention
from ..report import Figure, GroupedTable, Report, Table, plot_curves, write_report

if TYPE_CHECKING:
    from .problem import Problem
    from .run import OptimizeResult
    from .target import Target

#: A finished run's summary in its folder (`OptimizeResult.to_json`), written last.
RESULT_FILE = "result.json"

STAGE_TITLES = {"initial": "initial", "stage1": "after Stage I", "init_search": "after init search",
                "stage2": "after Stage II (proxies)", "polish": "after the polish (real generators)",
                "stage3": "after Stage III (final)", "match": "MATch (final)",
                "cmaes": "CMA-ES (final)", "grid": "grid search"}


def read_result(folder: Path) -> dict[str, Any] | None:
    """The summary a run left in `folder`, or None when it has none (not finished) or it cannot be read."""
    try:
        return json.loads((folder / RESULT_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _image(t: torch.Tensor):
    return t[0].permute(1, 2, 0).clamp(0, 1).numpy()


def _history_rows(result: "OptimizeResult") -> list[dict[str, Any]]:
    rows, offset = [], 0.0
    for stage, s in result.stages.items():
        for h in s.history:
            rows.append({"method": result.method, "stage": stage, "step": h.step, "seconds": offset + h.seconds,
                         "total": h.loss, **{k: h.terms.get(k, "") for k in ("feature", "style", "colour")},
                         "best": "" if h.best is None else h.best})
        offset += s.seconds
    return rows


def write_outputs(result: "OptimizeResult", problem: "Problem", target: "Target", initial: Graph,
                  renders: dict[str, torch.Tensor], normal_convention: NormalConvention, folder: OutputFolder) -> None:
    """Write the run's outputs into its (open) output folder, each file recorded as the project's."""
    out = Path(result.out_dir)
    save_graph(result.graph, out / "graph.json")
    save_graph(initial, out / "initial_graph.json")
    material = ensure_writable_dir(out / "material")   # created here, so recorded as the project's
    folder.check_free(f"material/{name}" for name in EXPORT_FILES)
    folder.record(export_material(result.graph, material, res=problem.preset.res, tile_count=2, mode="real",
                                  device=problem.device, normal_convention=normal_convention).values())
    save_png(out / "renders" / "target.png", _image(target.image.cpu()))
    with torch.no_grad():
        final = problem.render().cpu()
    figures = [Figure("renders/target.png", "target")]
    for name, img in {**renders, "final": final}.items():
        save_png(out / "renders" / f"{name}.png", _image(img))
        figures.append(Figure(f"renders/{name}.png", STAGE_TITLES.get(name, name)))
    save_png(out / "renders" / "final_tiled.png", tile(_image(final), 2))

    rows = _history_rows(result)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=["method", "stage", "step", "seconds", "total", "feature", "style",
                                             "colour", "best"])
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_bytes(out / "loss_history.csv", buf.getvalue().encode())
    curves = {stage: [(r["seconds"], r["best"] if r["best"] != "" else r["total"]) for r in rows
                      if r["stage"] == stage and r["total"]]
              for stage in result.stages}
    plot_curves(out / "loss_curves.png", {k: v for k, v in curves.items() if v}, xlabel="seconds",
                ylabel="stage loss")

    atomic_write_bytes(out / RESULT_FILE, json.dumps(result.to_json(), indent=2, default=str).encode())
    timings = {k: s.seconds for k, s in result.stages.items()} | {"total": result.seconds}
    atomic_write_bytes(out / "timings.json", json.dumps(timings, indent=2).encode())
    write_report(out / "report.html", _report(result, figures))


LINKS = (("optimised graph (JSON)", "graph.json"), ("initial graph", "initial_graph.json"),
         ("MaterialX", "material/material.mtlx"), ("glTF", "material/material.gltf"),
         ("loss history (CSV)", "loss_history.csv"), ("result (JSON)", RESULT_FILE), ("timings", "timings.json"))


def _parameter_groups(result: "OptimizeResult") -> list[tuple[str, list[tuple[tuple[object, ...], bool]]]]:
    """Every parameter, node by node in graph order: (name, before, after), changed or not."""
    groups = []
    for nid, before in result.initial_params.items():
        after = result.final_params.get(nid, {})
        rows = [((name, v, after.get(name)), after.get(name) != v) for name, v in before.items()]
        if rows:
            groups.append((f"{nid} ({result.graph.nodes[nid].type})", rows))
    return groups


def _report(result: "OptimizeResult", figures: list[Figure]) -> Report:
    stage_rows = [(k, s.initial_loss, s.best_loss, s.steps, s.seconds, s.note)
                  for k, s in result.stages.items()]
    maps = [Figure(f"material/{m}.png", m) for m in ("basecolor", "normal", "roughness", "metallic", "height")]
    return Report(
        title=f"diffproxy: {result.graph.name} ({result.method}, preset {result.preset})",
        summary={"method": result.method, "preset": result.preset, "status": result.status,
                 "backbone": result.backbone, "wall time (s)": result.seconds,
                 "initial feature / style": f"{result.initial_loss['feature']:.4f} / {result.initial_loss['style']:.4f}",
                 "final feature / style": f"{result.final_loss['feature']:.4f} / {result.final_loss['style']:.4f}"},
        figure_rows=[("Renders", figures), ("Final, tiled 2×2", [Figure("renders/final_tiled.png", "2×2", wide=True)]),
                     ("Final maps", maps), ("Loss curves", [Figure("loss_curves.png", "stage losses", wide=True)])],
        tables=[Table("Stages", ("stage", "initial loss", "best loss", "steps", "seconds", "note"), stage_rows),
                GroupedTable("Parameters before and after (changed ones highlighted)", ("parameter", "before", "after"),
                             _parameter_groups(result))],
        notes=result.notices,
        links=list(LINKS),
        warning=fallback_note(result.backbone) if is_fallback(result.backbone) else None,
    )

