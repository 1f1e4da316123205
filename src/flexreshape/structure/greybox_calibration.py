"""The pipeline's grey-box calibration: ``calibrate_greybox`` (MAP form of eq. 21, Figs. 7b, 8).

Two changes make eq. (21) informative on a structure whose first mode is damped far less than the
eps band is wide (docs/greybox.md, "Why the shifted line and the prior"): the models are compared
on the line Re s = sigma (the
exponentially weighted error, every resonance broadened by sigma; sigma from ``auto_shift``), and a
log-normal prior centred on the nominal values is added (a MAP estimate). ``calibrate_greybox``
runs a continuation over decreasing shifts, then eq. (21) with the growing sample set at sigma
(``greybox_identify``), and reports: the summary numbers (with a known truth, each parameter's
error before and after and the modes; ``effective_values`` puts a truth in G_sys's
parametrisation) and the figures.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..analysis import hinf_peaks, worst_case_gain
from ..uncertain import UncertainSystem
from .greybox_error import auto_shift, bandpass_weight, check_grid, shift_system
from .greybox_figures import write_fig7b, write_fig8
from .greybox_solve import CALIBRATION_PARAMETERS, GreyboxResult, greybox_identify
from .greybox_uncertainty import scale_uncertainty
from .gsys import ALIASES, flat_parameters, gsys_statespace, gsys_terms
from .parameters import CALIBRATED, TestbedParameters
from .sensitivity import FIG7B_PARAMETERS, parametric_sensitivity

__all__ = ["calibrate_greybox", "effective_values"]


def effective_values(params: TestbedParameters, basis_params: TestbedParameters = CALIBRATED) -> dict:
    """Flat values of params in G_sys's parametrisation on the mesh of basis_params.

    G_sys keeps the nominal plate thickness h0; a plate (E, rho, h) has exactly the matrices of
    E (h / h0)^3 and rho (h / h0) (K_P ~ E h^3, M_P ~ rho h), so those are its effective values.

    Parameters
    ----------
    params, basis_params : TestbedParameters

    Returns
    -------
    dict
        Flat name -> value (SI), as :func:`flexreshape.structure.flat_parameters`.

    Raises
    ------
    TypeError
        If params is not a TestbedParameters.
    """
    if not isinstance(params, TestbedParameters):
        raise TypeError(f"effective_values: params must be a TestbedParameters, got "
                        f"{type(params).__name__}")
    out = flat_parameters(params)
    r = params.thickness / basis_params.thickness
    out["E"] *= r**3
    out["rho"] *= r
    return out


def _modes(G, f_max_hz=110.0):
    """(frequencies in Hz, damping ratios) of the oscillatory poles of G below f_max_hz, sorted."""
    lam = np.linalg.eigvals(np.asarray(G.A))
    lam = lam[(lam.imag > 0) & (np.abs(lam) <= 2 * np.pi * f_max_hz)]
    lam = lam[np.argsort(np.abs(lam))]
    return (np.abs(lam) / (2 * np.pi)).tolist(), (-lam.real / np.abs(lam)).tolist()


def _truth_all(truth, basis_params):
    """Every flat value of truth (mapping or TestbedParameters) that G_sys knows, for its modes."""
    if isinstance(truth, TestbedParameters):
        truth = effective_values(truth, basis_params)
    known = gsys_terms(basis_params, 12).nominal
    return {ALIASES.get(k, k): float(v) for k, v in truth.items() if ALIASES.get(k, k) in known}


def _truth_values(truth, names, basis_params):
    fname = "calibrate_greybox"
    if truth is None:
        return None
    if isinstance(truth, TestbedParameters):
        truth = effective_values(truth, basis_params)
    if not isinstance(truth, Mapping):
        raise TypeError(f"{fname}: truth must be a mapping name -> value or a TestbedParameters, "
                        f"got {type(truth).__name__}")
    flat = {ALIASES.get(k, k): v for k, v in truth.items()}
    missing = [n for n in names if n not in flat]
    if missing:
        raise ValueError(f"{fname}: truth lacks values for the calibrated parameters {missing}")
    vals = {n: flat[n] for n in names}
    bad = {n: v for n, v in vals.items()
           if not (np.isscalar(v) and np.isfinite(v) and v > 0)}
    if bad:
        raise ValueError(f"{fname}: truth values must be positive finite numbers, got {bad}")
    return {n: float(v) for n, v in vals.items()}


def calibrate_greybox(G_exp: UncertainSystem, *, truth=None, epsilon: float = 0.05,
                      parameters: Sequence[str] = CALIBRATION_PARAMETERS, prior: float = 0.05,
                      prior_scale: float = 0.02, zeta_min: float = 0.01,
                      continuation=(16.0, 8.0, 4.0, 2.0), n_samples: int = 4,
                      max_rounds: int = 2, basis_params: TestbedParameters = CALIBRATED,
                      out_dir=None, figure_formats=None, sensitivity: bool = True,
                      sensitivity_omega_rad_s=None, axis_check: bool = False, seed: int = 0,
                      progress: Callable[[str], None] | None = None) -> GreyboxResult:
    """Grey-box calibration of the pipeline: MAP form of eq. (21), its certificate, Figs. 7b and 8.

    1. sigma = :func:`auto_shift` (G_exp nominal, zeta_min): the models are compared on the line
       Re s = sigma, where no mode of G_exp in the W_e band is damped below zeta_min.
    2. Continuation: multi-model solves on the nominal G_exp at the shifts continuation * sigma
       (16, 8, 4, 2 sigma: broad, overlapping resonances first, so that the local solver sees the
       frequency offsets of the modes), from the nominal values, each from the previous one.
    3. Eq. (21) at sigma with the growing sample set (nominal + n_samples random eps samples, then
       the worst cases of ``worst_case_gain`` over the whole eps set, at most max_rounds solves),
       plus the prior term prior_weight sum (log(p / p_nom) / prior)^2 with prior_weight =
       prior_scale * gamma_0 / n (gamma_0: the nominal model's error at sigma, n parameters):
       a deviation of one prior standard deviation in every parameter costs prior_scale gamma_0.
    Both solves use the same prior, so the result is a MAP estimate with a log-normal prior
    centred on basis_params. docs/greybox.md, "Why the shifted line and the prior", says why
    eq. (21) on the imaginary axis, without prior, moves this model away from the truth.

    Parameters
    ----------
    G_exp : UncertainSystem
        Uncertain experimental model, continuous-time, u1, u2 (V) -> y (rad) (``ident``).
    truth : mapping or TestbedParameters, optional
        True parameter values (the twin's, passed as plain values): flat name -> SI value
        (G_sys's parametrisation), or a TestbedParameters (converted by :func:`effective_values`).
        Only used to report each parameter's error before and after.
    epsilon : float
        Scale of the experimental uncertainty set (paper: 0.05).
    parameters : sequence of str
        Calibrated parameters (default :data:`CALIBRATION_PARAMETERS`, 21).
    prior : float
        Relative standard deviation of the prior of every parameter.
    prior_scale : float
        Weight of the prior (see above), >= 0; 0 gives eq. (21) without prior.
    zeta_min : float
        Damping floor that sets the shift (:func:`auto_shift`).
    continuation : sequence of float
        Factors of sigma of the continuation solves, decreasing (empty: none).
    n_samples, max_rounds : int
        Random eps samples of the first eq. (21) solve, and the solve / check rounds.
    basis_params : TestbedParameters
        Nominal model (prior centre, start).
    out_dir : str or Path, optional
        Directory for ``fig7b_sensitivity`` and ``fig8_greybox`` (names of the report catalog),
        one file per format of ``figure_formats``; nothing is written if None.
    figure_formats : str, sequence of str or None
        Formats of the figures (:func:`~flexreshape.figure_files.figure_formats`; None: PNG).
    sensitivity : bool
        Also compute and draw Fig. 7b (m_L, c2, r_z at +-25 % around the calibrated values).
    sensitivity_omega_rad_s : array_like, optional
        Frequencies of Fig. 7b (rad/s); default that of ``parametric_sensitivity``.
    axis_check : bool
        Also certify eq. (21) as printed (imaginary axis) for the nominal and the calibrated model
        (summary ``worst_case_weighted_error_axis``; 20-60 s more on the twin).
    seed : int
        Seed of the samples and of the worst-case searches.
    progress : callable, optional
        One line of text per step.

    Returns
    -------
    GreyboxResult
        ``before`` = nominal values, ``after`` = calibrated ones; ``summary`` (JSON-ready:
        ``parameters`` name -> nominal, calibrated (and truth, error_before, error_after),
        ``greybox_parameters`` name -> calibrated value, ``worst_case_weighted_error`` [lower,
        upper] over the eps set on the shifted line, ``rounds``, ``shift_rad_s``, prior, times;
        with a truth also ``greybox_parameter_error_percent`` name -> [before, after] (%),
        ``toward_truth`` and ``modes``); ``figures`` name -> the files written (one per format).

    Raises
    ------
    TypeError, ValueError
        For a bad G_exp (see :func:`greybox_identify`), truth, prior_scale or zeta_min.

    References
    ----------
    Paper §2.2.3, eq. (21), Figs. 7b, 8. MAP estimation: A. Tarantola, *Inverse Problem Theory*,
    SIAM 2005, ch. 3; model updating with a prior: M. I. Friswell, J. E. Mottershead, *Finite
    Element Model Updating in Structural Dynamics*, Kluwer 1995, ch. 7.
    """
    import time

    fname = "calibrate_greybox"
    t_start = time.perf_counter()
    if not isinstance(G_exp, UncertainSystem):
        raise TypeError(f"{fname}: G_exp must be an UncertainSystem, got {type(G_exp).__name__}")
    if not (np.isscalar(prior_scale) and np.isfinite(prior_scale) and prior_scale >= 0):
        raise ValueError(f"{fname}: prior_scale must be a finite number >= 0, got {prior_scale!r}")
    cont = np.asarray(continuation, dtype=float).ravel()
    if not (np.all(np.isfinite(cont)) and np.all(cont > 1) and np.all(np.diff(cont) < 0)):
        raise ValueError(f"{fname}: continuation must be decreasing factors > 1, got {continuation!r}")
    names = tuple(ALIASES.get(n, n) for n in parameters)
    truth_v = _truth_values(truth, names, basis_params)
    say = progress or (lambda _s: None)
    G_nom = G_exp.nominal() if G_exp.shape == (1, 2) else None
    if G_nom is None:
        raise ValueError(f"{fname}: G_exp must be 1 x 2 (u1, u2 -> y), got shape {G_exp.shape}")
    sigma = auto_shift(G_nom, zeta_min=zeta_min)
    We = bandpass_weight()
    common = dict(epsilon=epsilon, basis_params=basis_params, prior=prior, seed=seed)
    # gamma_0 of the prior weight: the nominal model's error on the comparison line
    G_sys0 = gsys_statespace(None, basis_params=basis_params)
    g0 = float(hinf_peaks(We * (shift_system(G_sys0, sigma) - shift_system(G_nom, sigma)),
                          active_tol=0.0).gamma)
    weight = prior_scale * g0 / len(names)
    # no lightly damped mode in the band (sigma = 0): eq. (21) on the axis, no continuation needed
    shifts = [float(c) * sigma for c in continuation] if sigma > 0 else []
    say(f"greybox: shift sigma = {sigma:.3g} rad/s (zeta_min {zeta_min:g}), continuation at "
        f"{', '.join(f'{x:.3g}' for x in shifts)} rad/s; prior {100 * prior:g} %, weight {weight:.3g}")
    t0 = time.perf_counter()
    start, history = None, ()
    for sh in shifts:
        stage = greybox_identify(G_exp, names, shift=sh, n_samples=0, max_rounds=1, max_iter=80,
                                 check=False, start=start, prior_weight=weight,
                                 progress=progress, **common)
        start, history = stage.after, history + stage.history
    t1 = time.perf_counter()
    # On the shifted line every mode is damped >= sigma / w_n: a coarser check grid than on the
    # imaginary axis suffices, and the interval test certifies the gaps.
    grid = {"n_log": 30, "f_max_hz": 500.0, "offsets": (-1.0, 0.0, 1.0)}
    res = greybox_identify(G_exp, names, shift=sigma, n_samples=n_samples, max_rounds=max_rounds,
                           max_iter=60, start=start, prior_weight=weight,
                           check_omega_rad_s=grid, progress=progress, **common)
    t2 = time.perf_counter()
    nominal = {n: float(gsys_terms(basis_params, 12).nominal[n]) for n in names}
    res = replace(res, before=nominal, history=history + res.history)
    unshifted = {"before": float(hinf_peaks(We * (G_sys0 - G_nom), active_tol=0.0).gamma),
                 "after": float(hinf_peaks(We * (res.G_sys - G_nom), active_tol=0.0).gamma)}
    summary = {
        "method": "MAP form of eq. (21): shifted comparison line, prior centred on the nominal "
                  "values, growing eps sample set checked by worst_case_gain",
        "epsilon": float(epsilon),
        "shift_rad_s": float(sigma),
        "continuation_shifts_rad_s": shifts,
        "prior_relative_sd": float(prior),
        "prior_weight": float(weight),
        "parameters": {n: {"nominal": nominal[n], "calibrated": res.after[n]} for n in names},
        "greybox_parameters": dict(res.after),
        "worst_case_weighted_error": [float(res.worst_lower), float(res.worst_upper)],
        "worst_case_frequency_hz": float(res.rounds[-1].critical_frequency_hz),
        "gamma_samples": float(res.rounds[-1].gamma_samples),
        "rounds": [{"samples": r.n_samples, "gamma_samples": float(r.gamma_samples),
                    "worst_lower": float(r.worst_lower), "worst_upper": float(r.worst_upper),
                    "frequency_hz": float(r.critical_frequency_hz), "added": bool(r.added),
                    "bfgs_steps": int(r.iterations)} for r in res.rounds],
        "weighted_error_to_nominal_gexp": unshifted,
        "time_s": {"continuation": t1 - t0, "eq21": t2 - t1},
    }
    if truth_v is not None:
        errs = res.relative_errors(truth_v)
        for n, (eb, ea) in errs.items():
            summary["parameters"][n].update(truth=truth_v[n], error_before=float(eb),
                                            error_after=float(ea))
        summary["toward_truth"] = [n for n, (eb, ea) in errs.items() if abs(ea) < abs(eb)]
        summary["greybox_parameter_error_percent"] = {
            n: [100 * float(eb), 100 * float(ea)] for n, (eb, ea) in errs.items()}
        G_truth = gsys_statespace({**_truth_all(truth, basis_params), **truth_v},
                                  basis_params=basis_params)
        (f0, z0), (f1, z1), (ft, zt) = (_modes(G) for G in (G_sys0, res.G_sys, G_truth))
        summary["modes"] = {"truth_hz": ft, "nominal_hz": f0, "calibrated_hz": f1,
                            "truth_damping": zt, "nominal_damping": z0, "calibrated_damping": z1}
    if axis_check:
        G_eps = scale_uncertainty(G_exp, epsilon)
        summary["worst_case_weighted_error_axis"] = {}
        for key, G in (("nominal", G_sys0), ("calibrated", res.G_sys)):
            wc = worst_case_gain(We * (G - G_eps), check_grid([G, G_nom]), seed=seed)
            summary["worst_case_weighted_error_axis"][key] = [float(wc.lower), float(wc.upper)]
            say(f"greybox: eq. (21) on the imaginary axis, {key} G_sys: worst case in "
                f"[{wc.lower:.4g}, {wc.upper:.4g}] at {wc.critical_frequency / (2 * np.pi):.3f} Hz")
    figures = {}
    if out_dir is not None:
        out_dir = Path(out_dir)
        figures["fig8"] = tuple(str(p) for p in write_fig8(res, G_exp, out_dir / "fig8_greybox.png",
                                                          epsilon=epsilon, seed=seed, G_before=G_sys0,
                                                          formats=figure_formats))
        if sensitivity:
            t3 = time.perf_counter()
            values = dict(res.after)
            bounds = [parametric_sensitivity(n, 25.0, sensitivity_omega_rad_s, values=values,
                                             basis_params=basis_params, seed=seed)
                      for n in FIG7B_PARAMETERS]
            figures["fig7b"] = tuple(str(p) for p in write_fig7b(bounds, out_dir / "fig7b_sensitivity.png",
                                                                 formats=figure_formats))
            summary["sensitivity"] = {
                b.parameter: {"max_sampled_over_upper": float((b.samples / b.upper).max()),
                              "max_upper_over_lower": float((b.upper / b.lower).max())}
                for b in bounds}
            summary["time_s"]["fig7b"] = time.perf_counter() - t3
    summary["time_s"]["total"] = time.perf_counter() - t_start
    say(f"greybox: worst case over the eps set in [{res.worst_lower:.4g}, {res.worst_upper:.4g}]"
        f"; ||W_e (G_sys - G_exp)||_inf {unshifted['before']:.4g} -> {unshifted['after']:.4g}; "
        f"{summary['time_s']['total']:.1f} s")
    return replace(res, summary=summary, figures=figures)
