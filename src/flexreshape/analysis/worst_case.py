"""Worst-case gain of an uncertain system (MATLAB ``wcgain``) by the robust-performance mu test."""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from flexreshape.analysis.frequency_grid import analysis_grid
from flexreshape.analysis.mu import MuSolver
from flexreshape.analysis.mu_intervals import from_nu, prepare_realisation, to_nu
from flexreshape.analysis.mu_structure import parse_blk
from flexreshape.analysis.robust import (
    _check_nominal_stable,
    _check_omega,
    _cover,
    _gaps,
    _unpack_usys,
)
from flexreshape.analysis.worst_case_lower import GainAscent
from flexreshape.analysis.worst_case_upper import PASS, SkewedBound

__all__ = ["WorstCaseGain", "worst_case_gain"]

_GAP = 1e-2  # first test level of the D-G solver: (1 + _GAP) * best lower bound
_MARGIN = 1e-2  # points other than the peak are refined to 1 % below the running peak
_MAX_ROUNDS = 30
# Level of the interval certificate: gamma* = (1 + _INFLATION) max gamma_k. Larger than robust_stability's
# 0.1 %: near a sharp resonance cluster the bound is nearly flat over many grid cells, and a gap point
# only has to be certified below gamma* (measured on M(alpha = -1): 38 gap points at 0.1 %).
_INFLATION = 5e-3
_N_CANDIDATES = 6  # frequencies whose lower bound is optimised with the frequency free
_N_STARTS = 3  # starts of that optimisation per candidate
_SCREEN_ITERS = 8
_RS_CHECK = 6  # frequencies with a robust-stability lower bound before the sweep
_N_THOROUGH = 2  # of them with real-eigenvalue searches
_PEAK_ITERS = 300
_REFINE_ITERS = 60
_NEAR = 1.2  # BFGS on gamma(x) only from scalings this close to the target
_SOLVE_ITERS = 400
_LEVEL_STEPS = 6
_POLISH_TOL = 5e-3
_TIGHT = 2e-3  # a peak bound this close to the best lower bound gets no second (cold) D-G solve
_N_POLISH = 6
_N_UPPER_LOWER = 3  # largest upper bounds that get a lower-bound ascent too


@dataclass(frozen=True)
class WorstCaseGain:
    """Bounds on max over ||Delta|| <= 1 of the H-infinity norm of F_u(M, Delta).

    Attributes
    ----------
    lower : float
        sigma_max(F_u(M(j w_c), delta)), evaluated on the perturbed system (a verified lower bound);
        ``np.inf`` when ``delta`` destabilises the loop (det(I - M11(j w_c) delta) = 0).
    upper : float
        Certified upper bound (robust-performance mu test at every grid frequency; ``np.inf`` when
        robust stability could not be shown).
    critical_frequency : float
        w_c (rad/s).
    delta : ndarray (nw, nz)
        Admissible worst-case (or destabilising) perturbation at w_c (blocks within their unit
        bounds).
    omega, lower_per_freq, upper_per_freq : ndarray
        The grid (with w_c and the points added to close interval gaps) and per-frequency bounds.
        ``upper_per_freq`` is certified; it is tight (skewed-mu D-G bound) only at the frequencies
        that could hold the peak, elsewhere only below 1 % under the peak. ``lower_per_freq`` is
        0 at the added points.
    nominal_gain : float
        max over the grid of sigma_max(M22(j w)).
    certified_intervals : ndarray (k, 2)
        Frequency intervals (rad/s) on which the gain bound ``upper`` is proven.
    fully_certified : bool
        True when they cover all frequencies: then ``upper`` bounds the worst-case H-infinity norm.
    """

    lower: float
    upper: float
    critical_frequency: float
    delta: np.ndarray
    omega: np.ndarray
    lower_per_freq: np.ndarray
    upper_per_freq: np.ndarray
    nominal_gain: float
    certified_intervals: np.ndarray
    fully_certified: bool


def _perf_structure(blk, ny, nu):
    return parse_blk(
        np.vstack([np.asarray(blk, dtype=int).reshape(-1, 2), [[nu, ny]]]), None, "worst_case_gain"
    )


