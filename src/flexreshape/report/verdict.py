"""The run judged against the paper: each headline number, the paper's value, the criterion, met or not.

One function decides (``verdicts``); the report (``report/html.py``) shows its table with marks
and the command line prints ``format_verdicts`` at the end of a run, so both say the same thing.

The criteria are the paper's own claims:

- gamma < 1: "any controller for which gamma < 1 satisfies the robust performance and stability
  requirements" (§3.3, eq. 27); the paper reaches 0.989.
- peak upper bound of mu < 1: robustly stable for the modelled uncertainty (§3.4, Fig. 14a); the
  paper's bound stays below 0.56, so its loop tolerates 1/0.56 = 1.78 times the uncertainty.
- settling-time ratio >= 100 at alpha = 1: "settles back to equilibrium almost 100 times faster"
  (§4.2, Fig. 19).
- control and coil voltage below 0.1 V RMS: the coil's damage limit (§3.1 item 4, Fig. 17b).
- FRF fit NRMSE within ``NRMSE_TOLERANCE`` points of the paper's "averaged around 98 %" (§2.2).
- orders 14 (G_exp, §2.2) and 6 (K, Fig. 12): equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .paper import PAPER

__all__ = ["Verdict", "verdicts", "format_verdicts", "verdict_line", "is_quick", "NRMSE_TOLERANCE"]

NRMSE_TOLERANCE = 1.0
"""Percentage points the mean fit NRMSE may fall below the paper's 98 % and still count as met."""


@dataclass(frozen=True)
class Verdict:
    """One headline number against the paper.

    Attributes
    ----------
    quantity : str
        What is judged, e.g. ``"Synthesis level gamma"``.
    value : float or None
        The number the criterion is applied to; None when the run has not computed it.
    shown : str
        The run's value as a reader sees it (units included).
    paper : str
        What the paper states.
    criterion : str
        The condition for ``met``, e.g. ``"< 1"``.
    met : bool or None
        Whether the criterion holds; None when there is no value to judge.
    note : str
        How the value compares with the paper's, where that says more than met / not met.
    figure : str
        The paper's figure the number belongs to (its label, e.g. ``"14a"``), or ``""``.
    key : str
        The summary.json key the value comes from.
    quick : bool
        The run used the quick settings (``--quick``); ``note`` then says why the value is not
        comparable with the paper's, where it is not.
    """

    quantity: str
    value: float | None
    shown: str
    paper: str
    criterion: str
    met: bool | None
    note: str = ""
    figure: str = ""
    key: str = ""
    quick: bool = False

    @property
    def mark(self) -> str:
        """``met``, ``NOT MET`` or ``not computed``, with `` (quick)`` for a quick run."""
        word = "not computed" if self.met is None else ("met" if self.met else "NOT MET")
        return word + (" (quick)" if self.quick else "")


def is_quick(summary: dict) -> bool:
    """Whether the run was quick: ``summary["mode"] == "quick"`` or any stage's settings say quick."""
    if summary.get("mode") == "quick":
        return True
    settings = summary.get("settings")
    if not isinstance(settings, dict):
        return False
    return any(isinstance(s, dict) and s.get("quick") is True for s in settings.values())


