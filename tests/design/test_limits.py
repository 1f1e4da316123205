import warnings

import control
import numpy as np
import pytest

from flexreshape.analysis import hinf_norm
from flexreshape.design.limits import (
    RequirementConflictWarning,
    bode_sensitivity_integral,
    loop_sensitivity,
    sensitivity_bounds,
)
from flexreshape.design.weights import design_weights
from flexreshape.errors import ArgumentError, DimensionError, NotStableError


def _K_damper():
    """A stabilising rate-like controller for the synthetic plate (checked in the tests)."""
    return control.ss(control.tf([[[40.0, 0.0]], [[-25.0, 0.0]]],
                                 [[[1 / (2 * np.pi * 300), 1]], [[1 / (2 * np.pi * 300), 1]]]))


def test_bode_integral_equals_pi_times_the_unstable_pole():
    a, b, k = 1.5, 6.0, 30.0  # L = k / ((s - a)(s + b)), closed loop s^2 + (b - a) s + k - ab
    L = control.ss(control.tf([k], [1, b - a, -a * b]))
    r = bode_sensitivity_integral(L)
    assert r.relative_degree == 2
    assert r.expected == pytest.approx(np.pi * a, rel=1e-14)
    assert r.value == pytest.approx(np.pi * a, abs=1e-6)


def test_bode_integral_with_relative_degree_one_has_the_minus_half_pi_cb_term():
    L = control.ss(control.tf([3.0, 2.0], [1.0, 1.0, 4.0]))  # lim s L(s) = 3
    r = bode_sensitivity_integral(L)
    assert r.relative_degree == 1
    assert r.value == pytest.approx(-1.5 * np.pi, abs=1e-6)


def test_bode_integral_vanishes_for_the_stable_flexible_loop(plate):
    L, S = loop_sensitivity(plate["G"], _K_damper())
    assert np.all(np.linalg.eigvals(S.A).real < 0)
    r = bode_sensitivity_integral(L)
    assert r.relative_degree >= 2
    assert r.expected == 0.0
    assert abs(r.value) < 1e-5
    # the loop does push |S| well below 1 somewhere: the zero is a balance, not a trivial loop
    w = 2 * np.pi * np.geomspace(1, 300, 2000)
    assert np.min(np.abs(S(1j * w))) < 0.5


def test_bode_integral_rejects_unstable_loops_and_feedthrough():
    with pytest.raises(NotStableError, match="unstable"):
        bode_sensitivity_integral(control.ss(control.tf([-2.0], [1.0, 1.0])))
    with pytest.raises(ValueError, match="strictly proper"):
        bode_sensitivity_integral(control.ss(control.tf([1.0, 1.0], [1.0, 2.0])))
    with pytest.raises(DimensionError, match="SISO"):
        bode_sensitivity_integral(control.ss(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))))
    with pytest.raises(TypeError, match="L"):
        bode_sensitivity_integral([1, 2])


def test_achieved_sensitivity_lies_inside_the_bounds_of_its_own_gamma(plate):
    """Eqs. (33), (35) are necessary: with gamma the closed loop's own d_r levels they must hold."""
    G, W, alpha = plate["G"], plate["W"], -1.0
    H = plate["H"].at(alpha)
    K = _K_damper()
    L, S = loop_sensitivity(G, K)
    T_track = W.W_p * (H - S * G) * W.W_r
    T_eff = W.W_u * (control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.eye(2))
                     - K * S * G) * W.W_r
    g_track, g_eff = hinf_norm(T_track)[0], hinf_norm(T_eff)[0]
    w = 2 * np.pi * np.geomspace(1, 300, 1500)
    s = np.abs(np.asarray(S(1j * w))).ravel()
    bt = sensitivity_bounds(G, H, W, w, gamma=g_track, warn=False)
    assert np.all(bt.lower <= s * (1 + 1e-9)) and np.all(s <= bt.upper_tracking * (1 + 1e-9))
    be = sensitivity_bounds(G, H, W, w, gamma=g_eff, warn=False)
    assert np.all(s <= be.upper_effort * (1 + 1e-9))


def test_conflicting_requirements_raise_a_requirement_conflict_warning(plate):
    # a tracking bound 1000x tighter with an effort bound 20x tighter: H far from G cannot be met
    W = design_weights(2e-6, 0.05, w_u=2.5e-4, tracking_inside=5e-8, tracking_outside=5e-7)
    w = 2 * np.pi * np.geomspace(1, 300, 400)
    with pytest.warns(RequirementConflictWarning, match="exceeds the upper bound"):
        b = sensitivity_bounds(plate["G"], plate["H"].at(1.0), W, w)
    assert np.any(b.conflict)
    assert np.all(b.lower[b.conflict] > b.upper[b.conflict])


