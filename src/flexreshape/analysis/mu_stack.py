"""D-G upper bound for a whole frequency stack at once: batched objective, one BFGS per matrix.

The single-matrix optimisation of :mod:`mu_upper` spends most of its time in the Python overhead
around one 32 x 32 eigenvalue decomposition per objective evaluation. Here the same objective (the
log-sum-exp smoothing of lambda_max of the scaled matrix, same parameters, gauge and normalisation)
is evaluated for every not-yet-converged matrix of the stack in one batched call (batched inverse,
products and ``eigh`` over the first axis), and BFGS runs with one state per matrix: its own step,
weak-Wolfe line search, inverse Hessian and stopping test.

Warm starts along frequency come from a coarse-to-fine order: every ``_COARSE``-th matrix is solved
from its Osborne start with the full smoothing continuation; the matrices halfway between solved ones
then start from the best of their solved neighbours' scalings, the interpolation between them, and
their own Osborne start, with one smoothing stage, and so on down to spacing one. Then matrices
whose bound is a local bump or dip over frequency get a cold start too, and each matrix is handed its
neighbours' final scalings where those are better and re-optimised from them.

References: as :mod:`mu_upper`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["StackUpperSolver"]

# Coarse-to-fine order: spacing of the cold-started matrices (a power of two). Measured on the
# 1000-point benchmark stack (with the bump treatment below): 94 evaluations per point at 16, 88 at
# 32, 87 at 64, with bounds within 0.1 % of each other at every point.
_COARSE = 32
# Cold start of the coarse matrices: the full smoothing continuation of mu_upper, with stages stopped
# once _COLD_WINDOW iterations gain less than _COLD_STALL (relative).
_TAUS = (3e-2, 1e-2, 3e-3, 1e-3)
_STAGE_ITERS = (0.15, 0.25, 0.4, 0.75)
# (1e-4 over 5 iterations costs 32 % less on the benchmark stack's resonances, but ended 0.66 % above
# the single-matrix bound on the 5 x 5 resonance of tests/analysis/test_mu_stack_batched.py.)
_COLD_STALL = 1e-5
_COLD_WINDOW = 10
_COLD_STAGES = tuple(
    (tau, frac, _COLD_STALL, _COLD_WINDOW) for tau, frac in zip(_TAUS, _STAGE_ITERS, strict=True)
)
# Warm stage (from a neighbour's scaling): tau = 1e-3, stopped once 5 iterations gain less than 1e-4
# (relative). Measured on 170 points of the benchmark stack's resonances: 171 evaluations per point
# against 270 at 1e-5 over 8 iterations, median bound +0.02 %; the interpolated start below: 129.
_WARM_STAGES = ((1e-3, 1.0, 1e-4, 5),)
# Neighbour exchange after the coarse-to-fine pass: a neighbour's scaling replaces a matrix's own
# where it is this much better, then one warm stage runs from it.
_EXCHANGE_GAIN = 1e-4
_EXCHANGE_PASSES = 10
# Local bumps of the bound over frequency get a cold start (see StackUpperSolver._settle), with the
# warm stage's looser stall test; where that start beats the warm one by more than _POLISH_GAIN
# (relative, on lambda_max), a last stage with the cold stall test finishes it.
_BUMP = 1e-3
_BUMP_STAGES = tuple((tau, frac, 1e-4, 5) for tau, frac in zip(_TAUS, _STAGE_ITERS, strict=True))
_POLISH_GAIN = 1e-3
_POLISH_STAGES = ((_TAUS[-1], _STAGE_ITERS[-1], _COLD_STALL, _COLD_WINDOW),)
_BUMP_ROUNDS = 3
_NEGLIGIBLE = 1e-9
# Weights below this in the smoothed top eigenspace are left out of the gradient.
_WEIGHT_CUT = 1e-12


class StackUpperSolver:
    """Batched D-G objective and BFGS over a stack, for the parameters of an UpperBoundSolver."""

    def __init__(self, solver):
        self.S = solver
        n = solver.n
        self.n = n
        self._ar = np.arange(n)
        # Indicator channel -> diagonal group: the gradient of the log-diagonal is a sum per group.
        self._groups = np.zeros((n, solver.n_groups))
        self._groups[self._ar, solver.diag_group] = 1.0
        # E = diag(d) + N with N strictly upper triangular; N^2 = 0 (repeated scalars of at most two
        # channels: no entry (i, j) of N continues in an entry (j, k)) gives E^-1 in closed form.
        self._nilpotent2 = not np.intersect1d(solver.off_i, solver.off_j).size

    # -- the objective, batched -----------------------------------------------------------------
    def unpack(self, X):
        S, s, n = self.S, self.S._sl, self.n
        m = X.shape[0]
        E = np.zeros((m, n, n), dtype=complex)
        logd = X[:, s[0] : s[1]][:, S.diag_group]
        E[:, self._ar, self._ar] = np.exp(logd - logd.mean(axis=1, keepdims=True))
        E[:, S.off_i, S.off_j] = X[:, s[1] : s[2]] + 1j * X[:, s[2] : s[3]]
        Gh = np.zeros((m, n, n), dtype=complex)
        Gh[:, S.g_diag, S.g_diag] = X[:, s[3] : s[4]]
        go = X[:, s[4] : s[5]] + 1j * X[:, s[5] : s[6]]
        Gh[:, S.g_i, S.g_j] = go
        Gh[:, S.g_j, S.g_i] = go.conj()
        return E, Gh

    def scaled(self, M, X):
        """(E, Ei, Gh, Mh, Q, ok): as UpperBoundSolver.scaled per matrix; ok False where not finite."""
        with np.errstate(all="ignore"):
            E, Gh = self.unpack(X)
            diag = E[:, self._ar, self._ar].real
            ok = np.all(np.isfinite(E), axis=(1, 2)) & np.all(diag > 0, axis=1)
            ok &= np.all(np.isfinite(Gh), axis=(1, 2))
            E[~ok] = np.eye(self.n)
            Gh[~ok] = 0.0
            if self._nilpotent2:
                S = self.S
                d = E[:, self._ar, self._ar].real
                Ei = np.zeros_like(E)
                Ei[:, self._ar, self._ar] = 1.0 / d
                Ei[:, S.off_i, S.off_j] = -E[:, S.off_i, S.off_j] / (d[:, S.off_i] * d[:, S.off_j])
            else:
                Ei = np.linalg.inv(E)
            Mh = E @ M @ Ei
            T = Gh @ Mh
            Q = _herm(Mh) @ Mh + 1j * (T - _herm(T))
            Q = 0.5 * (Q + _herm(Q))
            ok &= np.all(np.isfinite(Q), axis=(1, 2))
            Q[~ok] = 0.0
        return E, Ei, Gh, Mh, Q, ok

    def lam_max(self, M, X):
        """lambda_max of the scaled matrix per matrix (+inf where the scalings are not finite)."""
        Q, ok = self.scaled(M, X)[4:]
        lam = np.linalg.eigvalsh(Q)[:, -1]
        return np.where(ok, lam, np.inf)

    def objective(self, M, X, tau, scale):
        """Smoothed lambda_max / scale and its gradient, per matrix ((m,), (m, n_params))."""
        S, s = self.S, self.S._sl
        E, Ei, Gh, Mh, Q, ok = self.scaled(M, X)
        m = X.shape[0]
        with np.errstate(all="ignore"):
            lam, U = np.linalg.eigh(Q / scale[:, None, None])
            top = lam[:, -1]
            w = np.exp((lam - top[:, None]) / tau)
            sw = w.sum(axis=1)
            f = top + tau * np.log(sw)
            pi = w / sw[:, None]
            # eigh sorts ascending: the weighted eigenspace is the last k columns.
            k = max(1, int(np.max(np.sum(pi > _WEIGHT_CUT, axis=1))))
            V = U[:, :, -k:]
            pk = pi[:, -k:]
            A = _herm(Mh) + 1j * Gh  # (Mh - j Gh)^H, Gh Hermitian
            # K = Mh P A - P A Mh with P = V diag(pk) V^H, in thin products.
            B = pk[:, :, None] * (_herm(V) @ A)
            MV = Mh @ V
            BM = B @ Mh
            EMV = Ei @ MV
            EV = Ei @ V

            def L_at(r, c):
                return np.einsum("mik,mki->mi", EMV[:, r, :], B[:, :, c]) - np.einsum(
                    "mik,mki->mi", EV[:, r, :], BM[:, :, c]
                )

            def W_at(r, c):
                return np.einsum("mik,mk,mik->mi", MV[:, r, :], pk, V[:, c, :].conj())

            g = np.empty((m, S.n_params))
            Ld = L_at(self._ar, self._ar).real * E[:, self._ar, self._ar].real
            Ld = Ld - Ld.mean(axis=1, keepdims=True)
            g[:, s[0] : s[1]] = 2.0 * Ld @ self._groups
            Lt = L_at(S.off_j, S.off_i)
            g[:, s[1] : s[2]] = 2.0 * Lt.real
            g[:, s[2] : s[3]] = -2.0 * Lt.imag
            g[:, s[3] : s[4]] = -2.0 * W_at(S.g_diag, S.g_diag).imag
            Wji, Wij = W_at(S.g_j, S.g_i), W_at(S.g_i, S.g_j)
            g[:, s[4] : s[5]] = -2.0 * (Wji + Wij).imag
            g[:, s[5] : s[6]] = -2.0 * (Wji - Wij).real
            g /= scale[:, None]
        ok &= np.isfinite(f) & np.all(np.isfinite(g), axis=1)
        f = np.where(ok, f, np.inf)
        g[~ok] = 0.0
        return f, g

    # -- the optimisation -----------------------------------------------------------------------
    def minimise(self, M, X, H, stages, maxiter, stop):
        """D-G bound for each matrix of the padded stack M from the parameters X (one row each).

        ``H`` (inverse Hessians, or None rows/None for a fresh start) warm-starts BFGS; ``stages`` is
        a sequence of (tau, fraction of maxiter, stall, window); ``stop`` (beta^2 per matrix) ends a
        matrix's optimisation. Each matrix is normalised by its starting bound as in
        UpperBoundSolver.solve. Returns (lam, X, H) with lam the exact lambda_max at the final X.
        """
        s = self.S._sl
        m, p = X.shape
        lam = self.lam_max(M, X)
        X = X.copy()
        H = np.full((m, p, p), np.nan) if H is None else H.copy()
        run = np.flatnonzero(np.isfinite(lam) & (lam > stop) & (lam > 0))
        if run.size == 0 or p == 1:
            return lam, X, H
        b0 = np.sqrt(lam[run])
        t = np.ones((run.size, p))
        t[:, s[3] :] = 1.0 / b0[:, None]
        Mn = M[run] / b0[:, None, None]
        Xn = X[run] * t
        Hn = H[run] * t[:, :, None] * t[:, None, :]
        lam_n = lam[run] / b0**2
        stop_n = stop[run] / b0**2
        for tau, frac, stall, window in stages:
            live = np.flatnonzero(lam_n > stop_n)
            if live.size == 0:
                break
            scale = lam_n[live]
            iters = max(1, int(round(frac * maxiter)))
            Mk = Mn[live]

            def fg(Y, idx, Mk=Mk, scale=scale, tau=tau):
                return self.objective(Mk[idx], Y, tau, scale[idx])

            Xs, Hs = _bfgs(fg, Xn[live], Hn[live], iters, stop_n[live] / scale, stall, window)
            new = self.lam_max(Mk, Xs)
            better = new < lam_n[live]
            sel = live[better]
            Xn[sel], Hn[sel], lam_n[sel] = Xs[better], Hs[better], new[better]
        X[run] = Xn / t
        H[run] = Hn / t[:, :, None] / t[:, None, :]
        lam[run] = lam_n * b0**2
        return lam, X, H

    def solve_stack(self, M, maxiter, beta_stop):
        """Upper bounds (not yet certified) and parameters for the padded stack M, coarse to fine.

        Returns (beta, X): beta[k] = sqrt(lambda_max) of the scaled M[k] at X[k].
        """
        S = self.S
        nf = M.shape[0]
        X, _ = S.osborne_stack(M)
        lam = self.lam_max(M, X)
        if maxiter == 0 or S.n_params == 1:
            return np.sqrt(np.maximum(lam, 0.0)), X
        norms = np.linalg.norm(M, ord=2, axis=(1, 2))
        stop = np.maximum((_NEGLIGIBLE * norms) ** 2, beta_stop**2)
        H = np.full((nf, S.n_params, S.n_params), np.nan)
        spacing = _COARSE
        coarse = np.unique(np.r_[np.arange(0, nf, spacing), nf - 1])
        lam[coarse], X[coarse], H[coarse] = self.minimise(
            M[coarse], X[coarse], None, _COLD_STAGES, maxiter, stop[coarse]
        )
        done = np.zeros(nf, dtype=bool)
        done[coarse] = True
        while spacing > 1:
            spacing //= 2
            new = np.flatnonzero(~done & (np.arange(nf) % spacing == 0))
            if new.size == 0:
                continue
            solved = np.flatnonzero(done)
            pos = np.searchsorted(solved, new)
            left = solved[np.maximum(pos - 1, 0)]
            right = solved[np.minimum(pos, solved.size - 1)]
            X0, H0, lam0 = X[new], H[new], lam[new]
            for nb in (left, right):
                cand = self.lam_max(M[new], X[nb])
                better = cand < lam0
                X0[better], H0[better], lam0[better] = X[nb[better]], H[nb[better]], cand[better]
            # The neighbours' parameters interpolated (linearly in the frequency index).
            wgt = np.where(right > left, (new - left) / np.maximum(right - left, 1), 0.5)
            Xi = X[left] + wgt[:, None] * (X[right] - X[left])
            cand = self.lam_max(M[new], Xi)
            better = cand < lam0
            X0[better], lam0[better] = Xi[better], cand[better]
            lam[new], X[new], H[new] = self.minimise(
                M[new], X0, H0, _WARM_STAGES, maxiter, stop[new]
            )
            done[new] = True
        self._settle(M, X, H, lam, stop, maxiter)
        return np.sqrt(np.maximum(lam, 0.0)), X

    def _settle(self, M, X, H, lam, stop, maxiter):
        """Cold starts at local bumps of the bound over frequency, then neighbour exchanges.

        A warm start can stall above the optimum where the scalings change fast; along frequency
        that shows as a bound above the geometric mean of its neighbours' by more than _BUMP (true
        peaks of mu do too, and get the cold start as well). Measured on the benchmark stack: of
        the 249 points that are bumps at 5e-4, the cold start lowers 37 by more than 0.1 % (up to
        1.1 %), and 36 of those are bumps at 1e-3 as well. The cold start runs with the warm stage's
        stall test (41 instead of 65 evaluations per point of the stack) and is finished with the
        cold one only where it wins. A cold start that improves a point then reaches its neighbours
        by the exchanges.
        """
        nf = M.shape[0]
        cold = np.zeros(nf, dtype=bool)
        for _ in range(_BUMP_ROUNDS):
            beta = np.sqrt(np.maximum(lam, 0.0))
            bump = np.zeros(nf, dtype=bool)
            if nf >= 3:
                with np.errstate(invalid="ignore", divide="ignore"):
                    mid = np.sqrt(beta[:-2] * beta[2:])
                    bump[1:-1] = np.abs(np.log(beta[1:-1] / mid)) > np.log1p(_BUMP)
            rows = np.flatnonzero(bump & ~cold & (lam > stop))
            if rows.size:
                cold[rows] = True
                Xc, _ = self.S.osborne_stack(M[rows])
                lc, Xc, Hc = self.minimise(M[rows], Xc, None, _BUMP_STAGES, maxiter, stop[rows])
                won = np.flatnonzero(lc < (1.0 - _POLISH_GAIN) * lam[rows])
                if won.size:
                    lc[won], Xc[won], Hc[won] = self.minimise(
                        M[rows[won]], Xc[won], Hc[won], _POLISH_STAGES, maxiter, stop[rows[won]]
                    )
                better = lc < lam[rows]
                sel = rows[better]
                lam[sel], X[sel], H[sel] = lc[better], Xc[better], Hc[better]
            moved = 0
            for _ in range(_EXCHANGE_PASSES):
                got = self._exchange(M, X, H, lam, stop, maxiter, _WARM_STAGES)
                moved += got
                if got == 0:
                    break
            if rows.size == 0 and moved == 0:
                break

    def _exchange(self, M, X, H, lam, stop, maxiter, stages):
        """Hand each matrix its neighbours' scalings where better; re-optimise there (in place)."""
        nf = M.shape[0]
        if nf < 2:
            return 0
        idx = np.arange(nf)
        X0, H0, lam0 = X.copy(), H.copy(), lam.copy()
        moved = np.zeros(nf, dtype=bool)
        for nb in (np.maximum(idx - 1, 0), np.minimum(idx + 1, nf - 1)):
            cand = self.lam_max(M, X[nb])
            better = (cand < (1.0 - _EXCHANGE_GAIN) * lam0) & (lam0 > stop)
            X0[better], H0[better], lam0[better] = X[nb[better]], H[nb[better]], cand[better]
            moved |= better
        sel = np.flatnonzero(moved)
        if sel.size:
            lam[sel], X[sel], H[sel] = self.minimise(
                M[sel], X0[sel], H0[sel], stages, maxiter, stop[sel]
            )
        return sel.size

    def worst_directions(self, M, X):
        """Power-iteration start (b, w) per matrix from the D-G worst direction (see MuSolver)."""
        E, Ei, Gh, Mh, Q, ok = self.scaled(M, X)
        u = np.linalg.eigh(Q)[1][:, :, -1]
        b = np.einsum("mij,mj->mi", Ei, u)
        w = np.einsum(
            "mji,mj->mi", E.conj(), np.einsum("mij,mj->mi", E, np.einsum("mij,mj->mi", M, b))
        )
        nb = np.linalg.norm(b, axis=1)
        nw = np.linalg.norm(w, axis=1)
        ok &= (nb > 0) & (nw > 0) & np.isfinite(nb) & np.isfinite(nw)
        return b / np.where(ok, nb, 1.0)[:, None], w / np.where(ok, nw, 1.0)[:, None], ok


