"""Predicted closed-loop responses from a plant model (paper §4.2, Figs. 16 and 17).

The loop that the twin (and the rig) runs is

    y = G (r + z^-d u),   u = Kd(alpha) y      (d = 1 sample of computational delay)

so, with the scalar loop gain L = z^-d G Kd,

    r -> y :  T_ry = G / (1 - L)                 (1 x 2)
    d -> y :  S    = 1 / (1 - L)                 (output disturbance, e.g. the open-loop noise)
    r -> u :  T_ur = z^-d Kd G / (1 - L)         (2 x 2; u = the controller part of the coil voltage)
    d -> u :  T_ud = z^-d Kd / (1 - L)           (2 x 1)

at z = exp(j w T). Which G(.) the discrete loop sees depends on where the model came from (as in
``runtime.check_closed_loop``): ``plant_response="sampled"`` evaluates a continuous G at j w, right
for G_exp (a fit of sampled FRFs u[k] -> y[k] that already contains hold and sampling);
``"zoh"`` discretises a continuous physical model (G_sys) with a zero-order hold; a discrete model
is evaluated at z.

The uncertain band: the plant's normalised uncertainty is scaled to ``sigma_max(Delta) <= epsilon``
(paper: epsilon = 0.1, "a reduced uncertainty subset scaled to 10 %") by ``UncertainSystem.scaled``,
and ``UncertainSystem.sample`` draws instances (uniform real parameters, complex
blocks as real norm-bounded all-pass systems, as MATLAB ``usample``). The band is the pointwise
min/max gain over the nominal and the samples: an inner estimate of the set's band.

The certified outer band: at each frequency the closed loop is itself an LFT of Delta,

    z = N11 w + N12 r,  y = N21 w + N22 r,  w = Delta z,
    S0 = 1 / (1 - z^-d P22 K),  N11 = P11 + z^-d P12 K S0 P21,  N12 = P12 (I + z^-d K S0 P22),
    N21 = S0 P21,  N22 = S0 P22 = T_ry,

(P the plant's LFT, Delta channels first), and ``analysis.DeviationBound`` bounds |T_ry(Delta) -
T_ry| by a radius r for every Delta of the epsilon-set (:func:`certified_band_radius`); every member
of the set lies in [|T_ry| - r, |T_ry| + r].
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from flexreshape.analysis import DeviationBound, freqresp
from flexreshape.errors import ArgumentError, DimensionError
from flexreshape.uncertain import UncertainSystem

from .controller import frozen_controller

__all__ = ["PredictedResponse", "band_samples", "scale_uncertainty", "predicted_closed_loop",
           "loop_responses", "closed_loop_lft", "certified_band_radius"]


@dataclass(frozen=True)
class PredictedResponse:
    """Predicted closed-loop transfers at one alpha: nominal and uncertain samples.

    Attributes
    ----------
    alpha : float
    f_hz : ndarray (n_freq,)
    epsilon : float
        Scaling of the uncertainty set.
    T_ry : ndarray (n_freq, 2) complex
        Nominal r{i} -> y (rad/V).
    S : ndarray (n_freq,) complex
        Nominal output sensitivity (disturbance at y -> y).
    T_ur : ndarray (n_freq, 2, 2) complex
        Nominal r -> u_k (V/V).
    T_ud : ndarray (n_freq, 2) complex
        Nominal output disturbance -> u_k (V/rad).
    T_ry_samples : ndarray (n_samples, n_freq, 2) complex
        r -> y of each sampled plant.
    stable : bool
        Whether the nominal sampled-data loop is stable (spectral radius below one).
    T_ry_radius : ndarray (n_freq, 2) or None
        Certified radius of |T_ry(Delta) - T_ry| over the whole epsilon-set
        (:func:`certified_band_radius`), inf where robust stability is not proved; None if not
        computed.
    """

    alpha: float
    f_hz: np.ndarray
    epsilon: float
    T_ry: np.ndarray
    S: np.ndarray
    T_ur: np.ndarray
    T_ud: np.ndarray
    T_ry_samples: np.ndarray
    stable: bool
    T_ry_radius: np.ndarray | None = None

    @property
    def gain_band(self) -> tuple[np.ndarray, np.ndarray]:
        """Pointwise (min, max) of |T_ry| over the nominal and the samples, each (n_freq, 2)."""
        g = np.abs(np.concatenate([self.T_ry[None], self.T_ry_samples]))
        return g.min(axis=0), g.max(axis=0)

    @property
    def outer_band(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Certified (lower, upper) gains, each (n_freq, 2): every member of the epsilon-set has
        lower <= |T_ry| <= upper; None without ``T_ry_radius``."""
        if self.T_ry_radius is None:
            return None
        g = np.abs(self.T_ry)
        return np.maximum(g - self.T_ry_radius, 0.0), g + self.T_ry_radius


