"""Mixed-mu lower bound for a whole frequency stack of scalar-block structures at once.

The same two steps as :mod:`mu_lower`, with one state per matrix and every linear-algebra call
batched over the not-yet-finished matrices of the stack:

1. power iteration (Packard-Doyle alignment for the complex scalars, sign alignment for the real
   ones), :func:`stack_power_iteration`;
2. the predictor-corrector ascent of a real eigenvalue of Q(q, theta) M over the real parameters
   q_i in [-1, 1] and the phases theta_k (Newton steps on Im lambda = 0, projected ascent of
   Re lambda), :func:`stack_search`; the tracked eigenvalue is followed by two-sided
   Rayleigh-quotient iteration (batched linear solves), with a full eigendecomposition where that
   does not settle.

Structures with full blocks are not handled here (Q is diagonal throughout). Every bound is
verified by the caller on its perturbation, as for one matrix.

References: P. M. Young, J. C. Doyle, "A lower bound for the mixed mu problem", IEEE TAC 42(1),
1997; A. Packard, J. C. Doyle, "The complex structured singular value", Automatica 29(1), 1993.
"""

from __future__ import annotations

import numpy as np

from flexreshape.errors import DimensionError

__all__ = ["ScalarStructure", "stack_power_iteration", "stack_search"]

_RQI_STEPS = 4
_CORRECT_ITERS = 10


class ScalarStructure:
    """Index maps of a structure of scalar blocks: Q = diag(q_i I (real), e^{j theta_k} I (complex)).

    The parameter vector of one matrix is v = [q (real blocks, in order) | theta (complex blocks)].
    """

    def __init__(self, st):
        if any(b.kind == "full" for b in st.blocks):
            raise DimensionError("ScalarStructure: st has full blocks (Q is not diagonal)")
        self.st = st
        self.n = st.n
        real = [b for b in st.blocks if b.kind == "real"]
        cplx = [b for b in st.blocks if b.kind != "real"]
        self.nq, self.nt = len(real), len(cplx)
        self.param_of = np.empty(st.n, dtype=int)
        for k, b in enumerate(real + cplx):
            self.param_of[b.offset : b.offset + b.size] = k
        self.is_real_chan = self.param_of < self.nq
        # Channel -> parameter indicators (sums over a block's channels).
        self.Sr = np.zeros((st.n, self.nq))
        self.Sc = np.zeros((st.n, self.nt))
        ch = np.arange(st.n)
        self.Sr[ch[self.is_real_chan], self.param_of[self.is_real_chan]] = 1.0
        self.Sc[ch[~self.is_real_chan], self.param_of[~self.is_real_chan] - self.nq] = 1.0

    def diag(self, v):
        """Diagonal of Q(v) per matrix, (m, n) complex."""
        vals = np.concatenate([v[:, : self.nq].astype(complex), np.exp(1j * v[:, self.nq :])], 1)
        return vals[:, self.param_of]

    def params(self, d):
        """v from a structured diagonal d (real blocks: Re d; complex blocks: the phase)."""
        v = np.empty((d.shape[0], self.nq + self.nt))
        first = np.array([np.flatnonzero(self.param_of == k)[0] for k in range(v.shape[1])])
        v[:, : self.nq] = d[:, first[: self.nq]].real
        v[:, self.nq :] = np.angle(d[:, first[self.nq :]])
        return v

    def grads(self, d, M, x, y):
        """d lambda / d q_i and d lambda / d theta_k per matrix (see mu_lower._Param.grads)."""
        Mx = np.einsum("mij,mj->mi", M, x)
        den = np.einsum("mi,mi->m", y.conj(), x)
        prod = y.conj() * Mx
        gq = prod @ self.Sr
        gt = 1j * ((prod * d) @ self.Sc)
        return np.concatenate([gq, gt], axis=1) / den[:, None]


def _herm(A):
    return np.conj(np.swapaxes(A, -1, -2))


