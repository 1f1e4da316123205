"""Mixed real/complex structured singular value bounds with certificates: :func:`mu_bounds`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexreshape.analysis.mu_lower import continued_lower_bound, lower_bound
from flexreshape.analysis.mu_stack import StackUpperSolver
from flexreshape.analysis.mu_stack_lower import ScalarStructure, stack_power_iteration, stack_search
from flexreshape.analysis.mu_structure import parse_blk
from flexreshape.analysis.mu_upper import CERT_SLACK, UpperBoundSolver, certify
from flexreshape.errors import ArgumentError, ConvergenceError, DimensionError
from flexreshape.parallel import map_tasks
from flexreshape.threads import single_threaded_blas

__all__ = ["MuBounds", "mu_bounds", "LOWER_CHECK_TOL", "LEVEL_MARGIN"]

# A lower bound is accepted when sigma_min(I - M Delta) <= LOWER_CHECK_TOL * (1 + ||M|| ||Delta||).
LOWER_CHECK_TOL = 1e-8
# With a level of interest, a point's upper bound is refined only until it is below
# level / (1 + LEVEL_MARGIN).
LEVEL_MARGIN = 1e-2
# Along a sweep the lower bound continues the neighbour's perturbation; every _FRESH_EVERY points
# (and where the continuation finds nothing) a quick power iteration from the D-G worst direction is
# tried as well, so that a better branch of local maxima is picked up when one appears.
_FRESH_EVERY = 10
_CONTINUE_ITERS = 15
# Stack path: power iterations per start, and the limit on neighbour passes of the lower bound.
_STACK_POWER_ITERS = 60
_NEIGHBOUR_PASSES = 50
# A neighbour pass starts from a neighbour's perturbation only where its lower / upper is this much
# better, and continues from the points it raised by this much.
_PASS_GAIN = 1e-3
_CHUNK_SIZE = 100
# Above this gap after the sweep shortcuts, a point gets the full single-matrix effort as well
# (measured on 100 points of the benchmark family, every 10th of the 1000-point stack: without it the
# shortcuts ended 17 % above the full effort's upper bound and 36 % below its lower bound at two of
# the resonances).
_FULL_GAP = 0.1
# The backward pass and the neighbour passes of a stack's lower bound visit the points whose gap is
# above this.
_GAP_GOAL = 2e-3


@dataclass(frozen=True)
class MuBounds:
    """Certified bounds on mu for one matrix (floats) or a stack (arrays over the first axis).

    Attributes
    ----------
    upper : float or ndarray
        Upper bound, certified by ``D``, ``Dr``, ``G``: with ``b = upper / sqrt(1 + certificate)``,
        ``M^H D M + j (G M - M^H G^H) <= (1 + certificate) b^2 Dr = upper^2 Dr`` (Fan-Tits-Doyle),
        checked in the metric of Dr (``certificate <= CERT_SLACK``).
    lower : float or ndarray
        Lower bound; ``delta`` attains it.
    delta : ndarray, shape (..., sum(r), sum(c))
        Structured perturbation with ``sigma_max(delta) = 1 / lower`` and ``det(I - M delta) = 0``
        (zeros where ``lower == 0``).
    D : ndarray, shape (..., sum(c), sum(c))
        Hermitian positive-definite scaling on the z side (rows of M), commuting with Delta.
    G : ndarray, shape (..., sum(r), sum(c))
        Hermitian scaling, nonzero only on the real blocks.
    Dr : ndarray, shape (..., sum(r), sum(r))
        The same scaling on the w side (equal to ``D`` when every block is square).
    certificate : float or ndarray
        Relative violation, in the metric of Dr, of the inequality at ``b`` (<= CERT_SLACK).
    """

    upper: float | np.ndarray
    lower: float | np.ndarray
    delta: np.ndarray
    D: np.ndarray
    G: np.ndarray
    Dr: np.ndarray
    certificate: float | np.ndarray


def _check_matrix(M):
    try:
        M = np.asarray(M, dtype=complex)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"M must be a numeric array, got {type(M).__name__}") from exc
    if M.ndim not in (2, 3):
        raise DimensionError(f"M must be a matrix or an (n_freq, n, m) stack, got shape {M.shape}")
    if M.size == 0:
        raise DimensionError(f"M is empty (shape {M.shape})")
    if not np.all(np.isfinite(M)):
        raise ArgumentError("M contains NaN or Inf")
    return M


def _check_options(seed, maxiter):
    """``maxiter``: an integer >= 0 (0: the Osborne bound alone); ``seed``: what seeds a Generator."""
    if isinstance(maxiter, bool) or not isinstance(maxiter, (int, np.integer)):
        raise TypeError(
            f"maxiter must be an integer >= 0, got {type(maxiter).__name__} {maxiter!r}"
        )
    if maxiter < 0:
        raise ArgumentError(f"maxiter must be an integer >= 0, got {maxiter}")
    if seed is None or isinstance(seed, (np.random.Generator, np.random.SeedSequence)):
        return int(maxiter)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(
            f"seed must be a non-negative integer, a numpy Generator or SeedSequence, or None, "
            f"got {type(seed).__name__} {seed!r}"
        )
    if seed < 0:
        raise ArgumentError(f"seed must be a non-negative integer, got {seed}")
    return int(maxiter)


def _certified_upper(M, st, beta, Dp, Gp):
    """Original-coordinate scalings and the smallest beta >= beta that passes the certificate."""
    zi, wi = st.z_index, st.w_index
    Dc = Dp[np.ix_(zi, zi)]
    Dr = Dp[np.ix_(wi, wi)]
    G = Gp[np.ix_(wi, zi)]
    viol = certify(M, Dc, Dr, G, beta)
    tries = 0
    while viol > CERT_SLACK:
        # Rounding in the scaled coordinates: raise beta until the original inequality holds.
        beta = beta * (1.0 + max(viol, 1e-12)) + 1e-300
        viol = certify(M, Dc, Dr, G, beta)
        tries += 1
        if tries > 60:
            raise ConvergenceError("could not certify the upper bound (ill-conditioned scalings)")
    # X <= viol beta^2 Dr gives mu <= beta sqrt(1 + viol): the returned bound includes it.
    return beta * np.sqrt(1.0 + max(viol, 0.0)), Dc, Dr, G, viol


def _verified_lower(M, st, lam, Qp):
    n_r, n_c = st.shape[1], st.shape[0]
    if lam <= 0:
        return 0.0, np.zeros((n_r, n_c), dtype=complex)
    delta = st.unpad_delta(Qp) / lam
    smax = np.linalg.svd(delta, compute_uv=False)[0]
    resid = np.linalg.svd(np.eye(M.shape[0]) - M @ delta, compute_uv=False)[-1]
    ok = abs(smax * lam - 1.0) <= 1e-9 and resid <= LOWER_CHECK_TOL * (
        1.0 + np.linalg.norm(M, 2) * smax
    )
    if not ok:
        return 0.0, np.zeros((n_r, n_c), dtype=complex)
    return float(1.0 / smax), delta


class MuSolver:
    """Bounds for a sequence of matrices with one structure (warm starts between neighbours)."""

    def __init__(self, st, seed=0, maxiter=400, n_starts=3, search_starts=3):
        self.st = st
        self.search_starts = search_starts
        self.upper_solver = UpperBoundSolver(st)
        self.rng = np.random.default_rng(seed)
        self.maxiter = maxiter
        self.n_starts = n_starts
        self.x = None
        self.H = None
        self.Q = None  # padded lower-bound perturbation of the previous matrix (||Q|| = 1)
        self.swept = False  # did bounds() take the sweep shortcuts at the last matrix?
        self._since_fresh = 0

    @single_threaded_blas
    def upper(self, M, maxiter=None, warm=True, beta_stop=0.0, sweep=False):
        Mp = self.st.pad(M)
        # A warm start carried from a neighbouring frequency can drift to scalings that overflow;
        # then the same matrix is solved again from the cold (Osborne) start.
        for use_warm in (True, False) if warm else (False,):
            beta, x, H = self.upper_solver.solve(
                Mp,
                self.x if use_warm else None,
                self.H if use_warm else None,
                self.maxiter if maxiter is None else maxiter,
                beta_stop,
                sweep,
            )
            with np.errstate(over="ignore", invalid="ignore"):
                Dp, Gp = self.upper_solver.scalings(x)
            if np.isfinite(beta) and np.all(np.isfinite(Dp)) and np.all(np.isfinite(Gp)):
                break
            self.x = self.H = None
        else:
            # Both optimisations diverged: the Osborne (D-only) scaling they start from is still a
            # valid, if looser, certified bound.
            x = self.upper_solver.osborne_start(Mp)
            H = None
            beta = float(np.sqrt(max(self.upper_solver.lam_max(Mp, x), 0.0)))
            Dp, Gp = self.upper_solver.scalings(x)
            if not (np.isfinite(beta) and np.all(np.isfinite(Dp)) and np.all(np.isfinite(Gp))):
                raise ConvergenceError("the D-G scalings are not finite, even Osborne's")
        self.x, self.H = x, H
        return _certified_upper(M, self.st, beta, Dp, Gp)

    def _upper_start(self, Mp):
        """Power-iteration start from the worst direction of the current D-G scaling.

        At the D-G optimum the top eigenvector u of the scaled matrix gives the right vector
        b = E^-1 u and the left vector w = E^H E M b (Young–Doyle use the same link between bounds).
        """
        if self.x is None:
            return ()
        S = self.upper_solver
        E, Ei, Gh, Mh, Q = S.scaled(Mp, self.x)
        if not np.all(np.isfinite(Q)):
            return ()
        u = np.linalg.eigh(Q)[1][:, -1]
        b = Ei @ u
        w = E.conj().T @ (E @ (Mp @ b))
        nb, nw = np.linalg.norm(b), np.linalg.norm(w)
        return ((b / nb, w / nw),) if nb > 0 and nw > 0 else ()

    @single_threaded_blas
    def lower(self, M, quick=False, search_starts=None):
        """Verified lower bound; ``quick`` uses one start and short power/search iterations.

        ``search_starts`` overrides the number of random real-eigenvalue searches (thorough only).
        """
        if quick:
            lam, Qp = lower_bound(self.st.pad(M), self.st, self.rng, 1, iters=60, search_iters=12)
        else:
            Mp = self.st.pad(M)
            lam, Qp = lower_bound(
                Mp,
                self.st,
                self.rng,
                self.n_starts,
                extra=self._upper_start(Mp),
                search_starts=self.search_starts if search_starts is None else search_starts,
            )
        return self._keep(M, lam, Qp)

    def _keep(self, M, lam, Qp):
        lo, delta = _verified_lower(M, self.st, lam, Qp)
        self.Q = Qp if lo > 0 else None
        return lo, delta

    @single_threaded_blas
    def lower_along_sweep(self, M):
        """Verified lower bound continuing the previous matrix's perturbation (see _FRESH_EVERY)."""
        Mp = self.st.pad(M)
        best = (
            None if self.Q is None else continued_lower_bound(Mp, self.st, self.Q, _CONTINUE_ITERS)
        )
        self._since_fresh += 1
        if best is None or self._since_fresh >= _FRESH_EVERY:
            self._since_fresh = 0
            cand = lower_bound(
                Mp, self.st, self.rng, 1, iters=60, search_iters=12, extra=self._upper_start(Mp)
            )
            if best is None or cand[0] > best[0]:
                best = cand
        return self._keep(M, *best)

    def bounds(self, M, beta_stop=0.0):
        """Upper and lower bound for the next matrix of a sweep (warm-started from the previous one).

        The smooth-sweep shortcuts (one smoothing stage, lower bound by continuation) are taken only
        where the previous matrix's scaling beats the Osborne start at this one, i.e. where the two
        are neighbours in fact; elsewhere the full optimisation and the thorough lower bound run. A
        point certified below ``beta_stop`` gets no lower bound (0, a zero perturbation).

        Where the shortcuts leave a gap upper / lower - 1 above _FULL_GAP (a resonance between two
        points of a coarse grid, where the previous point's scaling and perturbation are poor
        starts), the full single-matrix effort (cold start) runs too and the better of each bound
        is kept.

        Returns (upper, Dc, Dr, G, certificate, lower, delta).
        """
        up = self.upper(M, beta_stop=beta_stop, sweep=True)
        self.swept = self.upper_solver.warm_used
        if beta_stop > 0 and up[0] <= beta_stop:
            self.Q = None
            return (*up, 0.0, np.zeros((self.st.shape[1], self.st.shape[0]), dtype=complex))
        if not self.swept:
            return (*up, *self.lower(M))
        lo = self.lower_along_sweep(M)
        if lo[0] >= up[0] / (1.0 + _FULL_GAP):
            return (*up, *lo)
        x1, H1, Q1 = self.x, self.H, self.Q
        # cold: a warm start (one stage or the full warm budget) can stall well above the optimum
        up2 = self.upper(M, warm=False, beta_stop=beta_stop)
        if up2[0] < up[0]:
            up, x1, H1 = up2, self.x, self.H
        self.x, self.H = x1, H1
        lo2 = self.lower(M)
        if lo2[0] >= lo[0]:
            lo, Q1 = lo2, self.Q
        self.Q = Q1
        return (*up, *lo)