def _herm(A):
    return np.conj(np.swapaxes(A, -1, -2))


def _bfgs(fg, X, H, maxiter, f_stop, stall, window):
    """BFGS with a weak-Wolfe bisection line search, one state per row of X (see mu_upper._bfgs).

    ``fg(Y, idx)`` evaluates rows ``idx`` at the parameters Y. ``H`` rows that are NaN start fresh
    (identity / ||g||, replaced by the first secant scaling). A row stops after ``maxiter``
    iterations, at f <= f_stop, when the last ``window`` iterations decreased f by less than
    ``stall * |f|``, at a negligible step, or when its line search finds no decrease.
    """
    m, p = X.shape
    X = X.copy()
    H = H.copy()
    all_idx = np.arange(m)
    f, g = fg(X, all_idx)
    eye = np.eye(p)
    fresh = ~np.all(np.isfinite(H), axis=(1, 2))
    gn = np.maximum(np.linalg.norm(g, axis=1), 1e-300)
    H[fresh] = eye / gn[fresh, None, None]
    hist = np.full((maxiter + 1, m), np.inf)
    hist[0] = f
    active = np.isfinite(f) & (f > f_stop)
    for it in range(maxiter):
        act = np.flatnonzero(active)
        if act.size == 0:
            break
        Ha, ga = H[act], g[act]
        P = -np.einsum("mij,mj->mi", Ha, ga)
        gp = np.einsum("mi,mi->m", ga, P)
        bad = ~(gp < 0)
        if bad.any():
            gnb = np.maximum(np.linalg.norm(ga[bad], axis=1), 1e-300)
            Ha[bad] = eye / gnb[:, None, None]
            P[bad] = -ga[bad] / gnb[:, None]
            gp[bad] = np.einsum("mi,mi->m", ga[bad], P[bad])
            fresh[act[bad]] = True
        na = act.size
        a = np.ones(na)
        lo = np.zeros(na)
        hi = np.full(na, np.inf)
        searching = np.ones(na, dtype=bool)
        f1 = np.full(na, np.inf)
        g1 = np.zeros((na, p))
        arm = np.zeros(na, dtype=bool)
        arm_a, arm_f, arm_g = np.zeros(na), np.full(na, np.inf), np.zeros((na, p))
        fa = f[act]
        for _ in range(30):
            tr = np.flatnonzero(searching)
            if tr.size == 0:
                break
            ft, gt = fg(X[act[tr]] + a[tr, None] * P[tr], act[tr])
            f1[tr], g1[tr] = ft, gt
            dec = ft <= fa[tr] + 1e-4 * a[tr] * gp[tr]
            curv = np.einsum("mi,mi->m", gt, P[tr]) < 0.9 * gp[tr]
            up = tr[~dec]
            hi[up] = a[up]
            grow = tr[dec & curv]
            lo[grow] = a[grow]
            arm[grow] = True
            arm_a[grow], arm_f[grow], arm_g[grow] = a[grow], ft[dec & curv], gt[dec & curv]
            reached = grow[ft[dec & curv] <= f_stop[act[grow]]]
            accept = tr[dec & ~curv]
            searching[accept] = False
            searching[reached] = False
            nxt = np.flatnonzero(searching)
            a[nxt] = np.where(np.isfinite(hi[nxt]), 0.5 * (lo[nxt] + hi[nxt]), 2.0 * lo[nxt])
        # A search that did not end takes its last sufficient decrease, or stops the row.
        unfinished = np.flatnonzero(searching)
        use = unfinished[arm[unfinished]]
        a[use], f1[use], g1[use] = arm_a[use], arm_f[use], arm_g[use]
        ok = np.ones(na, dtype=bool)
        ok[unfinished[~arm[unfinished]]] = False
        active[act[~ok]] = False
        # The update runs on all rows of the active set at once, with zero steps where a row's
        # search failed (copying (m, p, p) stacks by fancy indexing costs as much as an evaluation).
        Sv = np.where(ok[:, None], a[:, None] * P, 0.0)
        Y = np.where(ok[:, None], g1 - ga, 0.0)
        sy = np.einsum("mi,mi->m", Sv, Y)
        sel = np.flatnonzero(ok)
        rows = act[sel]
        X[rows] += Sv[sel]
        f[rows], g[rows] = f1[sel], g1[sel]
        upd = ok & (sy > 0)
        fr = np.flatnonzero(upd & fresh[act])
        if fr.size:
            yy = np.einsum("mi,mi->m", Y[fr], Y[fr])
            Ha[fr] = eye * (sy[fr] / yy)[:, None, None]
            fresh[act[fr]] = False
        rho = np.where(upd, 1.0 / np.where(upd, sy, 1.0), 0.0)
        Hy = np.einsum("mij,mj->mi", Ha, Y)
        su = np.where(upd[:, None], Sv, 0.0)
        u = -rho[:, None] * Hy + (0.5 * (rho**2 * np.einsum("mi,mi->m", Y, Hy) + rho))[:, None] * su
        Ha += u[:, :, None] * su[:, None, :]
        Ha += su[:, :, None] * u[:, None, :]
        H[act] = Ha
        Sv = Sv[sel]
        hist[it + 1, rows] = f[rows]
        small = np.linalg.norm(Sv, axis=1) <= 1e-12 * np.maximum(
            1.0, np.linalg.norm(X[rows], axis=1)
        )
        reached = f[rows] <= f_stop[rows]
        stalled = np.zeros(rows.size, dtype=bool)
        if it + 1 > window:
            stalled = hist[it + 1 - window, rows] - f[rows] < stall * np.abs(f[rows])
        active[rows[small | reached | stalled]] = False
    return X, H
