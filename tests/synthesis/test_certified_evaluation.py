"""The warm-started certified max of closed-loop norms and the minimal realisation of plants,
against closed forms, control.linfnorm (AB13DD) and control's frequency response."""

import control
import numpy as np
import pytest
from synthesis_plants import random_plant

from flexreshape.synthesis import hinfstruct
from flexreshape.synthesis.certified import certified_max, crossing_frequencies
from flexreshape.synthesis.realization import minimal_realization


def _loop(sys):
    return (np.asarray(sys.A, float), np.asarray(sys.B, float), np.asarray(sys.C, float),
            np.asarray(sys.D, float))


def _random_stable(rng, n, m=2, p=2, damping=0.02):
    """Lightly damped modal system: sharp peaks that a warm start must not miss."""
    A = np.zeros((n, n))
    for k in range(0, n - 1, 2):
        w = 10 ** rng.uniform(0, 2)
        A[k:k + 2, k:k + 2] = [[-damping * w, w], [-w, -damping * w]]
    if n % 2:
        A[-1, -1] = -1.0
    return control.ss(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)),
                      0.1 * rng.standard_normal((p, m)))


def test_crossing_of_first_order_lag_is_at_closed_form_frequency():
    # |1 / (jw + 1)| = gamma at w = sqrt(1 / gamma^2 - 1)
    gamma = 0.5
    w = crossing_frequencies(*_loop(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])), gamma)
    assert w == pytest.approx([np.sqrt(3.0)], rel=1e-9)