def _admissible(st_unc, delta_unc):
    """Clip a perturbation into the unit structured ball (real parts of real blocks to [-1, 1])."""
    out = delta_unc.copy()
    r0 = c0 = 0
    for b in st_unc.blocks:
        blkv = out[r0 : r0 + b.rows, c0 : c0 + b.cols]
        if b.kind == "real":
            blkv[...] = np.clip(np.real(blkv), -1.0, 1.0)
        else:
            n = np.linalg.norm(blkv, 2)
            if n > 1:
                blkv /= n
        r0 += b.rows
        c0 += b.cols
    return out


class _PerformanceSweep:
    """Certified skewed-mu bounds gamma_k over a frequency grid, tight only where they can be the peak.

    Every point first gets the explicit bound of its Osborne (D-only) scalings with the best
    performance scaling (batched over the grid). The point of the best lower bound is minimised to
    convergence; the others, taken outwards from it in frequency, are refined only while above the
    target (1 % below the running peak): by the scalings of their nearest neighbours (one
    closed-form evaluation each), then by L-BFGS on gamma(D, G) from the best of them. A point
    without any finite start (no scaling at hand proves robust stability there) first gets a D-G
    solve of the robust-performance mu test at a generous level, which only has to pass.
    """

    def __init__(self, sb, nz, nu, stack, level):
        self.sb, self.nz = sb, nz
        self.nu = list(np.asarray(nu, dtype=float))
        self.stack = list(stack)
        self.padded = list(sb.st.pad(np.asarray(stack)))
        self.level = float(level)
        n = len(self.stack)
        self.gam = np.full(n, np.inf)
        self.x = [None] * n
        self.polished = set()
        self.peak = 0.0
        self.floor = 0.0  # best lower bound
        self._first_level(np.arange(n))

    def _first_level(self, idx):
        sb = self.sb
        Mp = np.array([self.padded[k] for k in idx])
        Ml = Mp.copy()
        Ml[:, sb.nd :, :] /= self.level
        X, _ = sb.S.osborne_stack(Ml)
        s = sb.S._sl
        logd = X[:, s[0] : s[1]][:, sb.S.diag_group[: sb.nd]]
        d = np.exp(2.0 * (logd - logd.mean(axis=1, keepdims=True)))
        nd = sb.nd
        D_D = np.zeros((len(idx), nd, nd), dtype=complex)
        D_D[:, np.arange(nd), np.arange(nd)] = d
        gam, rel = sb.best_perf_scale(Mp, D_D, np.zeros_like(D_D))
        for i, k in enumerate(idx):
            if np.isfinite(gam[i]):
                self.x[k] = sb.with_perf_scale(X[i], rel[i])
                self.gam[k] = sb.gamma(self.padded[k], self.x[k])

    def target(self):
        return max(self.peak, (1.0 + _GAP) * self.floor) / (1.0 + _MARGIN)

    def _neighbours(self, k):
        """Nearest points with scalings, one on each side in frequency."""
        ref = np.array([j for j in range(len(self.x)) if j != k and self.x[j] is not None])
        if ref.size == 0:
            return []
        nus = np.asarray(self.nu)[ref]
        srt = np.argsort(nus)
        ref, nus = ref[srt], nus[srt]
        pos = np.searchsorted(nus, self.nu[k])
        return [int(ref[p]) for p in (pos - 1, pos) if 0 <= p < ref.size]

    def refine(self, k, target, maxiter=_REFINE_ITERS):
        """Bring gamma_k below the target (or find that k raises the running peak)."""
        sb, Mp = self.sb, self.padded[k]
        g, x = self.gam[k], self.x[k]
        for j in self._neighbours(k):
            gj = sb.gamma(Mp, self.x[j])
            if gj < g:
                g, x = gj, self.x[j]
        if g > target and x is not None and g <= _NEAR * target:
            g, x = sb.minimise(Mp, x, maxiter, target)
        if g > target:
            # The D-G solver of the robust-performance mu test at the target level, warm-started from
            # the best scalings at hand; passing it gives gamma(x) <= target.
            g_s, x_s = self._solve(k, max(target, self.level), x)
            if g_s < g:
                g, x = g_s, x_s
        self.gam[k], self.x[k] = g, x
        if np.isfinite(g) and 0 < self.peak and g > (1.0 + _POLISH_TOL) * self.peak:
            # The point would raise the peak, and with it the target of every later point: it gets
            # the tight bound first (otherwise one loose bound loosens the whole sweep).
            self.polished.add(k)
            self.peak_solve(k)
            g = self.gam[k]
        self.peak = max(self.peak, g) if np.isfinite(g) else np.inf

    def _solve(self, k, level, x0, stop=PASS, maxiter=_SOLVE_ITERS):
        """(gamma(x), x) for the D-G scalings x of mu(M_level(j w_k)); the level rises until finite."""
        sb = self.sb
        for _ in range(6):
            Mg = self.padded[k].copy()
            Mg[sb.nd :, :] /= level
            beta, x, _ = sb.S.solve(Mg, x0, None, maxiter, stop)
            g = sb.gamma(self.padded[k], x)
            if np.isfinite(g):
                return g, x
            x0, level = x, level * max(2.0, beta**2)
        return np.inf, None

    def peak_solve(self, k):
        """Tight bound at k: the best of two D-G solves of the mu test at (1 + 2 _GAP) x the lower
        bound, each followed by BFGS on gamma(x).

        One solve is warm-started from the scalings at hand and stops as soon as it passes (the level
        is raised by 5 % while it fails), the other starts cold (Osborne) and runs its full budget
        into the interior of the feasible set. Both are needed: on the pipeline's loops either can
        stall several percent above the other (measured on M(alpha = -1), e_p, 63.92 rad/s: warm
        1.027, cold 0.988 x the lower bound; at 63.58 rad/s: warm 1.020, cold 1.008), because BFGS on
        gamma(x) started on the boundary of a level set crawls along it, and the mu solver's
        smoothing continuation from a start far from its optimum does not always reach it.
        """
        level = max(self.level, (1.0 + 2.0 * _GAP) * self.floor)
        Mp = self.padded[k]
        best_g, best_x = self.gam[k], self.x[k]
        for x0, stop in ((self.x[k], PASS), (None, 0.0)):
            g, x = self._solve(k, level, x0, stop)
            lv = level
            for _ in range(_LEVEL_STEPS):
                if g <= lv or stop == 0.0:
                    break
                lv *= 1.05
                g_new, x_new = self._solve(k, lv, x, stop)
                if g_new < g:
                    g, x = g_new, x_new
            if x is not None:
                g, x = self.sb.minimise(Mp, x, _PEAK_ITERS)
            if g < best_g:
                best_g, best_x = g, x
            if best_g <= (1.0 + _TIGHT) * self.floor:
                break  # within 0.2 % of the best lower bound: nothing left to gain
        self.gam[k], self.x[k] = best_g, best_x
        self.peak = max(self.peak, self.gam[k])

    def polish(self, n_max=_N_POLISH):
        """Tight bound at the maximum when it is a point that was only refined and lies more than
        _POLISH_TOL above the tight bounds found so far."""
        for _ in range(n_max):
            k = int(np.argmax(self.gam))
            tight = max((self.gam[j] for j in self.polished), default=0.0)
            if (k in self.polished or not np.isfinite(self.gam[k])
                    or self.gam[k] <= (1.0 + _POLISH_TOL) * tight):
                break
            self.polished.add(k)
            self.peak_solve(k)
        self.peak = float(np.max(self.gam))

    def run(self, k0):
        """Refine outwards from index k0 (the points must be sorted by frequency)."""
        n = len(self.stack)
        self.peak_solve(k0)
        self.polished.add(k0)
        for step in range(1, n):
            for k in (k0 - step, k0 + step):
                if not np.isfinite(self.peak):
                    # No scaling proves robust stability at some point: the bound is infinite
                    # whatever the others give (the caller looks for a destabilising perturbation).
                    return self
                if 0 <= k < n and self.gam[k] > self.target():
                    self.refine(k, self.target())
        self.polish()
        return self

    def add(self, nu, Mk, target):
        k = len(self.stack)
        self.nu.append(float(nu))
        self.stack.append(Mk)
        self.padded.append(self.sb.st.pad(Mk))
        self.gam = np.append(self.gam, np.inf)
        self.x.append(None)
        self._first_level([k])
        if self.gam[k] > target:
            self.refine(k, target)
        return k

    def certified(self, k):
        """Certified gamma_k and its scalings (Dz, Dw, G) in the original coordinates."""
        if self.x[k] is None or not np.isfinite(self.gam[k]):
            return np.inf, None
        return self.sb.certify(self.stack[k], self.nz, self.x[k], self.gam[k])


