"""The run report: the verdict against the paper, the headline numbers, and every figure beside the paper's.

``report.html`` is read in a browser next to the run's files: a table of contents links the verdict,
the stages and each of the paper's figures; every figure fills the page width and opens at full
resolution; the raw numbers are ``summary.json``, linked, not repeated.
"""

from __future__ import annotations

import html
import re
import urllib.parse
from pathlib import Path

from .. import atomic
from ..figure_files import FIGURE_FORMATS, SHOWN_FORMATS
from .catalog import PAPER_FIGURES
from .verdict import Verdict, is_quick, verdict_line, verdicts

__all__ = ["write_report", "figure_files", "figure_formats_of", "render_report"]

# summary key, label, key of the paper's number in summary["paper"] (None: the paper prints none),
# the paper's figure the number belongs to
_ROWS = [
    ("modes_hz", "First six modes of the twin (Hz)", "modes_hz", "9"),
    ("fit_nrmse", "FRF fit NRMSE per channel (%)", "fit_nrmse", "3"),
    ("gexp_order", "Order of G_exp", "gexp_order", "3"),
    ("gamma", "Synthesis gamma (multi-model)", "gamma", "12"),
    ("gamma_per_alpha", "gamma per alpha", None, "12"),
    ("hinfsyn_gamma_per_alpha", "Full-order (hinfsyn) level per alpha", None, "12"),
    ("performance_limit", "Limit of performance: no LTI controller gets below (max over 21 alphas)", None, "13"),
    ("gamma_alpha_sweep_max", "Nominal closed-loop norm, max over 21 alphas", "gamma", "13"),
    ("controller_order", "Controller order", "controller_order", "12"),
    ("mu_peak_upper", "Robust stability: peak mu, upper bound", "mu_peak_upper", "14a"),
    ("mu_peak_lower", "Robust stability: peak mu, lower bound", None, "14a"),
    ("stability_margin", "Stability margin interval", "stability_margin", "14a"),
    ("mu_fully_certified", "mu upper bound certified between grid points", None, "14a"),
    ("settling_ratio", "Settling-time ratio open/closed loop", "settling_ratio", "19"),
    ("control_rms_v", "Control RMS per experiment (V)", "control_rms_limit_v", "17b"),
    ("coil_max_rms_v", "Coil voltage r + u, largest 1-s RMS per experiment (V)", "control_rms_limit_v", "17b"),
    ("sensor_bias_rad", "Static sensor bias, identified (rad)", "sensor_bias_rad", "2b"),
]

_STEM = re.compile(r"^fig0*(\d+)([a-z]?)_")

# a number whose text is longer than this is folded into a <details> element
_FOLD = 240
# a figure may be wider than the text column: up to the window's width less a margin, never wider
# than its own pixels, centred on the page (the three-panel figures are ~2000 px wide; at the
# text column's 1150 px their legends would shrink to a few pixels)
# a folder of more stage outputs than this is linked as the folder
_FOLDER_FILES = 6

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;font-size:16px;line-height:1.45;
 max-width:1200px;margin:0 auto;padding:1em 1.5em 4em;color:#222}
