"""The figure writers produce PNG files and reject bad input."""

import numpy as np
import pytest
from validation_loops import FS, make_experiment

from flexreshape.errors import ArgumentError
from flexreshape.testbed import Recording
from flexreshape.validation import (
    SineRelease,
    closed_loop_frf,
    measured_control_spectrum,
    predicted_closed_loop,
)
from flexreshape.validation.figures import (
    figure16_closed_loop_frfs,
    figure17a_model_comparison,
    figure17b_control_spectra,
    figure19_sine_release,
)

PNG = b"\x89PNG"


@pytest.fixture(scope="module")
def pieces(synthetic_loop):
    _, Gd, K0, K1 = synthetic_loop
    runs = {a: [make_experiment(Gd, K0, K1, a, n_phase=2**12, seed=9)[0]] for a in (-1.0, 1.0)}
    frfs = {a: closed_loop_frf(r, nperseg=2**10) for a, r in runs.items()}
    f = frfs[1.0].f_hz
    preds = {a: predicted_closed_loop(Gd, (K0, K1), a, f[(f > 4) & (f < 210)]) for a in runs}
    spec = {a: measured_control_spectrum(r, nperseg=2**10) for a, r in runs.items()}
    return runs, frfs, preds, spec


def test_model_comparison_and_release_figures_are_png(tmp_path, pieces):
    # Figs. 16 and 17b are written by the end-to-end run_validation test.
    _, frfs, preds, _ = pieces
    paths = [*figure17a_model_comparison(tmp_path / "a" / "f17a.png", frfs[-1.0], {"model": preds[-1.0]})]
    t = np.arange(4000) / FS
    y = np.where(t < 1, np.sin(62 * t), np.exp(-3 * (t - 1)) * np.sin(62 * t))
    rec = Recording(FS, y, np.zeros((t.size, 2)), np.zeros((t.size, 2)), np.zeros(t.size), True)
    rel = SineRelease(10.0, 0.005, 0, 0, 2000, rec, {1.0: rec})
    paths.extend(figure19_sine_release(tmp_path / "f19.png", rel, settling={1.0: 100.0}))
    for p in paths:
        assert p.read_bytes()[:4] == PNG and p.stat().st_size > 10_000


def test_figures_reject_bad_input(tmp_path, pieces):
    _, frfs, preds, spec = pieces
    with pytest.raises(ArgumentError, match="measured and predicted must have the same alphas"):
        figure16_closed_loop_frfs(tmp_path / "x.png", frfs, {1.0: preds[1.0]})
    with pytest.raises(ArgumentError, match="f_range_hz must be"):
        figure16_closed_loop_frfs(tmp_path / "x.png", frfs, preds, f_range_hz=(10, 5))
    with pytest.raises(TypeError, match="path must be a str or Path"):
        figure16_closed_loop_frfs(3, frfs, preds)
    with pytest.raises(TypeError, match="measured must be a ClosedLoopFRF"):
        figure17a_model_comparison(tmp_path / "x.png", preds[1.0], {"m": preds[1.0]})
    with pytest.raises(ArgumentError, match="predicted is empty"):
        figure17a_model_comparison(tmp_path / "x.png", frfs[1.0], {})
    with pytest.raises(ArgumentError, match="channel must be 0 or 1"):
        figure17b_control_spectra(tmp_path / "x.png", spec, spec, channel=2)
    with pytest.raises(TypeError, match="release must be a SineRelease"):
        figure19_sine_release(tmp_path / "x.png", frfs[1.0])


def test_band_detail_figure_draws_the_certified_band(tmp_path, synthetic_loop, pieces):
    from dataclasses import replace

    from flexreshape.uncertain import UReal
    from flexreshape.validation import certified_band_radius
    from flexreshape.validation.figures import figure16_band_detail

    _, Gd, K0, K1 = synthetic_loop
    _, frfs, preds, _ = pieces
    f = preds[1.0].f_hz
    G = UReal("k", 1.0, percent=20) * Gd
    pred = predicted_closed_loop(G, (K0, K1), 1.0, f, n_samples=10, rng=1)
    with pytest.raises(ArgumentError, match="no T_ry_radius"):
        figure16_band_detail(tmp_path / "x.png", frfs[1.0], pred)
    pred = replace(pred, T_ry_radius=certified_band_radius(G, (K0, K1), [1.0], f)[1.0])
    (p,) = figure16_band_detail(tmp_path / "d.png", frfs[1.0], pred, f_range_hz=(5.0, 200.0))
    assert p.read_bytes()[:4] == PNG and p.stat().st_size > 10_000
