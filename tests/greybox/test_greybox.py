"""Grey-box calibration (paper eq. 21): weight, gradient, perturbation realisation, recovery."""

import control
import numpy as np
import pytest

from flexreshape.analysis import hinf_norm
from flexreshape.structure import CALIBRATED, gsys_statespace
from flexreshape.structure.greybox import (
    GreyboxResult,
    _Model,
    bandpass_weight,
    check_grid,
    close_uncertainty,
    greybox_identify,
    realise_perturbation,
    scale_uncertainty,
)
from flexreshape.uncertain import UComplex, UReal, hstack

# the module fixture runs once per xdist worker: keep its tests on one (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("greybox_module")

TRUE = {"E": CALIBRATED.E * 1.04, "k1": CALIBRATED.k1 * 0.97, "c2": CALIBRATED.c2 * 1.05}


def _freq(G, w):
    A, B, C, D = (np.asarray(x) for x in (G.A, G.B, G.C, G.D))
    return np.array([C @ np.linalg.solve(1j * wk * np.eye(A.shape[0]) - A, B) + D for wk in w])


def _gexp():
    return gsys_statespace(None) + hstack([1e-3 * UComplex("a1"), 1e-3 * UComplex("a2")])


@pytest.fixture(scope="module")
def synthetic():
    """G_exp = G_sys at known values + a small additive uncertainty; calibrate from CALIBRATED."""
    G_true = gsys_statespace(TRUE)
    G_exp = G_true + hstack([1e-3 * UComplex("add1"), 1e-3 * UComplex("add2")])
    grid = check_grid([G_true], n_log=8, f_min_hz=2.0, f_max_hz=200.0)
    res = greybox_identify(G_exp, tuple(TRUE), n_samples=1, max_rounds=2, max_iter=40,
                           check_omega_rad_s=grid)
    return G_exp, res


def test_bandpass_weight_is_unit_gain_butterworth_with_3db_corners():
    W = bandpass_weight(5.0, 80.0)
    assert W.nstates == 2
    g = np.abs(_freq(W, 2 * np.pi * np.array([np.sqrt(5 * 80), 5.0, 80.0])).ravel())
    np.testing.assert_allclose(g, [1.0, 1 / np.sqrt(2), 1 / np.sqrt(2)], rtol=1e-9)


def test_log_gradient_matches_central_differences_of_gsys_statespace():
    names = ("E", "m_L", "k2", "c1", "a2", "beta_K", "r_AP2_z")
    model = _Model(names, {}, CALIBRATED, 12)
    p = np.array([model.base[n] for n in names])
    w = 2 * np.pi * np.array([9.0, 34.0, 47.0])
    dG = model.log_gradient(p, w)
    for i in range(len(names)):
        h = 1e-5
        up, dn = p.copy(), p.copy()
        up[i] *= np.exp(h)
        dn[i] *= np.exp(-h)
        fd = (_freq(gsys_statespace(dict(zip(names, up, strict=True))), w)
              - _freq(gsys_statespace(dict(zip(names, dn, strict=True))), w)) / (2 * h)
        np.testing.assert_allclose(dG[i], fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max(),
                                   err_msg=names[i])


def test_realised_perturbation_closes_into_the_plant_at_that_perturbation():
    # the plant sample of a worst case found at one frequency is F_u(M, delta) there, with every
    # complex block an all-pass of the block's norm (so admissible at every frequency)
    k = UReal("k", 2.0, percent=20)
    G = control.ss(control.tf(1, [1, 0.2, 4]))
    usys = k * G * (1 + 0.3 * UComplex("c")) + hstack([UComplex("f", rows=1, cols=2) * 0.1])[:, 0]
    rng = np.random.default_rng(1)
    w0 = 3.7
    delta = np.zeros((usys.nw, usys.nz), complex)
    r0 = c0 = 0
    for b in usys.blocks:
        if b.kind == "real":
            delta[r0:r0 + b.n_w, c0:c0 + b.n_z] = -0.6 * np.eye(b.n_w)
        elif b.kind == "complex":
            delta[r0:r0 + b.n_w, c0:c0 + b.n_z] = 0.8 * np.exp(1.1j) * np.eye(b.n_w)
        else:
            u = rng.standard_normal(b.n_w) + 1j * rng.standard_normal(b.n_w)
            v = rng.standard_normal(b.n_z) + 1j * rng.standard_normal(b.n_z)
            delta[r0:r0 + b.n_w, c0:c0 + b.n_z] = 0.8 * np.outer(u, v.conj()) / (
                np.linalg.norm(u) * np.linalg.norm(v))
        r0, c0 = r0 + b.n_w, c0 + b.n_z
    values = realise_perturbation(usys, delta, w0)
    np.testing.assert_allclose(close_uncertainty(usys, values)(1j * w0), usys.evaluate([w0], delta)[0],
                               rtol=1e-12)
    assert values["k"] == pytest.approx(2.0 - 0.6 * 0.4)
    for name in ("c", "f"):
        assert hinf_norm(values[name])[0] == pytest.approx(0.8, rel=1e-5)


def test_scaled_uncertainty_equals_closing_with_scaled_delta():
    G = control.ss(control.tf(1, [1, 0.4, 9]))
    usys = G * (1 + 0.5 * UComplex("m")) + UReal("a", 1.0, percent=30) * 0.2
    eps = 0.05
    Ge = scale_uncertainty(usys, eps)
    d = np.diag([0.7 - 0.3j, -0.9])[: usys.nw, : usys.nz]
    w = np.array([0.5, 3.0, 10.0])
    np.testing.assert_allclose(Ge.evaluate(w, d), usys.evaluate(w, eps * d), rtol=1e-12)
    # and each block keeps its physical meaning: a = 1.01 lies in the scaled range 1 +- 1.5 %
    v = {"a": 1.01, "m": 0.02}
    np.testing.assert_allclose(Ge.substitute(v).nominal()(1j * w), usys.substitute(v).nominal()(1j * w),
                               rtol=1e-12)