def _number(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _numbers(v) -> list[float] | None:
    """Every number in a nested list / dict of numbers, in order, or None if a leaf is not a finite number."""
    if isinstance(v, dict):
        v = list(v.values())
    if isinstance(v, (list, tuple)):
        parts = [_numbers(x) for x in v]
        return None if not parts or None in parts else [n for p in parts for n in p]
    n = _number(v)
    return None if n is None else [n]


def _at_alpha(table, alpha: float):
    """``table[k]`` for the key ``k`` that reads as ``alpha`` ("1", "1.0", "+1.00"), or None."""
    if not isinstance(table, dict):
        return None
    for k, v in table.items():
        try:
            if float(k) == alpha:
                return v
        except (TypeError, ValueError):
            continue
    return None


# Why a quick run's number is not comparable with the paper's (docs/getting-started.md, "Quick
# mode"); the identification (full records) and the orders are the full run's
_QUICK_WHY = {
    "gamma": "quick: fewer design plants and iterations than the full run (recipe [quick.*]), "
             "so gamma lies above the full run's",
    "mu_peak_upper": "quick: the sweep has fewer alphas and frequencies than the full run's",
    "settling_ratio": "quick: the release of the quick design, whose gamma is not the full run's",
    "control_rms_v": "quick: closed-loop records 1/16 of the paper's length",
    "coil_max_rms_v": "quick: closed-loop records 1/16 of the paper's length",
}


def _verdict(quantity, raw, value, shown, paper, criterion, test, *, note="", figure="", key="", quick=False):
    """A Verdict; ``raw`` present but not a number gives ``met=None`` with the raw value shown."""
    if quick and key in _QUICK_WHY:
        note = f"{note}; {_QUICK_WHY[key]}" if note else _QUICK_WHY[key]
    if value is None:
        shown = "not computed" if raw is None else f"not a number: {raw!r}"
        return Verdict(quantity, None, shown, paper, criterion, None, "", figure, key, quick)
    return Verdict(quantity, value, shown, paper, criterion, bool(test(value)), note, figure, key, quick)


def _gamma(summary, quick):
    raw = summary.get("gamma")
    g = _number(raw)
    paper = PAPER["gamma"]
    note = ""
    if g is not None:
        rel = g / paper - 1
        note = f"{abs(rel):.1%} {'above' if rel > 0 else 'below'} the paper's {paper:g}"
    return _verdict("gamma (synthesis level)", raw, g, f"{g:.4g}" if g is not None else "",
                    f"{paper:g}", "< 1", lambda v: v < 1, note=note, figure="12", key="gamma", quick=quick)


def _mu(summary, quick):
    raw = summary.get("mu_peak_upper")
    mu = _number(raw)
    paper = PAPER["mu_peak_upper"]
    note = ""
    if mu is not None:
        theirs = f"the paper's bound {paper:g} gives {1 / paper:.2f}x"
        if mu < 1:
            margin = f"stable up to {1 / mu:.2f}x the modelled uncertainty" if mu > 0 else "stable for any size"
            note = f"{mu / paper:.2f} times the paper's {paper:g}: {margin}; {theirs}"
        else:
            note = f"{1 / mu:.2f}x the modelled uncertainty can destabilise the loop; {theirs}"
        if summary.get("mu_fully_certified") is False:
            note += "; the bound is not certified between grid points"
    return _verdict("peak mu, upper bound", raw, mu, f"{mu:.4g}" if mu is not None else "",
                    f"< {paper:g}", "< 1 (robustly stable)", lambda v: v < 1, note=note, figure="14a",
                    key="mu_peak_upper", quick=quick)


def _settling(summary, quick):
    raw = _at_alpha(summary.get("settling_ratio"), 1.0)
    r = _number(raw)
    paper = _number(_at_alpha(PAPER["settling_ratio"], 1.0))
    note = f"{r / paper:.2f} times the paper's ~{paper:g}x" if r is not None and paper else ""
    return _verdict("settling ratio at alpha = 1", raw, r,
                    f"{r:.3g}x" if r is not None else "", f"~{paper:g}x",
                    f">= {paper:g}", lambda v: v >= paper, note=note, figure="19", key="settling_ratio",
                    quick=quick)


FRF_BAND_MIN = 0.95  # the fraction of coherent points whose measured FRF lies in the predicted band


def _frf_band(summary, quick):
    raw = summary.get("frf_band_coverage_gexp")
    worst, where, outer = None, "", None
    if isinstance(raw, dict):
        for alpha, rows in raw.items():
            for row in rows if isinstance(rows, list) else ():
                v = _number(row.get("fraction_in_band")) if isinstance(row, dict) else None
                if v is not None and (worst is None or v < worst):
                    worst, where = v, f" (alpha {alpha}, r{{{int(row.get('channel', 0)) + 1}}})"
    floor, outer = _certified_band(summary)
    note = ""
    if worst is not None:
        note = ("smallest fraction over alphas and channels of the coherent points whose 95 % interval "
                "meets the sampled band of G_exp's epsilon-set")
        if outer is not None:
            note += f"; certified: no member of the set explains more than {outer:.0%} of them"
            if outer < FRF_BAND_MIN:
                note += " (unreachable with this model at this epsilon)"
            if floor:
                note += f"; {FRF_BAND_MIN:.0%} needs epsilon > {floor:g}"
        note += " (docs/validation.md)"
    return _verdict("closed-loop FRFs in the predicted band, 5-80 Hz", raw, worst,
                    f"{worst:.0%} of points{where}" if worst is not None else "", "excellent agreement",
                    f">= {FRF_BAND_MIN:.0%}", lambda v: v >= FRF_BAND_MIN, note=note, figure="16",
                    key="frf_band_coverage_gexp", quick=quick)


def _certified_band(summary):
    """(largest epsilon floor, smallest certified fraction at the first epsilon) over alphas and
    channels of ``frf_band_epsilon_floor_gexp``; None for what is absent."""
    raw = summary.get("frf_band_epsilon_floor_gexp")
    rows = [row for rows in raw.values() if isinstance(rows, list) for row in rows
            if isinstance(row, dict)] if isinstance(raw, dict) else []
    floors = [f for f in (_number(r.get("floor")) for r in rows) if f is not None]
    firsts = [_number(r["max_fraction"][0]) for r in rows
              if isinstance(r.get("max_fraction"), (list, tuple)) and r["max_fraction"]]
    firsts = [f for f in firsts if f is not None]
    return (max(floors) if floors else None), (min(firsts) if firsts else None)


def _rms(summary, quick, key, quantity):
    raw = summary.get(key)
    values = _numbers(raw)
    peak = max(values) if values else None
    limit = _number(summary.get("rms_limit_v")) or PAPER["control_rms_limit_v"]
    where = ""
    if isinstance(raw, dict) and values:
        where = next((f" ({k})" for k, v in raw.items() if peak in (_numbers(v) or ())), "")
    return _verdict(quantity, None if raw is None else raw, peak,
                    f"{peak:.3g} V{where}" if peak is not None else "", f"< {limit:g} V", f"< {limit:g} V",
                    lambda v: v < limit, note=f"{peak / limit:.0%} of the limit" if peak is not None else "",
                    figure="17b", key=key, quick=quick)


def _nrmse(summary, quick):
    raw = summary.get("fit_nrmse")
    values = _numbers(raw)
    mean = sum(values) / len(values) if values else None
    paper = PAPER["fit_nrmse"]
    floor = paper - NRMSE_TOLERANCE
    shown = ""
    if values:
        shown = f"{mean:.2f} % ({' / '.join(f'{v:.1f}' for v in values)})"
    return _verdict("fit NRMSE, mean", raw, mean, shown, f"~{paper:g} %",
                    f">= {floor:g} %", lambda v: v >= floor,
                    note=f"{mean - paper:+.2f} points against the paper's {paper:g} %" if mean is not None else "",
                    figure="3", key="fit_nrmse", quick=quick)


def _order(summary, quick, key, quantity, figure):
    raw = summary.get(key)
    n = _number(raw)
    paper = PAPER[key]
    return _verdict(quantity, raw, n, f"{n:g}" if n is not None else "", f"{paper:g}", f"= {paper:g}",
                    lambda v: v == paper, figure=figure, key=key, quick=quick)


def verdicts(summary: dict) -> list[Verdict]:
    """Judge a run's headline numbers against the paper's claims.

    Parameters
    ----------
    summary : dict
        The content of summary.json (numbers of the valid stage records, ``settings`` per stage,
        optionally ``mode``); a number the run has not computed gives a verdict with ``met=None``.

    Returns
    -------
    list of Verdict
        In this order: gamma, mu peak upper bound, settling ratio at alpha = 1, closed-loop FRFs in
        the predicted band (Fig. 16), control RMS, coil voltage RMS, fit NRMSE, G_exp order,
        controller order. Every one carries ``quick=True`` when the run was quick
        (``is_quick``), and its note says why where the quick settings make the number not
        comparable with the paper's.

    References
    ----------
    Paper §2.2 (NRMSE ~98 %, order 14), §3.3 (gamma < 1; 0.989), Fig. 12 (order 6), §3.4 and
    Fig. 14a (mu < 0.56), Fig. 16 (agreement of measured and predicted FRFs), §3.1 item 4 and Fig. 17b (0.1 V RMS), §4.2 and Fig. 19 (~100x).
    """
    if not isinstance(summary, dict):
        raise TypeError(f"verdicts: summary must be the dict of summary.json, got {type(summary).__name__}")
    quick = is_quick(summary)
    return [
        _gamma(summary, quick),
        _mu(summary, quick),
        _settling(summary, quick),
        _frf_band(summary, quick),
        _rms(summary, quick, "control_rms_v", "control RMS, largest"),
        _rms(summary, quick, "coil_max_rms_v", "coil voltage RMS, largest 1 s"),
        _nrmse(summary, quick),
        _order(summary, quick, "gexp_order", "G_exp order", "3"),
        _order(summary, quick, "controller_order", "controller order", "12"),
    ]


def verdict_line(vs: list[Verdict]) -> str:
    """One sentence: how many criteria the run meets, which it does not, and whether it was quick."""
    met = [v for v in vs if v.met]
    failed = [v.quantity for v in vs if v.met is False]
    absent = [v.quantity for v in vs if v.met is None]
    line = f"Verdict: {len(met)} of {len(vs)} criteria against the paper met"
    if failed:
        line += "; not met: " + "; ".join(failed)
    if absent:
        line += "; not computed: " + "; ".join(absent)
    if any(v.quick for v in vs):
        line += ". Quick run: the notes say which numbers are not comparable with the paper's"
    return line + "."


def format_verdicts(vs: list[Verdict]) -> str:
    """The verdict table as plain text (for the terminal), ending with ``verdict_line``.

    Columns: quantity, this run, paper, criterion, verdict; each note on its own line below the table.
    """
    head = ("Quantity", "This run", "Paper", "Criterion", "Verdict")
    rows = [(v.quantity, v.shown, v.paper, v.criterion, v.mark) for v in vs]
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]

    def line(r):
        return "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()

    out = [line(head), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in rows]
    notes = [f"  {v.quantity}: {v.note}" for v in vs if v.note]
    if notes:
        out += ["", "Notes:", *notes]
    out += ["", verdict_line(vs)]
    return "\n".join(out)
