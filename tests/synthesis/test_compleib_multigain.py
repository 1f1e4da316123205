"""Order-0 hinfstruct on COMPleib problems with 4 to 9 free gains against references of other kinds.

No printed table of order-0 values could be read for these problems (docs/synthesis.md), so the
references are computed here by methods that share nothing with hinfstruct's optimiser:

1. **The full-order optimum, a lower bound.** Every static gain is a (full-order) controller, so
   no order-0 closed loop can beat ``gamma_full = inf ||F_l(P, K)||_inf`` over all controllers of
   the plant's order. ``control.hinfsyn`` (SLICOT ``SB10AD``) cannot give it: every problem here
   has ``D21 = 0`` (a singular problem). It is computed from the Gahinet-Apkarian linear matrix
   inequalities (Gahinet & Apkarian 1994; Iwasaki & Skelton 1994), which need no rank
   condition, as one semidefinite program (cvxpy, Clarabel) that minimises gamma. The LMI code is
   checked against the DGKF Riccati optimum on regular plants, and on COMPleib against a second
   lower bound of another kind: the full-information optimum (``u`` may use ``x`` and ``w``; a
   static ``u = K C2 x`` is one such law), from the stabilising solution of the ``X_inf``
   Riccati equation (scipy) by bisection (Zhou, Doyle & Glover 1996, ch. 16).
   Where the two bounds meet the order-0 value (AC2, HF2D_IS7, HF2D_IS8, PSM) they certify that
   it is the global optimum.
2. **A second global method.** A scrambled Sobol sample of 256 gains ``K = 10^s u`` (``u``
   uniform on the unit sphere of the ``nu * ny`` gain space, ``s`` uniform in [-3, 3]); the
   closed loop of each is formed from the plant matrices, unstable ones count as ``+inf``; the 8
   best stabilising points are polished by adaptive Nelder-Mead on the exact norm (SLICOT
   ``AB13DD``, tolerance 1e-10), the 2 best of them again by restarted Nelder-Mead.
   Derivative-free, one global sample, no use of hinfstruct's subgradients or starts.

Problems: 4 to 9 gains, at most 7 states, chosen where the Sobol polish ends at a finite gain
(interior minimiser). REA1, HE2 (and DIS2, NN8, REA2, not tested) have their best values at
gains ``|K| > 1e3`` that keep falling as ``|K|`` grows (an infimum at infinity, as HE1): there
only the lower bound is tested. FS (3 gains) has no stabilising static gain in 4096 Sobol points.

References: P. Gahinet and P. Apkarian, "A linear matrix inequality approach to H-infinity
control", Int. J. Robust Nonlinear Control 4 (1994) 421-448; T. Iwasaki and R. E. Skelton, "All
controllers for the general H-infinity control problem: LMI existence conditions and state space
formulas", Automatica 30 (1994) 1307-1317; K. Zhou, J. C. Doyle and K. Glover, "Robust and Optimal
Control", 1996; F. Leibfritz, COMPleib, Univ. Trier, 2004 (data/compleib/SOURCE.md).
"""

import functools

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import scipy.stats
from synthesis_plants import random_plant
from test_compleib_global import _matrices, closed_loop_norm, compleib_plant_from
from test_hinfstruct import riccati_optimum

from flexreshape.analysis import hinf_norm
from flexreshape.synthesis import hinfstruct

LOWER_BOUND = ["AC2", "AC15", "HE2", "HF2D_IS7", "HF2D_IS8", "MFP", "NN15", "PSM", "REA1"]
# the full-information Riccati bound needs (A, B2, C1, D12) without imaginary-axis zeros; AC2
# has such zeros (no stabilising X_inf at any gamma below 179, while its full-order optimum is 0.11)
RICCATI = [name for name in LOWER_BOUND if name != "AC2"]
CERTIFIED = ["AC2", "HF2D_IS7", "HF2D_IS8", "PSM"]  # order-0 value = full-order optimum
SOBOL = ["AC15", "MFP", "NN15"]                     # interior minimisers
# relative accuracy of the SDP's gamma (measured against the DGKF Riccati optimum: <= 1.6e-5)
LMI_RTOL = 1e-4


