"""Order-0 hinfstruct on COMPleib problems with two free gains against the global optimum.

The reference needs no publication: for ``nu * ny = 2`` the static gain ``K`` lives in a plane,
so the global minimum of ``||F_l(P, K)||_inf`` over stabilising ``K`` is found by a dense grid
over that plane, polished by Nelder-Mead. The grid is log-polar, ``K = r (cos t, sin t)``: every
direction ``t`` and radii ``r`` over many decades, because the minimisers of these problems lie
at gains from 0.3 (AC4) to 43 (NN5), and HE1 has none: its infimum is the limit as ``|K| -> inf``,
computed separately (``high_gain_limit_norm``). Each grid point's closed loop is formed here from the
plant matrices (not by ``flexreshape.synthesis.closed_loop``), its stability by its eigenvalues
(unstable points count as ``+inf``: the objective is restricted to stabilising gains) and its
norm by SLICOT ``AB13DD``; the polished optimum is recomputed by
``flexreshape.analysis.hinf_norm`` (Bruinsma-Steinbuch level sets, a second implementation).

The box is justified by its boundary, checked in the test: the optimum must be interior (its
radius inside the grid's radius range) and the outer ring's minimum must exceed it by 0.5 %. The inner
disc ``r < r_min`` holds gains within ``r_min`` of ``K = 0``: for open-loop unstable plants they
do not stabilise (the inner ring is all unstable), for AC17 (stable) its norm there is 30.7.

COMPleib: F. Leibfritz, "COMPleib: COnstrained Matrix-optimization Problem library", Univ. Trier,
2004 (plant convention in data/compleib/SOURCE.md). Nelder-Mead: scipy.optimize.minimize.
"""

from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.io
import scipy.linalg
import scipy.optimize
import slycot
from synthesis_plants import COMPLEIB

from flexreshape.analysis import hinf_norm
from flexreshape.synthesis import hinfstruct

# The six problems are vendored in data/compleib; the project's shared benchmark copy beside the
# repository is the fallback for others.
SHARED = Path(__file__).resolve().parents[3] / "shared" / "benchmarks" / "compleib"

# problem -> (log10 r_min, log10 r_max) of the grid box. Every COMPleib problem with nu * ny = 2 and
# at most 9 states except NN1, which has no reliable reference: its norm keeps falling at gains
# beyond 1e7, where it changes by 10 % under relative changes of K of 1e-9 and AB13DD, control's
# linfnorm and hinf_norm disagree by 0.5 % (at |K| = 4e8); the CM problems have 20-240 states.
BOXES = {"AC4": (-3.0, 3.0), "AC7": (-3.0, 3.0), "AC17": (-3.0, 3.0), "HE1": (-2.0, 8.0),
         "NN5": (-3.0, 3.0), "NN17": (-3.0, 3.0)}
N_THETA, N_RADIUS, N_POLISH = 360, 61, 6


def _matrices(name):
    for folder in (COMPLEIB, SHARED):
        path = folder / f"{name}.mat"
        if path.exists():
            d = scipy.io.loadmat(path)
            return tuple(np.atleast_2d(d[k]).astype(float)
                         for k in ("A", "B1", "B", "C1", "C", "D11", "D12", "D21"))
    pytest.skip(f"COMPleib {name} not available")


def closed_loop_norm(m, K):
    """||F_l(P, K)||_inf for u = K y by the static-feedback formulas; +inf if not stabilising."""
    A, B1, B, C1, C, D11, D12, D21 = m
    Acl = A + B @ K @ C
    if np.linalg.eigvals(Acl).real.max() >= 0:
        return np.inf
    Bcl, Ccl, Dcl = B1 + B @ K @ D21, C1 + D12 @ K @ C, D11 + D12 @ K @ D21
    n = A.shape[0]
    return slycot.ab13dd("C", "I", "S", "D", n, Bcl.shape[1], Ccl.shape[0], Acl, np.eye(n),
                         Bcl, Ccl, Dcl, 1e-10)[0]


@dataclass(frozen=True)
class GlobalReference:
    gamma: float                 # polished global minimum
    K: np.ndarray                # its gain, nu x ny
    log10_radius: float          # log10 |K| of the polished minimiser
    grid_best: float             # best grid value
    outer_ring_min: float        # min over the grid's largest radius


