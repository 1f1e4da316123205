"""Figures of the identification stage are written as PNG files (Figs. 2a, 2b, 3, 4b)."""

import numpy as np

from flexreshape.ident import additive_weights, experimental_model, multiplicative_weights
from flexreshape.ident.figures import plot_uncertainty_effects, write_figures


def _is_png(path):
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_write_figures_writes_the_four_pngs(tmp_path, identification, recordings):
    plant = identification.plant
    aw = additive_weights([identification.frfs(j) for j in range(2)], plant.system, order=2)
    model = experimental_model(plant.modal, aw, multiplicative_weights(2))
    paths = write_figures(identification, recordings, model, tmp_path, n_samples=3)
    assert set(paths) == {"fig2a", "fig2b", "fig3", "fig4b"}
    assert all(len(ps) == 1 and _is_png(ps[0]) and ps[0].stat().st_size > 10_000 for ps in paths.values())
    (p,) = plot_uncertainty_effects(model, tmp_path / "one.png", channel=0, n_samples=2, rng=np.random.default_rng(0))
    assert _is_png(p)
