"""Tustin discretisation of an affine LPV controller that keeps the alpha-affine structure.

Paper eq. (24) replaces every integrator ``1/s`` of the LFT ``K(alpha) = (I/s) * M(alpha)``
(eq. 23) by the trapezoidal integrator ``T/2 (1 + z^-1)/(1 - z^-1)``, whose realisation is
``(I/z) * [[I, T I], [I, T/2 I]]``.  Closing that star product gives, for every frozen alpha,
exactly the Tustin (bilinear) transform of K(alpha) in the realisation whose state is the
integrator memory x:

    w      = (I - T/2 A(alpha))^-1 (x_k + T/2 B(alpha) y_k)     (integrator output)
    x_k+1  = x_k + T (A(alpha) w + B(alpha) y_k)
    u_k    = C(alpha) w + D(alpha) y_k

``scipy.signal.cont2discrete(..., method="bilinear")`` returns precisely this realisation, so the
state has the same meaning for every alpha.  The matrices ``Ad(alpha) = (I - T/2 A)^-1 (I + T/2 A)``
etc. are rational, not affine, in alpha: the exact eq. (24) controller would need a linear solve with
``I - T/2 A(alpha)`` at every sample.  The runtime controller stores ``Kd0 + alpha Kd1``, so this
module fits that affine form to the exact frozen-alpha Tustin matrices, and reports how much the
fit costs (``check_tustin``).

Two fits are offered:

- ``"lstsq"`` (default): least squares over Chebyshev nodes in [alpha_min, alpha_max] of every
  matrix entry; close to the minimax affine approximation on the interval.
- ``"linearised"``: first-order Taylor expansion about the interval centre (exact there, the error
  grows as (T/2 ||A1|| delta_alpha)^2 towards the ends).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete

from flexreshape.errors import ArgumentError, DimensionError
from flexreshape.runtime.lpv import AffineStateSpace

__all__ = ["TustinLPV", "TustinCheck", "tustin_frozen", "tustin_lpv", "check_tustin"]

_METHODS = ("lstsq", "linearised")


@dataclass(frozen=True)
class TustinLPV:
    """Result of ``tustin_lpv``.

    Attributes
    ----------
    discrete : AffineStateSpace
        Kd(alpha) = Kd0 + alpha Kd1, sample time ``dt``.
    continuous : AffineStateSpace
        The continuous controller K(alpha) that was discretised.
    dt : float
        Sample time in s.
    method : str
        ``"lstsq"`` or ``"linearised"``.
    alpha_range : tuple of float
        Interval of alpha on which the affine form was fitted.
    matrix_error : float
        Max over a dense alpha grid of ``||Sd_fit(alpha) - Sd_exact(alpha)||_2 / ||Sd_exact(alpha)||_2``
        with ``Sd = [[Ad, Bd], [Cd, Dd]]`` in the balanced scaling used for the fit.
    """

    discrete: AffineStateSpace
    continuous: AffineStateSpace
    dt: float
    method: str
    alpha_range: tuple[float, float]
    matrix_error: float

    @property
    def K0(self):
        """Kd0 as a discrete ``control.StateSpace``."""
        return self.discrete.parts()[0]

    @property
    def K1(self):
        """Kd1 as a discrete ``control.StateSpace``."""
        return self.discrete.parts()[1]


@dataclass(frozen=True)
class TustinCheck:
    """Frequency-response agreement of the discrete LPV controller with the continuous one.

    Relative errors are ``sigma_max(Kd(e^{j w T}) - K(j w)) / sigma_max(K(j w))`` per frequency and
    frozen alpha.

    Attributes
    ----------
    max_rel_error : float
        Discrete affine controller against the continuous controller, max over alpha and frequency.
    worst_alpha, worst_frequency_hz : float
        Where ``max_rel_error`` occurs.
    max_rel_error_exact : float
        Exact frozen-alpha Tustin against the continuous controller: the part of the error that is
        Tustin's own frequency warping, ``w_c = (2/T) tan(w T / 2)``, not the affine fit.
    max_rel_error_fit : float
        Discrete affine controller against the exact frozen-alpha Tustin: the cost of keeping the
        alpha-affine structure.
    max_spectral_radius : float
        Max over the alpha grid of the spectral radius of Ad(alpha) (< 1: stable for every frozen alpha).
    alphas : ndarray
        The alpha grid.
    frequencies_hz : ndarray
        The frequency grid.
    rel_error : ndarray, shape (n_alpha, n_freq)
        Discrete affine against continuous, per alpha and frequency.
    """

    max_rel_error: float
    worst_alpha: float
    worst_frequency_hz: float
    max_rel_error_exact: float
    max_rel_error_fit: float
    max_spectral_radius: float
    alphas: np.ndarray
    frequencies_hz: np.ndarray
    rel_error: np.ndarray


def _as_continuous(controller, K1) -> AffineStateSpace:
    if isinstance(controller, AffineStateSpace):
        if K1 is not None:
            raise ArgumentError("K1 must be None when the controller is given as an AffineStateSpace")
        if controller.is_discrete:
            raise ArgumentError(f"controller must be continuous-time, got dt={controller.dt}")
        return controller
    if K1 is None and hasattr(controller, "K0") and hasattr(controller, "K1"):
        # A synthesis result (flexreshape.synthesis.LPVStateSpace) or anything holding K0, K1.
        return AffineStateSpace.from_statespace(controller.K0, controller.K1, discrete=False)
    if K1 is None:
        raise ArgumentError("K1 is required when K0 is a control.StateSpace")
    return AffineStateSpace.from_statespace(controller, K1, discrete=False)


def _check_dt(dt) -> float:
    try:
        T = float(dt)
    except (TypeError, ValueError):
        raise TypeError(f"dt must be a sample time in s (float), got {type(dt).__name__}") from None
    if not np.isfinite(T) or T <= 0:
        raise ArgumentError(f"dt must be a positive finite sample time in s, got {dt!r}")
    return T


def _check_range(alpha_range) -> tuple[float, float]:
    lo, hi = (float(v) for v in alpha_range)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ArgumentError(f"alpha_range must be a finite interval (lo, hi) with lo < hi, got {alpha_range!r}")
    return lo, hi


def _exact_matrices(K: AffineStateSpace, alpha: float, T: float) -> np.ndarray:
    """Stacked exact Tustin matrix ``[[Ad, Bd], [Cd, Dd]]`` of K(alpha)."""
    a = float(alpha)
    Ad, Bd, Cd, Dd, _ = cont2discrete(
        (K.A0 + a * K.A1, K.B0 + a * K.B1, K.C0 + a * K.C1, K.D0 + a * K.D1), T, method="bilinear"
    )
    return np.block([[Ad, Bd], [Cd, Dd]])


def tustin_frozen(K0, K1=None, alpha: float = 0.0, dt: float = 5e-4) -> AffineStateSpace:
    """Exact Tustin transform of the frozen controller K(alpha) (paper eq. 24 at one alpha).

    Parameters
    ----------
    K0, K1 : control.StateSpace (continuous), or an ``AffineStateSpace`` as K0 with K1=None
        The continuous affine controller K(alpha) = K0 + alpha K1 (eq. 23).
    alpha : float
        Frozen scheduling parameter.
    dt : float
        Sample time T in s (paper: 0.5 ms).

    Returns
    -------
    AffineStateSpace
        Discrete system with ``A1 = B1 = C1 = D1 = 0`` (alpha is frozen), in the realisation of
        ``scipy.signal.cont2discrete(method="bilinear")`` whose state is the integrator memory.

    Raises
    ------
    TypeError
        If K0/K1 are not StateSpace or dt is not a number.
    ArgumentError
        On a discrete controller, non-finite matrices or alpha, or a non-positive dt.
    DimensionError
        If K0 and K1 differ in dimensions.

    References
    ----------
    Paper eq. (24); Franklin, Powell, Workman, *Digital Control of Dynamic Systems*, 3rd ed., §6.3.
    """
    K = _as_continuous(K0, K1)
    T = _check_dt(dt)
    if not np.isfinite(float(alpha)):
        raise ArgumentError(f"alpha must be finite, got {alpha!r}")
    n = K.nstates
    S = _exact_matrices(K, alpha, T)
    Z = np.zeros_like(S)
    return AffineStateSpace(S[:n, :n], Z[:n, :n], S[:n, n:], Z[:n, n:], S[n:, :n], Z[n:, :n], S[n:, n:], Z[n:, n:], dt=T)


def _linearised(K: AffineStateSpace, alpha_c: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact value and alpha-derivative of the Tustin matrices at ``alpha_c`` (closed form).

    With h = T/2 and M = (I - h A)^-1, dM/dalpha = h M A1 M, and
    Ad = M (I + h A), Bd = T M B, Cd = C M, Dd = D + h C M B.
    """
    h = T / 2
    n = K.nstates
    A = K.A0 + alpha_c * K.A1
    B = K.B0 + alpha_c * K.B1
    C = K.C0 + alpha_c * K.C1
    D = K.D0 + alpha_c * K.D1
    M = np.linalg.inv(np.eye(n) - h * A)
    dM = h * M @ K.A1 @ M
    Ad = M @ (np.eye(n) + h * A)
    dAd = dM @ (np.eye(n) + h * A) + h * M @ K.A1
    Bd = T * M @ B
    dBd = T * (dM @ B + M @ K.B1)
    Cd = C @ M
    dCd = K.C1 @ M + C @ dM
    Dd = D + h * C @ M @ B
    dDd = K.D1 + h * (K.C1 @ M @ B + C @ dM @ B + C @ M @ K.B1)
    value = np.block([[Ad, Bd], [Cd, Dd]])
    slope = np.block([[dAd, dBd], [dCd, dDd]])
    return value, slope


