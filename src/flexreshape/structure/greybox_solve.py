"""Eq. (21) solved over a growing set of uncertainty samples: ``greybox_identify``.

minimise over p   gamma   s.t.   sup_{||Delta|| <= 1} || W_e [G_exp(eps Delta) - G_sys(p)] ||_inf <= gamma

solved as in the paper's §2.2.3: a multi-model problem over a finite set of uncertainty samples
(nominal G_exp plus random samples of eps * Delta) by nonsmooth BFGS (Lewis & Overton) on the exact
H-infinity norms (Hamiltonian level sets, ``analysis.hinf_peaks``), then a worst-case check over the
whole eps set (``analysis.worst_case_gain``, the robust-performance mu test with a verified
worst-case perturbation). A perturbation whose error exceeds the multi-model optimum is realised as
an LTI Delta(s) (all-pass interpolation at the critical frequency, norm preserved) and added to the
samples; the loop stops when none is found or after ``max_rounds`` rounds. The error and its
subgradient are in ``greybox_error``, the uncertainty set in ``greybox_uncertainty``; the outcome is
a :class:`GreyboxResult` with one :class:`GreyboxRound` per solve.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import control
import numpy as np

from ..analysis import worst_case_gain
from ..synthesis.nonsmooth import bfgs
from ..uncertain import UncertainSystem
from .greybox_error import _Model, _objective, bandpass_weight, check_grid, shift_system
from .greybox_uncertainty import (
    _reorder_delta,
    close_uncertainty,
    realise_perturbation,
    scale_uncertainty,
)
from .gsys import ALIASES, gsys_terms
from .parameters import CALIBRATED, TestbedParameters

__all__ = ["GreyboxRound", "GreyboxResult", "greybox_identify", "DEFAULT_PARAMETERS",
           "CALIBRATION_PARAMETERS"]

# Identifiable set: each one moves a distinct feature of u -> y. E (bending modes 1 and 2 together),
# m_L (bending 1 through the tip mass), k1/k2 (the two actuator frequencies), c1/c2 (their damping),
# a1/a2 (input gains, seen at low frequency), beta_M/beta_K (plate modal damping). The plate density,
# the casing and proof masses are left out: scaling every mass and stiffness by one factor and the
# gains a by the same one leaves G_sys unchanged, so they are not identifiable together.
DEFAULT_PARAMETERS = ("E", "m_L", "k1", "k2", "c1", "c2", "a1", "a2", "beta_M", "beta_K")
# Every mass, stiffness, damping, inertia and gain of G_sys (offsets and misalignments excepted):
# the set that can represent a structure whose parameters all differ from the nominal ones. The
# direction that scales all of them together does not change G_sys; the prior of the MAP estimate
# (calibrate_greybox) fixes it.
CALIBRATION_PARAMETERS = DEFAULT_PARAMETERS + ("rho", "m1", "m2", "mc1", "mc2", "Jc1x", "Jc1y",
                                               "Jc2x", "Jc2y", "J_Lx", "J_Ly")


@dataclass(frozen=True)
class GreyboxRound:
    """One solve of the multi-model problem and its worst-case check.

    Attributes
    ----------
    n_samples : int
        Uncertainty samples in the solve.
    gamma_samples : float
        Optimum of the multi-model problem (max over the samples of the weighted error norm).
    worst_lower, worst_upper : float
        Worst-case weighted error over the whole eps set at that optimum: verified lower bound
        (an explicit perturbation) and certified upper bound (``worst_case_gain``).
    critical_frequency_hz : float
    added : bool
        True when the worst case exceeded gamma_samples and was added to the samples.
    iterations : int
        BFGS steps of the solve.
    """

    n_samples: int
    gamma_samples: float
    worst_lower: float
    worst_upper: float
    critical_frequency_hz: float
    added: bool
    iterations: int


@dataclass(frozen=True)
class GreyboxResult:
    """Outcome of :func:`greybox_identify`.

    Attributes
    ----------
    names : tuple of str
        Calibrated flat parameter names.
    before, after : dict
        Their values (SI) before and after calibration.
    bounds : dict
        name -> (low, high) box in SI.
    gamma_before : float
        Multi-model objective at the start (initial sample set).
    history : tuple of float
        Objective after every accepted BFGS step, all rounds in sequence.
    rounds : tuple of GreyboxRound
    worst_lower, worst_upper : float
        Certificate of the final model: bounds on sup over the eps set of the weighted error norm.
    G_sys : control.StateSpace
        Calibrated nominal model.
    shift_rad_s : float
        Shift sigma of the comparison line Re s = sigma (0: eq. 21 on the imaginary axis).
    prior_weights : dict
        name -> weight w of the prior term w log(p / p_nominal)^2 (empty: no prior).
    summary : dict
        JSON-ready numbers (filled by :func:`calibrate_greybox`).
    figures : dict
        Figure name -> the files written, one per format (filled by :func:`calibrate_greybox`).
    """

    names: tuple
    before: dict
    after: dict
    bounds: dict
    gamma_before: float
    history: tuple
    rounds: tuple
    worst_lower: float
    worst_upper: float
    G_sys: control.StateSpace
    shift_rad_s: float = 0.0
    prior_weights: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)

    def relative_errors(self, reference: dict) -> dict:
        """name -> (error before, error after) relative to reference values (e.g. the truth)."""
        return {n: (self.before[n] / reference[n] - 1.0, self.after[n] / reference[n] - 1.0)
                for n in self.names}


def _per_parameter(value, default, flat, names, arg):
    """One number per calibrated parameter from a scalar or a mapping name -> number (flat name or
    alias; ``default`` for the names it omits); NaN for a non-scalar, left to the caller's check."""
    if isinstance(value, Mapping):
        unknown = set(value) - set(flat) - set(names)
        if unknown:
            raise ValueError(f"greybox_identify: {arg} names {sorted(unknown)} are not calibrated "
                             f"parameters")
        return np.array([float(value.get(n, value.get(a, default)))
                         for n, a in zip(flat, names, strict=True)])
    return np.full(len(flat), float(value) if np.isscalar(value) else np.nan)