def _check_level(level):
    if level is None:
        return 0.0
    if isinstance(level, bool) or not isinstance(level, (int, float, np.integer, np.floating)):
        raise TypeError(f"level must be a positive number or None, got {type(level).__name__}")
    if not (np.isfinite(level) and level > 0):
        raise ArgumentError(f"level must be a positive finite number or None, got {level}")
    return float(level) / (1.0 + LEVEL_MARGIN)


def _check_chunk_size(chunk_size):
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)):
        raise TypeError(f"chunk_size must be an integer >= 1, got {type(chunk_size).__name__}")
    if chunk_size < 1:
        raise ArgumentError(f"chunk_size must be an integer >= 1, got {chunk_size}")
    return int(chunk_size)


def _chunk_seeds(seed, n):
    """One seed per chunk, fixed before any chunk runs (the same wherever the chunks run).

    The first chunk gets ``seed`` itself, so a stack of one chunk is seeded as before chunking.
    """
    if n == 1:
        return [seed]
    if isinstance(seed, np.random.Generator):
        return [seed, *seed.spawn(n - 1)]
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return [seed, *ss.spawn(n - 1)]


@single_threaded_blas
def _single_bounds(task):
    """Bounds for one matrix (a stack of one): the full single-matrix effort of MuSolver.bounds."""
    M, blk, seed, maxiter, beta_stop = task
    solver = MuSolver(parse_blk(blk, M.shape[-2:]), seed=seed, maxiter=maxiter)
    return tuple(np.array([v]) for v in solver.bounds(M[0], beta_stop))