def _lower_bounds(ga, Mj, omega, st_unc, solver, nz, nw, seed):
    """Per-frequency gains of first-order perturbations, then a free-frequency ascent at the top."""
    nf = omega.size
    screen = np.zeros(nf)
    deltas = [None] * nf
    for k in range(nf):
        d0 = ga.first_order_start(Mj[k])
        screen[k], _, deltas[k] = ga.ascend(omega[k], d0, None, _SCREEN_ITERS, Mk=Mj[k])
    rng = np.random.default_rng(seed)
    # Local maxima of the screening bound, largest first.
    order = np.argsort(-screen)
    cand = []
    for k in order:
        if all(abs(int(k) - c) > 1 for c in cand):
            cand.append(int(k))
        if len(cand) == _N_CANDIDATES:
            break
    best = (screen[order[0]], float(omega[order[0]]), deltas[order[0]])
    for k in cand:
        lo_w = omega[max(k - 1, 0)]
        hi_w = omega[min(k + 1, nf - 1)]
        starts = [deltas[k]]
        gamma = max(screen[k], 1e-300)
        Mg = Mj[k].copy()
        Mg[nz:, :] /= gamma
        mu_lo, dhat = solver.lower(Mg, quick=True)
        if mu_lo > 0:
            starts.append(_admissible(st_unc, dhat[:nw, :nz] * mu_lo))
        while len(starts) < _N_STARTS:
            q0, th0, dirs = ga.start(deltas[k])
            starts.append(ga.delta(rng.uniform(-1, 1, q0.size), rng.uniform(0, 2 * np.pi, th0.size),
                                   dirs))
        for d0 in starts:
            g, w, d = ga.ascend(float(omega[k]), d0, (lo_w, hi_w) if hi_w > lo_w else None)
            if g > best[0]:
                best = (g, w, d)
    return screen, deltas, best