def _full_pick(A, target):
    """Eigenvalue nearest target (largest modulus where target is NaN) with right/left vectors."""
    lam_all, X = np.linalg.eig(A)
    k = np.where(
        np.isnan(target),
        np.argmax(np.abs(lam_all), axis=1),
        np.argmin(np.abs(lam_all - np.nan_to_num(target)[:, None]), axis=1),
    )
    r = np.arange(A.shape[0])
    lam = lam_all[r, k]
    x = X[r, :, k]
    y = np.zeros_like(x)
    ok = np.ones(A.shape[0], dtype=bool)
    # Left eigenvector: the k-th row of X^-1 (y^H A = lambda y^H); a defective X row by row.
    try:
        y = np.linalg.inv(X)[r, k, :].conj()
    except np.linalg.LinAlgError:
        for i in range(A.shape[0]):
            try:
                y[i] = np.linalg.solve(X[i].T, np.eye(A.shape[1])[k[i]]).conj()
            except np.linalg.LinAlgError:
                ok[i] = False
    ny = np.linalg.norm(y, axis=1)
    ok &= np.isfinite(ny) & (ny > 0)
    y[ok] /= ny[ok, None]
    return lam, x, y, ok


def _track(A, target, x, y):
    """Eigenvalue of each A (m, n, n) near target with right and left eigenvectors.

    Two-sided Rayleigh-quotient iteration from (target, x, y) as mu_lower._rqi; rows that do not
    settle within _RQI_STEPS steps, or land more than half of |target| away, get the full
    decomposition. Returns (lam, x, y, ok).
    """
    m, n = A.shape[:2]
    lam = target.astype(complex).copy()
    x, y = x.copy(), y.copy()
    scale = np.maximum(np.max(np.sum(np.abs(A), axis=1), axis=1), 1e-300)
    eye = np.eye(n)
    conv = np.zeros(m, dtype=bool)
    fail = np.zeros(m, dtype=bool)
    with np.errstate(all="ignore"):
        for _ in range(_RQI_STEPS):
            r = np.flatnonzero(~conv & ~fail)
            if r.size == 0:
                break
            B = A[r] - lam[r, None, None] * eye
            try:
                # One inverse serves both solves, (A - lam I) x and (A - lam I)^H y.
                Bi = np.linalg.inv(B)
                xs = np.einsum("mij,mj->mi", Bi, x[r])
                ys = np.einsum("mji,mj->mi", Bi.conj(), y[r])
            except np.linalg.LinAlgError:
                # An exactly singular shift: lam is an eigenvalue; the full decomposition decides.
                fail[r] = True
                break
            nx, ny = np.linalg.norm(xs, axis=1), np.linalg.norm(ys, axis=1)
            bad = ~(np.isfinite(nx) & np.isfinite(ny) & (nx > 0) & (ny > 0))
            xs /= np.where(bad, 1.0, nx)[:, None]
            ys /= np.where(bad, 1.0, ny)[:, None]
            den = np.einsum("mi,mi->m", ys.conj(), xs)
            bad |= ~(np.abs(den) >= 1e-8)
            Ax = np.einsum("mij,mj->mi", A[r], xs)
            new = np.einsum("mi,mi->m", ys.conj(), Ax) / np.where(bad, 1.0, den)
            step = np.abs(new - lam[r])
            resid = np.linalg.norm(Ax - new[:, None] * xs, axis=1)
            good = ~bad
            x[r[good]], y[r[good]], lam[r[good]] = xs[good], ys[good], new[good]
            fail[r[bad]] = True
            done = good & (resid <= 1e-13 * scale[r]) & (step <= 1e-3 * np.abs(new))
            far = done & (np.abs(new - target[r]) > 0.5 * np.maximum(np.abs(target[r]), 1e-300))
            fail[r[far]] = True
            conv[r[done & ~far]] = True
    ok = conv.copy()
    redo = np.flatnonzero(~conv)
    if redo.size:
        lam[redo], x[redo], y[redo], ok[redo] = _full_pick(A[redo], target[redo])
    return lam, x, y, ok


