"""Closed-loop experiments on the twin as the paper ran them (§4.2, Figs. 16, 17 and 19).

Each experiment feeds the identification signals (the ident excitation schedule, paper Fig. 2a) as
the reference r and closes the loop with the discrete LPV controller frozen at one alpha. The twin
(``EsaTestbed.closed_loop``) applies the coil voltage ``u[k] = limit(r[k] + u_k[k-1])``: one sample
of computational delay and the amplifier's voltage limit.

Two ways to put the controller in the loop:

- ``path="exact"`` (default): K(alpha) frozen (``frozen_controller``) and run by the twin's exact
  vectorised solver. The runtime safety logic is not in the loop (the twin's voltage limit is);
- ``path="runtime"``: the runtime object itself (``.step``), sample by sample, with its output
  saturation and RMS watchdog. About 20-35 us per sample in Python, so for short records.

The coil-voltage RMS. The runtime watchdog sees only the controller output u_k; the coil receives
``r + u_k``. ``coil_rms`` therefore checks the applied sum after the run, with the same running
window as the watchdog, and reports both the sum and u_k. An identification signal whose own RMS
is above the 0.1 V coil limit (the ident default is 0.5 V) makes the sum exceed the limit whatever
the controller does; the report says so (``CoilRms.within_limit``) rather than hiding it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexreshape.errors import ArgumentError
from flexreshape.ident.excitation import ExcitationSchedule, Phase
from flexreshape.parallel import shared_map
from flexreshape.runtime import LPVController
from flexreshape.testbed import EsaTestbed, Recording, linear_controller

from .controller import frozen_controller

__all__ = [
    "PAPER_ALPHAS",
    "CoilRms",
    "ClosedLoopExperiment",
    "coil_rms",
    "run_closed_loop",
    "closed_loop_experiments",
]

#: Scheduling values of the paper's closed-loop experiments (§4.2, Fig. 16).
PAPER_ALPHAS = (-1.0, -0.5, 0.0, 0.5, 1.0)


@dataclass(frozen=True)
class CoilRms:
    """Running-RMS check of the coil voltages of one experiment.

    Attributes
    ----------
    window_s : float
        Length of the running window (s), as the runtime watchdog's.
    limit_v : float
        RMS limit (V), paper §3.1 item 4: 0.1 V.
    coil_max_v : ndarray (2,)
        Largest running RMS of the applied coil voltage r + u_k per channel (V).
    control_max_v : ndarray (2,)
        Largest running RMS of the controller output u_k alone (what the watchdog sees), V.
    reference_max_v : ndarray (2,)
        Largest running RMS of the reference r alone (V).
    """

    window_s: float
    limit_v: float
    coil_max_v: np.ndarray
    control_max_v: np.ndarray
    reference_max_v: np.ndarray

    @property
    def within_limit(self) -> bool:
        """Whether the applied sum r + u_k stayed below the limit on both channels."""
        return bool(np.all(self.coil_max_v < self.limit_v))

    @property
    def control_within_limit(self) -> bool:
        """Whether the controller output alone stayed below the limit (the watchdog's view)."""
        return bool(np.all(self.control_max_v < self.limit_v))


@dataclass(frozen=True)
class ClosedLoopExperiment:
    """One closed-loop run of the twin at a frozen alpha.

    Attributes
    ----------
    alpha : float
    recording : Recording
        y (rad), u = applied coil voltage r + u_k after the limit (V), r (V), alpha.
    phases : tuple of Phase
        Time regions of the reference (from the excitation schedule).
    coil : CoilRms
    fault : str or None
        The runtime controller's fault at the end (``path="runtime"``), else None.
    """

    alpha: float
    recording: Recording
    phases: tuple[Phase, ...]
    coil: CoilRms
    fault: str | None = None

    @property
    def control(self) -> np.ndarray:
        """Controller output u_k as it reached the coil, u - r (V), shape (n, 2)."""
        return self.recording.u - self.recording.r

    @property
    def control_rms_v(self) -> np.ndarray:
        """RMS of the controller output over the whole record, per channel (V)."""
        return np.sqrt(np.mean(self.control**2, axis=0))


def _running_max_rms(x: np.ndarray, w: int) -> np.ndarray:
    # Window sums of squares from a cumulative sum; zero before the start (coil at rest), as the
    # runtime watchdog counts them.
    c = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x**2]), axis=0)
    idx = np.arange(1, x.shape[0] + 1)
    s = c[idx] - c[np.maximum(idx - w, 0)]
    return np.sqrt(np.max(s, axis=0) / w)


