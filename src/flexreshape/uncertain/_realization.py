"""State-space arrays and the few operations every LFT manipulation reduces to.

A realization is ``(A, B, C, D, dt)`` with ``dt = None`` for a static matrix, ``0`` for continuous
time and ``> 0`` for discrete time. All interconnections are block-diagonal appends followed by a
static feedback ``u = F y + v`` and a selection of channels; keeping to these three operations keeps
the algebra small and the algebraic-loop check in one place.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

from flexreshape.errors import ArgumentError, DimensionError, NotStableError


@dataclass(frozen=True)
class Realization:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def shape(self) -> tuple[int, int]:
        return self.D.shape


def static(D) -> Realization:
    D = np.atleast_2d(np.asarray(D, dtype=float))
    p, m = D.shape
    return Realization(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), D, None)


def from_control(sys, arg="the operand") -> Realization:
    """Realization of a python-control system (TransferFunction is converted with ``control.ss``).

    ``arg`` names the system in the messages (``"M"``, ``"items[1]"``).
    """
    if isinstance(sys, control.TransferFunction):
        sys = control.ss(sys)
    if not isinstance(sys, control.StateSpace):
        raise TypeError(f"{arg} must be a control.StateSpace or TransferFunction, got {type(sys).__name__}")
    A, B, C, D = (np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C, sys.D))
    A = A.reshape(sys.nstates, sys.nstates)
    B = B.reshape(sys.nstates, sys.ninputs)
    C = C.reshape(sys.noutputs, sys.nstates)
    D = D.reshape(sys.noutputs, sys.ninputs)
    for name, X in zip("ABCD", (A, B, C, D), strict=True):
        if not np.all(np.isfinite(X)):
            raise ArgumentError(f"the {name} matrix of {arg} has non-finite entries")
    dt = sys.dt
    if dt is True:
        raise ArgumentError(f"{arg} is discrete with an unspecified sample time (dt=True); give dt in s")
    if sys.nstates == 0 and not dt:
        dt = None
    else:
        dt = 0.0 if dt in (None, 0) else float(dt)
    return Realization(A, B, C, D, dt)


def to_control(r: Realization):
    """A ``control.StateSpace`` (or an ndarray when the realization is static)."""
    if r.dt is None:
        return r.D.copy()
    return control.ss(r.A, r.B, r.C, r.D, r.dt)


def common_dt(dts):
    dyn = {d for d in dts if d is not None}
    if len(dyn) > 1:
        raise ArgumentError(f"cannot combine systems with different time bases, dt = {sorted(dyn)}")
    return dyn.pop() if dyn else None


def blkdiag(reals: list[Realization]) -> Realization:
    dt = common_dt([r.dt for r in reals])
    return Realization(
        sla.block_diag(*[r.A for r in reals]) if reals else np.zeros((0, 0)),
        _bd([r.B for r in reals]),
        _bd([r.C for r in reals]),
        _bd([r.D for r in reals]),
        dt,
    )


def _bd(mats):
    rows = sum(m.shape[0] for m in mats)
    cols = sum(m.shape[1] for m in mats)
    out = np.zeros((rows, cols))
    i = j = 0
    for m in mats:
        out[i : i + m.shape[0], j : j + m.shape[1]] = m
        i += m.shape[0]
        j += m.shape[1]
    return out


def close(r: Realization, F: np.ndarray) -> Realization:
    """Close the static loop ``u = F y + v``; the result maps ``v`` to ``y``.

    Raises :class:`~flexreshape.errors.NotStableError` when the loop is ill-posed (``I - D F``
    singular) and :class:`~flexreshape.errors.DimensionError` when ``F`` is not ``m x p``.
    """
    p, m = r.D.shape
    F = np.asarray(F, dtype=float)
    if F.shape != (m, p):
        raise DimensionError(f"F must be {m}x{p}, got {F.shape}")
    if not np.any(F):
        return r
    X = np.eye(p) - r.D @ F
    rcond = _equilibrated_rcond(X)
    if rcond <= 1e-13:
        raise NotStableError(
            "ill-posed interconnection: the algebraic loop I - D F is singular "
            f"(reciprocal condition number {rcond:.3g} after row/column equilibration)"
        )
    E = np.linalg.solve(X, np.eye(p))
    EC = E @ r.C
    ED = E @ r.D
    A = r.A + r.B @ F @ EC
    B = r.B + r.B @ F @ ED
    return Realization(A, B, EC, ED, r.dt)


def _equilibrated_rcond(X: np.ndarray) -> float:
    """Reciprocal 2-norm condition number of ``X`` after LAPACK row/column equilibration.

    Equilibration makes the test independent of the units of the signals: an interconnection with
    a parameter of 7e10 (a Young's modulus in Pa) is as well posed as the same one in GPa.
    """
    if X.size == 0:
        return 1.0
    rs, cs, _, _, _, info = sla.lapack.dgeequ(X)
    if info != 0:  # an exactly zero row or column
        return 0.0
    s = np.linalg.svd(rs[:, None] * X * cs[None, :], compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


def select(r: Realization, outputs, inputs) -> Realization:
    outputs = np.asarray(outputs, dtype=int)
    inputs = np.asarray(inputs, dtype=int)
    return Realization(r.A, r.B[:, inputs], r.C[outputs, :], r.D[np.ix_(outputs, inputs)], r.dt)


def map_io(r: Realization, out_map=None, in_map=None) -> Realization:
    """``y_new = out_map @ y`` and ``u = in_map @ u_new``."""
    B, C, D = r.B, r.C, r.D
    if in_map is not None:
        B, D = B @ in_map, D @ in_map
    if out_map is not None:
        C, D = out_map @ C, out_map @ D
    return Realization(r.A, B, C, D, r.dt)


def frequency_response(r: Realization, omega: np.ndarray) -> np.ndarray:
    """``C (sI - A)^-1 B + D`` at ``s = j omega`` (or ``z = exp(j omega dt)``), shape (n_freq, p, m)."""
    omega = np.asarray(omega, dtype=float).ravel()
    p, m = r.D.shape
    out = np.broadcast_to(r.D.astype(complex), (omega.size, p, m)).copy()
    if r.nx == 0 or p == 0 or m == 0:
        return out
    s = np.exp(1j * omega * r.dt) if r.dt else 1j * omega
    # Hessenberg form makes each solve O(n^2) in principle; batched dense solves in chunks are
    # simpler and fast for the sizes met here (a few hundred states).
    H, Q = sla.hessenberg(r.A, calc_q=True)
    Bq = Q.T @ r.B
    Cq = r.C @ Q
    n = r.nx
    chunk = max(1, int(4e6 // (n * n)))
    eye = np.eye(n)
    for k in range(0, omega.size, chunk):
        sk = s[k : k + chunk]
        X = np.linalg.solve(sk[:, None, None] * eye - H, np.broadcast_to(Bq, (sk.size, n, m)))
        out[k : k + chunk] += Cq @ X
    return out