def full_order_optimum(m):
    """Infimum of ||F_l(P, K)||_inf over all controllers of order n: the Gahinet-Apkarian LMIs.

    With ``N12`` a basis of ker [B2' D12'] and ``N21`` one of ker [C2 D21], a gamma-suboptimal
    controller exists iff symmetric ``R, S`` satisfy
    ``diag(N12, I)' [[A R + R A', R C1', B1], [C1 R, -g I, D11], [B1', D11', -g I]] diag(N12, I) < 0``,
    ``diag(N21, I)' [[A' S + S A, S B1, C1'], [B1' S, -g I, D11'], [C1, D11, -g I]] diag(N21, I) < 0``
    and ``[[R, I], [I, S]] >= 0``: linear in ``(R, S, g)``, so the infimum is one SDP (the strict
    inequalities relaxed to non-strict give its closure). Returns (gamma, solver status).
    """
    A, B1, B2, C1, C2, D11, D12, D21 = m
    n, nw, nz = A.shape[0], B1.shape[1], C1.shape[0]
    T12 = scipy.linalg.block_diag(scipy.linalg.null_space(np.hstack([B2.T, D12.T])), np.eye(nw))
    T21 = scipy.linalg.block_diag(scipy.linalg.null_space(np.hstack([C2, D21])), np.eye(nz))
    R = cp.Variable((n, n), symmetric=True)
    S = cp.Variable((n, n), symmetric=True)
    g = cp.Variable()
    M12 = cp.bmat([[A @ R + R @ A.T, R @ C1.T, B1], [C1 @ R, -g * np.eye(nz), D11],
                   [B1.T, D11.T, -g * np.eye(nw)]])
    M21 = cp.bmat([[A.T @ S + S @ A, S @ B1, C1.T], [B1.T @ S, -g * np.eye(nw), D11.T],
                   [C1, D11, -g * np.eye(nz)]])
    L12, L21 = T12.T @ M12 @ T12, T21.T @ M21 @ T21
    constraints = [(L12 + L12.T) / 2 << 0, (L21 + L21.T) / 2 << 0,
                   cp.bmat([[R, np.eye(n)], [np.eye(n), S]]) >> 0]
    problem = cp.Problem(cp.Minimize(g), constraints)
    problem.solve(solver="CLARABEL")
    return float(g.value), problem.status


def full_information_feasible(m, gamma):
    """Whether a full-information law reaches ||T_zw||_inf < gamma (D11 = 0, D12 full column rank).

    The condition is a stabilising solution ``X >= 0`` of
    ``A'X + XA + C1'C1 - (X B + S) R^-1 (B'X + S') = 0`` with ``B = [B1 B2]``,
    ``R = diag(-gamma^2 I, D12'D12)``, ``S = [0, C1'D12]`` (Zhou, Doyle & Glover, ch. 16, with the
    cross term); checked: closed-loop Hamiltonian feedback stable, residual small, ``X >= 0``.
    """
    A, B1, B2, C1, _, D11, D12, _ = m
    assert not D11.any()
    nw = B1.shape[1]
    B = np.hstack([B1, B2])
    R = scipy.linalg.block_diag(-gamma * gamma * np.eye(nw), D12.T @ D12)
    S = np.hstack([np.zeros((A.shape[0], nw)), C1.T @ D12])
    try:
        X = scipy.linalg.solve_continuous_are(A, B, C1.T @ C1, R, s=S)
    except (np.linalg.LinAlgError, ValueError):
        return False
    F = -np.linalg.solve(R, B.T @ X + S.T)
    residual = A.T @ X + X @ A + C1.T @ C1 + (X @ B + S) @ F
    scale = max(1.0, float(np.abs(X).max()))
    return bool(np.linalg.eigvals(A + B @ F).real.max() < 0
                and np.abs(residual).max() <= 1e-6 * scale
                and np.linalg.eigvalsh((X + X.T) / 2).min() >= -1e-9 * scale)


def full_information_optimum(m, upper):
    """Bisection (relative width 1e-9) for the full-information optimum below ``upper``, a value
    that a static gain reaches: a full-information law does too, so the (strict) condition must
    hold just above it (asserted)."""
    hi = upper * (1 + 1e-7)
    assert full_information_feasible(m, hi)
    lo = upper * 1e-6
    if full_information_feasible(m, lo):
        return lo
    while hi / lo > 1 + 1e-9:
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if full_information_feasible(m, mid) else (mid, hi)
    return hi


def _nelder_mead(fun, x, maxfev):
    # a simplex of 10 % of each coordinate (at least 1 % of |x|): the gains span decades
    step = 0.1 * np.maximum(np.abs(x), 1e-2 * np.linalg.norm(x))
    simplex = np.vstack([x, x + np.diag(step)])
    return scipy.optimize.minimize(fun, x, method="Nelder-Mead",
                                   options={"xatol": 1e-10, "fatol": 1e-12, "maxfev": maxfev,
                                            "initial_simplex": simplex, "adaptive": True})


