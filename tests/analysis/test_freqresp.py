"""analysis.freqresp against SLICOT's (python-control's TB05AD path), on the
systems where a modal evaluation goes wrong if unchecked: lightly damped poles evaluated at their
resonance, a defective state matrix (a Jordan block), a non-normal cascade, discrete time."""

import control
import numpy as np
import pytest
import scipy.linalg as sla

from flexreshape.analysis import freqresp
from flexreshape.analysis.freqresp import _modal_response
from flexreshape.uncertain import _realization as R


def _reference(sys, w):
    return np.moveaxis(control.frequency_response(sys, w, squeeze=False).complex, -1, 0)


def _ours(sys, w):
    return freqresp(sys, w)


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("seed", range(6))
def test_random_systems_match_slycot(seed):
    sys = control.rss(int(np.random.default_rng(seed).integers(2, 40)), 2, 3)
    w = np.geomspace(1e-2, 1e3, 400)
    assert _rel(_ours(sys, w), _reference(sys, w)) < 1e-9


def test_lightly_damped_modes_at_their_resonance():
    blocks, f = [], [10.158, 33.16, 36.31, 61.5, 106.9]
    for fk, z in zip(f, [4.8e-4, 1e-3, 1.2e-3, 8e-4, 1e-3], strict=True):
        wn = 2 * np.pi * fk
        blocks.append(np.array([[-z * wn, wn * np.sqrt(1 - z * z)], [-wn * np.sqrt(1 - z * z), -z * wn]]))
    A = sla.block_diag(*blocks)
    rng = np.random.default_rng(1)
    sys = control.ss(A, rng.standard_normal((10, 2)), rng.standard_normal((1, 10)), np.zeros((1, 2)))
    w = np.sort(np.r_[np.geomspace(1, 2000, 3000), np.abs(np.linalg.eigvals(A).imag)])
    assert _rel(_ours(sys, w), _reference(sys, w)) < 1e-9


def test_a_defective_state_matrix_falls_back_to_the_solve():
    A = -np.eye(6) + np.diag(np.ones(5), 1)  # one Jordan block: no eigenvector basis
    sys = control.ss(A, np.ones((6, 1)), np.arange(1.0, 7.0)[None, :], 0.0)
    assert _modal_response(R.Realization(A, sys.B, sys.C, sys.D, 0.0), 1j * np.ones(1)) is None
    w = np.geomspace(1e-3, 1e3, 300)
    assert _rel(_ours(sys, w), _reference(sys, w)) < 1e-10


def test_a_non_normal_cascade_and_discrete_time():
    A = np.diag(-np.geomspace(1, 1e4, 8)) + np.diag(1e3 * np.ones(7), 1)
    sys = control.ss(A, np.eye(8)[:, -1:], np.eye(8)[:1], 0.0)  # input at the end of the chain
    w = np.geomspace(1e-2, 1e5, 500)
    assert _rel(_ours(sys, w), _reference(sys, w)) < 1e-8
    sysd = control.c2d(control.rss(20, 1, 2), 5e-4, "zoh")
    wd = np.linspace(0.1, np.pi / 5e-4, 2000)
    assert _rel(_ours(sysd, wd), _reference(sysd, wd)) < 1e-9


def test_the_public_freqresp_takes_python_control_systems():
    from flexreshape.errors import ArgumentError

    G = control.tf([1.0, 2.0], [1.0, 0.02, 100.0])
    w = np.geomspace(0.1, 100, 200)
    assert _rel(freqresp(G, w), _reference(control.ss(G), w)) < 1e-10
    assert np.allclose(freqresp(control.ss([], [], [], [[2.0]]), w), 2.0)
    with pytest.raises(TypeError, match="sys must be"):
        freqresp(np.eye(2), w)
    with pytest.raises(ArgumentError, match="omega_rad_s"):
        freqresp(G, [1.0, np.nan])
