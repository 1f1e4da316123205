"""Pipeline grey-box calibration: shifted comparison line, MAP prior, summary, bad input."""

import json

import control
import numpy as np
import pytest

from flexreshape.analysis import hinf_norm
from flexreshape.structure import CALIBRATED, gsys_statespace
from flexreshape.structure.greybox import (
    _Model,
    auto_shift,
    calibrate_greybox,
    check_grid,
    effective_values,
    greybox_identify,
    shift_system,
)
from flexreshape.uncertain import UComplex, hstack

# the module fixture runs once per xdist worker: keep its tests on one (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("greybox_calibration")

# A representable case: G_exp is G_sys at these values plus a small additive uncertainty, so the
# truth is known exactly in G_sys's own parametrisation.
TRUTH = {"E": CALIBRATED.E * 0.97, "m_L": CALIBRATED.m_L * 1.03, "k2": CALIBRATED.k2 * 0.96,
         "a2": CALIBRATED.a2 * 1.04}


def _at(G, s):
    """C (s I - A)^-1 B + D at one complex s (direct solve)."""
    A, B, C, D = (np.asarray(x) for x in (G.A, G.B, G.C, G.D))
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


def _second_order(wn, zeta):
    return control.ss(control.tf([wn**2], [1.0, 2 * zeta * wn, wn**2]))


def test_shifted_system_is_the_transfer_function_on_the_shifted_line():
    G = _second_order(2 * np.pi * 10, 0.001) + _second_order(2 * np.pi * 40, 0.01)
    sigma = 0.7
    Gs = shift_system(G, sigma)
    tf = control.tf(G)  # independent path: the rational function evaluated at sigma + j w
    w = 2 * np.pi * np.array([3.0, 10.0, 25.0, 40.0])
    direct = np.array([complex(np.squeeze(tf(sigma + 1j * wk))) for wk in w])
    shifted = np.array([complex(np.squeeze(Gs(1j * wk))) for wk in w])
    np.testing.assert_allclose(shifted, direct, rtol=1e-9)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(np.asarray(Gs.A))),
                               np.sort_complex(np.linalg.eigvals(np.asarray(G.A)) - sigma),
                               rtol=1e-10)


def test_shift_commutes_with_closing_the_uncertainty():
    usys = _second_order(20.0, 0.01) * (1 + 0.2 * UComplex("m"))
    sigma, value = 0.5, -0.7  # a constant Delta: closing commutes with s -> s + sigma
    w = np.array([5.0, 20.0, 60.0])
    d = np.array([[value]])
    lhs = np.asarray(shift_system(usys, sigma).evaluate(w, d)).ravel()
    Gd = shift_system(usys.substitute({"m": value}).nominal(), sigma)
    rhs = np.array([complex(np.squeeze(Gd(1j * wk))) for wk in w])
    np.testing.assert_allclose(lhs, rhs, rtol=1e-9)


def test_auto_shift_gives_the_lowest_in_band_mode_the_damping_floor():
    w1, w2 = 2 * np.pi * 10, 2 * np.pi * 40
    G = _second_order(w1, 0.0005) + _second_order(w2, 0.002) + _second_order(2 * np.pi * 2, 1e-4)
    # the 2 Hz mode is outside the 5-80 Hz band; closed form for the 10 Hz one
    assert auto_shift(G, zeta_min=0.01) == pytest.approx((0.01 - 0.0005) * w1, rel=1e-9)
    assert auto_shift(_second_order(w1, 0.05), zeta_min=0.01) == 0.0


def test_log_gradient_off_the_axis_matches_central_differences():
    names = ("E", "k1", "c2", "a1", "rho")
    model = _Model(names, {}, CALIBRATED, 12)
    p = np.array([model.base[n] for n in names])
    sigma, w = 0.8, 2 * np.pi * np.array([10.0, 36.0])
    dG = model.log_gradient(p, w, sigma)
    h = 1e-5
    for i, n in enumerate(names):
        up, dn = dict(zip(names, p, strict=True)), dict(zip(names, p, strict=True))
        up[n] *= np.exp(h)
        dn[n] *= np.exp(-h)
        Gu, Gd = gsys_statespace(up), gsys_statespace(dn)
        fd = np.array([(_at(Gu, sigma + 1j * wk) - _at(Gd, sigma + 1j * wk)) / (2 * h)
                       for wk in w]).reshape(dG[i].shape)
        np.testing.assert_allclose(dG[i], fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max(), err_msg=n)


def test_effective_values_reproduce_the_modes_of_a_thinner_plate():
    # Reference: the modes of the truth's own finite-element model (its own mesh and modal basis).
    from flexreshape.structure import model_frequencies

    other = CALIBRATED.replace(thickness=CALIBRATED.thickness * 0.98, rho=2650.0)
    ref = model_frequencies(other, n_modes=6)
    G = gsys_statespace(effective_values(other))
    lam = np.linalg.eigvals(np.asarray(G.A))
    f = np.sort(np.abs(lam[lam.imag > 0]) / (2 * np.pi))[:6]
    np.testing.assert_allclose(f, ref, rtol=2e-3)


