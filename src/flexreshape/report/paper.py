"""The numbers the paper reports, beside which the run's stand in summary.json and report.html."""

__all__ = ["PAPER"]

# the "paper" key of summary.json: the paper's own figures, beside which the report puts ours
PAPER = {
    "modes_hz": {
        "first_bending": 10.2,
        "actuator_modes": [35.0, 35.0],
        "torsion": 45.0,
        "second_bending": 63.0,
        "note": "approximate values read from the paper's text and Fig. 9; six modes below 110 Hz",
    },
    "fit_nrmse": 98.0,
    "gexp_order": 14,
    "gamma": 0.989,
    "controller_order": 6,
    "mu_peak_upper": 0.56,
    "stability_margin": 1 / 0.56,
    "settling_ratio": {"1.0": 100.0},
    "control_rms_limit_v": 0.1,
    "sensor_bias_rad": 6.55e-6,
}

