"""Writers of the validation figures of the paper (PNG, SVG or PDF): Figs. 16, 17a, 17b and 19.

Gains are plotted in dB re 1 rad/V against frequency in Hz on a log axis; coherence on a linear
axis below; ASDs in V/sqrt(Hz) on log axes with the CRMS (V) on a second axis. The figures are
built as ``matplotlib.figure.Figure`` objects (no pyplot state, no backend switch) in the shared
style and written by :func:`flexreshape.figure_files.save_figure`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from flexreshape.errors import ArgumentError
from flexreshape.figure_files import figure_style, legend_below, save_figure

from .frf import ClosedLoopFRF
from .prediction import PredictedResponse
from .release import SineRelease
from .spectra import ControlSpectrum

__all__ = ["figure16_closed_loop_frfs", "figure17a_model_comparison", "figure17b_control_spectra",
           "figure19_sine_release"]


def _db(x):
    return 20 * np.log10(np.maximum(np.abs(x), 1e-300))


def _db_limits(gains, margin_db: float = 10.0):
    """Axis limits (dB) around measured gains: 1st percentile - margin to maximum + margin."""
    g = np.concatenate([_db(x) for x in gains if np.size(x)]) if gains else np.zeros(1)
    g = g[np.isfinite(g) & (g > -1000)]
    if g.size == 0:
        return -100.0, 0.0
    return float(np.percentile(g, 1) - margin_db), float(np.max(g) + margin_db)


def _colors(n):
    return matplotlib.colormaps["viridis"](np.linspace(0.05, 0.9, max(n, 1)))


def _path(path):
    if not isinstance(path, (str, Path)):
        raise TypeError(f"path must be a str or Path, got {type(path).__name__}")
    return Path(path)


def _band_mask(f, f_range):
    lo, hi = f_range
    return (f >= lo) & (f <= hi)


def _check_range(f_range_hz):
    lo, hi = (float(v) for v in f_range_hz)
    if not (0 < lo < hi and np.isfinite(hi)):
        raise ArgumentError(f"f_range_hz must be (lo, hi) with 0 < lo < hi, got {f_range_hz!r}")
    return lo, hi


@figure_style()
def figure16_closed_loop_frfs(path, measured: Mapping[float, ClosedLoopFRF],
                              predicted: Mapping[float, PredictedResponse], *,
                              f_range_hz=(5.0, 200.0), formats=None) -> tuple[Path, ...]:
    """Fig. 16: measured closed-loop FRFs r{i} -> y with coherence against the predicted band.

    Parameters
    ----------
    path : str or Path
        The figure file (its suffix is replaced by each format's).
    measured : mapping alpha -> ClosedLoopFRF
    predicted : mapping alpha -> PredictedResponse
        Same alphas; the band is the min/max gain over the uncertain samples and the nominal.
    f_range_hz : (float, float)
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.

    Raises
    ------
    TypeError, ArgumentError
        Wrong types, mismatched alphas, bad range.

    References
    ----------
    Paper §4.2, Fig. 16.
    """
    p = _path(path)
    lo, hi = _check_range(f_range_hz)
    if set(map(float, measured)) != set(map(float, predicted)):
        raise ArgumentError(f"measured and predicted must have the same alphas, got "
                         f"{sorted(measured)} and {sorted(predicted)}")
    alphas = sorted(measured)
    for a in alphas:
        if not isinstance(measured[a], ClosedLoopFRF) or not isinstance(predicted[a], PredictedResponse):
            raise TypeError("measured values must be ClosedLoopFRF and predicted PredictedResponse")
    fig = Figure(figsize=(13, 8.2), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    cols = _colors(len(alphas))
    for ch in (0, 1):
        ax, axc = axes[0, ch], axes[1, ch]
        for a, c in zip(alphas, cols, strict=True):
            m, pr = measured[a], predicted[a]
            gmin, gmax = pr.gain_band
            mp = _band_mask(pr.f_hz, (lo, hi))
            ax.fill_between(pr.f_hz[mp], _db(gmin[mp, ch]), _db(gmax[mp, ch]), color=c, alpha=0.25, lw=0)
            ax.semilogx(pr.f_hz[mp], _db(pr.T_ry[mp, ch]), "--", color=c, lw=0.6)
            mm = _band_mask(m.f_hz, (lo, hi))
            ax.semilogx(m.f_hz[mm], _db(m.frf[mm, ch]), color=c, lw=1.0, label=f"measured, alpha = {a:+g}")
            axc.semilogx(m.f_hz[mm], m.coherence[mm, ch], ":", color=c, lw=0.9)
        ax.fill_between([], [], [], color="grey", alpha=0.3, label=f"predicted band, |Delta| <= {pr.epsilon:g}")
        ax.plot([], [], "--", color="grey", lw=0.8, label="predicted nominal")
        ax.set_ylim(*_db_limits([measured[a].frf[_band_mask(measured[a].f_hz, (lo, hi)), ch] for a in alphas]))
        ax.set_title(f"({'ab'[ch]}) closed loop r{{{ch + 1}}} -> y")
        ax.set_ylabel("gain (dB re 1 rad/V)")
        ax.grid(True, which="both", alpha=0.3)
        axc.set_ylabel("coherence (-)")
        axc.set_ylim(0, 1.05)
        axc.set_xlabel("frequency (Hz)")
        axc.grid(True, which="both", alpha=0.3)
        axc.set_xlim(lo, hi)
    legend_below(fig, axes[0, 0], ncol=4)
    fig.suptitle("Fig. 16 - measured closed-loop FRFs with coherence (dotted) against the predicted nominal "
                 "(dashed) and uncertain band (shaded)")
    return save_figure(fig, p, formats)


@figure_style()
def figure16_band_detail(path, measured: ClosedLoopFRF, predicted: PredictedResponse, *, f_range_hz=(5.0, 80.0),
                         formats=None) -> tuple[Path, ...]:
    """Fig. 16 in detail at one alpha: measured gain relative to the nominal prediction, against the
    sampled band and the certified outer band of the epsilon-set.

    Parameters
    ----------
    path : str or Path
    measured : ClosedLoopFRF
    predicted : PredictedResponse
        With ``T_ry_radius`` (``certified_band_radius``) on the frequencies shown.
    f_range_hz : (float, float)
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path

    Raises
    ------
    TypeError, ArgumentError
        Wrong types, a prediction without radius, bad range.

    References
    ----------
    Paper §4.2, Fig. 16; ``validation.band`` (the band metric).
    """
    p = _path(path)
    lo, hi = _check_range(f_range_hz)
    if not isinstance(measured, ClosedLoopFRF) or not isinstance(predicted, PredictedResponse):
        raise TypeError("measured must be a ClosedLoopFRF and predicted a PredictedResponse")
    if predicted.T_ry_radius is None:
        raise ArgumentError("predicted has no T_ry_radius (certified_band_radius) to draw")
    mp = _band_mask(predicted.f_hz, (lo, hi)) & np.all(np.isfinite(predicted.T_ry_radius), axis=1)
    f = predicted.f_hz[mp]
    fig = Figure(figsize=(13, 5.6), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    gmin, gmax = predicted.gain_band
    olo, ohi = predicted.outer_band
    with np.errstate(divide="ignore"):
        for ch, ax in enumerate(axes):
            nom = np.abs(predicted.T_ry[mp, ch])
            def rel(g, nom=nom):
                return 20 * np.log10(g / nom)

            ax.fill_between(f, np.maximum(rel(olo[mp, ch]), -60), rel(ohi[mp, ch]), color="tab:orange", alpha=0.25,
                            lw=0, label=f"certified band of the whole set, |Delta| <= {predicted.epsilon:g}")
            ax.fill_between(f, rel(gmin[mp, ch]), rel(gmax[mp, ch]), color="tab:blue", alpha=0.35, lw=0,
                            label=f"sampled band, {predicted.T_ry_samples.shape[0]} members")
            fm = np.interp(np.log(f), np.log(measured.f_hz[measured.f_hz > 0]),
                           np.abs(measured.frf[measured.f_hz > 0, ch]))
            ax.semilogx(f, rel(fm), color="black", lw=0.8, label="measured")
            ax.axhline(0.0, color="grey", ls="--", lw=0.8, label="predicted nominal")
            ax.set_title(f"({'ab'[ch]}) r{{{ch + 1}}} -> y at alpha = {predicted.alpha:+g}")
            ax.set_xlabel("frequency (Hz)")
            ax.set_xlim(lo, hi)
            ticks = [t for t in (5, 10, 20, 40, 80, 160) if lo <= t <= hi]
            ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("gain relative to the nominal prediction (dB)")
    axes[0].set_ylim(-2.0, 2.0)
    legend_below(fig, axes[0], ncol=4)
    fig.suptitle(f"Fig. 16 in detail - measured gain over the nominal prediction against the "
                 f"{predicted.epsilon:.0%} set's sampled and certified bands")
    return save_figure(fig, p, formats)


@figure_style()
def figure17a_model_comparison(path, measured: ClosedLoopFRF, predicted: Mapping[str, PredictedResponse], *,
                               channel: int = 0, f_range_hz=(5.0, 200.0), formats=None) -> tuple[Path, ...]:
    """Fig. 17a: measured r{1} -> y at one alpha against the predictions of several plant models.

    Parameters
    ----------
    path : str or Path
    measured : ClosedLoopFRF
        Paper: alpha = -1.
    predicted : mapping label -> PredictedResponse
        E.g. {"G_exp": ..., "G_sys": ...}; nominal line and uncertain band per model.
    channel : int
        Reference channel (0 is r{1}).
    f_range_hz : (float, float)
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.

    Raises
    ------
    TypeError, ArgumentError
        Wrong types, bad channel or range, empty predictions.

    References
    ----------
    Paper §4.2, Fig. 17a.
    """
    p = _path(path)
    lo, hi = _check_range(f_range_hz)
    if not isinstance(measured, ClosedLoopFRF):
        raise TypeError(f"measured must be a ClosedLoopFRF, got {type(measured).__name__}")
    if not predicted:
        raise ArgumentError("predicted is empty")
    if channel not in (0, 1):
        raise ArgumentError(f"channel must be 0 or 1, got {channel!r}")
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    ax = fig.subplots()
    mm = _band_mask(measured.f_hz, (lo, hi))
    ax.semilogx(measured.f_hz[mm], _db(measured.frf[mm, channel]), "k", lw=1.0, label="measured (twin)")
    for (label, pr), c in zip(predicted.items(), ["tab:blue", "tab:red", "tab:green", "tab:orange"], strict=False):
        if not isinstance(pr, PredictedResponse):
            raise TypeError(f"predicted[{label!r}] must be a PredictedResponse, got {type(pr).__name__}")
        mp = _band_mask(pr.f_hz, (lo, hi))
        gmin, gmax = pr.gain_band
        ax.fill_between(pr.f_hz[mp], _db(gmin[mp, channel]), _db(gmax[mp, channel]), color=c, alpha=0.2, lw=0)
        ax.semilogx(pr.f_hz[mp], _db(pr.T_ry[mp, channel]), color=c, lw=1.2, ls="--",
                    label=f"predicted with {label} (nominal; band |Delta| <= {pr.epsilon:g})")
    ax.set_xlim(lo, hi)
    ax.set_ylim(*_db_limits([measured.frf[mm, channel]]))
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("gain (dB re 1 rad/V)")
    ax.set_title(f"Fig. 17a - closed loop r{{{channel + 1}}} -> y at alpha = {measured.alpha:+g}: "
                 "measured vs predicted by two models")
    ax.grid(True, which="both", alpha=0.3)
    legend_below(fig, ax, ncol=1)
    return save_figure(fig, p, formats)


@figure_style()
def figure17b_control_spectra(path, measured: Mapping[float, ControlSpectrum],
                              predicted: Mapping[float, ControlSpectrum], *, channel: int = 0,
                              f_range_hz=(0.5, 1000.0), formats=None) -> tuple[Path, ...]:
    """Fig. 17b: predicted (solid) and measured (dotted) ASD and CRMS of the control signal u{1}.

    Parameters
    ----------
    path : str or Path
    measured, predicted : mapping alpha -> ControlSpectrum
        Paper: alpha in {-1, 0, 1}.
    channel : int
        Controller output (0 is u{1}).
    f_range_hz : (float, float)
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.

    Raises
    ------
    TypeError, ArgumentError
        Wrong types, mismatched alphas, bad channel or range.

    References
    ----------
    Paper §4.2, Fig. 17b.
    """
    p = _path(path)
    lo, hi = _check_range(f_range_hz)
    if set(map(float, measured)) != set(map(float, predicted)):
        raise ArgumentError("measured and predicted must have the same alphas")
    if channel not in (0, 1):
        raise ArgumentError(f"channel must be 0 or 1, got {channel!r}")
    alphas = sorted(measured)
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    ax = fig.subplots()
    ax2 = ax.twinx()
    for a, c in zip(alphas, _colors(len(alphas)), strict=True):
        for spec, ls, kind in ((predicted[a], "-", "predicted"), (measured[a], ":", "measured")):
            if not isinstance(spec, ControlSpectrum):
                raise TypeError(f"values must be ControlSpectrum, got {type(spec).__name__}")
            m = _band_mask(spec.f_hz, (lo, hi))
            ax.loglog(spec.f_hz[m], spec.asd[m, channel], ls, color=c, lw=1.0,
                      label=f"ASD {kind}, alpha = {a:+g}")
            ax2.semilogx(spec.f_hz[m], 1e3 * spec.crms[m, channel], ls, color=c, lw=2.0, alpha=0.5)
    ax.set_xlim(lo, hi)
    # Eight decades below the peak: lower values are numerical floor, and a log axis over
    # hundreds of decades is unreadable.
    peak = max(float(np.max(s.asd[_band_mask(s.f_hz, (lo, hi)), channel])) for d in (measured, predicted)
               for s in d.values())
    if peak > 0:
        ax.set_ylim(peak * 1e-8, peak * 3)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(f"ASD of u{{{channel + 1}}} (V/sqrt(Hz), two-sided)")
    ax2.set_ylabel(f"CRMS of u{{{channel + 1}}} (mV), thick lines")
    ax.set_title(f"Fig. 17b - control signal u{{{channel + 1}}}: predicted (solid) vs measured (dotted)")
    ax.grid(True, which="both", alpha=0.3)
    legend_below(fig, ax, ncol=3)
    return save_figure(fig, p, formats)


@figure_style()
def figure19_sine_release(path, release: SineRelease, *, settling: Mapping[float, float] | None = None,
                          formats=None) -> tuple[Path, ...]:
    """Fig. 19: a sine excites the first bending mode, then stops; open loop and closed loop.

    Parameters
    ----------
    path : str or Path
    release : SineRelease
    settling : mapping alpha -> ratio, optional
        Settling-time ratios to print in the legend.
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.

    Raises
    ------
    TypeError
        If release is not a SineRelease.

    References
    ----------
    Paper §4.2, Fig. 19.
    """
    p = _path(path)
    if not isinstance(release, SineRelease):
        raise TypeError(f"release must be a SineRelease, got {type(release).__name__}")
    ol = release.open_loop
    t = ol.t
    ts = release.switch_index / ol.fs
    n_cl = len(release.closed_loop)
    fig = Figure(figsize=(10, 2.6 * (1 + n_cl)))
    axes = fig.subplots(1 + n_cl, 1, sharex=True, sharey=True)
    axes = np.atleast_1d(axes)
    bias = np.median(ol.y[:max(release.quiet_index, 1)])
    axes[0].plot(t, 1e6 * (ol.y - bias), "k", lw=0.5, label="open loop")
    for ax, (a, rec) in zip(axes[1:], release.closed_loop.items(), strict=True):
        lab = f"closed loop, alpha = {a:+g}"
        if settling and a in settling:
            lab += f" (settles {settling[a]:.0f}x faster than open loop)"
        ax.plot(t, 1e6 * (rec.y - bias), color="tab:blue", lw=0.5, label=lab)
    for ax in axes:
        ax.axvline(ts, color="tab:red", ls="--", lw=1, label="sine stops / controller on")
        ax.set_ylabel("y (urad, bias removed)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"Fig. 19 - {release.f_hz:g} Hz sine on actuator {release.channel + 1} "
                      f"({1e3 * release.amplitude_v:g} mV), then free decay: open vs closed loop")
    fig.tight_layout()
    return save_figure(fig, p, formats)
