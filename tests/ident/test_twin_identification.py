"""Identification of the digital twin with the paper's schedule (issue 5 acceptance).

One run of the twin (module fixture): three experiments of 2^19 noise-only + 2 x 2^21 excitation
samples at the pipeline's 0.05 V rms (the coil limit is 0.1 V rms, paper §3.1), identified with the
pipeline's settings (LPM estimates, automatic order; the paper's order 14 from the same estimates). The truth
is the twin's own sampled plant (``EsaTestbed.default(seed).plant``, built from ``.truth``), never
the fit.
"""

import numpy as np
import pytest

from flexreshape.ident import (
    Recording,
    additive_weights,
    experimental_model,
    identify,
    multiplicative_weights,
    paper_schedule,
)
from flexreshape.ident.local_polynomial import pooled_estimate
from flexreshape.ident.modal import balanced_reduction, frequency_response, modal_form
from flexreshape.ident.uncertainty import discrepancy_curve
from flexreshape.ident.vector_fit import nrmse

# the module fixture runs once per xdist worker: keep its tests on one (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("twin_identification")

testbed = pytest.importorskip("flexreshape.testbed")


@pytest.fixture(scope="module")
def twin_recordings():
    tb = testbed.EsaTestbed.default(seed=0)
    sched = paper_schedule(0.05, rng=0)
    recs = []
    for k, u in enumerate(sched.u):
        r = tb.open_loop(u, seed=[0, 1, k])
        recs.append(Recording(np.asarray(r.u), np.asarray(r.y).reshape(-1, 1), r.fs))
    return tb, recs


@pytest.fixture(scope="module")
def twin_run(twin_recordings):
    tb, recs = twin_recordings
    idn = identify(recs, strictly_proper=True)
    aw = additive_weights([idn.frfs(j) for j in range(2)], idn.plant.system)
    model = experimental_model(idn.plant.modal, aw, multiplicative_weights(2))
    return tb, idn, model