def test_the_paper_requirements_on_the_plate_do_not_conflict_at_gamma_one(plate):
    w = 2 * np.pi * np.geomspace(1, 300, 400)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RequirementConflictWarning)
        for a in (-1.0, 0.0, 1.0):
            b = sensitivity_bounds(plate["G"], plate["H"].at(a), plate["W"], w, gamma=1.0)
            assert not np.any(b.conflict)


def test_bounds_reject_bad_inputs(plate):
    G, H, W = plate["G"], plate["H"].at(0.0), plate["W"]
    with pytest.raises(ValueError, match="omega_rad_s"):
        sensitivity_bounds(G, H, W, [-1.0, 2.0])
    with pytest.raises(ValueError, match="gamma"):
        sensitivity_bounds(G, H, W, [1.0], gamma=0.0)
    with pytest.raises(TypeError, match="weights"):
        sensitivity_bounds(G, H, None, [1.0])
    with pytest.raises(DimensionError, match="1 x n_u"):
        loop_sensitivity(G, control.ss([], [], [], np.ones((1, 1))))


# --- performance_limit: the frequency-wise (Parrott) lower bound on gamma ---------------------

def _resonance(wn=2 * np.pi * 10, zeta=0.02):
    return control.ss(control.tf([1.0], [1.0, 2 * zeta * wn, wn * wn]))


def _one_block_plant(a, b=0.7):
    """z = [a w; b w + u], y = w: every controller gives z1 = a w, and K = -b cancels z2."""
    a = control.ss(a)
    n = a.nstates
    A, B = a.A, np.hstack([a.B, np.zeros((n, 1))])
    C = np.vstack([a.C, np.zeros((1, n)), np.zeros((1, n))])
    D = np.array([[a.D[0, 0], 0.0], [b, 1.0], [1.0, 0.0]])
    return control.ss(A, B, C, D)


def test_performance_limit_equals_the_uncontrollable_channel_in_closed_form():
    from flexreshape.design.limits import performance_limit

    wn, zeta = 2 * np.pi * 10, 0.02
    P = _one_block_plant(_resonance(wn, zeta))
    lim = performance_limit(P, nmeas=1, ncon=1)
    # min over K of || [a; b + Q] || = |a(jw)| at every w; its peak is 1/(2 zeta sqrt(1-zeta^2) wn^2)
    w = lim.omega_rad_s
    a = np.abs(1.0 / (wn**2 - w**2 + 2j * zeta * wn * w))
    assert np.allclose(lim.bound, a, rtol=1e-10)
    peak = 1.0 / (2 * zeta * np.sqrt(1 - zeta**2) * wn**2)
    assert lim.peak == pytest.approx(peak, rel=1e-9)
    assert lim.peak_omega_rad_s == pytest.approx(wn * np.sqrt(1 - 2 * zeta**2), rel=1e-5)
    # and the static controller K = -b attains it: the bound is the optimum here
    K = control.ss([], [], [], [[-0.7]])
    T = P.lft(K)
    assert hinf_norm(T)[0] == pytest.approx(peak, rel=1e-6)


def _brute_force_min(F, nmeas, ncon, rng):
    """min over complex Q of sigma_max(P11 + P12 Q P21) by Nelder-Mead from several starts."""
    from scipy.optimize import minimize

    P11, P12, P21 = F[:-nmeas, :-ncon], F[:-nmeas, -ncon:], F[-nmeas:, :-ncon]

    def f(x):
        Q = (x[:ncon * nmeas] + 1j * x[ncon * nmeas:]).reshape(ncon, nmeas)
        return np.linalg.norm(P11 + P12 @ Q @ P21, 2)

    best = np.inf
    x0 = np.linalg.lstsq(P12, -P11 @ np.linalg.pinv(P21), rcond=None)[0].ravel()
    for k in range(4):
        start = np.r_[x0.real, x0.imag] + (0.3 * rng.standard_normal(2 * x0.size) if k else 0)
        r = minimize(f, start, method="Nelder-Mead",
                     options={"xatol": 1e-12, "fatol": 1e-14, "maxiter": 40000, "maxfev": 40000})
        best = min(best, r.fun)
    return best


