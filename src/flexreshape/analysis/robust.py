"""Robust stability margin of an uncertain system (MATLAB ``robstab``), with certificates."""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg as sla

from flexreshape.analysis.destabilise import destabilise
from flexreshape.analysis.frequency_grid import analysis_grid
from flexreshape.analysis.mu import MuSolver, _check_matrix
from flexreshape.analysis.mu_intervals import (
    crossings,
    from_nu,
    neighbourhood_radius,
    phi_infinity,
    prepare_realisation,
    to_nu,
)
from flexreshape.analysis.mu_lower import _align
from flexreshape.analysis.mu_structure import parse_blk
from flexreshape.analysis.mu_sweep import MuSweep
from flexreshape.errors import ArgumentError, DimensionError, NotStableError
from flexreshape.threads import single_threaded_blas

__all__ = ["RobustStability", "robust_stability", "INTERVAL_INFLATION"]

# Level used for the interval certificate: beta = (1 + INTERVAL_INFLATION) * (peak upper bound). The
# inequality is then strict at every grid point, so each certified interval has nonzero width.
INTERVAL_INFLATION = 1e-3
_MAX_EXTRA_POINTS = 200
# Frequencies (largest upper bounds) whose perturbations start the destabilising search.
_N_DESTAB_FREQ = 2
# Sign flips of single real parameters around the best direction, for at most this many of them.
_N_FLIP_MAX = 6
# A scaling certifies an interval only where lambda_max(Phi) < -_STRICT beta^2 in the coordinates
# where Dw = I (negative definite with a margin against rounding).
_STRICT = 1e-8


@dataclass(frozen=True)
class RobustStability:
    """Robust stability margin with its certificates.

    Attributes
    ----------
    margin_lower, margin_upper : float
        The stability margin k_m (largest k such that every Delta with ||Delta|| < k keeps the loop
        stable) lies in [margin_lower, margin_upper] (see :func:`robust_stability`, Notes, for when
        margin_lower is a proven bound); margin_lower = 1 / mu_upper_peak,
        margin_upper = 1 / mu_lower_peak.
    critical_frequency : float
        Frequency (rad/s) at which ``destabilizing`` puts a closed-loop pole on the imaginary axis.
    destabilizing : ndarray, shape (nw, nz)
        Structured perturbation (its value at the critical frequency) of size margin_upper with
        det(I - M11(j w_c) Delta) = 0: the loop is singular (a closed-loop pole at j w_c).
    destabilizing_blocks : dict
        The same perturbation per block name, normalised (real scalars in units of their range).
    destabilizing_values : dict
        Physical values of the real parameters in ``destabilizing`` (``UReal.value`` of the
        normalised ones; MATLAB ``robstab``'s destabilising values): ``usys.substitute`` with them
        gives a loop with a pole on the imaginary axis when no complex block is involved.
    omega : ndarray
        Frequencies (rad/s) of the per-frequency bounds.
    mu_upper, mu_lower : ndarray
        Certified bounds on mu(M11(j w)) at ``omega`` (grid plus the points added to close interval
        gaps). The upper bound is optimised only where it could hold the peak (see
        :mod:`flexreshape.analysis.mu_sweep`): at the maximum to full accuracy, elsewhere only until
        it is 1 % below the running peak; where the Osborne D-only bound is already that low it is
        kept. mu_lower is 0 where it was not computed (it is computed at the largest upper bounds).
        Use :func:`mu_bounds` for tight bounds at every frequency.
    certified_intervals : ndarray, shape (k, 2)
        Frequency intervals (rad/s) on which mu(M11(j w)) <= 1 / margin_lower is proven (Hamiltonian
        test); ``fully_certified`` says whether they cover [0, inf) (or [0, pi / dt]).
    fully_certified : bool
    """

    margin_lower: float
    margin_upper: float
    critical_frequency: float
    destabilizing: np.ndarray
    destabilizing_blocks: dict
    omega: np.ndarray
    mu_upper: np.ndarray
    mu_lower: np.ndarray
    certified_intervals: np.ndarray
    fully_certified: bool
    destabilizing_values: dict = field(default_factory=dict)

    @property
    def mu_upper_peak(self):
        return 1.0 / self.margin_lower if self.margin_lower > 0 else np.inf

    @property
    def mu_lower_peak(self):
        return 1.0 / self.margin_upper if self.margin_upper > 0 else np.inf


