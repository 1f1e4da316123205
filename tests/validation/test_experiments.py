"""Closed-loop experiments on the twin: paths, coil RMS, controller forms, and the FRF chain."""

import control
import numpy as np
import pytest
from standin import standin_controller

from flexreshape.errors import ArgumentError
from flexreshape.ident.excitation import paper_schedule
from flexreshape.runtime import LPVController
from flexreshape.testbed import EsaTestbed, Recording, linear_controller
from flexreshape.uncertain import UComplex
from flexreshape.validation import (
    closed_loop_experiments,
    closed_loop_frf,
    coil_rms,
    control_rms_summary,
    frf_agreement,
    frozen_controller,
    predicted_closed_loop,
    run_closed_loop,
    run_validation,
)


@pytest.fixture(scope="module")
def twin():
    return EsaTestbed.default(0)


@pytest.fixture(scope="module")
def controller():
    return standin_controller()


def truth_plant(tb):
    A, B, C = tb.plant.real_form()
    return control.ss(A, B[:, :2], C, np.zeros((1, 2)), 1 / tb.fs)


def test_closed_loop_frf_on_the_twin_matches_the_truth_loop(twin, controller):
    sched = paper_schedule(0.05, n_experiments=1, length_scale=1 / 64, rng=3)
    exps = closed_loop_experiments(twin, controller, sched, alphas=(-1.0, 1.0), seed=1)
    assert set(exps) == {-1.0, 1.0}
    Gd = truth_plant(twin)
    for a, runs in exps.items():
        est = closed_loop_frf(runs)
        sel = (est.f_hz > 5) & (est.f_hz < 200)
        pred = predicted_closed_loop(Gd, controller, a, est.f_hz[sel])
        assert pred.stable
        for ch in (0, 1):
            ag = frf_agreement(est, pred, channel=ch, coherence_min=0.95)
            assert ag.n_points > 500
            assert ag.median_abs_error_db < 0.05, ag
    # The controller changes the loop at the first bending mode: alpha = 1 damps it more.
    f = est.f_hz
    k = np.argmin(np.abs(f - 10.16))
    assert np.abs(closed_loop_frf(exps[1.0]).frf[k, 0]) < 0.7 * np.abs(closed_loop_frf(exps[-1.0]).frf[k, 0])


