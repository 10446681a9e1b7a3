"""Self-contained HTML reports: images, loss curves, parameter tables and links, in one file.

Every figure is embedded as a data: URI, so `report.html` can be mailed or attached on its own;
each image also links to its file beside the report. Small renders (64² under the `quick`
preset) are enlarged by a whole factor with `image-rendering: pixelated`, so their pixels stay
sharp instead of being blurred by the browser's smooth scaling.
"""

from __future__ import annotations

import base64
import html
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from PIL import Image, UnidentifiedImageError

from .images import atomic_write_bytes

FIGURE_PX = 256       # the size a figure is shown at (at least), CSS pixels
WIDE_FIGURE_PX = 512  # the same for wide figures (tiled previews)


@dataclass
class Figure:
    """One captioned image; `path` is relative to the report's folder. `wide` ones are shown larger."""

    path: str
    caption: str
    wide: bool = False


@dataclass
class Table:
    title: str
    header: Sequence[str]
    rows: Sequence[Sequence[object]]


@dataclass
class GroupedTable:
    """A table whose rows come in titled groups (a material graph's parameters, node by node);
    each row is (cells, highlighted)."""

    title: str
    header: Sequence[str]
    groups: Sequence[tuple[str, Sequence[tuple[Sequence[object], bool]]]]


@dataclass
class Report:
    title: str
    summary: dict[str, object] = field(default_factory=dict)
    figure_rows: list[tuple[str, list[Figure]]] = field(default_factory=list)
    tables: list[Table | GroupedTable] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    links: list[tuple[str, str]] = field(default_factory=list)   # (label, path relative to the report)
    warning: str | None = None                                    # shown in a box above everything


def plot_curves(path: Path, curves: dict[str, Sequence[tuple[float, float]]], xlabel: str = "step",
                ylabel: str = "loss", logy: bool = True) -> Path:
    """Plot named (x, y) series to a PNG with matplotlib (headless Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    for name, pts in curves.items():
        if pts:
            xs, ys = zip(*pts)
            ax.plot(xs, ys, label=name, lw=1.4)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    return html.escape(str(v))


def display_size(width: int, height: int, target: int) -> tuple[int, int, bool]:
    """(width, height, pixelated) to show an image at: a whole-number enlargement to at least
    `target` px on its longer side when smaller (pixelated, so no blur), else its own size."""
    scale = max(1, math.ceil(target / max(width, height, 1)))
    return width * scale, height * scale, scale > 1


def _figure_html(folder: Path, figure: Figure) -> str:
    src = html.escape(figure.path, quote=True)
    caption = f"<figcaption>{html.escape(figure.caption)}</figcaption>"
    try:
        data = (folder / figure.path).read_bytes()
        with Image.open(io.BytesIO(data)) as im:
            natural, kind = im.size, (im.format or "png").lower()
    except (OSError, UnidentifiedImageError):
        return f"<figure class='missing'><div>missing: {src}</div>{caption}</figure>"
    w, h, pixelated = display_size(*natural, WIDE_FIGURE_PX if figure.wide else FIGURE_PX)
    uri = f"data:image/{kind};base64,{base64.b64encode(data).decode('ascii')}"
    cls = " class='pixelated'" if pixelated else ""
    return (f"<figure><a href='{src}'><img{cls} src='{uri}' width='{w}' height='{h}' "
            f"alt='{html.escape(figure.caption, quote=True)}' title='{src} ({natural[0]}×{natural[1]})'></a>"
            f"{caption}</figure>")


def _table_html(table: Table | GroupedTable) -> list[str]:
    """A table; a grouped one as one small table per group, side by side (wrapping)."""
    head = "<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in table.header) + "</tr>"
    parts = [f"<h2>{html.escape(table.title)}</h2>"]
    if isinstance(table, GroupedTable):
        parts.append("<div class='groups'>")
        for group, rows in table.groups:
            parts.append(f"<table><tr class='group'><th colspan='{len(table.header)}'>{html.escape(group)}</th></tr>{head}")
            parts.extend(f"<tr{' class=changed' if highlighted else ''}>" + "".join(f"<td>{_fmt(c)}</td>" for c in cells)
                         + "</tr>" for cells, highlighted in rows)
            parts.append("</table>")
        parts.append("</div>")
    else:
        parts.append(f"<table>{head}")
        parts.extend("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in row) + "</tr>" for row in table.rows)
        parts.append("</table>")
    return parts


STYLE = (
    "body{font-family:system-ui,sans-serif;margin:24px;background:#fafafa;color:#222;max-width:1400px}"
    "figure{display:inline-block;margin:6px;text-align:center;vertical-align:top}"
    "figure img{border:1px solid #ccc;background:#fff;max-width:100%;height:auto}"
    "img.pixelated{image-rendering:pixelated;image-rendering:crisp-edges}"
    "figure.missing div{width:192px;height:96px;border:1px dashed #c33;color:#c33;font-size:12px}"
    "figcaption{font-size:12px;color:#555;max-width:260px;margin:auto}"
    "table{border-collapse:collapse;margin:8px 0;font-size:13px}"
    "td,th{border:1px solid #ddd;padding:3px 8px;text-align:right}th{background:#eee}"
    "td:first-child,th:first-child{text-align:left}tr.group th{text-align:left;background:#dde6f0}"
    "tr.changed td{background:#fff6d6;font-weight:600}h2{margin-top:28px}"
    ".warning{border:2px solid #d08000;background:#fff3dc;padding:10px 14px;margin:12px 0;max-width:900px}"
    ".groups{display:flex;flex-wrap:wrap;gap:6px 14px;align-items:flex-start}.groups table{margin:0}"
    "ul.links{padding-left:18px}ul.links li{display:inline-block;margin-right:18px}"
)


def render_html(report: Report, folder: Path) -> str:
    """The report as one HTML document; figures are read from (and link into) `folder`."""
    parts = ["<!doctype html><html><head><meta charset='utf-8'>",
             f"<title>{html.escape(report.title)}</title><style>{STYLE}</style></head><body>",
             f"<h1>{html.escape(report.title)}</h1>"]
    if report.warning:
        parts.append(f"<p class='warning'><strong>Note:</strong> {html.escape(report.warning)}</p>")
    if report.links:
        parts.append("<ul class='links'>" + "".join(
            f"<li><a href='{html.escape(path, quote=True)}'>{html.escape(label)}</a></li>"
            for label, path in report.links) + "</ul>")
    if report.summary:
        parts.append("<table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{_fmt(v)}</td></tr>"
                                         for k, v in report.summary.items()) + "</table>")
    for title, figs in report.figure_rows:
        parts.append(f"<h2>{html.escape(title)}</h2><div>")
        parts.extend(_figure_html(folder, f) for f in figs)
        parts.append("</div>")
    for t in report.tables:
        parts.extend(_table_html(t))
    if report.notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in report.notes) + "</ul>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(path: str | Path, report: Report) -> Path:
    """Write the report atomically, its figures (files beside it) embedded."""
    path = Path(path)
    atomic_write_bytes(path, render_html(report, path.parent).encode("utf-8"))
    return path