h1{font-size:1.7em;margin:.4em 0 .2em} h2{margin-top:2em;border-bottom:2px solid #ddd;padding-bottom:.2em}
h3{margin:0 0 .5em;font-size:1.2em}
a{color:#0645ad}
table{border-collapse:collapse;margin:.5em 0}
.scroll{overflow-x:auto}
td,th{border:1px solid #ccc;padding:4px 8px;vertical-align:top;text-align:left}
th{background:#f3f3f3}
td.num{font-variant-numeric:tabular-nums}
td.nw,td a{white-space:nowrap}
code{font-size:.92em}
.runline{color:#555;margin:0 0 1em}
.banner{padding:.6em 1em;margin:1em 0;border-radius:4px}
.banner.quick{background:#fff3cd;border:2px solid #d39e00}
.banner.stale{background:#fdecea;border:2px solid #c60}
.verdictline{font-size:1.1em;font-weight:600}
.mark{font-weight:700;white-space:nowrap}
.met{color:#1a7f37} .fail{color:#c62828} .na{color:#777}
nav.toc{background:#f8f8f8;border:1px solid #ddd;padding:.5em 1.2em;margin:1em 0}
nav.toc ul.figs{columns:3;column-gap:2em;padding-left:1.2em}
nav.toc li{break-inside:avoid}
section.fig{border-top:1px solid #ddd;padding-top:1em;margin-top:2em}
.cmp{display:grid;grid-template-columns:1fr 1fr;gap:1.5em;margin-bottom:.8em}
.cmp>div{background:#fafafa;border:1px solid #e3e3e3;padding:.5em 1em}
.cmp ul{padding-left:1.2em;margin:.3em 0}
.label{font-size:.8em;text-transform:uppercase;letter-spacing:.05em;color:#666;margin:0 0 .3em}
figure{margin:.8em 0;position:relative;left:50%;transform:translateX(-50%);width:max-content;
 max-width:calc(100vw - 3rem)}
figure img{max-width:100%;height:auto;display:block;border:1px solid #ddd}
figcaption{color:#555;font-size:.9em}
.top{font-size:.85em}
@media (max-width:800px){.cmp{grid-template-columns:1fr} nav.toc ul.figs{columns:1}}
"""


def _fmt(v) -> str:
    if v is None:
        return "&mdash;"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return ", ".join(f"{html.escape(str(k))}: {_fmt(x)}" for k, x in v.items() if k != "note")
    return html.escape(str(v))


def _fmt_folded(v) -> str:
    """``_fmt(v)``, folded into a ``<details>`` when long (nested per-alpha dictionaries)."""
    text = _fmt(v)
    if len(text) <= _FOLD:
        return text
    n = len(v) if isinstance(v, (dict, list, tuple)) else 0
    return f"<details><summary>{n} entries</summary>{text}</details>"


def _src(name: str) -> str:
    """An ``<img src>`` / ``<a href>`` value for ``figures/<name>``: percent-encoded, then attribute-escaped."""
    return html.escape("figures/" + urllib.parse.quote(name), quote=True)


def _anchor(label: str) -> str:
    return "fig-" + label


def _format_of(f: Path) -> str | None:
    fmt = f.suffix.lower().lstrip(".")
    return fmt if fmt in FIGURE_FORMATS else None


def figure_files(fig_dir: Path, only=None) -> dict[str, list[Path]]:
    """Our figures grouped by the paper's figure label (``fig09_x.png`` -> ``"9"``, ``fig14a_y.svg`` -> ``"14a"``),
    one file per figure: the one the report shows, its PNG, else its SVG, else its PDF (linked only).

    A figure is a stem; its files in the other formats are :func:`figure_formats_of` it.
    ``only``: the file names to consider (the figures of the valid stage records); None: all.
    """
    out: dict[str, list[Path]] = {}
    if not fig_dir.exists():
        return out
    stems: dict[str, dict[str, Path]] = {}
    for f in sorted(fig_dir.iterdir()):
        fmt = _format_of(f)
        if fmt is None or not f.is_file() or (only is not None and f.name not in only):
            continue
        stems.setdefault(f.stem, {})[fmt] = f
    for stem in sorted(stems):
        m = _STEM.match(stem)
        if m:
            files = stems[stem]
            shown = next(files[k] for k in FIGURE_FORMATS if k in files)
            out.setdefault(m.group(1) + m.group(2), []).append(shown)
    return out


def figure_formats_of(shown: Path, only=None) -> list[Path]:
    """The files of the figure ``shown`` (a file of :func:`figure_files`) in its other formats, in
    the order png, svg, pdf: the same stem in the same folder (``only``: as there)."""
    out = []
    for fmt in FIGURE_FORMATS:
        f = shown.with_suffix("." + fmt)
        if f.name != shown.name and f.is_file() and (only is None or f.name in only):
            out.append(f)
    return out


def _img(f: Path, only=None) -> str:
    """Our figure at page width, a link to the file at full resolution and to its other formats;
    a figure that has no PNG or SVG (a PDF only) is a link."""
    name = f.name
    src, alt = _src(name), html.escape(name)
    others = ", ".join(f'<a href="{_src(o.name)}">{html.escape(o.suffix.lstrip(".").upper())}</a>'
                       for o in figure_formats_of(f, only))
    also = f"; also as {others}" if others else ""
    if _format_of(f) not in SHOWN_FORMATS:
        return (f'<figure><p><a href="{src}">{alt}</a></p><figcaption>{alt} (a browser cannot show '
                f"this format inline: open the file){also}</figcaption></figure>")
    return (f'<figure><a href="{src}"><img src="{src}" alt="{alt}"></a>'
            f"<figcaption>{alt} (click for full resolution{also})</figcaption></figure>")


def _mark(v: Verdict) -> str:
    if v.met is None:
        cls, sym = "na", "&ndash;"
    else:
        cls, sym = ("met", "&#10003;") if v.met else ("fail", "&#10007;")
    return f'<span class="mark {cls}">{sym} {html.escape(v.mark)}</span>'


def _verdict_section(vs: list[Verdict]) -> str:
    rows = []
    for v in vs:
        q = html.escape(v.quantity)
        if v.figure:
            q += f' (<a href="#{_anchor(v.figure)}">Fig. {html.escape(v.figure)}</a>)'
        rows.append(f"<tr><td class='nw'>{q}</td><td class='num'>{html.escape(v.shown)}</td>"
                    f"<td class='num nw'>{html.escape(v.paper)}</td><td class='nw'>{html.escape(v.criterion)}</td>"
                    f"<td>{_mark(v)}</td><td>{html.escape(v.note)}</td></tr>")
    return (f'<section id="verdict"><h2>Verdict against the paper</h2>'
            f'<p class="verdictline">{html.escape(verdict_line(vs))}</p>'
            '<div class="scroll"><table class="verdict"><tr><th>Quantity</th><th>This run</th><th>Paper</th><th>Criterion</th>'
            f"<th>Met</th><th>Compared with the paper</th></tr>{''.join(rows)}</table></div></section>")


def _numbers_section(summary: dict) -> str:
    paper = summary.get("paper", {})
    rows = []
    for key, label, pkey, fig in _ROWS:
        ours = summary.get(key)
        ours_txt = _fmt_folded(ours) if ours is not None else "<em>not computed</em>"
        rows.append(
            f"<tr><td>{html.escape(label)}</td><td class='num'>{ours_txt}</td>"
            f"<td class='num'>{_fmt(paper.get(pkey)) if pkey else '&mdash;'}</td>"
            f'<td><a href="#{_anchor(fig)}">Fig. {html.escape(fig)}</a></td></tr>')
    return ('<section id="numbers"><h2>Headline numbers beside the paper\'s</h2>'
            '<div class="scroll"><table><tr><th>Quantity</th><th>This run</th><th>Paper</th><th>Figure</th></tr>'
            f"{''.join(rows)}</table></div></section>")


def _stages_section(summary: dict, stages) -> str:
    about = {s.name: s.description for s in stages}
    status = summary.get("stages") or {}
    reasons = summary.get("stage_reasons") or {}
    runtime = summary.get("runtime_s") or {}
    names = list(status) or [s.name for s in stages]
    rows = "".join(
        f"<tr><td>{html.escape(str(n))}</td><td>{html.escape(str(about.get(n) or ''))}</td>"
        f"<td>{html.escape(str(status.get(n, 'not run')))}</td><td>{html.escape(str(reasons.get(n) or ''))}</td>"
        f"<td class='num'>{_fmt(runtime.get(n))}</td></tr>"
        for n in names)
    return ('<section id="stages"><h2>Stages</h2><div class="scroll"><table><tr><th>Stage</th><th>What it does</th>'
            f"<th>Status</th><th>Reason</th><th>Runtime (s)</th></tr>{rows}</table></div></section>")


def _figure_sections(summary: dict, files: dict[str, list[Path]], vs: list[Verdict], only=None) -> str:
    out = []
    for fig in PAPER_FIGURES:
        ours = files.get(fig.label, [])
        marks = "".join(f"<li>{html.escape(v.quantity)} {html.escape(v.criterion)}: {_mark(v)}</li>"
                        for v in vs if v.figure == fig.label)
        nums = "".join(f"<li><code>{html.escape(k)}</code>: {_fmt_folded(summary.get(k))}</li>"
                       for k in fig.summary_keys if k in summary)
        ours_box = (f"<ul>{marks}</ul>" if marks else "") + (f"<ul>{nums}</ul>" if nums else "")
        body = ""
        if fig.diagram:
            ours_box = (f"<p><em>Diagram or photo in the paper; its equivalent here:</em> "
                        f"{html.escape(fig.diagram)}</p>{ours_box}")
        elif ours:
            body = "".join(_img(f, only) for f in ours)
        else:
            body = ("<p><em>not produced by this run</em> (its stage has no current result: see the "
                    '<a href="#stages">stage table</a>)</p>')
        out.append(
            f'<section class="fig" id="{_anchor(fig.label)}"><h3>Fig. {html.escape(fig.label)}: '
            f"{html.escape(fig.caption)}</h3>"
            f'<div class="cmp"><div><p class="label">The paper</p><p>{html.escape(fig.paper_result)}</p></div>'
            f'<div><p class="label">This run</p>{ours_box or "<p>no numbers: the figure below</p>"}</div></div>'
            f'{body}<p class="top"><a href="#contents">back to contents</a></p></section>')
    return "".join(out)


def _formats_note(summary: dict) -> str:
    """What the page shows when the run's figures were asked for in formats a browser cannot show inline."""
    asked = sorted({tuple(c["figure_formats"]) for c in (summary.get("settings") or {}).values()
                    if isinstance(c, dict) and isinstance(c.get("figure_formats"), list | tuple)
                    and c["figure_formats"]})
    hidden = [a for a in asked if not any(f in SHOWN_FORMATS for f in a)]
    if not hidden:
        return ""
    names = " / ".join(",".join(a).upper() for a in hidden)
    return (f"<p>The figures were asked for as {html.escape(names)} (<code>--format</code>), which a "
            "browser does not show inside a page: the run wrote a PNG of each beside it for this page, "
            "and each figure links its file.</p>")


def _verified_figures(summary: dict) -> set[str]:
    """Names of the figures that valid stage records list as their outputs."""
    return {rel.split("/", 1)[1] for outs in (summary.get("outputs") or {}).values() for rel in outs or ()
            if isinstance(rel, str) and rel.startswith("figures/") and rel.count("/") == 1}


def _quick_banner(summary: dict) -> str:
    if not is_quick(summary):
        return ""
    return ('<div class="banner quick" id="quick"><b>Quick run.</b> This run used the quick settings '
            "(<code>--quick</code>): the paper's identification records, a shorter design and analysis "
            "and shorter closed-loop records. Its numbers are not all comparable with the paper's: "
            "every verdict below is marked (quick), and its note says why where it is not.</div>")


def _status_banner(summary: dict) -> str:
    stages = summary.get("stages") or {}
    bad = [n for n, s in stages.items() if s not in ("done", "cached")]
    if not bad:
        return ""
    reasons = summary.get("stage_reasons") or {}
    items = "".join(f"<li><b>{html.escape(n)}</b>: {html.escape(str(stages[n]))}"
                    f"{' &mdash; ' + html.escape(str(reasons[n])) if reasons.get(n) else ''}</li>" for n in bad)
    return ("<div class='banner stale'><p><b>Not every stage has a current "
            "result.</b> Numbers and figures of these stages are not shown (they are not "
            f"current):</p><ul>{items}</ul></div>")


def _toc(vs: list[Verdict], extra: bool) -> str:
    figs = []
    for fig in PAPER_FIGURES:
        mine = [v for v in vs if v.figure == fig.label and v.met is not None]
        sym = ""
        if mine:
            ok = all(v.met for v in mine)
            sym = f' <span class="mark {"met" if ok else "fail"}">{"&#10003;" if ok else "&#10007;"}</span>'
        short = html.escape(fig.caption)
        if len(fig.caption) > 48:
            short = html.escape(fig.caption[:46].rsplit(" ", 1)[0]) + " &hellip;"
        figs.append(f'<li><a href="#{_anchor(fig.label)}">Fig. {html.escape(fig.label)}</a> {short}{sym}</li>')
    return ('<nav class="toc" id="contents"><b>Contents</b><ul>'
            '<li><a href="#verdict">Verdict against the paper</a></li>'
            '<li><a href="#numbers">Headline numbers</a></li>'
            '<li><a href="#stages">Stages</a></li>'
            f'<li><a href="#figures">Figures beside the paper\'s</a><ul class="figs">{"".join(figs)}</ul></li>'
            + ('<li><a href="#other-figures">Other figures</a></li>' if extra else "")
            + '<li><a href="#files">Files of this run</a> (summary.json and the stage outputs)</li>'
            "</ul></nav>")


def _link(rel: str, text: str) -> str:
    return f'<a href="{html.escape(urllib.parse.quote(rel), quote=True)}">{html.escape(text)}</a>'


def _output_links(rels: list[str]) -> str:
    """Links to a stage's outputs; a folder of more than ``_FOLDER_FILES`` files is one link to the folder."""
    folders: dict[str, list[str]] = {}
    for rel in rels:
        folders.setdefault(rel.rpartition("/")[0], []).append(rel)
    items = []
    for folder, names in folders.items():
        if folder and len(names) > _FOLDER_FILES:
            items.append(_link(folder + "/", f"{folder}/") + f" ({len(names)} files)")
        else:
            items.extend(_link(rel, rel) for rel in names)
    return ", ".join(items)


def _files_section(summary: dict) -> str:
    rows = ""
    for stage, outs in (summary.get("outputs") or {}).items():
        rels = [r for r in outs or () if isinstance(r, str) and not r.startswith("figures/")]
        if rels:
            rows += f"<tr><td>{html.escape(str(stage))}</td><td>{_output_links(rels)}</td></tr>"
    return ('<section id="files"><h2>Files of this run</h2>'
            '<p>Every number of this page, and more, is in <a href="summary.json">summary.json</a> '
            "(the numbers of the valid stage records, the settings of each stage and the paper's numbers).</p>"
            + (f"<table><tr><th>Stage</th><th>Its outputs (besides the figures)</th></tr>{rows}</table>"
               if rows else "") + "</section>")


def render_report(summary: dict, stages, fig_dir: Path) -> str:
    """The report's HTML for ``summary`` with the figures found in ``fig_dir`` (see ``write_report``)."""
    vs = verdicts(summary)
    only = _verified_figures(summary)
    files = figure_files(Path(fig_dir), only=only)
    known = {f.label for f in PAPER_FIGURES}
    extra_html = "".join(_img(f, only) for lab, fs in files.items() if lab not in known for f in fs)
    mode = "quick (shorter design, analysis and validation)" if is_quick(summary) else "full"
    structures = sorted({str(c["structure"]) for c in (summary.get("settings") or {}).values()
                         if isinstance(c, dict) and c.get("structure")})
    runline = (f"flexreshape {html.escape(str(summary.get('flexreshape_version', '')))} &middot; run mode: "
               f"{mode}"
               + "".join(f" &middot; structure file: <code>{html.escape(Path(p).name)}</code>" for p in structures)
               + ' &middot; raw numbers: <a href="summary.json">summary.json</a>')
    return f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>flexreshape run{' (quick)' if is_quick(summary) else ''}</title><style>{_CSS}</style></head><body>
<h1>flexreshape: the paper's design cycle on the digital twin</h1>
<p class="runline">{runline}</p>
{_quick_banner(summary)}
{_status_banner(summary)}
{_toc(vs, bool(extra_html))}
{_verdict_section(vs)}
{_numbers_section(summary)}
{_stages_section(summary, stages)}
<section id="figures"><h2>Figures beside the paper's</h2>
<p>For each of the paper's figures: its number and caption, the result the paper states, and beside it what
this run computed, with marks where a verdict belongs to the figure. Below: the same figure regenerated from
the digital twin by this run (click a figure to open it at full resolution).</p>
{_formats_note(summary)}
{_figure_sections(summary, files, vs, only)}</section>
{'<section id="other-figures"><h2>Other figures</h2>' + extra_html + '</section>' if extra_html else ''}
{_files_section(summary)}
</body></html>"""


def write_report(ctx, summary: dict, stages) -> Path:
    """Write ``report.html`` in the run directory: verdict, headline numbers, stages, figures beside the paper's.

    Only what ``summary`` holds is shown: its numbers (from valid stage records) and the figures
    listed in its ``outputs``; a stage without a current result is listed with its reason. The
    verdict table is ``report.verdict.verdicts(summary)``; a quick run (``report.verdict.is_quick``)
    gets a banner saying its numbers are not comparable with the paper's.

    Parameters
    ----------
    ctx : pipeline.Context
        Its ``out`` is the run directory (``figures/`` is read from there, ``report.html`` written there).
    summary : dict
        The content of summary.json.
    stages : sequence of pipeline.Stage
        Stage definitions (their descriptions); the stage table follows ``summary["stages"]``.

    Returns
    -------
    Path of the report.
    """
    out = Path(ctx.out)
    path = out / "report.html"
    atomic.write_text(path, render_report(summary, stages, out / "figures"), fsync=False)
    return path
