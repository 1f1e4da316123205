"""Writers of the design figures of the paper (PNG, SVG or PDF): Fig. 11 (H(alpha)), Fig. 12 (K(alpha)),
Fig. 13 (sensitivity and its algebraic bounds, and beside it the frequency-wise limit of
performance against the achieved closed loop; not in the paper). Frequencies in Hz on log axes,
gains in dB."""

from __future__ import annotations

from pathlib import Path

import control
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..figure_files import figure_style, legend_below, save_figure  # noqa: E402
from .limits import LimitSweep, loop_sensitivity, performance_limit, sensitivity_bounds  # noqa: E402
from .reference import ReferenceModel  # noqa: E402
from .weights import DesignWeights  # noqa: E402

__all__ = ["figure11_reference", "figure12_controller", "figure13_sensitivity",
           "figure13_performance_limit"]

_ALPHAS = (-1.0, -0.5, 0.0, 0.5, 1.0)


def _freqs(f_lo=1.0, f_hi=300.0, poles=()):
    f = np.geomspace(f_lo, f_hi, 1500)
    extra = []
    for p in poles:
        fc, bw = abs(p) / (2 * np.pi), abs(p.real) / (2 * np.pi)
        if f_lo < fc < f_hi:
            extra.append(fc + bw * np.linspace(-8, 8, 81))
    if extra:
        f = np.unique(np.concatenate([f, *extra]))
    return f[(f >= f_lo) & (f <= f_hi)]


def _db(sys, f_hz):
    resp = np.asarray(sys(2j * np.pi * f_hz)).reshape(sys.noutputs, sys.ninputs, f_hz.size)
    return 20 * np.log10(np.maximum(np.abs(resp), 1e-300))


def _colors(n):
    return plt.cm.viridis(np.linspace(0.0, 0.9, n))


def _check_path(path):
    if not isinstance(path, str | Path):
        raise TypeError(f"path must be a str or Path, got {type(path).__name__}")
    return Path(path)


@figure_style()
def figure11_reference(path, reference: ReferenceModel, G_yu, *, alphas=_ALPHAS,
                       f_range_hz=(1.0, 300.0), formats=None) -> tuple[Path, ...]:
    """Fig. 11: gains of H(alpha) against G_yu (one panel per input) and the pole maps.

    Parameters
    ----------
    path : str or Path
        The figure file (its suffix is replaced by each format's).
    reference : ReferenceModel
    G_yu : control.StateSpace
        Nominal open-loop plant (rad/V).
    alphas : sequence of float
    f_range_hz : (float, float)
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.

    References
    ----------
    Paper Fig. 11.
    """
    p = _check_path(path)
    if not isinstance(reference, ReferenceModel):
        raise TypeError(f"reference must be a ReferenceModel, got {type(reference).__name__}")
    G = control.ss(G_yu)
    poles = list(np.linalg.eigvals(G.A))
    for a in alphas:
        poles += list(reference.eigenvalues(a))
    f = _freqs(*f_range_hz, poles)
    nu = G.ninputs
    fig, axes = plt.subplots(1, nu + 1, figsize=(4.6 * (nu + 1), 4.9), layout="constrained")
    cols = _colors(len(alphas))
    gG = _db(G, f)
    tags = "abcdefgh"
    for j in range(nu):
        ax = axes[j]
        ax.semilogx(f, gG[0, j], "k--", lw=1.4, label=r"open loop $G_{yu}$")
        for a, c in zip(alphas, cols, strict=True):
            ax.semilogx(f, _db(reference.at(a), f)[0, j], color=c, lw=1.1, label=rf"$H(\alpha={a:g})$")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("gain (dB re 1 rad/V)")
        ax.set_title(f"({tags[j]}) u{j + 1} -> y")
        ax.grid(True, which="both", alpha=0.3)
    legend_below(fig, axes[0], ncol=len(alphas) + 1)
    ax = axes[-1]
    lam = np.linalg.eigvals(G.A)
    lam = lam[lam.imag >= 0]
    ax.plot(lam.real / (2 * np.pi), lam.imag / (2 * np.pi), "kx", ms=8, label=r"poles of $G_{yu}$")
    fine = np.linspace(-1, 1, 41)
    tracks = np.array([reference.eigenvalues(a) for a in fine])
    for k in range(tracks.shape[1]):
        ax.plot(tracks[:, k].real / (2 * np.pi), tracks[:, k].imag / (2 * np.pi), color="0.7", lw=0.8,
                label=r"path over $\alpha \in [-1, 1]$" if k == 0 else None)
    for i, (a, c) in enumerate(zip(alphas, cols, strict=True)):
        e = reference.eigenvalues(a)
        ax.plot(e.real / (2 * np.pi), e.imag / (2 * np.pi), "o", color=c, mfc="none",
                label=r"poles of $H(\alpha)$ (colours as left)" if i == 0 else None)
    ax.set_xlabel("real part (Hz)")
    ax.set_ylabel("imaginary part (Hz)")
    ax.set_title(f"({tags[nu]}) poles, upper half-plane")
    ax.set_ylim(0, max(80.0, 1.1 * reference.f_max_hz))
    ax.set_xlim(right=0.5)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    fig.suptitle(r"Reference model $H(\alpha)$ against the open-loop plant $G_{yu}$")
    return save_figure(fig, p, formats)


