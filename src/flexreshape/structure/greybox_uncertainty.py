"""The experimental uncertainty set eps Delta of eq. (21) and the samples drawn from it.

G_exp is an upper LFT Delta * M with a normalised Delta; eq. (21) compares G_sys with
F_u(M, eps Delta) over ||Delta||_inf <= 1. This module scales that set (``scale_uncertainty``),
turns a worst-case perturbation found at one frequency into an admissible real LTI Delta(s)
(``realise_perturbation``: Packard-Doyle interpolation by first-order all-pass factors) and closes
it into a plant sample of the multi-model problem (``close_uncertainty``).
"""

from __future__ import annotations

import control
import numpy as np

from ..uncertain import UncertainSystem, lft

__all__ = ["scale_uncertainty", "realise_perturbation", "close_uncertainty"]


def scale_uncertainty(usys: UncertainSystem, epsilon: float) -> UncertainSystem:
    """F_u(M, eps Delta) as an uncertain system with a normalised Delta (paper eq. 21, eps Delta).

    Parameters
    ----------
    usys : UncertainSystem
    epsilon : float
        Scale of the normalised uncertainty set, 0 < epsilon <= 1.

    Returns
    -------
    UncertainSystem
        Same blocks; the Delta-channel outputs z of M are multiplied by epsilon.

    Raises
    ------
    TypeError, ValueError
        For a non-uncertain system or epsilon outside (0, 1].
    """
    if not isinstance(usys, UncertainSystem):
        raise TypeError(f"scale_uncertainty: usys must be an UncertainSystem, got {type(usys).__name__}")
    if not (np.isscalar(epsilon) and np.isfinite(epsilon) and 0 < epsilon <= 1):
        raise ValueError(f"scale_uncertainty: epsilon must lie in (0, 1], got {epsilon!r}")
    M, nz = usys.M, usys.nz
    S = np.ones(M.noutputs)
    S[:nz] = epsilon
    Ms = control.ss(M.A, M.B, S[:, None] * np.asarray(M.C), S[:, None] * np.asarray(M.D))
    return UncertainSystem.from_lft(Ms, usys.blk, names=[b.name for b in usys.blocks])


def _allpass_scalar(c: complex, omega: float) -> control.StateSpace:
    """Real LTI d(s) with |d(jw)| = |c| for all w and d(j omega) = c (first-order all-pass)."""
    mag, phi = abs(c), float(np.angle(c))
    if mag == 0 or omega <= 0 or abs(np.sin(phi)) < 1e-12:
        return control.ss([], [], [], [[np.real(c) if mag else 0.0]])
    sign = 1.0
    if phi > 0:  # (a - s)/(a + s) has phase in (-pi, 0): flip the sign for the upper half-plane
        sign, phi = -1.0, phi - np.pi
    a = omega / np.tan(-phi / 2.0)
    return sign * mag * control.ss(control.tf([-1.0, a], [1.0, a]))


def realise_perturbation(usys: UncertainSystem, delta, omega_rad_s: float) -> control.StateSpace:
    """An admissible real LTI Delta(s) with Delta(j omega) = delta (Packard–Doyle interpolation).

    Real blocks take the real part of their value (clipped to [-1, 1]); a complex block's value
    D0 is replaced by its rank-one part sigma_1 u_1 v_1^H (the worst case found by the mu lower bound
    is rank one), each entry of u_1 and conj(v_1) realised by a first-order all-pass of that
    modulus, so that ||Delta_i||_inf = sigma_1 <= 1.

    Parameters
    ----------
    usys : UncertainSystem
        Defines the block structure (``blocks`` in Delta-channel order).
    delta : ndarray (nw, nz), complex
        Perturbation at the frequency omega_rad_s, e.g. ``WorstCaseGain.delta``.
    omega_rad_s : float
        Interpolation frequency (rad/s), >= 0.

    Returns
    -------
    control.StateSpace
        nw x nz block-diagonal Delta(s) in the block order of usys.

    Raises
    ------
    ValueError
        If delta has the wrong shape or omega_rad_s is negative.

    References
    ----------
    A. Packard, J. Doyle, "The complex structured singular value", Automatica 29 (1993), §9.
    """
    delta = np.asarray(delta, dtype=complex)
    if delta.shape != (usys.nw, usys.nz):
        raise ValueError(f"realise_perturbation: delta must be {usys.nw} x {usys.nz}, got {delta.shape}")
    if not (np.isfinite(omega_rad_s) and omega_rad_s >= 0):
        raise ValueError(f"realise_perturbation: omega_rad_s must be >= 0, got {omega_rad_s!r}")
    parts = []
    r0 = c0 = 0
    for b in usys.blocks:
        D0 = delta[r0:r0 + b.n_w, c0:c0 + b.n_z]
        if b.kind == "real":
            d = float(np.clip(np.real(D0[0, 0]), -1.0, 1.0))
            parts.append(control.ss([], [], [], d * np.eye(b.n_w)))
        else:
            U, s, Vh = np.linalg.svd(D0)
            sig = min(float(s[0]), 1.0)
            u = [_allpass_scalar(x, omega_rad_s) for x in U[:, 0]]
            v = [_allpass_scalar(x, omega_rad_s) for x in Vh[0]]
            col = control.append(*u) * control.ss([], [], [], np.ones((len(u), 1)))
            row = control.ss([], [], [], np.ones((1, len(v)))) * control.append(*v)
            parts.append(sig * (col * row))
        r0 += b.n_w
        c0 += b.n_z
    return control.append(*parts)


def _reorder_delta(source: UncertainSystem, delta, target: UncertainSystem) -> np.ndarray:
    """A perturbation of source's block structure rewritten in target's block order (by name)."""
    parts, r0, c0 = {}, 0, 0
    for b in source.blocks:
        parts[b.name] = delta[r0:r0 + b.n_w, c0:c0 + b.n_z]
        r0, c0 = r0 + b.n_w, c0 + b.n_z
    out = np.zeros((target.nw, target.nz), complex)
    r0 = c0 = 0
    for b in target.blocks:
        out[r0:r0 + b.n_w, c0:c0 + b.n_z] = parts[b.name]
        r0, c0 = r0 + b.n_w, c0 + b.n_z
    return out


def close_uncertainty(usys: UncertainSystem, Delta: control.StateSpace) -> control.StateSpace:
    """F_u(M, Delta) for an LTI Delta(s) (nw x nz) in the block order of usys."""
    return lft(usys.M, Delta, kind="upper").nominal()
