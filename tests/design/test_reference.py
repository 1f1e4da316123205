import control
import numpy as np
import pytest
from synthetic import MODES

from flexreshape.design.reference import ModeTarget, modal_form, reference_model


def _open_loop(i):
    f, z = MODES[i][:2]
    return f, z


def _freq_damp(lam):
    return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)


def test_modal_form_keeps_the_transfer_function(plate):
    G0 = plate["G"]
    T = np.random.default_rng(3).standard_normal((G0.nstates, G0.nstates))
    G = control.similarity_transform(G0, T)  # any realisation, not the modal one
    mf = modal_form(G)
    w = 2 * np.pi * np.geomspace(1, 300, 200)
    ref = G(1j * w)
    got = mf.statespace()(1j * w)
    assert np.max(np.abs(got - ref)) <= 1e-6 * np.max(np.abs(ref))
    assert np.allclose(mf.frequencies_hz, [m[0] for m in MODES], rtol=1e-6)
    assert np.allclose(mf.damping, [m[1] for m in MODES], rtol=1e-5)


def test_keeps_the_four_modes_below_70_hz_with_six_alpha_repetitions(plate):
    H = plate["H"]
    assert H.n_modes == 4
    assert H.usys.blk.tolist() == [[-6, 0]]
    assert H.repetitions == 6


def test_alpha_minus_one_damps_actuator_and_second_bending_more_than_tenfold(plate):
    f, z = _freq_damp(plate["H"].eigenvalues(-1.0))
    for i in (1, 3):
        f0, z0 = _open_loop(i)
        assert z[i] / z0 > 10.0
        assert f[i] == pytest.approx(f0, rel=1e-9)
    # the first bending mode is damped 50x at its open-loop frequency (paper_mode_targets'
    # first_mode_low), so that the affine path never asks for a shifted, lightly damped peak
    f0, z0 = _open_loop(0)
    assert f[0] == pytest.approx(f0, rel=1e-9)
    assert z[0] / z0 == pytest.approx(50.0, rel=1e-9)


def test_a_mode_with_targets_at_both_ends_moves_affinely_between_them(plate):
    G = plate["G"]
    H = reference_model(G, [ModeTarget(0, 1, 100.0, 14.0), ModeTarget(0, -1, 30.0)])
    f0, z0 = _open_loop(0)
    f, z = _freq_damp(H.eigenvalues(-1.0))
    assert (f[0], z[0] / z0) == pytest.approx((f0, 30.0), rel=1e-9)
    f, z = _freq_damp(H.eigenvalues(1.0))
    assert (f[0], z[0] / z0) == pytest.approx((14.0, 100.0), rel=1e-9)
    e = [H.eigenvalues(a)[0] for a in (-1.0, 0.0, 1.0)]
    assert e[1] == pytest.approx(0.5 * (e[0] + e[2]), rel=1e-12)
    assert H.repetitions == 2                      # one moving pair: rank 2 in alpha
    # the default targets without the alpha = -1 end keep the first mode open loop there
    from flexreshape.design.reference import paper_mode_targets

    mf = modal_form(G)
    old = reference_model(G, paper_mode_targets(mf.frequencies_hz, first_mode_low=1.0))
    f, z = _freq_damp(old.eigenvalues(-1.0))
    assert (f[0], z[0]) == pytest.approx((f0, z0), rel=1e-9)
    with pytest.raises(ValueError, match="first_mode_low"):
        paper_mode_targets(mf.frequencies_hz, first_mode_low=0.0)


def test_alpha_one_damps_first_bending_hundredfold_and_raises_it_to_14_hz(plate):
    f, z = _freq_damp(plate["H"].eigenvalues(1.0))
    f0, z0 = _open_loop(0)
    assert z[0] / z0 == pytest.approx(100.0, rel=1e-9)
    assert f[0] == pytest.approx(14.0, rel=1e-9)
    for i in (1, 3):
        assert (f[i], z[i]) == pytest.approx(_open_loop(i), rel=1e-9)


@pytest.mark.parametrize("alpha", [-1.0, -0.3, 0.0, 0.7, 1.0])
def test_torsion_is_unchanged_for_every_alpha(plate, alpha):
    f, z = _freq_damp(plate["H"].eigenvalues(alpha))
    assert (f[2], z[2]) == pytest.approx(_open_loop(2), rel=1e-12)


def test_eigenvalues_are_affine_in_alpha(plate):
    H = plate["H"]
    e = [H.eigenvalues(a) for a in (-1.0, 0.0, 1.0, 0.5)]
    assert np.allclose(e[1], 0.5 * (e[0] + e[2]), rtol=1e-12)
    assert np.allclose(e[3], 0.25 * e[0] + 0.75 * e[2], rtol=1e-12)


@pytest.mark.parametrize("alpha", [-1.0, 0.25, 1.0])
def test_lft_in_alpha_equals_the_frozen_model(plate, alpha):
    H = plate["H"]
    w = 2 * np.pi * np.geomspace(1, 200, 300)
    frozen = H.at(alpha)(1j * w)
    lft = H.usys.substitute({"alpha": alpha}).nominal()(1j * w)
    assert np.max(np.abs(lft - frozen)) <= 1e-9 * np.max(np.abs(frozen))