@figure_style()
def figure12_controller(path, controller, *, alphas=_ALPHAS, f_range_hz=(1.0, 300.0),
                        formats=None) -> tuple[Path, ...]:
    """Fig. 12: gains (one panel per controller output) and poles of K(alpha) over alpha.

    Parameters
    ----------
    path : str or Path
    controller : LPVStateSpace (``.at(alpha)``) or pair (K0, K1) of control.StateSpace
    alphas : sequence of float
    f_range_hz : (float, float)
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.

    References
    ----------
    Paper Fig. 12.
    """
    p = _check_path(path)
    if isinstance(controller, tuple) and len(controller) == 2:
        K0, K1 = controller

        def at(a):
            return control.ss(K0.A + a * K1.A, K0.B + a * K1.B, K0.C + a * K1.C, K0.D + a * K1.D)
    elif hasattr(controller, "at"):
        at = controller.at
    else:
        raise TypeError(f"controller must be an LPVStateSpace or a (K0, K1) pair, "
                        f"got {type(controller).__name__}")
    Ks = [at(a) for a in alphas]
    poles = [q for K in Ks for q in np.linalg.eigvals(K.A)]
    f = _freqs(*f_range_hz, poles)
    nu = Ks[0].noutputs
    fig, axes = plt.subplots(1, nu + 1, figsize=(4.6 * (nu + 1), 4.9), layout="constrained")
    cols = _colors(len(alphas))
    tags = "abcdefgh"
    for j in range(nu):
        ax = axes[j]
        for a, K, c in zip(alphas, Ks, cols, strict=True):
            ax.semilogx(f, _db(K, f)[j, 0], color=c, lw=1.1, label=rf"$K(\alpha={a:g})$")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("gain (dB re 1 V/rad)")
        ax.set_title(f"({tags[j]}) y_k -> u_k{j + 1}")
        ax.grid(True, which="both", alpha=0.3)
    legend_below(fig, axes[0], ncol=len(alphas))
    ax = axes[-1]
    for K, c in zip(Ks, cols, strict=True):
        lam = np.linalg.eigvals(K.A)
        lam = lam[lam.imag >= 0]
        ax.plot(lam.real / (2 * np.pi), lam.imag / (2 * np.pi), "o", color=c, mfc="none")
    ax.set_xlabel("real part (Hz)")
    ax.set_ylabel("imaginary part (Hz)")
    ax.set_title(f"({tags[nu]}) poles (colours as left), upper half-plane")
    ax.grid(True, alpha=0.3)
    fig.suptitle(r"Controller $K(\alpha) = K_0 + \alpha K_1$ over the scheduling parameter")
    return save_figure(fig, p, formats)


@figure_style()
def figure13_sensitivity(path, G_yu, reference: ReferenceModel, weights: DesignWeights, controller,
                         *, gamma: float = 1.0, alphas=(-1.0, 0.0, 1.0),
                         f_range_hz=(1.0, 500.0), formats=None) -> tuple[Path, ...]:
    """Fig. 13: achieved |S(alpha)| inside the algebraic bounds of eqs. (33) and (35).

    The shaded regions are the forbidden ones: below the tracking lower bound and above
    ``min(tracking upper bound, effort upper bound)``.

    Parameters
    ----------
    path : str or Path
    G_yu : control.StateSpace
    reference : ReferenceModel
    weights : DesignWeights
    controller : LPVStateSpace or (K0, K1)
    gamma : float
        The level for which the bounds are drawn (the achieved gamma).
    alphas : sequence of float
    f_range_hz : (float, float)
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.

    References
    ----------
    Paper §3.2, Fig. 13.
    """
    p = _check_path(path)
    if isinstance(controller, tuple) and len(controller) == 2:
        K0, K1 = controller

        def at(a):
            return control.ss(K0.A + a * K1.A, K0.B + a * K1.B, K0.C + a * K1.C, K0.D + a * K1.D)
    elif hasattr(controller, "at"):
        at = controller.at
    else:
        raise TypeError("controller must be an LPVStateSpace or a (K0, K1) pair")
    G = control.ss(G_yu)
    poles = list(np.linalg.eigvals(G.A))
    f = _freqs(*f_range_hz, poles)
    w = 2 * np.pi * f
    fig, axes = plt.subplots(1, len(alphas), figsize=(4.6 * len(alphas), 4.9), sharey=True,
                             layout="constrained")
    axes = np.atleast_1d(axes)
    for ax, a, tag in zip(axes, alphas, "abcdefg", strict=False):
        b = sensitivity_bounds(G, reference.at(a), weights, w, gamma=gamma, warn=False)
        _, S = loop_sensitivity(G, at(a))
        sdb = _db(S, f)[0, 0]
        lo = 20 * np.log10(np.maximum(b.lower, 1e-6))
        up = 20 * np.log10(b.upper)
        bottom, top = -80.0, 40.0
        ax.fill_between(f, bottom, lo, color="tab:red", alpha=0.25, lw=0,
                        label="forbidden: tracking, eq. (33) lower")
        ax.fill_between(f, np.minimum(20 * np.log10(b.upper_tracking), top), top, color="tab:orange",
                        alpha=0.2, lw=0, label="forbidden: tracking, eq. (33) upper")
        ax.fill_between(f, np.minimum(20 * np.log10(b.upper_effort), top), top, color="tab:blue",
                        alpha=0.2, lw=0, label="forbidden: effort, eq. (35)")
        ax.semilogx(f, sdb, "k", lw=1.3, label=r"achieved $|S(\alpha)|$")
        if np.any(b.conflict):
            ax.semilogx(f[b.conflict], up[b.conflict], "r.", ms=2, label="conflict (lower > upper)")
        ax.set_ylim(bottom, top)
        ax.set_xlabel("frequency (Hz)")
        ax.set_title(rf"({tag}) $\alpha$ = {a:g}")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel(r"$|S(\alpha)|$ (dB)")
    legend_below(fig, axes)
    fig.suptitle(rf"Sensitivity $|S(\alpha)|$ against the bounds of eqs. (33) and (35) at $\gamma$ = {gamma:.3g}")
    return save_figure(fig, p, formats)


