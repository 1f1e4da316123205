"""Grey-box calibration of the physical model G_sys against the uncertain experimental model (eq. 21).

minimise over p   gamma   s.t.   sup_{||Delta|| <= 1} || W_e [G_exp(eps Delta) - G_sys(p)] ||_inf <= gamma

This module is the grey-box API in one place; the method lives in four files, one idea each:

- ``greybox_error``: the weighted error W_e [G_sys(p) - G_k](s + sigma) and its analytic
  subgradient in the log-scaled parameters, the band-pass W_e (:func:`bandpass_weight`), the
  comparison line Re s = sigma (:func:`shift_system`, :func:`auto_shift`) and the frequencies of
  the worst-case check (:func:`check_grid`);
- ``greybox_uncertainty``: the eps Delta set (:func:`scale_uncertainty`) and the realisation of a
  worst-case perturbation as an LTI Delta(s) sample (:func:`realise_perturbation`,
  :func:`close_uncertainty`);
- ``greybox_solve``: eq. (21) by nonsmooth BFGS over a growing sample set checked by
  ``worst_case_gain`` (:func:`greybox_identify`), with its results :class:`GreyboxResult` and
  :class:`GreyboxRound` and the parameter sets :data:`DEFAULT_PARAMETERS`,
  :data:`CALIBRATION_PARAMETERS`;
- ``greybox_calibration``: the pipeline's entry point (:func:`calibrate_greybox`: automatic
  sigma, a continuation over decreasing shifts, the MAP prior, the summary and Figs. 7b, 8) and
  :func:`effective_values` (a truth in G_sys's parametrisation).

docs/greybox.md says why the shifted line and the prior are needed on this structure.
"""

from .greybox_calibration import calibrate_greybox, effective_values
from .greybox_error import _Model as _Model  # the tests reach the model and its gradient
from .greybox_error import auto_shift, bandpass_weight, check_grid, shift_system
from .greybox_solve import (
    CALIBRATION_PARAMETERS,
    DEFAULT_PARAMETERS,
    GreyboxResult,
    GreyboxRound,
    greybox_identify,
)
from .greybox_uncertainty import _reorder_delta as _reorder_delta  # reached by the tests
from .greybox_uncertainty import (
    close_uncertainty,
    realise_perturbation,
    scale_uncertainty,
)

__all__ = ["GreyboxRound", "GreyboxResult", "bandpass_weight", "scale_uncertainty",
           "realise_perturbation", "close_uncertainty", "check_grid", "shift_system", "auto_shift",
           "greybox_identify", "calibrate_greybox", "effective_values", "DEFAULT_PARAMETERS",
           "CALIBRATION_PARAMETERS"]
