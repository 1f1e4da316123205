"""The report puts every figure of the paper beside ours, with the matching numbers."""

import html
import json
import re
from pathlib import Path
from urllib.parse import quote

from flexreshape.pipeline import Context
from flexreshape.report.catalog import PAPER_FIGURES
from flexreshape.report.html import figure_files, write_report
from flexreshape.report.paper import PAPER

# Every figure the paper has, by its own numbering (captions in ../shared/reference/paper.txt).
PAPER_LABELS = {"1", "2a", "2b", "3", "4a", "4b", "5", "6", "7a", "7b", "8", "9", "10", "11", "12", "13",
                "14a", "14b", "15", "16", "17a", "17b", "18", "19"}


def test_catalog_has_each_paper_figure_once():
    labels = [f.label for f in PAPER_FIGURES]
    assert len(labels) == len(set(labels))
    assert set(labels) == PAPER_LABELS
    for f in PAPER_FIGURES:
        # a figure is either a plot we regenerate or a diagram that names its equivalent
        assert bool(f.files) != bool(f.diagram), f.label


def test_figure_files_are_grouped_by_the_paper_label(tmp_path):
    d = tmp_path / "figures"
    d.mkdir()
    for name in ("fig09_mode_shapes.png", "fig14a_mu.png", "fig2b_noise.png", "notafigure.png"):
        (d / name).write_bytes(b"")
    groups = figure_files(d)
    assert {k: [p.name for p in v] for k, v in groups.items()} == {
        "9": ["fig09_mode_shapes.png"], "14a": ["fig14a_mu.png"], "2b": ["fig2b_noise.png"]}


def _figure_sections(text):
    """{paper figure label: the HTML of its section}."""
    return dict(re.findall(r'<section class="fig" id="fig-([0-9a-z]+)">(.*?)</section>', text, flags=re.S))


def test_report_sections_show_our_figure_and_numbers_beside_the_paper(tmp_path):
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "fig19_sine_release.png").write_bytes(b"")
    (tmp_path / "figures" / "fig3_frf_fit.png").write_bytes(b"")  # on disk, but no valid record lists it
    summary = {"stages": {"validate": "done"}, "runtime_s": {}, "paper": PAPER,
               "settling_ratio": {"1.0": 42.5}, "gamma": 1.25,
               "outputs": {"validate": ["figures/fig19_sine_release.png"]}}
    path = write_report(Context(Path(tmp_path), {}), summary, [])
    body = _figure_sections(path.read_text())
    assert set(body) == PAPER_LABELS
    assert 'src="figures/fig19_sine_release.png"' in body["19"] and "42.5" in body["19"]
    assert "NOT MET" in body["19"] and "NOT MET" in body["12"]  # settling ratio 42.5 < 100, gamma 1.25 > 1
    assert "not produced by this run" in body["3"]
    assert "docs/design.md" in body["10"]
    for fig in PAPER_FIGURES:  # the paper's caption and stated result beside ours
        assert html.escape(fig.caption) in body[fig.label] and html.escape(fig.paper_result) in body[fig.label]


def _tags(text):
    from html.parser import HTMLParser

    found = []

    class P(HTMLParser):
        def handle_starttag(self, tag, attrs):
            found.append((tag, attrs))

    P().feed(text)
    return found


def test_report_escapes_file_names_numbers_and_reasons(tmp_path):
    """A crafted figure name, stage reason or summary string stays text."""
    d = tmp_path / "figures"
    d.mkdir()
    evil = 'fig19_x" onerror="alert(1)<b>.png'
    other = "fig99_<svg onload=alert(2)>&amp;.png"  # not a paper figure: the "other figures" list
    for n in (evil, other):
        (d / n).write_bytes(b"")
    summary = {"stages": {"design": "failed", "validate": "done"}, "runtime_s": {}, "paper": PAPER,
               "stage_reasons": {"design": "<img src=x onerror=alert(3)>"},
               "outputs": {"validate": [f"figures/{evil}", f"figures/{other}"]},
               "gamma": "<b>bold</b>"}
    text = write_report(Context(Path(tmp_path), {}), summary, []).read_text()
    tags = _tags(text)
    assert not [t for t, attrs in tags if t in ("svg", "script") or any(k.startswith("on") for k, _ in attrs)]
    srcs = [dict(attrs)["src"] for t, attrs in tags if t == "img"]
    assert sorted(srcs) == sorted(["figures/" + quote(evil), "figures/" + quote(other)])
    assert "&lt;b&gt;bold" in text
    assert "<figcaption>fig99_&lt;svg onload=alert(2)&gt;&amp;amp;.png (click for full resolution)</figcaption>" in text
    assert 'src="figures/fig19_x%22%20onerror%3D%22alert%281%29%3Cb%3E.png"' in text
    assert "&lt;img src=x onerror=alert(3)&gt;" in text