def _unpack_usys(usys):
    for attr in ("M", "blk", "nz", "nw", "lft_response"):
        if not hasattr(usys, attr):
            raise TypeError(
                f"usys must be an UncertainSystem (missing .{attr}), got {type(usys).__name__}"
            )
    M = usys.M
    nz, nw = int(usys.nz), int(usys.nw)
    if nz == 0 or nw == 0:
        raise DimensionError(f"usys has no uncertainty blocks (nz = {nz}, nw = {nw})")
    st = parse_blk(usys.blk, (nz, nw))
    return M, st, nz, nw


def _check_nominal_stable(M):
    if not isinstance(M, control.StateSpace) or M.nstates == 0:
        return
    lam = np.linalg.eigvals(np.asarray(M.A, dtype=float))
    if M.isdtime():
        worst = np.max(np.abs(lam))
        if worst >= 1:
            raise NotStableError(
                f"the nominal system is unstable (pole of magnitude {worst:.6g} >= 1)"
            )
    else:
        worst = np.max(lam.real)
        if worst >= 0:
            raise NotStableError(
                f"the nominal system is unstable (pole with real part {worst:.3g} >= 0)"
            )


def _check_omega(omega, dt):
    w = np.asarray(omega, dtype=float).ravel()
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ArgumentError(
            f"omega must be finite non-negative frequencies (rad/s), got {omega!r}"
        )
    if dt:
        w = w[w <= np.pi / dt]
    return np.unique(w)


def _m11_realisation(M, nz, nw):
    A = np.asarray(M.A, dtype=float)
    B = np.asarray(M.B, dtype=float)[:, :nw]
    C = np.asarray(M.C, dtype=float)[:nz, :]
    D = np.asarray(M.D, dtype=float)[:nz, :nw]
    return A, B, C, D, (M.dt if M.isdtime() else 0.0)


def _cover(real, dt, omega, up, scal, beta, stack, witness=None):
    """Intervals (nu domain) certified at level beta from the grid scalings; returns list of (lo, hi).

    Each grid point's scaling certifies the interval between the Hamiltonian crossings that enclose
    it. Between two consecutive crossings no eigenvalue of Phi(j nu) changes sign, so with the matrices
    ``stack`` at the grid points the same scaling also certifies every other inter-crossing interval
    in which Phi is negative definite at one uncovered grid point (one small eigenvalue problem instead
    of another Hamiltonian).

    An interval is kept only if the scaling also passes an independent check of the crossing list:
    Phi(j nu) < 0 at every point of ``witness`` = (nus, matrices) inside it (by default the points
    given here), and Phi(j inf) < 0 when it reaches infinity. A point where Phi is not negative
    definite proves that a crossing was missed in between, so that scaling certifies nothing.
    """
    nus = to_nu(omega, dt)
    w_nu, w_stack = (nus, stack) if witness is None else witness
    w_nu = np.asarray(w_nu, dtype=float)
    get = scal if callable(scal) else scal.__getitem__
    intervals = []
    covered = np.zeros(nus.size, dtype=bool)
    for k in np.argsort(up):
        if covered[k]:
            continue
        Dz, Dw, G = get(k)
        try:
            cr = crossings(real, Dz, Dw, G, beta)
        except np.linalg.LinAlgError:
            continue
        below, above = cr[cr < nus[k]], cr[cr > nus[k]]
        new = [(below[-1] if below.size else 0.0, above[0] if above.size else np.inf)]
        if cr.size:
            edges = np.concatenate([[0.0], cr, [np.inf]])
            seg = np.searchsorted(cr, nus)
            own = np.searchsorted(cr, nus[k])
            on_edge = np.isin(nus, cr)
            for sg in np.unique(seg[~covered & ~on_edge & (seg != own)]):
                j = int(np.flatnonzero((seg == sg) & ~covered & ~on_edge)[0])
                if _phi_negative([stack[j]], Dz, Dw, G, beta)[0]:
                    new.append((edges[sg], edges[sg + 1]))
        if not _consistent(new, real, Dz, Dw, G, beta, w_nu, w_stack):
            continue
        for lo, hi in new:
            covered |= (nus >= lo) & (nus <= hi)
        covered[k] = True
        intervals.extend(new)
    return intervals