def coil_rms(recording: Recording, *, window_s: float = 1.0, limit_v: float = 0.1) -> CoilRms:
    """Running RMS of the coil voltage r + u_k, of u_k and of r over a sliding window.

    Parameters
    ----------
    recording : Recording
        A closed-loop recording (u is the applied coil voltage, r the reference).
    window_s : float
        Window length (s), default 1 s as the runtime watchdog's.
    limit_v : float
        RMS limit (V), default 0.1 V.

    Returns
    -------
    CoilRms

    Raises
    ------
    TypeError
        If recording is not a Recording.
    ArgumentError
        If the window is shorter than one sample or the limit is not positive.

    References
    ----------
    Paper §3.1 item 4 (0.1 V RMS coil limit).
    """
    if not isinstance(recording, Recording):
        raise TypeError(f"recording must be a testbed Recording, got {type(recording).__name__}")
    w = int(round(float(window_s) * recording.fs))
    if not np.isfinite(window_s) or w < 1:
        raise ArgumentError(f"window_s must cover at least one sample at {recording.fs} Hz, got {window_s!r}")
    if not (np.isfinite(limit_v) and limit_v > 0):
        raise ArgumentError(f"limit_v must be positive (V), got {limit_v!r}")
    u, r = recording.u, recording.r
    return CoilRms(w / recording.fs, float(limit_v), _running_max_rms(u, w), _running_max_rms(u - r, w),
                   _running_max_rms(r, w))


def _check_testbed(testbed):
    if not isinstance(testbed, EsaTestbed):
        raise TypeError(f"testbed must be an EsaTestbed, got {type(testbed).__name__}")


def run_closed_loop(testbed: EsaTestbed, controller, r, alpha: float, *, path: str = "exact",
                    phases: Sequence[Phase] = (), seed=None, out=None, meta: dict | None = None,
                    window_s: float = 1.0, limit_v: float = 0.1) -> ClosedLoopExperiment:
    """One closed-loop experiment on the twin with the controller frozen at alpha.

    Parameters
    ----------
    testbed : EsaTestbed
    controller : see :func:`~flexreshape.validation.controller.frozen_controller`
        For ``path="runtime"`` an ``LPVController`` (or subclass); it is reset before the run.
    r : array_like (n, 2)
        Reference voltages (V).
    alpha : float
        Scheduling parameter for the whole run.
    path : {"exact", "runtime"}
        Exact vectorised linear loop, or the runtime object's own ``step`` (saturation, watchdog).
    phases : sequence of Phase
        Time regions of r, kept with the result.
    seed : int or sequence, optional
        Disturbance seed of the twin (same seed, same disturbance realisation).
    out : str or Path, optional
        Recording directory (written chunk by chunk).
    meta : dict, optional
        Extra metadata of the recording.
    window_s, limit_v : float
        Coil RMS check (:func:`coil_rms`).

    Returns
    -------
    ClosedLoopExperiment

    Raises
    ------
    TypeError, ArgumentError, DimensionError
        Bad testbed, controller, path, or signals (the twin's checks).

    References
    ----------
    Paper §4.2.
    """
    _check_testbed(testbed)
    if path not in ("exact", "runtime"):
        raise ArgumentError(f"path must be 'exact' or 'runtime', got {path!r}")
    dt = 1.0 / testbed.fs
    K = frozen_controller(controller, alpha, dt=dt)
    info = {"alpha": float(alpha), "path": path, **(meta or {})}
    fault = None
    if path == "exact":
        rec = testbed.closed_loop(linear_controller(K), r, float(alpha), seed=seed, out=out, meta=info)
    else:
        if not isinstance(controller, LPVController):
            raise TypeError(f"path='runtime' needs an LPVController, got {type(controller).__name__}")
        controller.reset()
        rec = testbed.closed_loop(controller, r, float(alpha), seed=seed, out=out, meta=info)
        fault = controller.fault
    return ClosedLoopExperiment(float(alpha), rec, tuple(phases), coil_rms(rec, window_s=window_s,
                                                                           limit_v=limit_v), fault)