def worst_case_gain(usys, omega=None, *, seed=0):
    """Worst-case gain over the uncertainty set, with a verified worst-case perturbation.

    Parameters
    ----------
    usys : UncertainSystem
        Stable nominal system with uncertainty (``.M``, ``.blk``, ``.nz``, ``.nw``).
    omega : array_like, optional
        Frequencies (rad/s); default log grid plus dense points at lightly damped poles. The upper
        bound is extended from the grid to all frequencies (``fully_certified``), so a coarse grid
        that covers the resonances is enough.
    seed : int
        Seed of the random starts of the lower-bound search.

    Returns
    -------
    WorstCaseGain

    Raises
    ------
    TypeError, ValueError
        As :func:`robust_stability` (unstable nominal system, no uncertainty, bad omega).

    Notes
    -----
    Robust-performance formulation (main loop theorem): with Delta_P a full complex
    n_u x n_y block and M_gamma = diag(I, I / gamma) M, mu_{diag(Delta, Delta_P)}(M_gamma(j w)) < 1
    proves robust stability at w and sigma_max(F_u(M(j w), Delta)) < gamma for every admissible Delta.

    Upper bound, per frequency: for given D-G scalings the smallest certified gamma is explicit
    (:mod:`flexreshape.analysis.worst_case_upper`), so no bisection over gamma is needed. Every grid
    point gets the bound of its Osborne scalings (one batched pass); points above 1 % below the
    running peak are refined from their neighbours' scalings and by BFGS on gamma(D, G); the peak is
    minimised to convergence (the skewed-mu D-G bound). Each gamma_k is certified on the original
    matrix inequality, and extended to frequency intervals by the Hamiltonian test of
    :mod:`flexreshape.analysis.mu_intervals` on M_gamma* (the scalings of a grid point stay valid for
    every gamma >= gamma_k); gaps get new points. With ``fully_certified`` ``upper`` bounds the
    worst-case H-infinity norm.

    Lower bound: at every grid point a first-order (vertex / phase-aligned) perturbation is improved by
    a few L-BFGS-B steps on sigma_max(F_u(M(j w), Delta)); at the largest local maxima the same ascent
    runs with the frequency free inside its grid cell, from that perturbation, from the mu lower-bound
    perturbation of M_gamma and from a random one (:mod:`flexreshape.analysis.worst_case_lower`). The
    best perturbation is evaluated on the uncertain system.

    Loops that are not robustly stable: a verified mu lower bound >= 1 of the uncertainty channels
    (checked at the largest D-only mu bounds and largest gains, and wherever no scaling proves robust
    stability) gives ``lower = upper = inf`` with ``delta`` the destabilising perturbation.

    References
    ----------
    Paper §3.3 and Fig. 15 (worst-case gains); K. Zhou, J. C. Doyle, K. Glover, *Robust and Optimal
    Control*, 1996, Thm. 11.9 (main loop theorem); MATLAB Robust Control Toolbox ``wcgain``;
    G. Ferreres, J.-M. Biannic, IEEE TAC 1998 (skewed mu).
    """
    fname = "worst_case_gain"
    M, st_unc, nz, nw = _unpack_usys(usys, fname)
    _check_nominal_stable(M, fname)
    if not isinstance(M, control.StateSpace):
        M = control.ss(np.zeros((0, 0)), np.zeros((0, M.shape[1])), np.zeros((M.shape[0], 0)), M)
    ny, nu = M.noutputs - nz, M.ninputs - nw
    if ny == 0 or nu == 0:
        raise ValueError(f"{fname}: usys has no performance channels (ny = {ny}, nu = {nu})")
    dt = M.dt if M.isdtime() else 0.0
    if M.nstates == 0:
        omega_arr = np.zeros(1)
    elif omega is None:
        omega_arr = analysis_grid(np.asarray(M.A, dtype=float), dt)
    else:
        omega_arr = _check_omega(omega, dt, fname)
    A, B, C, D = (np.asarray(x, dtype=float) for x in (M.A, M.B, M.C, M.D))
    Mj = (np.asarray(usys.frequency_response(omega_arr)) if M.nstates
          else np.asarray(M.D, complex)[None])
    st = _perf_structure(usys.blk, ny, nu)
    solver = MuSolver(st, seed=seed, search_starts=0)
    rs_solver = MuSolver(st_unc, seed=seed, search_starts=1)
    ga = GainAscent((A, B, C, D, dt), st_unc, nz, nw)
    nominal = np.array([np.linalg.svd(Mk[nz:, nw:], compute_uv=False)[0] for Mk in Mj])

    # Robust stability first: a destabilising perturbation makes the gain unbounded.
    _, rs_osb = rs_solver.upper_solver.osborne_stack(st_unc.pad(Mj[:, :nz, :nw]))
    unstable = _destabilising(rs_solver, Mj, np.argsort(-rs_osb)[:_RS_CHECK], nz, nw)
    if unstable is not None:
        return _unbounded(omega_arr, Mj, nominal, *unstable)

    screen, deltas, (g_lo, w_c, d_c) = _lower_bounds(ga, Mj, omega_arr, st_unc, solver, nz, nw, seed)
    # Near a destabilising perturbation the gain grows without bound, so the largest gains found
    # point at the frequencies where robust stability is lost (if it is).
    unstable = _destabilising(rs_solver, Mj, np.argsort(-screen)[:_RS_CHECK], nz, nw)
    if unstable is not None:
        return _unbounded(omega_arr, Mj, nominal, *unstable)
    lower = screen.copy()
    if M.nstates and not np.any(omega_arr == w_c):
        # The critical frequency joins the grid (sorted: the sweep refines outwards from it).
        pos = int(np.searchsorted(omega_arr, w_c))
        omega_arr = np.insert(omega_arr, pos, w_c)
        Mj = np.insert(Mj, pos, np.asarray(usys.frequency_response([w_c]))[0], axis=0)
        nominal = np.insert(nominal, pos, np.linalg.svd(Mj[pos][nz:, nw:], compute_uv=False)[0])
        lower = np.insert(lower, pos, g_lo)
        deltas.insert(pos, d_c)
    else:
        pos = int(np.argmin(np.abs(omega_arr - w_c)))
        lower[pos], deltas[pos] = g_lo, d_c

    sweep = _PerformanceSweep(SkewedBound(st), nz, to_nu(omega_arr, dt), Mj,
                              (1 + _GAP) * max(g_lo, 1e-300))
    sweep.floor = g_lo
    sweep.run(pos)
    # Where the upper bound peaks the gain may be larger than where the screening found its best:
    # a long ascent there too, from the perturbations of the point and of its grid neighbours.
    for k in np.argsort(-sweep.gam)[:_N_UPPER_LOWER]:
        k = int(k)
        if not np.isfinite(sweep.gam[k]) or k >= omega_arr.size:
            continue
        for j in sorted({max(k - 1, 0), k, min(k + 1, omega_arr.size - 1)}):
            if deltas[j] is None:
                continue
            g, _, d = ga.ascend(float(omega_arr[k]), deltas[j], None, Mk=Mj[k])
            if g > lower[k]:
                lower[k], deltas[k] = g, d
    bad = np.flatnonzero(~np.isfinite(sweep.gam))
    if bad.size:
        unstable = _destabilising(rs_solver, Mj, bad[:_RS_CHECK], nz, nw, _RS_CHECK)
        if unstable is not None:
            return _unbounded(omega_arr, Mj, nominal, *unstable)
    cert = [sweep.certified(k) for k in range(len(sweep.stack))]
    upper = np.array([c[0] for c in cert])
    scal = [c[1] for c in cert]

    full = M.nstates == 0
    intervals, gstar = [], np.inf
    if M.nstates and np.all(np.isfinite(upper)):
        intervals, full, gstar, upper, scal, omega_arr, lower, deltas, nominal = _certify_intervals(
            usys, sweep, (A, B, C, D, dt), nz, nw, omega_arr, upper, scal, lower, deltas, nominal)
    order = np.argsort(omega_arr)
    omega_arr, upper, lower, nominal = omega_arr[order], upper[order], lower[order], nominal[order]
    deltas = [deltas[i] for i in order]
    kc = int(np.argmax(lower))
    gamma_l = lower[kc]
    # With the interval certificate, the level it was proven at (>= every gamma_k).
    gamma_u = max(gstar, upper.max()) if (full and M.nstates) else upper.max()
    delta = deltas[kc]
    # Verification on the uncertain system itself (it should match the ascent's value).
    F = np.asarray(usys.evaluate([omega_arr[kc]], delta))[0] if M.nstates else None
    if F is not None:
        gamma_l = float(np.linalg.svd(F, compute_uv=False)[0])
        lower[kc] = gamma_l
    if intervals:
        intervals = from_nu(np.array(sorted(intervals)), dt)
    return WorstCaseGain(
        lower=float(gamma_l),
        upper=float(max(gamma_u, gamma_l)),
        critical_frequency=float(omega_arr[kc]),
        delta=delta,
        omega=omega_arr,
        lower_per_freq=lower,
        upper_per_freq=upper,
        nominal_gain=float(nominal.max()),
        certified_intervals=np.asarray(intervals, dtype=float).reshape(-1, 2),
        fully_certified=bool(full),
    )