def _consistent(new, real, Dz, Dw, G, beta, w_nu, w_stack):
    """Phi < 0 at every witness point inside the intervals ``new`` and, if one is unbounded, at inf."""
    Li = _inverse_factor(Dw)
    if Li is None:
        return False
    if any(not np.isfinite(hi) for _, hi in new):
        R = Li @ phi_infinity(real, Dz, Dw, G, beta) @ Li.conj().T
        if np.linalg.eigvalsh(0.5 * (R + R.conj().T))[-1] >= -_STRICT * beta**2:
            return False
    inside = np.zeros(w_nu.size, dtype=bool)
    for lo, hi in new:
        inside |= (w_nu > lo) & (w_nu < hi)
    if not inside.any():
        return True
    return bool(np.all(_phi_negative([w_stack[i] for i in np.flatnonzero(inside)], Dz, Dw, G, beta)))


def _inverse_factor(Dw):
    """L^-1 for the Cholesky factor Dw = L L^H (None if Dw is not numerically positive definite)."""
    try:
        L = np.linalg.cholesky(0.5 * (Dw + Dw.conj().T))
    except np.linalg.LinAlgError:
        return None
    Li = sla.solve_triangular(L, np.eye(L.shape[0]), lower=True)
    return Li if np.all(np.isfinite(Li)) else None


def _phi_negative(Ms, Dz, Dw, G, beta):
    """Per matrix: is Phi = M^H Dz M + j(G M - M^H G^H) - beta^2 Dw negative definite, with margin?

    The test is made in the coordinates where Dw = I (the congruence L^-1 Phi L^-H with Dw = L L^H,
    which keeps the sign pattern): lambda_max < -_STRICT beta^2. Relative to lambda_max(Dw) instead,
    a scaling whose D spans many decades (common at the optimum) would show margins of 1e-13 where
    the scaled margin is the 1e-3 of the certificate level.
    """
    Li = _inverse_factor(Dw)
    Mk = np.asarray(Ms)
    if Li is None:
        return np.zeros(Mk.shape[0], dtype=bool)
    MDM = np.einsum("fki,kl,flj->fij", Mk.conj(), Dz, Mk, optimize=True)
    GM = np.einsum("il,flj->fij", G, Mk, optimize=True)
    X = MDM + 1j * (GM - np.conj(np.swapaxes(GM, 1, 2))) - beta**2 * Dw
    Y = np.einsum("ik,fkl,jl->fij", Li, X, Li.conj(), optimize=True)
    top = np.linalg.eigvalsh(0.5 * (Y + np.conj(np.swapaxes(Y, 1, 2))))[:, -1]
    return top < -_STRICT * beta**2


