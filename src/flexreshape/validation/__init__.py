"""Closed-loop validation on the twin or a rig (paper §4.2, Figs. 16, 17 and 19).

Application layer above ``testbed``, ``ident``, ``runtime`` and ``design``; nothing below imports it.

- ``closed_loop_experiments`` / ``run_closed_loop``: the identification signals as references r,
  the discrete LPV controller frozen at each alpha, the twin's loop (one sample of computational
  delay, voltage limits); ``coil_rms`` checks the applied sum r + u_k against the 0.1 V RMS limit.
- ``closed_loop_frf``: H1 FRFs r{i} -> y with coherence (ident's Welch estimates);
  ``predicted_closed_loop``: nominal and uncertain (epsilon-scaled samples) r -> y of a model;
  ``frf_band_coverage``: the measured FRF within the predicted band, widened by its confidence
  interval, and within the certified outer band of the whole epsilon-set (``certified_band_radius``,
  from ``closed_loop_lft``); ``epsilon_floor``: the uncertainty scale below which no band can hold
  95 % of the points; ``frf_error_decomposition``: estimator and model errors against the twin's
  exact loop.
- ``measured_control_spectrum`` / ``predicted_control_spectrum``: ASD and CRMS of the control signals.
- ``sine_release_experiment``, ``decay_fit``, ``settling_ratio``: Fig. 19 and the settling-time ratio.
- ``run_validation``: all of the above in one call (what a pipeline stage runs).
- ``control_rms_summary``: the ``control_rms_v`` numbers of summary.json, with the coil check.
- ``figures``: Figs. 16, 17a, 17b and 19 as PNG files.
"""

from .band import (
    BandCoverage,
    EpsilonFloor,
    FrfErrorDecomposition,
    epsilon_floor,
    frf_band_coverage,
    frf_error_decomposition,
    gain_confidence_halfwidth,
    true_closed_loops,
)
from .controller import frozen_controller
from .experiments import (
    PAPER_ALPHAS,
    ClosedLoopExperiment,
    CoilRms,
    closed_loop_experiments,
    coil_rms,
    run_closed_loop,
)
from .frf import ClosedLoopFRF, FrfAgreement, closed_loop_frf, frf_agreement
from .prediction import (
    PredictedResponse,
    certified_band_radius,
    closed_loop_lft,
    loop_responses,
    predicted_closed_loop,
    scale_uncertainty,
)
from .release import SineRelease, release_fits, release_settling_ratio, sine_release_experiment
from .run import ValidationRun, run_validation
from .settling import DecayFit, decay_fit, settling_ratio
from .spectra import (
    ControlSpectrum,
    disturbance_psd,
    measured_control_spectrum,
    predicted_control_spectrum,
    reference_psd,
)
from .summary import control_rms_summary

__all__ = [
    "PAPER_ALPHAS", "ClosedLoopExperiment", "ClosedLoopFRF", "FrfAgreement", "frf_agreement", "CoilRms", "ControlSpectrum", "DecayFit",
    "PredictedResponse", "SineRelease", "closed_loop_experiments", "closed_loop_frf", "coil_rms", "control_rms_summary",
    "decay_fit", "disturbance_psd", "frozen_controller", "loop_responses", "measured_control_spectrum",
    "predicted_closed_loop", "predicted_control_spectrum", "reference_psd", "release_fits",
    "release_settling_ratio", "run_closed_loop", "run_validation", "ValidationRun", "scale_uncertainty", "settling_ratio",
    "sine_release_experiment", "BandCoverage", "FrfErrorDecomposition", "frf_band_coverage",
    "frf_error_decomposition", "gain_confidence_halfwidth", "true_closed_loops", "EpsilonFloor",
    "epsilon_floor", "certified_band_radius", "closed_loop_lft",
]