def test_runtime_path_equals_the_exact_path(twin, controller):
    rng = np.random.default_rng(0)
    r = np.zeros((6000, 2))
    r[:, 0] = 0.02 * rng.standard_normal(6000)
    a = run_closed_loop(twin, controller, r, 0.5, seed=4)
    b = run_closed_loop(twin, controller, r, 0.5, seed=4, path="runtime")
    assert b.fault is None
    scale = np.max(np.abs(a.recording.y - np.mean(a.recording.y)))
    np.testing.assert_allclose(b.recording.y, a.recording.y, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(b.control, a.control, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.control_rms_v, np.sqrt(np.mean((a.recording.u - r) ** 2, axis=0)))


def test_runtime_watchdog_sees_only_the_controller_output(twin, controller):
    strict = LPVController(controller.matrices, None, rms_limit_v=1e-4)
    rng = np.random.default_rng(1)
    r = np.zeros((6000, 2))
    r[:, 0] = 0.05 * rng.standard_normal(6000)
    run = run_closed_loop(twin, strict, r, 1.0, seed=2, path="runtime")
    assert run.fault is not None and run.fault.startswith("rms_trip")
    # After the trip the controller sends 0 V, but the reference still reaches the coil.
    k = np.flatnonzero(np.any(run.control != 0, axis=1))[-1]
    assert np.all(run.control[k + 2:] == 0)
    # Same 1 s window as the watchdog: what the controller sent stays below its limit ...
    assert run.coil.control_max_v.max() < 1e-4
    # ... while the coil, which also gets r, is far above it.
    assert run.coil.coil_max_v[0] > 0.04


def brute_force_running_rms(x, w):
    out = np.zeros(x.shape[1])
    for k in range(x.shape[0]):
        seg = x[max(0, k - w + 1):k + 1]
        out = np.maximum(out, np.sqrt(np.sum(seg**2, axis=0) / w))
    return out


def test_coil_rms_checks_the_sum_of_reference_and_control():
    rng = np.random.default_rng(2)
    n = 700
    r = np.zeros((n, 2))
    r[100:400, 0] = 0.12 * rng.standard_normal(300)
    uk = 0.03 * rng.standard_normal((n, 2))
    rec = Recording(1000.0, np.zeros(n), r + uk, r, np.zeros(n), True, {})
    c = coil_rms(rec, window_s=0.2, limit_v=0.1)
    np.testing.assert_allclose(c.coil_max_v, brute_force_running_rms(r + uk, 200), rtol=1e-12)
    np.testing.assert_allclose(c.control_max_v, brute_force_running_rms(uk, 200), rtol=1e-12)
    np.testing.assert_allclose(c.reference_max_v, brute_force_running_rms(r, 200), rtol=1e-12)
    assert c.control_within_limit and not c.within_limit


def test_frozen_controller_of_every_accepted_form(controller):
    mats = controller.matrices
    K0, K1 = mats.parts()
    ref = controller.at(0.3)
    for form in (controller, mats, (K0, K1), linear_controller(K0, K1)):
        K = frozen_controller(form, 0.3, dt=5e-4)
        np.testing.assert_allclose(K.A, ref.A, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(K.C, ref.C, rtol=1e-14, atol=1e-14)
        assert K.dt == pytest.approx(5e-4)
    # The runtime object clips alpha to its range, as its step does.
    np.testing.assert_allclose(frozen_controller(controller, 3.0).D, controller.at(1.0).D)
    assert frozen_controller(ref, -1.0) is ref


def test_frozen_controller_rejects_bad_input(controller):
    K0, K1 = controller.matrices.parts()
    with pytest.raises(TypeError, match="controller must be"):
        frozen_controller("K", 0.0)
    with pytest.raises(TypeError, match="alpha must be a real number"):
        frozen_controller(controller, "1")
    with pytest.raises(ArgumentError, match="alpha must be finite"):
        frozen_controller(controller, np.nan)
    with pytest.raises(ValueError, match="differs from the loop's"):
        frozen_controller(controller, 0.0, dt=1e-3)
    with pytest.raises(ValueError, match="1 measurement to 2 coil voltages"):
        frozen_controller(K0[0, 0], 0.0)
    with pytest.raises(ValueError, match="must be discrete-time"):
        frozen_controller(control.ss(-1.0, 1.0, [[1.0], [1.0]], [[0.0], [0.0]]), 0.0)


def test_experiments_reject_bad_input(twin, controller):
    sched = paper_schedule(0.05, n_experiments=1, length_scale=1 / 512, rng=3)
    with pytest.raises(TypeError, match="testbed must be an EsaTestbed"):
        closed_loop_experiments("twin", controller, sched)
    with pytest.raises(TypeError, match="schedule must be an ident ExcitationSchedule"):
        closed_loop_experiments(twin, controller, [np.zeros((10, 2))])
    with pytest.raises(ValueError, match="alphas must be a non-empty sequence"):
        closed_loop_experiments(twin, controller, sched, alphas=())
    with pytest.raises(TypeError, match="seed must be an integer"):
        closed_loop_experiments(twin, controller, sched, seed="a")
    other = paper_schedule(0.05, n_experiments=1, length_scale=1 / 512, fs_hz=1000.0, rng=3)
    with pytest.raises(ValueError, match="sampled at 1000.0 Hz, the twin at 2000.0 Hz"):
        closed_loop_experiments(twin, controller, other)
    r = np.zeros((100, 2))
    with pytest.raises(ArgumentError, match="path must be"):
        run_closed_loop(twin, controller, r, 0.0, path="fast")
    with pytest.raises(TypeError, match="path='runtime' needs an LPVController"):
        run_closed_loop(twin, controller.matrices.parts(), r, 0.0, path="runtime")
    with pytest.raises(ArgumentError, match="window_s must cover"):
        coil_rms(Recording(2000.0, np.zeros(4), np.zeros((4, 2)), np.zeros((4, 2)), np.zeros(4), True), window_s=0.0)
    with pytest.raises(TypeError, match="recording must be"):
        coil_rms(np.zeros((4, 2)))


def test_control_rms_summary_reports_every_experiment(twin, controller):
    rng = np.random.default_rng(5)
    r = np.zeros((4000, 2))
    r[:, 1] = 0.2 * rng.standard_normal(4000)
    runs = {1.0: [run_closed_loop(twin, controller, r, 1.0, seed=1)],
            -1.0: [run_closed_loop(twin, controller, 0.1 * r, -1.0, seed=1)]}
    s = control_rms_summary(runs)
    assert set(s["control_rms_v"]) == {"alpha=+1.00/e0", "alpha=-1.00/e0"}
    u = runs[1.0][0].recording.u - r
    np.testing.assert_allclose(s["control_rms_v"]["alpha=+1.00/e0"], np.sqrt(np.mean(u**2, axis=0)))
    # 0.2 V RMS of reference alone breaks the 0.1 V coil limit, whatever the controller sends.
    assert s["coil_max_rms_v"]["alpha=+1.00/e0"][1] > 0.15
    assert s["coil_within_limit"] is False
    with pytest.raises(TypeError, match="experiments must map"):
        control_rms_summary([1])


def test_run_validation_end_to_end_on_a_short_schedule(tmp_path, twin, controller):
    sched = paper_schedule(0.05, n_experiments=1, length_scale=1 / 256, rng=3)
    Gd = truth_plant(twin)
    W = control.ss([], [], [], [[1e-4]], Gd.dt)
    G = Gd + W * UComplex("add") * np.array([[1.0, 1.0]])
    res = run_validation(twin, controller, sched, G, G_sys=Gd, alphas=(-1.0, 0.0, 1.0), n_samples=4,
                         out_dir=tmp_path, release_kwargs={"quiet_s": 2.0, "excite_s": 4.0, "decay_s": 8.0})
    assert [p.name for p in res.figures] == ["fig16_closed_loop_frfs.png", "fig16_band_detail.png",
                                             "fig17a_models.png", "fig17b_control_asd.png",
                                             "fig19_sine_release.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" and p.stat().st_size > 10_000 for p in res.figures)
    s = res.summary
    # Keys as the pipeline's "paper" entry spells them ("1.0").
    assert set(s["settling_ratio"]) == {"-0.5", "1.0"}
    # Reference: the slowest pole pair within 5-20 Hz of the truth sampled loop (ZOH plant, delay).
    for a in (-0.5, 1.0):
        cl = control.feedback(Gd, control.ss(control.tf([1], [1, 0], Gd.dt)) * controller.at(a), sign=1)
        z = np.linalg.eigvals(cl.A).astype(complex)
        s_poles = np.log(z[np.abs(z) > 0]) / Gd.dt  # the delay's poles at z = 0 have no s image
        near = s_poles[(np.abs(s_poles) > 2 * np.pi * 5) & (np.abs(s_poles) < 2 * np.pi * 20)]
        assert s["decay_rate_1_s"][str(a)] == pytest.approx(np.min(-near.real), rel=0.08)
    assert s["settling_ratio"]["1.0"] > 50
    assert len(s["control_rms_v"]) == 3
    for a in ("-1.0", "0.0", "1.0"):
        m, p = s["control_rms_measured_predicted_v"][a]["measured"], s["control_rms_measured_predicted_v"][a]["predicted"]
        np.testing.assert_allclose(p, m, rtol=0.15)
    # The model is the truth plant (plus a tiny additive block): the model part of the error is
    # nil, the band metric then measures the confidence interval alone (level 0.95).
    for a in ("-1.0", "0.0", "1.0"):
        for ch in (0, 1):
            d, c = s["frf_error_decomposition_gexp"][a][ch], s["frf_band_coverage_gexp"][a][ch]
            assert d["n_points"] == c["n_points"] > 50
            assert d["model_max_db"] < 1e-3
            assert d["estimator_coverage"] > 0.85 and c["fraction_in_band"] >= d["estimator_coverage"]
            assert tuple(c["f_range_hz"]) == (5.0, 80.0)


def test_run_validation_reports_loops_that_diverge_on_the_twin(tmp_path, twin, controller):
    # K(alpha) = stand-in damper with A + 0.6 alpha I: at alpha = 1 the controller itself is
    # unstable (eigenvalues of its discrete A beyond 1), its state grows until it overflows; that
    # loop must be reported, not crash the validation, and the others still give their results.
    from flexreshape.runtime import LPVController

    Km = controller.at(0.0)
    n = Km.A.shape[0]
    assert np.min(np.abs(np.linalg.eigvals(Km.A + 0.6 * np.eye(n)))) > 1.0
    K1 = control.ss(0.6 * np.eye(n), 0 * Km.B, 0 * Km.C, 0 * Km.D, Km.dt)
    bad = LPVController(Km, K1)
    sched = paper_schedule(0.05, n_experiments=1, length_scale=1 / 256, rng=3)
    Gd = truth_plant(twin)
    res = run_validation(twin, bad, sched, Gd, alphas=(-1.0, 0.0, 1.0), n_samples=0,
                         out_dir=tmp_path, release_kwargs={"quiet_s": 2.0, "excite_s": 4.0, "decay_s": 8.0})
    s = res.summary
    assert s["closed_loop_unstable_alphas"] == [1.0]
    assert sorted(s["control_rms_v"]) == ["alpha=+0.00/e0", "alpha=-1.00/e0"]
    assert s["release_unstable_alphas"] == [1.0] and "1.0" not in (s["settling_ratio"] or {})
    assert (tmp_path / "fig16_closed_loop_frfs.png").exists()
