"""The band metric of Fig. 16 against a loop whose true closed-loop FRF is known in closed form.

The measured FRFs are H1 estimates of the synthetic loop of validation_loops.py (simulated by
scipy.signal.dlsim, white sensor noise of known level); the truth is the transfer-function closed
form G / (1 - z^-1 G K) evaluated by python-control, independent of ``loop_responses``.
"""

import control
import numpy as np
import pytest
from validation_loops import DT, closed_form_T_ry, make_experiment

from flexreshape.errors import ArgumentError
from flexreshape.testbed import EsaTestbed
from flexreshape.uncertain import UReal
from flexreshape.validation import (
    closed_loop_frf,
    frf_band_coverage,
    frf_error_decomposition,
    gain_confidence_halfwidth,
    predicted_closed_loop,
    true_closed_loops,
)

ALPHA = 0.0
SEEDS = range(100, 106)
F_RANGE = (5.0, 300.0)
# 2^15 samples per reference channel, 2^12-point Hann window (0.49 Hz, below the 80 Hz mode's
# 3 Hz half-power width, so the resolution bias is small against the random error): 15 averages.
NPERSEG = 2**12


@pytest.fixture(scope="module")
def measured(synthetic_loop):
    _, Gd, K0, K1 = synthetic_loop
    out = []
    for s in SEEDS:
        e, _ = make_experiment(Gd, K0, K1, ALPHA, n_phase=2**15, noise_rms=2e-5, seed=s)
        out.append(closed_loop_frf([e], nperseg=NPERSEG))
    return out


@pytest.fixture(scope="module")
def truth(synthetic_loop, measured):
    """The closed form on the measured grid (first point 0 Hz is left out: predictions need f > 0)."""
    _, Gd, K0, K1 = synthetic_loop
    K = control.ss(K0.A + ALPHA * K1.A, K0.B + ALPHA * K1.B, K0.C + ALPHA * K1.C, K0.D + ALPHA * K1.D, DT)
    f = measured[0].f_hz[1:]
    sel = f <= F_RANGE[1] + 1.0
    return f[sel], closed_form_T_ry(Gd, K, f[sel])[0]


def _coverage(measured, truth, confidence):
    """Pooled fraction of points (coherence >= 0.5) whose interval of |H1| contains |T_true|."""
    f, T = truth
    hits = []
    for m in measured:
        i = np.searchsorted(m.f_hz, f)
        sel = (f >= F_RANGE[0]) & (f <= F_RANGE[1])
        for ch in (0, 1):
            g2 = m.coherence[i[sel], ch]
            ok = g2 >= 0.5
            H = np.abs(m.frf[i[sel], ch])[ok]
            rho = gain_confidence_halfwidth(g2[ok], int(m.n_averages[ch]), confidence)
            hits.append(np.abs(H - np.abs(T[sel, ch][ok])) <= rho * H)
    return np.concatenate(hits)


@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_confidence_interval_covers_the_true_gain_at_its_level(measured, truth, confidence):
    hits = _coverage(measured, truth, confidence)
    assert hits.size > 3000
    # Neighbouring Hann bins are correlated: about half the points are independent; +-0.02 is
    # more than five standard errors at 0.95.
    assert abs(hits.mean() - confidence) < 0.02, hits.mean()


def test_coverage_holds_for_every_seed(measured, truth):
    per_seed = [_coverage([m], truth, 0.95).mean() for m in measured]
    assert min(per_seed) > 0.9 and max(per_seed) < 0.99, per_seed


def test_exact_model_is_within_its_band_at_the_confidence_level(synthetic_loop, measured, truth):
    _, Gd, K0, K1 = synthetic_loop
    f, _ = truth
    pred = predicted_closed_loop(Gd, (K0, K1), ALPHA, f)
    fr = [frf_band_coverage(m, pred, channel=ch, f_range_hz=F_RANGE, coherence_min=0.5)
          for m in measured for ch in (0, 1)]
    pooled = sum(c.fraction_in_band * c.n_points for c in fr) / sum(c.n_points for c in fr)
    # No uncertainty: the band is the nominal, here the truth, so only the interval counts.
    assert abs(pooled - 0.95) < 0.02, pooled
    assert all(c.n_samples == 0 and c.median_band_width_db == 0.0 for c in fr)


def test_uncertain_model_containing_the_truth_passes(synthetic_loop, measured, truth):
    _, Gd, K0, K1 = synthetic_loop
    f, _ = truth
    # Nominal 10 % high, set [0.88, 1.32]: the truth (1.0) is inside
    pred = predicted_closed_loop(UReal("k", 1.1, percent=20) * Gd, (K0, K1), ALPHA, f, epsilon=1.0,
                                 n_samples=30, rng=3)
    for m in measured[:2]:
        for ch in (0, 1):
            c = frf_band_coverage(m, pred, channel=ch, f_range_hz=F_RANGE, coherence_min=0.5)
            assert c.fraction_in_band >= 0.97, c
            # the fixed 0.5 dB around the 10 % high nominal misses most points
            assert c.fraction_within_0p5db_of_nominal < 0.5, c


@pytest.mark.parametrize("model", ["gain 10 % high", "uncertain set above the truth", "mode 3 % higher"])
def test_wrong_model_fails(synthetic_loop, measured, truth, model):
    _, Gd, K0, K1 = synthetic_loop
    f, _ = truth
    f_range = F_RANGE
    if model == "gain 10 % high":
        pred = predicted_closed_loop(1.1 * Gd, (K0, K1), ALPHA, f)
    elif model == "uncertain set above the truth":
        pred = predicted_closed_loop(UReal("k", 1.3, percent=10) * Gd, (K0, K1), ALPHA, f, epsilon=1.0,
                                     n_samples=30, rng=4)
    else:
        G = synthetic_loop[0]
        A = np.array(G.A, dtype=float)
        A[1, 0] *= 1.03**2  # 30 Hz mode at 30.9 Hz
        pred = predicted_closed_loop(control.c2d(control.ss(A, G.B, G.C, G.D), DT, "zoh"), (K0, K1), ALPHA, f)
        # a local error is seen where it is: around the shifted (closed-loop) mode
        f_range = (20.0, 45.0)
    c = frf_band_coverage(measured[0], pred, channel=0, f_range_hz=f_range, coherence_min=0.5)
    assert c.fraction_in_band < 0.5, c


