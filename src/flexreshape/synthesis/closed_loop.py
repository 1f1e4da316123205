"""Closed loops affine in the controller, their H-infinity norms and subgradients.

With the plant partitioned as in ``control.hinfsyn``

    xdot = A x + B1 w + B2 u,   z = C1 x + D11 w + D12 u,   y = C2 x + D21 w   (D22 = 0)

and the controller ``xk' = A_K xk + B_K y``, ``u = C_K xk + D_K y`` packed as
``Kbar = [[A_K, B_K], [C_K, D_K]]``, the closed loop ``F_l(P, K)`` on the state ``[x; xk]`` is

    Acl = Abar + B2bar Kbar C2bar,   Bcl = B1bar + B2bar Kbar D21bar,
    Ccl = C1bar + D12bar Kbar C2bar, Dcl = D11 + D12bar Kbar D21bar,

with ``Abar = diag(A, 0)``, ``B2bar = [[0, B2], [I, 0]]``, ``C2bar = [[0, I], [C2, 0]]``,
``D12bar = [0, D12]``, ``D21bar = [0; D21]`` (Apkarian & Noll 2006, eq. 3). Differentiating
``T(jw) = Dcl + Ccl (jwI - Acl)^-1 Bcl`` in ``Kbar`` gives ``dT = L dKbar R`` with

    L = D12bar + Ccl (jwI - Acl)^-1 B2bar,   R = C2bar (jwI - Acl)^-1 Bcl + D21bar,

so at a peak frequency where ``sigma_max`` is simple with singular vectors ``u, v`` the gradient of
``sigma_max(T(jw))`` with respect to ``Kbar`` is ``Re(conj(L^H u) (R v)^T)`` (Apkarian & Noll 2006,
Theorem 3.1; Burke, Henrion, Lewis & Overton 2006). The norm itself comes from SLICOT ``AB13DD``
(Bruinsma–Steinbuch Hamiltonian iteration with structure-preserving eigensolvers).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
import scipy.optimize
import slycot
import slycot.exceptions


@dataclass(frozen=True, eq=False)
class AugmentedPlant:
    """Plant matrices augmented for a controller of a given order (the affine form above)."""

    n_states: int
    order: int
    Abar: np.ndarray
    B1bar: np.ndarray
    B2bar: np.ndarray
    C1bar: np.ndarray
    C2bar: np.ndarray
    D11: np.ndarray
    D12bar: np.ndarray
    D21bar: np.ndarray


def partition(P: control.StateSpace, nmeas: int, ncon: int):
    """Split a generalized plant into ``(A, B1, B2, C1, C2, D11, D12, D21, D22)``.

    The last ``nmeas`` outputs are measurements and the last ``ncon`` inputs controls, as in
    ``control.hinfsyn``. No checks: :func:`flexreshape.synthesis.hinfstruct` validates first.
    """
    nw = P.ninputs - ncon
    nz = P.noutputs - nmeas
    A, B, C, D = (np.asarray(M, dtype=float) for M in (P.A, P.B, P.C, P.D))
    return (A, B[:, :nw], B[:, nw:], C[:nz], C[nz:], D[:nz, :nw], D[:nz, nw:], D[nz:, :nw],
            D[nz:, nw:])


def augment(P: control.StateSpace, nmeas: int, ncon: int, order: int) -> AugmentedPlant:
    """Augmented matrices of ``P`` for a controller with ``order`` states (D22 must be zero)."""
    A, B1, B2, C1, C2, D11, D12, D21, _ = partition(P, nmeas, ncon)
    n, nk = A.shape[0], order
    nw, nu, nz, ny = B1.shape[1], B2.shape[1], C1.shape[0], C2.shape[0]
    Abar = np.zeros((n + nk, n + nk))
    Abar[:n, :n] = A
    B1bar = np.vstack([B1, np.zeros((nk, nw))])
    B2bar = np.zeros((n + nk, nk + nu))
    B2bar[:n, nk:] = B2
    B2bar[n:, :nk] = np.eye(nk)
    C1bar = np.hstack([C1, np.zeros((nz, nk))])
    C2bar = np.zeros((nk + ny, n + nk))
    C2bar[:nk, n:] = np.eye(nk)
    C2bar[nk:, :n] = C2
    D12bar = np.hstack([np.zeros((nz, nk)), D12])
    D21bar = np.vstack([np.zeros((nk, nw)), D21])
    return AugmentedPlant(n, nk, Abar, B1bar, B2bar, C1bar, C2bar, D11, D12bar, D21bar)


def closed_loop_matrices(plant: AugmentedPlant, Kbar: np.ndarray):
    """``(Acl, Bcl, Ccl, Dcl)`` of ``F_l(P, K)`` for the packed controller ``Kbar``."""
    KC = Kbar @ plant.C2bar
    KD = Kbar @ plant.D21bar
    Acl = plant.Abar + plant.B2bar @ KC
    Bcl = plant.B1bar + plant.B2bar @ KD
    Ccl = plant.C1bar + plant.D12bar @ KC
    Dcl = plant.D11 + plant.D12bar @ KD
    return Acl, Bcl, Ccl, Dcl


def hinf_peak(Acl, Bcl, Ccl, Dcl, tol: float = 1e-7) -> tuple[float, float]:
    """H-infinity norm and peak frequency (rad/s) of a stable closed loop by SLICOT ``AB13DD``.

    ``tol`` is the relative accuracy of the Bruinsma–Steinbuch iteration. Returns ``inf`` for a
    peak frequency at infinity (the norm is then ``sigma_max(Dcl)``).
    """
    n, m, p = Acl.shape[0], Bcl.shape[1], Ccl.shape[0]
    if n == 0:
        return float(np.linalg.norm(Dcl, 2)), 0.0
    try:
        gpeak, fpeak = slycot.ab13dd("C", "I", "N", "D", n, m, p, Acl, np.eye(n), Bcl, Ccl, Dcl, tol)
    except slycot.exceptions.SlycotArithmeticError:
        # AB13DD's QR/QZ step can fail on a badly scaled trial point of the line search; the
        # Hamiltonian method of the analysis core is the second opinion
        from ..analysis import hinf_norm

        gpeak, fpeak = hinf_norm(control.ss(Acl, Bcl, Ccl, Dcl), tol=max(tol, 1e-9))
    return float(gpeak), float(fpeak)


def same_frequency(w: float, q: float, rtol: float) -> bool:
    """Whether two peak frequencies (rad/s, ``0`` and ``inf`` allowed) are the same peak.

    ``0`` and ``inf`` are only equal to themselves: a relative test alone would call them equal
    (``|inf - 0| <= rtol * inf``), and the DC and feedthrough peaks are different pieces.
    """
    if w == q:
        return True
    if not (np.isfinite(w) and np.isfinite(q)) or w == 0.0 or q == 0.0:
        return False
    return abs(w - q) <= rtol * max(abs(w), abs(q))


def near_peaks(Acl, Bcl, Ccl, Dcl, gamma: float, peak: float, eps: float = 1e-3) -> list:
    """Frequencies (rad/s) of the local maxima of ``sigma_max(T(jw))`` within ``eps`` of ``gamma``.

    A heuristic search, used only to collect subgradients at a kink (the objective itself always
    comes from ``AB13DD``): candidates are the ``AB13DD`` peak, 0, infinity and the moduli and
    imaginary parts of the closed-loop poles, each refined by a bounded scalar maximisation in
    ``log w`` over half a decade either side.
    """
    n = Acl.shape[0]
    eye = np.eye(n)

    def sig(w):
        if not np.isfinite(w):
            return float(np.linalg.norm(Dcl, 2))
        T = Dcl + Ccl @ np.linalg.solve(1j * w * eye - Acl, Bcl)
        return float(np.linalg.norm(T, 2))

    level = gamma * (1.0 - eps)
    found = [peak]
    for w in (0.0, np.inf):
        if sig(w) >= level:
            found.append(w)
    lam = np.linalg.eigvals(Acl) if n else np.zeros(0)
    cands = np.unique(np.concatenate([np.abs(lam), np.abs(lam.imag)]))
    for wc in cands[cands > 0]:
        res = scipy.optimize.minimize_scalar(lambda u: -sig(np.exp(u)), method="bounded",
                                             bounds=(np.log(wc) - 1.15, np.log(wc) + 1.15),
                                             options={"xatol": 1e-6})
        if -res.fun >= level:
            found.append(float(np.exp(res.x)))
    peaks = []
    for w in found:
        if not any(same_frequency(w, q, 1e-4) for q in peaks):
            peaks.append(w)
    return peaks


def sigma_gradient(plant: AugmentedPlant, Acl, Bcl, Ccl, Dcl, omega: float):
    """``sigma_max(T(j omega))`` and its gradient with respect to the packed controller.

    Parameters
    ----------
    plant : AugmentedPlant
    Acl, Bcl, Ccl, Dcl : ndarray
        Closed loop for the current controller.
    omega : float
        Frequency in rad/s (``inf`` for the feedthrough).

    Returns
    -------
    sigma : float
    G : ndarray, shape of ``Kbar``
        ``d sigma_max / d Kbar`` (a subgradient when ``sigma_max`` is multiple).
    """
    if np.isfinite(omega):
        M = 1j * omega * np.eye(Acl.shape[0]) - Acl
        X = np.linalg.solve(M, np.hstack([Bcl, plant.B2bar]).astype(complex))
        XB, XK = X[:, : Bcl.shape[1]], X[:, Bcl.shape[1]:]
        T = Dcl + Ccl @ XB
        L = plant.D12bar + Ccl @ XK
        R = plant.C2bar @ XB + plant.D21bar
    else:
        T, L, R = Dcl.astype(complex), plant.D12bar, plant.D21bar
    U, s, Vh = np.linalg.svd(T)
    u, v = U[:, 0], Vh[0].conj()
    a = L.conj().T @ u
    b = R @ v
    return float(s[0]), np.real(np.conj(a)[:, None] * b[None, :])


def abscissa_gradient(plant: AugmentedPlant, Acl):
    """Spectral abscissa ``max Re eig(Acl)`` and its gradient with respect to the packed controller.

    Uses the left/right eigenvectors of the rightmost eigenvalue: ``d lambda = y^H B2bar dK C2bar x
    / (y^H x)`` (simple eigenvalue; a subgradient otherwise).
    """
    w, vl, vr = scipy.linalg.eig(Acl, left=True, right=True)
    k = int(np.argmax(w.real))
    return float(w[k].real), np.real(eigenvalue_sensitivity(plant, vr[:, k], vl[:, k]))


def eigenvalue_sensitivity(plant: AugmentedPlant, x, y) -> np.ndarray:
    """``d lambda / d Kbar = (B2bar^T y*) (C2bar x)^T / (y^H x)`` (complex) of the eigenvalue with
    right and left eigenvectors ``x``, ``y`` of the closed loop."""
    p = plant.B2bar.T @ y.conj()
    q = plant.C2bar @ x
    # at a defective (non-derogatory double) eigenvalue y^H x vanishes and the derivative is
    # unbounded; a floor keeps a finite steepest-ascent direction of the right sign instead of inf
    yx = y.conj() @ x
    floor = 1e-10 * np.linalg.norm(x) * np.linalg.norm(y)
    if abs(yx) < floor:
        yx = floor if yx == 0 else floor * yx / abs(yx)
    return p[:, None] * q[None, :] / yx


@dataclass(frozen=True, eq=False)
class ModalLoop:
    """A closed loop in modal coordinates, for fast frequency sweeps of ``sigma_max(T(jw))``.

    ``T(jw) = Dcl + (Ccl V) diag(1 / (jw - lambda)) (V^-1 Bcl)`` costs ``O(n p m)`` per frequency
    after one eigendecomposition, instead of a complex ``n x n`` solve. It only *locates* peaks
    (candidate frequencies); every value and gradient handed to an optimiser is recomputed by a
    direct solve (:func:`sigma_gradient`). When ``V`` is ill conditioned (close to a defective
    ``Acl``) the direct solve is used for the sweep as well.
    """

    Acl: np.ndarray
    Bcl: np.ndarray
    Ccl: np.ndarray
    Dcl: np.ndarray
    poles: np.ndarray
    CV: np.ndarray | None
    VB: np.ndarray | None

    @classmethod
    def of(cls, Acl, Bcl, Ccl, Dcl, cond_limit: float = 1e8) -> ModalLoop:
        n = Acl.shape[0]
        if n == 0:
            return cls(Acl, Bcl, Ccl, Dcl, np.zeros(0, complex), None, None)
        lam, V = np.linalg.eig(Acl)
        if np.linalg.cond(V) > cond_limit:
            return cls(Acl, Bcl, Ccl, Dcl, lam, None, None)
        return cls(Acl, Bcl, Ccl, Dcl, lam, Ccl @ V, np.linalg.solve(V, Bcl))

    def sigma(self, w: np.ndarray) -> np.ndarray:
        """``sigma_max(T(j w))`` at the frequencies ``w`` (rad/s, ``inf`` allowed)."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        out = np.empty(w.size)
        fin = np.isfinite(w)
        out[~fin] = np.linalg.norm(self.Dcl, 2)
        wf = w[fin]
        if wf.size == 0:
            return out
        if self.CV is not None:
            r = 1.0 / (1j * wf[:, None] - self.poles[None, :])
            T = self.Dcl[None] + (self.CV[None] * r[:, None, :]) @ self.VB[None]
        else:
            n = self.Acl.shape[0]
            M = 1j * wf[:, None, None] * np.eye(n)[None] - self.Acl[None]
            T = self.Dcl[None] + self.Ccl[None] @ np.linalg.solve(M, self.Bcl[None].astype(complex))
        out[fin] = np.linalg.svd(T, compute_uv=False)[:, 0]
        return out

    def refine(self, w: float, lo: float, hi: float) -> tuple[float, float]:
        """Local maximum of ``sigma_max`` in ``[lo, hi]`` (rad/s, ``0 < lo <= w <= hi``) by a
        bounded Brent search in ``log w``; returns ``(w_peak, sigma)``."""
        res = scipy.optimize.minimize_scalar(
            lambda u: -float(self.sigma(np.exp(u))[0]), method="bounded",
            bounds=(np.log(lo), np.log(hi)), options={"xatol": 1e-7})
        s0 = float(self.sigma(w)[0])
        return (float(np.exp(res.x)), -float(res.fun)) if -res.fun >= s0 else (w, s0)


