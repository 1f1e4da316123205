"""Certified radius of an uncertain frequency response around its nominal value, at each frequency.

For the LFT N(j w) of an uncertain system (Delta channels first) and the set
{Delta = blkdiag(Delta_k): ||Delta_k|| <= epsilon}, the entry (i, j) of F_u(N, Delta) lies in the disc
of radius r_ij(w) about the nominal N22_ij(w):

    |F_u(N, Delta)_ij - N22_ij| = |N21_i Delta (I - N11 Delta)^-1 N12_j| <= r_ij   for every Delta.

The bound is the D-scaled small-gain (main-loop) bound with one positive scalar d_k per block: such a
D commutes with every block of the set (real ones included: they are covered as complex, which is
conservative and still a bound), so with A = eps D_z N11 D_w^-1, b = eps D_z N12_j, c = N21_i D_w^-1
and a performance scaling t > 0, sigma_max([[A, b / t], [t c / r, 0]]) <= 1 gives |deviation| <= r.
With T = I - A^H A > 0 (robust stability at this frequency, proved by the same D) the smallest such r
over t is explicit:

    r = sqrt((c T^-1 c^H)(|b|^2 + v^H T^-1 v)) + |c T^-1 v|,    v = A^H b,

reached at t^2 = sigma + sqrt(beta sigma / alpha) (alpha = c T^-1 c^H, beta = |c T^-1 v|^2,
sigma = |b|^2 + v^H T^-1 v; Sherman-Morrison on the Schur complement of the D-G test with G = 0).
D is Osborne's balancing of the block norms of N11 (scale-free, so one D serves every epsilon). The
radius is returned at 1.000001 times the closed form. Where ||A||_F^2 <= 1/2, T >= I / 2 and the
closed form is accurate to rounding, far inside that margin; elsewhere the inequality is checked on
the (n + 1) x (n + 1) matrix itself (I - X^H X factored by Cholesky), and a point that fails is inf.

Use: an outer band [|N22| - r, |N22| + r] of the gain over the whole set (paper §4.2, Fig. 16:
the predicted closed-loop response over the 10 % uncertainty subset), which every member lies in;
the members sampled by ``UncertainSystem.sample`` give an inner estimate of the same band.

References: K. Zhou, J. C. Doyle, K. Glover, *Robust and Optimal Control*, Prentice Hall 1996,
Thm. 11.9 (main-loop theorem), §11.3 (D scalings); P. M. Young, M. P. Newlin, J. C. Doyle, "mu
analysis with real parametric uncertainty", CDC 1991 (real blocks inside the complex bound).
"""

from __future__ import annotations

import numpy as np

from flexreshape.errors import ArgumentError, DimensionError

from .mu_structure import parse_blk

__all__ = ["DeviationBound"]

_CHECK = 1.0 + 1e-6  # the radius is certified at this factor above the closed form
_SWEEPS = 40