def _row_col_scales(S_stack: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Scales that make the B, C, D blocks comparable with A (unit-free fit error)."""
    p = S_stack.shape[1] - n
    m = S_stack.shape[2] - n
    peak = np.max(np.abs(S_stack), axis=0)
    a_ref = max(np.max(peak[:n, :n]), 1e-300) if n else 1.0
    row = np.ones(n + p)
    col = np.ones(n + m)
    if p:
        row[n:] = a_ref / np.maximum(np.max(peak[n:, :], axis=1), 1e-300)
    if m:
        col[n:] = a_ref / np.maximum(np.max(peak[:, n:], axis=0), 1e-300)
    return row, col


def tustin_lpv(
    K0,
    K1=None,
    dt: float = 5e-4,
    *,
    method: str = "lstsq",
    alpha_range: tuple[float, float] = (-1.0, 1.0),
    n_alpha: int = 17,
) -> TustinLPV:
    """Tustin discretisation of an affine LPV controller into an affine discrete one.

    The exact Tustin transform of K(alpha) (eq. 24) is computed with
    ``scipy.signal.cont2discrete(method="bilinear")`` for frozen alpha; it is rational in alpha, and is
    replaced by the affine ``Kd0 + alpha Kd1`` that the real-time controller stores.

    Parameters
    ----------
    K0, K1 : control.StateSpace (continuous); or, as K0 with K1=None, an ``AffineStateSpace`` or an
        object with continuous ``K0``, ``K1`` attributes (``flexreshape.synthesis.LPVStateSpace``)
        The continuous controller K(alpha) = K0 + alpha K1 on the matrices (paper eq. 23), with
        the sign convention u = K y of ``control.hinfsyn`` and ``hinfstruct``.
    dt : float
        Sample time T in s (paper: 0.5 ms, the 2 kHz sensor rate).
    method : {"lstsq", "linearised"}
        ``"lstsq"``: least-squares affine fit of the exact matrices at ``n_alpha`` Chebyshev nodes of
        ``alpha_range``; ``"linearised"``: first-order expansion at the centre of ``alpha_range``.
    alpha_range : (float, float)
        Scheduling interval (paper: |alpha| <= 1).
    n_alpha : int
        Number of Chebyshev nodes for ``"lstsq"`` (>= 2).

    Returns
    -------
    TustinLPV
        With ``discrete`` (the affine Kd), ``continuous``, and ``matrix_error`` (max relative error of
        the fitted stacked matrix against the exact one on a dense alpha grid).

    Raises
    ------
    TypeError
        If K0/K1 are not StateSpace or dt is not a number.
    DimensionError
        If K0 and K1 differ in dimensions.
    ArgumentError
        On a discrete controller, non-finite matrices, bad dt, method, alpha_range or n_alpha,
        or if ``I - T/2 A(alpha)`` is singular in the range.

    References
    ----------
    Paper eqs. (23)-(24); Apkarian, Gahinet, Becker, "Self-scheduled H-inf control of linear
    parameter-varying systems", Automatica 31 (1995) (discretisation of LPV controllers).
    """
    K = _as_continuous(K0, K1)
    T = _check_dt(dt)
    if method not in _METHODS:
        raise ArgumentError(f"method must be one of {_METHODS}, got {method!r}")
    lo, hi = _check_range(alpha_range)
    if not isinstance(n_alpha, (int, np.integer)) or n_alpha < 2:
        raise ArgumentError(f"n_alpha must be an integer >= 2, got {n_alpha!r}")
    n = K.nstates
    centre, half = (lo + hi) / 2, (hi - lo) / 2

    # I - T/2 A(alpha) must stay invertible: a controller pole at s = 2/T has no Tustin image.
    dense = np.linspace(lo, hi, 201)
    for a in dense:
        lam = np.linalg.eigvals(K.A0 + a * K.A1) if n else np.array([])
        if np.any(np.abs(1 - T / 2 * lam) < 1e-12):
            raise ArgumentError(f"I - T/2 A(alpha) is singular at alpha={a:.4g} (a pole at s = 2/T)")

    if method == "lstsq":
        nodes = centre + half * np.cos(np.pi * (np.arange(n_alpha) + 0.5) / n_alpha)
        S_nodes = np.stack([_exact_matrices(K, a, T) for a in nodes])
        # Fit S(alpha) = S0 + (alpha - centre) Sc entrywise, then shift back to S0 + alpha S1.
        V = np.column_stack([np.ones(n_alpha), nodes - centre])
        coef, *_ = np.linalg.lstsq(V, S_nodes.reshape(n_alpha, -1), rcond=None)
        Sc0 = coef[0].reshape(S_nodes.shape[1:])
        S1 = coef[1].reshape(S_nodes.shape[1:])
    else:
        Sc0, S1 = _linearised(K, centre, T)
    S0 = Sc0 - centre * S1

    S_dense = np.stack([_exact_matrices(K, a, T) for a in dense])
    row, col = _row_col_scales(S_dense, n)
    err = 0.0
    for a, S_ex in zip(dense, S_dense, strict=True):
        diff = (S0 + a * S1 - S_ex) * row[:, None] * col[None, :]
        ref = S_ex * row[:, None] * col[None, :]
        err = max(err, np.linalg.norm(diff, 2) / max(np.linalg.norm(ref, 2), 1e-300))

    disc = AffineStateSpace(
        S0[:n, :n], S1[:n, :n], S0[:n, n:], S1[:n, n:], S0[n:, :n], S1[n:, :n], S0[n:, n:], S1[n:, n:], dt=T
    )
    return TustinLPV(discrete=disc, continuous=K, dt=T, method=method, alpha_range=(lo, hi), matrix_error=float(err))


def _frequency_grid(pole_sets, f_max_hz: float, n_freq: int) -> np.ndarray:
    """Log grid up to f_max_hz, densified around every lightly damped pole in ``pole_sets``."""
    f_min = f_max_hz * 1e-3
    grid = [np.geomspace(f_min, f_max_hz, n_freq)]
    for lam in pole_sets:
        for p in np.atleast_1d(lam):
            wn = abs(p)
            if wn == 0 or p.imag <= 0:
                continue
            zeta = max(-p.real / wn, 1e-6)
            fn = wn / (2 * np.pi)
            if f_min < fn < f_max_hz:
                # Half-power band is fn (1 +- zeta): put points across +-10 bandwidths.
                grid.append(fn * (1 + zeta * np.linspace(-10, 10, 41)))
    f = np.unique(np.concatenate(grid))
    return f[(f > 0) & (f <= f_max_hz)]


def _controller_poles(K: AffineStateSpace, alphas) -> list[np.ndarray]:
    return [np.linalg.eigvals(K.A0 + a * K.A1) if K.nstates else np.array([]) for a in alphas]


def _rel_error(Ka: np.ndarray, Kb: np.ndarray) -> np.ndarray:
    num = np.linalg.norm(Ka - Kb, ord=2, axis=(1, 2))
    den = np.linalg.norm(Kb, ord=2, axis=(1, 2))
    return num / np.maximum(den, np.finfo(float).tiny)


def check_tustin(
    continuous,
    discrete,
    *,
    f_max_hz: float = 200.0,
    alphas=None,
    n_freq: int = 400,
) -> TustinCheck:
    """Frequency-response check of a discrete affine LPV controller against the continuous one.

    For each frozen alpha, compares ``Kd(alpha)(e^{j w T})`` with ``K(alpha)(j w)`` up to ``f_max_hz``
    on a log grid densified around every lightly damped controller pole, and splits the error into
    Tustin's own frequency warping (exact frozen Tustin vs continuous) and the cost of the affine fit
    (affine vs exact frozen Tustin).

    Parameters
    ----------
    continuous : AffineStateSpace, tuple (K0, K1) of continuous control.StateSpace, or an object
        with ``K0``, ``K1`` attributes (``flexreshape.synthesis.LPVStateSpace``)
        The continuous controller (eq. 23).
    discrete : AffineStateSpace, TustinLPV, or tuple (Kd0, Kd1) of discrete control.StateSpace
        The discrete controller (eq. 24 in affine form).
    f_max_hz : float
        Upper end of the check band in Hz (default 200 Hz); must be below the Nyquist frequency.
    alphas : array_like or None
        Frozen alpha values; default 9 points over [-1, 1].
    n_freq : int
        Points of the log grid (before densification).

    Returns
    -------
    TustinCheck

    Raises
    ------
    DimensionError
        If the two controllers differ in dimensions.
    ArgumentError
        On a wrong time domain, f_max_hz outside (0, Nyquist), or a bad alpha grid.

    References
    ----------
    Paper eq. (24) and §4.2; Franklin, Powell, Workman, *Digital Control of Dynamic Systems*,
    §6.3.2 (frequency warping of the bilinear transform).
    """
    Kc = AffineStateSpace.coerce(continuous, discrete=False, name="continuous")
    if isinstance(discrete, TustinLPV):
        discrete = discrete.discrete
    Kd = AffineStateSpace.coerce(discrete, discrete=True, name="discrete")
    if (Kc.nstates, Kc.ninputs, Kc.noutputs) != (Kd.nstates, Kd.ninputs, Kd.noutputs):
        raise DimensionError(
            f"discrete must have the dimensions of continuous "
            f"{(Kc.nstates, Kc.ninputs, Kc.noutputs)}, got {(Kd.nstates, Kd.ninputs, Kd.noutputs)}"
        )
    T = Kd.dt
    f_nyq = 0.5 / T
    if not (0 < float(f_max_hz) < f_nyq):
        raise ArgumentError(f"f_max_hz must be in (0, {f_nyq:g}) Hz (Nyquist), got {f_max_hz!r}")
    alphas = np.linspace(-1.0, 1.0, 9) if alphas is None else np.atleast_1d(np.asarray(alphas, dtype=float))
    if alphas.ndim != 1 or alphas.size == 0 or not np.all(np.isfinite(alphas)):
        raise ArgumentError(f"alphas must be a non-empty finite 1-D array, got {alphas!r}")

    f = _frequency_grid(_controller_poles(Kc, alphas), float(f_max_hz), int(n_freq))
    w = 2 * np.pi * f
    rel = np.empty((alphas.size, f.size))
    rel_exact = np.empty_like(rel)
    rel_fit = np.empty_like(rel)
    rho = 0.0
    for i, a in enumerate(alphas):
        Hc = Kc.frequency_response(w, a)
        Hd = Kd.frequency_response(w, a)
        He = tustin_frozen(Kc, alpha=a, dt=T).frequency_response(w, 0.0)
        rel[i] = _rel_error(Hd, Hc)
        rel_exact[i] = _rel_error(He, Hc)
        rel_fit[i] = _rel_error(Hd, He)
        if Kd.nstates:
            rho = max(rho, float(np.max(np.abs(np.linalg.eigvals(Kd.A0 + a * Kd.A1)))))
    i, j = np.unravel_index(np.argmax(rel), rel.shape)
    return TustinCheck(
        max_rel_error=float(rel[i, j]),
        worst_alpha=float(alphas[i]),
        worst_frequency_hz=float(f[j]),
        max_rel_error_exact=float(np.max(rel_exact)),
        max_rel_error_fit=float(np.max(rel_fit)),
        max_spectral_radius=rho,
        alphas=alphas,
        frequencies_hz=f,
        rel_error=rel,
    )