def test_reference_keeps_the_modal_input_and_output_matrices(plate):
    H, G = plate["H"], plate["G"]
    # at the alpha end where a mode has its open-loop eigenvalue, H's residue there equals G's
    w = 2 * np.pi * 45.0  # torsion, never moved
    mf = modal_form(G)
    sl = mf.slices[2]
    Gi = control.ss(mf.A[sl, sl], mf.B[sl], mf.C[:, sl], 0)
    Hi = control.ss(H.A0[4:6, 4:6], H.B[4:6], H.C[:, 4:6], 0)
    assert np.allclose(Gi(1j * w), Hi(1j * w), rtol=1e-12)


def test_bad_inputs_are_rejected(plate):
    G = plate["G"]
    with pytest.raises(ValueError, match="alpha"):
        plate["H"].at(1.5)
    with pytest.raises(TypeError, match="G_yu"):
        reference_model(np.eye(2))
    with pytest.raises(ValueError, match="index"):
        reference_model(G, [ModeTarget(7, 1, 2.0)])
    with pytest.raises(ValueError, match="alpha_end"):
        reference_model(G, [ModeTarget(0, 0, 2.0)])
    with pytest.raises(ValueError, match="damping ratio"):
        reference_model(G, [ModeTarget(0, 1, 1000.0)])
    with pytest.raises(ValueError, match="twice"):
        reference_model(G, [ModeTarget(0, 1, 2.0), ModeTarget(0, 1, 3.0)])
    with pytest.raises(ValueError, match="stable"):
        reference_model(control.ss(control.tf([1], [1, -1, 100])))
    with pytest.raises(ValueError, match="f_max_hz"):
        reference_model(G, f_max_hz=1.0)


def test_a_fitted_cluster_at_the_first_mode_merges_into_one_target_pole():
    # Three close lightly damped pairs at ~10 Hz, as a fit of a window-biased resonance gives
    # (docs/ident.md), plus a 35 Hz actuator mode: the cluster is one physical mode.
    from flexreshape.design.reference import paper_mode_targets

    modes = [(10.09, 0.0024), (10.15, 0.0010), (10.25, 0.0021), (35.0, 0.01)]
    blocks, B, C = [], [], []
    rng = np.random.default_rng(0)
    for f, z in modes:
        wn = 2 * np.pi * f
        s, w = -z * wn, wn * np.sqrt(1 - z * z)
        blocks.append(np.array([[s, w], [-w, s]]))
        B.append(rng.standard_normal((2, 2)))
        C.append(rng.standard_normal((1, 2)))
    from scipy.linalg import block_diag

    G = control.ss(block_diag(*blocks), np.vstack(B), np.hstack(C), np.zeros((1, 2)))
    mf = modal_form(G)
    targets = paper_mode_targets(mf.frequencies_hz, mf.damping, first_mode_low=1.0)
    assert [t.index for t in targets if t.alpha_end == 1] == [0, 1, 2]
    H = reference_model(G, targets)
    lam1 = H.eigenvalues(1.0)
    f1, z1 = _freq_damp(lam1[:3])
    # one common pole at 14 Hz with 100 times the cluster's largest damping
    assert np.allclose(f1, 14.0, rtol=1e-9) and np.allclose(z1, 100 * 0.0024, rtol=1e-9)
    lam_m1 = H.eigenvalues(-1.0)
    assert np.allclose(np.sort_complex(lam_m1[:3]), np.sort_complex(mf.eigenvalues[:3]), rtol=1e-12)
    # without damping, only the lowest block is the first bending mode (earlier behaviour)
    assert [t.index for t in paper_mode_targets(mf.frequencies_hz) if t.alpha_end == 1] == [0]
    with pytest.raises(ValueError, match="damping"):
        paper_mode_targets(mf.frequencies_hz, [0.01, 0.02])


def test_two_resolved_actuator_modes_cost_eight_repetitions_and_no_fewer():
    """The paper's n_H = 6 counts three changed pairs (its G_exp shows one actuator mode at 35 Hz);
    a plant whose two actuator modes are resolved, as the twin's (33.2 and 36.3 Hz), has four.
    Each pair whose real and imaginary parts both move affinely needs rank 2 in alpha (a rank-1
    change keeps f^2 + g^2 affine, which forces df = dg = 0), so n_H = 8 is the minimum: the
    numerical rank of the alpha coefficient of the frozen models' matrices is 8."""
    from synthetic import nominal_plant

    from flexreshape.design.reference import paper_mode_targets

    modes = (MODES[0], (33.2, 0.010, 0.9, -0.7, 6.0e-3), (36.3, 0.012, -0.8, 0.9, 5.0e-3), *MODES[2:])
    G = nominal_plant(modes)
    mf = modal_form(G)
    H = reference_model(G, paper_mode_targets(mf.frequencies_hz, mf.damping))
    assert H.n_modes == 5 and H.repetitions == 8
    H0, H1 = H.at(0.0), H.at(1.0)
    coef = np.block([[H1.A - H0.A, H1.B - H0.B], [H1.C - H0.C, H1.D - H0.D]])
    sv = np.linalg.svd(coef, compute_uv=False)
    assert int(np.sum(sv > 1e-9 * sv[0])) == 8
    # the LFT with that many repetitions reproduces every frozen model
    w = 2 * np.pi * np.geomspace(2, 100, 60)
    for a in (-1.0, -0.3, 0.6):
        ref = H.at(a)(1j * w)
        got = H.usys.substitute({"alpha": a}).nominal()(1j * w)
        assert np.max(np.abs(got - ref)) <= 1e-8 * np.max(np.abs(ref))
