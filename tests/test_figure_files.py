"""Figures are written in the formats asked for, each file readable as its format, in one style."""

import xml.etree.ElementTree as ET

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from flexreshape.errors import ArgumentError  # noqa: E402
from flexreshape.figure_files import (  # noqa: E402
    DEFAULT_FIGURE_FORMATS,
    figure_formats,
    figure_style,
    run_formats,
    save_figure,
)

PNG = b"\x89PNG\r\n\x1a\n"


def _figure():
    fig = Figure(figsize=(4, 3))
    ax = fig.subplots()
    f = np.geomspace(1, 100, 50)
    ax.loglog(f, 1 / f, label="1/f")
    ax.set_xlabel("frequency (Hz)")
    ax.legend()
    return fig


def check_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG, path
    img = mpimg.imread(path)  # decoded by Pillow, not by the writer
    assert img.ndim == 3 and img.shape[0] > 100 and np.unique(img.reshape(-1, img.shape[-1]), axis=0).shape[0] > 5


def check_svg(path):
    root = ET.parse(path).getroot()
    assert root.tag in ("{http://www.w3.org/2000/svg}svg", "svg"), root.tag
    assert len(list(root.iter())) > 20  # drawn paths, not an empty document


def check_pdf(path):
    data = path.read_bytes()
    assert data.startswith(b"%PDF-") and data.rstrip().endswith(b"%%EOF") and len(data) > 1000


def test_the_pdf_embeds_truetype_fonts_not_type_3(tmp_path):
    (p,) = save_figure(_figure(), tmp_path / "f.pdf")
    data = p.read_bytes()
    assert b"/FontFile2" in data and b"/Type3" not in data


CHECK = {"png": check_png, "svg": check_svg, "pdf": check_pdf}


@pytest.mark.parametrize("formats", ["png", "svg", "pdf", "png,svg,pdf"])
def test_each_format_is_written_beside_the_others_and_is_readable_as_its_kind(tmp_path, formats):
    files = save_figure(_figure(), tmp_path / "sub" / "fig3_x.png", formats)
    assert [f.name for f in files] == [f"fig3_x.{k}" for k in formats.split(",")]
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == sorted(f.name for f in files)
    for f in files:
        CHECK[f.suffix[1:]](f)


def test_without_formats_the_suffix_of_the_path_decides(tmp_path):
    assert [f.name for f in save_figure(_figure(), tmp_path / "a.pdf")] == ["a.pdf"]
    check_pdf(tmp_path / "a.pdf")
    assert [f.name for f in save_figure(_figure(), tmp_path / "b")] == ["b.png"]
    check_png(tmp_path / "b.png")


def test_the_same_figure_gives_the_same_bytes_in_every_format(tmp_path):
    # a rerun with unchanged results must not change the hashes of the stage record
    a = save_figure(_figure(), tmp_path / "a" / "f.png", "png,svg,pdf")
    b = save_figure(_figure(), tmp_path / "b" / "f.png", "png,svg,pdf")
    for x, y in zip(a, b, strict=True):
        assert x.read_bytes() == y.read_bytes(), x.name


def test_formats_are_parsed_from_a_comma_list_in_any_case():
    assert figure_formats(None) == DEFAULT_FIGURE_FORMATS == ("png",)
    assert figure_formats("PNG, pdf") == ("png", "pdf")
    assert figure_formats(["svg", "svg", ".pdf"]) == ("svg", "pdf")


@pytest.mark.parametrize("bad", ["jpg", "", ",", "png,,pdf", "png,eps", [], [3]])
def test_bad_formats_are_refused_naming_the_accepted_ones(bad):
    with pytest.raises(ArgumentError, match="accepted: png, svg, pdf"):
        figure_formats(bad)
    with pytest.raises(ArgumentError, match="^--format"):
        figure_formats(bad, name="--format")


def test_a_run_asked_for_pdf_only_also_writes_the_png_the_report_shows():
    assert run_formats("pdf") == ("pdf", "png")
    assert run_formats("svg,pdf") == ("svg", "pdf")
    assert run_formats(None) == ("png",)


def test_the_style_sets_readable_sizes_while_the_figure_is_built():
    default = matplotlib.rcParams["legend.fontsize"]
    with figure_style():
        fig = _figure()
        legend = fig.axes[0].get_legend()
        assert legend.get_texts()[0].get_fontsize() == pytest.approx(11.0)
        assert fig.axes[0].xaxis.label.get_fontsize() == pytest.approx(12.0)
    assert matplotlib.rcParams["legend.fontsize"] == default  # nothing leaks out of the context


def test_a_path_that_is_not_a_path_is_refused():
    with pytest.raises(TypeError, match="path"):
        save_figure(_figure(), 3)


def test_a_real_stage_writes_its_figure_in_the_run_formats_and_records_them(tmp_path):
    # the twin stage (seconds): Fig. 9 as SVG and PDF, no PNG (the report shows the SVG)
    from flexreshape.pipeline import default_config, read_record, run_one
    from flexreshape.stages import default_stages

    twin = next(s for s in default_stages() if s.name == "twin")
    cfg = default_config(quick=True, figure_formats="svg,pdf")
    summary = run_one(tmp_path, twin, cfg, log=lambda m: None)
    names = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert names == ["fig09_mode_shapes.pdf", "fig09_mode_shapes.svg"]
    check_svg(tmp_path / "figures" / names[1])
    check_pdf(tmp_path / "figures" / names[0])
    rec, _ = read_record(tmp_path, "twin")
    assert rec["config"]["figure_formats"] == ["svg", "pdf"]
    assert summary["outputs"]["twin"] == [f"figures/{n}" for n in names]
    assert 'src="figures/fig09_mode_shapes.svg"' in (tmp_path / "report.html").read_text()