def global_reference(m, box, n_theta=N_THETA, n_radius=N_RADIUS, n_polish=N_POLISH):
    """Grid over K = 10**s (cos t, sin t), then Nelder-Mead in (t, s) from the best local minima."""
    nu, ny = m[2].shape[1], m[4].shape[0]
    theta = np.linspace(0.0, 2 * np.pi, n_theta, endpoint=False)
    s = np.linspace(box[0], box[1], n_radius)

    def gain(t, si):
        return (10.0 ** si * np.array([np.cos(t), np.sin(t)])).reshape(nu, ny)

    def in_box(x):
        # the polish stays in the box: an optimum on its edge is then seen as such, not hidden
        return closed_loop_norm(m, gain(*x)) if box[0] <= x[1] <= box[1] else np.inf

    G = np.array([[closed_loop_norm(m, gain(t, si)) for si in s] for t in theta])
    # discrete local minima (8 neighbours, periodic in t): the valleys of HE1 and NN17 are narrow
    # in t, so the best single points may all sit in one valley while the optimum is in another
    padded = np.pad(G, ((1, 1), (0, 0)), mode="wrap")
    padded = np.pad(padded, ((0, 0), (1, 1)), constant_values=np.inf)
    neighbours = np.min([padded[1 + di:1 + di + n_theta, 1 + dj:1 + dj + n_radius]
                         for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)], axis=0)
    cand = np.argwhere(np.isfinite(G) & (G <= neighbours))
    cand = cand[np.argsort(G[cand[:, 0], cand[:, 1]])][:n_polish]
    best = (np.inf, None)
    for i, j in cand:
        res = scipy.optimize.minimize(in_box, [theta[i], s[j]],
                                      method="Nelder-Mead",
                                      options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000,
                                               "initial_simplex": [[theta[i], s[j]],
                                                                   [theta[i] + 0.01, s[j]],
                                                                   [theta[i], s[j] - 0.05]]})
        if res.fun < best[0]:
            best = (res.fun, res.x)
    gamma, (t, si) = best
    return GlobalReference(gamma, gain(t, si), si, G.min(), G[:, -1].min())


def high_gain_limit_norm(m, t):
    """Limit of ||F_l(P, r K1)||_inf as r -> inf, K1 = (cos t, sin t) shaped nu x ny; D21 = 0.

    With nu * ny = 2 the gain is rank one, ``K1 = e f'`` (``e = K1, f = 1`` if ny = 1; ``e = 1,
    f = K1'`` if nu = 1), so ``u = e v`` with the scalar ``v = r f' y``. With ``b = B e``,
    ``c = f' C`` the closed loop is singularly perturbed: ``(c x)' = r (c b) (c x) + ...`` is a
    fast mode, stable iff ``c b < 0``, and the slow system lives on ``c x = 0`` with the effort
    ``v = -(c b)^-1 c (A x + B1 w)`` (from ``(c x)' = 0``). In an orthonormal basis ``N`` of
    ``ker c``: ``xi' = N' Pi (A N xi + B1 w)``, ``Pi = I - b c / (c b)``,
    ``z = (C1 - D12 e c A / (c b)) N xi + (D11 - D12 e c B1 / (c b)) w``; its norm (AB13DD) is
    the limit, +inf where the fast or the slow part is unstable (Tikhonov's theorem; the transfer
    is ``P11 - P12 e (f' P21) / (f' P22 e)``, the ``r -> inf`` limit of the LFT).
    """
    A, B1, B, C1, C, D11, D12, D21 = m
    nu, ny = B.shape[1], C.shape[0]
    assert nu * ny == 2 and not D21.any()
    k1 = np.array([np.cos(t), np.sin(t)])
    e, f = (k1[:, None], np.ones((1, 1))) if ny == 1 else (np.ones((1, 1)), k1[:, None])
    b, c = B @ e, f.T @ C
    cb = (c @ b).item()
    if cb >= 0:
        return np.inf
    N = scipy.linalg.null_space(c)
    Pi = np.eye(A.shape[0]) - b @ c / cb
    As, Bs = N.T @ Pi @ A @ N, N.T @ Pi @ B1
    Cs, Ds = C1 @ N - D12 @ e @ (c @ A @ N) / cb, D11 - D12 @ e @ (c @ B1) / cb
    if np.linalg.eigvals(As).real.max() >= 0:
        return np.inf
    n = As.shape[0]
    return slycot.ab13dd("C", "I", "S", "D", n, Bs.shape[1], Cs.shape[0], As, np.eye(n), Bs, Cs,
                         Ds, 1e-10)[0]


