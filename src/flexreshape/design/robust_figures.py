"""Figures of the robust analysis (paper Figs. 14a, 14b, 15, 18) as PNG, SVG or PDF files."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from ..figure_files import figure_style, legend_below, save_figure  # noqa: E402

__all__ = ["figure14a_mu_surface", "figure14b_mu_subsets", "figure15_worst_case",
           "figure18_virtual_sensing", "write_robust_figures"]

_SUBSET_LABELS = {"combined": r"combined $\Delta$", "modal": r"$\Delta_{mod}$ alone",
                  "additive": r"$\Delta_{add}$ alone", "multiplicative": r"$\Delta_{mul}$ alone"}
_COLOURS = {"combined": "k", "modal": "C0", "additive": "C1", "multiplicative": "C2"}


@figure_style()
def figure14a_mu_surface(path, sweep, *, formats=None) -> tuple[Path, ...]:
    """Fig. 14a: upper bound on mu over scheduling parameter and frequency (combined Delta).

    Parameters
    ----------
    path : path-like
        The figure file (its suffix is replaced by each format's).
    sweep : StabilitySweep
        Usually ``stability["combined"]``.
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.
    """
    f = sweep.omega / (2 * np.pi)
    fig, ax = plt.subplots(figsize=(8, 4.6), layout="constrained")
    up = np.where(sweep.mu_upper > 0, sweep.mu_upper, np.nan)
    finite = up[np.isfinite(up)]
    norm = LogNorm(vmin=max(finite.min(), 1e-3 * finite.max()), vmax=finite.max()) if finite.size else None
    pc = ax.pcolormesh(f, sweep.alphas, up, shading="nearest", norm=norm, cmap="viridis")
    fig.colorbar(pc, ax=ax, label=r"upper bound on $\mu_\Delta(M(\alpha, j\omega))$")
    k = int(np.argmax(sweep.peak_upper))
    ax.plot(sweep.peak_frequency_hz, sweep.alphas[k], "r*", ms=12,
            label=f"peak {sweep.mu_peak_upper:.3g} at {sweep.peak_frequency_hz:.1f} Hz, "
                  rf"$\alpha$ = {sweep.alphas[k]:+.2f}")
    ax.set_xscale("log")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(r"scheduling parameter $\alpha$ (-)")
    ax.set_title(r"Robust stability: $\mu$ upper bound over $\alpha$ and frequency "
                 f"({sweep.subset} uncertainty)")
    ax.legend(loc="upper right")
    return save_figure(fig, path, formats)


@figure_style()
def figure14b_mu_subsets(path, stability: dict, *, formats=None) -> tuple[Path, ...]:
    """Fig. 14b: side views, max over alpha of the upper (solid) and lower (dashed) mu bounds
    per uncertainty subset against frequency.

    Parameters
    ----------
    path : path-like
    stability : dict
        Subset name -> StabilitySweep.
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.
    """
    fig, ax = plt.subplots(figsize=(8.5, 6.2), layout="constrained")
    for name, s in stability.items():
        f = s.omega / (2 * np.pi)
        col = _COLOURS.get(name, None)
        lab = _SUBSET_LABELS.get(name, name)
        ax.plot(f, np.max(s.mu_upper, axis=0), "-", color=col, lw=1.2,
                label=f"{lab}: upper (peak {s.mu_peak_upper:.3g})")
        with np.errstate(all="ignore"):
            lo = np.nanmax(np.where(np.isnan(s.mu_lower), -np.inf, s.mu_lower), axis=0)
        lo[~np.isfinite(lo)] = np.nan
        ax.plot(f, lo, "--", color=col, lw=1.0, marker=".", ms=3,
                label=f"{lab}: lower (peak {s.mu_peak_lower:.3g})")
    ax.axhline(1.0, color="r", lw=0.8, ls=":", label=r"$\mu$ = 1 (stability limit)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(r"$\max_\alpha \mu_\Delta(M(\alpha, j\omega))$ (-)")
    ax.set_title(r"Robust stability: $\mu$ bounds per uncertainty subset (max over $\alpha$)")
    ax.grid(True, which="both", alpha=0.3)
    legend_below(fig, ax, ncol=2)
    return save_figure(fig, path, formats)


@figure_style()
def figure15_worst_case(path, performance: dict, *, formats=None) -> tuple[Path, ...]:
    """Fig. 15: worst-case gain upper bounds (max over alpha) of ``[d_r{1} d_n] -> p`` (rad) and
    ``-> u{1}`` (V) against frequency, for each uncertainty scaling epsilon, with the nominal gain
    and the requirement ``|w_p|``, ``|w_u|``.

    Parameters
    ----------
    path : path-like
    performance : dict
        ``(channel, epsilon)`` -> PerformanceSweep.
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.
    """
    channels = [c for c in ("p", "u1") if any(k[0] == c for k in performance)]
    fig, axes = plt.subplots(1, max(1, len(channels)), figsize=(12, 5.4), layout="constrained",
                             squeeze=False)
    units = {"p": ("rad", r"$[d_r\{1\}\ d_n]^T \to p$ (model tracking error)"),
             "u1": ("V", r"$[d_r\{1\}\ d_n]^T \to u\{1\}$ (control effort)")}
    for tag, ax, ch in zip("abcd", axes[0], channels, strict=False):
        items = sorted((k[1], v) for k, v in performance.items() if k[0] == ch)
        p0 = items[0][1]
        f0 = p0.omega / (2 * np.pi)
        ax.plot(f0, np.max(p0.nominal, axis=0) * p0.unweight, "k--", lw=1.0, label="nominal")
        ax.plot(f0, p0.unweight, "r:", lw=1.2, label=r"requirement $|w_p|$ (a), $|w_u|$ (b)")
        peaks = []
        for i, (e, p) in enumerate(items):
            f = p.omega / (2 * np.pi)
            # alphas whose loop a verified perturbation of size <= epsilon destabilises have an
            # unbounded gain; the curves are the max over the robustly stable ones
            stable = np.isfinite(p.peak_upper)
            if not np.any(stable):
                peaks.append(rf"$\epsilon$ = {e:g}: unbounded")
                ax.plot([], [], "-", color=f"C{i}",
                        label=rf"$\epsilon$ = {e:g}: not robustly stable at any $\alpha$ (gain unbounded)")
                continue
            peaks.append(rf"$\epsilon$ = {e:g}: {np.max(p.peak_upper[stable]):.3g} "
                         f"({int(stable.sum())}/{stable.size} $\\alpha$)")
            label = rf"$\epsilon$ = {e:g}: upper bound"
            if p.curve_omega.size:
                # tight single-frequency bounds at the worst alpha, unweighted by interpolation
                fc = p.curve_omega / (2 * np.pi)
                uw = np.interp(p.curve_omega, p.omega, p.unweight)
                ax.plot(fc, p.curve_upper * uw, "-", color=f"C{i}", lw=1.2, marker=".", ms=3,
                        label=label)
                ax.plot(fc, p.curve_lower * uw, "--", color=f"C{i}", lw=0.8,
                        label=rf"$\epsilon$ = {e:g}: lower bound")
            else:
                # certified everywhere, tight only near each alpha's peak (elsewhere the first
                # test level of the bisection); the verified lower bounds show the shape
                ax.plot(f, np.max(p.upper[stable], axis=0) * p.unweight, "-", color=f"C{i}", lw=1.1,
                        label=label)
                with np.errstate(all="ignore"):
                    lo = np.nanmax(np.where(np.isnan(p.lower[stable]), -np.inf, p.lower[stable]), axis=0)
                lo[~np.isfinite(lo)] = np.nan
                ok = np.isfinite(lo)
                ax.plot(f[ok], (lo * p.unweight)[ok], "--", color=f"C{i}", lw=0.8,
                        label=rf"$\epsilon$ = {e:g}: verified lower bound")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(f"worst-case gain ({units[ch][0]} per unit input ASD)")
        # the weighted peaks (1 is the requirement) over the robustly stable alphas
        ax.set_title(f"({tag}) {units[ch][1]}\npeak weighted: " + ", ".join(peaks))
        ax.grid(True, which="both", alpha=0.3)
    legend_below(fig, axes[0], ncol=3)
    fig.suptitle(r"Worst-case gains over $\alpha$ for scaled uncertainty sets $\epsilon\Delta$")
    return save_figure(fig, path, formats)


@figure_style()
def figure18_virtual_sensing(path, sensing, *, formats=None) -> tuple[Path, ...]:
    """Fig. 18: ASD of the proof-mass strokes z1, z2 for unit-ASD ``d_r``, open and closed loop.

    Parameters
    ----------
    path : path-like
    sensing : VirtualSensing
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.
    """
    f = sensing.omega / (2 * np.pi)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.0), layout="constrained", sharey=True)
    for j, ax in enumerate(axes):
        ax.plot(f, sensing.asd_open[:, j], "k-", lw=1.3, label="open loop")
        for k, a in enumerate(sensing.alphas):
            ax.plot(f, sensing.asd_closed[k, :, j], lw=1.0, label=rf"closed loop, $\alpha$ = {a:+g}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("frequency (Hz)")
        ax.set_title(f"({'ab'[j]}) proof mass {j + 1}: stroke z{j + 1} relative to its casing")
        ax.grid(True, which="both", alpha=0.3)
    legend_below(fig, axes[0], ncol=len(sensing.alphas) + 1)
    axes[0].set_ylabel(r"ASD of $z_i$ (m/$\sqrt{Hz}$) for unit-ASD $d_r$")
    fig.suptitle(r"Virtual sensing with $G_{sys}$: $d_r \to [z_1\ z_2]$ in the Fig. 10 loop")
    return save_figure(fig, path, formats)


def write_robust_figures(out_dir, stability: dict, performance: dict, sensing=None, *,
                         formats=None) -> dict:
    """Write Figs. 14a, 14b, 15 (and 18 with ``sensing``) into ``out_dir`` in ``formats``
    (:func:`~flexreshape.figure_files.figure_formats`; None: PNG); name -> the files written."""
    out_dir = Path(out_dir)
    figs = {"fig14a": figure14a_mu_surface(out_dir / "fig14a_mu_surface.png", stability["combined"],
                                           formats=formats),
            "fig14b": figure14b_mu_subsets(out_dir / "fig14b_mu_subsets.png", stability, formats=formats)}
    if performance:
        figs["fig15"] = figure15_worst_case(out_dir / "fig15_worst_case_gains.png", performance,
                                            formats=formats)
    if sensing is not None:
        figs["fig18"] = figure18_virtual_sensing(out_dir / "fig18_virtual_sensing.png", sensing,
                                                 formats=formats)
    return figs