def local_peaks(loop: ModalLoop, level: float, extra=(), per_decade: int = 8,
                max_peaks: int = 8) -> list:
    """Local maxima ``(w, sigma)`` of ``sigma_max(T(jw))`` with ``sigma >= level``, highest first.

    The frequency set of the minimax step (Apkarian & Noll 2006, §4: the "extended" set of
    frequencies whose gain is within a fraction of the peak). Candidates: the imaginary parts and
    moduli of the closed-loop poles (lightly damped resonances are where ``sigma_max`` peaks), a
    coarse log grid of ``per_decade`` points spanning them, 0, infinity and ``extra`` (the
    ``AB13DD`` peak and the frequencies tracked from the previous iterate). Each candidate that is a
    local maximum over its neighbours is refined between them by :meth:`ModalLoop.refine`.
    """
    lam = loop.poles
    mods = np.abs(lam)
    fin_extra = [float(w) for w in extra if np.isfinite(w) and w > 0]
    pos = np.concatenate([mods[mods > 0], np.abs(lam.imag[lam.imag != 0]), fin_extra])
    if pos.size:
        lo, hi = pos.min() / 10.0, pos.max() * 10.0
        grid = np.logspace(np.log10(lo), np.log10(hi),
                           max(2, int(per_decade * np.log10(hi / lo)) + 1))
        cands = np.unique(np.concatenate([pos, grid]))
    else:
        cands = np.zeros(0)
    s = loop.sigma(cands) if cands.size else np.zeros(0)
    peaks = []
    s_zero, s_inf = loop.sigma(np.array([0.0, np.inf]))
    if s_inf >= level and (s.size == 0 or s_inf >= s[-1]):
        peaks.append((np.inf, float(s_inf)))
    if s_zero >= level and (s.size == 0 or s_zero >= s[0]):
        peaks.append((0.0, float(s_zero)))
    k = cands.size
    for j in range(k):
        left = s[j - 1] if j > 0 else s_zero
        right = s[j + 1] if j < k - 1 else s_inf
        if s[j] >= left and s[j] >= right and s[j] >= level * (1 - 1e-3):
            lo_w = cands[j - 1] if j > 0 else cands[j] / 2
            hi_w = cands[j + 1] if j < k - 1 else cands[j] * 2
            w, sig = loop.refine(cands[j], lo_w, hi_w)
            if sig >= level:
                peaks.append((w, sig))
    peaks.sort(key=lambda p: -p[1])
    unique = []
    for w, sig in peaks:
        if not any(same_frequency(w, q, 1e-5) for q, _ in unique):
            unique.append((w, sig))
    return unique[:max_peaks]


