"""Disturbance and performance weights of the reshaping design (paper §3.1 items 2 and 4, Fig. 10).

Units: rad for the pitch, V for the coil voltages, s for time; every weight maps a unit-ASD
normalised signal to a physical ASD (``W_r``: V/sqrt(Hz), ``W_n``: rad/sqrt(Hz)) or a physical
signal to a normalised one (``W_u = 1/w_u``: per V/sqrt(Hz), ``W_p = 1/w_p``: per rad/sqrt(Hz)).
Frequencies are rad/s in the API unless named ``*_hz``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy import linalg, signal

from flexreshape.errors import ArgumentError, DimensionError, NotStableError

__all__ = [
    "DesignWeights",
    "bias_weight",
    "design_weights",
    "effort_weight",
    "reference_weight",
    "tracking_bound",
    "tracking_weight",
]


def _positive(value, arg):
    if isinstance(value, bool) or np.ndim(value) != 0 or not np.isreal(value):
        raise ArgumentError(f"{arg} must be a positive finite number, got {value!r}")
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ArgumentError(f"{arg} must be a positive finite number, got {value!r}")
    return v


def _band(band_hz):
    try:
        lo, hi = (float(f) for f in band_hz)
    except (TypeError, ValueError):
        raise ArgumentError(f"band_hz must be a pair (lo, hi) in Hz, got {band_hz!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ArgumentError(f"band_hz must satisfy 0 < lo < hi (Hz), got {band_hz!r}")
    return lo, hi


def _h2_norm(sys: control.StateSpace) -> float:
    """||G||_2 of a stable strictly proper system from the controllability Gramian."""
    P = linalg.solve_continuous_lyapunov(sys.A, -sys.B @ sys.B.T)
    return float(np.sqrt(np.trace(sys.C @ P @ sys.C.T)))


def reference_weight(rms_v: float, *, band_hz=(5.0, 200.0), order: int = 4,
                     n_inputs: int = 2) -> control.StateSpace:
    """W_r: a scaled Butterworth band-pass shaping the reference inputs (paper §3.1 item 2).

    The scaling makes the one-sided ASD ``|W_r(j 2 pi f)|`` of each channel carry the RMS of the
    identification input: ``integral_0^inf |W_r(j 2 pi f)|^2 df = rms_v^2``, i.e.
    ``||w_r||_2 = sqrt(2) rms_v`` (the two-sided H2 norm counts negative frequencies too).

    Parameters
    ----------
    rms_v : float
        RMS of each identification input signal, V: the reference weight is scaled to the
        identification input amplitude.
    band_hz : (float, float)
        -3 dB pass band, Hz (paper: 5-200 Hz).
    order : int
        Even order of the band-pass filter (paper: 4, a 2nd-order low-pass prototype).
    n_inputs : int
        Number of reference channels (= plant inputs); ``W_r = w_r I``.

    Returns
    -------
    control.StateSpace
        ``n_inputs x n_inputs``, V/sqrt(Hz) per unit-ASD input.

    Raises
    ------
    ArgumentError
        Non-positive ``rms_v``, a bad band, an odd or non-positive ``order``, ``n_inputs < 1``.

    References
    ----------
    Paper §3.1 item 2 and §2.2.1 (identification signals).
    """
    rms = _positive(rms_v, "rms_v")
    lo, hi = _band(band_hz)
    if isinstance(order, bool) or int(order) != order or order <= 0 or order % 2:
        raise ArgumentError(f"order must be a positive even integer, got {order!r}")
    if isinstance(n_inputs, bool) or int(n_inputs) != n_inputs or n_inputs < 1:
        raise ArgumentError(f"n_inputs must be a positive integer, got {n_inputs!r}")
    b, a = signal.butter(int(order) // 2, [2 * np.pi * lo, 2 * np.pi * hi], btype="bandpass",
                         analog=True)
    w = control.ss(control.tf(b, a))
    w = w * (np.sqrt(2.0) * rms / _h2_norm(w))
    return control.append(*([w] * int(n_inputs))) if n_inputs > 1 else w


def effort_weight(w_u: float = 5e-3, *, n_inputs: int = 2) -> control.StateSpace:
    """W_u = w_u^-1 I: the bound ``w_u`` (V/sqrt(Hz)) on the ASD of each coil voltage.

    With ``w_u = 5e-3`` V/sqrt(Hz) the RMS stays below 0.1 V up to 200 Hz (paper §3.1 item 4:
    ``5e-3 * sqrt(200 Hz) = 0.07 V`` per channel).

    Raises
    ------
    ArgumentError
        Non-positive ``w_u`` or ``n_inputs < 1``.

    References
    ----------
    Paper §3.1 item 4.
    """
    v = _positive(w_u, "w_u")
    if isinstance(n_inputs, bool) or int(n_inputs) != n_inputs or n_inputs < 1:
        raise ArgumentError(f"n_inputs must be a positive integer, got {n_inputs!r}")
    return control.ss(np.zeros((0, 0)), np.zeros((0, n_inputs)), np.zeros((n_inputs, 0)),
                      np.eye(int(n_inputs)) / v)


def bias_weight(bias_rad, *, w_u: float = 5e-3, effort_v: float = 0.01, corner_hz: float = 0.1,
                n_outputs: int = 1) -> control.StateSpace:
    """W_b: a first-order low-pass on the measurement channel that stands for the static sensor bias.

    The noise weight W_n bounds the measured noise ASD over 7-160 Hz (eq. 1), so the design does not
    see the static misalignment bias b of the autocollimator (paper Fig. 2b: about 6.55 urad, below
    0.1 Hz). A controller with a large static gain then turns b into a constant coil voltage
    K(0) b: with the inertial actuators' zero static gain that voltage does nothing but use the
    0.1 V RMS budget (measured on a design without it: |K(0)| = 1.7e4 V/rad at alpha = 1, 0.11 V
    of DC on the twin, docs/design.md). Adding ``W_b`` to W_n puts the bias into the effort channel
    ``e_u = W_u K S (W_n + W_b) d_n``: at gamma = 1 its static part bounds
    ``|K(0) S(0)| |b| <= effort_v``.

    ``W_b(s) = beta wc / (s + wc)`` per output, ``beta = |b| w_u / effort_v``, ``wc = 2 pi corner_hz``.

    Parameters
    ----------
    bias_rad : float or array_like (n_outputs,)
        Static bias of each measured output, rad (``flexreshape.ident.sensor_bias``).
    w_u : float
        The effort bound of W_u, V/sqrt(Hz) (:func:`effort_weight`).
    effort_v : float
        Static coil voltage the bias may cause at gamma = 1, V (default 0.01: 10 % of the 0.1 V
        RMS limit).
    corner_hz : float
        Corner of the low-pass, Hz (the paper's bias lies below 0.1 Hz).
    n_outputs : int
        Number of measured outputs (when ``bias_rad`` is a scalar).

    Returns
    -------
    control.StateSpace
        n_outputs x n_outputs, diagonal, strictly proper, stable; the zero system's gain where
        ``b = 0``.

    Raises
    ------
    DimensionError
        A ``bias_rad`` whose size does not match ``n_outputs``.
    ArgumentError
        Non-finite ``bias_rad``; non-positive ``w_u``, ``effort_v`` or ``corner_hz``.

    References
    ----------
    Paper §2.2.1 (Fig. 2b) and §3.1 item 4.
    """
    wu = _positive(w_u, "w_u")
    ev = _positive(effort_v, "effort_v")
    wc = 2 * np.pi * _positive(corner_hz, "corner_hz")
    b = np.abs(np.atleast_1d(np.asarray(bias_rad, dtype=float))).ravel()
    if np.ndim(bias_rad) == 0:
        if isinstance(n_outputs, bool) or int(n_outputs) != n_outputs or n_outputs < 1:
            raise ArgumentError(f"n_outputs must be a positive integer, got {n_outputs!r}")
        b = np.full(int(n_outputs), b[0])
    elif b.size != n_outputs and n_outputs != 1:
        raise DimensionError(f"bias_rad must have n_outputs = {n_outputs} entries, got {b.size}")
    if not np.all(np.isfinite(b)):
        raise ArgumentError(f"bias_rad must be finite, got {bias_rad!r}")
    n = b.size
    return control.ss(-wc * np.eye(n), np.eye(n), np.diag(b * wu / ev * wc), np.zeros((n, n)))


def tracking_bound(*, inside: float = 50e-6, outside: float = 500e-6,
                   band_hz=(7.0, 70.0)) -> control.StateSpace:
    """w_p: the 4th-order band-stop bound on the tracking-error ASD (rad/sqrt(Hz)).

    ``|w_p| -> outside`` at 0 and infinity and ``-> inside`` at the band centre
    ``sqrt(f_lo f_hi)``; it crosses the geometric mean ``sqrt(inside * outside)`` exactly at the
    band edges. Built from the second-order shelving prototype
    ``F(p) = inside (p^2 + sqrt(2) a p + a^2) / (p^2 + sqrt(2) b p + b^2)`` with ``a = 1/b =
    (outside/inside)^(1/4)`` (so ``F(0) = outside``, ``F(inf) = inside``, ``|F(j)| = sqrt(inside
    outside)``), mapped by the low-pass to band-stop transform ``p = B s / (s^2 + w0^2)``. Both
    numerator and denominator are Butterworth-like, so ``w_p`` is stable and minimum phase and
    ``W_p = 1/w_p`` is a stable weight.

    Parameters
    ----------
    inside, outside : float
        ASD bounds inside and outside the band, rad/sqrt(Hz), ``inside < outside`` (paper: 50 and
        500 urad/sqrt(Hz)).
    band_hz : (float, float)
        Stop band, Hz (paper: 7-70 Hz).

    Returns
    -------
    control.StateSpace
        SISO, 4 states.

    Raises
    ------
    ArgumentError
        Non-positive levels, ``inside >= outside``, a bad band.

    References
    ----------
    Paper §3.1 item 4; A. V. Oppenheim & R. W. Schafer, *Discrete-Time Signal Processing*, §7.1
    (analog frequency transformations).
    """
    lo_lvl = _positive(inside, "inside")
    hi_lvl = _positive(outside, "outside")
    if lo_lvl >= hi_lvl:
        raise ArgumentError(f"inside must be below outside, got inside={inside}, outside={outside}")
    lo, hi = _band(band_hz)
    w1, w2 = 2 * np.pi * lo, 2 * np.pi * hi
    w0sq, bw = w1 * w2, w2 - w1
    a = (hi_lvl / lo_lvl) ** 0.25
    b = 1.0 / a
    q = np.array([1.0, 0.0, w0sq])  # s^2 + w0^2

    def mapped(c):
        # (p^2 + sqrt2 c p + c^2) (s^2 + w0^2)^2 with p = bw s / (s^2 + w0^2)
        return (np.polyadd(np.polyadd([bw**2, 0.0, 0.0], np.sqrt(2) * c * bw * np.polymul([1.0, 0.0], q)),
                           c**2 * np.polymul(q, q)))

    num, den = lo_lvl * mapped(a), mapped(b)
    return control.ss(control.tf(num, den))


def tracking_weight(**kwargs) -> control.StateSpace:
    """W_p = 1/w_p with w_p from :func:`tracking_bound` (same keywords); per rad/sqrt(Hz).

    References
    ----------
    Paper §3.1 item 4.
    """
    wp = control.tf(tracking_bound(**kwargs))
    return control.ss(control.tf(wp.den[0][0], wp.num[0][0]))


@dataclass(frozen=True, eq=False)
class DesignWeights:
    """The four weights of Fig. 10 as ``control.StateSpace``.

    Attributes
    ----------
    W_n : control.StateSpace
        Noise weight, ny x ny, rad/sqrt(Hz) per unit-ASD input (from identification, eq. 1).
    W_r : control.StateSpace
        Reference weight, nu x nu, V/sqrt(Hz).
    W_u : control.StateSpace
        Effort weight, nu x nu, 1/(V/sqrt(Hz)).
    W_p : control.StateSpace
        Tracking weight, ny x ny, 1/(rad/sqrt(Hz)).
    """

    W_n: control.StateSpace
    W_r: control.StateSpace
    W_u: control.StateSpace
    W_p: control.StateSpace

    def gains(self, omega_rad_s) -> dict:
        """``sigma_max`` of each weight at the frequencies ``omega_rad_s`` (dict of arrays)."""
        omega = np.asarray(omega_rad_s, dtype=float).ravel()
        out = {}
        for name in ("W_n", "W_r", "W_u", "W_p"):
            W = getattr(self, name)
            resp = np.asarray(W(1j * omega)).reshape(W.noutputs, W.ninputs, omega.size)
            out[name] = np.array([np.linalg.norm(resp[:, :, k], 2) for k in range(omega.size)])
        return out


def design_weights(W_n, rms_v: float, *, w_u: float = 5e-3, n_inputs: int = 2,
                   reference_band_hz=(5.0, 200.0), tracking_inside: float = 50e-6,
                   tracking_outside: float = 500e-6, tracking_band_hz=(7.0, 70.0),
                   bias_rad=None, bias_effort_v: float = 0.01) -> DesignWeights:
    """The paper's weights: W_n as given (plus the bias term), W_r, W_u and W_p by the paper's rules.

    Parameters
    ----------
    W_n : control.StateSpace, TransferFunction or float
        Noise weight from identification (eq. 1), rad/sqrt(Hz); must be stable and biproper so that
        the measurement channel is regular for ``hinfsyn`` (a float is a constant ASD level).
    rms_v : float
        RMS of the identification inputs, V (scales W_r).
    w_u, tracking_inside, tracking_outside : float
        Effort bound (V/sqrt(Hz)) and tracking-error bounds (rad/sqrt(Hz)).
    bias_rad : float, array_like (ny,) or None
        Static sensor bias, rad (``flexreshape.ident.sensor_bias``). If given, the measurement
        weight becomes ``W_n + bias_weight(bias_rad)`` (:func:`bias_weight`); None keeps W_n.
    bias_effort_v : float
        ``effort_v`` of :func:`bias_weight`, V.
    n_inputs : int
        Number of actuators.
    reference_band_hz, tracking_band_hz : (float, float)
        Bands, Hz.

    Returns
    -------
    DesignWeights

    Raises
    ------
    TypeError
        ``W_n`` of an unsupported type.
    NotStableError
        An unstable ``W_n``.
    DimensionError
        A ``W_n`` that is not square.
    ArgumentError
        A non-finite ``W_n``, and the errors of the individual weight functions.

    References
    ----------
    Paper §3.1 items 2 and 4, Fig. 10.
    """
    if isinstance(W_n, bool):
        raise TypeError("W_n must be a control.StateSpace, TransferFunction or float")
    if isinstance(W_n, int | float | np.floating | np.integer):
        W_n = control.ss([], [], [], [[_positive(W_n, "W_n")]])
    elif isinstance(W_n, control.TransferFunction):
        W_n = control.ss(W_n)
    if not isinstance(W_n, control.StateSpace):
        raise TypeError(f"W_n must be a control.StateSpace, TransferFunction or "
                        f"float, got {type(W_n).__name__}")
    for name in "ABCD":
        if not np.all(np.isfinite(getattr(W_n, name))):
            raise ArgumentError(f"W_n.{name} contains NaN or Inf")
    if W_n.nstates and np.max(np.linalg.eigvals(W_n.A).real) >= 0:
        raise NotStableError("W_n must be stable (all poles in Re s < 0)")
    if W_n.ninputs != W_n.noutputs:
        raise DimensionError(f"W_n must be square (ny x ny), got "
                         f"{W_n.noutputs}x{W_n.ninputs}")
    if bias_rad is not None:
        W_n = control.parallel(W_n, bias_weight(bias_rad, w_u=w_u, effort_v=bias_effort_v,
                                                n_outputs=W_n.noutputs))
    return DesignWeights(
        W_n=W_n,
        W_r=reference_weight(rms_v, band_hz=reference_band_hz, n_inputs=n_inputs),
        W_u=effort_weight(w_u, n_inputs=n_inputs),
        W_p=tracking_weight(inside=tracking_inside, outside=tracking_outside,
                            band_hz=tracking_band_hz),
    )