class DeviationBound:
    """Certified radii of the entries of F_u(N, Delta) about N22, for a frequency stack N.

    Parameters
    ----------
    N : array_like (n_freq, nz + p, nw + m) complex
        The LFT at each frequency, Delta channels first (``UncertainSystem.lft_response`` layout;
        w = Delta z, z the first nz rows, w the first nw columns).
    blk : array_like (n_blocks, 2) of int
        Block structure of Delta (``mussv`` convention, ``UncertainSystem.blk``); its blocks are
        normalised to norm 1 (real ones to [-1, 1]).

    Raises
    ------
    DimensionError
        If N is not a 3-d stack or ``blk`` does not fit its Delta channels.
    ArgumentError
        If N is not finite.

    Examples
    --------
    One complex scalar between a unit gain and itself, N = [[0, 1], [1, 0]]: F_u = delta, radius
    epsilon.

    >>> import numpy as np
    >>> from flexreshape.analysis import DeviationBound
    >>> bound = DeviationBound(np.array([[[0, 1], [1, 0]]]), [[1, 1]])
    >>> float(np.round(bound.radius(0.1)[0, 0, 0], 6))
    0.1
    """

    def __init__(self, N, blk):
        N = np.asarray(N, dtype=complex)
        if N.ndim != 3:
            raise DimensionError(f"N must be a stack (n_freq, nz + p, nw + m), got shape {N.shape}")
        if not np.all(np.isfinite(N)):
            raise ArgumentError("N must be finite")
        st = parse_blk(blk)
        nz, nw = st.shape
        if N.shape[1] <= nz or N.shape[2] <= nw:
            raise DimensionError(f"blk describes {nz} z and {nw} w channels, which leaves no output "
                                 f"or input of N {N.shape[1:]}")
        self.nz, self.nw = nz, nw
        self.N21, self.N12 = N[:, nz:, :nw], N[:, :nz, nw:]
        self.N22 = N[:, nz:, nw:]
        self.zb = _block_of(st.z_index, st.blocks)
        self.wb = _block_of(st.w_index, st.blocks)
        self.nb = len(st.blocks)
        self.N11 = N[:, :nz, :nw]
        # squared block norms, the input of Osborne's balancing: scale-free in epsilon up to the
        # performance row and column, which are appended per entry (i, j)
        Sz, Sw = _indicator(self.zb, self.nb), _indicator(self.wb, self.nb)
        self._B11 = Sz @ (np.abs(self.N11) ** 2) @ Sw.T
        self._B12 = np.einsum("kz,fzj->fkj", Sz, np.abs(self.N12) ** 2)
        self._B21 = np.einsum("fiw,kw->fik", np.abs(self.N21) ** 2, Sw)

    def radius(self, epsilon) -> np.ndarray:
        """Certified radii r (n_freq, p, m) for the set scaled to ``epsilon`` (inf where unproved).

        Parameters
        ----------
        epsilon : float >= 0
            Size of every block of Delta (1: the normalised set; paper §4.2: 0.1).

        Returns
        -------
        ndarray (n_freq, p, m)
            ``|F_u(N, Delta)_ij - N22_ij| <= r_ij`` for every Delta in the set; inf at a frequency
            where this D does not prove det(I - N11 Delta) != 0 over the set.

        Raises
        ------
        ArgumentError
            If epsilon is negative or not finite.
        """
        eps = float(epsilon)
        if not (np.isfinite(eps) and eps >= 0):
            raise ArgumentError(f"epsilon must be a finite number >= 0, got {epsilon!r}")
        nf, p, m = self.N22.shape
        return np.stack([np.stack([self.entry_radius(eps, i, j) for j in range(m)], axis=1)
                         for i in range(p)], axis=1)

    def entry_radius(self, epsilon, i: int, j: int) -> np.ndarray:
        """Certified radius (n_freq,) of entry (i, j) alone (as :meth:`radius`, a part of its cost).

        Raises
        ------
        ArgumentError
            If epsilon is negative or not finite, or (i, j) is not an entry of N22.
        """
        eps = float(epsilon)
        if not (np.isfinite(eps) and eps >= 0):
            raise ArgumentError(f"epsilon must be a finite number >= 0, got {epsilon!r}")
        nf, p, m = self.N22.shape
        if not (0 <= int(i) < p and 0 <= int(j) < m):
            raise ArgumentError(f"(i, j) must be an entry of the {p} x {m} N22, got {(i, j)!r}")
        if eps == 0.0:
            return np.zeros(nf)
        r = self._entry(eps, i, j, _osborne(self._augmented(eps, i, j))[:, : self.nb], np.arange(nf))
        # Balancing with the performance channels can lose the robust-stability proof that the
        # balancing of N11 alone gives (a small N11 beside a large N12 N21): there, that D.
        bad = np.flatnonzero(~np.isfinite(r))
        if bad.size:
            r[bad] = np.minimum(r[bad], self._entry(eps, i, j, _osborne(self._B11[bad]), bad))
        return r

    def _augmented(self, eps, i, j):
        """Squared block norms of [[eps N11, eps N12_j], [N21_i, 0]]: Osborne's input for entry (i, j)."""
        nf, nb = self.N11.shape[0], self.nb
        B = np.zeros((nf, nb + 1, nb + 1))
        B[:, :nb, :nb] = eps**2 * self._B11
        B[:, :nb, nb] = eps**2 * self._B12[:, :, j]
        B[:, nb, :nb] = self._B21[:, i, :]
        return B

    def _entry(self, eps, i, j, logd, idx):
        """Certified radius of entry (i, j) at the frequencies idx with block scalings exp(logd)."""
        dz, dw = np.exp(logd[:, self.zb]), np.exp(logd[:, self.wb])
        A = eps * self.N11[idx] * dz[:, :, None] / dw[:, None, :]
        b = eps * self.N12[idx, :, j] * dz
        c = self.N21[idx, i, :] / dw
        AH = np.conj(np.swapaxes(A, 1, 2))
        T = np.eye(self.nw) - AH @ A
        ok, L = _cholesky(0.5 * (T + np.conj(np.swapaxes(T, 1, 2))))
        out = np.full(idx.size, np.inf)
        if not np.any(ok):
            return out
        A, AH, b, c = A[ok], AH[ok], b[ok], c[ok]
        rhs = np.stack([np.einsum("fwz,fz->fw", AH, b), c.conj()], axis=2)  # [v, c^H], v = A^H b
        Y = np.linalg.solve(L, rhs)  # L^-1 [v, c^H]: T^-1 = L^-H L^-1
        alpha = np.sum(np.abs(Y[:, :, 1]) ** 2, axis=1)  # c T^-1 c^H
        sigma = np.sum(np.abs(b) ** 2, axis=1) + np.sum(np.abs(Y[:, :, 0]) ** 2, axis=1)
        cross = np.abs(np.sum(Y[:, :, 1].conj() * Y[:, :, 0], axis=1))  # |c T^-1 v|
        r = (np.sqrt(alpha * sigma) + cross) * _CHECK
        # Where ||A||_F^2 <= 1/2, T >= I / 2: the closed form is then accurate to rounding, far
        # inside the 1e-6 margin of _CHECK; elsewhere the inequality is checked on the matrix itself.
        near = np.sum(np.abs(A) ** 2, axis=(1, 2)) > 0.5
        if np.any(near):
            r[near] = _certified(A[near], b[near], c[near], r[near], alpha[near], sigma[near], cross[near])
        out[ok] = r
        return out