def closed_loop_experiments(testbed: EsaTestbed, controller, schedule: ExcitationSchedule,
                            alphas: Sequence[float] = PAPER_ALPHAS, *, path: str = "exact", seed=0,
                            out_dir=None, executor=None,
                            on_result=None) -> dict[float, tuple[ClosedLoopExperiment, ...]]:
    """The paper's closed-loop experiments: every schedule experiment as r, at every alpha.

    Parameters
    ----------
    testbed : EsaTestbed
    controller : see :func:`run_closed_loop`
    schedule : ExcitationSchedule
        The identification signals (``ident.paper_schedule``); each of its experiments is one
        closed-loop run per alpha, with r = the experiment's u.
    alphas : sequence of float
        Frozen scheduling values (paper: -1, -0.5, 0, 0.5, 1).
    path : {"exact", "runtime"}
        See :func:`run_closed_loop`.
    seed : int
        Disturbance seeds are derived from it per experiment, the same for every alpha: the runs
        at different alphas see the same disturbance realisation.
    out_dir : str or Path, optional
        Recordings go to ``out_dir/closed_loop_a{alpha:+.2f}_e{j}`` (written by the process that
        runs the experiment: with a cluster, a directory every worker can write).
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the experiments run, one task per (alpha, schedule experiment)
        (:func:`~flexreshape.parallel.shared_map`: the twin, the controller and the schedule
        travel once per worker). Each run's disturbance comes from its own seed, so the
        recordings are the same, bit for bit, with any executor
        (``tests/validation/test_validation_executor.py``).
    on_result : callable(), optional
        Called here after each experiment's result is in (progress reports).

    Returns
    -------
    dict
        alpha -> tuple of ClosedLoopExperiment, one per schedule experiment.

    Raises
    ------
    TypeError, ArgumentError
        Bad schedule, alphas or seed, and the errors of :func:`run_closed_loop`.

    References
    ----------
    Paper §4.2 and Fig. 16 ("the reference signals r ... are the same as the open loop
    identification signals u shown in Fig. 2a").
    """
    a, jobs, inputs = experiment_plan(testbed, controller, schedule, alphas, path=path, seed=seed,
                                      out_dir=out_dir)
    done = shared_map(_experiment_task, jobs, inputs, executor,
                      on_result=None if on_result is None else (lambda i, r: on_result()))
    n = len(schedule.u)
    return {float(al): tuple(done[k * n:(k + 1) * n]) for k, al in enumerate(a)}


def experiment_plan(testbed, controller, schedule, alphas, *, path="exact", seed=0, out_dir=None):
    """The checked arguments of :func:`closed_loop_experiments` as tasks: ``(alphas, jobs,
    inputs)``, each job ``(alpha, j, recording directory or None)`` one run of
    ``_experiment_task(inputs, job)``, in the order alpha by alpha, then schedule experiment."""
    _check_testbed(testbed)
    if not isinstance(schedule, ExcitationSchedule):
        raise TypeError(f"schedule must be an ident ExcitationSchedule, got {type(schedule).__name__}")
    if not np.isclose(schedule.fs_hz, testbed.fs):
        raise ArgumentError(f"schedule is sampled at {schedule.fs_hz} Hz, the twin at {testbed.fs} Hz")
    a = np.asarray(alphas, dtype=float).ravel()
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ArgumentError(f"alphas must be a non-empty sequence of finite numbers, got {alphas!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer, got {type(seed).__name__}")
    jobs = [(float(al), j, None if out_dir is None else str(Path(out_dir) / f"closed_loop_a{al:+.2f}_e{j}"))
            for al in a for j in range(len(schedule.u))]
    inputs = {"testbed": testbed, "controller": controller, "schedule": schedule, "path": path,
              "seed": int(seed)}
    return a, jobs, inputs


def _experiment_task(inputs: dict, job) -> ClosedLoopExperiment:
    """Schedule experiment ``j`` at ``alpha`` (a :func:`closed_loop_experiments` task)."""
    alpha, j, rec_dir = job
    schedule = inputs["schedule"]
    return run_closed_loop(inputs["testbed"], inputs["controller"], schedule.u[j], alpha,
                           path=inputs["path"], phases=schedule.phases, seed=[inputs["seed"], 7, j],
                           out=rec_dir, meta={"experiment": j})