def _certify_cover(usys, sweep, real, dt, omega, nz, nw, floor):
    """Cover [0, inf) with certified intervals at (1 + INTERVAL_INFLATION) x max(peak upper bound,
    floor), where ``floor`` is a verified lower bound on the peak of mu.

    Gaps left by the Hamiltonian test get new frequency points (their midpoints, then quarter
    points), each certified by the Hamiltonian test and by :func:`neighbourhood_radius`; a point that
    raises the peak raises the level, and the points in the remaining gaps are certified again at
    the new level (what was proven at the lower level holds at the higher one). Returns (omega, intervals (nu), full, level).
    """

    def lipschitz(idx, gaps):
        out = []
        nus = sweep.nu
        for i in idx:
            if not any(a <= nus[i] <= b for a, b in gaps):
                continue
            h = neighbourhood_radius(real, nus[i], sweep.stack[i], *sweep.scalings(i), beta)
            if h > 0:
                out.append((max(nus[i] - h, 0.0), nus[i] + h))
        return out

    def cover_all():
        ivs = _cover(real, dt, omega, sweep.up, sweep.scalings, beta, sweep.stack)
        return ivs + lipschitz(range(len(sweep.nu)), _gaps(ivs, np.inf))

    def cover(sub):
        """The intervals certified around the points ``sub`` at the current level ``beta``."""
        return _cover(real, dt, omega[sub], sweep.up[sub], lambda i: sweep.scalings(sub[i]), beta,
                      [sweep.stack[i] for i in sub], witness=(np.asarray(sweep.nu), sweep.stack))

    beta = (1 + INTERVAL_INFLATION) * max(sweep.up.max(), floor)
    intervals = cover_all()
    tried = set()
    while True:
        gaps = _gaps(intervals, np.inf)
        if not gaps:
            return omega, intervals, True, beta
        if len(tried) >= _MAX_EXTRA_POINTS:
            return omega, intervals, False, beta
        new_nu = _gap_points(gaps, tried)
        if not new_nu:
            return omega, intervals, False, beta
        tried.update(new_nu)
        new_w = from_nu(new_nu, dt)
        Mn = np.asarray(usys.lft_response(new_w))[:, :nz, :nw]
        idx = [sweep.add(nu, Mk) for nu, Mk in zip(new_nu, Mn, strict=True)]
        omega = np.append(omega, new_w)
        if sweep.up.max() * (1 + INTERVAL_INFLATION) > beta:
            # A new point raised the peak. The intervals proven so far stay proven at the new level
            # (Phi(j nu) only decreases as beta grows, Dw > 0): only the points in the gaps, the
            # new ones among them, and the nearest point on each side of every gap (whose wider
            # interval at the new level may close it) are certified again, at the new level.
            beta = (1 + INTERVAL_INFLATION) * max(sweep.up.max(), floor)
            sub = _around_gaps(np.asarray(sweep.nu), _gaps(intervals, np.inf))
            if sub.size:
                intervals += cover(sub)
                intervals += lipschitz(sub, _gaps(intervals, np.inf))
        else:
            intervals += cover(np.array(idx))
            intervals += lipschitz(idx, _gaps(intervals, np.inf))


def _around_gaps(nus, gaps):
    """Indices of the points inside the gaps and of the nearest point on each side of each gap."""
    order = np.argsort(nus)
    srt = nus[order]
    pick = set()
    for a, b in gaps:
        lo, hi = np.searchsorted(srt, a, side="left"), np.searchsorted(srt, b, side="right")
        pick.update(order[max(lo - 1, 0):min(hi + 1, srt.size)].tolist())
    return np.array(sorted(pick), dtype=int)


def _gap_points(gaps, tried):
    """New frequencies (nu) for uncovered gaps: each gap's midpoint, or its quarter points once the
    midpoint was tried; beyond the last interval, twice its start. Points in ``tried`` are left out."""
    out = []
    for a, b in gaps:
        if not np.isfinite(b):
            pts = [max(2.0 * a, a + 1.0)]
        else:
            pts = [0.5 * (a + b)]
            if pts[0] in tried:
                pts = [a + 0.25 * (b - a), a + 0.75 * (b - a)]
        out += [p for p in pts if p not in tried]
    return out


def _gaps(intervals, top):
    """Uncovered parts of [0, top] (nu domain)."""
    gaps, pos = [], 0.0
    for a, b in sorted(intervals):
        if a > pos:
            gaps.append((pos, a))
        pos = max(pos, b)
        if pos >= top:
            break
    if pos < top:
        gaps.append((pos, top))
    return gaps