def test_calibration_recovers_known_parameters(synthetic):
    _, res = synthetic
    errors = res.relative_errors(TRUE)
    for name, (before, after) in errors.items():
        assert abs(before) > 0.02, name
        assert abs(after) < 2e-3, (name, after)
    assert res.rounds[-1].gamma_samples < 0.01 * res.gamma_before


def test_worst_case_certificate_brackets_the_sampled_optimum(synthetic):
    _, res = synthetic
    last = res.rounds[-1]
    assert last.gamma_samples <= last.worst_lower * (1 + 1e-3) <= last.worst_upper * (1 + 1e-3)
    # the error of the additive block alone reaches eps * 1e-3 * |W_e| (<= 5e-5) somewhere
    assert res.worst_upper >= 0.05 * 1e-3 * 0.99


def test_calibrated_model_stays_in_the_parameter_box(synthetic):
    _, res = synthetic
    for n in res.names:
        lo, hi = res.bounds[n]
        assert lo <= res.after[n] <= hi


@pytest.mark.parametrize("call, exc, words", [
    (lambda: greybox_identify(gsys_statespace(None)), TypeError, "G_exp"),
    (lambda: greybox_identify(_gexp(), ("nope",)), ValueError, "parameter"),
    (lambda: greybox_identify(_gexp()[:, 0], ("E",)), ValueError, "1 x 2"),
    (lambda: greybox_identify(_gexp(), ("E",), epsilon=0.0), ValueError, "epsilon"),
    (lambda: greybox_identify(_gexp(), ("E",), bounds=2.0), ValueError, "bounds"),
    (lambda: greybox_identify(_gexp(), ("E",), shift=-1.0), ValueError, "shift"),
    (lambda: greybox_identify(_gexp(), ("E",), prior=0.0, prior_weight=1.0), ValueError, "prior"),
    (lambda: greybox_identify(_gexp(), ("E", "E")), ValueError, "distinct"),
    (lambda: greybox_identify(_gexp(), ("E",), start={"E": 1e12}), ValueError, "start"),
    (lambda: bandpass_weight(80.0, 5.0), ValueError, "f_low_hz"),
    (lambda: scale_uncertainty(gsys_statespace(None), 0.05), TypeError, "usys"),
    (lambda: realise_perturbation(_gexp(), np.zeros((3, 3)), 1.0), ValueError, "delta"),
])
def test_bad_input_is_rejected_with_a_message_naming_the_argument(call, exc, words):
    with pytest.raises(exc, match=words):
        call()


def test_result_is_a_frozen_dataclass(synthetic):
    _, res = synthetic
    assert isinstance(res, GreyboxResult)
    with pytest.raises(AttributeError):
        res.names = ()


def test_figure_writers_write_png_files(synthetic, tmp_path):
    from flexreshape.structure.greybox_figures import write_fig7b, write_fig8
    from flexreshape.structure.sensitivity import parametric_sensitivity

    G_exp, res = synthetic
    (p8,) = write_fig8(res, G_exp, tmp_path / "fig8.png", n_band=5, f_hz=np.logspace(0, 2, 60))
    b = parametric_sensitivity("c2", 25.0, 2 * np.pi * np.array([20.0, 36.0, 50.0]), n_samples=2)
    (p7,) = write_fig7b([b], tmp_path / "fig7b.png")
    for p in (p8, p7):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(TypeError, match="result"):
        write_fig8(object(), G_exp, tmp_path / "x.png")
    with pytest.raises(ValueError, match="bounds"):
        write_fig7b([], tmp_path / "y.png")


def test_added_worst_case_sample_attains_the_worst_case_lower_bound():
    # The perturbation found by worst_case_gain at one frequency, realised as an LTI Delta(s) and
    # closed into G_exp, must give an error system whose exact H-inf norm reaches the lower bound.
    from flexreshape.analysis import worst_case_gain
    from flexreshape.structure.greybox import _reorder_delta

    G_true = gsys_statespace(TRUE)
    G_exp = G_true + hstack([2e-3 * UComplex("add1"), 1e-3 * UComplex("add2")])
    G_eps = scale_uncertainty(G_exp, 0.05)
    We = bandpass_weight()
    Gs = gsys_statespace(None)
    E_unc = We * (Gs - G_eps)
    wc = worst_case_gain(E_unc, check_grid([Gs, G_true], n_log=10, f_min_hz=3.0, f_max_hz=100.0))
    Delta = realise_perturbation(G_eps, _reorder_delta(E_unc, wc.delta, G_eps), wc.critical_frequency)
    gamma = hinf_norm(We * (Gs - close_uncertainty(G_eps, Delta)))[0]
    assert gamma >= wc.lower * (1 - 1e-6)
    assert gamma <= wc.upper * (1 + 1e-6)


def test_check_grid_places_points_at_every_lightly_damped_pole_in_range():
    G = gsys_statespace(None)
    grid = check_grid([G], n_log=5, f_min_hz=1.0, f_max_hz=200.0)
    lam = np.linalg.eigvals(np.asarray(G.A))
    wn = np.abs(lam[(lam.imag > 0) & (np.abs(lam) < 2 * np.pi * 200)])
    assert wn.size >= 6
    for w in wn:
        assert np.min(np.abs(grid - w)) <= 1e-12 * w
    assert np.all(np.diff(grid) > 0)
