"""The HTML report: one self-contained file (figures as data: URIs, each linking to its file),
sharp enlargement of small figures, links, grouped before/after tables, the fallback note; and
the report in a real headless browser when Chromium is installed."""

import base64
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from diffproxy.images import save_png
from diffproxy.report import Figure, GroupedTable, Report, Table, display_size, render_html, write_report

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "report_screenshot.sh"


class Elements(HTMLParser):
    """Every start tag with its attributes, and the text of the page."""

    def __init__(self, text: str):
        super().__init__()
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.text: list[str] = []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)

    def all(self, tag: str) -> list[dict[str, str]]:
        return [a for t, a in self.tags if t == tag]


@pytest.fixture
def report_folder(tmp_path):
    rng = np.random.default_rng(0)
    save_png(tmp_path / "small.png", rng.random((64, 64, 3)))
    save_png(tmp_path / "big.png", rng.random((300, 300)))
    save_png(tmp_path / "tiled.png", rng.random((128, 128, 3)))
    (tmp_path / "graph.json").write_text("{}")
    report = Report(
        title="a <test> report", summary={"loss": 0.123456, "backbone": "fallback-x"},
        figure_rows=[("Renders", [Figure("small.png", "small"), Figure("big.png", "big"),
                                  Figure("tiled.png", "tiled", wide=True), Figure("absent.png", "gone")])],
        tables=[Table("Stages", ("stage", "loss"), [("stage1", 0.5)]),
                GroupedTable("Parameters", ("parameter", "before", "after"),
                             [("bricks (brick)", [(("bricks_x", 6, 9), True), (("mortar", 0.1, 0.1), False)]),
                              ("tint (color)", [(("rgb", [0.5, 0.25, 0.125], [0.5, 0.25, 0.125]), False)])])],
        links=[("graph", "graph.json"), ("glTF", "material/material.gltf")],
        warning="the fallback backbone was used")
    write_report(tmp_path / "report.html", report)
    return tmp_path


def test_figures_are_embedded_and_link_to_their_files(report_folder):
    page = Elements((report_folder / "report.html").read_text())
    images = page.all("img")
    assert len(images) == 3
    for img, name in zip(images, ("small.png", "big.png", "tiled.png")):
        assert img["src"].startswith("data:image/png;base64,")
        assert base64.b64decode(img["src"].split(",", 1)[1]) == (report_folder / name).read_bytes()
    hrefs = [a["href"] for a in page.all("a")]
    assert {"small.png", "big.png", "tiled.png", "graph.json", "material/material.gltf"} <= set(hrefs)
    assert not re.search(r"src=['\"](?!data:)", (report_folder / "report.html").read_text())  # nothing fetched
    assert "missing: absent.png" in "".join(page.text)


def test_small_figures_are_enlarged_sharply_and_large_ones_kept(report_folder):
    small, big, tiled = Elements((report_folder / "report.html").read_text()).all("img")
    assert (small["width"], small["height"], small.get("class")) == ("256", "256", "pixelated")
    assert (big["width"], big["height"], big.get("class")) == ("300", "300", None)
    assert (tiled["width"], tiled.get("class")) == ("512", "pixelated")
    assert display_size(64, 32, 256) == (256, 128, True) and display_size(700, 300, 256) == (700, 300, False)
    assert "image-rendering:pixelated" in (report_folder / "report.html").read_text()


def test_grouped_table_warning_summary_and_escaping(report_folder):
    text = (report_folder / "report.html").read_text()
    page = Elements(text)
    rows = [a for a in page.all("tr")]
    assert sum(r.get("class") == "group" for r in rows) == 2 and sum(r.get("class") == "changed" for r in rows) == 1
    assert "bricks (brick)" in page.text and "(0.5, 0.25, 0.125)" in page.text
    assert page.all("p")[0]["class"] == "warning" and "the fallback backbone was used" in "".join(page.text)
    assert "a &lt;test&gt; report" in text and "0.1235" in page.text


def test_render_html_reads_figures_from_the_given_folder(report_folder):
    report = Report("r", figure_rows=[("x", [Figure("small.png", "s")])])
    assert "data:image/png;base64," in render_html(report, report_folder)
    (report_folder / "elsewhere").mkdir()
    assert "missing: small.png" in render_html(report, report_folder / "elsewhere")


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Chromium is not installed (apt-get install chromium)")
def test_the_report_renders_in_headless_chromium(report_folder):
    shot = report_folder / "shot.png"
    proc = subprocess.run(["bash", str(SCRIPT), str(report_folder / "report.html"), str(shot), "800,900"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    with Image.open(shot) as im:
        page = np.asarray(im.convert("RGB"), dtype=np.float32)
    assert page.shape[:2] == (900, 800)
    # the 64² random figure drawn 4× enlarged: a block of many colours (an image, not a broken icon)
    colours = len(np.unique(page.reshape(-1, 3), axis=0))
    assert colours > 5000