def test_performance_limit_equals_a_direct_minimisation_over_the_controller_response():
    from flexreshape.design.limits import _parrott, performance_limit

    rng = np.random.default_rng(4)
    # control.rss draws from numpy's global generator: seed it, or P depends on the tests run before
    np.random.seed(4)
    P = control.rss(5, 5, 5, strictly_proper=False)
    P = control.ss(P.A, P.B, P.C, P.D + 0.3 * rng.standard_normal((5, 5)))
    nmeas, ncon = 2, 2                      # P12 3x2, P21 2x3: both blocks of Parrott matter
    w = np.array([0.3, 1.0, 4.0])
    lim = performance_limit(P, w, nmeas=nmeas, ncon=ncon, refine=False)
    for wk, b in zip(w, lim.bound, strict=True):
        F = P.D + P.C @ np.linalg.solve(1j * wk * np.eye(5) - P.A, P.B)
        assert b == pytest.approx(_parrott(F, nmeas, ncon))
        assert b == pytest.approx(_brute_force_min(F, nmeas, ncon, rng), rel=1e-5)


def test_performance_limit_bounds_the_full_order_optimum_from_below(small):
    from flexreshape.design import generalized_plant, performance_limit
    from flexreshape.design.synthesis import full_order_bound

    for alpha in (-1.0, 1.0):
        gp = generalized_plant(small["G"], small["H"], small["W"], alpha=alpha)
        lim = performance_limit(gp)
        achieved, _ = full_order_bound(gp.nominal(), gp.nmeas, gp.ncon, runs=1)
        assert 0 < lim.peak <= achieved * (1 + 1e-6)


def test_performance_limit_rejects_bad_inputs(plate):
    from flexreshape.design import generalized_plant, performance_limit

    gp = generalized_plant(plate["G"], plate["H"], plate["W"], alpha=0.0)
    with pytest.raises(TypeError, match="plant"):
        performance_limit(np.eye(3), nmeas=1, ncon=1)
    with pytest.raises(DimensionError, match="nmeas"):
        performance_limit(gp.nominal())
    with pytest.raises(ValueError, match="ncon"):
        performance_limit(gp.nominal(), nmeas=1, ncon=99)
    with pytest.raises(ArgumentError, match="omega_rad_s"):
        performance_limit(gp, [-1.0, 2.0])
    with pytest.raises(ValueError, match="continuous"):
        performance_limit(control.c2d(control.ss(_resonance()), 1e-3), nmeas=1, ncon=1)


def test_limit_sweep_warns_when_no_controller_can_meet_the_requirements(small):
    import dataclasses

    from flexreshape.design import generalized_plant, limit_sweep, performance_limit

    # a 100x tighter effort bound: moving the first mode to 12 Hz (alpha = 1) needs more effort
    # than any controller can spend
    W = dataclasses.replace(small["W"], W_u=small["W"].W_u * 100.0)
    with pytest.warns(RequirementConflictWarning, match="no controller reaches gamma < 1"):
        sw = limit_sweep(small["G"], small["H"], W, [-1.0, 1.0])
    gp = generalized_plant(small["G"], small["H"], W, alpha=1.0, epsilon=0.0)
    assert sw.limit[1] == performance_limit(gp).peak > 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sw = limit_sweep(small["G"], small["H"], small["W"], [-1.0])   # the fixture's weights there: no conflict
    assert sw.limit[0] < 1.0


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
def test_limit_sweep_in_a_spawn_pool_is_the_serial_sweep_and_matches_each_alpha(small, spawn_pool):
    from flexreshape.analysis import hinf_norm
    from flexreshape.design import closed_loop, generalized_plant, limit_sweep, performance_limit
    from flexreshape.design.problem import ReshapingProblem

    K = ReshapingProblem(small["G_exp"], small["H"], small["W"], order=2).initial_controller(seed=0)
    alphas = np.linspace(-1.0, 1.0, 5)
    ref = limit_sweep(small["G_exp"], small["H"], small["W"], alphas, K)
    got = limit_sweep(small["G_exp"], small["H"], small["W"], alphas, K, executor=spawn_pool)
    for name in ("alphas", "limit", "limit_frequency_hz", "achieved", "achieved_frequency_hz"):
        assert np.array_equal(getattr(got, name), getattr(ref, name), equal_nan=True)
    # each entry is the one-alpha computation (the sweep's bookkeeping keeps the alpha order)
    gp = generalized_plant(small["G_exp"], small["H"], small["W"], alpha=0.5, epsilon=0.0)
    assert got.limit[3] == performance_limit(gp).peak
    assert got.achieved[3] == pytest.approx(hinf_norm(closed_loop(gp, K.at(0.5)).nominal())[0],
                                            rel=1e-6)
