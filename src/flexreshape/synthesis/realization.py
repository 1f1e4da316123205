"""Numerically minimal realisations of generalized plants before the optimisation.

Interconnections built for model matching carry many states that no input reaches or no output
sees to working precision: a reference model ``H(alpha)`` that shares modes with the plant ``G``
makes ``G - H`` cancel those modes, and the nominal realisation of an uncertain plant keeps the
states of its uncertainty weights, which ``Delta = 0`` disconnects. Every closed-loop norm, peak
search and gradient costs ``O(n^3)`` in the closed-loop order, so ``hinfstruct`` works on a minimal
realisation of each plant. The plant as given is kept for the final recomputation of the norms.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import slycot
import slycot.exceptions


@dataclass(frozen=True)
class MinimalRealization:
    """A plant's numerically minimal realisation and what was removed.

    Attributes
    ----------
    plant : control.StateSpace
        The realisation (the plant as given when nothing could be removed).
    removed : int
        Number of states removed.
    hsv_ratio : float
        Largest Hankel singular value of the removed states over the largest one of the stable
        part (0 when nothing was removed). The removed part's contribution to any transfer of the
        plant is at most ``2 * removed * hsv_ratio`` relative to the plant's Hankel norm (the
        balanced-truncation bound of Glover 1984).
    """

    plant: control.StateSpace
    removed: int
    hsv_ratio: float


def minimal_realization(P: control.StateSpace, stability_margin: float = 0.0) -> MinimalRealization:
    """Remove the states of ``P`` whose Hankel singular values are at the rounding level.

    The stable part (eigenvalues with real part below ``-stability_margin``) is balanced and
    truncated by SLICOT ``AB09MD`` (square-root Balance & Truncate, with equilibration) at its
    default tolerance ``ns * eps * sigma_1``, which SLICOT documents as the one that yields a minimal
    realisation; the rest of the spectrum is kept as it is. A removed state is then, to working
    precision, uncontrollable from every input or unobservable from every output of the
    generalized plant, so it stays so in every closed loop ``F_l(P, K)``: the closed-loop transfer
    function does not change and the removed stable poles stay closed-loop poles.

    Parameters
    ----------
    P : control.StateSpace
        Continuous-time generalized plant (all its inputs and outputs are kept).
    stability_margin : float
        Eigenvalues with real part ``>= -stability_margin`` (rad/s) are never removed.

    Returns
    -------
    MinimalRealization

    Raises
    ------
    TypeError
        If ``P`` is not a ``control.StateSpace``.
    ValueError
        If ``P`` is discrete-time or ``stability_margin`` is negative.

    References
    ----------
    K. Glover, "All optimal Hankel-norm approximations of linear multivariable systems and their
    L-infinity error bounds", Int. J. Control 39 (1984) 1115-1193. SLICOT ``AB09MD``
    (A. Varga, "Balancing-free square-root algorithm for computing singular perturbation
    approximations", Proc. 30th IEEE CDC, 1991).
    """
    if not isinstance(P, control.StateSpace):
        raise TypeError(f"minimal_realization: P must be a control.StateSpace, got {type(P).__name__}")
    if not control.isctime(P):
        raise ValueError(f"minimal_realization: P must be continuous-time, got dt={P.dt}")
    if not (np.isfinite(stability_margin) and stability_margin >= 0):
        raise ValueError(
            f"minimal_realization: stability_margin must be a number >= 0, got {stability_margin!r}")
    n, m, p = P.nstates, P.ninputs, P.noutputs
    if n == 0:
        return MinimalRealization(P, 0, 0.0)
    A, B, C = (np.array(M, dtype=float) for M in (P.A, P.B, P.C))
    try:
        nr, Ar, Br, Cr, ns, hsv = slycot.ab09md("C", "B", "S", n, m, p, A, B, C,
                                                alpha=-float(stability_margin), nr=None, tol=0.0)
    except slycot.exceptions.SlycotError:
        # the Lyapunov solvers can fail on a nearly defective stable part: keep the plant as given
        return MinimalRealization(P, 0, 0.0)
    if nr >= n or ns == 0:
        return MinimalRealization(P, 0, 0.0)
    kept_stable = nr - (n - ns)
    ratio = float(hsv[kept_stable] / hsv[0]) if hsv[0] > 0 and kept_stable < ns else 0.0
    reduced = control.ss(Ar[:nr, :nr], Br[:nr], Cr[:, :nr], np.array(P.D, dtype=float))
    return MinimalRealization(reduced, n - nr, ratio)