def _correct(ss, M, v, lam, x, y, fresh):
    """Newton steps on Im lambda = 0 (mu_lower._correct) for each row; returns (v, lam, x, y, ok).

    ``fresh`` rows have no eigenvectors yet (full decomposition at the first step).
    """
    m = v.shape[0]
    nq = ss.nq
    v = v.copy()
    lam, x, y = lam.copy(), x.copy(), y.copy()
    ok = np.zeros(m, dtype=bool)
    todo = np.arange(m)
    first = fresh.copy()
    for _ in range(_CORRECT_ITERS):
        if todo.size == 0:
            break
        d = ss.diag(v[todo])
        A = d[:, :, None] * M[todo]
        tgt = np.where(first[todo], np.nan, lam[todo])
        lt, xt, yt, okt = _track(A, tgt, x[todo], y[todo])
        first[todo] = False
        lam[todo], x[todo], y[todo] = lt, xt, yt
        # The acceptance level of mu_lower._correct's last step (its loop aims at 1e-12 first):
        # the perturbation is verified on sigma_min(I - M Delta) <= 1e-8 (1 + ...) afterwards.
        real = okt & (np.abs(lt.imag) <= 1e-10 * np.abs(lt))
        ok[todo[real]] = True
        lost = ~okt
        keep = ~real & ~lost
        todo_k = todo[keep]
        if todo_k.size == 0:
            todo = todo_k
            break
        g_im = ss.grads(d[keep], M[todo_k], xt[keep], yt[keep]).imag
        vk = v[todo_k]
        free = np.ones_like(vk, dtype=bool)
        dv = np.zeros_like(vk)
        for _ in range(2):
            gf = np.where(free, g_im, 0.0)
            nrm = np.sum(gf * gf, axis=1)
            dv = -lt[keep].imag[:, None] * gf / np.where(nrm > 0, nrm, 1.0)[:, None]
            out = np.zeros_like(free)
            out[:, :nq] = ((vk[:, :nq] >= 1.0) & (dv[:, :nq] > 0)) | (
                (vk[:, :nq] <= -1.0) & (dv[:, :nq] < 0)
            )
            if not out.any():
                break
            free &= ~out
        gf = np.where(free, g_im, 0.0)
        stuck = np.sum(gf * gf, axis=1) == 0
        vk = vk + dv
        vk[:, :nq] = np.clip(vk[:, :nq], -1.0, 1.0)
        v[todo_k] = vk
        todo = todo_k[~stuck]
    if todo.size:
        d = ss.diag(v[todo])
        lt, xt, yt, okt = _track(d[:, :, None] * M[todo], lam[todo], x[todo], y[todo])
        lam[todo], x[todo], y[todo] = lt, xt, yt
        ok[todo] = okt & (np.abs(lt.imag) <= 1e-10 * np.abs(lt))
    return v, lam, x, y, ok


