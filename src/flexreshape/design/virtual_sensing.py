"""Virtual sensing of the proof-mass strokes (paper §4.1, Fig. 18).

The physical model ``G_sys`` (outputs ``[y, z1, z2]``) is closed with ``K(alpha)`` in the Fig. 10
loop, and the transfer ``d_r -> [z1 z2]`` gives the strokes that no sensor measures, open and closed
loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from flexreshape.errors import ArgumentError, DimensionError
from flexreshape.uncertain import UncertainSystem

from ._alpha import _check_alphas, _controller_at

__all__ = ["VirtualSensing", "virtual_sensing"]


@dataclass(frozen=True)
class VirtualSensing:
    """Proof-mass strokes of the physical model in the Fig. 10 loop (Fig. 18).

    Attributes
    ----------
    omega : ndarray (n_w,)
        rad/s.
    alphas : ndarray (n_a,)
        Scheduling values of the closed loops.
    open_loop : ndarray (n_w, 2, n_u)
        ``d_r -> [z1; z2]`` without feedback, ``G_z W_r`` (m per unit-ASD input).
    closed_loop : ndarray (n_a, n_w, 2, n_u)
        ``G_z (I + K(alpha) G_y)^-1 W_r``.
    asd_open, asd_closed : ndarray (n_w, 2), (n_a, n_w, 2)
        ASD (m/sqrt(Hz)) of z1, z2 when both d_r channels are white with unit one-sided ASD:
        the 2-norm of each transfer row.
    closed_loop_stable : ndarray of bool (n_a,)
    """

    omega: np.ndarray
    alphas: np.ndarray
    open_loop: np.ndarray
    closed_loop: np.ndarray
    asd_open: np.ndarray
    asd_closed: np.ndarray
    closed_loop_stable: np.ndarray


def _freqresp(S: control.StateSpace, omega) -> np.ndarray:
    """(n_w, p, m) frequency response."""
    return np.asarray(S(1j * np.asarray(omega))).reshape(S.noutputs, S.ninputs, -1).transpose(2, 0, 1)


def virtual_sensing(G_sys, K, W_r, omega, alphas=(-1.0, 0.0, 1.0)) -> VirtualSensing:
    """ASD of the proof-mass displacements ``d_r -> [z1 z2]`` from ``G_sys`` (paper Fig. 18).

    ``G_sys`` replaces ``G_exp`` in Fig. 10: ``u = W_r d_r + K(alpha) y_k``, ``y_k = -y`` (noise
    off), so ``u = (I + K G_y)^-1 W_r d_r`` and ``z = G_z u``.

    Parameters
    ----------
    G_sys : control.StateSpace or UncertainSystem
        Physical model with outputs ``[y; z1; z2]`` (rad; m), e.g.
        ``structure.gsys_statespace(outputs=("y", "z1", "z2"))``; an uncertain one is taken at its
        nominal.
    K : LPV controller (``.at(alpha)``) or control.StateSpace
        ``n_u x 1``, ``u_k = K y_k`` (design sign convention).
    W_r : control.StateSpace
        Reference weight (``n_u x n_u``).
    omega : array_like
        rad/s.
    alphas : sequence of float in [-1, 1]

    Returns
    -------
    VirtualSensing

    Raises
    ------
    TypeError
        Wrong types.
    DimensionError
        A G_sys without the three outputs, mismatched dimensions.
    ArgumentError
        Bad alphas or frequencies.

    References
    ----------
    Paper §4.1, Fig. 18 (virtual access to signals without sensors).
    """
    if isinstance(G_sys, UncertainSystem):
        G_sys = G_sys.nominal()
    if isinstance(G_sys, control.TransferFunction):
        G_sys = control.ss(G_sys)
    if not isinstance(G_sys, control.StateSpace):
        raise TypeError(f"G_sys must be a control.StateSpace or UncertainSystem, "
                        f"got {type(G_sys).__name__}")
    if G_sys.noutputs != 3:
        raise DimensionError(f"virtual_sensing: G_sys must have the outputs [y, z1, z2] (3), got {G_sys.noutputs}; "
                         f"build it with gsys_statespace(outputs=('y', 'z1', 'z2'))")
    nu = G_sys.ninputs
    if (W_r.noutputs, W_r.ninputs) != (nu, nu):
        raise DimensionError(f"W_r must be {nu}x{nu}, got {W_r.noutputs}x{W_r.ninputs}")
    alphas = _check_alphas(alphas)
    omega = np.asarray(omega, dtype=float).ravel()
    if omega.size == 0 or not np.all(np.isfinite(omega)) or np.any(omega < 0):
        raise ArgumentError("omega must be finite non-negative frequencies (rad/s)")
    G = _freqresp(G_sys, omega)
    Wr = _freqresp(W_r, omega)
    Gy, Gz = G[:, :1, :], G[:, 1:, :]
    ol = Gz @ Wr
    cl, stable = [], []
    for a in alphas:
        Ka = _controller_at(K, a)
        if (Ka.noutputs, Ka.ninputs) != (nu, 1):
            raise DimensionError(f"K must be {nu}x1, got {Ka.noutputs}x{Ka.ninputs}")
        Kj = _freqresp(Ka, omega)
        S_in = np.linalg.inv(np.eye(nu) + Kj @ Gy)
        cl.append(Gz @ S_in @ Wr)
        # u = r - K y: negative feedback of G_y by K
        loop = control.feedback(control.ss(G_sys.A, G_sys.B, G_sys.C[:1], G_sys.D[:1]), Ka, sign=-1)
        stable.append(bool(np.all(np.real(loop.poles()) < 0)))
    cl = np.array(cl)
    return VirtualSensing(omega=omega, alphas=alphas, open_loop=ol, closed_loop=cl,
                          asd_open=np.linalg.norm(ol, axis=-1), asd_closed=np.linalg.norm(cl, axis=-1),
                          closed_loop_stable=np.array(stable))