def sobol_global_minimum(m, n_points=256, box=(-3.0, 3.0), n_short=8, n_long=2, rounds=3, seed=0):
    """Sobol sample of gains, Nelder-Mead polish of the best stabilising ones (module docstring).

    Returns (gamma, K, number of stabilising sample points); ``(inf, None, 0)`` if none is."""
    nu, ny = m[2].shape[1], m[4].shape[0]
    k = nu * ny
    u = scipy.stats.qmc.Sobol(k + 1, scramble=True, seed=seed).random(n_points)
    direction = scipy.stats.norm.ppf(u[:, :k])
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    points = direction * 10.0 ** (box[0] + (box[1] - box[0]) * u[:, k:])

    def fun(x):
        return closed_loop_norm(m, x.reshape(nu, ny))
    f = np.array([fun(x) for x in points])
    stabilising = np.flatnonzero(np.isfinite(f))
    short = [_nelder_mead(fun, points[i], 50 * k)
             for i in stabilising[np.argsort(f[stabilising])][:n_short]]
    best = (np.inf, None)
    for r in sorted(short, key=lambda r: r.fun)[:n_long]:
        value, x = r.fun, r.x
        for _ in range(rounds):     # a fresh simplex lets Nelder-Mead leave a kink it stalled at
            r = _nelder_mead(fun, x, 300 * k)
            if not r.fun < value * (1 - 1e-9):
                break
            value, x = r.fun, r.x
        best = min(best, (value, x), key=lambda t: t[0])
    return best[0], None if best[1] is None else best[1].reshape(nu, ny), stabilising.size


@functools.cache
def _problem(name):
    """Matrices, order-0 hinfstruct design (4 starts, seed 0) and its gamma recomputed here."""
    m = _matrices(name)
    nu, ny = m[2].shape[1], m[4].shape[0]
    design = hinfstruct(compleib_plant_from(m), ny, nu, 0, starts=4, seed=0)
    achieved = closed_loop_norm(m, np.asarray(design.controller.D))
    assert design.gamma == pytest.approx(achieved, rel=1e-6)
    return m, design, achieved


def _full_order_lmi(m):
    gamma, status = full_order_optimum(m)
    assert status == "optimal"          # not "optimal_inaccurate": the bound must be reliable
    return gamma


@functools.cache
def _full_order(name):
    return _full_order_lmi(_matrices(name))


@pytest.mark.parametrize("seed", [0, 3])
def test_lmi_full_order_optimum_equals_the_riccati_optimum_on_regular_plants(seed):
    P = random_plant(seed, n=4)
    A, B, C, D = P.A, P.B, P.C, P.D
    # random_plant: w (2 + 1 inputs), u (1); z (2 + 1 outputs), y (1)
    m = (A, B[:, :3], B[:, 3:], C[:3], C[3:], D[:3, :3], D[:3, 3:], D[3:, :3])
    # the interior-point solution stops short of the boundary of the LMI set: 2e-6 and 1.6e-5
    # above the Riccati optimum on these two plants, hence the 1e-4 margins below
    assert _full_order_lmi(m) == pytest.approx(riccati_optimum(P), rel=LMI_RTOL / 2)


@pytest.mark.parametrize("name", LOWER_BOUND)
def test_order0_gamma_never_below_the_full_order_optimum(name):
    m, _, achieved = _problem(name)
    assert achieved >= _full_order(name) * (1 - LMI_RTOL)


@pytest.mark.parametrize("name", RICCATI)
def test_full_information_riccati_bound_lies_below_the_lmi_full_order_optimum(name):
    m, _, achieved = _problem(name)
    gamma_fi = full_information_optimum(m, achieved)
    assert gamma_fi <= _full_order(name) * (1 + LMI_RTOL)


@pytest.mark.parametrize("name", CERTIFIED)
def test_order0_design_reaches_the_full_order_optimum_where_it_is_attainable(name):
    # certified global optimality: no controller of any structure does better
    _, design, achieved = _problem(name)
    assert achieved <= _full_order(name) * (1 + LMI_RTOL)
    # the value is that of a stabilising gain, by a second norm implementation on control's lft
    m = _matrices(name)
    cl = compleib_plant_from(m).lft(design.controller, m[2].shape[1], m[4].shape[0])
    assert np.max(cl.poles().real) < 0
    assert hinf_norm(cl, tol=1e-9)[0] == pytest.approx(achieved, rel=1e-6)


@pytest.mark.parametrize("name", SOBOL)
def test_order0_design_reaches_the_sobol_nelder_mead_global_minimum(name):
    m, _, achieved = _problem(name)
    gamma_ref, K_ref, n_stabilising = sobol_global_minimum(m)
    assert n_stabilising >= 20                          # the sample did cover stabilising gains
    assert np.linalg.norm(K_ref) < 1e3                  # a finite minimiser, not a high-gain limit
    assert gamma_ref >= _full_order(name) * (1 - LMI_RTOL)
    # the two methods find the same minimum (either being lower by more would fail)
    assert achieved == pytest.approx(gamma_ref, rel=1e-4)