def track_peak(loop: ModalLoop, w: float, width: float = 0.05) -> float:
    """The local maximum of ``sigma_max`` next to ``w`` (within a factor ``exp(+-width)``): where a
    peak tracked from the previous iterate has moved to."""
    if not np.isfinite(w) or w <= 0:
        return w
    return loop.refine(w, w * np.exp(-width), w * np.exp(width))[0]


def hinf_below(Acl, Bcl, Ccl, Dcl, level: float, rtol: float = 1e-6) -> bool:
    """Certificate ``||T||_inf < level`` for a stable closed loop by one Hamiltonian eigenvalue test.

    ``level`` is a singular value of ``T(jw)`` for some ``w`` exactly when the Hamiltonian

        H = [[A + B R^-1 D' C,  B R^-1 B'], [-C' (I + D R^-1 D') C,  -(A + B R^-1 D' C)']],
        R = level^2 I - D' D,

    has an eigenvalue on the imaginary axis (Boyd, Balakrishnan & Kabamba 1989; the test that
    each step of the Bruinsma–Steinbuch iteration performs). So with ``sigma_max(D) < level`` and
    no eigenvalue within ``rtol`` (relative) of the axis, the norm is below ``level``. ``False``
    means "not certified" (the caller then computes the norm), never "above": eigenvalues near the
    axis are treated as on it, so rounding can only cost a certificate, not give a wrong one.
    """
    if Acl.shape[0] == 0:
        return bool(np.linalg.norm(Dcl, 2) < level)
    if not np.linalg.norm(Dcl, 2) < level * (1.0 - rtol):
        return False
    R = level * level * np.eye(Dcl.shape[1]) - Dcl.T @ Dcl
    RiDt = np.linalg.solve(R, Dcl.T)
    Ah = Acl + Bcl @ RiDt @ Ccl
    H = np.block([[Ah, Bcl @ np.linalg.solve(R, Bcl.T)],
                  [-Ccl.T @ (np.eye(Dcl.shape[0]) + Dcl @ RiDt) @ Ccl, -Ah.T]])
    lam = np.linalg.eigvals(H)
    return bool(np.all(np.abs(lam.real) > rtol * np.maximum(1.0, np.abs(lam))))


