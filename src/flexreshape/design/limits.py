"""Limits of performance (paper §3.2): Bode's sensitivity integral and algebraic bounds on |S|.

- :func:`bode_sensitivity_integral` evaluates ``int_0^inf log|S(j w)| dw`` (eqs. 28-29) by adaptive
  quadrature with breakpoints at every lightly damped pole, plus an asymptotic tail, and sets it
  beside the closed form ``pi sum Re(p_i) - (pi/2) lim_{s->inf} s L(s)`` (Freudenberg & Looze 1985).
- :func:`sensitivity_bounds` gives the tracking bounds (eq. 33) and the effort bound (eq. 35) on
  ``|S|`` implied by a closed-loop level ``gamma``, and warns with
  :class:`RequirementConflictWarning` where the lower bound exceeds the upper one.
- :func:`performance_limit` is the exact frequency-by-frequency limit: at each ``w`` the smallest
  ``sigma_max(F_l(P(jw), K))`` over every complex ``K`` (Parrott's theorem), so its maximum over
  ``w`` is a lower bound on the closed-loop H-infinity norm of *any* LTI controller, structured
  or full-order, causal or not. Eqs. (33) and (35) bound ``|S|`` channel by channel; this bound
  takes the whole weighted closed loop at once (tracking of both actuator columns with one scalar
  ``S``, effort and sensor noise together).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import numpy as np
from scipy import integrate, optimize

from ..errors import ArgumentError, DimensionError, NotStableError, RequirementConflictWarning
from .reference import _check_statespace
from .weights import DesignWeights

__all__ = [
    "BodeIntegral",
    "RequirementConflictWarning",
    "SensitivityBounds",
    "LimitSweep",
    "PerformanceLimit",
    "bode_sensitivity_integral",
    "limit_sweep",
    "loop_sensitivity",
    "performance_limit",
    "sensitivity_bounds",
]


@dataclass(frozen=True)
class BodeIntegral:
    """Result of :func:`bode_sensitivity_integral`.

    Attributes
    ----------
    value : float
        ``int_0^inf log|S(j w)| dw`` by quadrature (rad/s; natural log).
    expected : float
        ``pi sum Re(p_i) - (pi/2) lim s L(s)`` over the open-loop right-half-plane poles ``p_i``.
    error_estimate : float
        Sum of the quadrature error estimates and of the tail's next-order term.
    rhp_poles : ndarray
        Open-loop poles with ``Re p > 0``.
    relative_degree : int
        Relative degree of ``L``.
    """

    value: float
    expected: float
    error_estimate: float
    rhp_poles: np.ndarray
    relative_degree: int


def loop_sensitivity(G_yu, K) -> tuple[control.StateSpace, control.StateSpace]:
    """Loop gain ``L = G_yu K`` and sensitivity ``S = (1 + L)^-1`` of the scalar loop (§3.2).

    Parameters
    ----------
    G_yu : control.StateSpace
        ``1 x n_u`` plant.
    K : control.StateSpace
        ``n_u x 1`` controller with ``u = -K y`` (the paper's ``u_k = K y_k``, ``y_k = -y``).

    Returns
    -------
    (L, S) : control.StateSpace

    Raises
    ------
    TypeError
        Wrong types.
    DimensionError
        Sizes that do not make a scalar loop.
    """
    G = _check_statespace(G_yu, "G_yu", allow_static=True)
    K = _check_statespace(K, "K", allow_static=True)
    if G.noutputs != 1 or K.ninputs != 1 or K.noutputs != G.ninputs:
        raise DimensionError(f"needs G_yu 1 x n_u and K n_u x 1, got G_yu "
                         f"{G.noutputs}x{G.ninputs} and K {K.noutputs}x{K.ninputs}")
    L = G * K
    S = control.feedback(control.ss([], [], [], [[1.0]]), L)
    return L, S


def _markov(L: control.StateSpace, k: int) -> float:
    """k-th Markov parameter ``C A^(k-1) B`` (k >= 1) of a SISO system."""
    v = L.B
    for _ in range(k - 1):
        v = L.A @ v
    return float((L.C @ v)[0, 0])


def bode_sensitivity_integral(L, *, rtol: float = 1e-8) -> BodeIntegral:
    """Bode's sensitivity integral ``int_0^inf log|S(j w)| dw`` of a stable scalar loop (eqs. 28-29).

    Parameters
    ----------
    L : control.StateSpace or TransferFunction
        Strictly proper SISO loop gain; the closed loop ``S = 1/(1 + L)`` must be stable.
    rtol : float
        Relative tolerance of each quadrature segment.

    Returns
    -------
    BodeIntegral
        ``value`` from quadrature and ``expected`` from the closed form.

    Raises
    ------
    TypeError
        ``L`` not an LTI system.
    DimensionError
        ``L`` not SISO.
    ArgumentError
        ``L`` not strictly proper (the integral diverges) or with a (nearly) defective ``A``.
    NotStableError
        An unstable closed loop.

    Notes
    -----
    The integrand is evaluated in pole-residue form. Quadrature runs on ``[0, w_max]`` split at every
    pole and zero frequency (and a few half-power widths around lightly damped ones); beyond
    ``w_max = 1e3 max|p|``, ``log|S| = -Re L + Re(L^2)/2 + ... = (m2 - m1^2/2)/w^2 + O(w^-3)`` with
    the Markov parameters ``m_k = C A^(k-1) B``, integrated in closed form.

    References
    ----------
    Paper eqs. (28)-(29); H. W. Bode, *Network Analysis and Feedback Amplifier Design* (1945);
    J. S. Freudenberg and D. P. Looze, IEEE TAC 30 (1985) 555-565; S. Skogestad and
    I. Postlethwaite, *Multivariable Feedback Control*, 2nd ed., Thm. 5.3.
    """
    L = _check_statespace(L, "L", allow_static=True)
    if (L.ninputs, L.noutputs) != (1, 1):
        raise DimensionError(f"L must be SISO, got {L.noutputs}x{L.ninputs}")
    if L.D[0, 0] != 0.0 or L.nstates == 0:
        raise ArgumentError("L must be strictly proper (D = 0, at least one state); the "
                         "integral diverges otherwise")
    cl_poles = np.linalg.eigvals(L.A - L.B @ L.C)
    if np.max(cl_poles.real) >= 0:
        raise NotStableError(f"the closed loop 1/(1 + L) is unstable (pole with Re = "
                         f"{np.max(cl_poles.real):.3g}); the integral theorem needs a stable loop")
    lam, V = np.linalg.eig(L.A)
    if np.linalg.cond(V) > 1e12:
        raise ArgumentError("L.A is (nearly) defective; give a realisation with distinct poles")
    res = (L.C @ V).ravel() * np.linalg.solve(V, L.B).ravel()

    def Lj(w):
        return np.sum(res / (1j * w - lam))

    def f(w):
        return -np.log(abs(1.0 + Lj(w)))

    m1 = _markov(L, 1)
    scale = max(np.max(np.abs(lam)), np.max(np.abs(cl_poles)), 1e-12)
    size = np.linalg.norm(L.C) * np.linalg.norm(L.B)
    rel = 1
    while rel < L.nstates and abs(_markov(L, rel)) <= 1e-10 * size * scale ** (rel - 1):
        rel += 1
    m2 = _markov(L, 2)
    w_max = 1e3 * scale
    pts = [0.0, w_max]
    for p in np.concatenate([lam, cl_poles]):
        c, d = abs(p.imag), abs(p.real)
        for k in (0.0, 1.0, 5.0, 25.0):
            for sgn in (-1, 1):
                q = c + sgn * k * d
                if 0 < q < w_max:
                    pts.append(q)
        if 0 < abs(p) < w_max:
            pts.append(abs(p))
    pts = np.unique(np.asarray(pts))
    total, err = 0.0, 0.0
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        if b - a <= 1e-14 * b:
            continue
        v, e = integrate.quad(f, a, b, epsabs=0.0, epsrel=rtol, limit=200)
        total += v
        err += e
    tail = (m2 - 0.5 * m1**2) / w_max
    total += tail
    err += abs(tail) * scale / w_max
    rhp = lam[lam.real > 0]
    expected = float(np.pi * np.sum(rhp.real) - 0.5 * np.pi * m1)
    return BodeIntegral(float(total), expected, float(err), rhp, int(rel))


@dataclass(frozen=True)
class SensitivityBounds:
    """Algebraic bounds on ``|S(j w)|`` (eqs. 31-35) for one frozen alpha.

    Attributes
    ----------
    omega_rad_s : ndarray
    lower : ndarray
        ``max(0, (sigma(H) - gamma_t) / sigma(G_yu))``, eq. (33) left.
    upper_tracking : ndarray
        ``(sigma(H) + gamma_t) / sigma(G_yu)``, eq. (33) right.
    upper_effort : ndarray
        ``gamma / (sigma(W_u) sigma(W_r))``, eq. (35).
    upper : ndarray
        ``min(upper_tracking, upper_effort)``.
    conflict : ndarray of bool
        Frequencies where ``lower > upper``.
    gamma : float
    """

    omega_rad_s: np.ndarray
    lower: np.ndarray
    upper_tracking: np.ndarray
    upper_effort: np.ndarray
    upper: np.ndarray
    conflict: np.ndarray
    gamma: float

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.omega_rad_s / (2 * np.pi)


def _sigma_max(sys, omega):
    resp = np.asarray(sys(1j * omega)).reshape(sys.noutputs, sys.ninputs, omega.size)
    return np.linalg.norm(np.moveaxis(resp, -1, 0), 2, axis=(1, 2))


def sensitivity_bounds(G_yu, H, weights: DesignWeights, omega_rad_s, *, gamma: float = 1.0,
                       warn: bool = True) -> SensitivityBounds:
    """Bounds on ``|S|`` implied by a closed-loop level ``gamma`` (paper eqs. 30-35, Fig. 13).

    Parameters
    ----------
    G_yu : control.StateSpace
        Nominal plant, ``1 x n_u`` (S scalar).
    H : control.StateSpace
        Frozen reference model ``H(alpha)``, ``1 x n_u``.
    weights : DesignWeights
    omega_rad_s : array_like
        Frequencies, rad/s (positive).
    gamma : float
        Closed-loop H-infinity level (the synthesis result or the target 1).
    warn : bool
        Emit :class:`RequirementConflictWarning` when the bounds conflict somewhere.

    Returns
    -------
    SensitivityBounds

    Raises
    ------
    TypeError
        Wrong types.
    DimensionError
        ``G_yu`` not 1 x n_u or ``H`` of another size.
    ArgumentError
        Non-positive or non-finite frequencies or ``gamma``.

    Warns
    -----
    RequirementConflictWarning
        Where ``lower > min(upper_tracking, upper_effort)``: no controller reaches ``gamma``.

    References
    ----------
    Paper §3.2 item 2, eqs. (30)-(35).
    """
    G = _check_statespace(G_yu, "G_yu", allow_static=True)
    Hs = _check_statespace(H, "H", allow_static=True)
    if not isinstance(weights, DesignWeights):
        raise TypeError(f"weights must be a DesignWeights, got {type(weights).__name__}")
    if G.noutputs != 1 or (Hs.noutputs, Hs.ninputs) != (G.noutputs, G.ninputs):
        raise DimensionError(f"G_yu must be 1 x n_u and H of the same size, got G_yu "
                         f"{G.noutputs}x{G.ninputs}, H {Hs.noutputs}x{Hs.ninputs}")
    omega = np.asarray(omega_rad_s, dtype=float).ravel()
    if omega.size == 0 or not np.all(np.isfinite(omega)) or np.any(omega <= 0):
        raise ArgumentError("omega_rad_s must be positive and finite")
    if isinstance(gamma, bool) or not np.isfinite(gamma) or gamma <= 0:
        raise ArgumentError(f"gamma must be positive and finite, got {gamma!r}")
    sG, sH = _sigma_max(G, omega), _sigma_max(Hs, omega)
    sWp, sWr, sWu = (_sigma_max(getattr(weights, n), omega) for n in ("W_p", "W_r", "W_u"))
    gam_t = gamma / (sWp * sWr)
    lower = np.maximum(0.0, (sH - gam_t) / sG)
    up_t = (sH + gam_t) / sG
    up_e = gamma / (sWu * sWr)
    upper = np.minimum(up_t, up_e)
    conflict = lower > upper
    if warn and np.any(conflict):
        f = omega[conflict] / (2 * np.pi)
        warnings.warn(
            f"sensitivity_bounds: the tracking lower bound on |S| (eq. 33) exceeds the upper bound "
            f"(eqs. 33/35) at {conflict.sum()} of {omega.size} frequencies between {f.min():.4g} and "
            f"{f.max():.4g} Hz (worst ratio {np.max(lower[conflict] / upper[conflict]):.3g}); no "
            f"controller reaches gamma = {gamma:g}: relax W_p, W_u or H there",
            RequirementConflictWarning, stacklevel=2)
    return SensitivityBounds(omega, lower, up_t, up_e, upper, conflict, float(gamma))


@dataclass(frozen=True)
class PerformanceLimit:
    """Result of :func:`performance_limit`.

    Attributes
    ----------
    omega_rad_s : ndarray
        The frequencies evaluated (rad/s).
    bound : ndarray
        ``min_K sigma_max(F_l(P(j w), K))`` at each frequency.
    peak : float
        The largest bound found (grid maximum refined by a bounded scalar search): no LTI
        controller reaches a closed-loop H-infinity norm below it.
    peak_omega_rad_s : float
    """

    omega_rad_s: np.ndarray
    bound: np.ndarray
    peak: float
    peak_omega_rad_s: float

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.omega_rad_s / (2 * np.pi)

    @property
    def peak_frequency_hz(self) -> float:
        return self.peak_omega_rad_s / (2 * np.pi)


def _complement(M, rows: bool, rtol: float = 1e-10):
    """Orthonormal basis of the orthogonal complement of the column space of ``M`` (``rows``:
    of its row space), by SVD with a relative rank tolerance."""
    U, sv, Vh = np.linalg.svd(M)
    r = int(np.sum(sv > rtol * sv[0])) if sv.size and sv[0] > 0 else 0
    return Vh[r:].conj().T if rows else U[:, r:]


def _parrott(F, nmeas, ncon):
    """``min_Q sigma_max(P11 + P12 Q P21)`` for one complex frequency response ``F``."""
    P11 = F[:-nmeas, :-ncon]
    U2 = _complement(F[:-nmeas, -ncon:], rows=False)
    V2 = _complement(F[-nmeas:, :-ncon], rows=True)
    a = np.linalg.norm(U2.conj().T @ P11, 2) if U2.shape[1] else 0.0
    b = np.linalg.norm(P11 @ V2, 2) if V2.shape[1] else 0.0
    return float(max(a, b))


def performance_limit(plant, omega_rad_s=None, *, nmeas: int | None = None, ncon: int | None = None,
                      refine: bool = True) -> PerformanceLimit:
    """Frequency-wise limit of performance of a generalized plant: a lower bound on gamma.

    At each frequency the closed loop is ``F_l(P, K) = P11 + P12 Q P21`` with
    ``Q = K (I - P22 K)^-1``, and every complex ``Q`` comes from some ``K``. Parrott's theorem
    gives the smallest ``sigma_max`` over ``Q`` in closed form,
    ``max(||U2^H P11||, ||P11 V2||)`` with ``U2`` (``V2``) an orthonormal basis of the complement
    of the range of ``P12`` (row space of ``P21``). No LTI controller, of any order or structure,
    stabilising or not, reaches ``||F_l(P, K)||_inf`` below the largest value over ``w``; every
    frequency evaluated gives a valid bound, so a coarse grid only makes the bound less tight.

    Parameters
    ----------
    plant : GeneralizedPlant or control.StateSpace
        The frozen generalized plant (a GeneralizedPlant's nominal plant is used), partitioned as
        ``control.hinfsyn`` expects.
    omega_rad_s : array_like, optional
        Positive frequencies (rad/s); default
        :func:`~flexreshape.analysis.frequency_grid.analysis_grid` of the plant (dense around
        its lightly damped poles).
    nmeas, ncon : int
        Measurements and controls (the last outputs / inputs); taken from a GeneralizedPlant.
    refine : bool
        Refine the grid maximum by a bounded scalar search between its neighbours.

    Returns
    -------
    PerformanceLimit

    Raises
    ------
    TypeError
        ``plant`` of another type.
    DimensionError
        ``nmeas``/``ncon`` missing or not fitting the plant.
    ArgumentError
        A plant that is not continuous-time, non-positive or non-finite frequencies.

    References
    ----------
    S. Parrott, "On a quotient norm and the Sz.-Nagy-Foias lifting theorem", J. Funct. Anal. 30
    (1978) 311-328; K. Zhou, J. C. Doyle and K. Glover, Robust and Optimal Control (1996),
    Theorem 2.22 and §17.1 (the frequency-wise relaxation of the model-matching problem).
    """
    from .plant import GeneralizedPlant

    if isinstance(plant, GeneralizedPlant):
        nmeas = plant.nmeas if nmeas is None else nmeas
        ncon = plant.ncon if ncon is None else ncon
        plant = plant.nominal()
    if not isinstance(plant, control.StateSpace):
        raise TypeError(f"plant must be a GeneralizedPlant or control.StateSpace, "
                        f"got {type(plant).__name__}")
    if not control.isctime(plant):
        raise ArgumentError(f"plant must be continuous-time, got dt={plant.dt}")
    for name, v, top in (("nmeas", nmeas, plant.noutputs), ("ncon", ncon, plant.ninputs)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 0 < v < top:
            raise DimensionError(f"{name} must be an integer in 1..{top - 1} for this plant, got {v!r}")
    A, B, C, D = (np.asarray(getattr(plant, x), dtype=float) for x in "ABCD")
    if omega_rad_s is None:
        from flexreshape.analysis.frequency_grid import analysis_grid

        omega = analysis_grid(A)
        omega = omega[omega > 0]
    else:
        omega = np.asarray(omega_rad_s, dtype=float).ravel()
    if omega.size == 0 or not np.all(np.isfinite(omega)) or np.any(omega <= 0):
        raise ArgumentError("omega_rad_s must be positive and finite")
    omega = np.sort(omega)
    n = A.shape[0]
    eye = np.eye(n)

    def at(w):
        F = D + C @ np.linalg.solve(1j * w * eye - A, B) if n else D.astype(complex)
        return _parrott(F, nmeas, ncon)

    bound = np.array([at(w) for w in omega])
    k = int(np.argmax(bound))
    peak, w_peak = float(bound[k]), float(omega[k])
    if refine and omega.size > 2:
        lo, hi = omega[max(k - 1, 0)], omega[min(k + 1, omega.size - 1)]
        res = optimize.minimize_scalar(lambda w: -at(w), bounds=(lo, hi), method="bounded",
                                       options={"xatol": 1e-9 * hi})
        if -res.fun > peak:
            peak, w_peak = float(-res.fun), float(res.x)
    return PerformanceLimit(omega, bound, peak, w_peak)


@dataclass(frozen=True)
class LimitSweep:
    """Result of :func:`limit_sweep`: per frozen alpha, the limit of performance and, given a
    controller, the nominal closed-loop norm it achieves.

    Attributes
    ----------
    alphas : ndarray
    limit : ndarray
        :func:`performance_limit` peak per alpha (no LTI controller gets below it).
    limit_frequency_hz : ndarray
    achieved : ndarray or None
        ``||M(alpha)||_inf`` of the nominal closed loop (``inf`` where it is unstable).
    achieved_frequency_hz : ndarray or None
    """

    alphas: np.ndarray
    limit: np.ndarray
    limit_frequency_hz: np.ndarray
    achieved: np.ndarray | None
    achieved_frequency_hz: np.ndarray | None


def limit_sweep(G_exp, reference, weights: DesignWeights, alphas, controller=None, *,
                warn: bool = True, executor=None) -> LimitSweep:
    """:func:`performance_limit` over frozen alphas, with the achieved nominal norm beside it.

    The design enforces its constraints at a grid of alphas (paper §3.1); this sweep checks the
    levels in between: eq. (27) asks for ``sup_alpha``.

    Parameters
    ----------
    G_exp : UncertainSystem or control.StateSpace
        The plant of the design (its nominal part is used).
    reference : ReferenceModel
    weights : DesignWeights
    alphas : array_like of float in [-1, 1]
    controller : LPVStateSpace, optional
        ``K(alpha)`` with ``at(alpha)``; without it only the limit is computed.
    warn : bool
        Emit :class:`RequirementConflictWarning` where the limit exceeds 1.
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the alphas' tasks run (:func:`~flexreshape.design.pool.shared_map`; None: here);
        the result does not depend on it.

    Returns
    -------
    LimitSweep

    Warns
    -----
    RequirementConflictWarning
        Where the limit exceeds 1: no controller meets the requirements (gamma < 1) there.

    Raises
    ------
    TypeError, ValueError
        As :func:`~flexreshape.design.generalized_plant`; ArgumentError for an empty ``alphas``; a controller
        without ``at``.
    """
    from .pool import shared_map

    a = np.asarray(alphas, dtype=float).ravel()
    if a.size == 0:
        raise ArgumentError("alphas must hold at least one value")
    if controller is not None and not callable(getattr(controller, "at", None)):
        raise TypeError(f"controller must have an at(alpha) method, got {type(controller).__name__}")
    per = shared_map(_sweep_point, a.tolist(), {"sweep": (G_exp, reference, weights, controller)},
                     executor)
    lim, flim, ach, fach = (list(v) for v in zip(*per, strict=True))
    lim = np.array(lim)
    if warn and np.any(lim > 1.0):
        k = int(np.argmax(lim))
        warnings.warn(
            f"limit_sweep: no controller reaches gamma < 1 at {int(np.sum(lim > 1))} of {a.size} alphas "
            f"(limit of performance {lim[k]:.3g} at alpha = {a[k]:g}, {flim[k]:.4g} Hz): the "
            f"requirements conflict there; relax H(alpha), W_p or W_u", RequirementConflictWarning,
            stacklevel=2)
    if controller is None:
        return LimitSweep(a, lim, np.array(flim), None, None)
    return LimitSweep(a, lim, np.array(flim), np.array(ach), np.array(fach))


def _sweep_point(inputs: dict, alpha: float):
    """``(limit peak, its Hz, achieved norm, its Hz)`` of :func:`limit_sweep` at one alpha (a
    :func:`~flexreshape.design.pool.shared_map` task; the achieved pair is None without a
    controller)."""
    from flexreshape.analysis import hinf_norm

    from .plant import closed_loop, generalized_plant
    G_exp, reference, weights, controller = inputs["sweep"]
    gp = generalized_plant(G_exp, reference, weights, alpha=alpha, epsilon=0.0)
    L = performance_limit(gp)
    if controller is None:
        return L.peak, L.peak_frequency_hz, None, None
    M = closed_loop(gp, controller.at(alpha)).nominal()
    if M.nstates and np.max(np.linalg.eigvals(M.A).real) >= 0:
        return L.peak, L.peak_frequency_hz, np.inf, np.nan
    g, w = hinf_norm(M)
    return L.peak, L.peak_frequency_hz, g, w / (2 * np.pi)
