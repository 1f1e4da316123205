"""Fixtures of the design tests: the synthetic plate-like plant and a small two-mode problem."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

import synthetic  # noqa: E402

from flexreshape.design.reference import ModeTarget, reference_model  # noqa: E402
from flexreshape.design.weights import design_weights  # noqa: E402

SMALL_MODES = ((10.2, 0.01, 1.0, 0.8, 4.0e-3), (35.0, 0.02, 0.9, -0.7, 6.0e-3))


@pytest.fixture(scope="session")
def plate():
    G = synthetic.nominal_plant()
    return {"G": G, "G_exp": synthetic.uncertain_plant(), "H": reference_model(G),
            "W": design_weights(synthetic.noise_weight(), 0.05)}


@pytest.fixture(scope="session")
def small():
    G = synthetic.nominal_plant(SMALL_MODES)
    H = reference_model(G, [ModeTarget(0, 1, 10.0, 12.0), ModeTarget(1, -1, 5.0)])
    G_exp = synthetic.uncertain_plant(SMALL_MODES, n_uncertain_modes=2)
    return {"G": G, "G_exp": G_exp, "H": H, "W": design_weights(synthetic.noise_weight(), 0.05)}


@pytest.fixture(scope="session")
def spawn_pool():
    """Two spawn worker processes (fresh interpreters: nothing reaches them but what is pickled)."""
    import concurrent.futures as cf
    import multiprocessing as mp

    with cf.ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("spawn")) as ex:
        yield ex
