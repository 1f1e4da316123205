"""The paper's figures, one entry each: what the paper shows, and which of our files and numbers stand beside it.

The report (``report/html.py``) gives every entry a section of its own, linked from the table of
contents: the paper's figure number and caption as its heading, the paper's stated result beside our
matching ``summary.json`` numbers and verdict marks, then our regenerated figure at page width.
The paper's images are not redistributed; its captions and the numbers it prints are quoted
(paraphrased where the extracted text is garbled) so that the comparison is readable on its own.
Figures that are photos or block diagrams in the paper (1, 4a, 5, 6, 7a, 10) have no plot here:
their entry names the document or module that holds the equivalent.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PaperFigure", "PAPER_FIGURES"]


@dataclass(frozen=True)
class PaperFigure:
    """One figure of the paper and what stands beside it in a run.

    Attributes
    ----------
    label : str
        The paper's numbering, e.g. ``"2a"``.
    caption : str
        The paper's caption, shortened.
    paper_result : str
        What the paper reports about it (numbers where it prints them).
    files : tuple of str
        Expected stems of our figure files in ``figures/`` (without the suffix: each stem is a
        ``.png``, ``.svg`` and/or ``.pdf`` file, the run's ``--format``); empty for diagrams. The
        report also matches any ``fig<label>_*`` stem (label with or without a leading zero), shows
        its PNG (else its SVG) and links its other files.
    summary_keys : tuple of str
        ``summary.json`` keys whose values belong beside the figure.
    diagram : str
        For a photo or block diagram: where its equivalent lives instead of a plot.
    """

    label: str
    caption: str
    paper_result: str
    files: tuple[str, ...] = ()
    summary_keys: tuple[str, ...] = ()
    diagram: str = ""


PAPER_FIGURES: tuple[PaperFigure, ...] = (
    PaperFigure("1", "Photo and schematic of the testbed.",
                "Cantilevered aluminium plate, two proof-mass actuators, mirror, laser autocollimator at 2 kHz.",
                diagram="The digital twin replaces the hardware: flexreshape.testbed, docs/testbed.md."),
    PaperFigure("2a", "Actuator voltages and measured deflection during the first identification experiment.",
                "Phases: 2^19 samples of noise only, then 2^21 samples per actuator (band-limited noise, 5-200 Hz).",
                ("fig2a_experiment",), ("identification_samples",)),
    PaperFigure("2b", "Sensor ASD and cumulative RMS with zero actuator signals.",
                "Static bias about 6.55 urad below 0.1 Hz; power around the first bending mode and 50 Hz supply "
                "noise; W_n bounds the ASD (eq. 1).",
                ("fig2b_noise",), ("noise_weight_coverage", "sensor_bias_rad")),
    PaperFigure("3", "FRFs, fitted 14th-order G_yu and minimum coherence over three experiments.",
                "NRMSE about 98 %; coherence near one except at anti-resonances and 50 Hz.",
                ("fig3_frf_fit",), ("fit_nrmse", "fit_nrmse_pooled", "gexp_order")),
    PaperFigure("4a", "Internal LFT structure of the uncertain experimental model.",
                "G_exp = Delta * [G_zw G_zu; G_yw G_yu] with modal, additive and multiplicative uncertainty.",
                diagram="flexreshape.ident.experimental_model; the block list is summary key gexp_blocks.",
                summary_keys=("gexp_blocks",)),
    PaperFigure("4b", "Effect of each uncertainty set on the gain of u{2} -> y.",
                "Modal uncertainty widens the resonances; additive and multiplicative cover the fit error.",
                ("fig4b_uncertainty",)),
    PaperFigure("5", "Plate FEM with coordinate frames; proof-mass actuator model.",
                "Kirchhoff plate, 4-node elements of 5 mm, 9 x 57 nodes, 1512 DOF.",
                diagram="flexreshape.structure (plate.py, actuator.py), docs/testbed.md."),
    PaperFigure("6", "Block diagram of the uncertain physical plant G_sys in LFT form.",
                "Subcomponents (plate, mirror, actuators) assembled as LFTs.",
                diagram="flexreshape.structure.uncertain_gsys, docs/testbed.md."),
    PaperFigure("7a", "Interconnection used for grey-box identification.",
                "W_e-weighted additive error between G_sys and epsilon Delta * G_exp (eq. 21).",
                diagram="flexreshape.structure.greybox, docs/greybox.md."),
    PaperFigure("7b", "mu upper bounds of |u{2} -> y| for +-25 % variations of physical parameters.",
                "Sampled gains stay inside the mu bounds for m_L, c2 and r_z.",
                ("fig7b_sensitivity",)),
    PaperFigure("8", "Gains of the experimental and analytical models after grey-box tuning.",
                "The calibrated G_sys lies within the epsilon = 0.05 band of G_exp from 5 to 80 Hz.",
                ("fig8_greybox",), ("greybox_parameters", "greybox_parameter_error_percent")),
    PaperFigure("9", "Nominal mode shapes of the analytical model up to 110 Hz.",
                "About 10.2 Hz first bending, two actuator modes near 35 Hz, 45 Hz torsion, 63 Hz second bending, "
                "six modes below 110 Hz.",
                ("fig09_mode_shapes",), ("modes_hz",)),
    PaperFigure("10", "Architecture for synthesis and worst-case analysis; its standard form.",
                "Generalized plant P(alpha) with W_r, W_n, W_p, W_u, H(alpha) and the uncertainty channels.",
                diagram="Block diagram in docs/design.md; flexreshape.design.generalized_plant."),
    PaperFigure("11", "Gains and poles of H(alpha) against the open-loop G_yu.",
                "alpha = -1 damps the 35 Hz and 63 Hz modes over 10x; alpha = 1 damps the first bending mode "
                "100x and raises it to 14 Hz; torsion unchanged; n_H = 6.",
                ("fig11_reference",), ("reference_repetitions",)),
    PaperFigure("12", "Gains and poles of the controller K(alpha).",
                "Order 6, tridiagonal A0 and A1, gamma = 0.989.",
                ("fig12_controller",), ("gamma", "gamma_per_alpha", "hinfsyn_gamma_per_alpha", "controller_order")),
    PaperFigure("13", "Closed-loop sensitivity S(alpha) for alpha = -1, 0, 1 with the algebraic constraints.",
                "S lies between the tracking (eq. 33) and effort (eq. 35) bounds; Bode integral about 0.",
                ("fig13_sensitivity", "fig13_performance_limit"),
                ("bode_integral_rad_s", "performance_limit", "performance_limit_alpha",
                 "gamma_alpha_sweep_max", "gamma_alpha_sweep_alpha")),
    PaperFigure("14a", "Upper bound on mu over frequency and alpha.",
                "Peak mu below 0.56: the loop tolerates 78 % more uncertainty.",
                ("fig14a_mu_surface",), ("mu_peak_upper", "mu_peak_lower", "stability_margin", "mu_fully_certified")),
    PaperFigure("14b", "Side views of the mu bounds for each uncertainty subset.",
                "Peaks where control damps the modes; combined set below 0.56.",
                ("fig14b_mu_subsets",), ("mu_subsets",)),
    PaperFigure("15", "Upper bounds on worst-case gains of the performance channels for several uncertainty sets.",
                "[d_r{1} d_n] -> p is sensitive to modal uncertainty near the resonances; -> u{1} stays bounded.",
                ("fig15_worst_case_gains",), ("worst_case",)),
    PaperFigure("16", "Closed-loop FRFs r -> y with coherence and the predicted uncertain response (epsilon 0.1).",
                "Measured FRFs inside the predicted band for alpha in {-1, -0.5, 0, 0.5, 1}.",
                ("fig16_closed_loop_frfs", "fig16_band_detail"),
                ("frf_band_coverage_gexp", "frf_band_epsilon_floor_gexp", "frf_agreement_gexp",
                 "frf_error_decomposition_gexp")),
    PaperFigure("17a", "Predicted and measured r{1} -> y at alpha = -1 with G_exp and G_sys.",
                "Both models predict the loop; G_sys separates the two actuator modes near 35 Hz.",
                ("fig17a_models",), ("frf_agreement_gsys_alpha_-1", "frf_band_coverage_gsys_alpha_-1")),
    PaperFigure("17b", "Predicted and measured control-signal ASD and CRMS, alpha in {-1, 0, 1}.",
                "Control signals predicted accurately; coil voltage below 0.1 V RMS.",
                ("fig17b_control_asd",), ("control_rms_measured_predicted_v", "control_max_rms_v")),
    PaperFigure("18", "Predicted closed-loop ASD of the two proof-mass displacements (G_sys).",
                "Virtual sensing: d_r -> [z1 z2] in open and closed loop for alpha in {-1, 0, 1}.",
                ("fig18_virtual_sensing",)),
    PaperFigure("19", "10.2 Hz sine, then release with the controller on at alpha in {-0.5, 1}.",
                "The structure settles about 100 times faster than in open loop at alpha = 1.",
                ("fig19_sine_release",), ("settling_ratio", "settling_time_s")),
)