def _truth_frf(tb, f_hz):
    """Truth of the sampled twin, G(z) = C (zI - A)^-1 B at z = exp(j w T), by its eigendecomposition
    (spot-checked against the twin's own per-frequency solve)."""
    a, b, c = tb.plant.real_form()
    lam, v = np.linalg.eig(a)
    z = np.exp(2j * np.pi * f_hz / tb.fs)
    g = ((c @ v)[0][None, :] / (z[:, None] - lam[None, :])) @ np.linalg.solve(v, b[:, :2])
    spot = tb.frequency_response(f_hz[:: max(f_hz.size // 10, 1)])[:, 0, :2]
    assert np.allclose(g[:: max(f_hz.size // 10, 1)], spot, rtol=1e-8, atol=0)
    return g


def _truth_modes_hz(tb, f_max_hz):
    lam = np.linalg.eigvals(tb.plant.real_form()[0])
    s = np.log(lam[lam.imag > 0]) * tb.fs
    f = np.abs(s) / (2 * np.pi)
    return np.sort(f[f < f_max_hz])


@pytest.mark.slow
def test_twin_fit_reaches_98_percent_nrmse_on_the_pooled_frfs(twin_run):
    _, idn, _ = twin_run
    assert np.all(idn.plant.nrmse_pooled >= 98.0)


@pytest.mark.slow
def test_twin_modes_in_the_band_are_recovered_within_half_a_percent(twin_run):
    tb, idn, _ = twin_run
    found = idn.plant.modal.natural_frequencies_hz
    for f_true in _truth_modes_hz(tb, 140.0):
        assert np.min(np.abs(found - f_true)) / f_true < 5e-3


@pytest.mark.slow
def test_twin_additive_uncertainty_alone_covers_the_truth_frf_in_5_to_160_hz(twin_run):
    tb, _, model = twin_run
    f = np.linspace(5, 160, 40000)
    g_true = _truth_frf(tb, f)
    g_nom = frequency_response(model.nominal, 2 * np.pi * f)[:, 0, :]
    for j in range(2):
        r = np.abs(frequency_response(model.add_weights[j], 2 * np.pi * f)[:, 0, 0])
        # |G_true - G_yu| <= |r_add|: the truth is G_exp at Delta_mod = 0, Delta_mul = 0 and
        # Delta_add(j w) = (G_true - G_yu) / r_add, of modulus <= 1 (eq. 6)
        assert np.all(np.abs(g_true[:, j] - g_nom[:, j]) <= r)


@pytest.mark.slow
def test_twin_additive_weights_stay_within_10_db_of_the_discrepancy_envelope(twin_run):
    _, idn, model = twin_run
    for j in range(2):
        curve, w = discrepancy_curve(idn.frfs(j), idn.plant.system, j)
        # envelope: the largest point of each of 300 log-frequency bins, at that point
        edges = np.linspace(np.log(w[0]), np.log(w[-1]), 301)
        k = np.clip(np.searchsorted(edges, np.log(w), side="right") - 1, 0, 299)
        top = np.full(300, -1)
        for i in np.argsort(curve):
            top[k[i]] = i
        top = top[top >= 0]
        r = np.abs(frequency_response(model.add_weights[j], w[top])[:, 0, 0])
        gap_db = 20 * np.log10(r / curve[top])
        assert np.min(gap_db) >= -1e-6  # covering
        assert np.median(gap_db) <= 10.0


@pytest.mark.slow
def test_twin_noise_weight_bounds_99_percent_of_the_noise_asd(twin_run):
    _, idn, _ = twin_run
    mag = idn.noise_weight.magnitude(2 * np.pi * idn.noise_f_hz)
    assert np.mean(mag >= idn.noise_asd) >= 0.99


@pytest.fixture(scope="module")
def twin_order14(twin_run):
    # The paper's order 14 from the same channel fits (what fit_plant(order=14) reduces: the
    # vector fits do not depend on the order), in modal form.
    tb, idn, _ = twin_run
    modal = modal_form(balanced_reduction(idn.plant.aggregated, 14))
    return tb, idn, modal, additive_weights([idn.frfs(j) for j in range(2)], modal.system)


def _pairs_near(system, f_hz, rel=5e-3):
    lam = np.linalg.eigvals(np.asarray(system.A))
    lam = lam[lam.imag > 0]
    return lam[np.abs(np.abs(lam) / (2 * np.pi) / f_hz - 1) < rel]


@pytest.mark.slow
def test_twin_lpm_estimate_is_unbiased_at_the_first_mode_where_welch_is_not(twin_run):
    # Reference: the twin's own sampled plant. Welch's 2^19 Hann window is wider in frequency than
    # the 0.048 %-damped first bending mode; the LPM on the whole 2^21-sample phase is not.
    tb, idn, _ = twin_run
    assert idn.estimator == "lpm"  # the full records resolve the mode: no fall-back to Welch
    f1 = _truth_modes_hz(tb, 11.0)[0]
    for j in range(2):
        lpm = pooled_estimate(idn.frfs(j))
        welch = pooled_estimate(idn.welch_frfs(j))
        near = np.abs(lpm.f_hz - f1) < 0.005
        lpm_err = np.max(np.abs(lpm.frf[near] / _truth_frf(tb, lpm.f_hz[near])[:, j] - 1))
        k = int(np.argmin(np.abs(welch.f_hz - f1)))
        welch_err = abs(welch.frf[k] / _truth_frf(tb, welch.f_hz[k : k + 1])[0, j] - 1)
        assert welch_err > 0.08
        assert lpm_err < 0.02


@pytest.mark.slow
def test_twin_first_bending_mode_is_one_pole_pair_close_to_the_truth(twin_run, twin_order14):
    tb, idn, _ = twin_run
    _, _, plant14, _ = twin_order14
    lam = np.linalg.eigvals(tb.plant.real_form()[0])
    s = np.log(lam[lam.imag > 0]) * tb.fs
    s1 = s[np.argmin(np.abs(np.abs(s) / (2 * np.pi) - 10.16))]
    f1, z1 = abs(s1) / (2 * np.pi), -s1.real / abs(s1)
    for system in (idn.plant.system, plant14.system):
        pairs = _pairs_near(system, f1)
        assert pairs.size == 1  # one pair within 0.5 %, not a cluster fitting the window's bias
        assert abs(abs(pairs[0]) / (2 * np.pi) / f1 - 1) < 1e-5
        assert abs(-pairs[0].real / abs(pairs[0]) / z1 - 1) < 0.02


@pytest.mark.slow
def test_twin_order_14_reaches_98_percent_nrmse_on_the_pooled_lpm_frfs(twin_order14):
    _, idn, plant14, _ = twin_order14
    for j in range(2):
        pool = pooled_estimate(idn.frfs(j))
        sel = (pool.f_hz >= 5.0) & (pool.f_hz <= 160.0)
        g = frequency_response(plant14.system, pool.omega_rad_s[sel])[:, 0, j]
        assert nrmse(pool.frf[sel], g) >= 98.0


@pytest.mark.slow
def test_twin_additive_weight_has_no_window_bias_peak_at_the_first_mode(twin_order14):
    # With the Welch estimate the weight was 26 % / 39 % of |G| at 10.16 Hz (4-6 % nearby): the
    # window bias. Reference: |G_yu| itself at the truth's first mode.
    tb, _, plant14, weights = twin_order14
    f1 = _truth_modes_hz(tb, 11.0)[0]
    w = np.array([2 * np.pi * f1])
    for j, b in enumerate(weights):
        ratio = np.abs(b.system(1j * w[0])) / np.abs(frequency_response(plant14.system, w)[0, 0, j])
        assert ratio < 0.1


def test_twin_additive_weights_have_no_peak_hidden_between_the_frequency_points(twin_order14):
    # The weight must bound the discrepancy at every frequency, not only on the estimate's grid; a
    # section narrower than the grid spacing would put its peak between the points (a 1.7e-6
    # damped pole at 10.16 Hz did, and made the mu analysis of the design report ~40). Reference:
    # the Hamiltonian H-infinity norm of the weight against its maximum on the estimate's grid.
    from flexreshape.analysis import hinf_norm

    # the paper's G_exp order (14)
    _, idn, _, weights = twin_order14
    f = idn.frfs(0)[0].f_hz
    w = 2 * np.pi * f[(f >= 5.0) & (f <= 160.0)]
    for W in (b.system for b in weights):
        on_grid = np.max(np.abs(W(1j * w)))
        peak, _ = hinf_norm(W)
        assert peak <= 2.0 * on_grid, (peak, on_grid)
