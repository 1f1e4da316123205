"""The weighted model error of the grey-box calibration (paper eq. 21) and its subgradient.

The error is W_e [G_sys(p) - G_k](s + sigma) for the samples G_k of the uncertainty set: the
band-pass W_e (``bandpass_weight``), the physical model G_sys(p) with its analytic parameter
derivative (``_Model``), the comparison line Re s = sigma (``shift_system``, ``auto_shift``), the
frequencies of the worst-case check (``check_grid``) and the max-over-samples objective that BFGS
minimises (``_objective``).

The physical parameters enter in log scale, x_i = log(p_i / p_i0), inside box bounds that the
objective enforces as its domain (f = inf outside, which the weak Wolfe line search treats as a
failed decrease). The subgradient is analytic: G_sys(s) = S (s^2 M + s C + K)^-1 Q with M, C, K, Q, S
polynomial in the parameters (``gsys_terms``), so p dG/dp = S X^-1 Q' - S X^-1 (p dX/dp) X^-1 Q +
S' X^-1 Q, and the Clarke subgradient of the norm at an active peak (w, u, v) is
Re(u^H W_e(jw) p dG/dp(jw) v) (Apkarian & Noll 2006).
"""

from __future__ import annotations

import control
import numpy as np
import scipy.signal

from ..analysis import hinf_peaks
from ..uncertain import UncertainSystem
from .gsys import gsys_statespace, gsys_terms

__all__ = ["bandpass_weight", "check_grid", "shift_system", "auto_shift"]


def bandpass_weight(f_low_hz: float = 5.0, f_high_hz: float = 80.0) -> control.StateSpace:
    """Unit-gain second-order Butterworth band-pass W_e (paper §2.2.3, eq. 21).

    Parameters
    ----------
    f_low_hz, f_high_hz : float
        Pass band (Hz), 0 < f_low_hz < f_high_hz.

    Returns
    -------
    control.StateSpace
        SISO, order 2, gain 1 at the centre frequency sqrt(f_low f_high).

    Raises
    ------
    ValueError
        If the band is not ordered or not positive.

    References
    ----------
    Paper §2.2.3 (W_e); ``scipy.signal.butter(1, ..., "bandpass", analog=True)``.
    """
    if not (np.isfinite(f_low_hz) and np.isfinite(f_high_hz) and 0 < f_low_hz < f_high_hz):
        raise ValueError(f"bandpass_weight: need 0 < f_low_hz < f_high_hz, got "
                         f"{f_low_hz!r}, {f_high_hz!r}")
    b, a = scipy.signal.butter(1, [2 * np.pi * f_low_hz, 2 * np.pi * f_high_hz], "bandpass",
                               analog=True)
    return control.ss(control.tf(b, a))


class _Model:
    """G_sys(p) and p dG/dp at given frequencies from the polynomial terms of eq. (16)."""

    def __init__(self, names, values, basis_params, n_modes):
        self.terms = gsys_terms(basis_params, n_modes)
        self.names = names
        self.base = dict(self.terms.nominal)
        self.base.update(values)
        self.n_modes = n_modes
        self.basis_params = basis_params

    def values(self, p):
        v = dict(self.base)
        v.update(zip(self.names, p, strict=True))
        return v

    def statespace(self, p):
        return gsys_statespace(self.values(p), self.n_modes, basis_params=self.basis_params)

    def _matrices(self, v):
        """Each of M, C, K, Q, S and its log-derivatives p_n d/dp_n (count of n times the term)."""
        out = {}
        for key in "MCKQS":
            terms = getattr(self.terms, key)
            shape = terms[0][1].shape
            total = np.zeros(shape)
            deriv = np.zeros((len(self.names),) + shape)
            for mono, X in terms:
                c = np.prod([v[n] for n in mono]) if mono else 1.0
                total += c * X
                for i, n in enumerate(self.names):
                    k = mono.count(n)
                    if k:
                        deriv[i] += k * c * X
            out[key] = (total, deriv)
        return out

    def log_gradient(self, p, omega, shift=0.0):
        """p_n dG/dp_n (shift + j omega) for every calibrated n: shape (n_par, n_freq, 1, 2)."""
        mats = self._matrices(self.values(p))
        (M, dM), (C, dC), (K, dK), (Q, dQ), (S, dS) = (mats[k] for k in "MCKQS")
        out = np.empty((len(self.names), len(omega), 1, Q.shape[1]), complex)
        for f, w in enumerate(omega):
            s = shift + 1j * w
            X = s * s * M + s * C + K
            XiQ = np.linalg.solve(X, Q)
            SXi = np.linalg.solve(X.T, S.T).T
            for i in range(len(self.names)):
                dX = s * s * dM[i] + s * dC[i] + dK[i]
                out[i, f] = dS[i] @ XiQ - SXi @ dX @ XiQ + SXi @ dQ[i]
        return out