def scale_uncertainty(G: UncertainSystem, epsilon: float) -> UncertainSystem:
    """The plant with its uncertainty set scaled to sigma_max(Delta) <= epsilon: ``G.scaled(epsilon)``.

    Each block keeps its physical meaning over the scaled range (:meth:`UncertainSystem.scaled`);
    epsilon = 0 fixes every block at its nominal value.

    Parameters
    ----------
    G : UncertainSystem
    epsilon : float in [0, 1]

    Returns
    -------
    UncertainSystem

    Raises
    ------
    TypeError, ArgumentError
        If G is not an UncertainSystem or epsilon is outside [0, 1].

    References
    ----------
    Paper §4.2 (10 % uncertainty subset), eq. (27) requirement R2.
    """
    if not isinstance(G, UncertainSystem):
        raise TypeError(f"G must be an UncertainSystem, got {type(G).__name__}")
    eps = float(epsilon)
    if not (np.isfinite(eps) and 0.0 <= eps <= 1.0):
        raise ArgumentError(f"epsilon must lie in [0, 1], got {epsilon!r}")
    return G.scaled(eps)


def band_samples(plant, epsilon: float, n_samples: int, rng=None) -> list:
    """The plant instances of :func:`predicted_closed_loop`'s band: ``n_samples`` draws of
    ``plant.scaled(epsilon)`` (``UncertainSystem.sample``), none for a ``StateSpace`` plant, for
    ``n_samples = 0`` or ``epsilon = 0``.

    Drawing them apart from the evaluation lets several predictions share one generator in a
    fixed order while their evaluations run as independent tasks (``validation.run``).

    Raises
    ------
    TypeError
        A plant that is neither an UncertainSystem nor a control.StateSpace.
    ArgumentError
        ``epsilon`` outside [0, 1] or ``n_samples`` not an integer >= 0.
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 0:
        raise ArgumentError(f"n_samples must be an integer >= 0, got {n_samples!r}")
    if isinstance(plant, control.StateSpace):
        return []
    if not isinstance(plant, UncertainSystem):
        raise TypeError(f"plant must be an UncertainSystem or a control.StateSpace, got {type(plant).__name__}")
    eps = float(epsilon)
    if not (np.isfinite(eps) and 0.0 <= eps <= 1.0):
        raise ArgumentError(f"epsilon must lie in [0, 1], got {epsilon!r}")
    return plant.scaled(eps).sample(int(n_samples), rng) if n_samples and eps > 0 else []


def _plant_response(G: control.StateSpace, f_hz: np.ndarray, T: float, mode: str) -> np.ndarray:
    """G at the frequencies as the sampled loop sees it, (n_freq, 2)."""
    if not isinstance(G, control.StateSpace) or G.ninputs != 2 or G.noutputs != 1:
        shape = f"{G.ninputs} inputs and {G.noutputs} outputs" if isinstance(G, control.StateSpace) \
            else type(G).__name__
        raise DimensionError(f"the plant must map 2 coil voltages to 1 measurement, got {shape}")
    if control.isdtime(G, strict=True):
        if not np.isclose(float(G.dt), T):
            raise ArgumentError(f"plant sample time {G.dt} s differs from the controller's {T} s")
    elif mode == "zoh":
        G = control.c2d(G, T, "zoh")
    return freqresp(G, 2 * np.pi * f_hz)[:, 0, :]


def _physical_loop_radius(G: control.StateSpace, K: control.StateSpace, d: int) -> float:
    """Spectral radius of the sampled-data loop: ZOH plant (or the discrete one), K, d delays."""
    Gd = G if control.isdtime(G, strict=True) else control.c2d(G, float(K.dt), "zoh")
    Kdel = K
    for _ in range(d):
        Kdel = control.ss(control.tf([1], [1, 0], K.dt)) * Kdel
    cl = control.feedback(Gd, Kdel, sign=+1)
    return float(np.max(np.abs(np.linalg.eigvals(cl.A)))) if cl.nstates else 0.0


def loop_responses(Gf: np.ndarray, Kf: np.ndarray, zd: np.ndarray):
    """Closed-loop transfers of the loop y = G (r + z^-d u), u = K y at each frequency.

    Parameters
    ----------
    Gf : ndarray (n_freq, 2) complex
        Plant response (1 x 2 per frequency).
    Kf : ndarray (n_freq, 2) complex
        Controller response (2 x 1 per frequency).
    zd : ndarray (n_freq,) complex
        Delay z^-d at each frequency.

    Returns
    -------
    T_ry (n_freq, 2), S (n_freq,), T_ur (n_freq, 2, 2), T_ud (n_freq, 2)
    """
    L = zd * np.einsum("fi,fi->f", Gf, Kf)
    S = 1.0 / (1.0 - L)
    T_ry = Gf * S[:, None]
    T_ud = (zd * S)[:, None] * Kf
    T_ur = T_ud[:, :, None] * Gf[:, None, :]
    return T_ry, S, T_ur, T_ud


def predicted_closed_loop(plant, controller, alpha: float, f_hz, *, epsilon: float = 0.1,
                          n_samples: int = 40, rng=None, delay_samples: int = 1,
                          plant_response: str = "sampled", dt: float | None = None,
                          samples=None) -> PredictedResponse:
    """Predicted closed-loop response of the sampled loop at a frozen alpha, nominal and uncertain.

    Parameters
    ----------
    plant : UncertainSystem or control.StateSpace
        Plant from the coil voltages [u1, u2] (V) to y (rad): G_exp (identified) or G_sys
        (analytical), continuous or discrete.
    controller : see :func:`~flexreshape.validation.controller.frozen_controller`
        Discrete K(alpha), u = K y.
    alpha : float
    f_hz : array_like (n_freq,)
        Frequencies (Hz), up to the Nyquist frequency of the controller.
    epsilon : float in [0, 1]
        Scaling of the uncertainty (paper: 0.1).
    n_samples : int
        Uncertain samples for the band (0 for none; ignored for a StateSpace plant).
    rng : numpy.random.Generator or int, optional
    delay_samples : int
        Computational delay d of the loop (the twin and the rig: 1).
    plant_response : {"sampled", "zoh"}
        How a continuous plant enters the sampled loop (module docstring).
    dt : float, optional
        Sample time; default the controller's.
    samples : sequence of control.StateSpace, optional
        The band's plant instances, drawn beforehand (:func:`band_samples`); then ``n_samples``
        and ``rng`` are not used.

    Returns
    -------
    PredictedResponse

    Raises
    ------
    TypeError
        A plant or controller of the wrong kind.
    DimensionError
        A plant that does not map 2 coil voltages to 1 measurement, or a controller that is not
        1-input 2-output.
    ArgumentError
        Bad frequencies, epsilon, n_samples, delay, plant_response or sample time.

    References
    ----------
    Paper §4.2 (Figs. 16, 17a), Fig. 10 (the interconnection), eq. (24) (discrete controller).
    """
    if plant_response not in ("sampled", "zoh"):
        raise ArgumentError(f"plant_response must be 'sampled' or 'zoh', got {plant_response!r}")
    if isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, np.integer)) or delay_samples < 0:
        raise ArgumentError(f"delay_samples must be an integer >= 0, got {delay_samples!r}")
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 0:
        raise ArgumentError(f"n_samples must be an integer >= 0, got {n_samples!r}")
    K = frozen_controller(controller, alpha, dt=dt)
    T = float(K.dt)
    f = np.asarray(f_hz, dtype=float).ravel()
    if f.size == 0 or not np.all(np.isfinite(f)) or np.any(f < 0) or np.any(f > 0.5 / T):
        raise ArgumentError(f"f_hz must be finite frequencies in [0, {0.5 / T}] Hz, got range "
                         f"[{np.min(f) if f.size else None}, {np.max(f) if f.size else None}]")
    if samples is None:
        samples = band_samples(plant, epsilon, n_samples, rng)
    else:
        band_samples(plant, epsilon, 0)     # the checks of the plant and epsilon
    nominal = plant.nominal() if isinstance(plant, UncertainSystem) else plant
    w = 2 * np.pi * f
    Kf = freqresp(K, w)[:, :, 0]
    zd = np.exp(-1j * w * T * int(delay_samples))
    T_ry, S, T_ur, T_ud = loop_responses(_plant_response(nominal, f, T, plant_response), Kf, zd)
    band = [loop_responses(_plant_response(Gs, f, T, plant_response), Kf, zd)[0] for Gs in samples]
    band = np.array(band) if band else np.zeros((0, f.size, 2), complex)
    rho = _physical_loop_radius(nominal, K, int(delay_samples))
    return PredictedResponse(float(alpha), f, float(epsilon), T_ry, S, T_ur, T_ud, band, bool(rho < 1.0))


def closed_loop_lft(plant: UncertainSystem, controller, alpha: float, f_hz, *, delay_samples: int = 1,
                    plant_lft=None) -> np.ndarray:
    """The closed loop r -> y as an LFT of the plant's Delta at each frequency, at a frozen alpha.

    The plant is taken as the sampled loop sees it in ``plant_response="sampled"`` mode (G_exp: a
    continuous fit of sampled FRFs evaluated at j w; a discrete plant at z).

    Parameters
    ----------
    plant : UncertainSystem
        Plant from the coil voltages [u1, u2] (V) to y (rad), Delta normalised (``scaled`` first
        for a smaller set).
    controller : see :func:`~flexreshape.validation.controller.frozen_controller`
    alpha : float
    f_hz : array_like (n_freq,)
        Frequencies (Hz), within the controller's Nyquist frequency.
    delay_samples : int
        Computational delay d of the loop.
    plant_lft : ndarray, optional
        ``plant.lft_response(2 pi f_hz)``, when the caller has it (it does not depend on alpha).

    Returns
    -------
    ndarray (n_freq, nz + 1, nw + 2) complex
        [[N11, N12], [N21, N22]] of the module docstring, Delta channels first (the layout of
        ``UncertainSystem.lft_response``); ``N22 = T_ry``.

    Raises
    ------
    TypeError
        A plant that is not an UncertainSystem; the errors of ``frozen_controller``.
    DimensionError
        A plant that does not map 2 coil voltages to 1 measurement, or a plant_lft of another shape.
    ArgumentError
        Bad frequencies or delay.

    References
    ----------
    Paper §4.2, Fig. 10 (the interconnection); module docstring.
    """
    if not isinstance(plant, UncertainSystem):
        raise TypeError(f"plant must be an UncertainSystem, got {type(plant).__name__}")
    if tuple(plant.shape) != (1, 2):
        raise DimensionError(f"the plant must map 2 coil voltages to 1 measurement, got {plant.shape}")
    if isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, np.integer)) or delay_samples < 0:
        raise ArgumentError(f"delay_samples must be an integer >= 0, got {delay_samples!r}")
    K = frozen_controller(controller, float(alpha))
    T = float(K.dt)
    f = np.asarray(f_hz, dtype=float).ravel()
    if f.size == 0 or not np.all(np.isfinite(f)) or np.any(f < 0) or np.any(f > 0.5 / T):
        raise ArgumentError(f"f_hz must be finite frequencies in [0, {0.5 / T}] Hz")
    w = 2 * np.pi * f
    nz, nw = plant.nz, plant.nw
    P = plant.lft_response(w) if plant_lft is None else np.asarray(plant_lft)
    if P.shape != (f.size, nz + 1, nw + 2):
        raise DimensionError(f"plant_lft must have shape {(f.size, nz + 1, nw + 2)}, got {P.shape}")
    P11, P12, P21, P22 = P[:, :nz, :nw], P[:, :nz, nw:], P[:, nz, :nw], P[:, nz, nw:]
    zd = np.exp(-1j * w * T * int(delay_samples))
    Kf = freqresp(K, w)[:, :, 0]  # (n_freq, 2)
    S0 = 1.0 / (1.0 - zd * np.einsum("fi,fi->f", P22, Kf))
    PK = np.einsum("fzi,fi->fz", P12, Kf) * (zd * S0)[:, None]  # z^-d P12 K S0
    N = np.empty((f.size, nz + 1, nw + 2), dtype=complex)
    N[:, :nz, :nw] = P11 + PK[:, :, None] * P21[:, None, :]
    N[:, :nz, nw:] = P12 + PK[:, :, None] * P22[:, None, :]
    N[:, nz, :nw] = S0[:, None] * P21
    N[:, nz, nw:] = S0[:, None] * P22
    return N


def certified_band_radius(plant: UncertainSystem, controller, alphas, f_hz, *, epsilon: float = 0.1,
                          delay_samples: int = 1) -> dict:
    """Certified radius of the closed-loop r -> y over the plant's epsilon-set, at frozen alphas.

    Real parameters are covered as complex scalars (a bound for them too).

    Parameters
    ----------
    plant, controller, f_hz, delay_samples
        As :func:`closed_loop_lft`.
    alphas : sequence of float
    epsilon : float in [0, 1]
        Scaling of the uncertainty (paper: 0.1).

    Returns
    -------
    dict
        alpha -> ndarray (n_freq, 2): r with |T_ry(Delta)_i - T_ry_i| <= r_i for every Delta of
        the set (inf where robust stability at that frequency is not proved).

    Raises
    ------
    TypeError, DimensionError, ArgumentError
        As :func:`closed_loop_lft`; an epsilon outside [0, 1].

    References
    ----------
    Paper §4.2 (Fig. 16: the 10 % subset); module docstring; ``analysis.DeviationBound``.
    """
    eps = float(epsilon)
    if not (np.isfinite(eps) and 0.0 <= eps <= 1.0):
        raise ArgumentError(f"epsilon must lie in [0, 1], got {epsilon!r}")
    alphas = [float(a) for a in alphas]
    if not alphas:
        return {}
    P = None
    out = {}
    for a in alphas:
        N = closed_loop_lft(plant, controller, a, f_hz, delay_samples=delay_samples, plant_lft=P)
        if P is None:
            P = plant.lft_response(2 * np.pi * np.asarray(f_hz, dtype=float).ravel())
        out[a] = DeviationBound(N, plant.blk).radius(eps)[:, 0, :]
    return out