def test_resonance_peak_matches_closed_form_from_an_offset_warm_start():
    zeta, wn = 0.01, 30.0
    T = control.ss(control.tf([wn * wn], [1.0, 2 * zeta * wn, wn * wn]))
    peak = 1.0 / (2 * zeta * np.sqrt(1 - zeta * zeta))
    for warm in ([1.1 * wn], [], [3.0 * wn]):
        res = certified_max([_loop(T)], [warm], tol=1e-9)
        assert res.value == pytest.approx(peak, rel=2e-9)
        assert res.frequency == pytest.approx(wn * np.sqrt(1 - 2 * zeta * zeta), rel=1e-3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_certified_max_matches_linfnorm_of_every_loop(seed):
    rng = np.random.default_rng(seed)
    systems = [_random_stable(rng, n) for n in (6, 9, 12, 7)]
    norms = [control.linfnorm(s, tol=1e-12)[0] for s in systems]
    # warm frequencies that are wrong on purpose: the level-set iteration must still find the max
    warm = [[10 ** rng.uniform(-1, 3)] for _ in systems]
    res = certified_max([_loop(s) for s in systems], warm, tol=1e-8)
    assert not res.exceeded
    assert res.value == pytest.approx(max(norms), rel=2e-8)
    assert res.value <= max(norms) * (1 + 1e-10)           # the value is attained: a lower bound
    assert res.index == int(np.argmax(norms))
    assert np.all(res.lower <= np.array(norms) * (1 + 1e-10))


def test_bound_stops_the_evaluation_at_a_lower_bound_above_it():
    rng = np.random.default_rng(4)
    systems = [_random_stable(rng, 8) for _ in range(3)]
    norms = [control.linfnorm(s, tol=1e-12)[0] for s in systems]
    bound = 0.5 * max(norms)
    res = certified_max([_loop(s) for s in systems], [[]] * 3, tol=1e-8, bound=bound)
    assert res.exceeded
    assert bound <= res.value <= max(norms) * (1 + 1e-10)


def _with_hidden_states(P, rng, n_unc=3, n_unobs=2):
    """P plus stable states that no input reaches and stable states that no output sees."""
    n, m, p = P.nstates, P.ninputs, P.noutputs
    N = n + n_unc + n_unobs
    A = np.zeros((N, N))
    A[:n, :n] = P.A
    A[n:, n:] = -np.diag(rng.uniform(0.5, 5.0, n_unc + n_unobs))
    # couplings that keep the extra states hidden: uncontrollable ones drive the plant states,
    # unobservable ones are driven by them
    A[:n, n:n + n_unc] = rng.standard_normal((n, n_unc))
    A[n + n_unc:, :n] = rng.standard_normal((n_unobs, n))
    B = np.zeros((N, m))
    B[:n] = P.B
    B[n + n_unc:] = rng.standard_normal((n_unobs, m))
    C = np.zeros((p, N))
    C[:, :n] = P.C
    C[:, n:n + n_unc] = rng.standard_normal((p, n_unc))
    T = np.linalg.qr(rng.standard_normal((N, N)))[0]        # hide them in a dense realisation
    return control.ss(T.T @ A @ T, T.T @ B, C @ T, P.D)


def test_minimal_realization_removes_hidden_states_and_keeps_the_transfer():
    rng = np.random.default_rng(0)
    P = random_plant(2, n=4)
    Pbig = _with_hidden_states(P, rng)
    red = minimal_realization(Pbig)
    # 5 hidden states; in a dense realisation rounding may leave one at the threshold (its Hankel
    # singular value ~1e-15 of the largest)
    assert red.plant.nstates in (P.nstates, P.nstates + 1)
    assert 0.0 < red.hsv_ratio < 1e-14
    w = np.logspace(-2, 3, 40)
    ref = control.frequency_response(P, w).frdata
    got = control.frequency_response(red.plant, w).frdata
    assert np.max(np.abs(got - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_minimal_realization_keeps_unstable_hidden_states():
    # an unstable hidden mode must stay: every closed loop has it, so no controller stabilises
    P = random_plant(1, n=3)
    n, m, p = P.nstates, P.ninputs, P.noutputs
    A = np.block([[P.A, np.zeros((n, 1))], [np.zeros((1, n)), np.array([[0.5]])]])
    Pbig = control.ss(A, np.vstack([P.B, np.zeros((1, m))]), np.hstack([P.C, np.zeros((p, 1))]),
                      P.D)
    red = minimal_realization(Pbig, stability_margin=1e-7)
    assert red.plant.nstates == n + 1
    assert np.max(np.linalg.eigvals(red.plant.A).real) == pytest.approx(0.5, rel=1e-12)


def test_hinfstruct_on_a_non_minimal_plant_matches_the_minimal_one():
    # the same problem in two realisations: 4 extra hidden states must not change the optimum
    P = random_plant(0, n=4)
    Pbig = _with_hidden_states(P, np.random.default_rng(3), 2, 2)
    ref = hinfstruct(P, 1, 1, 2, starts=2, seed=0, minimal=False, warm_start=False)
    got = hinfstruct(Pbig, 1, 1, 2, starts=2, seed=0, minimal=True, warm_start=True)
    assert got.gamma == pytest.approx(ref.gamma, rel=5e-3)
    # the returned gamma is recomputed on the plant as given (its hidden states included)
    cl = Pbig.lft(got.controller, nu=1, ny=1)
    assert got.gamma == pytest.approx(control.linfnorm(cl, tol=1e-10)[0], rel=1e-8)


@pytest.mark.parametrize("bad, err, match", [
    ("not a system", TypeError, "minimal_realization: P must be a control.StateSpace"),
    (control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.1), ValueError, "continuous-time"),
])
def test_minimal_realization_bad_input_raises(bad, err, match):
    with pytest.raises(err, match=match):
        minimal_realization(bad)


def test_minimal_realization_negative_margin_raises():
    with pytest.raises(ValueError, match="minimal_realization: stability_margin must be"):
        minimal_realization(random_plant(0, n=2), stability_margin=-1.0)


def test_certified_objective_matches_the_ab13dd_objective_value_and_gradient():
    # the LPV multi-model objective at random stabilising points, once by AB13DD per plant
    # and once by the certified warm-started max (warm frequencies from the previous point)
    from flexreshape.synthesis import AffineLPV
    from flexreshape.synthesis.closed_loop import augment
    from flexreshape.synthesis.objective import MultiModelObjective

    plants = [random_plant(s, n=5) for s in (0, 1, 2)]
    alphas = np.array([-1.0, 0.0, 1.0])
    tun = AffineLPV.make(2, 1, 1)
    aug = [augment(P, 1, 1, 2) for P in plants]
    ref = MultiModelObjective(aug, tun, alphas, warm_start=False)
    fast = MultiModelObjective(aug, tun, alphas, warm_start=True)
    rng = np.random.default_rng(5)
    theta = np.zeros(tun.n_params)
    theta[:tun.K0.n_params] = tun.K0.theta_from(      # A_K0 = -I, small B_K0, C_K0: stable
        (-np.eye(2), 0.1 * np.ones((2, 1)), 0.1 * np.ones((1, 2)), np.zeros((1, 1))))
    for _ in range(4):
        step = theta + 0.05 * rng.standard_normal(theta.size)
        f_ref, g_ref = ref(step)
        f_new, g_new = fast(step)
        assert np.isfinite(f_ref)
        assert f_new == pytest.approx(f_ref, rel=1e-6)
        assert np.linalg.norm(g_new - g_ref) <= 1e-3 * np.linalg.norm(g_ref)
        theta = step


def _same(a, b):
    return (a.value == b.value and a.index == b.index and a.frequency == b.frequency
            and np.array_equal(a.lower, b.lower) and np.array_equal(a.frequencies, b.frequencies)
            and a.exceeded == b.exceeded and a.fallbacks == b.fallbacks)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_level_set_worker_gives_the_serial_certified_max_bit_for_bit(seed):
    # loops of nearly equal norms (the level moves after the first loop, in either half) and
    # warm starts off the peaks: the worker's tests at a stale level must be made again here
    from flexreshape.synthesis.certified import LevelSetWorker

    rng = np.random.default_rng(seed)
    systems = [_random_stable(rng, int(rng.integers(4, 11))) for _ in range(9)]
    systems = [s * (1.0 / control.linfnorm(s, tol=1e-10)[0]) * rng.uniform(0.97, 1.0)
               for s in systems]
    loops = [_loop(s) for s in systems]
    norms = [control.linfnorm(s, tol=1e-12)[0] for s in systems]
    with LevelSetWorker() as worker:
        for _ in range(3):
            warm = [[10 ** rng.uniform(-1, 3)] for _ in systems]
            ref = certified_max(loops, warm, tol=1e-8)
            got = certified_max(loops, warm, tol=1e-8, worker=worker)
            assert _same(got, ref)
            assert got.value == pytest.approx(max(norms), rel=2e-8)
            # an early stop leaves the worker's answer behind: the next evaluation drains it
            stop = certified_max(loops, warm, tol=1e-8, bound=0.9 * max(norms), worker=worker)
            assert _same(stop, certified_max(loops, warm, tol=1e-8, bound=0.9 * max(norms)))


def test_hinfstruct_with_two_workers_follows_the_serial_trajectory_bit_for_bit():
    plants = [random_plant(s, n=5) for s in range(7)]
    kw = dict(lpv=list(np.linspace(-1.0, 1.0, 7)), starts=1, seed=0, max_iter=25, minimal=True,
              warm_start=True)
    ref = hinfstruct(plants, 1, 1, 2, workers=1, **kw)
    got = hinfstruct(plants, 1, 1, 2, workers=2, **kw)
    assert np.array_equal(got.theta, ref.theta)
    assert np.array_equal(got.gammas, ref.gammas)
    # and the verified gammas bound the norms (control.linfnorm, SLICOT AB13DD)
    for P, a, g in zip(plants, kw["lpv"], got.gammas, strict=True):
        cl = P.lft(got.controller.at(a), nu=1, ny=1)
        assert control.linfnorm(cl, tol=1e-10)[0] <= g * (1 + 1e-7)


def test_hinfstruct_refuses_a_bad_worker_count():
    with pytest.raises(ValueError, match="hinfstruct: workers must be an integer >= 1"):
        hinfstruct(random_plant(0, n=3), 1, 1, 1, workers=0)