@figure_style()
def figure13_performance_limit(path, G_exp, reference: ReferenceModel, weights: DesignWeights,
                                controller, sweep: LimitSweep, *, gamma: float,
                                alphas=(-1.0, 0.0, 1.0), f_range_hz=(1.0, 300.0),
                                formats=None) -> tuple[Path, ...]:
    """Fig. 13, second panel set: the limit of performance (:func:`performance_limit`) against the achieved loop.

    (a) per frequency, the smallest ``sigma_max`` of the weighted closed loop that any controller
    can reach, beside the achieved ``sigma_max(M(alpha, j w))``; (b) per alpha, the limit's peak
    and the achieved nominal norm, with the design's gamma and the paper's 0.989.

    Parameters
    ----------
    path : str or Path
    G_exp : UncertainSystem or control.StateSpace
    reference : ReferenceModel
    weights : DesignWeights
    controller : LPVStateSpace
    sweep : LimitSweep
        From :func:`~flexreshape.design.limit_sweep` with the controller.
    gamma : float
        The design's gamma.
    alphas : sequence of float
        The alphas of panel (a).
    f_range_hz : (float, float)
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.
    """
    from .plant import closed_loop, generalized_plant

    p = _check_path(path)
    if not isinstance(sweep, LimitSweep) or sweep.achieved is None:
        raise TypeError("sweep must be a LimitSweep computed with the controller")
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12.5, 4.6))
    for a, c in zip(alphas, _colors(len(alphas)), strict=True):
        gp = generalized_plant(G_exp, reference, weights, alpha=float(a), epsilon=0.0)
        P = gp.nominal()
        f = _freqs(*f_range_hz, list(np.linalg.eigvals(P.A)))
        lim = performance_limit(gp, 2 * np.pi * f, refine=False)
        M = closed_loop(gp, controller.at(float(a))).nominal()
        resp = np.asarray(M(2j * np.pi * f)).reshape(M.noutputs, M.ninputs, f.size)
        sv = np.linalg.norm(np.moveaxis(resp, -1, 0), 2, axis=(1, 2))
        ax.loglog(f, lim.bound, color=c, lw=1.4, label=f"limit, alpha = {a:g}")
        ax.loglog(f, sv, color=c, lw=0.9, ls="--", label=f"achieved, alpha = {a:g}")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(r"$\sigma_{max}$ of the weighted closed loop (-)")
    ax.set_title("(a) limit of performance (any controller) vs achieved")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(ncol=2, loc="lower center")
    bx.plot(sweep.alphas, sweep.limit, "o-", color="tab:red", ms=3,
            label="limit of performance (no LTI controller below)")
    bx.plot(sweep.alphas, sweep.achieved, "s-", color="tab:blue", ms=3,
            label=r"achieved nominal $\|M(\alpha)\|_\infty$")
    bx.axhline(gamma, color="tab:blue", lw=0.8, ls="--", label=f"design gamma {gamma:.3f}")
    bx.axhline(0.989, color="k", lw=0.8, ls=":", label="paper gamma 0.989")
    bx.set_xlabel("scheduling parameter alpha (-)")
    bx.set_ylabel(r"$H_\infty$ level (-)")
    bx.set_title("(b) per frozen alpha")
    bx.set_ylim(0, max(1.2, 1.1 * float(np.max(np.r_[sweep.limit, sweep.achieved[np.isfinite(sweep.achieved)]]))))
    bx.grid(True, alpha=0.3)
    bx.legend(loc="best")
    fig.tight_layout()
    return save_figure(fig, p, formats)
