"""Frequency grids for mu sweeps: a log grid plus dense points around every lightly damped pole."""

from __future__ import annotations

import numpy as np

__all__ = ["analysis_grid", "continuous_poles"]


def continuous_poles(A, dt):
    """Poles of a realisation as continuous-time values (s = log(z) / dt for a discrete system)."""
    A = np.asarray(A, dtype=float)
    if A.shape[0] == 0:
        return np.zeros(0, dtype=complex)
    lam = np.linalg.eigvals(A)
    if dt:
        with np.errstate(divide="ignore"):
            lam = np.log(lam.astype(complex)) / dt
        lam = lam[np.isfinite(lam)]
    return lam


def analysis_grid(
    A, dt=0.0, n_log=200, n_per_mode=41, zeta_light=0.2, span=(1e-2, 1e2), omega_range=None
):
    """Frequencies (rad/s) for a mu sweep of a system with state matrix A.

    Parameters
    ----------
    A : ndarray (n, n)
        State matrix (continuous time, or discrete with sample time ``dt``).
    dt : float
        0 for continuous time, else the sample time (s); frequencies stop at pi / dt.
    n_log : int
        Points of the logarithmic grid.
    n_per_mode : int
        Points placed around each lightly damped pole, spaced in units of its half-power bandwidth
        zeta * w_n (from -8 to +8 half-bandwidths, denser near the centre), so that the resonance
        peak is sampled within about 1 % of its half-bandwidth.
    zeta_light : float
        Poles with damping ratio below this get dense points.
    span : (float, float)
        The log grid spans [span[0] * w_min, span[1] * w_max] over the pole magnitudes.
    omega_range : (float, float), optional
        Explicit log-grid range (rad/s).

    Returns
    -------
    ndarray
        Sorted unique frequencies, including 0.

    References
    ----------
    Dense placement around lightly damped modes: a resonance of damping zeta has half-power
    bandwidth 2 zeta omega, which the grid must resolve.
    """
    p = continuous_poles(A, dt)
    mags = np.abs(p[np.abs(p) > 0])
    nyq = np.pi / dt if dt else np.inf
    if omega_range is None:
        lo = span[0] * (mags.min() if mags.size else 1.0)
        hi = span[1] * (mags.max() if mags.size else 1.0)
    else:
        lo, hi = omega_range
    hi = min(hi, nyq)
    lo = min(lo, 0.5 * hi)
    grid = [np.logspace(np.log10(lo), np.log10(hi), n_log), [0.0]]
    # Symmetric offsets concentrated near the peak: u in [-1, 1] mapped by u^3 to +-8 half-bandwidths.
    u = np.linspace(-1.0, 1.0, n_per_mode)
    offsets = 8.0 * np.sign(u) * np.abs(u) ** 2
    for lam in p:
        wn = abs(lam)
        if wn == 0 or lam.imag < 0:
            continue
        zeta = -lam.real / wn
        if zeta < zeta_light and lam.imag > 0:
            wd = lam.imag
            half = max(zeta * wn, 1e-12 * wn)
            grid.append(wd + half * offsets)
    if np.isfinite(nyq):
        grid.append([nyq])
    w = np.concatenate(grid)
    w = w[(w >= 0) & (w <= nyq)]
    return np.unique(w)