@pytest.fixture(scope="module")
def calibrated():
    G_exp = gsys_statespace(TRUTH) + hstack([1e-3 * UComplex("add1"), 1e-3 * UComplex("add2")])
    # a shorter continuation and one round keep the test near 20 s; the defaults run in the benchmark
    res = calibrate_greybox(G_exp, truth=TRUTH, parameters=tuple(TRUTH), n_samples=1,
                            max_rounds=1, continuation=(8.0, 2.0), sensitivity=False)
    return G_exp, res


def test_calibration_reduces_every_free_parameter_error(calibrated):
    _, res = calibrated
    for name, d in res.summary["parameters"].items():
        assert abs(d["error_after"]) < 0.25 * abs(d["error_before"]), (name, d)
    assert sorted(res.summary["toward_truth"]) == sorted(TRUTH)


def test_calibrated_modes_are_closer_to_the_truth(calibrated):
    _, res = calibrated
    m = res.summary["modes"]
    ft, f0, f1 = (np.array(m[k]) for k in ("truth_hz", "nominal_hz", "calibrated_hz"))
    for a, b, c in zip(ft[:5], f0[:5], f1[:5], strict=True):
        assert abs(c / a - 1) < abs(b / a - 1) or abs(c / a - 1) < 1e-4


def test_summary_errors_match_the_reported_values_and_are_json(calibrated):
    G_exp, res = calibrated
    s = res.summary
    json.dumps(s)
    for n, d in s["parameters"].items():
        assert d["error_before"] == pytest.approx(getattr(CALIBRATED, n) / TRUTH[n] - 1, rel=1e-12)
        assert d["error_after"] == pytest.approx(res.after[n] / TRUTH[n] - 1, rel=1e-12)
    lo, hi = s["worst_case_weighted_error"]
    assert lo <= hi * (1 + 1e-9)
    # the certificate holds for the calibrated model, checked on an independent sample
    sigma = s["shift_rad_s"]
    assert sigma > 0
    from flexreshape.structure.greybox import bandpass_weight, scale_uncertainty

    Ge = scale_uncertainty(G_exp, 0.05)
    for Gk in Ge.sample(3, np.random.default_rng(7)):
        g = hinf_norm(bandpass_weight() * shift_system(res.G_sys - Gk, sigma))[0]
        assert g <= hi * (1 + 1e-3)


def test_prior_weight_pulls_an_unresolved_parameter_to_its_nominal_value():
    # c2 only damps the 36 Hz actuator mode; with a prior weight far above the data term it must
    # stay at its nominal value, without the prior it moves to the truth.
    true = {"c2": CALIBRATED.c2 * 1.2}
    G_exp = gsys_statespace(true) + hstack([1e-4 * UComplex("add1"), 1e-4 * UComplex("add2")])
    kw = dict(n_samples=0, max_rounds=1, max_iter=30, check=False, shift=0.5)
    free = greybox_identify(G_exp, ("c2",), **kw)
    held = greybox_identify(G_exp, ("c2",), prior=0.05, prior_weight=1e3, **kw)
    assert free.after["c2"] == pytest.approx(true["c2"], rel=1e-2)
    assert held.after["c2"] == pytest.approx(CALIBRATED.c2, rel=1e-3)


def _gexp():
    return gsys_statespace(None) + hstack([1e-3 * UComplex("a1"), 1e-3 * UComplex("a2")])


@pytest.mark.parametrize("call, exc, words", [
    (lambda: calibrate_greybox(gsys_statespace(None)), TypeError, "G_exp"),
    (lambda: calibrate_greybox(_gexp(), truth=[1.0]), TypeError, "truth"),
    (lambda: calibrate_greybox(_gexp(), truth={"E": 5e10}, parameters=("E", "k1")), ValueError,
     "truth lacks"),
    (lambda: calibrate_greybox(_gexp(), truth={"E": -1.0}, parameters=("E",)), ValueError,
     "positive"),
    (lambda: calibrate_greybox(_gexp(), prior_scale=-1.0), ValueError, "prior_scale"),
    (lambda: calibrate_greybox(_gexp(), continuation=(2.0, 4.0)), ValueError, "continuation"),
    (lambda: calibrate_greybox(_gexp()[:, 0]), ValueError, "1 x 2"),
    (lambda: auto_shift(gsys_statespace(None), zeta_min=2.0), ValueError, "zeta_min"),
    (lambda: auto_shift(gsys_statespace(None), band_hz=(80.0, 5.0)), ValueError, "band_hz"),
    (lambda: shift_system(gsys_statespace(None), -1.0), ValueError, "sigma"),
    (lambda: shift_system(np.eye(2), 1.0), TypeError, "StateSpace"),
    (lambda: effective_values({"E": 1.0}), TypeError, "TestbedParameters"),
    (lambda: greybox_identify(_gexp(), ("E",), bounds={"k1": 0.2}), ValueError, "bounds"),
])
def test_bad_input_is_rejected_with_a_message_naming_the_argument(call, exc, words):
    with pytest.raises(exc, match=words):
        call()


def test_check_grid_offsets_set_the_points_at_each_pole():
    G = _second_order(2 * np.pi * 10, 0.01)
    grid = check_grid([G], n_log=2, f_min_hz=1.0, f_max_hz=100.0, offsets=(-1.0, 0.0, 1.0))
    wn = 2 * np.pi * 10
    for k in (-1.0, 0.0, 1.0):
        assert np.min(np.abs(grid - wn * (1 + 0.01 * k))) < 1e-9 * wn
    assert grid.size == 5
