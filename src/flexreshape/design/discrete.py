"""Tustin discretisation of the designed K(alpha) and the continuous/discrete closed-loop check.

The discretisation itself and the frequency-response loop check live in :mod:`flexreshape.runtime`;
this module applies them to the reshaping design with its sign convention: the controller measures
``y_k = -(y + n)`` (Fig. 10), so relative to the plant output the loop is ``u = r - K(alpha) y``
(``sign = -1`` in :func:`~flexreshape.runtime.check_closed_loop`).

Two discrete forms are built and checked.  The one that runs is paper eq. (24) itself, the Tustin
transform of the continuous affine K(alpha) evaluated for the alpha of each sample
(:class:`~flexreshape.runtime.TustinExactController`).  Beside it, the least-squares affine fit
``Kd0 + alpha Kd1`` of the frozen Tustin matrices (:func:`~flexreshape.runtime.tustin_lpv`) is kept
for simulators that need matrices affine in alpha; on the designs of this project its error can be
large (109 % controller error at alpha = -1 on a design of this project, a loop that diverged on
the twin), so ``controller.json`` records the exact form as the realisation to run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import control

from flexreshape.errors import ArgumentError
from flexreshape.runtime import (
    ClosedLoopCheck,
    TustinCheck,
    TustinExactController,
    TustinLPV,
    check_closed_loop,
    check_tustin,
    tustin_lpv,
    write_controller_json,
)

__all__ = ["DiscreteDesign", "discretise_design", "write_design_controller"]


@dataclass(frozen=True, eq=False)
class DiscreteDesign:
    """The discrete controller and the two checks.

    Attributes
    ----------
    tustin : TustinLPV
        ``Kd(alpha) = Kd0 + alpha Kd1`` at sample time ``dt``: the least-squares affine fit of the
        exact frozen-alpha Tustin matrices.
    controller_check : TustinCheck
        The affine fit's ``Kd(e^{jwT})`` against ``K(jw)`` up to ``f_max_hz``.
    loop_check : ClosedLoopCheck
        Discrete (affine fit) against continuous closed loop ``r -> y`` up to ``f_max_hz``.
    exact : TustinExactController
        Paper eq. (24) evaluated exactly for the current alpha: the controller that runs.
    exact_loop_check : ClosedLoopCheck
        Discrete (exact eq. 24) against continuous closed loop ``r -> y`` up to ``f_max_hz``.
    """

    tustin: TustinLPV
    controller_check: TustinCheck
    loop_check: ClosedLoopCheck
    exact: TustinExactController
    exact_loop_check: ClosedLoopCheck


def _parts(controller):
    if hasattr(controller, "K0") and hasattr(controller, "K1"):
        K0, K1 = controller.K0, controller.K1
    elif isinstance(controller, tuple) and len(controller) == 2:
        K0, K1 = controller
    else:
        raise TypeError(f"controller must be an LPVStateSpace or a (K0, K1) pair, "
                        f"got {type(controller).__name__}")
    for name, K in (("K0", K0), ("K1", K1)):
        if not isinstance(K, control.StateSpace) or not control.isctime(K):
            raise ArgumentError(f"controller.{name} must be a continuous control.StateSpace")
    return K0, K1


def discretise_design(controller, G_yu, *, dt: float = 5e-4, f_max_hz: float = 200.0,
                      alphas=None, delay_samples: int = 0,
                      plant_response: str = "continuous") -> DiscreteDesign:
    """Tustin-discretise K(alpha) (paper eq. 24) and check the discrete loops to 200 Hz.

    Builds the exact eq. (24) controller and the affine fit of its frozen matrices, and checks each
    discrete closed loop against the continuous one.

    Parameters
    ----------
    controller : LPVStateSpace or (K0, K1)
        Continuous controller of eq. (23), ``u_k = K y_k`` with ``y_k = -y``.
    G_yu : control.StateSpace
        Nominal plant (rad/V).
    dt : float
        Sample time T, s (paper: 0.5 ms).
    f_max_hz : float
        Band of the checks, Hz (default 200 Hz).
    alphas : array_like, optional
        Frozen alphas for the loop check (default: runtime's 5 points over [-1, 1]).
    delay_samples : int
        Computational delay in the discrete loop.
    plant_response : {"continuous", "zoh"}
        See :func:`flexreshape.runtime.check_closed_loop`.

    Returns
    -------
    DiscreteDesign

    Raises
    ------
    TypeError, ArgumentError
        Wrong controller type or time domain, and the errors of the runtime functions.

    References
    ----------
    Paper eq. (24), §4.2.
    """
    K0, K1 = _parts(controller)
    if not isinstance(G_yu, control.StateSpace):
        raise TypeError(f"G_yu must be a control.StateSpace, got {type(G_yu).__name__}")
    td = tustin_lpv(K0, K1, dt)
    kc = check_tustin(td.continuous, td, f_max_hz=f_max_hz)
    loop = dict(f_max_hz=f_max_hz, alphas=alphas, delay_samples=delay_samples, sign=-1,
                plant_response=plant_response)
    lc = check_closed_loop(G_yu, (K0, K1), td, **loop)
    exact = TustinExactController(K0, K1, dt=dt, alpha_range=td.alpha_range)
    ec = check_closed_loop(G_yu, (K0, K1), exact, **loop)
    return DiscreteDesign(td, kc, lc, exact, ec)


def write_design_controller(path, discrete: DiscreteDesign, *, metadata: dict | None = None) -> Path:
    """Write ``controller.json`` (continuous and discrete matrices, alpha dependence, units, T).

    The file records ``discretisation.realisation = "tustin_exact"``: loading it
    (``load_controller_json(path).controller()``) gives the exact eq. (24) controller on the stored
    continuous matrices, and ``export_c`` of that controller writes the same law in C.  The
    ``discrete`` entry holds the affine fit, with both loop errors in ``discretisation``.
    The sign convention is recorded in the metadata: the controller input is ``y_k = -(y + n)``
    (rad), its outputs are added to the reference voltages (``u = r + u_k``, V).

    Parameters
    ----------
    path : str or Path
    discrete : DiscreteDesign
    metadata : dict, optional
        Extra JSON-serialisable entries (e.g. gamma).

    Returns
    -------
    Path

    References
    ----------
    :func:`flexreshape.runtime.write_controller_json`.
    """
    if not isinstance(discrete, DiscreteDesign):
        raise TypeError(f"discrete must be a DiscreteDesign, "
                        f"got {type(discrete).__name__}")
    meta = {"input_convention": "y_k = -(y + n), rad", "output_convention": "u = r + u_k, V",
            "paper": "eqs. (23)-(24)"}
    meta.update(metadata or {})
    n_y = discrete.tustin.continuous.K0.ninputs if hasattr(discrete.tustin.continuous, "K0") else None
    names = None if n_y is None else [f"y_k{i + 1}" for i in range(n_y)]
    record = {"realisation": "tustin_exact",
              "exact_loop_rel_error": float(discrete.exact_loop_check.max_rel_error),
              "affine_fit_loop_rel_error": float(discrete.loop_check.max_rel_error),
              "loop_check_f_max_hz": float(discrete.exact_loop_check.frequencies_hz[-1])}
    return write_controller_json(path, discrete.tustin, input_names=names, metadata=meta,
                                 limits=discrete.exact.limits, discretisation=record)
