"""Figures of the grey-box calibration (paper Fig. 8) and of the parametric sensitivity (Fig. 7b)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..figure_files import figure_style, legend_below, save_figure
from .greybox_solve import GreyboxResult
from .greybox_uncertainty import scale_uncertainty

__all__ = ["write_fig8", "write_fig7b"]


def _gains(G, omega):
    """|G_j(jw)| in dB, shape (n_in, n_f), for a 1 x n_in StateSpace."""
    A, B, C, D = (np.asarray(x) for x in (G.A, G.B, G.C, G.D))
    n = A.shape[0]
    out = np.empty((B.shape[1], omega.size))
    for k, w in enumerate(omega):
        r = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D if n else D.astype(complex)
        out[:, k] = np.abs(r[0])
    return 20 * np.log10(out)


@figure_style()
def write_fig8(result: GreyboxResult, G_exp, path, *, epsilon: float = 0.05, n_band: int = 60,
               f_hz=None, G_before=None, seed: int = 0, formats=None) -> tuple[Path, ...]:
    """Fig. 8: gains u_j -> y of the calibrated G_sys against eps Delta * G_exp, with the band.

    Parameters
    ----------
    result : GreyboxResult
        Calibration (its ``G_sys`` is plotted, with the modes below 110 Hz marked).
    G_exp : UncertainSystem
        Experimental model (1 x 2).
    path : str or Path
        The figure file (its suffix is replaced by each format's).
    epsilon : float
        Uncertainty scale of the band (paper: 0.05).
    n_band : int
        Random samples whose envelope draws the band.
    f_hz : array_like, optional
        Frequencies (Hz); default 1–200 Hz.
    G_before : control.StateSpace, optional
        Model before calibration (drawn dashed), e.g. the nominal G_sys.
    seed : int
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.

    Raises
    ------
    TypeError
        If result is not a GreyboxResult.

    References
    ----------
    Paper §2.2.3, Fig. 8.
    """
    import matplotlib.pyplot as plt

    if not isinstance(result, GreyboxResult):
        raise TypeError(f"write_fig8: result must be a GreyboxResult, got {type(result).__name__}")
    f = np.logspace(0, np.log10(200), 800) if f_hz is None else np.asarray(f_hz, float)
    w = 2 * np.pi * f
    band = np.array([_gains(G, w) for G in
                     scale_uncertainty(G_exp, epsilon).sample(n_band, np.random.default_rng(seed))])
    g_exp, g_sys = _gains(G_exp.nominal(), w), _gains(result.G_sys, w)
    g_before = None if G_before is None else _gains(G_before, w)
    lam = np.linalg.eigvals(np.asarray(result.G_sys.A))
    modes = np.sort(np.abs(lam[lam.imag > 0])) / (2 * np.pi)
    fig, axes = plt.subplots(2, 1, figsize=(8.5, 8), sharex=True, layout="constrained")
    for j, ax in enumerate(axes):
        ax.fill_between(f, band[:, j].min(0), band[:, j].max(0), color="C1", alpha=0.3,
                        label=rf"$\epsilon\Delta\star G_{{exp}}$, $\epsilon$ = {epsilon:g} ({n_band} samples)")
        ax.semilogx(f, g_exp[j], "C1", lw=1, label=r"$G_{exp}$ nominal")
        if g_before is not None:
            ax.semilogx(f, g_before[j], "0.4", lw=0.8, ls="--", label=r"$G_{sys}$ nominal")
        ax.semilogx(f, g_sys[j], "C0", lw=1.5, label=r"$G_{sys}$ calibrated")
        for i, fm in enumerate(modes[modes < 110]):
            ax.axvline(fm, color="0.6", lw=0.6, ls=":")
            ax.text(fm, 0.98, f"{i + 1}", transform=ax.get_xaxis_transform(), ha="center",
                    va="top", fontsize="small")
        ax.axvspan(5, 80, color="0.9", zorder=-1)
        ax.set_ylabel(f"|u{j + 1} → y| (dB re 1 rad/V)")
        ax.grid(True, which="both", alpha=0.3)
    legend_below(fig, axes[0], ncol=2)
    axes[0].set_title("Fig. 8: calibrated analytical model vs experimental model\n"
                      "(grey: W_e pass band 5–80 Hz; dotted: modes of G_sys below 110 Hz)")
    axes[-1].set_xlabel("frequency (Hz)")
    return save_figure(fig, path, formats)


@figure_style()
def write_fig7b(bounds, path, *, formats=None) -> tuple[Path, ...]:
    """Fig. 7b: mu upper bounds (solid) and sampled gains (dashed) of u2 -> y, one panel per parameter.

    Parameters
    ----------
    bounds : sequence of SensitivityBounds
        From :func:`flexreshape.structure.sensitivity.parametric_sensitivity`.
    path : str or Path
        The figure file (its suffix is replaced by each format's).
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.

    Raises
    ------
    ValueError
        If bounds is empty.

    References
    ----------
    Paper §2.2.3, Fig. 7b.
    """
    import matplotlib.pyplot as plt

    bounds = list(bounds)
    if not bounds:
        raise ValueError("write_fig7b: bounds must hold at least one SensitivityBounds")
    fig, axes = plt.subplots(len(bounds), 1, figsize=(8.5, 1.0 + 2.8 * len(bounds)), sharex=True,
                             squeeze=False, layout="constrained")
    for ax, b in zip(axes[:, 0], bounds, strict=True):
        f = b.omega_rad_s / (2 * np.pi)
        for i, s in enumerate(b.samples):
            ax.semilogx(f, 20 * np.log10(s), "C1--", lw=0.6,
                        label="sampled values" if i == 0 else None)
        ax.semilogx(f, 20 * np.log10(b.nominal), "k", lw=0.8, label="nominal")
        ax.semilogx(f, 20 * np.log10(b.upper), "C0", lw=1.6, label="μ upper bound")
        ax.set_ylabel(f"|u{b.channel + 1} → y| (dB re 1 rad/V)")
        ax.set_title(f"{b.parameter} ± {b.percent:g} % (nominal {b.nominal_value:.4g})")
        ax.grid(True, which="both", alpha=0.3)
    axes[-1, 0].set_xlabel("frequency (Hz)")
    legend_below(fig, axes[0, 0], ncol=3)
    fig.suptitle("Fig. 7b: worst-case gain bounds for parameter variations of G_sys")
    return save_figure(fig, path, formats)

