"""Sensitivity of the robust stability margin to each uncertain element (MATLAB ``robstab``'s
``info.Sensitivity``).

The margin ``k = 1 / mu`` of ``Delta * M`` depends on how large each block's range is. Widening block
``j`` by a factor ``1 + h`` is the same as scaling the columns of ``M11`` that its outputs ``w_j``
enter, so the sensitivity is a finite difference of the mu upper bound at the frequencies that hold
the peak: no new realisation and no new sweep. The value is the percentage decrease of the margin
per percent increase of the block's range, as MATLAB reports it: 50 means that a range 1 % wider
lowers the margin by 0.5 %. Because mu is positively homogeneous (scaling every block by ``1 + h``
scales mu by ``1 + h``), the sensitivities of all blocks add up to 100 % where the bound is
differentiable, and to more where it is not (one-sided derivatives of a maximum are sublinear); a
block with sensitivity near 0 does not limit the margin at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexreshape.analysis.mu import MuSolver
from flexreshape.analysis.robust import _check_omega, _unpack_usys
from flexreshape.errors import ArgumentError
from flexreshape.parallel import map_tasks
from flexreshape.threads import single_threaded_blas

__all__ = ["MarginSensitivity", "margin_sensitivity"]


@dataclass(frozen=True)
class MarginSensitivity:
    """Result of :func:`margin_sensitivity`.

    Attributes
    ----------
    percent : dict
        Block name -> percentage decrease of the margin per percent increase of its range.
    mu_peak : float
        Upper bound of mu (max over ``omega``) with the ranges as given.
    mu_widened : dict
        Block name -> the same peak with that block's range widened by ``1 + step``.
    omega : ndarray
        The frequencies (rad/s) evaluated.
    step : float
        Relative widening of the finite difference.
    """

    percent: dict
    mu_peak: float
    mu_widened: dict
    omega: np.ndarray
    step: float

    def dominant(self, n: int = 3) -> list:
        """The ``n`` blocks with the largest sensitivity, as ``(name, percent)``, largest first."""
        return sorted(self.percent.items(), key=lambda kv: -kv[1])[:n]


@single_threaded_blas
def _peak(item):
    """Peak over the stack of the D-G upper bound with the columns of M11 scaled by ``cols``.

    A cold start per problem: warm starts from the unwidened optimum were measured slower (the
    BFGS memory of the optimum is a poor model one step away). A pure function of its item, so
    it runs anywhere :func:`flexreshape.parallel.map_tasks` sends it.
    """
    st, stack, cols, seed = item
    solver = MuSolver(st, seed=seed)
    return float(max(solver.upper(Mk * cols[None, :], warm=False)[0] for Mk in stack))


@single_threaded_blas
def margin_sensitivity(usys, omega, *, step: float = 0.01, seed: int = 0,
                       executor=None) -> MarginSensitivity:
    """Sensitivity of the robust stability margin to the range of each uncertainty block.

    Parameters
    ----------
    usys : UncertainSystem
        Closed loop ``Delta * M`` (uses ``.M``, ``.blk``, ``.nz``, ``.nw``, ``.blocks``,
        ``.lft_response``).
    omega : array_like
        Frequencies (rad/s) that hold the mu peak, e.g. the critical frequency of a
        :func:`~flexreshape.analysis.robust_stability` sweep (each frequency costs one D-G
        optimisation per block: about 1-2 s for the pipeline's 52 x 52, 20-block loops).
    step : float in (0, 0.5]
        Relative widening of each block's range for the finite difference (one-sided).
    seed : int
        Seed of the mu solver.
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the per-block problems run (:func:`flexreshape.parallel.map_tasks`); the results
        are the same for every executor.

    Returns
    -------
    MarginSensitivity

    Raises
    ------
    TypeError
        If usys is not an uncertain system.
    DimensionError
        If usys has no uncertainty channels.
    ArgumentError
        If omega is empty or invalid, or step is outside (0, 0.5].

    Notes
    -----
    Each value is ``100 ln(mu_j / mu_0) / ln(1 + step)`` with ``mu_0`` the peak of the D-G upper bound
    over ``omega`` and ``mu_j`` the peak with block ``j`` widened: the logarithmic derivative of the
    margin ``1 / mu`` with respect to the range (exactly 100 for the one block of a decoupled
    structure that sets mu). The upper bound is used because it is
    continuous in the scaling (the real-parameter lower bound is not). Widening a range cannot
    lower mu, so a widened bound below ``mu_0`` (incomplete convergence) is taken as ``mu_0``.

    References
    ----------
    MATLAB Robust Control Toolbox, ``robstab`` (``info.Sensitivity``); G. J. Balas, J. C. Doyle,
    K. Glover, A. Packard, R. Smith, mu-Analysis and Synthesis Toolbox User's Guide (1993).
    """
    _, st, nz, nw = _unpack_usys(usys)
    if not (np.isscalar(step) and np.isfinite(step) and 0 < step <= 0.5):
        raise ArgumentError(f"step must be a number in (0, 0.5], got {step!r}")
    w = _check_omega(omega, 0.0)
    stack = np.asarray(usys.lft_response(w))[:, :nz, :nw]
    names = [b.name for b in getattr(usys, "blocks", ())] or [f"block{k}" for k in range(len(st.blocks))]

    scalings = [np.ones(nw)]
    w0 = 0
    for b in st.blocks:
        # Delta maps z to w; block j's outputs w_j are the columns w0:w0 + b.rows of M11
        cols = np.ones(nw)
        cols[w0:w0 + b.rows] = 1.0 + step
        w0 += b.rows
        scalings.append(cols)
    mu0, *peaks = map_tasks(_peak, [(st, stack, cols, seed) for cols in scalings], executor)
    widened, percent = {}, {}
    for name, mu_w in zip(names, peaks, strict=True):
        mu_j = max(mu_w, mu0)
        widened[name] = float(mu_j)
        percent[name] = float(100.0 * np.log(mu_j / mu0) / np.log1p(step)) if mu0 > 0 else 0.0
    return MarginSensitivity(percent=percent, mu_peak=float(mu0), mu_widened=widened, omega=w,
                             step=float(step))