def _certify_intervals(usys, sweep, real_data, nz, nw, omega_arr, upper, scal, lower, deltas,
                       nominal):
    """Hamiltonian interval certificate at gamma* = (1 + _INFLATION) max gamma_k."""
    A, B, C, D, dt = real_data
    ny = C.shape[0] - nz
    intervals, full = [], False

    def realisation(gstar):
        S = np.concatenate([np.ones(nz), np.full(ny, 1.0 / gstar)])
        return prepare_realisation(A, B, S[:, None] * C, S[:, None] * D, dt)

    def scaled(idx, gstar):
        out = []
        for k in idx:
            Mg = sweep.stack[k].copy()
            Mg[nz:, :] /= gstar
            out.append(Mg)
        return out

    gstar = (1 + _INFLATION) * upper.max()
    real = realisation(gstar)
    ok = [k for k in range(upper.size) if scal[k] is not None]
    intervals = _cover(real, dt, omega_arr[ok], upper[ok], [scal[k] for k in ok], 1.0,
                       scaled(ok, gstar))
    for _ in range(_MAX_ROUNDS):
        gaps = _gaps(intervals, np.inf)
        if not gaps:
            full = True
            break
        new_nu = np.array([0.5 * (a + b) if np.isfinite(b) else max(2 * a, a + 1.0) for a, b in gaps])
        new_w = from_nu(new_nu, dt)
        Mn = np.asarray(usys.frequency_response(new_w))
        level = upper.max()
        idx = []
        for nu_k, w, Mk in zip(new_nu, new_w, Mn, strict=True):
            k = sweep.add(nu_k, Mk, level * (1.0 + 0.5 * _INFLATION))
            g_k, s_k = sweep.certified(k)
            idx.append(k)
            omega_arr = np.append(omega_arr, w)
            upper, lower = np.append(upper, g_k), np.append(lower, 0.0)
            nominal = np.append(nominal, np.linalg.svd(Mk[nz:, nw:], compute_uv=False)[0])
            scal.append(s_k)
            deltas.append(None)
        if not np.all(np.isfinite(upper)):
            break
        if upper.max() > (1.0 + 0.5 * _INFLATION) * level:
            # A gap point raised the peak: it gets the tight bound of the peak, then every interval is
            # certified again at the new level.
            k = int(np.argmax(upper))
            tight = max((sweep.gam[j] for j in sweep.polished), default=0.0)
            if k not in sweep.polished and upper[k] > (1.0 + _POLISH_TOL) * tight:
                sweep.polished.add(k)
                sweep.peak_solve(k)
                upper[k], scal[k] = sweep.certified(k)
            gstar = (1 + _INFLATION) * upper.max()
            real = realisation(gstar)
            ok = [k for k in range(upper.size) if scal[k] is not None]
            intervals = _cover(real, dt, omega_arr[ok], upper[ok], [scal[k] for k in ok], 1.0,
                               scaled(ok, gstar))
        else:
            intervals += _cover(real, dt, omega_arr[idx], upper[idx], [scal[k] for k in idx], 1.0,
                                scaled(idx, gstar))
    return intervals, full, gstar, upper, scal, omega_arr, lower, deltas, nominal


