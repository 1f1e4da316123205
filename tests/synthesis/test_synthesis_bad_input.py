"""hinfstruct rejects bad input with errors that name the function, the argument and the problem."""

import control
import numpy as np
import pytest
from synthesis_plants import compleib_plant, random_plant

from flexreshape.synthesis import TunableStateSpace, hinfstruct


@pytest.fixture
def plant():
    return random_plant(0, n=3)     # 3 w + 1 u inputs, 3 z + 1 y outputs


@pytest.mark.parametrize("nmeas, ncon, match", [
    (4, 1, "nmeas < outputs"),
    (1, 4, "ncon < inputs"),
    (0, 1, "nmeas must be an integer >= 1"),
    (1, 1.5, "ncon must be an integer >= 1"),
])
def test_partition_that_does_not_fit_raises(plant, nmeas, ncon, match):
    with pytest.raises(ValueError, match=f"hinfstruct: .*{match}"):
        hinfstruct(plant, nmeas, ncon, 0)


def test_non_finite_plant_raises(plant):
    A = plant.A.copy()
    A[0, 0] = np.nan
    bad = control.ss(A, plant.B, plant.C, plant.D)
    with pytest.raises(ValueError, match=r"hinfstruct: plants\[1\]\.A has non-finite"):
        hinfstruct([plant, bad], 1, 1, 0)


def test_destabilising_initial_controller_raises(plant):
    # a large positive feedback gain destabilises this plant (checked independently below)
    k = 1e4 * np.sign(float(plant.C[-1] @ plant.B[:, -1]) or 1.0)
    K = control.ss([], [], [], [[k]])
    assert np.max(plant.lft(K, 1, 1).poles().real) > 0
    with pytest.raises(ValueError, match="initial controller does not stabilise plants \\[0\\]"):
        hinfstruct(plant, 1, 1, 0, initial=K)


def test_nonzero_d22_is_rejected(plant):
    D = plant.D.copy()
    D[-1, -1] = 0.3
    with pytest.raises(ValueError, match="D22 != 0"):
        hinfstruct(control.ss(plant.A, plant.B, plant.C, D), 1, 1, 0)


def test_wrong_types_and_sizes_raise(plant):
    with pytest.raises(TypeError, match=r"plants\[0\] must be a control.StateSpace"):
        hinfstruct([control.tf(1, [1, 1])], 1, 1, 0)
    with pytest.raises(ValueError, match="continuous-time"):
        hinfstruct(control.c2d(plant, 0.01), 1, 1, 0)
    with pytest.raises(ValueError, match="same inputs/outputs"):
        hinfstruct([plant, random_plant(1, n=3, nw=3)], 1, 1, 0)
    with pytest.raises(ValueError, match="one finite alpha per plant"):
        hinfstruct([plant, plant], 1, 1, 0, lpv=[0.0])
    with pytest.raises(ValueError, match="structure has order 2"):
        hinfstruct(plant, 1, 1, 1, structure=TunableStateSpace.make(2, 1, 1))
    with pytest.raises(ValueError, match="structure keys"):
        hinfstruct(plant, 1, 1, 1, structure={"E": "full"})
    with pytest.raises(ValueError, match="starts must be"):
        hinfstruct(plant, 1, 1, 0, starts=0)
    with pytest.raises(ValueError, match="initial must be"):
        hinfstruct(plant, 1, 1, 0, initial=np.ones(3))


def test_initial_controller_of_wrong_order_names_hinfstruct(plant):
    K = control.ss(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)), [[0.0]])
    with pytest.raises(ValueError, match="hinfstruct: initial does not fit.*order 1"):
        hinfstruct(plant, 1, 1, 1, initial=K)


def test_a_plant_no_static_gain_stabilises_gives_a_clear_error_not_an_overflow():
    """COMPleib FS has no stabilising static output feedback in 4096 Sobol points (docs/synthesis.md):
    the stabilisation phase's runaway steps overflowed the closed-loop matrices and eigvals raised
    LinAlgError; now the overflowed points are infeasible and hinfstruct says what failed."""
    P, ny, nu = compleib_plant("FS")
    with pytest.raises(RuntimeError, match="hinfstruct: none of the 1 starts found a controller"):
        hinfstruct(P, ny, nu, 0, starts=1, seed=0)


def test_rea3_minimax_phase_survives_overflowing_gradients_and_agrees_with_plain_bfgs():
    """COMPleib REA3 at order 0: the hybrid (BFGS then minimax) path crashed on a non-finite local
    model; plain nonsmooth BFGS is the second method it must agree with."""
    P, ny, nu = compleib_plant("REA3")
    hyb = hinfstruct(P, ny, nu, 0, starts=4, seed=0)
    ref = hinfstruct(P, ny, nu, 0, starts=4, seed=0, method="bfgs")
    assert np.isfinite(hyb.gamma) and np.all(hyb.spectral_abscissas < 0)
    assert hyb.gamma <= ref.gamma * (1 + 1e-4)