def stack_search(ss, M, d0, iters):
    """Ascent of a real eigenvalue of Q(q, theta) M per matrix from the structured diagonals d0.

    The batched counterpart of ``mu_lower._search(M, st, Q0, n_eigs=1, iters)``: the largest
    eigenvalue of Q0 M is pulled onto the real axis, then its modulus ascended along the set where it
    stays real. Returns (val, d): ``d`` diagonal of Q with Q M having the real eigenvalue ``val`` > 0
    (val 0 where nothing was found).
    """
    m = M.shape[0]
    nq = ss.nq
    v = ss.params(d0)
    v[:, :nq] = np.clip(v[:, :nq], -1.0, 1.0)
    zero = np.zeros((m, ss.n), dtype=complex)
    v, lam, x, y, ok = _correct(
        ss, M, v, np.full(m, np.nan + 0j), zero, zero, np.ones(m, dtype=bool)
    )
    sgn = np.where(lam.real >= 0, 1.0, -1.0)
    step = np.full(m, 0.1)
    live = ok.copy()
    for _ in range(iters):
        r = np.flatnonzero(live)
        if r.size == 0:
            break
        d = ss.diag(v[r])
        g = ss.grads(d, M[r], x[r], y[r])
        g_re = sgn[r, None] * g.real
        g_im = g.imag
        nim = np.sum(g_im * g_im, axis=1)
        proj = np.sum(g_re * g_im, axis=1) / np.where(nim > 0, nim, 1.0)
        asc = np.where((nim > 0)[:, None], g_re - proj[:, None] * g_im, g_re)
        vr = v[r]
        blocked = np.zeros_like(asc, dtype=bool)
        blocked[:, :nq] = ((vr[:, :nq] >= 1.0) & (asc[:, :nq] > 0)) | (
            (vr[:, :nq] <= -1.0) & (asc[:, :nq] < 0)
        )
        asc[blocked] = 0.0
        na = np.linalg.norm(asc, axis=1)
        flat = na == 0
        live[r[flat]] = False
        r, vr, asc, na = r[~flat], vr[~flat], asc[~flat], na[~flat]
        if r.size == 0:
            break
        trial = vr + step[r, None] * asc / na[:, None]
        trial[:, :nq] = np.clip(trial[:, :nq], -1.0, 1.0)
        vt, lt, xt, yt, okt = _correct(
            ss, M[r], trial, lam[r], x[r], y[r], np.zeros(r.size, dtype=bool)
        )
        better = okt & (sgn[r] * lt.real > sgn[r] * lam[r].real)
        acc = r[better]
        v[acc], lam[acc], x[acc], y[acc] = vt[better], lt[better], xt[better], yt[better]
        step[acc] = np.minimum(2.0 * step[acc], 1.0)
        rej = r[~better]
        step[rej] *= 0.5
        live[rej[step[rej] < 1e-7]] = False
    val = np.where(ok, np.abs(lam.real), 0.0)
    d = ss.diag(v) * sgn[:, None]
    return val, d


def stack_power_iteration(ss, M, b, w, iters):
    """Power iteration of mu_lower._power_iteration for each matrix of the padded stack M.

    b, w (m, n) starts (unit vectors). Returns the diagonal of the last Q per matrix (m, n).
    """
    nb = ss.nq + ss.nt
    S = np.zeros((ss.n, nb))
    S[np.arange(ss.n), ss.param_of] = 1.0
    is_real = np.arange(nb) < ss.nq
    MH = _herm(M)
    b, w = b.copy(), w.copy()
    q = np.ones((M.shape[0], ss.n), dtype=complex)
    live = np.ones(M.shape[0], dtype=bool)
    for _ in range(iters):
        idx = np.flatnonzero(live)
        if idx.size == 0:
            break
        a = np.einsum("mij,mj->mi", M[idx], b[idx])
        c = (w[idx].conj() * a) @ S
        mag = np.abs(c)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            qb = np.where(mag > 0, np.conj(c) / np.where(mag > 0, mag, 1.0), 1.0)
        qb = np.where(np.isfinite(qb), qb, 1.0)
        qb = np.where(is_real[None, :], np.where(c.real >= 0, 1.0, -1.0), qb)
        qd = qb[:, ss.param_of]
        q[idx] = qd
        b_new = qd * a
        w_new = np.einsum("mij,mj->mi", MH[idx], qd.conj() * w[idx])
        nbn = np.linalg.norm(b_new, axis=1)
        nwn = np.linalg.norm(w_new, axis=1)
        stop = ~((nbn > 0) & (nwn > 0) & np.isfinite(nbn) & np.isfinite(nwn))
        ok = ~stop
        b_new[ok] /= nbn[ok, None]
        w_new[ok] /= nwn[ok, None]
        cc = np.einsum("mi,mi->m", w_new.conj(), b_new)
        ph = np.where(np.abs(cc) > 0, cc / np.where(np.abs(cc) > 0, np.abs(cc), 1.0), 1.0)
        w_new = w_new * ph[:, None]
        conv = (np.linalg.norm(b_new - b[idx], axis=1) < 1e-13) & (
            np.linalg.norm(w_new - w[idx], axis=1) < 1e-13
        )
        b[idx[ok]], w[idx[ok]] = b_new[ok], w_new[ok]
        live[idx[stop | conv]] = False
    return q
