"""The Fig. 9 mode-shape figure."""

import matplotlib.image as mpimg
import numpy as np

from flexreshape.structure import mode_shape_figure, model_frequencies
from flexreshape.structure.figures import classify_modes, mode_shapes


def test_mode_shape_figure_writes_a_png(tmp_path):
    (path,) = mode_shape_figure(tmp_path / "fig9.png")
    img = mpimg.imread(path)
    assert img.shape[0] > 300 and img.shape[1] > 600
    assert np.std(img[..., :3]) > 0.01  # not a blank canvas


def test_modes_are_classified_as_in_fig9():
    f, _, _, W, z, _ = mode_shapes(n_modes=6)
    names = classify_modes(W, z)
    assert names[0] == "bending 1" and names[3] == "torsion 1" and names[4] == "bending 2"
    assert names[1].startswith("actuator") and names[2].startswith("actuator")
    np.testing.assert_allclose(model_frequencies(n_modes=6), f)
