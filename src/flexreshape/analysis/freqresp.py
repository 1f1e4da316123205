"""Frequency response of a state-space system on many frequencies (MATLAB ``freqresp``)."""

from __future__ import annotations

import control
import numpy as np

from flexreshape.errors import ArgumentError
from flexreshape.uncertain import _realization as R

__all__ = ["freqresp"]


def freqresp(sys, omega_rad_s) -> np.ndarray:
    """``G(j omega)`` (continuous) or ``G(exp(j omega dt))`` (discrete) as an array (n_freq, p, m).

    The same values as ``control.frequency_response(sys, omega).complex`` (moved to frequency
    first), about ten times faster on the thousands of frequencies of a closed-loop FRF (36 states
    at 25 600 frequencies: 0.04 s against 0.45 s for one SLICOT TB05AD call per frequency).

    Where ``A`` has a well-conditioned eigenvector basis ``V`` (condition number below 1e8, the
    usual case of a modal model), ``G(s) = (C V) diag(1 / (s - lambda_i)) (V^-1 B) + D``: O(n) per
    frequency and input/output pair. That result is checked against the direct solve at the
    frequencies nearest the (up to) eight poles closest to the contour and at the two ends; if any
    differs by more than 1e-9 relative to the response's size there, or ``V`` is ill-conditioned (a
    nearly defective ``A``), every frequency is evaluated by the direct solve in Hessenberg
    coordinates (the evaluation of :class:`~flexreshape.uncertain.UncertainSystem`). The mu and
    worst-case analyses keep the direct solve: their bounds are computed from it.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
    omega_rad_s : array_like
        Frequencies (rad/s), finite.

    Raises
    ------
    TypeError
        If ``sys`` is not a python-control LTI system.
    ArgumentError
        If a frequency is not finite.
    """
    if isinstance(sys, control.TransferFunction):
        sys = control.ss(sys)
    if not isinstance(sys, control.StateSpace):
        raise TypeError(f"sys must be a control.StateSpace or TransferFunction, got {type(sys).__name__}")
    w = np.asarray(omega_rad_s, dtype=float).ravel()
    if not np.all(np.isfinite(w)):
        raise ArgumentError("omega_rad_s must be finite frequencies in rad/s")
    dt = float(sys.dt) if control.isdtime(sys, strict=True) else 0.0
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (sys.A, sys.B, sys.C, sys.D))
    if sys.nstates == 0:
        A, B, C = np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0))
    r = R.Realization(A, B, C, D, dt)
    out = np.broadcast_to(D.astype(complex), (w.size, D.shape[0], D.shape[1])).copy()
    if r.nx == 0 or out.size == 0:
        return out
    s = np.exp(1j * w * dt) if dt else 1j * w
    fast = _modal_response(r, s)
    if fast is not None:
        resp, lam = fast
        dist = np.abs(s[:, None] - lam[None, :])
        near = np.argsort(dist.min(axis=0))[:8]
        idx = np.unique(np.r_[0, w.size - 1, np.argmin(dist[:, near], axis=0)])
        ref = R.frequency_response(r, w[idx])
        got = out[idx] + resp[idx]
        scale = np.maximum(np.abs(ref).max(axis=(1, 2)), 1e-300)
        if np.all(np.abs(got - ref).max(axis=(1, 2)) <= 1e-9 * scale):
            return out + resp
    return R.frequency_response(r, w)


def _modal_response(r, s: np.ndarray):
    """``(C V diag(1/(s - lambda)) V^-1 B, lambda)``, or None where V is ill-conditioned."""
    lam, V = np.linalg.eig(r.A)
    if not np.all(np.isfinite(lam)) or np.linalg.cond(V) > 1e8:
        return None
    Vb = np.linalg.solve(V, r.B)
    Cv = r.C @ V
    resp = np.empty((s.size, r.C.shape[0], r.B.shape[1]), dtype=complex)
    chunk = max(1, int(2e6 // max(1, lam.size)))
    for k in range(0, s.size, chunk):
        inv = 1.0 / (s[k:k + chunk, None] - lam[None, :])
        resp[k:k + chunk] = np.einsum("pn,fn,nm->fpm", Cv, inv, Vb, optimize=True)
    return resp, lam