@single_threaded_blas
def robust_stability(usys, omega=None, *, seed=0, certify_intervals=True):
    """Robust stability margin of an uncertain system by mixed-mu bounds (MATLAB ``robstab``).

    Parameters
    ----------
    usys : UncertainSystem
        Closed loop with uncertainty, ``Delta * M`` (uses ``.M``, ``.blk``, ``.nz``, ``.nw``,
        ``.lft_response``); the nominal system must be stable.
    omega : array_like, optional
        Frequencies (rad/s). Default: a log grid plus dense points around every lightly damped pole
        of M (:func:`flexreshape.analysis.frequency_grid.analysis_grid`).
    seed : int
        Seed of the lower-bound restarts.
    certify_intervals : bool
        Extend the upper bound from the grid points to frequency intervals (see Notes).

    Returns
    -------
    RobustStability

    Raises
    ------
    TypeError
        If usys is not an uncertain system.
    NotStableError
        If the nominal system is unstable.
    DimensionError
        If usys has no uncertainty channels or its blk does not fit them.
    ArgumentError
        If omega is invalid.

    Notes
    -----
    What is guaranteed. The margin k_m (the largest k such that every admissible Delta with
    ||Delta|| < k keeps the loop stable) satisfies margin_lower <= k_m <= margin_upper:

    - margin_upper: ``destabilizing`` has size margin_upper and makes I - M11(j w_c) Delta singular
      at ``critical_frequency``. For scalar structures it comes from a closed-loop pole search
      (:mod:`flexreshape.analysis.destabilise`): real parameters as static gains and complex scalars
      as real all-pass systems of the same gain, so the loop with that LTI perturbation has a pole
      on the imaginary axis, wherever it lies between grid points.
    - margin_lower = 1 / beta. With ``certify_intervals``, beta = (1 + INTERVAL_INFLATION) x
      max(peak upper bound, 1 / margin_upper), and the D-G inequality at beta is proven on
      frequency intervals: between the enclosing crossings of the Hamiltonian (KYP) test of
      :mod:`flexreshape.analysis.mu_intervals`, an interval being kept only if Phi < 0 also holds
      at every sampled frequency inside it and at infinity (a violated point proves a missed
      crossing), or on a neighbourhood proven by a perturbation bound
      (:func:`flexreshape.analysis.mu_intervals.neighbourhood_radius`). Gaps get new frequency
      points until [0, inf) is covered; then ``fully_certified`` is True and mu(M11(j w)) <= beta at
      every frequency, so margin_lower is a lower bound on k_m. When ``fully_certified`` is False
      (``certified_intervals`` then lists what was proven), or with ``certify_intervals=False``,
      margin_lower is only guaranteed on the listed frequencies, and a peak between them can be
      missed. Every grid-point bound is certified in the original coordinates (relative slack 1e-9).

        References
    ----------
    Paper §3.3 (robust stability by mu, 78 % margin); J. C. Doyle, IEE Proc. D 129, 1982;
    P. M. Young, M. P. Newlin, J. C. Doyle, "mu analysis with real parametric uncertainty", CDC 1991.
    """
    M, st, nz, nw = _unpack_usys(usys)
    _check_nominal_stable(M)
    solver = MuSolver(st, seed=seed)
    dynamic = isinstance(M, control.StateSpace) and M.nstates > 0
    if not dynamic:
        M11 = _check_matrix(
            np.asarray(M if not isinstance(M, control.StateSpace) else M.D)[:nz, :nw]
        )
        omega_arr = np.zeros(1)
        stack = M11[None].astype(complex)
    else:
        A, B, C, D, dt = _m11_realisation(M, nz, nw)
        omega_arr = analysis_grid(A, dt) if omega is None else _check_omega(omega, dt)
        stack = np.asarray(usys.lft_response(omega_arr))[:, :nz, :nw]

    sweep = MuSweep(solver, to_nu(omega_arr, dt) if dynamic else omega_arr, stack).run()
    lo = sweep.lo
    kc = int(np.argmax(lo))
    margin_upper = float(1.0 / lo[kc]) if lo[kc] > 0 else np.inf
    w_crit = float(omega_arr[kc])
    delta_c = sweep.deltas[kc] if sweep.deltas[kc] is not None else np.zeros((nw, nz), dtype=complex)
    intervals_nu, full = [], not dynamic
    level = sweep.up.max()
    if dynamic:
        real = prepare_realisation(A, B, C, D, dt)
        found = _smallest_destabilising(usys, sweep, solver, real, dt, nz, nw, margin_upper)
        if found is not None and found.size < margin_upper:
            margin_upper, delta_c = found.size, found.delta
            w_crit = float(from_nu(found.frequency, dt))
    if dynamic and certify_intervals:
        # mu reaches 1 / margin_upper somewhere (perhaps at one frequency between grid points, as
        # real-parameter mu does): the certified level is never below it.
        floor = 1.0 / margin_upper if margin_upper > 0 else np.inf
        omega_arr, intervals_nu, full, level = _certify_cover(
            usys, sweep, real, dt, omega_arr, nz, nw, floor
        )
        # Gap points may hold the new maximum: it gets a thorough lower bound too.
        sweep.finish()
        if sweep.lo.max() > 1.0 / margin_upper:
            k = int(np.argmax(sweep.lo))
            margin_upper, delta_c, w_crit = 1.0 / sweep.lo[k], sweep.deltas[k], float(omega_arr[k])
    up, lo = sweep.up, sweep.lo
    order = np.argsort(omega_arr)
    # An upper bound below a verified lower bound is only the grid's (the peak lies between points).
    mu_up_peak = max(level, 1.0 / margin_upper if margin_upper > 0 else np.inf)
    omega_arr, up, lo = omega_arr[order], up[order], lo[order]
    if dynamic and intervals_nu:
        iv = np.array(sorted(intervals_nu))
        intervals = 2 * np.arctan(iv) / dt if dt else iv
    else:
        intervals = np.zeros((0, 2))
    return RobustStability(
        margin_lower=float(1.0 / mu_up_peak) if mu_up_peak > 0 else np.inf,
        margin_upper=float(margin_upper),
        critical_frequency=w_crit,
        destabilizing=delta_c,
        destabilizing_blocks=_per_block(usys, st, delta_c),
        destabilizing_values=_physical(usys, _per_block(usys, st, delta_c)),
        omega=omega_arr,
        mu_upper=up,
        mu_lower=lo,
        certified_intervals=intervals,
        fully_certified=bool(full),
    )


