import control
import matplotlib.image as mpimg
import numpy as np
import pytest

from flexreshape.design.figures import figure11_reference, figure12_controller, figure13_sensitivity


def _K():
    A0 = np.array([[-300.0, 40.0], [-40.0, -300.0]])
    K0 = control.ss(A0, [[20.0], [5.0]], [[1.0, 0.5], [-0.5, 0.2]], np.zeros((2, 1)))
    K1 = control.ss(np.diag([30.0, -20.0]), [[2.0], [0.5]], np.zeros((2, 2)), np.zeros((2, 1)))
    return K0, K1


def _is_png_with_content(path):
    img = mpimg.imread(path)
    # a drawn figure is not a blank canvas: many distinct pixel values
    return img.shape[0] > 300 and img.shape[1] > 600 and np.unique(img.reshape(-1, img.shape[-1]), axis=0).shape[0] > 50


def test_figures_are_written_as_png(tmp_path, small):
    (p11,) = figure11_reference(tmp_path / "fig11.png", small["H"], small["G"])
    (p12,) = figure12_controller(tmp_path / "fig12.png", _K())
    (p13,) = figure13_sensitivity(tmp_path / "fig13.png", small["G"], small["H"], small["W"], _K())
    for p in (p11, p12, p13):
        assert _is_png_with_content(p)


def test_figure_writers_reject_bad_arguments(tmp_path, small):
    with pytest.raises(TypeError, match="reference"):
        figure11_reference(tmp_path / "x.png", small["G"], small["G"])
    with pytest.raises(TypeError, match="controller"):
        figure12_controller(tmp_path / "x.png", "K")
    with pytest.raises(TypeError, match="path"):
        figure12_controller(3, _K())


def test_the_limit_of_performance_figure_is_written_and_the_sweep_bounds_the_achieved_norm(tmp_path, small):
    from flexreshape.design import limit_sweep
    from flexreshape.design.figures import figure13_performance_limit
    from flexreshape.synthesis import LPVStateSpace

    K = LPVStateSpace(*_K())
    sw = limit_sweep(small["G"], small["H"], small["W"], [-1.0, 0.0, 1.0], K)
    # the Parrott floor holds for every controller: the achieved norm (Hamiltonian) lies above it
    stable = np.isfinite(sw.achieved)
    assert stable.any()
    assert np.all(sw.achieved[stable] >= sw.limit[stable] * (1 - 1e-9))
    (p,) = figure13_performance_limit(tmp_path / "fig13_limit.png", small["G"], small["H"], small["W"], K, sw,
                                       gamma=float(np.max(sw.achieved[stable])))
    assert _is_png_with_content(p)
    with pytest.raises(TypeError, match="sweep"):
        figure13_performance_limit(tmp_path / "x.png", small["G"], small["H"], small["W"], K,
                                    limit_sweep(small["G"], small["H"], small["W"], [0.0]), gamma=1.0)
    with pytest.raises(ValueError, match="alphas"):
        limit_sweep(small["G"], small["H"], small["W"], [])
    with pytest.raises(TypeError, match="controller"):
        limit_sweep(small["G"], small["H"], small["W"], [0.0], controller="K")