def _weighted_error(We, Gs, Gk):
    return We * (Gs - Gk)


def check_grid(systems, *, f_min_hz: float = 1.0, f_max_hz: float = 1000.0, n_log: int = 60,
               zeta_max: float = 0.05,
               offsets=(-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0)) -> np.ndarray:
    """Frequencies (rad/s) for the worst-case check: a log grid plus points at every lightly
    damped pole of the systems (w_n (1 + zeta k), k in offsets), where a gridded peak would be wrong.

    Parameters
    ----------
    systems : sequence of control.StateSpace
    f_min_hz, f_max_hz : float
        Range of the log grid and of the poles considered (Hz).
    n_log : int
        Log-spaced points.
    zeta_max : float
        Poles with damping ratio below this get their own points.
    offsets : sequence of float
        k of the points w_n (1 + zeta k) at each such pole.

    Returns
    -------
    ndarray, sorted, rad/s
    """
    w = [np.logspace(np.log10(2 * np.pi * f_min_hz), np.log10(2 * np.pi * f_max_hz), n_log)]
    for G in systems:
        lam = np.linalg.eigvals(np.asarray(G.A)) if G.nstates else np.zeros(0)
        for p in lam[lam.imag > 0]:
            wn, z = abs(p), -p.real / abs(p)
            if z < zeta_max and 2 * np.pi * f_min_hz <= wn <= 2 * np.pi * f_max_hz:
                w.append(wn * (1 + z * np.asarray(offsets, dtype=float)))
    return np.unique(np.concatenate(w))


def shift_system(G, sigma: float):
    """G(s + sigma): the system seen on the line Re s = sigma (A -> A - sigma I).

    For sigma > 0 every pole moves left by sigma, i.e. every mode gets the extra damping
    sigma / w_n; the H-infinity norm of G(s + sigma) is the exponentially weighted norm of the
    impulse response e^{-sigma t} g(t). For an UncertainSystem the shift applies to M, so that
    F_u(M(s + sigma), Delta) = F_u(M, Delta)(s + sigma) for a constant Delta; an LTI Delta(s) of
    norm <= 1 stays of norm <= 1 on that line (maximum modulus), so the shifted eps set is admissible.

    Parameters
    ----------
    G : control.StateSpace or UncertainSystem
        Continuous-time.
    sigma : float
        Shift (rad/s), >= 0.

    Returns
    -------
    Same type as G.

    Raises
    ------
    TypeError, ValueError
        For another type, or a negative or non-finite sigma.
    """
    if not (np.isscalar(sigma) and np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"shift_system: sigma must be a finite shift >= 0 (rad/s), got {sigma!r}")
    if isinstance(G, UncertainSystem):
        return UncertainSystem.from_lft(shift_system(G.M, sigma), G.blk,
                                        names=[b.name for b in G.blocks])
    if not isinstance(G, control.StateSpace):
        raise TypeError(f"shift_system: G must be a StateSpace or UncertainSystem, got "
                        f"{type(G).__name__}")
    if sigma == 0:
        return G
    A = np.asarray(G.A)
    return control.ss(A - sigma * np.eye(A.shape[0]), G.B, G.C, G.D)


