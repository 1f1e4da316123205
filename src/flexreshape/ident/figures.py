"""Figures of the identification (paper Figs. 2a, 2b, 3 and 4b), written as PNG, SVG or PDF files.

Each function takes results of :mod:`flexreshape.ident`, a path and the formats
(:func:`flexreshape.figure_files.save_figure`), draws with matplotlib's object API in the shared
style (no global state besides the figure it creates) and returns the files written.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flexreshape.errors import ArgumentError
from flexreshape.figure_files import figure_style, legend_below, save_figure

from .excitation import Phase  # noqa: E402
from .io import Recording  # noqa: E402
from .local_polynomial import pooled_estimate  # noqa: E402
from .modal import frequency_response  # noqa: E402
from .spectral import Spectrum, amplitude_spectral_density, cumulative_rms  # noqa: E402

__all__ = ["plot_experiment", "plot_noise_spectrum", "plot_frf_fit", "plot_uncertainty_effects", "write_figures"]


def _envelope(t, x, n_bins=4000):
    # Min/max per bin: a 5-million-sample trace drawn as 8000 points looks the same and renders fast.
    if x.size <= 2 * n_bins:
        return t, x
    k = x.size // n_bins
    m = k * n_bins
    xb = x[:m].reshape(n_bins, k)
    tb = t[:m].reshape(n_bins, k)[:, 0]
    return np.repeat(tb, 2), np.column_stack([xb.min(1), xb.max(1)]).ravel()


@figure_style()
def plot_experiment(recording: Recording, phases, path, *, y_scale: float = 1e6, y_unit: str = "urad",
                    formats=None) -> tuple[Path, ...]:
    """Fig. 2a: actuator voltages and measured deflection of one identification experiment.

    Parameters
    ----------
    recording : Recording
    phases : sequence of Phase
        Labelled regions (shaded: (a) noise, (b), (c) actuator phases).
    path : str or Path
        The figure file (its suffix is replaced by each format's).
    y_scale, y_unit
        Output scaling for display (default rad -> urad).
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.
    """
    t = np.arange(recording.n_samples) / recording.fs_hz
    n_u = recording.u.shape[1]
    fig, axes = plt.subplots(n_u + 1, 1, sharex=True, figsize=(9, 2.0 * (n_u + 1)))
    for j in range(n_u):
        axes[j].plot(*_envelope(t, recording.u[:, j]), lw=0.5, color=f"C{j}")
        axes[j].set_ylabel(f"u{{{j + 1}}} [V]")
    axes[-1].plot(*_envelope(t, recording.y[:, 0] * y_scale), lw=0.5, color="k")
    axes[-1].set_ylabel(f"y [{y_unit}]")
    axes[-1].set_xlabel("time [s]")
    labels = iter("abcdefgh")
    for ph in phases:
        if not isinstance(ph, Phase) or ph.kind == "pause":
            continue
        lab = next(labels)
        shade = "0.88" if ph.kind == "noise" else ("#dce9f7" if lab in "bdfh" else "#f7e6d4")
        for ax in axes:
            ax.axvspan(ph.start / recording.fs_hz, ph.stop / recording.fs_hz, color=shade, zorder=0)
        axes[0].text(0.5 * (ph.start + ph.stop) / recording.fs_hz, 0.85, f"({lab})",
                     transform=axes[0].get_xaxis_transform(), ha="center")
    axes[0].set_title("Identification experiment: actuator voltages and measured deflection")
    fig.tight_layout()
    return save_figure(fig, path, formats)


@figure_style()
def plot_noise_spectrum(noise_spectra, path, *, weight=None, band_hz=(7.0, 160.0), unit: str = "rad",
                        formats=None) -> tuple[Path, ...]:
    """Fig. 2b: largest noise ASD over the experiments, its cumulative RMS, and the bound W_n (eq. 1).

    Parameters
    ----------
    noise_spectra : sequence of Spectrum
        Two-sided noise PSDs of the experiments.
    path : str or Path
    weight : MagnitudeBound, optional
        W_n, drawn over ``band_hz``.
    band_hz : (float, float)
    unit : str
        Output unit for the labels.
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.
    """
    spectra = [s for s in noise_spectra if isinstance(s, Spectrum)]
    if not spectra:
        raise ArgumentError("no noise spectrum given")
    f = spectra[0].f_hz
    asd = np.max([amplitude_spectral_density(s) for s in spectra], axis=0)
    crms = np.max([cumulative_rms(s) for s in spectra], axis=0)
    sel = f > 0
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.loglog(f[sel], asd[sel], lw=0.6, label="max ASD over experiments")
    if weight is not None:
        fb = np.geomspace(*band_hz, 400)
        ax.loglog(fb, weight.magnitude(2 * np.pi * fb), "r", lw=1.5, label="|W_n| (eq. 1)")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"ASD (two-sided) [{unit}/sqrt(Hz)]")
    ax2 = ax.twinx()
    ax2.semilogx(f[sel], crms[sel] * 1e6, "k:", lw=1.2, label="cumulative RMS")
    ax2.set_ylabel(f"cumulative RMS [u{unit}]")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper right")
    ax.set_title("Sensor noise with zero actuator signals: ASD, cumulative RMS and noise weight")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path, formats)


@figure_style()
def plot_frf_fit(frfs_per_channel, model, path, *, band_hz=(1.0, 300.0), unit: str = "rad/V",
                 lpm=None, formats=None) -> tuple[Path, ...]:
    """Fig. 3: FRF gains of every experiment, the fitted G_yu, and the minimum coherence, per channel.

    Parameters
    ----------
    frfs_per_channel : sequence of sequence of FrequencyResponseEstimate
        Welch H1 estimates per channel and experiment (the paper's figure).
    model : control.StateSpace
        G_yu (1 x n_u).
    path : str or Path
    band_hz : (float, float)
        Frequency range shown (Hz).
    lpm : sequence of LocalPolynomialEstimate, optional
        One pooled LPM estimate per channel (the data G_yu was fitted to), drawn over the H1 curves.
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.
    """
    n_u = len(frfs_per_channel)
    fig, axes = plt.subplots(2, n_u, sharex=True, figsize=(6 * n_u, 7), gridspec_kw={"height_ratios": [3, 1]},
                             squeeze=False, layout="constrained")
    for j, est in enumerate(frfs_per_channel):
        f = est[0].f_hz
        sel = (f >= band_hz[0]) & (f <= band_hz[1])
        ax, axc = axes[0, j], axes[1, j]
        for k, e in enumerate(est):
            ax.loglog(f[sel], np.abs(e.frf[sel]), lw=0.5, alpha=0.7, label=f"FRF experiment {k + 1}")
        if lpm is not None:
            fl = lpm[j].f_hz
            ax.loglog(fl, np.abs(lpm[j].frf), lw=0.5, color="0.4", label="LPM, pooled (fitted)")
        fm = np.geomspace(max(band_hz[0], f[sel][0]), band_hz[1], 3000)
        ax.loglog(fm, np.abs(frequency_response(model, 2 * np.pi * fm)[:, 0, j]), "k", lw=1.2, label="model G_yu")
        ax.set_ylabel(f"gain [{unit}]")
        ax.set_title(f"(%s) u{{{j + 1}}} -> y" % "abcdefgh"[j])
        ax.grid(True, which="both", alpha=0.3)
        cmin = np.min([e.coherence[sel] for e in est], axis=0)
        axc.semilogx(f[sel], cmin, lw=0.5, color="C3")
        axc.set_ylim(0, 1.05)
        axc.set_ylabel("min coherence [-]")
        axc.set_xlabel("frequency [Hz]")
        axc.grid(True, which="both", alpha=0.3)
    legend_below(fig, axes[0, 0], ncol=5)
    fig.suptitle("Estimated FRFs, fitted model and minimum coherence over the experiments")
    return save_figure(fig, path, formats)


@figure_style()
def plot_uncertainty_effects(
    model, path, *, channel: int = 1, band_hz=(1.0, 1000.0), n_samples: int = 20, rng=None, unit: str = "rad/V",
    formats=None,
) -> tuple[Path, ...]:
    """Fig. 4b: effect of each uncertainty set on the gain of u{channel+1} -> y.

    Draws, for the modal, additive, multiplicative and combined models, ``n_samples`` random
    instances (uniform real parameters, random stable complex blocks of norm one) over the nominal gain.

    Parameters
    ----------
    model : ExperimentalModel
    path : str or Path
    channel : int
        Input index (default 1: u{2}, as the paper).
    band_hz : (float, float)
    n_samples : int
    rng : numpy.random.Generator or int or None
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.
    """
    rng = np.random.default_rng(rng)
    f = np.geomspace(*band_hz, 1500)
    w = 2 * np.pi * f
    sets = [("modal", model.modal_only), ("additive", model.additive_only),
            ("multiplicative", model.multiplicative_only), ("all (G_exp)", model.G_exp)]
    fig, axes = plt.subplots(2, 2, sharex=True, sharey=True, figsize=(11, 7))
    nominal = np.abs(frequency_response(model.nominal, w)[:, 0, channel])
    for ax, (name, usys) in zip(axes.ravel(), sets, strict=True):
        for k, g in enumerate(usys.sample(n_samples, rng)):
            ax.loglog(f, np.abs(frequency_response(g, w)[:, 0, channel]), color="C0", lw=0.4, alpha=0.6,
                      label="samples" if k == 0 else None)
        ax.loglog(f, nominal, "k", lw=1.2, label="nominal G_yu")
        ax.set_title(f"{name} uncertainty")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="lower left")
    for ax in axes[1]:
        ax.set_xlabel("frequency [Hz]")
    for ax in axes[:, 0]:
        ax.set_ylabel(f"gain u{{{channel + 1}}} -> y [{unit}]")
    fig.suptitle(f"Effect of each uncertainty set on u{{{channel + 1}}} -> y")
    fig.tight_layout()
    return save_figure(fig, path, formats)


def write_figures(identification, recordings, model, out_dir, *, n_samples: int = 20, rng=0,
                  formats=None) -> dict[str, tuple[Path, ...]]:
    """Write Figs. 2a, 2b, 3 and 4b of the identification stage into ``out_dir``.

    Parameters
    ----------
    identification : Identification
    recordings : sequence of Recording
        The experiments (the first one is drawn in Fig. 2a).
    model : ExperimentalModel
    out_dir : str or Path
    n_samples : int
        Random instances per uncertainty set in Fig. 4b.
    rng : seed for the uncertainty samples of Fig. 4b.
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.figure_formats`; None: PNG).

    Returns
    -------
    dict
        Figure name -> the files written (one per format).
    """
    out = Path(out_dir)
    n_u = len(identification.spectra[0].frf)
    lpm = None
    if getattr(identification, "estimator", "welch") == "lpm":
        lpm = [pooled_estimate(identification.frfs(j)) for j in range(n_u)]
    paths = {
        "fig2a": plot_experiment(recordings[0], identification.spectra[0].phases, out / "fig2a_experiment.png",
                                 formats=formats),
        "fig3": plot_frf_fit([identification.welch_frfs(j) for j in range(n_u)], identification.plant.system,
                             out / "fig3_frf_fit.png", lpm=lpm, formats=formats),
        "fig4b": plot_uncertainty_effects(model, out / "fig4b_uncertainty.png", channel=min(1, n_u - 1),
                                          n_samples=n_samples, rng=rng, formats=formats),
    }
    noises = [s.noise for s in identification.spectra if s.noise is not None]
    if noises:
        paths["fig2b"] = plot_noise_spectrum(noises, out / "fig2b_noise.png", weight=identification.noise_weight,
                                             formats=formats)
    return paths