def _check_inputs(G_exp, names, bounds, epsilon, shift, prior, prior_weight, basis_params,
                  n_modes):
    fname = "greybox_identify"
    if not isinstance(G_exp, UncertainSystem):
        raise TypeError(f"{fname}: G_exp must be an UncertainSystem, got {type(G_exp).__name__}")
    if G_exp.shape != (1, 2) or G_exp.dt not in (0, None):
        raise ValueError(f"{fname}: G_exp must be continuous-time 1 x 2 (u1, u2 -> y), got "
                         f"shape {G_exp.shape}, dt={G_exp.dt}")
    if not (np.isscalar(epsilon) and 0 < epsilon <= 1):
        raise ValueError(f"{fname}: epsilon must lie in (0, 1], got {epsilon!r}")
    if isinstance(names, str) or not len(names):
        raise ValueError(f"{fname}: parameters must be a non-empty sequence of names, got {names!r}")
    terms = gsys_terms(basis_params, n_modes)
    flat = tuple(ALIASES.get(n, n) for n in names)
    for n in flat:
        if n not in terms.parameters:
            raise ValueError(f"{fname}: parameter {n!r} does not enter G_sys; known: "
                             f"{list(terms.parameters)}")
    if len(set(flat)) != len(flat):
        raise ValueError(f"{fname}: parameters must be distinct, got {names!r}")
    rel = _per_parameter(bounds, 0.3, flat, names, "bounds")
    if not np.all((rel > 0) & (rel < 1)):
        raise ValueError(f"{fname}: bounds must be a relative half-width in (0, 1) (or a mapping "
                         f"name -> one), got {bounds!r}")
    if not (np.isscalar(shift) and np.isfinite(shift) and shift >= 0):
        raise ValueError(f"{fname}: shift must be a finite shift >= 0 (rad/s), got {shift!r}")
    if not (np.isscalar(prior_weight) and np.isfinite(prior_weight) and prior_weight >= 0):
        raise ValueError(f"{fname}: prior_weight must be a finite number >= 0, got {prior_weight!r}")
    sd = _per_parameter(prior, 0.05, flat, names, "prior")
    if not np.all(np.isfinite(sd) & (sd > 0)):
        raise ValueError(f"{fname}: prior must be a positive relative standard deviation (or a "
                         f"mapping name -> one), got {prior!r}")
    return flat, prior_weight / sd**2, rel


