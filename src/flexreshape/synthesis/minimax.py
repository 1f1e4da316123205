"""Minimax steps for a max of smooth pieces: the QP model of Apkarian & Noll, with proximity control.

The H-infinity objective ``f(x) = max_i ||T_i(x)||_inf = max_i max_w sigma_max(T_i(x, jw))`` is, near
``x``, the maximum of finitely many smooth *pieces* ``f_k`` (one per active plant and active peak
frequency). BFGS sees only one gradient at a time and zig-zags across the kinks where pieces cross;
the step here uses all of them at once (Apkarian & Noll 2006, §4; Polak's and Kiwiel's minimax
methods; the tangent QP of ``systune``):

    min_{d, t}  t + 0.5 d' H d    s.t.   f_k + g_k' d <= t   for every piece k,

with ``H = B + mu I``: ``B`` a damped-BFGS model of the Hessian of the Lagrangian
``sum_k lambda_k f_k`` and ``mu`` a proximity (trust-region) parameter. Its dual is a convex QP on
the unit simplex, ``min_l 0.5 l' G' H^-1 G l - f' l`` (``G = [g_k]``), with ``d = -H^-1 G l``; it is
small (tens to a few hundred pieces) and solved exactly by the active-set method of
:func:`simplex_qp`. The trial ``x + d`` is accepted when the true max decreases by at least
``c1`` times the predicted decrease ``f(x) - max_k (f_k + g_k' d)`` (Armijo in trust-region form).
Otherwise (a *null step*) the piece that was found too large at the trial point is added to the
model at ``x`` (a cutting plane in the sense of bundle methods: the frequency set is enriched where
the model was wrong) and ``mu`` grows, which shortens the step and turns it towards the
minimum-norm element of the convex hull of the gradients (steepest descent of the max). After an
accepted step the piece set is rebuilt at the new point from the tracked frequencies.

References
----------
P. Apkarian and D. Noll, "Nonsmooth H-infinity synthesis", IEEE TAC 51 (2006) 71–86.
P. Apkarian, D. Noll and O. Prot, "A proximity control algorithm to minimize nonsmooth and
nonconvex semi-infinite maximum eigenvalue functions", J. Convex Analysis 16 (2009) 641–666.
M. J. D. Powell, "A fast algorithm for nonlinearly constrained optimization calculations",
Springer LNM 630 (1978) (the damped BFGS update).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.linalg

from .nonsmooth import OptimResult


def simplex_qp(Q: np.ndarray, c: np.ndarray, *, tol: float = 1e-12, max_iter: int | None = None):
    """``argmin 0.5 l' Q l + c' l`` over the unit simplex ``l >= 0, sum(l) = 1``.

    Primal active-set method (Nocedal & Wright, Numerical Optimization, Alg. 16.3) for a symmetric
    positive semidefinite ``Q``: the working set is the support of ``l``; on it the equality-
    constrained QP is solved through its KKT system, a blocking step drops an index, and the index
    of most negative reduced gradient is added until the KKT conditions hold. The diagonal of ``Q``
    is regularised by ``1e-13`` of itself so that repeated (or dependent) pieces do not make the
    KKT system singular.

    Parameters
    ----------
    Q : ndarray, shape (m, m)
    c : ndarray, shape (m,)
    tol : float
        Relative optimality tolerance on the reduced gradient.
    max_iter : int, optional
        Default ``10 m + 50``.

    Returns
    -------
    ndarray, shape (m,)
        The minimiser (a point of the simplex).

    Raises
    ------
    ValueError
        If the shapes do not agree.
    """
    Q = np.asarray(Q, dtype=float)
    c = np.asarray(c, dtype=float)
    m = c.size
    if Q.shape != (m, m):
        raise ValueError(f"simplex_qp: Q must be {m}x{m} for c of size {m}, got {Q.shape}")
    scale = max(float(np.max(np.abs(np.diag(Q)), initial=0.0)), float(np.max(np.abs(c))), 1e-300)
    # relative to each diagonal entry: pieces of very different gradient sizes (a stability piece
    # next to the norms) must not have the small ones swamped by the regularisation of the large
    reg = 1e-13 * np.abs(np.diag(Q)) + 1e-300
    k = int(np.argmin(0.5 * np.diag(Q) + c))
    lam = np.zeros(m)
    lam[k] = 1.0
    work = [k]
    for _ in range(max_iter or 10 * m + 50):
        W = np.array(work)
        nw = W.size
        K = np.zeros((nw + 1, nw + 1))
        K[:nw, :nw] = Q[np.ix_(W, W)] + np.diag(reg[W])
        K[:nw, nw] = K[nw, :nw] = 1.0
        sol = np.linalg.lstsq(K, np.concatenate([-c[W], [1.0]]), rcond=None)[0]
        target = sol[:nw]
        step = target - lam[W]
        if np.all(target >= -1e-15):
            lam[:] = 0.0
            lam[W] = np.maximum(target, 0.0)
            total = lam.sum()
            # a degenerate working-set solve (all weights clipped) keeps the hull's centre
            lam[W] = lam[W] / total if total > 0 and np.isfinite(total) else 1.0 / nw
            grad = Q @ lam + c
            level = float(grad[W] @ lam[W])      # the common reduced gradient on the support
            j = int(np.argmin(grad))
            if grad[j] >= level - tol * scale or j in work:
                return lam
            work.append(j)
            continue
        # blocking step: move towards the working-set solution until a weight reaches zero
        neg = step < 0
        ratios = lam[W][neg] / -step[neg]
        a = min(1.0, float(ratios.min()))
        lam[W] = lam[W] + a * step
        drop = W[neg][int(np.argmin(ratios))]
        lam[drop] = 0.0
        work = [i for i in work if lam[i] > 0.0]
        if not work:                      # numerically degenerate: restart at the best vertex
            k = int(np.argmin(0.5 * np.diag(Q) + c))
            lam[:] = 0.0
            lam[k] = 1.0
            work = [k]
    return lam


def minimax(problem, x0: np.ndarray, *, max_iter: int = 200, ftol: float = 1e-6,
            stat_tol: float = 1e-7, window: int = 10, c1: float = 0.1, max_null: int = 25,
            memory: int = 10, positive_fraction: float = 0.5,
            callback: Callable | None = None) -> OptimResult:
    """Minimise ``max_k f_k(x)`` by the proximity-controlled minimax QP step (module docstring).

    Parameters
    ----------
    problem : object
        Supplies the pieces:

        - ``evaluate(x, bound, probes) -> (state, None)`` with ``state.f`` the true max at ``x``,
          or ``(None, label)`` when it established ``f(x) >= bound`` (or ``x`` outside the
          domain) without computing everything; ``label`` names a piece found too large there
          (or is ``None``); ``probes`` are the labels of the current pieces, which it may check
          first (a cheap lower bound);
        - ``pieces(state, tracked) -> (F, G, labels)``: values ``F`` (m,), gradients ``G`` (n, m)
          and labels of the pieces active at ``state``, ``tracked`` being the previous labels;
        - ``piece(state, label, existing=()) -> (f_k, g_k, label)``: one piece at ``state``,
          tracked from ``label``; the label returned is one of ``existing`` when the tracked piece
          is one of them.
    x0 : ndarray
        Start inside the domain.
    max_iter : int
        Accepted steps.
    ftol : float
        Stop when ``f`` decreased by less than ``ftol * max(1, |f|)`` over the last ``window``
        accepted steps.
    stat_tol : float
        Stop when the QP's predicted decrease is below ``stat_tol * max(1, |f|)`` (approximate
        Clarke stationarity of the max over the model's pieces).
    window : int
    c1 : float
        Fraction of the predicted decrease that the true max must achieve.
    max_null : int
        Consecutive null steps after which it stops.
    memory : int
        Step/gradient-change pairs kept for the limited-memory damped BFGS model.
    positive_fraction : float
        For a nonnegative objective (norms): the largest predicted decrease, as a fraction of
        ``f``, that a step may have; longer ones are shortened by ``mu`` before any evaluation.
    callback : callable, optional
        ``callback(iteration, x, f)`` after every accepted step.

    Returns
    -------
    OptimResult
        ``g`` is the aggregate subgradient ``G l`` of the last QP.

    Raises
    ------
    ValueError
        If ``x0`` is outside the domain.
    """
    x = np.array(x0, dtype=float)
    state, _ = problem.evaluate(x, np.inf, ())
    if state is None or not np.isfinite(state.f):
        raise ValueError("minimax: x0 is outside the domain of the objective (f = inf)")
    nfev = 1
    n = x.size
    f = float(state.f)
    F, G, labels = problem.pieces(state, ())
    B = None
    pairs = []
    mu = 0.0
    history = [f]
    message = "max_iter reached"
    it = 0
    lam = np.ones(len(labels)) / len(labels)
    for it in range(1, max_iter + 1):
        if B is None:
            # first step: the minimum-norm hull step, scaled to move |x| by at most ~10 %
            gnorm = float(np.max(np.linalg.norm(G, axis=0)))
            B = np.eye(n) * max(gnorm / (0.1 * max(1.0, float(np.linalg.norm(x)))), 1e-12)
        nulls = 0
        accepted = None
        solve = True
        while accepted is None:
            if solve:
                H = B + mu * np.eye(n)
                HG = scipy.linalg.cho_solve(scipy.linalg.cho_factor(H), G)
                Q = G.T @ HG
                if not (np.all(np.isfinite(Q)) and np.all(np.isfinite(F))):
                    # gradients overflow far out on a barely stable loop: no model to step on
                    message = "stopped: the local model is not finite"
                    break
                lam = simplex_qp(0.5 * (Q + Q.T), -(F - f))
                d = -HG @ lam
                Gd = G.T @ d
                pred = f - float(np.max(F + Gd))
                t = 1.0
                if pred > positive_fraction * abs(f) and pred > stat_tol:
                    # a norm cannot fall below zero: a model predicting more than this fraction
                    # of f is too long a step; grow mu without spending an evaluation on it
                    mu = max(4.0 * mu, float(np.mean(np.diag(B))))
                    continue
                if pred <= stat_tol * max(1.0, abs(f)):
                    message = "stationary: the QP predicts no decrease"
                    break
            pred_t = f - float(np.max(F + t * Gd))
            level = f - c1 * pred_t
            trial, bad = problem.evaluate(x + t * d, level, labels)
            nfev += 1
            if trial is not None and trial.f < level:
                accepted = trial
                break
            nulls += 1
            if nulls > max_null:
                message = "no decrease after repeated null steps"
                break
            solve = True
            if bad is not None and bad not in labels:
                fk, gk, lab = problem.piece(state, bad, labels)
                if lab not in labels and np.any(gk != 0.0):
                    # a cutting plane: the piece that was too large at the trial point, at x
                    F, G = np.append(F, fk), np.column_stack([G, gk])
                    labels = list(labels) + [lab]
                    continue
            if trial is None and bad is None:
                # outside the domain, and the problem has no piece to say why: step back along d
                # (HIFOO's barrier by bisection)
                t *= 0.5
                solve = False
                continue
            # the model had the right pieces but overestimated the decrease: backtrack along d
            # (Han's line search), and only when that needs short steps, grow the proximity term
            if t > 0.1:
                t *= 0.5
                solve = False
            else:
                mu = max(4.0 * mu, float(np.mean(np.diag(B))))
        if accepted is not None and nulls == 0 and (f - accepted.f) > 0.9 * pred:
            # the full step was nearly as good as predicted: B may be too stiff (curvature learnt
            # near the stability boundary); try longer steps along d, which also teach B
            while t < 16.0:
                pred_t = f - float(np.max(F + 2.0 * t * Gd))
                bound = min(accepted.f, f - c1 * pred_t)
                trial, _ = problem.evaluate(x + 2.0 * t * d, bound, labels)
                nfev += 1
                if trial is None or not trial.f < bound:
                    break
                t, accepted = 2.0 * t, trial
        if accepted is None:
            it -= 1
            break
        d = t * d
        rho = (f - accepted.f) / pred
        # Hessian of the Lagrangian: the change of the aggregate gradient along the step, from the
        # same pieces tracked to the new point
        support = np.flatnonzero(lam > 1e-10)
        g_old = G[:, support] @ lam[support]
        g_new = np.zeros(n)
        for k in support:
            g_new += lam[k] * problem.piece(accepted, labels[k])[1]
        pairs = (pairs + [(d, g_new - g_old)])[-memory:]
        B = _damped_bfgs(pairs, n, B)
        if rho > 0.5:
            mu = mu / 4.0 if mu > 1e-3 * float(np.mean(np.diag(B))) else 0.0
        x, f, state = x + d, float(accepted.f), accepted
        history.append(f)
        F, G, labels = problem.pieces(state, labels)
        if callback is not None:
            callback(it, x, f)
        if len(history) > window and history[-1 - window] - f <= ftol * max(1.0, abs(f)):
            message = "relative decrease below ftol"
            break
    g = G @ lam if lam.size == G.shape[1] else G[:, int(np.argmax(F))]
    return OptimResult(x, f, g, it, nfev, message)


def _damped_bfgs(pairs, n, B_prev):
    """Limited-memory damped BFGS model of the Hessian of the Lagrangian.

    Rebuilt from the last ``memory`` step/gradient-change pairs, starting from ``(y'y / s'y) I`` of
    the newest pair with ``s'y > 0`` (Oren–Luenberger scaling), each pair applied with Powell's
    damping so that the model stays positive definite although the pieces are not convex. The
    short memory lets the scale follow the objective: curvature learnt near the stability boundary
    (where the norms blow up) is forgotten once the iterates have moved away.
    """
    sigma = None
    for s, y in reversed(pairs):
        sy = float(s @ y)
        if sy > 0.0:
            sigma = float(y @ y) / sy
            break
    if sigma is None:
        return B_prev
    B = np.eye(n) * sigma
    for s, y in pairs:
        Bs = B @ s
        sBs = float(s @ Bs)
        if not sBs > 0.0:
            continue
        sy = float(s @ y)
        theta = 1.0 if sy >= 0.2 * sBs else 0.8 * sBs / (sBs - sy)
        r = theta * y + (1.0 - theta) * Bs
        Bn = B + np.outer(r, r) / float(s @ r) - np.outer(Bs, Bs) / sBs
        Bn = 0.5 * (Bn + Bn.T)
        # rounding can cost the damped update its positive definiteness: skip such a pair
        if np.all(np.isfinite(Bn)) and np.min(np.linalg.eigvalsh(Bn)) > 1e-12 * np.max(np.diag(Bn)):
            B = Bn
    return B
