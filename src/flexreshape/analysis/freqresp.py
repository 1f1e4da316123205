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
    first), computed in the eigenvector basis of ``A`` with a check against a direct solve, and by
    the direct solve where that basis is ill-conditioned: about ten times faster on the thousands
    of frequencies of a closed-loop FRF (:func:`flexreshape.uncertain` realisation evaluation).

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
    return R.frequency_response(R.Realization(A, B, C, D, dt), w)
