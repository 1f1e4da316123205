"""The largest H-infinity norm over several closed loops, certified, from warm-start frequencies.

The optimiser needs, at every point, ``f = max_i ||T_i||_inf`` (to a relative ``tol``) and the
plant and frequency that attain it; the norms of the other plants only have to be certified below
``f``. At a point near the last one each plant's peak has moved little, so ``sigma_max`` at the last
peak frequency is already a good lower bound. :func:`certified_max` starts the level-set
(Bruinsma–Steinbuch) iteration of every plant from the best lower bound over *all* plants: a plant
whose Hamiltonian ``H(gamma)`` has no imaginary eigenvalue at ``gamma = (1 + 2 tol) L`` is
certified below ``gamma`` by that one eigenvalue computation, and a plant that has one yields a
larger lower bound at the midpoints of its crossing frequencies and becomes the new maximum. The
result is a certified norm, not a grid maximum: ``L`` is attained (``sigma_max(T_i(j w))`` at a
known ``w``) and every plant is certified below ``(1 + 2 tol) L`` by a Hamiltonian test. Where
rounding makes a test ambiguous (near-axis eigenvalues whose midpoints give no larger value) the
plant's norm is computed by SLICOT ``AB13DD`` instead.

References
----------
S. Boyd, V. Balakrishnan and P. Kabamba, "A bisection method for computing the H-infinity norm of
a transfer matrix and related problems", Math. Control Signals Systems 2 (1989) 207-219.
N. A. Bruinsma and M. Steinbuch, "A fast algorithm to compute the H-infinity-norm of a transfer
function matrix", Systems & Control Letters 14 (1990) 287-293.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
from dataclasses import dataclass

import numpy as np

from ..threads import blas_limited


@dataclass(frozen=True)
class CertifiedMax:
    """Result of :func:`certified_max`.

    Attributes
    ----------
    value : float
        ``L = sigma_max(T_index(j frequency))``; ``max_i ||T_i||_inf`` lies in
        ``[L, (1 + 2 tol) L]`` unless ``exceeded``.
    index : int
        The plant that attains ``L``.
    frequency : float
        Where (rad/s; ``inf`` for the feedthrough).
    lower : ndarray
        Per plant, the largest ``sigma_max`` found (a lower bound of its norm).
    frequencies : ndarray
        Per plant, the frequency of ``lower`` (rad/s).
    exceeded : bool
        The evaluation stopped early because ``L >= bound`` (the other plants are then not
        certified).
    fallbacks : int
        Plants whose norm had to be computed by ``AB13DD``.
    """

    value: float
    index: int
    frequency: float
    lower: np.ndarray
    frequencies: np.ndarray
    exceeded: bool
    fallbacks: int


def sigma_max(Acl, Bcl, Ccl, Dcl, w: float) -> float:
    """``sigma_max(T(jw))`` by one complex solve (rad/s; ``inf`` gives ``sigma_max(Dcl)``)."""
    if not np.isfinite(w):
        return float(np.linalg.norm(Dcl, 2))
    n = Acl.shape[0]
    if n == 0:
        return float(np.linalg.norm(Dcl, 2))
    T = Dcl + Ccl @ np.linalg.solve(1j * w * np.eye(n) - Acl, Bcl.astype(complex))
    return float(np.linalg.norm(T, 2))


def crossing_frequencies(Acl, Bcl, Ccl, Dcl, gamma: float, rtol: float = 1e-6):
    """Frequencies ``w >= 0`` (rad/s) where ``gamma`` is a singular value of ``T(jw)``.

    They are the imaginary parts of the imaginary-axis eigenvalues of the Hamiltonian

        H = [[A + B R^-1 D' C,  B R^-1 B'], [-C' (I + D R^-1 D') C,  -(A + B R^-1 D' C)']],
        R = gamma^2 I - D' D

    (Boyd, Balakrishnan & Kabamba 1989). Eigenvalues within ``rtol`` (relative) of the axis are
    counted as on it, so rounding can add spurious crossings but not hide real ones. Returns
    ``None`` when ``sigma_max(D) >= gamma (1 - rtol)`` (the test does not apply), else the sorted
    frequencies (empty: ``||T||_inf < gamma`` for a stable ``T``).
    """
    if not np.linalg.norm(Dcl, 2) < gamma * (1.0 - rtol):
        return None
    if Acl.shape[0] == 0:
        return np.zeros(0)
    R = gamma * gamma * np.eye(Dcl.shape[1]) - Dcl.T @ Dcl
    RiDt = np.linalg.solve(R, Dcl.T)
    Ah = Acl + Bcl @ RiDt @ Ccl
    H = np.block([[Ah, Bcl @ np.linalg.solve(R, Bcl.T)],
                  [-Ccl.T @ (np.eye(Dcl.shape[0]) + Dcl @ RiDt) @ Ccl, -Ah.T]])
    lam = np.linalg.eigvals(H)
    near = np.abs(lam.real) <= rtol * np.maximum(1.0, np.abs(lam))
    return np.unique(np.abs(lam.imag[near]))


class LevelSetWorker:
    """A forked process that runs :func:`crossing_frequencies` for :func:`certified_max`.

    ``certified_max`` tests the loops one after the other, in decreasing order of their lower
    bounds, at the running maximum ``L``. With a worker, the loops after the first are handed to
    this process as well, which tests them from the other end of the order at the level it was
    last told (``certified_max`` tells it every new ``L``), while ``certified_max`` goes on from
    the front; they meet in the middle. A result is used only for the very test the serial order
    makes (same loop, same level, bit for bit), so the outcome is the serial one; a test at a
    level that has moved meanwhile, or that the worker has not reached, is made here. Use it as a
    context manager (or call :meth:`close`).
    """

    def __init__(self):
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve_crossings, args=(child,), daemon=True)
        self._proc.start()
        child.close()
        self._busy = False
        self._found: dict = {}

    def start(self, keys, loops, gamma: float, rtol: float) -> None:
        """Start testing ``loops`` (named by ``keys``) in the order given, at level ``gamma``."""
        self.finish()
        self._conn.send((list(keys), list(loops), float(gamma), float(rtol)))
        self._busy = True

    def level(self, gamma: float) -> None:
        """Test the loops not yet reached at ``gamma`` from now on."""
        if self._busy:
            self._conn.send(float(gamma))

    def take(self, key, gamma: float):
        """``(True, crossings)`` if the worker has tested ``key`` at exactly ``gamma``, else
        ``(False, None)`` (never waits)."""
        while self._busy and self._conn.poll():
            self._receive()
        got = self._found.pop(key, None)
        if got is not None and got[0] == gamma:
            return True, got[1]
        return False, None

    def _receive(self) -> None:
        msg = self._conn.recv()
        if msg == "done":
            self._busy = False
        else:
            key, gamma, cr = msg
            self._found[key] = (gamma, cr)

    def finish(self) -> None:
        """End the current job (after the test under way) and drop what nobody asked for."""
        if self._busy:
            self._conn.send("stop")
            while self._busy:
                self._receive()
        self._found.clear()

    def close(self) -> None:
        """Stop the process (after its current test; at once if it does not answer)."""
        try:
            if self._proc.is_alive():
                self.finish()
                self._conn.send(None)
        except (EOFError, OSError):
            pass
        self._proc.join(timeout=5)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join()
        self._conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _serve_crossings(conn) -> None:
    # Ctrl-C is the parent's to handle: it stops this process through close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with blas_limited():
        while True:
            job = conn.recv()
            if job is None:
                return
            keys, loops, gamma, rtol = job
            stopped = False
            for key, loop in zip(keys, loops, strict=True):
                while conn.poll():
                    msg = conn.recv()
                    if msg == "stop":
                        stopped = True
                        break
                    gamma = msg
                if stopped:
                    break
                conn.send((key, gamma, crossing_frequencies(*loop, gamma, rtol)))
            while not stopped:
                stopped = conn.recv() == "stop"
            conn.send("done")


def certified_max(loops, warm, tol: float = 1e-7, bound: float = np.inf, *,
                  fallback=None, rtol: float = 1e-6, max_iter: int = 30,
                  worker: LevelSetWorker | None = None) -> CertifiedMax:
    """``max_i ||T_i||_inf`` over stable closed loops, certified to a relative ``tol``.

    Parameters
    ----------
    loops : sequence of (Acl, Bcl, Ccl, Dcl)
        Stable closed loops.
    warm : sequence of sequences of float
        Per loop, frequencies (rad/s) where its peak is expected (e.g. the peaks at the previous
        iterate; may be empty). ``0`` and ``inf`` are always tried.
    tol : float
        Relative accuracy: the maximum lies in ``[value, (1 + 2 tol) value]``.
    bound : float
        Stop as soon as a lower bound reaches ``bound`` (``exceeded``).
    fallback : callable, optional
        ``fallback(Acl, Bcl, Ccl, Dcl) -> (norm, peak)`` for an ambiguous test (default SLICOT
        ``AB13DD`` through :func:`~flexreshape.synthesis.closed_loop.hinf_peak`).
    rtol : float
        Relative distance from the imaginary axis within which a Hamiltonian eigenvalue counts
        as a crossing.
    max_iter : int
        Level-set iterations per loop before the fallback takes over.
    worker : LevelSetWorker, optional
        Runs part of the level-set tests in a second process; the result is the same, bit for
        bit, as without it.

    Returns
    -------
    CertifiedMax

    References
    ----------
    Bruinsma & Steinbuch (1990); Boyd, Balakrishnan & Kabamba (1989) (module docstring).
    """
    if fallback is None:
        from .closed_loop import hinf_peak as fallback
    m = len(loops)
    lower = np.empty(m)
    freqs = np.empty(m)
    for i, (loop, ws) in enumerate(zip(loops, warm, strict=True)):
        cands = [float(w) for w in ws if not np.isnan(w)] + [0.0, np.inf]
        vals = [sigma_max(*loop, w) for w in cands]
        k = int(np.argmax(vals))
        lower[i], freqs[i] = vals[k], cands[k]
    imax = int(np.argmax(lower))
    L = float(lower[imax])
    fallbacks = 0

    def result(exceeded):
        return CertifiedMax(L, imax, float(freqs[imax]), lower, freqs, exceeded, fallbacks)

    if L >= bound:
        return result(True)
    order = [int(i) for i in np.argsort(-lower)]
    if worker is not None and m > 2:
        # the loops after the first, from the far end; the worker hears of every new level
        worker.start(order[:0:-1], [loops[j] for j in order[:0:-1]], L * (1.0 + 2.0 * tol), rtol)

    def crossings(i, level):
        if worker is not None:
            done, cr = worker.take(i, level)
            if done:
                return cr
        return crossing_frequencies(*loops[i], level, rtol)

    def raised():
        if worker is not None:
            worker.level(L * (1.0 + 2.0 * tol))

    for i in order:
        for _ in range(max_iter):
            cr = crossings(i, L * (1.0 + 2.0 * tol))
            if cr is not None and cr.size == 0:
                break                               # certified: ||T_i|| < (1 + 2 tol) L
            best = (-np.inf, np.nan)
            if cr is not None:
                # sigma_max exceeds the level between consecutive crossings: try their midpoints
                # (and the crossings themselves, for pairs that rounding has merged)
                cands = np.concatenate([cr, 0.5 * (cr[1:] + cr[:-1])])
                vals = [sigma_max(*loops[i], w) for w in cands]
                k = int(np.argmax(vals))
                best = (vals[k], float(cands[k]))
            if not best[0] > L * (1.0 + 2.0 * tol):
                # no progress where the test says there must be some: ask AB13DD
                g, w = fallback(*loops[i], tol)
                fallbacks += 1
                best = (float(g), float(w))
                if best[0] > lower[i]:
                    lower[i], freqs[i] = best
                if best[0] > L:
                    L, imax = best[0], i
                    raised()
                break
            lower[i], freqs[i] = best
            L, imax = best[0], i
            if L >= bound:
                return result(True)
            raised()
        else:
            g, w = fallback(*loops[i], tol)
            fallbacks += 1
            if g > lower[i]:
                lower[i], freqs[i] = float(g), float(w)
            if g > L:
                L, imax = float(g), i
                raised()
        if L >= bound:
            return result(True)
    return result(False)
