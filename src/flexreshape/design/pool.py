"""The independent tasks of the design stage and their shared inputs.

The design's independent pieces (the robust phase's per-alpha mu analyses, the full-order levels
per plant, the 21-alpha limit sweep) share large inputs: the uncertain plant, the reference model,
the weights and the controller. They go through :func:`flexreshape.parallel.shared_map` (and
:func:`~flexreshape.parallel.shared_chain`) with the executor the caller gives, the one the
analyze stage uses too: None (here, one after the other), a local spawn pool
(:func:`~flexreshape.parallel.local_pool`) or a dask cluster. python-control's
``StateSpace`` does not pickle, so the inputs travel in a :class:`~flexreshape.parallel.Shared`:
pickled once per map with every ``StateSpace`` reduced to its matrices, unpickled once per worker
process; the items (floats, indices) and the results are pickled as usual.

Each task is a pure function of the shared inputs and its item and runs the same arithmetic in a
worker as here (same libraries, one BLAS thread under ``OPENBLAS_NUM_THREADS=1``), so the results
are the same, bit for bit, with any executor (``tests/design/test_pool.py``).
"""

from __future__ import annotations

import copy

from flexreshape.parallel import shared_chain, shared_map, usable_cores

__all__ = ["default_workers", "for_tasks", "shared_chain", "shared_map"]


def default_workers() -> int:
    """Processes of hinfstruct's level-set tests in the design (its ``workers``):
    :func:`~flexreshape.parallel.usable_cores` (``FLEXRESHAPE_WORKERS``, else the cores this
    process may run on), as for the stage's pool."""
    return usable_cores()


def for_tasks(problem):
    """A copy of ``problem`` (a :class:`~flexreshape.design.problem.ReshapingProblem`) without
    what stays here: its progress callback and its executor (its random seeds are kept as
    drawn)."""
    out = copy.copy(problem)
    object.__setattr__(out, "progress", None)
    object.__setattr__(out, "executor", None)
    return out