def test_report_lists_a_stage_without_a_current_result_with_its_reason(tmp_path):
    summary = {"stages": {"identify": "cached", "design": "stale"}, "runtime_s": {"identify": 1.0},
               "stage_reasons": {"design": "its input stage identify changed"}, "paper": PAPER,
               "outputs": {"identify": []}}
    text = write_report(Context(Path(tmp_path), {}), summary, []).read_text()
    assert "Not every stage has a current result" in text
    assert re.search(r"<td>design</td><td>[^<]*</td><td>stale</td><td>its input stage identify changed</td>", text)


class _Doc:
    """The parts of an HTML page the structural checks need (html.parser, no browser)."""

    def __init__(self, text):
        from html.parser import HTMLParser

        self.imgs, self.hrefs, self.ids, self.th, self.pre = [], [], [], [], 0
        doc, stack = self, []

        class P(HTMLParser):
            def handle_starttag(self, tag, attrs):
                a = dict(attrs)
                if "id" in a:
                    doc.ids.append(a["id"])
                if tag == "img":
                    parent = stack[-1] if stack else (None, {})
                    doc.imgs.append((a.get("src"), parent[1].get("href") if parent[0] == "a" else None))
                elif tag == "a" and "href" in a:
                    doc.hrefs.append(a["href"])
                elif tag == "pre":
                    doc.pre += 1
                if tag not in ("img", "meta", "br", "link"):
                    stack.append((tag, a))

            def handle_endtag(self, tag):
                while stack and stack.pop()[0] != tag:
                    pass

            def handle_data(self, data):
                if stack and stack[-1][0] == "th":
                    doc.th.append(data.strip())

        P().feed(text)


def _full_run(tmp_path, kinds=None, **extra):
    """A run directory with every figure the catalogue expects (empty files) and a complete summary.

    ``kinds``: stem -> the formats its files are written in (default PNG only)."""
    from flexreshape.pipeline import Stage

    d = tmp_path / "figures"
    d.mkdir(exist_ok=True)
    kinds = kinds or {}
    names = [f"{stem}.{k}" for stem in [s for f in PAPER_FIGURES for s in f.files] + ["fig99_extra"]
             for k in kinds.get(stem, ("png",))]
    for n in names:
        (d / n).write_bytes(b"")
    summary = {"flexreshape_version": "0", "stages": {"design": "done", "validate": "done"},
               "runtime_s": {"design": 1.0, "validate": 2.0}, "paper": PAPER,
               "outputs": {"design": [f"figures/{n}" for n in names] + ["controller.json"]},
               "settings": {"design": {"quick": False}, "validate": {"quick": False}},
               "gamma": 0.95, "mu_peak_upper": 0.7, "settling_ratio": {"1.0": 120.0}, "fit_nrmse": [99.0, 98.4],
               "gexp_order": 14, "controller_order": 6, "control_rms_v": {"alpha=+1.00/e0": [0.01, 0.02]},
               **extra}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    stages = [Stage("design", lambda ctx: {}, issue=7, description="reference model and synthesis"),
              Stage("validate", lambda ctx: {}, ("design",), issue=9, description="closed-loop experiments")]
    return write_report(Context(Path(tmp_path), {}), summary, stages).read_text()


def test_report_is_navigable_every_image_exists_and_opens_full_size_every_anchor_resolves(tmp_path):
    text = _full_run(tmp_path)
    doc = _Doc(text)
    assert len(doc.ids) == len(set(doc.ids)), "duplicate ids"
    assert len(doc.imgs) == sum(len(f.files) for f in PAPER_FIGURES) + 1
    for src, href in doc.imgs:
        assert (tmp_path / src).is_file(), src
        assert href == src, f"{src} is not a link to itself at full resolution"
    internal = [h[1:] for h in doc.hrefs if h.startswith("#")]
    assert not [h for h in internal if h not in doc.ids]
    # the table of contents: the verdict, the stages and each of the paper's figures
    assert {"verdict", "stages", "figures"} | {f"fig-{f.label}" for f in PAPER_FIGURES} <= set(internal)
    assert "max-width:100%" in text.replace(" ", "")


