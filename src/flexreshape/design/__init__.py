"""The reshaping design (paper §3): reference model H(alpha), weights, generalized plant P(alpha),
the structured LPV controller K(alpha), limits of performance, discretisation and figures.

- :func:`reference_model` -> :class:`ReferenceModel` (eq. 22, Fig. 11);
- :func:`design_weights` (W_n, W_r, W_u, W_p of §3.1);
- :func:`generalized_plant` -> :class:`GeneralizedPlant` (Fig. 10, eq. 25), :func:`closed_loop` (eq. 26);
- :func:`design_controller` -> :class:`ReshapingDesign` (eqs. 23, 27) with the hinfsyn lower bound;
- :func:`bode_sensitivity_integral`, :func:`sensitivity_bounds` (§3.2, eqs. 28-35, Fig. 13),
  :func:`performance_limit` (the frequency-wise lower bound on gamma for any controller);
- :func:`discretise_design`, :func:`write_design_controller` (eq. 24, controller.json);
- :func:`analyze_design` -> :class:`RobustAnalysis` (§4.1: mu per alpha and uncertainty subset,
  worst-case performance, virtual sensing; Figs. 14, 15, 18);
- :mod:`flexreshape.design.figures` (Figs. 11-13 as PNG, SVG or PDF), :func:`write_design_artifacts` (the
  design stage's figures, controller.json and summary numbers).
"""

from .artifacts import write_design_artifacts
from .discrete import DiscreteDesign, discretise_design, write_design_controller
from .limits import (
    BodeIntegral,
    LimitSweep,
    PerformanceLimit,
    RequirementConflictWarning,
    SensitivityBounds,
    bode_sensitivity_integral,
    limit_sweep,
    loop_sensitivity,
    performance_limit,
    sensitivity_bounds,
)
from .plant import GeneralizedPlant, closed_loop, generalized_plant, lpv_controller_usys
from .pole_floor import DecayFloor
from .problem import ReshapingProblem, RobustPhase, WorstCasePhase, design_controller
from .reference import (
    ModalForm,
    ModeTarget,
    ReferenceModel,
    modal_form,
    paper_mode_targets,
    reference_model,
)
from .robustness import (
    RobustAnalysis,
    analyze_design,
    performance_sweep,
    stability_sweep,
    virtual_sensing,
)
from .synthesis import ReshapingDesign, full_order_bound, modal_initial
from .weights import (
    DesignWeights,
    bias_weight,
    design_weights,
    effort_weight,
    reference_weight,
    tracking_bound,
    tracking_weight,
)

__all__ = [
    "RobustAnalysis",
    "analyze_design",
    "performance_sweep",
    "stability_sweep",
    "virtual_sensing",
    "BodeIntegral",
    "DecayFloor",
    "DesignWeights",
    "DiscreteDesign",
    "GeneralizedPlant",
    "LimitSweep",
    "ModalForm",
    "ModeTarget",
    "ReshapingProblem",
    "RobustPhase",
    "WorstCasePhase",
    "PerformanceLimit",
    "ReferenceModel",
    "RequirementConflictWarning",
    "ReshapingDesign",
    "SensitivityBounds",
    "bode_sensitivity_integral",
    "closed_loop",
    "design_controller",
    "design_weights",
    "discretise_design",
    "bias_weight",
    "effort_weight",
    "full_order_bound",
    "generalized_plant",
    "limit_sweep",
    "loop_sensitivity",
    "lpv_controller_usys",
    "modal_form",
    "modal_initial",
    "paper_mode_targets",
    "performance_limit",
    "reference_model",
    "reference_weight",
    "sensitivity_bounds",
    "tracking_bound",
    "tracking_weight",
    "write_design_artifacts",
    "write_design_controller",
]