def high_gain_infimum(m, n_theta=1440):
    """min over directions of the high-gain limit: a grid in t, polished; (value, t)."""
    theta = np.linspace(0.0, 2 * np.pi, n_theta, endpoint=False)
    g = np.array([high_gain_limit_norm(m, t) for t in theta])
    i = int(np.argmin(g))
    # Nelder-Mead, not Brent: the limit has a kink at its minimum (two peaks tie there), where
    # Brent's parabolic steps stop 3e-9 short
    res = scipy.optimize.minimize(lambda x: high_gain_limit_norm(m, x[0]), [theta[i]],
                                  method="Nelder-Mead", options={"xatol": 1e-13, "fatol": 1e-15})
    return min((res.fun, res.x[0]), (g[i], theta[i]))


@pytest.fixture(scope="module")
def references():
    return {}


def _reference(references, name):
    if name not in references:
        m = _matrices(name)
        references[name] = (m, global_reference(m, BOXES[name]))
    return references[name]


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(set(BOXES) - {"HE1"}))
def test_global_minimum_is_interior_to_the_grid_box(references, name):
    m, ref = _reference(references, name)
    lo, hi = BOXES[name]
    assert lo + 0.1 < ref.log10_radius < hi - 0.1
    assert ref.outer_ring_min > ref.gamma * 1.005     # nothing near the optimum on the boundary
    assert ref.gamma <= ref.grid_best                 # the polish starts from grid points
    # the value is that of a stabilising gain, by a second norm implementation on control's lft
    P = compleib_plant_from(m)
    nu, ny = ref.K.shape
    cl = P.lft(control.ss([], [], [], ref.K), nu, ny)
    assert np.max(cl.poles().real) < 0
    assert hinf_norm(cl, tol=1e-9)[0] == pytest.approx(ref.gamma, rel=1e-6)


@pytest.mark.slow
def test_he1_infimum_is_the_high_gain_limit_and_is_not_attained(references):
    # HE1 (nu = 2, ny = 1): the box's polished minimum sits on its outer edge, and the norm keeps
    # falling along the optimal direction, towards the high-gain limit
    m, ref = _reference(references, "HE1")
    g_inf, t = high_gain_infimum(m)
    assert ref.log10_radius > BOXES["HE1"][1] - 0.1
    assert ref.gamma >= g_inf * (1 - 1e-9)            # no finite gain in the box beats the limit
    d = np.array([np.cos(t), np.sin(t)]).reshape(m[2].shape[1], m[4].shape[0])
    ray = [closed_loop_norm(m, 10.0 ** s * d) for s in (3, 5, 7, 9)]
    assert np.all(np.diff(ray) < 0)
    assert ray[-1] == pytest.approx(g_inf, rel=1e-8)
    assert ref.gamma == pytest.approx(g_inf, rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(BOXES))
def test_static_hinfstruct_reaches_the_global_minimum_and_never_goes_below(references, name):
    m, ref = _reference(references, name)
    # HE1's infimum is the high-gain limit (test above): no finite gain reaches or passes it
    gamma_ref = high_gain_infimum(m)[0] if name == "HE1" else ref.gamma
    P = compleib_plant_from(m)
    nu, ny = m[2].shape[1], m[4].shape[0]
    design = hinfstruct(P, ny, nu, 0, starts=4, seed=0)
    achieved = closed_loop_norm(m, np.asarray(design.controller.D))
    assert design.gamma == pytest.approx(achieved, rel=1e-6)
    # below the global minimum (beyond the 1e-6 the polish and AB13DD leave) would be a bug
    assert achieved >= gamma_ref * (1 - 1e-6)
    assert achieved <= gamma_ref * 1.005


def compleib_plant_from(m):
    """The hinfsyn-partitioned StateSpace of the matrices (as synthesis_plants.compleib_plant)."""
    A, B1, B, C1, C, D11, D12, D21 = m
    ny, nu = C.shape[0], B.shape[1]
    return control.ss(A, np.hstack([B1, B]), np.vstack([C1, C]),
                      np.block([[D11, D12], [D21, np.zeros((ny, nu))]]))


def test_closed_loop_formula_is_control_lft(compleib):
    # the reference's static-feedback formulas against control's general lft, AB13DD via control
    P, ny, nu = compleib("AC4")
    m = _matrices("AC4")
    K = np.array([[-0.3, -0.07]])
    cl = P.lft(control.ss([], [], [], K), nu, ny)
    assert closed_loop_norm(m, K) == pytest.approx(control.linfnorm(cl, tol=1e-10)[0], rel=1e-8)
    assert closed_loop_norm(m, np.zeros((nu, ny))) == np.inf      # AC4 is open-loop unstable