def _worst_case(model, We, G_eps_s, G_exp, x_nom_log, x, shift, grid, seed):
    """Worst case over the shifted eps set of the weighted error at x (``worst_case_gain``).

    grid: frequencies (rad/s), None for :func:`check_grid`'s default, or a dict of its options."""
    Gs = shift_system(model.statespace(np.exp(x_nom_log + x)), shift)
    if grid is None or isinstance(grid, dict):
        grid = check_grid([Gs, shift_system(G_exp.nominal(), shift)], **(grid or {}))
    E_unc = We * (Gs - G_eps_s)
    return E_unc, worst_case_gain(E_unc, np.asarray(grid, dtype=float), seed=seed)


def greybox_identify(G_exp: UncertainSystem, parameters: Sequence[str] = DEFAULT_PARAMETERS, *,
                     epsilon: float = 0.05, weight: control.StateSpace | None = None,
                     start: Mapping | None = None, bounds=0.3,
                     basis_params: TestbedParameters = CALIBRATED, n_modes: int = 12,
                     n_samples: int = 4, max_rounds: int = 4, max_iter: int = 60,
                     rtol: float = 1e-3, check_omega_rad_s=None, shift: float = 0.0,
                     prior=0.05, prior_weight: float = 0.0, check: bool = True, seed: int = 0,
                     progress: Callable[[str], None] | None = None) -> GreyboxResult:
    """Calibrate physical parameters of G_sys against eps Delta * G_exp (paper eq. 21).

    minimise over p   max_{Delta in S} || W_e [G_sys(p) - G_exp(eps Delta)](s + shift) ||_inf
                      + prior_weight * sum_i (log(p_i / p_i,nom) / prior_i)^2

    over a growing sample set S (nominal G_exp, ``n_samples`` random samples, then the worst cases
    found by ``worst_case_gain`` over the whole eps set). shift = 0 and prior_weight = 0 is eq. (21)
    as printed; shift > 0 compares the models on the line Re s = shift (:func:`shift_system`), the
    prior term makes the solution a MAP estimate with a log-normal prior centred on the nominal
    values of basis_params (docs/greybox.md, "Why the shifted line and the prior").

    Parameters
    ----------
    G_exp : UncertainSystem
        Uncertain experimental model, continuous-time, u1, u2 (V) -> y (rad).
    parameters : sequence of str
        Flat parameter names to calibrate (``r_z`` allowed); default :data:`DEFAULT_PARAMETERS`.
    epsilon : float
        Scale of the experimental uncertainty set (paper: 0.05).
    weight : control.StateSpace, optional
        W_e; default :func:`bandpass_weight` (5–80 Hz). Not shifted.
    start : mapping, optional
        Starting values (SI) of some parameters (default: those of basis_params).
    bounds : float or mapping
        Box half-width b relative to the nominal value: p in [p0 (1 - b), p0 / (1 - b)] (a mapping
        name -> b sets it per parameter, 0.3 for those it omits).
    basis_params : TestbedParameters
        Nominal parameters (mesh, modes Phi_r, prior centre, values of the other parameters).
    n_modes : int
        Retained modes of G_sys (paper: 12).
    n_samples : int
        Random uncertainty samples in the first solve (plus the nominal G_exp).
    max_rounds : int
        Maximum number of solve / worst-case-check rounds.
    max_iter : int
        BFGS steps per solve.
    rtol : float
        A worst case is added when it exceeds the multi-model optimum by more than rtol (relative).
    check_omega_rad_s : array_like or dict, optional
        Grid of the worst-case check (rad/s); default :func:`check_grid` of G_sys and the nominal
        G_exp (shifted), a dict passes options to it. ``worst_case_gain`` extends its certificate
        between the points (Hamiltonian interval test).
    shift : float
        sigma (rad/s) of the comparison line Re s = sigma, >= 0 (see :func:`auto_shift`).
    prior : float or mapping
        Relative standard deviation of the prior of each parameter (log scale), e.g. 0.05.
    prior_weight : float
        Weight of the prior term (units of the weighted error), >= 0; 0 leaves eq. (21) unchanged.
    check : bool
        Run the worst-case check after each solve (False: one multi-model solve, no certificate).
    seed : int
        Seed of the random samples and of the worst-case search.
    progress : callable, optional
        Receives one line of text per round (e.g. ``print``).

    Returns
    -------
    GreyboxResult
        ``before`` holds the starting values.

    Raises
    ------
    TypeError, ValueError
        For a G_exp that is not a continuous 1 x 2 UncertainSystem, unknown or repeated
        parameters, a start outside the box, or bad epsilon / bounds / shift / prior.

    References
    ----------
    Paper §2.2.3, eq. (21), Fig. 7a; P. Apkarian, D. Noll, "Nonsmooth H-infinity synthesis",
    IEEE TAC 51 (2006); A. S. Lewis, M. L. Overton, Math. Programming 141 (2013).
    """
    names, wprior, rel = _check_inputs(G_exp, parameters, bounds, epsilon, shift, prior, prior_weight,
                                  basis_params, n_modes)
    We = bandpass_weight() if weight is None else control.ss(weight)
    G_eps_s = shift_system(scale_uncertainty(G_exp, epsilon), shift)
    model = _Model(names, {}, basis_params, n_modes)
    p_nom = np.array([model.base[n] for n in names])
    x_nom_log = np.log(p_nom)
    start = dict(start or {})
    p0 = np.array([float(start.get(n, model.base[n])) for n in names])
    half = -np.log(1.0 - rel)
    lo, hi = -half, half
    if np.any(p0 <= 0) or np.any(np.abs(np.log(p0 / p_nom)) > half):
        raise ValueError(f"greybox_identify: start must be positive and inside the box (bounds = "
                         f"{bounds}), got {dict(zip(names, p0, strict=True))}")
    rng = np.random.default_rng(seed)
    nominal = shift_system(scale_uncertainty(G_exp, epsilon).nominal(), shift)
    samples = [nominal] + ([shift_system(G, shift) for G in
                            scale_uncertainty(G_exp, epsilon).sample(n_samples, rng)]
                           if n_samples else [])
    say = progress or (lambda _s: None)
    x = np.log(p0 / p_nom)
    history, rounds = [], []
    gamma_before = None
    wc = None
    for r in range(max_rounds):
        fun = _objective(model, We, samples, x_nom_log, lo, hi, shift, wprior)
        if gamma_before is None:
            gamma_before = fun(x)[0] - float(wprior @ (x * x))
        res = bfgs(fun, x, max_iter=max_iter, ftol=1e-5,
                   callback=lambda _i, _x, f: history.append(float(f)))
        x = res.x
        gamma = res.f - float(wprior @ (x * x))
        if not check:
            rounds.append(GreyboxRound(len(samples), gamma, np.nan, np.nan, np.nan, False,
                                       res.iterations))
            say(f"greybox solve: {len(samples)} samples, shift {shift:.3g} rad/s, gamma = "
                f"{gamma:.4g} ({res.iterations} BFGS steps, {res.message})")
            break
        E_unc, wc = _worst_case(model, We, G_eps_s, G_exp, x_nom_log, x, shift,
                                check_omega_rad_s, seed + r)
        added = wc.lower > (1 + rtol) * gamma
        rounds.append(GreyboxRound(len(samples), gamma, wc.lower, wc.upper,
                                   wc.critical_frequency / (2 * np.pi), bool(added), res.iterations))
        say(f"greybox round {r + 1}: {len(samples)} samples, shift {shift:.3g} rad/s, gamma = "
            f"{gamma:.4g} ({res.iterations} BFGS steps, {res.message}); worst case over eps set "
            f"in [{wc.lower:.4g}, {wc.upper:.4g}] at {wc.critical_frequency / (2 * np.pi):.2f} Hz"
            + ("; worst case added" if added else ""))
        if not added:
            break
        Delta = realise_perturbation(G_eps_s, _reorder_delta(E_unc, wc.delta, G_eps_s),
                                     wc.critical_frequency)
        samples.append(close_uncertainty(G_eps_s, Delta))
    p = np.exp(x_nom_log + x)
    last = rounds[-1]
    return GreyboxResult(
        names=names,
        before=dict(zip(names, map(float, p0), strict=True)),
        after=dict(zip(names, map(float, p), strict=True)),
        bounds={n: (float(a * (1 - b)), float(a / (1 - b)))
                for n, a, b in zip(names, p_nom, rel, strict=True)},
        gamma_before=float(gamma_before),
        history=tuple(history),
        rounds=tuple(rounds),
        worst_lower=last.worst_lower,
        worst_upper=last.worst_upper,
        G_sys=model.statespace(p),
        shift_rad_s=float(shift),
        prior_weights=dict(zip(names, map(float, wprior), strict=True)) if prior_weight else {},
    )
