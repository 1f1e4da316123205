import os

# One BLAS thread per test process (set before numpy loads): the suite runs two workers on two
# cores, and threaded OpenBLAS on small matrices is up to 100x slower when oversubscribed.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")


def pytest_collection_modifyitems(config, items):
    # The quick reproduce (one xdist group, minutes of one worker) goes first: the other worker
    # runs the rest meanwhile instead of waiting for it at the end of the run.
    items.sort(key=lambda item: 0 if item.module.__name__.endswith("test_reproduce_quick") else 1)