def test_each_figure_is_shown_once_in_a_format_a_browser_shows_and_links_every_other_file(tmp_path):
    stems = [s for f in PAPER_FIGURES for s in f.files] + ["fig99_extra"]
    kinds = {s: ("png", "svg", "pdf") for s in stems}
    kinds.update({"fig11_reference": ("svg",), "fig12_controller": ("svg", "pdf"),
                  "fig99_extra": ("pdf", "png"),
                  "fig19_sine_release": ("pdf",)})  # a PDF alone (its PNG deleted): a link, no image
    text = _full_run(tmp_path, kinds=kinds)
    doc = _Doc(text)
    shown = {src.split("/")[-1] for src, _ in doc.imgs}
    expected = {f"{s}.png" if "png" in kinds[s] else f"{s}.svg" for s in stems if s != "fig19_sine_release"}
    assert len(doc.imgs) == len(shown) and shown == expected
    fig_links = {h for h in doc.hrefs if h.startswith("figures/")}
    on_disk = {f"figures/{p.name}" for p in (tmp_path / "figures").iterdir()}
    assert fig_links == on_disk  # every file linked, and every link names a file that exists
    sec = _figure_sections(text)
    assert 'href="figures/fig19_sine_release.pdf"' in sec["19"] and "<img" not in sec["19"]
    assert re.search(r'also as <a href="figures/fig12_controller.pdf">PDF</a>', sec["12"])
    assert "also as" not in sec["11"]


def test_a_run_asked_for_pdf_only_says_the_page_shows_its_pngs(tmp_path):
    settings = {"design": {"quick": False, "figure_formats": ["pdf"]}, "validate": {"quick": False}}
    text = _full_run(tmp_path, kinds={s: ("pdf", "png") for f in PAPER_FIGURES for s in f.files},
                     settings=settings)
    assert "asked for as PDF" in text and "wrote a PNG of each beside it" in text
    (tmp_path / "both").mkdir()
    assert "asked for as" not in _full_run(tmp_path / "both", settings={"d": {"figure_formats": ["png", "pdf"]}})


def test_report_names_no_development_tracker_and_links_the_summary_instead_of_dumping_it(tmp_path):
    text = _full_run(tmp_path)
    doc = _Doc(text)
    assert not re.search(r"issue", text, flags=re.I)
    assert not [t for t in doc.th if "issue" in t.lower()]
    assert "summary.json" in doc.hrefs and "controller.json" in doc.hrefs
    assert doc.pre == 0 and '"flexreshape_version"' not in text


def test_report_has_the_verdict_table_with_marks(tmp_path):
    text = _full_run(tmp_path, gamma=1.03)
    table = re.search(r'<table class="verdict">(.*?)</table>', text, flags=re.S).group(1)
    rows = re.findall(r"<tr><td[^>]*>(.*?)</tr>", table, flags=re.S)
    assert len(rows) == 9
    # gamma > 1; the FRF band and the coil voltage are not in this summary
    assert sum("&#10003; met" in r for r in rows) == 6
    assert "&#10007; NOT MET" in rows[0] and "0.989" in rows[0]
    assert "not computed" in rows[3] and "not computed" in rows[5]
    assert "Verdict: 6 of 9 criteria against the paper met" in text


def test_quick_banner_is_shown_for_a_quick_run_only(tmp_path):
    full = _full_run(tmp_path)
    assert 'id="quick"' not in full and "(quick)" not in full
    quick = _full_run(tmp_path, settings={"design": {"quick": True}, "validate": {"quick": True}})
    assert 'id="quick"' in quick and "not comparable with the paper" in quick
    table = re.search(r'<table class="verdict">(.*?)</table>', quick, flags=re.S).group(1)
    assert table.count("(quick)") == 9
    assert "(quick)" in re.search(r"<title>(.*?)</title>", quick).group(1)
    assert 'id="quick"' in _full_run(tmp_path, mode="quick")


def test_a_folder_of_many_outputs_is_one_link_to_the_folder(tmp_path):
    chunks = [f"recordings/identification_1/chunk_{i:06d}.npz" for i in range(40)]
    text = _full_run(tmp_path, outputs={"identify": ["models/G_exp.npz", *chunks]})
    hrefs = _Doc(text).hrefs
    assert "recordings/identification_1/" in hrefs and "models/G_exp.npz" in hrefs
    assert not [h for h in hrefs if "chunk_" in h] and "(40 files)" in text


def test_the_run_line_names_a_structure_file_other_than_the_default(tmp_path):
    assert "structure file" not in _full_run(tmp_path)
    text = _full_run(tmp_path, settings={"design": {"quick": False, "structure": "/x/steel_plate.toml"}})
    assert "structure file: <code>steel_plate.toml</code>" in text
