"""Closed-loop check of the discretisation: continuous loop against the sampled-data loop.

The continuous design loop is ``y = G (r + K(alpha) y)`` (u = K y, positive feedback as in
``control.hinfsyn``; paper Fig. 10 with u = r + u_k).  The discrete loop closes the same plant with
``Kd(alpha)(e^{jwT})`` (and optionally a computational delay of d samples).  Which plant response
the discrete loop sees depends on where G came from:

- ``plant_response="continuous"`` (default): G(jw) itself.  Right for a model identified from
  sampled data (G_exp is a fit of the measured u[k] -> y[k] FRF, so it already contains the hold and
  the sampling), and the comparison then isolates the discretisation of the controller;
- ``plant_response="zoh"``: ``Gd = c2d(G, T, "zoh")``, for a physical continuous model (G_sys) behind
  the DAC's zero-order hold; the comparison then also contains the hold's half-sample lag
  (about w T / 2 relative, 31 % at 200 Hz for T = 0.5 ms).

Stability is always checked on the physical sampled-data loop, ``Gd`` (ZOH) with ``Kd(alpha)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from flexreshape.analysis import freqresp
from flexreshape.errors import ArgumentError, DimensionError
from flexreshape.runtime.lpv import AffineStateSpace
from flexreshape.runtime.tustin import TustinLPV, _controller_poles, _frequency_grid

__all__ = ["ClosedLoopCheck", "check_closed_loop"]


@dataclass(frozen=True)
class ClosedLoopCheck:
    """Agreement of the continuous and sampled-data closed loops ``r -> y``.

    Attributes
    ----------
    max_rel_error : float
        Max over alpha and frequency of ``sigma_max(Td - Tc) / sigma_max(Tc)``.
    worst_alpha, worst_frequency_hz : float
        Where it occurs.
    discrete_spectral_radius : ndarray, shape (n_alpha,)
        Spectral radius of each discrete closed loop (< 1: stable).
    continuous_abscissa : ndarray, shape (n_alpha,)
        Largest real part of the poles of each continuous closed loop, rad/s (< 0: stable).
    alphas, frequencies_hz : ndarray
    rel_error : ndarray, shape (n_alpha, n_freq)
    """

    max_rel_error: float
    worst_alpha: float
    worst_frequency_hz: float
    discrete_spectral_radius: np.ndarray
    continuous_abscissa: np.ndarray
    alphas: np.ndarray
    frequencies_hz: np.ndarray
    rel_error: np.ndarray

    @property
    def stable(self) -> bool:
        """Whether every continuous and every discrete closed loop is stable."""
        return bool(np.all(self.discrete_spectral_radius < 1) and np.all(self.continuous_abscissa < 0))


def _response(sys: control.StateSpace, omega: np.ndarray) -> np.ndarray:
    return freqresp(sys, omega)


def _delay(p: int, d: int, T: float) -> control.StateSpace:
    """``z^-d I_p`` as a shift register (identity for d = 0)."""
    if d == 0:
        return control.ss(np.zeros((0, 0)), np.zeros((0, p)), np.zeros((p, 0)), np.eye(p), T)
    A = np.kron(np.eye(d, k=-1), np.eye(p))
    B = np.kron(np.eye(d)[:, :1], np.eye(p))
    C = np.kron(np.eye(d)[-1:, :], np.eye(p))
    return control.ss(A, B, C, np.zeros((p, p)), T)


def _closed(G: np.ndarray, K: np.ndarray, sign: float) -> np.ndarray:
    """``(I - sign G K)^-1 G`` per frequency."""
    n_y = G.shape[1]
    return np.linalg.solve(np.eye(n_y)[None] - sign * G @ K, G)


def check_closed_loop(
    plant,
    continuous,
    discrete,
    *,
    f_max_hz: float = 200.0,
    alphas=None,
    delay_samples: int = 0,
    sign: int = 1,
    plant_response: str = "continuous",
    n_freq: int = 400,
) -> ClosedLoopCheck:
    """Compare the continuous closed loop with the sampled-data one, for frozen alpha.

    Parameters
    ----------
    plant : control.StateSpace
        Continuous plant G from u (controller outputs) to y (controller inputs).
    continuous : AffineStateSpace, tuple (K0, K1), or object with ``K0``, ``K1`` (continuous)
        The continuous controller K(alpha) (eq. 23).
    discrete : AffineStateSpace, TustinLPV, tuple (Kd0, Kd1) (discrete), or an ``LPVController``
        The discrete controller; an ``LPVController`` is evaluated through its ``at(alpha)``, so a
        ``TustinExactController`` is checked with its exact matrices.
    f_max_hz : float
        Upper end of the band in Hz (default 200 Hz), below Nyquist.
    alphas : array_like or None
        Frozen alpha values (default 5 points over [-1, 1], the paper's experiments).
    delay_samples : int
        Computational delay in the discrete loop, in samples (the twin has one).
    sign : {1, -1}
        Loop sign: u = r + sign * K y.  1 is the ``hinfsyn`` / paper convention.
    plant_response : {"continuous", "zoh"}
        Plant response in the discrete loop: G(jw) (a model identified from sampled data), or the
        ZOH equivalent (a physical continuous model); see the module docstring.
    n_freq : int
        Points of the log grid before densification around the lightly damped poles of the plant
        and of the controller.

    Returns
    -------
    ClosedLoopCheck

    Raises
    ------
    TypeError
        If plant is not a ``control.StateSpace``.
    DimensionError
        If the plant and the controllers' dimensions do not close a loop.
    ArgumentError
        On a discrete plant, a band beyond Nyquist, a negative delay, a bad sign or plant_response.

    References
    ----------
    Paper eq. (24) and §4.2 (Figs. 16-17); Franklin, Powell, Workman, *Digital Control of Dynamic
    Systems*, 3rd ed., §6.1 (ZOH equivalent) and §6.3 (bilinear transform).
    """
    from flexreshape.runtime.controller import LPVController

    if not isinstance(plant, control.StateSpace):
        raise TypeError(f"plant must be a control.StateSpace, got {type(plant).__name__}")
    if plant.dt not in (None, 0):
        raise ArgumentError(f"plant must be continuous-time (it is discretised here), got dt={plant.dt}")
    Kc = AffineStateSpace.coerce(continuous, discrete=False, name="continuous")
    if isinstance(discrete, LPVController):
        frozen_d = discrete.at
        T = discrete.dt
        dims_d = (discrete.ninputs, discrete.noutputs)
    else:
        Kd = AffineStateSpace.coerce(
            discrete.discrete if isinstance(discrete, TustinLPV) else discrete, discrete=True, name="discrete"
        )
        frozen_d = Kd.at
        T = Kd.dt
        dims_d = (Kd.ninputs, Kd.noutputs)
    if (plant.noutputs, plant.ninputs) != (Kc.ninputs, Kc.noutputs) or dims_d != (Kc.ninputs, Kc.noutputs):
        raise DimensionError(
            f"plant must map the controller's {Kc.noutputs} outputs to its {Kc.ninputs} inputs "
            f"(and discrete must match continuous), got plant {plant.noutputs}x{plant.ninputs}, "
            f"discrete {dims_d[1]}x{dims_d[0]}"
        )
    if not (0 < float(f_max_hz) < 0.5 / T):
        raise ArgumentError(f"f_max_hz must be in (0, {0.5 / T:g}) Hz (Nyquist), got {f_max_hz!r}")
    if not isinstance(delay_samples, (int, np.integer)) or delay_samples < 0:
        raise ArgumentError(f"delay_samples must be a non-negative integer, got {delay_samples!r}")
    if sign not in (1, -1):
        raise ArgumentError(f"sign must be 1 or -1, got {sign!r}")
    if plant_response not in ("continuous", "zoh"):
        raise ArgumentError(f"plant_response must be 'continuous' or 'zoh', got {plant_response!r}")
    alphas = np.linspace(-1.0, 1.0, 5) if alphas is None else np.atleast_1d(np.asarray(alphas, dtype=float))
    if alphas.ndim != 1 or alphas.size == 0 or not np.all(np.isfinite(alphas)):
        raise ArgumentError(f"alphas must be a non-empty finite 1-D array, got {alphas!r}")

    Gd = control.c2d(plant, T, method="zoh")
    poles = _controller_poles(Kc, alphas) + [plant.poles()]
    f = _frequency_grid(poles, float(f_max_hz), int(n_freq))
    w = 2 * np.pi * f
    Hg = _response(plant, w)
    Hgd = _response(Gd, w) if plant_response == "zoh" else Hg
    delay = np.exp(-1j * w * T * delay_samples)[:, None, None]
    z_delay = _delay(Kc.noutputs, delay_samples, T)

    rel = np.empty((alphas.size, f.size))
    rho = np.empty(alphas.size)
    absc = np.empty(alphas.size)
    for i, a in enumerate(alphas):
        Kc_a = Kc.at(a)
        Kd_a = frozen_d(a)
        Tc = _closed(Hg, Kc.frequency_response(w, a), sign)
        Td = _closed(Hgd, _response(Kd_a, w) * delay, sign)
        rel[i] = np.linalg.norm(Td - Tc, 2, axis=(1, 2)) / np.maximum(
            np.linalg.norm(Tc, 2, axis=(1, 2)), np.finfo(float).tiny
        )
        cl_c = control.feedback(plant, Kc_a, sign=sign)
        cl_d = control.feedback(Gd, z_delay * Kd_a, sign=sign)
        absc[i] = np.max(np.real(cl_c.poles())) if cl_c.nstates else -np.inf
        rho[i] = np.max(np.abs(cl_d.poles())) if cl_d.nstates else 0.0
    i, j = np.unravel_index(np.argmax(rel), rel.shape)
    return ClosedLoopCheck(
        max_rel_error=float(rel[i, j]),
        worst_alpha=float(alphas[i]),
        worst_frequency_hz=float(f[j]),
        discrete_spectral_radius=rho,
        continuous_abscissa=absc,
        alphas=alphas,
        frequencies_hz=f,
        rel_error=rel,
    )