def _certified_point(M, st, S, beta, x):
    """Certified upper bound at one matrix of a stack from its batched D-G parameters x.

    Where the parameters give non-finite scalings, the Osborne start (a valid, looser bound) is
    certified instead, as in :meth:`MuSolver.upper`.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        Dp, Gp = S.scalings(x)
    if not (np.isfinite(beta) and np.all(np.isfinite(Dp)) and np.all(np.isfinite(Gp))):
        Mp = st.pad(M)
        x = S.osborne_start(Mp)
        beta = float(np.sqrt(max(S.lam_max(Mp, x), 0.0)))
        Dp, Gp = S.scalings(x)
        if not (np.isfinite(beta) and np.all(np.isfinite(Dp)) and np.all(np.isfinite(Gp))):
            raise ConvergenceError("the D-G scalings are not finite, even Osborne's")
    return _certified_upper(M, st, beta, Dp, Gp)


def _stack_lower(M, st, S, X, up, beta_stop):
    """Verified lower bounds for a stack of a scalar-block structure, batched (mu_stack_lower).

    Power iteration from the top singular pair and from the D-G worst direction of the final
    scalings X, each followed by the real-eigenvalue search; then neighbour passes: a point whose
    neighbour holds a relatively better bound (lower / upper) searches again from the neighbour's
    perturbation, until no bound improves (the continuation along frequency, in both directions).
    Returns (lower, deltas), deltas None where the bound is 0.
    """
    nf = M.shape[0]
    lo = np.zeros(nf)
    deltas = [None] * nf
    need = np.flatnonzero(up > beta_stop) if beta_stop > 0 else np.arange(nf)
    if need.size == 0:
        return lo, deltas
    ss = ScalarStructure(st)
    Mp = st.pad(M)
    d_best = np.ones((nf, st.n), dtype=complex)
    val = np.zeros(nf)

    def search(rows, d0, iters):
        got, d = stack_search(ss, Mp[rows], d0, iters)
        nq = np.max(np.abs(d), axis=1)
        got = np.where(nq > 0, got / np.where(nq > 0, nq, 1.0), 0.0)
        d = d / np.where(nq > 0, nq, 1.0)[:, None]
        better = np.flatnonzero(got > val[rows])
        gained = []
        for i in better:
            k = rows[i]
            lk, dk = _verified_lower(M[k], st, got[i], np.diag(d[i]))
            if lk > lo[k]:
                if lk > (1.0 + _PASS_GAIN) * lo[k]:
                    gained.append(k)
                lo[k], deltas[k], val[k], d_best[k] = lk, dk, got[i], d[i]
        return np.array(gained, dtype=int)

    Mn = Mp[need]
    U, _, Vh = np.linalg.svd(Mn)
    b, w, _ = StackUpperSolver(S).worst_directions(Mn, X[need])
    for b0, w0 in ((Vh[:, 0].conj(), U[:, :, 0]), (b, w)):
        search(need, stack_power_iteration(ss, Mn, b0, w0, _STACK_POWER_ITERS), _CONTINUE_ITERS)
    needed = np.zeros(nf, dtype=bool)
    needed[need] = True
    changed = need
    for _ in range(_NEIGHBOUR_PASSES):
        if changed.size == 0:
            break
        ratio = np.where(up > 0, lo / np.where(up > 0, up, 1.0), 0.0)
        rows, starts = [], []
        for j in changed:
            for k in (j - 1, j + 1):
                if (
                    0 <= k < nf
                    and needed[k]
                    and ratio[j] > (1.0 + _PASS_GAIN) * ratio[k]
                    and (lo[k] < up[k] / (1.0 + _GAP_GOAL))
                ):
                    rows.append(k)
                    starts.append(d_best[j])
        if not rows:
            break
        changed = np.unique(search(np.array(rows), np.array(starts), _CONTINUE_ITERS))
    return lo, deltas


@single_threaded_blas
def _bounds_chunk(task):
    """Bounds for consecutive matrices; one task of mu_bounds.

    Upper bounds: batched D-G optimisation over the chunk (:mod:`flexreshape.analysis.mu_stack`),
    each certified as for one matrix. Lower bounds: batched for structures of scalar blocks
    (:func:`_stack_lower`); with full blocks, a forward pass continuing the previous matrix's
    perturbation (:meth:`MuSolver.lower_along_sweep`, its power iteration started from the D-G worst
    direction of the batched scalings), then a backward pass (see below).
    """
    M, blk, seed, maxiter, beta_stop = task
    st = parse_blk(blk, M.shape[-2:])
    solver = MuSolver(st, seed=seed, maxiter=maxiter)
    S = solver.upper_solver
    beta, X = StackUpperSolver(S).solve_stack(st.pad(M), maxiter, beta_stop)
    no_delta = np.zeros((st.shape[1], st.shape[0]), dtype=complex)
    if all(b.kind != "full" for b in st.blocks):
        out = [[*_certified_point(Mk, st, S, float(beta[k]), X[k])] for k, Mk in enumerate(M)]
        up = np.array([o[0] for o in out])
        lo, delta = _stack_lower(M, st, S, X, up, beta_stop)
        for k, o in enumerate(out):
            o.extend([lo[k], delta[k] if delta[k] is not None else no_delta])
        return tuple(np.array([o[i] for o in out]) for i in range(7))
    out, Qs = [], []
    for k, Mk in enumerate(M):
        up = _certified_point(Mk, st, S, float(beta[k]), X[k])
        if beta_stop > 0 and up[0] <= beta_stop:
            solver.Q = None
            out.append([*up, 0.0, no_delta])
        else:
            solver.x, solver.H = X[k], None
            out.append([*up, *solver.lower_along_sweep(Mk)])
        Qs.append(solver.Q)
    # Backward pass: the continuation runs forward in frequency, so a better branch of local maxima
    # found at one point reaches only the points after it; one pass from the end takes it back
    # (measured with the sweep of the previous code on 100 points at the benchmark stack's
    # resonances: 88 lower bounds raised, by up to 39 %).
    for k in range(len(out) - 2, -1, -1):
        o = out[k]
        if Qs[k + 1] is None or o[0] <= beta_stop or o[5] >= o[0] / (1.0 + _GAP_GOAL):
            continue
        cand = continued_lower_bound(st.pad(M[k]), st, Qs[k + 1], _CONTINUE_ITERS)
        if cand is None or not cand[0] > o[5]:
            continue
        lo, delta = _verified_lower(M[k], st, *cand)
        if lo > o[5]:
            o[5], o[6], Qs[k] = lo, delta, cand[1]
    return tuple(np.array([o[i] for o in out]) for i in range(7))


@single_threaded_blas
def mu_bounds(M, blk, *, seed=0, maxiter=400, level=None, executor=None, chunk_size=_CHUNK_SIZE):
    """Upper and lower bounds on the mixed structured singular value mu(M), with certificates.

    Parameters
    ----------
    M : array_like, shape (sum(c), sum(r)) or (n_freq, sum(c), sum(r))
        Complex matrix, or a stack of them (e.g. M11(j w) over a frequency grid; consecutive matrices
        warm-start each other, so order the stack by frequency).
    blk : array_like of int, shape (n_blocks, 2)
        Block structure in the MATLAB ``mussv`` convention: ``[-k, 0]`` real scalar repeated k times,
        ``[k, 0]`` complex scalar repeated k times, ``[r, c]`` full complex r x c block.
    seed : int >= 0, numpy Generator or SeedSequence, or None, optional
        Seed of the random restarts of the lower-bound power iteration (one matrix, and stacks of
        structures with full blocks; the batched lower bound of a stack has no random starts).
    maxiter : int >= 0, optional
        Iterations of the upper-bound optimisation (per matrix); 0 gives the Osborne (D-only)
        bound of the starting point.
    level : float > 0, optional
        Level of interest (e.g. 1 for a robust-stability test): the upper bound at a matrix is
        refined only until it is certified below ``level / (1 + LEVEL_MARGIN)`` (LEVEL_MARGIN = 1 %),
        and such a matrix gets no lower bound (``lower`` 0, ``delta`` zero): mu < level is proven
        there. Matrices above that stay fully refined.
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the chunks of a stack run (:func:`flexreshape.parallel.map_tasks`); the results do not
        depend on it.
    chunk_size : int >= 1, optional
        Consecutive matrices per task, solved together (warm starts run within a chunk). The
        results depend on it (not on the executor).

    Returns
    -------
    MuBounds
        ``upper`` is certified by (D, G): the matrix inequality is checked at ``upper`` before it is
        returned (relative slack ``CERT_SLACK`` = 1e-9 for rounding). ``lower`` is attained by
        ``delta``: ``sigma_max(delta) = 1 / lower`` and ``sigma_min(I - M delta)`` is at rounding level
        (``LOWER_CHECK_TOL``).

    Raises
    ------
    DimensionError
        If M is not a matrix or a stack of matrices, is empty, or does not fit ``blk``.
    ArgumentError
        If M has NaN/Inf, ``maxiter`` or ``seed`` is negative, ``level`` is not positive and finite,
        or ``chunk_size`` < 1.
    TypeError
        If M is not numeric, ``maxiter`` or ``chunk_size`` is not an integer, ``level`` is not a
        number, or ``seed`` is not an integer, Generator, SeedSequence or None.
    ConvergenceError
        If the D-G scalings cannot be made finite or the upper bound cannot be certified.

    Notes
    -----
    Upper bound: the Fan–Tits–Doyle D–G scaling bound, minimised directly on its eigenvalue form
    (:mod:`flexreshape.analysis.mu_upper`), from an Osborne-balancing start; it is the LMI optimum up
    to the optimiser's convergence (measured gap in ``docs/analysis.md``). For at most three full
    complex blocks it equals mu (Doyle 1982). Lower bound: power iteration (restarts and a start from
    the D-G worst direction) and a real-eigenvalue local search from its result and from 3 random
    structured perturbations (:mod:`flexreshape.analysis.mu_lower`). The optimisation is normalised by
    the starting bound and its scalings are gauge-fixed (mean log D = 0), see ``docs/analysis.md``.

    A stack is solved a chunk at a time, every chunk at once (:mod:`flexreshape.analysis.mu_stack`):
    the same D-G objective evaluated for all its not-yet-converged matrices in one batched call,
    with one BFGS state per matrix. Warm starts run coarse to fine along frequency (every 32nd
    matrix cold; the matrices between solved ones start from their neighbours' scalings or their
    interpolation, with one smoothing stage), then matrices whose bound is a local bump or dip over
    frequency get a cold start as well, and neighbours' better scalings are handed on. The lower
    bound, for structures of scalar blocks (:mod:`flexreshape.analysis.mu_stack_lower`): power
    iteration from the top singular pair and from the D-G worst direction and the real-eigenvalue
    search, batched over the chunk, then neighbour passes that restart the search from a
    neighbour's perturbation where that neighbour's bound is relatively better; with full blocks,
    the sequential continuation of :class:`MuSolver` (forward and backward). Every bound is
    certified as for one matrix (``docs/performance.md`` has the measured cost and gaps).

    References
    ----------
    J. C. Doyle, "Analysis of feedback systems with structured uncertainties", IEE Proc. D 129, 1982.
    M. K. H. Fan, A. L. Tits, J. C. Doyle, "Robustness in the presence of mixed parametric uncertainty
    and unmodeled dynamics", IEEE TAC 36(1), 1991.
    P. M. Young, J. C. Doyle, "A lower bound for the mixed mu problem", IEEE TAC 42(1), 1997.
    A. Packard, J. C. Doyle, "The complex structured singular value", Automatica 29(1), 1993.
    """
    maxiter = _check_options(seed, maxiter)
    beta_stop = _check_level(level)
    chunk_size = _check_chunk_size(chunk_size)
    M = _check_matrix(M)
    parse_blk(blk, M.shape[-2:])
    stack = M if M.ndim == 3 else M[None]
    starts = range(0, stack.shape[0], chunk_size)
    seeds = _chunk_seeds(seed, len(starts))
    tasks = [
        (stack[i : i + chunk_size], blk, s, maxiter, beta_stop)
        for i, s in zip(starts, seeds, strict=True)
    ]
    if M.ndim == 2:
        parts = [_single_bounds(tasks[0])]
    else:
        parts = map_tasks(_bounds_chunk, tasks, executor)
    up, Dc, Dr, G, cert, lo, delta = (np.concatenate([p[i] for p in parts]) for i in range(7))
    # mu >= lower always; an upper bound below a verified lower bound can only be rounding.
    up = np.maximum(up, lo)
    fields = dict(upper=up, lower=lo, delta=delta, D=Dc, G=G, Dr=Dr, certificate=cert)
    if M.ndim == 2:
        fields = {k: (float(v[0]) if v.ndim == 1 else v[0]) for k, v in fields.items()}
    return MuBounds(**fields)
