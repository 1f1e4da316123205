"""Analysis: H-infinity norm, structured singular value bounds, robust stability, worst-case gain,
certified radii of uncertain frequency responses."""

from flexreshape.analysis.deviation import DeviationBound
from flexreshape.analysis.freqresp import freqresp
from flexreshape.analysis.hinf import HinfPeaks, hinf_norm, hinf_peaks
from flexreshape.analysis.mu import MuBounds, mu_bounds
from flexreshape.analysis.robust import RobustStability, robust_stability
from flexreshape.analysis.sensitivity import MarginSensitivity, margin_sensitivity
from flexreshape.analysis.worst_case import WorstCaseGain, worst_case_gain

__all__ = [
    "DeviationBound",
    "HinfPeaks",
    "MarginSensitivity",
    "MuBounds",
    "RobustStability",
    "WorstCaseGain",
    "freqresp",
    "hinf_norm",
    "hinf_peaks",
    "margin_sensitivity",
    "mu_bounds",
    "robust_stability",
    "worst_case_gain",
]
