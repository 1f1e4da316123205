"""How flexreshape writes a figure: one style for all of them, and the file formats a run asks for.

Every figure of the stages is drawn inside :func:`figure_style` (font sizes that stay readable when
the report scales a three-panel figure to its width) and written by :func:`save_figure`, once per
format, as ``<stem>.png``, ``<stem>.svg`` and/or ``<stem>.pdf`` side by side. The formats of a run
are its setting ``figure_formats`` (``--format`` on the command line, default PNG);
:func:`run_formats` adds the PNG that ``report.html`` shows when a run asks for PDF only.

The files are reproducible: the same figure gives the same bytes (no creation date in the PDF and
SVG metadata, fixed SVG element ids), so that a stage rerun with unchanged results leaves the
hashes of its figures, and with them its record, unchanged.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterable
from pathlib import Path

from .errors import ArgumentError

__all__ = ["FIGURE_FORMATS", "DEFAULT_FIGURE_FORMATS", "SHOWN_FORMATS", "figure_formats", "run_formats",
           "figure_style", "legend_below", "save_figure", "as_strings"]

#: The formats a figure can be written in.
FIGURE_FORMATS = ("png", "svg", "pdf")
#: The formats of a run that names none.
DEFAULT_FIGURE_FORMATS = ("png",)
#: The formats a browser shows in an ``<img>`` (the report embeds one of them).
SHOWN_FORMATS = ("png", "svg")

# Sizes in points for figures 8-14 inches wide: a report that scales a 14-inch, three-panel figure
# to its 1150-pixel column still draws a legend line 12 pixels high (matplotlib's 10-point default,
# which the figures had cut to 7 points, gave 7). Everything else stays matplotlib's default.
_STYLE = {
    "font.size": 12.0,
    "axes.titlesize": 12.5,
    "axes.labelsize": 12.0,
    "xtick.labelsize": 11.0,
    "ytick.labelsize": 11.0,
    "legend.fontsize": 11.0,
    "legend.title_fontsize": 11.0,
    "legend.framealpha": 0.85,
    "figure.titlesize": 13.5,
}

# read when a file is written: fixed SVG ids (reproducible files), TrueType fonts in the PDF (text
# that stays text in an editor, and no Type 3 fonts, which publishers refuse)
_SAVE = {"svg.hashsalt": "flexreshape", "pdf.fonttype": 42}
_METADATA = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}

_ACCEPTED = "png, svg, pdf, or a comma list such as png,pdf"


def figure_formats(value=None, *, name: str = "figure formats") -> tuple[str, ...]:
    """The figure formats that ``value`` names, checked, in its order without repeats.

    Parameters
    ----------
    value : str, sequence of str or None
        A comma list such as ``"png,pdf"`` (names in any letter case, spaces around the commas
        allowed), or a sequence of names; None gives :data:`DEFAULT_FIGURE_FORMATS`.
    name : str
        What the error message calls ``value`` (the command line: ``"--format"``).

    Returns
    -------
    tuple of str
        Lower-case names from :data:`FIGURE_FORMATS`.

    Raises
    ------
    ArgumentError
        An empty value, an empty name (``"png,"``) or a name that is not a figure format.
    """
    if value is None:
        return DEFAULT_FIGURE_FORMATS
    names = value.split(",") if isinstance(value, str) else list(value)
    out: list[str] = []
    for item in names:
        if not isinstance(item, str):
            raise ArgumentError(f"{name} {value!r}: {item!r} is not a format name; accepted: {_ACCEPTED}")
        key = item.strip().lower().lstrip(".")
        if key not in FIGURE_FORMATS:
            what = "an empty name" if not key else f"{item.strip()!r} is not a figure format"
            raise ArgumentError(f"{name} {value!r}: {what}; accepted: {_ACCEPTED}")
        if key not in out:
            out.append(key)
    if not out:
        raise ArgumentError(f"{name} {value!r}: no format named; accepted: {_ACCEPTED}")
    return tuple(out)


def run_formats(value=None) -> tuple[str, ...]:
    """The formats a run writes its figures in: those of :func:`figure_formats`, and PNG after
    them when none of them is one that ``report.html`` can show (PDF only)."""
    formats = figure_formats(value)
    return formats if any(f in SHOWN_FORMATS for f in formats) else formats + ("png",)


@contextlib.contextmanager
def figure_style():
    """The shared style of flexreshape's figures, as a context manager or a decorator.

    A ``matplotlib.rc_context`` with the font sizes of every figure (titles 12.5 pt, axis labels
    12 pt, tick labels and legends 11 pt); it must be active while the figure is built, since
    matplotlib reads the sizes when it creates the texts. Figures pass no font size of their own.
    """
    import matplotlib

    with matplotlib.rc_context(_STYLE):
        yield


def legend_below(fig, axes, *, ncol: int | None = None):
    """One legend for every panel of ``fig``, below the panels: the labelled artists of ``axes``
    (one Axes or several; a label met twice is listed once).

    For multi-panel figures whose panels share their curves (one colour per alpha): a legend per
    panel would cover the curves, at the style's sizes. ``fig`` must use the constrained layout
    (``layout="constrained"``), which makes room for the legend. ``ncol``: columns (default up
    to 4 entries per row).
    """
    seen: dict = {}
    for ax in (axes if isinstance(axes, Iterable) else [axes]):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    return fig.legend(list(seen.values()), list(seen), loc="outside lower center",
                      ncol=ncol or min(len(seen), 4))


def save_figure(fig, path, formats=None, *, dpi: float = 120) -> tuple[Path, ...]:
    """Write ``fig`` once per format beside ``path`` and close it; return the files written.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or Path
        The file's path; each format replaces its suffix (``figures/fig11_reference.png`` with
        ``("png", "pdf")`` writes ``fig11_reference.png`` and ``fig11_reference.pdf``). Its
        parent directory is created.
    formats : str, sequence of str or None
        As :func:`figure_formats`; None: the format of ``path``'s suffix when it is one, else
        :data:`DEFAULT_FIGURE_FORMATS`.
    dpi : float
        Resolution of the PNG (pixels per inch); SVG and PDF are vector files.

    Returns
    -------
    tuple of Path
        One file per format, in the order of ``formats``.

    Raises
    ------
    TypeError
        ``path`` is not a str or Path.
    ArgumentError
        A bad ``formats`` (see :func:`figure_formats`).
    """
    import matplotlib

    if not isinstance(path, str | Path):
        raise TypeError(f"path must be a str or Path, got {type(path).__name__}")
    p = Path(path)
    if formats is None:
        suffix = p.suffix.lower().lstrip(".")
        formats = (suffix,) if suffix in FIGURE_FORMATS else DEFAULT_FIGURE_FORMATS
    formats = figure_formats(formats)
    p.parent.mkdir(parents=True, exist_ok=True)
    written = []
    try:
        with matplotlib.rc_context(_SAVE):
            for fmt in formats:
                target = p.with_suffix("." + fmt)
                fig.savefig(target, format=fmt, dpi=dpi, metadata=_METADATA.get(fmt))
                written.append(target)
    finally:
        plt = sys.modules.get("matplotlib.pyplot")
        if plt is not None:  # a pyplot figure is released; a bare Figure needs nothing
            plt.close(fig)
    return tuple(written)


def as_strings(paths: Iterable) -> list[str]:
    """The files of one or several :func:`save_figure` results (a path, or tuples of paths) as strings."""
    out: list[str] = []
    for p in paths:
        if isinstance(p, str | Path):
            out.append(str(p))
        else:
            out.extend(as_strings(p))
    return out
