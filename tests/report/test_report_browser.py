"""report.html in a real browser: every image loads, every internal anchor resolves, nothing overflows the page.

Headless Chromium renders a copy of the report with a small script that records, after the load
event, each image's natural width, each ``#id`` link's target and the page's horizontal overflow
into the DOM; ``--dump-dom`` hands that back. The report checked is one written here from a
synthetic run directory with real PNGs; set ``FLEXRESHAPE_REPORT_DIR`` to a run directory to check
its report.html as well (the run directory is only read). ``make browser`` installs Chromium.
"""

import html
import json
import os
import re
import shutil
import struct
import subprocess
import zlib
from pathlib import Path

import pytest

from flexreshape.pipeline import Context, Stage
from flexreshape.report.catalog import PAPER_FIGURES
from flexreshape.report.html import write_report
from flexreshape.report.paper import PAPER

CHROMIUM = next((p for p in (shutil.which("chromium"), shutil.which("chromium-browser"), "/usr/bin/chromium")
                 if p and os.access(p, os.X_OK)), None)

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (make browser installs it)")

WIDTH = 1280

_CHECK = """<script>
window.addEventListener("load", function () {
  var r = {images: [], anchors: [], overflow: 0};
  document.querySelectorAll("img").forEach(function (im) {
    var a = im.closest("a");
    r.images.push({src: im.getAttribute("src"), natural: im.naturalWidth, shown: im.getBoundingClientRect().width,
                   link: a ? a.getAttribute("href") : null});
  });
  document.querySelectorAll('a[href^="#"]').forEach(function (a) {
    var id = decodeURIComponent(a.getAttribute("href").slice(1));
    r.anchors.push({id: id, found: document.getElementById(id) !== null});
  });
  r.overflow = document.documentElement.scrollWidth - document.documentElement.clientWidth;
  var pre = document.createElement("pre");
  pre.id = "__check";
  pre.textContent = JSON.stringify(r);
  document.body.appendChild(pre);
});
</script>"""


def _png(path: Path, width: int, height: int) -> None:
    """A valid grey RGB PNG of the given size (no plotting library needed)."""
    row = b"\x00" + b"\x80" * (3 * width)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(row * height)) + chunk(b"IEND", b""))


def _browser_check(report: Path, tmp_path: Path) -> dict:
    """Load a copy of ``report`` (its figures resolved against the report's directory) in headless Chromium."""
    text = report.read_text()
    base = f'<base href="{html.escape(report.parent.resolve().as_uri() + "/", quote=True)}">'
    text = text.replace("<head>", "<head>" + base + _CHECK, 1)
    page = tmp_path / "check.html"
    page.write_text(text)
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", f"--window-size={WIDTH},2000",
           "--virtual-time-budget=10000", "--dump-dom", page.as_uri()]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="__check">(.*?)</pre>', done.stdout, flags=re.S)
    assert m, f"chromium returned no check result (rc {done.returncode}): {done.stderr[-2000:]}"
    return json.loads(html.unescape(m.group(1)))


def _assert_navigable(r: dict, n_images: int | None = None) -> None:
    if n_images is not None:
        assert len(r["images"]) == n_images
    broken = [i["src"] for i in r["images"] if i["natural"] <= 0]
    assert not broken, f"images that did not load: {broken}"
    unlinked = [i["src"] for i in r["images"] if i["link"] != i["src"]]
    assert not unlinked, f"images that do not open at full resolution: {unlinked}"
    dangling = sorted({a["id"] for a in r["anchors"] if not a["found"]})
    assert not dangling, f"internal links without a target: {dangling}"
    assert r["anchors"], "no internal links: the table of contents is missing"
    assert r["overflow"] <= 0, f"the page is {r['overflow']} px wider than the {WIDTH} px window"
    too_wide = [i["src"] for i in r["images"] if i["shown"] > WIDTH]
    assert not too_wide, f"figures wider than the window: {too_wide}"