# unit vectors a of C^2 whose rank-one matrices a a^H span, by convex combination, a polytope
# inside the set {Y >= 0, tr Y = 1} of the subdifferential of a double singular value
_PAIR_DIRECTIONS = np.array([[1, 0], [0, 1], [1, 1], [1, -1], [1, 1j], [1, -1j]]) / np.array(
    [[1.0], [1.0], [np.sqrt(2)], [np.sqrt(2)], [np.sqrt(2)], [np.sqrt(2)]])


def sigma_pieces(plant: AugmentedPlant, Acl, Bcl, Ccl, Dcl, omega: float,
                 mult_tol: float = 1e-2) -> list:
    """Smooth minorants of ``sigma_max(T(j omega))`` as functions of the controller: ``(value, G)``.

    The first is the top singular pair (:func:`sigma_gradient`). When the second singular value is
    within ``mult_tol`` of the first, ``sigma_max`` is not differentiable there: its Clarke
    subdifferential is ``{Re(L^H U Y V^H R^H) : Y >= 0, tr Y = 1}`` over the top singular
    subspaces ``U, V`` (Apkarian & Noll 2006, §3). The pieces ``Re(u^H T v)`` with
    ``u = U a, v = V a`` for the six unit vectors ``a`` of ``_PAIR_DIRECTIONS`` are then added:
    each is a lower bound of ``sigma_max(T)`` (``|u| = |v| = 1``), exact to first order on the
    subspace, with gradient ``Re(conj(L^H u) (R v)^T)``; their convex hull approximates the
    subdifferential from inside.
    """
    if np.isfinite(omega):
        M = 1j * omega * np.eye(Acl.shape[0]) - Acl
        X = np.linalg.solve(M, np.hstack([Bcl, plant.B2bar]).astype(complex))
        XB, XK = X[:, : Bcl.shape[1]], X[:, Bcl.shape[1]:]
        T = Dcl + Ccl @ XB
        L = plant.D12bar + Ccl @ XK
        R = plant.C2bar @ XB + plant.D21bar
    else:
        T, L, R = Dcl.astype(complex), plant.D12bar, plant.D21bar
    U, s, Vh = np.linalg.svd(T)
    V = Vh.conj().T
    pairs = [(U[:, 0], V[:, 0])]
    if s.size > 1 and s[1] >= (1.0 - mult_tol) * s[0]:
        pairs = [(U[:, :2] @ a, V[:, :2] @ a) for a in _PAIR_DIRECTIONS]
        pairs[0] = (U[:, 0], V[:, 0])
    out = []
    for u, v in pairs:
        a = L.conj().T @ u
        b = R @ v
        out.append((float(np.real(u.conj() @ T @ v)), np.real(np.conj(a)[:, None] * b[None, :])))
    return out