def test_decomposition_separates_estimator_and_model(synthetic_loop, measured, truth):
    _, Gd, K0, K1 = synthetic_loop
    f, T = truth
    wrong = predicted_closed_loop(1.1 * Gd, (K0, K1), ALPHA, f)
    d = frf_error_decomposition(measured[0], wrong, T, channel=0, f_range_hz=F_RANGE, coherence_min=0.9)
    # The model error of a 10 % gain error in the loop: |T'/T| = 1.1 |1 - L| / |1 - 1.1 L|,
    # computed here from the closed form with the scaled plant, no estimate involved.
    K = control.ss(K0.A, K0.B, K0.C, K0.D, DT)
    T11 = closed_form_T_ry(1.1 * Gd, K, f)[0]
    sel = np.isin(f, measured[0].f_hz[(measured[0].coherence[:, 0] >= 0.9)]) & (f >= F_RANGE[0]) & (f <= F_RANGE[1])
    ref = np.abs(20 * np.log10(np.abs(T11[sel, 0]) / np.abs(T[sel, 0])))
    assert d.model_median_db == pytest.approx(np.median(ref), rel=1e-6)
    assert d.estimator_median_db < 0.2 * d.model_median_db
    assert 0.9 < d.estimator_coverage <= 1.0
    assert d.truth_in_band == 0.0


def test_twin_truth_loop_equals_the_twin_measurement_where_coherent():
    """The twin's exact loop against an estimate from the twin's own simulator (short record)."""
    from standin import standin_controller

    from flexreshape.validation import run_closed_loop

    tb = EsaTestbed.default(0)
    K = standin_controller()
    rng = np.random.default_rng(5)
    n = 2**16
    r = np.zeros((2 * n, 2))
    r[:n, 0] = 0.05 * rng.standard_normal(n)
    r[n:, 1] = 0.05 * rng.standard_normal(n)
    from flexreshape.ident.excitation import Phase

    e = run_closed_loop(tb, K, r, 0.5, phases=(Phase("actuator", 0, n, 0), Phase("actuator", n, 2 * n, 1)), seed=1)
    m = closed_loop_frf([e], nperseg=2**13)
    sel = (m.f_hz >= 5) & (m.f_hz <= 300)
    T = true_closed_loops(tb, K, [0.5], m.f_hz[sel])[0.5]
    for ch in (0, 1):
        g2 = m.coherence[sel, ch]
        ok = g2 >= 0.9
        H = np.abs(m.frf[sel, ch][ok])
        rho = gain_confidence_halfwidth(g2[ok], int(m.n_averages[ch]), 0.999)
        assert ok.sum() > 300
        # resolution bias allowance at the lightly damped modes: 2 %
        assert np.mean(np.abs(H - np.abs(T[ok, ch])) <= rho * H + 0.02 * H) > 0.99


def test_confidence_halfwidth_matches_bendat_piersol_for_many_averages():
    # For many averages the t quantile tends to the normal one and n - 1 to n: 1.96 sigma.
    g2 = np.array([0.5, 0.9, 0.99])
    n = 10_000
    sigma = np.sqrt(1 - g2) / (np.sqrt(g2) * np.sqrt(2 * n))
    np.testing.assert_allclose(gain_confidence_halfwidth(g2, n, 0.95), 1.959964 * sigma, rtol=1e-3)
    assert np.isinf(gain_confidence_halfwidth(0.0, 7))[()]
    assert gain_confidence_halfwidth(1.0, 7)[()] == 0.0


def test_band_metric_rejects_bad_input(synthetic_loop, measured, truth):
    _, Gd, K0, K1 = synthetic_loop
    f, T = truth
    pred = predicted_closed_loop(Gd, (K0, K1), ALPHA, f)
    m = measured[0]
    with pytest.raises(TypeError, match="measured must be a ClosedLoopFRF"):
        frf_band_coverage(pred, pred)
    with pytest.raises(TypeError, match="predicted must be a PredictedResponse"):
        frf_band_coverage(m, m)
    with pytest.raises(ArgumentError, match="channel must be 0 or 1"):
        frf_band_coverage(m, pred, channel=2)
    with pytest.raises(ArgumentError, match="f_range_hz must satisfy"):
        frf_band_coverage(m, pred, f_range_hz=(80.0, 5.0))
    with pytest.raises(ArgumentError, match="f_range_hz must be a pair"):
        frf_band_coverage(m, pred, f_range_hz=5.0)
    with pytest.raises(ArgumentError, match="confidence must lie in"):
        frf_band_coverage(m, pred, confidence=95)
    with pytest.raises(ArgumentError, match="no measured frequency with coherence"):
        frf_band_coverage(m, pred, f_range_hz=(400.0, 500.0))
    with pytest.raises(ArgumentError, match="T_true must have shape"):
        frf_error_decomposition(m, pred, T[:-1])
    with pytest.raises(ArgumentError, match="n_averages must be an integer >= 2"):
        gain_confidence_halfwidth(0.9, 1)
    with pytest.raises(TypeError, match="testbed must be an EsaTestbed"):
        true_closed_loops("twin", (K0, K1), [0.0], f)
