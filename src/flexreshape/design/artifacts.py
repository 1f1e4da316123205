"""Everything the design stage writes: Figs. 11-13, controller.json, controller.c and the summary numbers.

The pipeline's design stage loads ``G_exp`` from identification, calls :func:`design_controller`
and then this function; it returns the stage contract ``{"summary": {...}, "artifacts": [...]}``.
"""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np

from flexreshape.figure_files import figure_formats as figure_formats_of
from flexreshape.runtime import export_c

from .discrete import discretise_design, write_design_controller
from .figures import (
    figure11_reference,
    figure12_controller,
    figure13_performance_limit,
    figure13_sensitivity,
)
from .limits import bode_sensitivity_integral, limit_sweep, loop_sensitivity
from .pole_floor import pole_summary
from .reference import ReferenceModel
from .synthesis import ReshapingDesign
from .weights import DesignWeights

__all__ = ["write_design_artifacts"]


def write_design_artifacts(out_dir, G_yu, reference: ReferenceModel, weights: DesignWeights,
                           design: ReshapingDesign, *, dt: float = 5e-4, G_exp=None,
                           sweep_alphas=None, figure_formats=None, executor=None) -> dict:
    """Write ``figures/fig11_reference``, ``fig12_controller``, ``fig13_sensitivity`` (in
    ``figure_formats``), ``controller.json`` and ``controller.c`` under ``out_dir``; return the
    summary for ``summary.json``.

    Parameters
    ----------
    out_dir : str or Path
        Run directory.
    G_yu : control.StateSpace
        Nominal plant (rad/V).
    reference : ReferenceModel
    weights : DesignWeights
    design : ReshapingDesign
    dt : float
        Sample time of the discrete controller, s.
    G_exp : UncertainSystem or control.StateSpace, optional
        The design's plant. Given, the limit of performance and the achieved nominal norm are
        swept over ``sweep_alphas`` (summary ``performance_limit``, ``gamma_alpha_sweep``) and
        ``fig13_performance_limit`` is written.
    sweep_alphas : array_like, optional
        Default: 21 values from -1 to 1 (the mu sweep's grid).
    figure_formats : str, sequence of str or None
        Formats of the figures (:func:`~flexreshape.figure_files.figure_formats`; None: PNG).
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the sweep's alphas run (:func:`limit_sweep`'s ``executor``; None: here). The
        numbers do not depend on it.

    Returns
    -------
    dict
        ``{"summary": {gamma, gamma_per_alpha, ...}, "artifacts": [paths]}`` (SI units, Hz); the
        artifacts are every file written, each figure once per format.

    Raises
    ------
    TypeError
        Arguments of the wrong type.

    References
    ----------
    Paper Figs. 11-13, eqs. (22)-(29).
    """
    if not isinstance(out_dir, str | Path):
        raise TypeError(f"out_dir must be a str or Path, got {type(out_dir).__name__}")
    if not isinstance(design, ReshapingDesign):
        raise TypeError(f"design must be a ReshapingDesign, got {type(design).__name__}")
    out = Path(out_dir)
    figs = out / "figures"
    fmt = figure_formats_of(figure_formats)
    arts = [
        *figure11_reference(figs / "fig11_reference.png", reference, G_yu, formats=fmt),
        *figure12_controller(figs / "fig12_controller.png", design.controller, formats=fmt),
        *figure13_sensitivity(figs / "fig13_sensitivity.png", G_yu, reference, weights,
                              design.controller, gamma=design.gamma, formats=fmt),
    ]
    disc = discretise_design(design.controller, G_yu, dt=dt)
    # the exact eq. (24) controller runs (validation, controller.json's realisation, the C
    # export); the affine fit beside it is reported because its error can destabilise a loop
    # that the exact one keeps stable
    exact = disc.exact_loop_check
    arts.append(write_design_controller(out / "controller.json", disc,
                                        metadata={"gamma": design.gamma}))
    # the same law in dependency-free C (input y_k = -(y + n), rad; output u_k, V)
    export_c(disc.exact, out / "controller.c", prefix="flexreshape_k")
    arts.append(out / "controller.c")
    bode = {}
    for a in design.alphas:
        L, S = loop_sensitivity(control.ss(G_yu), design.controller.at(a))
        # an unstable nominal loop (possible between or outside the design plants) has no eq. (29)
        stable = np.max(np.linalg.eigvals(S.A).real) < 0
        bode[f"{a:g}"] = bode_sensitivity_integral(L).value if stable else None
    sweep = {}
    if G_exp is not None:
        alphas = np.linspace(-1.0, 1.0, 21) if sweep_alphas is None else sweep_alphas
        sw = limit_sweep(G_exp, reference, weights, alphas, design.controller, executor=executor)
        arts.extend(figure13_performance_limit(figs / "fig13_performance_limit.png", G_exp, reference,
                                               weights, design.controller, sw, gamma=design.gamma,
                                               formats=fmt))
        k, j = int(np.argmax(sw.limit)), int(np.argmax(sw.achieved))
        sweep = {
            # no LTI controller of any order reaches a closed-loop norm below this (Parrott,
            # frequency by frequency): the floor under gamma for these H(alpha) and weights
            "performance_limit": float(sw.limit[k]),
            "performance_limit_alpha": float(sw.alphas[k]),
            "performance_limit_frequency_hz": float(sw.limit_frequency_hz[k]),
            "performance_limit_per_alpha": {f"{a:g}": float(v) for a, v in zip(sw.alphas, sw.limit, strict=True)},
            # eq. (27) is a sup over alpha; the design enforces it on its grid only
            "gamma_alpha_sweep_max": float(sw.achieved[j]),
            "gamma_alpha_sweep_alpha": float(sw.alphas[j]),
            "gamma_alpha_sweep": {f"{a:g}": float(v) for a, v in zip(sw.alphas, sw.achieved, strict=True)},
        }
    summary = {
        "gamma": design.gamma,
        "gamma_per_alpha": {f"{a:g}": g for a, g in zip(design.alphas, design.gamma_per_alpha,
                                                          strict=True)},
        "hinfsyn_gamma_per_alpha": {f"{a:g}": g for a, g in
                                    zip(design.alphas, design.lower_bound_per_alpha, strict=True)},
        "controller_order": int(design.controller.K0.nstates),
        "reference_repetitions": reference.repetitions,
        "bode_integral_rad_s": bode,
        "tustin_loop_rel_error_200hz": disc.loop_check.max_rel_error,
        "tustin_controller_rel_error_200hz": disc.controller_check.max_rel_error,
        "tustin_exact_loop_rel_error_200hz": exact.max_rel_error,
        "discrete_spectral_radius": {
            "affine_fit": [float(x) for x in disc.loop_check.discrete_spectral_radius],
            "exact": [float(x) for x in exact.discrete_spectral_radius],
            "alphas": [float(a) for a in exact.alphas]},
        "design_time_s": design.elapsed_s,
        # robust-stability channels (R1): D-scaled norms of the complex-uncertainty loops at the
        # real-parameter extremes that entered the design; below 1 proves those cases stable
        "robust_channels": [dict(r) for r in design.robust_channels],
        # the settling requirement (a decay floor on the loop poles, recipe [poles]) per covered
        # plant: floor, normalised value (<= 1: met), slowest covered pole; empty without one
        "pole_region": pole_summary(design.structured.poles, design.structured.alphas),
        "paper": {"gamma": 0.989, "controller_order": 6, "reference_repetitions": 6},
        **sweep,
    }
    return {"summary": _plain(summary), "artifacts": [str(p) for p in arts]}


def _plain(x):
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, np.floating | np.integer):
        return x.item()
    return x
