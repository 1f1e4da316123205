"""Closed-loop FRFs r{i} -> y from the experiments (paper §4.2, Fig. 16).

The reference drives one actuator at a time (the identification schedule), so the H1 estimate of
r{i} -> y on the phase where r{i} is active is unbiased by the other reference; the disturbance and
sensor noise are uncorrelated with r and only lower the coherence. Each phase gives Welch spectra
(``ident.spectral.frf_h1``); the spectra of several experiments are pooled by their numbers of
averages (the Welch estimate over all segments together), then the FRF and coherence are formed
from the pooled spectra.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flexreshape.errors import ArgumentError
from flexreshape.ident.spectral import DEFAULT_NPERSEG, frf_h1

from .experiments import ClosedLoopExperiment

__all__ = ["ClosedLoopFRF", "FrfAgreement", "closed_loop_frf", "frf_agreement"]


@dataclass(frozen=True)
class ClosedLoopFRF:
    """Measured closed-loop FRF r{i} -> y at one alpha, pooled over experiments.

    Attributes
    ----------
    alpha : float
    f_hz : ndarray (n_freq,)
    frf : ndarray (n_freq, 2) complex
        Column i is r{i} -> y (rad/V).
    coherence : ndarray (n_freq, 2)
        Ordinary coherence of r{i} and y, in [0, 1].
    n_averages : ndarray (2,) int
        Welch segments pooled per channel.
    """

    alpha: float
    f_hz: np.ndarray
    frf: np.ndarray
    coherence: np.ndarray
    n_averages: np.ndarray


def _pow2_at_most(n: int) -> int:
    return 1 << (int(n).bit_length() - 1)


def closed_loop_frf(experiments: Sequence[ClosedLoopExperiment], *, nperseg: int | None = None,
                    min_averages: int = 7) -> ClosedLoopFRF:
    """H1 estimate and coherence of r{i} -> y from closed-loop experiments at one alpha.

    Parameters
    ----------
    experiments : sequence of ClosedLoopExperiment
        Runs at the same alpha, each with ``phases`` marking where each reference channel is active
        (``kind == "actuator"``).
    nperseg : int, optional
        Hann window length. Default: the paper's 2^19, or the largest power of two that gives at
        least ``min_averages`` segments (50 % overlap) on the shortest active phase.
    min_averages : int
        See nperseg.

    Returns
    -------
    ClosedLoopFRF

    Raises
    ------
    TypeError
        If an element is not a ClosedLoopExperiment.
    ArgumentError
        If the list is empty, the alphas or sampling rates differ, or a channel has no active phase.

    References
    ----------
    Paper §4.2, Fig. 16, and eq. (2) (H1 estimate); Bendat & Piersol, Random Data, §9.1.
    """
    exps = list(experiments) if not isinstance(experiments, ClosedLoopExperiment) else [experiments]
    if not exps:
        raise ArgumentError("experiments is empty")
    for e in exps:
        if not isinstance(e, ClosedLoopExperiment):
            raise TypeError(f"experiments must hold ClosedLoopExperiment, got {type(e).__name__}")
    alphas = {e.alpha for e in exps}
    if len(alphas) != 1:
        raise ArgumentError(f"experiments must share one alpha, got {sorted(alphas)}")
    fs = {e.recording.fs for e in exps}
    if len(fs) != 1:
        raise ArgumentError(f"experiments must share one sampling rate, got {sorted(fs)}")
    fs_hz = fs.pop()
    segments = {0: [], 1: []}
    for e in exps:
        for ph in e.phases:
            if ph.kind == "actuator" and ph.channel in segments:
                segments[ph.channel].append((e, ph.start, ph.stop))
    for ch, seg in segments.items():
        if not seg:
            raise ArgumentError(f"no active phase of reference channel {ch + 1} in the experiments")
    if nperseg is None:
        shortest = min(stop - start for seg in segments.values() for _, start, stop in seg)
        # n_avg = 2 n / nperseg - 1 at 50 % overlap
        nperseg = min(DEFAULT_NPERSEG, _pow2_at_most(max(8, 2 * shortest // (min_averages + 1))))
    f = None
    frf, coh, n_avg = [], [], []
    for ch in (0, 1):
        suu = syy = 0.0
        syu = 0.0j
        n_tot = 0
        for e, start, stop in segments[ch]:
            est = frf_h1(e.recording.r[start:stop, ch], e.recording.y[start:stop], fs_hz, nperseg=nperseg)
            f = est.f_hz
            suu = suu + est.n_averages * est.phi_uu
            syy = syy + est.n_averages * est.phi_yy
            syu = syu + est.n_averages * est.phi_yu
            n_tot += est.n_averages
        tiny = np.finfo(float).tiny
        frf.append(syu / np.maximum(suu, tiny))
        coh.append(np.clip(np.abs(syu) ** 2 / np.maximum(suu * syy, tiny), 0.0, 1.0))
        n_avg.append(n_tot)
    return ClosedLoopFRF(exps[0].alpha, f, np.column_stack(frf), np.column_stack(coh), np.array(n_avg))


@dataclass(frozen=True)
class FrfAgreement:
    """How a measured closed-loop FRF compares with a prediction, on its coherent frequencies.

    Attributes
    ----------
    channel : int
    coherence_min : float
        Only frequencies with coherence at least this are compared.
    n_points : int
        Number of compared frequencies.
    median_abs_error_db, p95_abs_error_db : float
        Median and 95th percentile of |20 log10(|measured| / |predicted nominal|)| (dB).
    fraction_in_band : float
        Fraction of the compared points whose measured gain lies within the predicted uncertain
        band (min/max over the samples and the nominal), widened by ``tolerance_db``.
    tolerance_db : float
    """

    channel: int
    coherence_min: float
    n_points: int
    median_abs_error_db: float
    p95_abs_error_db: float
    fraction_in_band: float
    tolerance_db: float


def _check_comparison(measured, predicted, channel, coherence_min) -> None:
    """The arguments shared by the comparisons of a measured FRF with a prediction, or an error."""
    from .prediction import PredictedResponse

    if not isinstance(measured, ClosedLoopFRF):
        raise TypeError(f"measured must be a ClosedLoopFRF, got {type(measured).__name__}")
    if not isinstance(predicted, PredictedResponse):
        raise TypeError(f"predicted must be a PredictedResponse, got {type(predicted).__name__}")
    if channel not in (0, 1) or isinstance(channel, bool):
        raise ArgumentError(f"channel must be 0 or 1, got {channel!r}")
    if not 0 <= coherence_min <= 1:
        raise ArgumentError(f"coherence_min must lie in [0, 1], got {coherence_min!r}")


def frf_agreement(measured: ClosedLoopFRF, predicted, *, channel: int = 0, coherence_min: float = 0.9,
                  tolerance_db: float = 0.5) -> FrfAgreement:
    """Compare a measured closed-loop FRF with a prediction where the coherence is high.

    The prediction's gains are interpolated (linearly in log frequency and dB) onto the measured
    frequencies inside the prediction's range.

    Parameters
    ----------
    measured : ClosedLoopFRF
    predicted : PredictedResponse
    channel : int
        Reference channel (0 is r{1}).
    coherence_min : float in [0, 1]
    tolerance_db : float
        Margin added to the band (the FRF's own random error).

    Returns
    -------
    FrfAgreement

    Raises
    ------
    TypeError, ArgumentError
        Wrong types, a bad channel or threshold, or no coherent point in range.

    References
    ----------
    Paper §4.2 ("excellent agreement between experiment and theoretical prediction").
    """
    _check_comparison(measured, predicted, channel, coherence_min)
    fp = predicted.f_hz
    ok = (measured.f_hz >= max(fp.min(), 1e-12)) & (measured.f_hz <= fp.max()) \
        & (measured.coherence[:, channel] >= coherence_min)
    if not np.any(ok):
        raise ArgumentError(f"no measured frequency with coherence >= {coherence_min} in "
                         f"[{fp.min():g}, {fp.max():g}] Hz")
    f = measured.f_hz[ok]
    pos = fp > 0

    def interp_db(g):
        return np.interp(np.log(f), np.log(fp[pos]), 20 * np.log10(np.maximum(g[pos], 1e-300)))

    gmin, gmax = predicted.gain_band
    meas_db = 20 * np.log10(np.maximum(np.abs(measured.frf[ok, channel]), 1e-300))
    err = np.abs(meas_db - interp_db(np.abs(predicted.T_ry[:, channel])))
    inside = (meas_db >= interp_db(gmin[:, channel]) - tolerance_db) & \
             (meas_db <= interp_db(gmax[:, channel]) + tolerance_db)
    return FrfAgreement(int(channel), float(coherence_min), int(ok.sum()), float(np.median(err)),
                        float(np.percentile(err, 95)), float(np.mean(inside)), float(tolerance_db))
