"""Self-contained HTML reports: images, loss curves and parameter tables, side by side."""

from __future__ import annotations

import html
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from .images import atomic_write_bytes


@dataclass
class Figure:
    """One captioned image; `path` is relative to the report's folder."""

    path: str
    caption: str


@dataclass
class Table:
    title: str
    header: Sequence[str]
    rows: Sequence[Sequence[object]]


@dataclass
class Report:
    title: str
    summary: dict[str, object] = field(default_factory=dict)
    figure_rows: list[tuple[str, list[Figure]]] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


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
    return html.escape(str(v))


def render_html(report: Report) -> str:
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>{html.escape(report.title)}</title><style>",
        "body{font-family:system-ui,sans-serif;margin:24px;background:#fafafa;color:#222}",
        "figure{display:inline-block;margin:6px;text-align:center}figure img{width:192px;height:192px;"
        "image-rendering:auto;border:1px solid #ccc;background:#fff}figure.wide img{width:auto;height:auto;max-width:720px}",
        "figcaption{font-size:12px;color:#555}table{border-collapse:collapse;margin:8px 0;font-size:13px}",
        "td,th{border:1px solid #ddd;padding:3px 8px;text-align:right}th{background:#eee}",
        "td:first-child,th:first-child{text-align:left}h2{margin-top:28px}",
        "</style></head><body>",
        f"<h1>{html.escape(report.title)}</h1>",
    ]
    if report.summary:
        parts.append("<table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{_fmt(v)}</td></tr>"
                                         for k, v in report.summary.items()) + "</table>")
    for title, figs in report.figure_rows:
        parts.append(f"<h2>{html.escape(title)}</h2><div>")
        for f in figs:
            cls = " class='wide'" if "curve" in f.path or "tiled" in f.path else ""
            parts.append(f"<figure{cls}><img src='{html.escape(f.path)}' alt='{html.escape(f.caption)}'>"
                         f"<figcaption>{html.escape(f.caption)}</figcaption></figure>")
        parts.append("</div>")
    for t in report.tables:
        parts.append(f"<h2>{html.escape(t.title)}</h2><table><tr>" +
                     "".join(f"<th>{html.escape(str(h))}</th>" for h in t.header) + "</tr>")
        parts.extend("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in row) + "</tr>" for row in t.rows)
        parts.append("</table>")
    if report.notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in report.notes) + "</ul>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(path: str | Path, report: Report) -> Path:
    """Write the report atomically; images are referenced relative to its folder."""
    path = Path(path)
    atomic_write_bytes(path, render_html(report).encode("utf-8"))
    return path
