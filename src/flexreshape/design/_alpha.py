"""Argument helpers shared by the robust analysis and the virtual sensing of the design."""

from __future__ import annotations

import control
import numpy as np

from flexreshape.errors import ArgumentError


def _controller_at(K, alpha):
    if hasattr(K, "at"):
        return K.at(float(alpha))
    if isinstance(K, control.TransferFunction | control.StateSpace):
        return control.ss(K)
    raise TypeError(f"K must be an LPV controller with .at(alpha) or a "
                    f"control.StateSpace, got {type(K).__name__}")


def _check_alphas(alphas, arg: str = "alphas"):
    """``alphas`` as a 1-D float array, or an ArgumentError naming the argument ``arg``."""
    try:
        a = np.asarray(alphas, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ArgumentError(f"{arg} must be numbers in [-1, 1], got {alphas!r}") from None
    if a.size == 0 or not np.all(np.isfinite(a)) or np.any(np.abs(a) > 1):
        raise ArgumentError(f"{arg} must be a non-empty array in [-1, 1], got {alphas!r}")
    return a
