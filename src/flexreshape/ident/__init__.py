"""Identification: excitation, spectral estimates, FRF fitting, modal form, uncertainty models.

From recordings to the uncertain experimental model G_exp of paper §2.2.1 (eqs. 1-8, Figs. 2-4),
here on recordings of a known three-mode plant (a rig's files load with ``load_recording``):

    >>> import numpy as np
    >>> from flexreshape.ident import (ModalPlant, Recording, additive_weights, experimental_model,
    ...                                identify, multiplicative_weights, paper_schedule)
    >>> sched = paper_schedule(0.25, length_scale=1 / 32, rng=0)   # inputs of the three experiments, V
    >>> plant = ModalPlant(f_hz=[10.2, 35.0, 63.0], zeta=[0.01, 0.01, 0.006],
    ...                    gains=np.array([[4e-5, 3e-5], [2e-6, -1e-6], [1e-6, -1.5e-6]]))
    >>> rng = np.random.default_rng(1)
    >>> recordings = [Recording(u=u, y=plant.simulate(u)[:, None] + 2e-7 * rng.standard_normal((len(u), 1)),
    ...                         fs_hz=2000.0) for u in sched.u]            # y in rad, with sensor noise
    >>> idn = identify(recordings, n_poles=8, order="auto", strictly_proper=True)  # LPM FRFs, W_n, G_yu
    >>> idn.plant.order, np.round(np.sort(np.abs(np.linalg.eigvals(idn.plant.system.A)))[::2] / (2 * np.pi), 1)
    (6, array([10.2, 35. , 63. ]))
    >>> G_exp = experimental_model(idn.plant.modal,
    ...     additive_weights([idn.frfs(0), idn.frfs(1)], idn.plant.system, order=4),
    ...     multiplicative_weights(2)).G_exp
    >>> G_exp.shape, sorted({b.name for b in G_exp.blocks})[:4]
    ((1, 2), ['add1', 'add2', 'mod_im1', 'mod_im2'])

The module never imports the digital twin: it takes data.
"""

from .bound_fit import MagnitudeBound, fit_magnitude_bound, makeweight, rolloff_filter
from .excitation import (
    ExcitationFilter,
    ExcitationSchedule,
    Phase,
    band_limited_noise,
    excitation_filter,
    paper_schedule,
    ramp_envelope,
    truncated_normal_noise,
)
from .identify import (
    ExperimentSpectra,
    Identification,
    PlantFit,
    coherence_weight,
    estimate_experiment,
    fit_plant,
    identify,
    noise_weight,
    sensor_bias,
    split_phases,
    stack_frfs,
)
from .io import Recording, load_recording, save_recording
from .local_polynomial import (
    LocalPolynomialEstimate,
    frf_local_polynomial,
    frf_std,
    pool_local_polynomial,
    pooled_estimate,
)
from .modal import ModalForm, aggregate_channels, balanced_reduction, modal_form
from .spectral import (
    FrequencyResponseEstimate,
    Spectrum,
    amplitude_spectral_density,
    csd,
    cumulative_rms,
    frf_h1,
    frf_random_error,
    pooled_frf,
    psd,
)
from .synthetic import ModalPlant
from .uncertainty import (
    ExperimentalModel,
    ModalSpread,
    additive_weights,
    experimental_model,
    modal_spread,
    modal_uncertainty,
    multiplicative_weights,
)
from .vector_fit import OrderSelection, VectorFit, nrmse, select_order, starting_poles, vector_fit

__all__ = [
    "MagnitudeBound", "fit_magnitude_bound", "makeweight", "rolloff_filter",
    "ExcitationFilter", "ExcitationSchedule", "Phase", "band_limited_noise", "excitation_filter",
    "paper_schedule", "ramp_envelope", "truncated_normal_noise",
    "ExperimentSpectra", "Identification", "PlantFit", "coherence_weight", "estimate_experiment",
    "fit_plant", "identify", "noise_weight", "sensor_bias", "split_phases", "stack_frfs",
    "Recording", "load_recording", "save_recording",
    "LocalPolynomialEstimate", "frf_local_polynomial", "frf_std", "pool_local_polynomial", "pooled_estimate",
    "ModalForm", "aggregate_channels", "balanced_reduction", "modal_form",
    "FrequencyResponseEstimate", "Spectrum", "amplitude_spectral_density", "csd", "cumulative_rms",
    "frf_h1", "frf_random_error", "pooled_frf", "psd",
    "ModalPlant",
    "ExperimentalModel", "ModalSpread", "additive_weights", "experimental_model", "modal_spread",
    "modal_uncertainty",
    "multiplicative_weights",
    "OrderSelection", "VectorFit", "nrmse", "select_order", "starting_poles", "vector_fit",
]