def _cholesky(H):
    """(mask of the positive definite matrices of the stack H, their Cholesky factors)."""
    try:
        return np.ones(H.shape[0], bool), np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        lam = np.linalg.eigvalsh(H)
        ok = lam[:, 0] > 1e-12 * np.maximum(np.abs(lam).max(axis=1), 1.0)
        return ok, np.linalg.cholesky(H[ok]) if np.any(ok) else None


def _certified(A, b, c, r, alpha, sigma, cross):
    """r where sigma_max(X) <= 1 for X = [[A, b/t], [t c/r, 0]] at the closed-form t, else inf.

    Checked on X itself: I - X^H X formed from X and factored by Cholesky."""
    n, nz, nw = A.shape
    # t^2 = d, the performance scaling: the optimum sigma + sqrt(beta sigma / alpha) of the closed
    # form, kept 1e-8 sigma inside S > 0 (where beta = 0 the optimum is its boundary d = sigma)
    with np.errstate(divide="ignore", invalid="ignore"):
        t2 = sigma + np.maximum(np.sqrt(cross**2 * sigma / alpha), 1e-8 * sigma)
    t2 = np.where(np.isfinite(t2) & (t2 > 0), t2, np.maximum(sigma, 1e-300) * 2.0)
    t = np.sqrt(t2)
    pos = r > 0
    X = np.zeros((n, nz + 1, nw + 1), dtype=complex)
    X[:, :nz, :nw] = A
    X[:, :nz, nw] = b / t[:, None]
    X[:, nz, :nw] = c * np.where(pos, t / np.where(pos, r, 1.0), 0.0)[:, None]
    H = np.eye(nw + 1) - np.conj(np.swapaxes(X, 1, 2)) @ X
    passed, _ = _cholesky(0.5 * (H + np.conj(np.swapaxes(H, 1, 2))))
    zero = ~pos & (np.abs(c).max(axis=1) * np.abs(b).max(axis=1) == 0)
    return np.where((pos & passed) | zero, r, np.inf)


def _block_of(index, blocks):
    """Block number of each original channel whose padded index is ``index``."""
    out = np.empty(index.size, dtype=int)
    for k, b in enumerate(blocks):
        sel = (index >= b.offset) & (index < b.offset + b.size)
        out[sel] = k
    return out


def _indicator(blocks_of, nb):
    S = np.zeros((nb, blocks_of.size))
    S[blocks_of, np.arange(blocks_of.size)] = 1.0
    return S


def _osborne(B2):
    """Log scalings balancing a stack of squared block norms (n_freq, nb, nb): entry (k, l) scaled
    by (d_k / d_l)^2 has equal row and column sums for every k (diagonal ignored). Any scaling
    gives a bound; balancing stops per frequency once a sweep moves no log d by 1e-3."""
    nf, nb = B2.shape[:2]
    logd = np.zeros((nf, nb))
    B2 = B2.copy()
    B2[:, np.arange(nb), np.arange(nb)] = 0.0
    active = np.arange(nf)
    for _ in range(_SWEEPS):
        Ba, la = B2[active], logd[active]
        e = np.exp(2.0 * (la - la.max(axis=1, keepdims=True)))  # (d_k / d_max)^2
        row = e * np.einsum("fkl,fl->fk", Ba, 1.0 / e)  # sum_l B_kl d_k^2 / d_l^2
        col = np.einsum("flk,fl->fk", Ba, e) / e  # sum_l B_lk d_l^2 / d_k^2
        ok = (row > 1e-300) & (col > 1e-300)
        step = np.where(ok, 0.25 * np.log(np.where(ok, col, 1.0) / np.where(ok, row, 1.0)), 0.0)
        logd[active] = la + 0.5 * step
        active = active[np.max(np.abs(step), axis=1) >= 1e-3]
        if active.size == 0:
            break
    return logd - logd.mean(axis=1, keepdims=True)