def auto_shift(G: control.StateSpace, *, zeta_min: float = 0.01,
               band_hz: tuple = (5.0, 80.0)) -> float:
    """Shift sigma that gives the lowest mode of G in the band the damping ratio zeta_min.

    sigma = zeta_min |p_1| + Re p_1 for the pole p_1 of lowest frequency in band_hz whose damping
    is below zeta_min (0 if there is none). A mode at w_i gets the extra damping sigma / w_i on the
    shifted line (:func:`shift_system`), i.e. every mode gets a half-power half-width of at least
    sigma (rad/s); the lowest mode, the most lightly damped in absolute terms and the largest
    weighted peak, is the one whose eps band is wider than its resonance (docs/greybox.md, "Why the
    shifted line and the prior").

    Parameters
    ----------
    G : control.StateSpace
        Usually the nominal experimental model.
    zeta_min : float
        Damping ratio of the lowest mode on the shifted line, in (0, 1).
    band_hz : (float, float)
        Frequencies (Hz) whose modes count (default: the W_e pass band).

    Returns
    -------
    float
        sigma (rad/s).

    Raises
    ------
    ValueError
        For zeta_min outside (0, 1) or a band that is not ordered and positive.
    """
    if not (np.isscalar(zeta_min) and 0 < zeta_min < 1):
        raise ValueError(f"auto_shift: zeta_min must lie in (0, 1), got {zeta_min!r}")
    lo, hi = (float(b) for b in band_hz)
    if not 0 < lo < hi:
        raise ValueError(f"auto_shift: band_hz must be (low, high) with 0 < low < high, got {band_hz!r}")
    lam = np.linalg.eigvals(np.asarray(G.A)) if G.nstates else np.zeros(0)
    lam = lam[(lam.imag > 0) & (np.abs(lam) >= 2 * np.pi * lo) & (np.abs(lam) <= 2 * np.pi * hi)
              & (-lam.real < zeta_min * np.abs(lam))]
    if lam.size == 0:
        return 0.0
    p1 = lam[np.argmin(np.abs(lam))]
    return float(zeta_min * abs(p1) + p1.real)


def _objective(model, We, samples, x_nom_log, lo, hi, shift, prior):
    """fun(x, bound) -> (f, g) for bfgs: max over samples of ||W_e (G_sys(p) - G_k)(s + shift)||_inf
    plus the prior term sum_i w_i x_i^2 (x_i = log(p_i / p_i,nominal); prior = w, zeros for eq. 21).

    The samples are already shifted. The sample that was active last is evaluated first; once one
    norm reaches ``bound`` the line search only needs to know that f >= bound, so the remaining
    norms are skipped.
    """
    order = list(range(len(samples)))

    def fun(x, bound=np.inf):
        if np.any(x < lo) or np.any(x > hi):
            return np.inf, None
        p = np.exp(x_nom_log + x)
        penalty = float(prior @ (x * x))
        try:
            Gs = shift_system(model.statespace(p), shift)
        except ValueError:
            return np.inf, None
        best, best_k = None, None
        for k in order:
            try:
                pk = hinf_peaks(_weighted_error(We, Gs, samples[k]), active_tol=0.0)
            except ValueError:  # an unstable model (negative damping) is outside the domain
                return np.inf, None
            if best is None or pk.gamma > best.gamma:
                best, best_k = pk, k
            if best.gamma + penalty >= bound:
                return best.gamma + penalty, None
        order.remove(best_k)
        order.insert(0, best_k)
        w = float(best.frequencies_rad_s[0])
        if not np.isfinite(w):
            return best.gamma + penalty, 2 * prior * x
        dG = model.log_gradient(p, [w], shift)[:, 0]
        Wj = complex(np.asarray(We(1j * w)).ravel()[0])
        u, v = best.u[0], best.v[0]
        g = np.array([np.real(np.conj(u) @ (Wj * dG[i]) @ v) for i in range(x.size)])
        return best.gamma + penalty, g + 2 * prior * x

    return fun