def test_report_images_load_and_anchors_resolve_in_chromium(tmp_path):
    run = tmp_path / "run"
    (run / "figures").mkdir(parents=True)
    # sizes like the real figures: up to 2028 px wide, which must shrink to the page
    names = [f"{stem}.png" for f in PAPER_FIGURES for stem in f.files] + ["fig99_extra figure.png"]
    for i, n in enumerate(names):
        _png(run / "figures" / n, 900 + 50 * (i % 24), 500 + 10 * i)
    summary = {"flexreshape_version": "0", "stages": {"design": "done", "validate": "stale"},
               "stage_reasons": {"validate": "its input stage design changed"},
               "runtime_s": {"design": 1.0}, "paper": PAPER,
               "outputs": {"design": [f"figures/{n}" for n in names]},
               "settings": {"design": {"quick": True}},
               "gamma": 1.03, "mu_peak_upper": 0.89, "settling_ratio": {"1.0": 48.8}, "fit_nrmse": [99.0, 98.3],
               "gexp_order": 14, "controller_order": 6,
               "worst_case": {str(a): {"upper": 1.0, "per_alpha": {"1": [1.0, 1.1]}} for a in range(30)}}
    (run / "summary.json").write_text(json.dumps(summary))
    stages = [Stage("design", lambda ctx: {}, description="synthesis"), Stage("validate", lambda ctx: {})]
    report = write_report(Context(run, {}), summary, stages)
    _assert_navigable(_browser_check(report, tmp_path), n_images=len(names))


@pytest.mark.skipif(not os.environ.get("FLEXRESHAPE_REPORT_DIR"), reason="FLEXRESHAPE_REPORT_DIR is not set")
def test_a_run_directorys_report_images_load_and_anchors_resolve_in_chromium(tmp_path):
    report = Path(os.environ["FLEXRESHAPE_REPORT_DIR"]) / "report.html"
    assert report.is_file(), f"{report} does not exist"
    _assert_navigable(_browser_check(report, tmp_path))


def test_the_browser_check_sees_a_broken_image_a_dangling_link_and_an_overflow(tmp_path):
    page = tmp_path / "broken" / "report.html"
    page.parent.mkdir()
    _png(page.parent / "ok.png", 50, 20)
    page.write_text('<!doctype html><html><head></head><body><a href="#nowhere">x</a><a href="#here" id="here">y</a>'
                    '<a href="ok.png"><img src="ok.png"></a><img src="missing.png">'
                    '<div style="width:3000px">wide</div></body></html>')
    r = _browser_check(page, tmp_path)
    assert {i["src"]: i["natural"] > 0 for i in r["images"]} == {"ok.png": True, "missing.png": False}
    assert {a["id"]: a["found"] for a in r["anchors"]} == {"nowhere": False, "here": True}
    assert r["overflow"] > 0
    with pytest.raises(AssertionError, match="did not load"):
        _assert_navigable(r)


def test_svg_figures_load_in_chromium_and_their_pdf_is_linked(tmp_path):
    # a run asked for --format svg,pdf: the report embeds the SVGs (an <img> shows them)
    from matplotlib.figure import Figure

    from flexreshape.figure_files import figure_style, save_figure

    run = tmp_path / "run"
    stems = [stem for f in PAPER_FIGURES for stem in f.files][:4]
    names = []
    for stem in stems:
        with figure_style():
            fig = Figure(figsize=(9, 4))
            ax = fig.subplots()
            ax.plot([1, 2, 3], [3, 1, 2], label="a line")
            ax.set_xlabel("frequency (Hz)")
            ax.legend()
            names += [p.name for p in save_figure(fig, run / "figures" / f"{stem}.png", "svg,pdf")]
    summary = {"flexreshape_version": "0", "stages": {"design": "done"}, "runtime_s": {"design": 1.0},
               "paper": PAPER, "outputs": {"design": [f"figures/{n}" for n in names]},
               "settings": {"design": {"quick": False, "figure_formats": ["svg", "pdf"]}}}
    report = write_report(Context(run, {}), summary, [Stage("design", lambda ctx: {})])
    r = _browser_check(report, tmp_path)
    _assert_navigable(r, n_images=len(stems))
    assert all(i["src"].endswith(".svg") and i["natural"] > 0 for i in r["images"])
    text = report.read_text()
    assert all(f'href="figures/{s}.pdf"' in text for s in stems)