def _smallest_destabilising(usys, sweep, solver, real, dt, nz, nw, bound):
    """Best :class:`Destabilising` from the sweep's lower-bound perturbations and D-G directions.

    Starts: the verified lower-bound perturbations at the largest upper bounds, and the blockwise
    alignment of the D-G scaling's worst direction there (which gives the sign pattern of the real
    parameters when the power iteration settles elsewhere). Each start runs the ray search and
    alternation of :func:`flexreshape.analysis.destabilise.destabilise`.
    """
    st = solver.st
    if any(b.kind == "full" for b in st.blocks):
        return None

    def m11(nu):
        return np.asarray(usys.lft_response(from_nu([nu], dt)))[0, :nz, :nw]

    top = [int(k) for k in np.argsort(-sweep.up)[:_N_DESTAB_FREQ]]
    starts = []
    for k in top:
        d = sweep.deltas[k]
        if d is not None and np.any(d):
            starts.append((d / np.linalg.norm(d, 2), sweep.nu[k]))
        Mp = st.pad(sweep.stack[k])
        solver.x, solver.H = sweep.xs[k], None
        for b, w in solver._upper_start(Mp):
            Q = _align(st, Mp @ b, w)
            starts.append((Q, sweep.nu[k]))
    t_hi = 1.5 * bound if np.isfinite(bound) else 6.0 / max(sweep.up.max(), 1e-300)
    best = None

    def run(Q, nu):
        nonlocal best, t_hi
        got = destabilise(real, st, m11, Q.astype(complex), nu, t_hi)
        if got is not None and (best is None or got.size < best.size):
            best, t_hi = got, got.size

    for Q, nu in starts:
        # The sign of a direction matters for real parameters; both are admissible.
        run(Q, nu)
        run(-Q, nu)
    n_real = sum(b.kind == "real" for b in st.blocks)
    if best is not None and 0 < n_real <= _N_FLIP_MAX:
        # One pass of single sign flips of the real parameters around the best direction.
        Q0 = best.delta / best.size
        for b in st.blocks:
            if b.kind == "real":
                Q = Q0.copy()
                sl = slice(b.offset, b.offset + b.size)
                Q[sl, sl] = -Q[sl, sl]
                run(Q, best.frequency)
    return best


def _physical(usys, per_block):
    """Physical values of the real parameters among the normalised block values."""
    out = {}
    for b in getattr(usys, "blocks", ()) or ():
        if b.kind == "real" and b.name in per_block and hasattr(b.element, "value"):
            with np.errstate(all="ignore"):
                out[b.name] = float(b.element.value(per_block[b.name]))
    return out


def _per_block(usys, st, delta):
    """Split a block-diagonal perturbation by block name (normalised units)."""
    blocks = getattr(usys, "blocks", None)
    out = {}
    r0 = c0 = 0
    for k, b in enumerate(st.blocks):
        Dk = delta[r0 : r0 + b.rows, c0 : c0 + b.cols]
        name = blocks[k].name if blocks is not None and k < len(blocks) else f"block{k}"
        if b.kind == "real":
            out[name] = float(np.real(Dk[0, 0]))
        elif b.kind == "complex":
            out[name] = complex(Dk[0, 0])
        else:
            out[name] = Dk.copy()
        r0 += b.rows
        c0 += b.cols
    return out