def _destabilising(rs_solver, Mj, idx, nz, nw, n_thorough=_N_THOROUGH):
    """(k, mu_lower, delta) of the first frequency in idx with a verified mu lower bound >= 1.

    Quick power iterations everywhere, then at the first ``n_thorough`` frequencies the real-
    eigenvalue searches (with a random start): on the real-dominated structures of the pipeline the
    power iteration alone can stay far below mu (0.2 against 3.87 measured on M(alpha = 1)).
    """
    for rank, k in enumerate(idx):
        M11 = Mj[int(k)][:nz, :nw]
        lo, d = rs_solver.lower(M11, quick=True)
        if lo < 1.0 and rank < n_thorough:
            lo, d = rs_solver.lower(M11, quick=False)
        if lo >= 1.0:
            return int(k), lo, d
    return None


def _unbounded(omega_arr, Mj, nominal, k, mu_lo, delta):
    """Result for a loop that a perturbation of size 1 / mu_lo <= 1 destabilises."""
    nf = omega_arr.size
    lower = np.zeros(nf)
    lower[k] = np.inf
    return WorstCaseGain(
        lower=np.inf,
        upper=np.inf,
        critical_frequency=float(omega_arr[k]),
        delta=delta,
        omega=omega_arr,
        lower_per_freq=lower,
        upper_per_freq=np.full(nf, np.inf),
        nominal_gain=float(nominal.max()),
        certified_intervals=np.zeros((0, 2)),
        fully_certified=False,
    )
