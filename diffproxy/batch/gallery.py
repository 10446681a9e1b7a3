"""`index.html` of a batch: one row per item (target | result render | losses), each linking to the
item's own report. Built from the item folders alone, so any machine of a sharded batch can write
it and it shows every shard's finished items. A `Gallery` keeps each item's row with a stamp of
the files it was built from, and on each `refresh` rebuilds the rows whose files changed, this
shard's and the other shards' alike: rewritten after every item, it stats every item's files but
reads a result only when it changed."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any, Sequence

from ..errors import DiffproxyError
from ..images import atomic_write_bytes
from ..optimize.outputs import RESULT_FILE, read_result
from .items import BatchItem

MARK = "<meta name='generator' content='diffproxy batch'>"   # an index.html without it is the user's: kept
STYLE = ("body{font-family:system-ui,sans-serif;margin:24px;background:#fafafa;color:#222}"
         "table{border-collapse:collapse}td,th{border:1px solid #ddd;padding:6px 10px;vertical-align:middle}"
         "th{background:#eee}img{width:256px;height:256px;image-rendering:auto;background:#fff}"
         "td.losses{font-size:13px;white-space:nowrap}")


def _image_cell(item: BatchItem, out: Path, relative: str, alt: str) -> str:
    path = item.folder / relative
    if not path.is_file():
        return "<td>—</td>"
    src = html.escape(path.relative_to(out).as_posix())
    return f"<td><img src='{src}' alt='{html.escape(alt)}'></td>"


def _losses_cell(result: dict[str, Any] | None) -> str:
    if result is None:
        return "<td class='losses'>pending</td>"
    i, f = result.get("initial_loss", {}), result.get("final_loss", {})
    lines = [f"{k}: {i.get(k, float('nan')):.4f} → {f.get(k, float('nan')):.4f}" for k in ("feature", "style")]
    lines.append(f"{html.escape(str(result.get('status')))}, {result.get('seconds', 0.0):.0f} s, "
                 f"{html.escape(str(result.get('method')))} / {html.escape(str(result.get('preset')))}")
    return "<td class='losses'>" + "<br>".join(lines) + "</td>"


REPORT, TARGET_RENDER, RESULT_RENDER = "report.html", "renders/target.png", "renders/final.png"   # in an item's folder
Stamp = tuple[tuple[int, int, int] | None, bool, bool, bool]


def _stamp(item: BatchItem) -> Stamp:
    """What a row is built from: the result file's inode, modification time and size (None while
    there is none; results are renamed in whole, so every rewrite has a new inode, even one of the
    same size within the file system's time resolution), and whether the report and the two renders
    exist."""
    try:
        st = (item.folder / RESULT_FILE).stat()
        result = (st.st_ino, st.st_mtime_ns, st.st_size)
    except OSError:
        result = None
    return (result, *((item.folder / f).is_file() for f in (REPORT, TARGET_RENDER, RESULT_RENDER)))


def _row(item: BatchItem, out: Path) -> tuple[str, bool]:
    """An item's table row, and whether its run is complete, from its folder."""
    result = read_result(item.folder)
    report = item.folder / REPORT
    link = (f"<a href='{html.escape(report.relative_to(out).as_posix())}'>{html.escape(item.name)}</a>"
            if report.is_file() else html.escape(item.name))
    row = (f"<tr><td>{link}<br><small>{html.escape(item.photo.name)} × {html.escape(item.graph)}"
           f"</small></td>{_image_cell(item, out, TARGET_RENDER, 'target')}"
           f"{_image_cell(item, out, RESULT_RENDER, 'result')}{_losses_cell(result)}</tr>")
    return row, result is not None and result.get("status") == "complete"


class Gallery:
    """`out/index.html` for `items` (all of the batch's, not one shard's). An index.html that
    diffproxy did not write is refused, never overwritten."""

    def __init__(self, out: str | Path, items: Sequence[BatchItem]) -> None:
        self.out = Path(out)
        self.path = self.out / "index.html"
        if self.path.is_file() and MARK not in self.path.read_text(encoding="utf-8", errors="replace"):
            raise DiffproxyError(f"'{self.path}' exists and was not written by diffproxy batch; choose another "
                                 f"output folder")
        self.items = {item.name: item for item in items}
        self.stamps = {name: _stamp(item) for name, item in self.items.items()}
        self.rows = {name: _row(item, self.out) for name, item in self.items.items()}

    def refresh(self) -> Path:
        """Rebuild the row of every item whose files changed since its row was built, and write the page."""
        for name, item in self.items.items():
            if (stamp := _stamp(item)) != self.stamps[name]:
                self.stamps[name], self.rows[name] = stamp, _row(item, self.out)
        return self.write()

    def write(self) -> Path:
        finished = sum(done for _, done in self.rows.values())
        doc = (f"<!doctype html><html><head><meta charset='utf-8'>{MARK}<title>diffproxy batch</title>"
               f"<style>{STYLE}</style></head><body><h1>diffproxy batch</h1>"
               f"<p>{finished} of {len(self.rows)} items finished.</p><table><tr><th>item (report)</th>"
               "<th>target</th><th>result render</th><th>losses (initial → final)</th></tr>"
               + "\n".join(row for row, _ in self.rows.values()) + "</table></body></html>")
        atomic_write_bytes(self.path, doc.encode("utf-8"))
        return self.path


def write_gallery(out: str | Path, items: Sequence[BatchItem]) -> Path:
    """Write `out/index.html` for `items` from their folders as they are now."""
    return Gallery(out, items).write()
