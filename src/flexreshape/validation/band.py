"""Whether a measured closed-loop FRF lies within the predicted uncertain band (paper §4.2, Fig. 16).

The paper finds the measured r -> y "in excellent agreement" with the prediction over the uncertainty
subset scaled to 10 %. Two sources of spread are compared here, each with its own documented size:

- the model's: the band [min, max] of |T_ry| over the nominal plant and the sampled members of the
  epsilon-scaled uncertainty set (``PredictedResponse.gain_band``; sampled, so an inner estimate of
  the true range: a point outside the sampled band may still lie inside the set);
- the estimate's: a confidence interval of |H1| from the coherence and the number of averages.

A measured point is *within the band* when its confidence interval meets the band. On the twin the
true closed loop is known exactly (``true_closed_loops``), and ``frf_error_decomposition`` splits the
measured-vs-predicted error into the estimator's part (measured vs true) and the model's part
(predicted nominal vs true).

The confidence interval. Conditional on the reference, the H1 estimate over n segments is
H_hat = H + sum(X_k* N_k) / sum(|X_k|^2), complex Gaussian about H; its projection on the direction
of H_hat is, to first order in |H_hat - H| / |H|, the magnitude error |H_hat| - |H|. With the noise
variance estimated from the residuals (n - 1 complex degrees of freedom) the projection divided by
its estimated standard deviation is Student-t with 2 (n - 1) degrees of freedom, which gives the
relative half-width

    rho = t_{(1 + c)/2, 2(n-1)} * sqrt((1 - gamma^2) / (2 (n - 1) gamma^2))

at confidence c (Bendat & Piersol, Random Data, 4th ed., §9.2.4 and eq. (9.73): the standard
deviation sqrt(1 - gamma^2) / (|gamma| sqrt(2 n)) with n replaced by the residual degrees of
freedom). Welch segments overlapped by 50 % are not independent, and the first-order expansion
needs rho << 1 (coherence near one); both are checked by simulation in the tests (coverage of the
true FRF over many seeds), and on the twin (coverage of its exact closed loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from flexreshape.analysis import freqresp
from flexreshape.errors import ArgumentError

from .frf import ClosedLoopFRF, _check_comparison

__all__ = [
    "BandCoverage",
    "EpsilonFloor",
    "epsilon_floor",
    "FrfErrorDecomposition",
    "gain_confidence_halfwidth",
    "frf_band_coverage",
    "frf_error_decomposition",
    "true_closed_loops",
]


def gain_confidence_halfwidth(coherence, n_averages: int, confidence: float = 0.95) -> np.ndarray:
    """Relative half-width rho of the confidence interval of |H1|: |H| in |H_hat| (1 -+ rho).

    Parameters
    ----------
    coherence : array_like
        Estimated ordinary coherence gamma^2 in [0, 1].
    n_averages : int
        Welch segments n (>= 2) behind the estimate.
    confidence : float in (0, 1)
        Two-sided confidence level c.

    Returns
    -------
    ndarray
        rho = t_{(1+c)/2, 2(n-1)} sqrt((1 - gamma^2) / (2 (n - 1) gamma^2)); infinite where the
        coherence is zero.

    Raises
    ------
    ArgumentError
        If n_averages < 2 or confidence is outside (0, 1).

    References
    ----------
    Bendat & Piersol, Random Data, 4th ed., Wiley 2010, §9.2.4, eq. (9.73); module docstring.
    """
    if isinstance(n_averages, bool) or not isinstance(n_averages, (int, np.integer)) or n_averages < 2:
        raise ArgumentError(f"n_averages must be an integer >= 2, got {n_averages!r}")
    c = float(confidence)
    if not 0.0 < c < 1.0:
        raise ArgumentError(f"confidence must lie in (0, 1), got {confidence!r}")
    g2 = np.clip(np.asarray(coherence, dtype=float), 0.0, 1.0)
    dof = 2 * (int(n_averages) - 1)
    with np.errstate(divide="ignore"):
        return stats.t.ppf(0.5 + c / 2, dof) * np.sqrt((1.0 - g2) / (dof * g2))


@dataclass(frozen=True)
class BandCoverage:
    """How much of a measured closed-loop FRF lies within the predicted uncertain band.

    Attributes
    ----------
    channel : int
        Reference channel (0 is r{1}).
    f_range_hz : tuple of float
        Compared band of frequencies (Hz).
    coherence_min : float
        Only frequencies with coherence at least this are compared.
    confidence : float
        Level of the estimate's confidence interval.
    epsilon : float
        Scaling of the uncertainty set behind the band.
    n_samples : int
        Sampled members of the set (the band is their min/max with the nominal).
    n_points : int
        Compared frequencies.
    fraction_in_band : float
        Fraction of the compared points whose confidence interval of |measured| meets the band
        [min, max] of |T_ry| over the nominal and the samples.
    fraction_within_0p5db_of_nominal : float
        Fraction of the same points with |20 log10(|measured| / |nominal|)| <= 0.5 dB (the
        fixed-tolerance reading, for comparison).
    median_halfwidth_db : float
        Median of 20 log10(1 + rho), the confidence half-width (dB).
    median_band_width_db : float
        Median of 20 log10(max / min), the width of the band (dB).
    fraction_in_outer_band : float or None
        Fraction of the points whose interval meets the certified outer band: an upper bound on
        the fraction that any band of the epsilon-set can hold (None without
        ``predicted.T_ry_radius``, or where the measured points are not the predicted frequencies).
    median_outer_band_width_db : float or None
        Median width of the outer band (dB; inf where its lower edge is 0).
    """

    channel: int
    f_range_hz: tuple
    coherence_min: float
    confidence: float
    epsilon: float
    n_samples: int
    n_points: int
    fraction_in_band: float
    fraction_within_0p5db_of_nominal: float
    median_halfwidth_db: float
    median_band_width_db: float
    fraction_in_outer_band: float | None = None
    median_outer_band_width_db: float | None = None


@dataclass(frozen=True)
class FrfErrorDecomposition:
    """Measured-vs-predicted error split with the exact closed loop as reference (all gains in dB).

    Attributes
    ----------
    channel : int
    f_range_hz : tuple of float
    coherence_min, confidence : float
    n_points : int
        Compared frequencies (same selection as :class:`BandCoverage`).
    total_median_db, total_p95_db : float
        |20 log10(|measured| / |nominal|)|: what the old agreement measures.
    estimator_median_db, estimator_p95_db, estimator_max_db : float
        |20 log10(|measured| / |true|)|: the estimate's random error and bias.
    estimator_coverage : float
        Fraction of points whose confidence interval of |measured| contains |true|; about the
        confidence level when the interval is right.
    model_median_db, model_p95_db, model_max_db : float
        |20 log10(|nominal| / |true|)|: the model's error, no measurement involved.
    truth_in_band : float
        Fraction of points where |true| lies in the predicted band [min, max].
    truth_in_outer_band : float or None
        Fraction of points where |true| lies in the certified outer band (None as in
        :class:`BandCoverage`).
    """

    channel: int
    f_range_hz: tuple
    coherence_min: float
    confidence: float
    n_points: int
    total_median_db: float
    total_p95_db: float
    estimator_median_db: float
    estimator_p95_db: float
    estimator_max_db: float
    estimator_coverage: float
    model_median_db: float
    model_p95_db: float
    model_max_db: float
    truth_in_band: float
    truth_in_outer_band: float | None = None


@dataclass(frozen=True)
class EpsilonFloor:
    """The smallest uncertainty scale whose band could hold a given fraction of the measured points.

    Attributes
    ----------
    channel : int
    level : float
        The fraction asked for (the requirement: 0.95).
    epsilons : tuple of float
        Scales tried, increasing.
    max_fraction : tuple of float
        For each, a certified upper bound on the fraction of the compared points whose confidence
        interval meets the band of any member of that epsilon-set (the outer band's fraction).
    floor : float
        The largest tried epsilon whose bound is below ``level``: no uncertainty set scaled to
        epsilon <= floor explains ``level`` of the points (0.0 if even the smallest one may).
    """

    channel: int
    level: float
    epsilons: tuple
    max_fraction: tuple
    floor: float


def _selection(measured, predicted, channel, f_range_hz, coherence_min, confidence):
    """Checked arguments and the compared points: (mask on measured.f_hz, dB interpolator, rho)."""
    _check_comparison(measured, predicted, channel, coherence_min)
    try:
        lo, hi = (float(v) for v in f_range_hz)
    except (TypeError, ValueError):
        raise ArgumentError(f"f_range_hz must be a pair (low, high) in Hz, got {f_range_hz!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
        raise ArgumentError(f"f_range_hz must satisfy 0 <= low < high, got {f_range_hz!r}")
    fp = predicted.f_hz
    pos = fp > 0
    if pos.sum() < 1:
        raise ArgumentError("predicted has no positive frequency")
    fm = measured.f_hz
    ok = (fm >= max(lo, fp[pos].min())) & (fm <= min(hi, fp.max())) & (measured.coherence[:, channel] >= coherence_min)
    if not np.any(ok):
        raise ArgumentError(f"no measured frequency with coherence >= {coherence_min} in "
                            f"[{max(lo, fp[pos].min()):g}, {min(hi, fp.max()):g}] Hz")
    rho = gain_confidence_halfwidth(measured.coherence[ok, channel], int(measured.n_averages[channel]),
                                    confidence)
    logf = np.log(fm[ok])

    def interp_db(g):
        """Gains on predicted.f_hz interpolated (log frequency, dB) onto the compared points."""
        return np.interp(logf, np.log(fp[pos]), 20 * np.log10(np.maximum(np.abs(g[pos]), 1e-300)))

    return ok, interp_db, rho, (lo, hi)


def _on_grid(measured, predicted, ok):
    """Indices into predicted.f_hz of the compared measured points, or None where they are not all
    predicted frequencies (the outer band is certified only where it was computed)."""
    fp, fm = predicted.f_hz, measured.f_hz[ok]
    k = np.clip(np.searchsorted(fp, fm), 0, fp.size - 1)
    k = np.where((k > 0) & (np.abs(fp[k - 1] - fm) < np.abs(fp[k] - fm)), k - 1, k)
    if not np.all(np.abs(fp[k] - fm) <= 1e-9 * np.maximum(np.abs(fm), 1.0)):
        return None
    if predicted.T_ry_radius is not None and np.any(np.isnan(predicted.T_ry_radius[k])):
        return None  # not computed there
    return k


def _outer_db(predicted, channel, k):
    """The certified outer band in dB at predicted indices k (lower edge -inf where it is 0)."""
    lo, hi = predicted.outer_band
    with np.errstate(divide="ignore"):
        return 20 * np.log10(lo[k, channel]), 20 * np.log10(hi[k, channel])


def _band_db(predicted, channel, interp_db):
    gmin, gmax = predicted.gain_band
    return interp_db(gmin[:, channel]), interp_db(gmax[:, channel])


def _interval_db(measured_gain, rho):
    """The confidence interval [|H|(1 - rho), |H|(1 + rho)] in dB (lower end -inf where rho >= 1)."""
    with np.errstate(divide="ignore"):
        return (20 * np.log10(np.maximum(measured_gain * (1 - rho), 0.0)),
                20 * np.log10(measured_gain * (1 + rho)))


def frf_band_coverage(measured: ClosedLoopFRF, predicted, *, channel: int = 0, f_range_hz=(5.0, 80.0),
                      coherence_min: float = 0.9, confidence: float = 0.95) -> BandCoverage:
    """Fraction of the coherent measured points whose confidence interval meets the predicted band.

    Parameters
    ----------
    measured : ClosedLoopFRF
    predicted : PredictedResponse
        Its band is the min/max gain over the nominal and ``T_ry_samples``; without samples the
        band is the nominal alone.
    channel : int
        Reference channel (0 is r{1}).
    f_range_hz : (float, float)
        Compared frequencies (Hz), default the requirement's 5-80 Hz.
    coherence_min : float in [0, 1]
    confidence : float in (0, 1)
        Level of the confidence interval of |measured| (:func:`gain_confidence_halfwidth`).

    Returns
    -------
    BandCoverage

    Raises
    ------
    TypeError
        If measured or predicted is of the wrong type.
    ArgumentError
        A bad channel, threshold, range or level, or no coherent point in range.

    References
    ----------
    Paper §4.2, Fig. 16; module docstring.
    """
    ok, interp_db, rho, rng_hz = _selection(measured, predicted, channel, f_range_hz, coherence_min, confidence)
    gain = np.abs(measured.frf[ok, channel])
    lo_db, hi_db = _interval_db(gain, rho)
    bmin, bmax = _band_db(predicted, channel, interp_db)
    inside = (hi_db >= bmin) & (lo_db <= bmax)
    meas_db = 20 * np.log10(np.maximum(gain, 1e-300))
    nominal = np.abs(meas_db - interp_db(predicted.T_ry[:, channel])) <= 0.5
    outer = width = None
    k = _on_grid(measured, predicted, ok) if predicted.T_ry_radius is not None else None
    if k is not None:
        olo, ohi = _outer_db(predicted, channel, k)
        outer = float(np.mean((hi_db >= olo) & (lo_db <= ohi)))
        width = float(np.median(ohi - olo))
    return BandCoverage(int(channel), rng_hz, float(coherence_min), float(confidence), float(predicted.epsilon),
                        int(predicted.T_ry_samples.shape[0]), int(ok.sum()), float(np.mean(inside)),
                        float(np.mean(nominal)), float(np.median(20 * np.log10(1 + rho))),
                        float(np.median(bmax - bmin)), outer, width)


def frf_error_decomposition(measured: ClosedLoopFRF, predicted, T_true, *, channel: int = 0,
                            f_range_hz=(5.0, 80.0), coherence_min: float = 0.9,
                            confidence: float = 0.95) -> FrfErrorDecomposition:
    """Split the measured-vs-nominal error into the estimator's and the model's, against the truth.

    Parameters
    ----------
    measured : ClosedLoopFRF
    predicted : PredictedResponse
    T_true : array_like (n_freq, 2) complex
        The exact r -> y on ``predicted.f_hz`` (``true_closed_loops``).
    channel, f_range_hz, coherence_min, confidence
        As :func:`frf_band_coverage` (the same points are compared).

    Returns
    -------
    FrfErrorDecomposition

    Raises
    ------
    TypeError, ArgumentError
        As :func:`frf_band_coverage`; a T_true whose shape is not (len(predicted.f_hz), 2).

    References
    ----------
    Paper §4.2; module docstring.
    """
    ok, interp_db, rho, rng_hz = _selection(measured, predicted, channel, f_range_hz, coherence_min, confidence)
    T = np.asarray(T_true)
    if T.shape != (predicted.f_hz.size, 2):
        raise ArgumentError(f"T_true must have shape ({predicted.f_hz.size}, 2) (predicted.f_hz, two "
                            f"references), got {T.shape}")
    gain = np.abs(measured.frf[ok, channel])
    meas_db = 20 * np.log10(np.maximum(gain, 1e-300))
    true_db = interp_db(T[:, channel])
    nom_db = interp_db(predicted.T_ry[:, channel])
    lo_db, hi_db = _interval_db(gain, rho)
    bmin, bmax = _band_db(predicted, channel, interp_db)
    total, est, model = np.abs(meas_db - nom_db), np.abs(meas_db - true_db), np.abs(nom_db - true_db)
    truth_outer = None
    k = _on_grid(measured, predicted, ok) if predicted.T_ry_radius is not None else None
    if k is not None:
        olo, ohi = _outer_db(predicted, channel, k)
        truth_outer = float(np.mean((true_db >= olo) & (true_db <= ohi)))
    return FrfErrorDecomposition(
        int(channel), rng_hz, float(coherence_min), float(confidence), int(ok.sum()),
        float(np.median(total)), float(np.percentile(total, 95)),
        float(np.median(est)), float(np.percentile(est, 95)), float(np.max(est)),
        float(np.mean((true_db >= lo_db) & (true_db <= hi_db))),
        float(np.median(model)), float(np.percentile(model, 95)), float(np.max(model)),
        float(np.mean((true_db >= bmin) & (true_db <= bmax))), truth_outer)


def epsilon_floor(measured: ClosedLoopFRF, predicted, lft, blk, *, channel: int = 0, level: float = 0.95,
                  epsilons=(0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.7, 1.0), f_range_hz=(5.0, 80.0),
                  coherence_min: float = 0.9, confidence: float = 0.95) -> EpsilonFloor:
    """How large the uncertainty set must at least be for its band to hold ``level`` of the points.

    A compared point is held at epsilon when its confidence interval meets the band of some member
    of the epsilon-set. The points whose interval meets ``predicted``'s sampled band are held at
    every epsilon >= ``predicted.epsilon`` (the samples are members, and the sets are nested). For
    each epsilon (increasing) the certified outer band (``analysis.DeviationBound``) is computed at
    the points not held yet; a point it does not reach is held by no member, and a point held
    stays held. The fraction held is thus an upper bound on what any band of that set can hold,
    and it grows with epsilon, so every epsilon up to the returned ``floor`` falls short of
    ``level``. The first entry, at the prediction's own epsilon, is the certified counterpart of
    ``frf_band_coverage``'s sampled fraction.

    Parameters
    ----------
    measured : ClosedLoopFRF
    predicted : PredictedResponse
        Its frequencies must contain the compared measured points.
    lft : ndarray (len(predicted.f_hz), nz + 1, nw + 2) complex
        The closed loop's LFT on predicted.f_hz (``prediction.closed_loop_lft``), Delta normalised.
    blk : array_like
        Its block structure (``UncertainSystem.blk``).
    channel : int
    level : float in (0, 1]
    epsilons : sequence of float
        Scales to try, increasing within [predicted.epsilon, 1].
    f_range_hz, coherence_min, confidence
        As :func:`frf_band_coverage`.

    Returns
    -------
    EpsilonFloor

    Raises
    ------
    TypeError, ArgumentError
        As :func:`frf_band_coverage`; a bad level or epsilons; measured points that are not
        predicted frequencies; an lft of another shape.

    References
    ----------
    Paper §4.2 (the 10 % subset); module docstring; ``analysis.DeviationBound``.
    """
    from flexreshape.analysis import DeviationBound

    ok, interp_db, rho, _ = _selection(measured, predicted, channel, f_range_hz, coherence_min, confidence)
    lv = float(level)
    if not 0.0 < lv <= 1.0:
        raise ArgumentError(f"level must lie in (0, 1], got {level!r}")
    eps = np.asarray(epsilons, dtype=float).ravel()
    if eps.size == 0 or not np.all(np.isfinite(eps)) or eps[0] < predicted.epsilon or np.any(eps > 1) \
            or np.any(np.diff(eps) <= 0):
        raise ArgumentError(f"epsilons must increase within [predicted.epsilon = {predicted.epsilon:g}, 1], "
                            f"got {epsilons!r}")
    N = np.asarray(lft)
    if N.ndim != 3 or N.shape[0] != predicted.f_hz.size:
        raise ArgumentError(f"lft must be a stack over the {predicted.f_hz.size} predicted frequencies, "
                            f"got shape {N.shape}")
    k = _on_grid(measured, predicted, ok)
    if k is None:
        raise ArgumentError("the compared measured frequencies are not predicted.f_hz: the outer band "
                            "is certified only where it is computed")
    gain = np.abs(measured.frf[ok, channel])
    lo_db, hi_db = _interval_db(gain, rho)
    bmin, bmax = _band_db(predicted, channel, interp_db)
    held = (hi_db >= bmin) & (lo_db <= bmax)
    fractions, floor = [], 0.0
    for e in eps:
        todo = np.flatnonzero(~held)
        if todo.size:
            r = DeviationBound(N[k[todo]], blk).entry_radius(float(e), 0, channel)
            g = np.abs(N[k[todo], -1, N.shape[2] - 2 + channel])
            with np.errstate(divide="ignore"):
                olo, ohi = 20 * np.log10(np.maximum(g - r, 0.0)), 20 * np.log10(g + r)
            held[todo] = (hi_db[todo] >= olo) & (lo_db[todo] <= ohi)
        frac = float(np.mean(held))
        fractions.append(frac)
        if frac < lv:
            floor = float(e)
        else:
            break
    return EpsilonFloor(int(channel), lv, tuple(float(e) for e in eps[: len(fractions)]), tuple(fractions), floor)


def true_closed_loops(testbed, controller, alphas, f_hz, *, delay_samples: int = 1) -> dict:
    """The twin's exact r -> y at frozen alphas: its truth plant in the sampled loop, no noise.

    Parameters
    ----------
    testbed : EsaTestbed
        Its truth plant (discrete, ZOH at fs: ``EsaTestbed.frequency_response``) is the plant.
    controller : see :func:`~flexreshape.validation.controller.frozen_controller`
    alphas : sequence of float
    f_hz : array_like (n_freq,)
        Frequencies (Hz), up to the Nyquist frequency.
    delay_samples : int
        Computational delay of the loop (the twin: 1).

    Returns
    -------
    dict
        alpha -> ndarray (n_freq, 2) complex, T_ry = G / (1 - z^-d G K(alpha)) with the truth G
        (rad/V).

    Raises
    ------
    TypeError
        If testbed is not an EsaTestbed; the errors of ``frozen_controller``.
    ArgumentError
        Frequencies outside [0, fs/2].

    References
    ----------
    Paper §4.2; the loop of ``EsaTestbed.closed_loop``.
    """
    from flexreshape.testbed import EsaTestbed

    from .controller import frozen_controller
    from .prediction import loop_responses

    if not isinstance(testbed, EsaTestbed):
        raise TypeError(f"testbed must be an EsaTestbed, got {type(testbed).__name__}")
    f = np.asarray(f_hz, dtype=float).ravel()
    if f.size == 0 or not np.all(np.isfinite(f)) or np.any(f < 0) or np.any(f > testbed.fs / 2):
        raise ArgumentError(f"f_hz must be finite frequencies in [0, {testbed.fs / 2}] Hz")
    w = 2 * np.pi * f
    zd = np.exp(-1j * w * int(delay_samples) / testbed.fs)
    G = testbed.frequency_response(f)[:, 0, :2]
    out = {}
    for a in alphas:
        K = frozen_controller(controller, float(a), dt=1.0 / testbed.fs)
        Kf = freqresp(K, w)[:, :, 0]
        out[float(a)] = loop_responses(G, Kf, zd)[0]
    return out
