"""Structured multi-model H-infinity synthesis (paper §3.1, eqs. 23 and 27).

``hinfstruct`` minimises ``max_i ||F_l(P_i, K(alpha_i))||_inf`` over the free entries of a
structured (optionally affine-LPV) state-space controller from several starts, keeping every
closed loop stable, by nonsmooth BFGS, by the minimax QP step over all active (plant, peak)
pieces, or by BFGS followed by minimax (the default). The starts are perturbations of one
initial controller, or kinds that cover the space (``starts.py``: the reduced central controller,
random controllers at the plant's time scales, order continuation). See ``docs/synthesis.md``
for the algorithms and the measured comparison.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import control
import numpy as np

from ..analysis import hinf_norm
from ..parallel import map_tasks
from ..threads import blas_limited
from .certified import LevelSetWorker
from .closed_loop import augment, partition
from .minimax import minimax
from .nonsmooth import OptimResult, bfgs, gradient_sampling
from .objective import AbscissaObjective, MultiModelObjective, PeakPieces
from .poles import PoleRegion, PoleRequirement, pole_report
from .realization import minimal_realization
from .starts import (
    append_state,
    central_controllers,
    distinct_minima,
    project,
    random_controller,
    reductions,
)
from .tunable import AffineLPV, TunableStateSpace, unpack


@dataclass(frozen=True, eq=False)
class LPVStateSpace:
    """Affine LPV controller ``K(alpha) = K0 + alpha K1`` on the state-space matrices (eq. 23).

    Attributes
    ----------
    K0, K1 : control.StateSpace
        Continuous-time terms of equal dimensions.
    """

    K0: control.StateSpace
    K1: control.StateSpace

    def at(self, alpha: float) -> control.StateSpace:
        """The frozen controller ``K(alpha)``."""
        return control.ss(self.K0.A + alpha * self.K1.A, self.K0.B + alpha * self.K1.B,
                          self.K0.C + alpha * self.K1.C, self.K0.D + alpha * self.K1.D)


@dataclass(frozen=True)
class StartRecord:
    """Outcome of one start of the multi-start search.

    Attributes
    ----------
    start : int
        Index of the start (with ``starts=n``: 0 is the given or default initial controller,
        1.. random perturbations of it).
    gamma : float
        ``max_i gamma_i`` of this start's final controller, verified like
        :attr:`StructuredDesign.gammas` (``inf`` if this start found no stabilising controller or
        was dropped). The returned design is the start with the smallest such value.
    iterations, evaluations : int
        BFGS steps and objective calls (stabilisation phase included).
    stabilised : bool
        Whether the start first needed the spectral-abscissa minimisation.
    message : str
        Why the optimiser stopped (or why the start was dropped or skipped), after where the
        start came from for the kinds other than ``"initial"`` and ``"perturbed"``.
    kind : str
        ``"initial"``, ``"perturbed"``, ``"hinfsyn"``, ``"random"`` or ``"continuation"`` (see
        :func:`hinfstruct`'s ``starts``).
    poles : tuple of complex
        Closed-loop poles of the plant attaining ``gamma`` at this start's end point (empty if
        none), for :attr:`StructuredDesign.distinct_minima`.
    elapsed_s : float
        Wall-clock time of this start, its construction included (s).
    """

    start: int
    gamma: float
    iterations: int
    evaluations: int
    stabilised: bool
    message: str
    kind: str = "initial"
    poles: tuple = ()
    elapsed_s: float = float("nan")


@dataclass(frozen=True)
class Progress:
    """What ``callback`` receives: start index, phase (``"stabilise"``, ``"hinf"``,
    ``"sampling"``), iteration within the phase and current objective value."""

    start: int
    phase: str
    iteration: int
    value: float


@dataclass(frozen=True)
class StructuredDesign:
    """Result of :func:`hinfstruct`.

    Attributes
    ----------
    controller : control.StateSpace or LPVStateSpace
        The tuned controller (``u = K y``, positive feedback as ``control.hinfsyn``).
    gamma : float
        ``max(gammas)``: ``max_i ||F_l(P_i, K(alpha_i))||_inf <= gamma * (1 + GAMMA_RTOL)``,
        ``GAMMA_RTOL = 1e-7``.
    gammas : ndarray
        ``||F_l(P_i, K(alpha_i))||_inf`` per plant, recomputed from closed loops that
        ``control.StateSpace.lft`` builds from the returned controller and verified independently
        of the optimiser (:func:`verified_norm`: a dense ``sigma_max`` evaluation around every
        lightly damped closed-loop pole, then a level-set iteration with its own Hamiltonian).
        What is guaranteed, per plant: ``gammas[i]`` is attained,
        ``gammas[i] = sigma_max(T_i(j peaks_rad_s[i]))`` (so it is never above the norm, to the
        accuracy of that evaluation: a few ``u cond(j w I - A_cl)``, ``u = 1.1e-19``, see
        :func:`~flexreshape.analysis.hinf_norm`), and the Hamiltonian (or, near the feedthrough,
        the even pencil) at ``gammas[i] (1 + GAMMA_RTOL)`` has no imaginary-axis eigenvalue with a
        larger ``sigma_max`` in its level-set interval, nor a near-axis one at whose frequency
        ``sigma_max`` is larger, so ``||T_i||_inf <= gammas[i] (1 + GAMMA_RTOL)`` (up to rounding in
        double-precision eigenvalues). ``tests/falsify/test_hinfstruct_gamma.py`` checks this
        against a dense sweep with local maximisation. The value the optimiser saw (SLICOT
        ``AB13DD``) is not reported: it can lie below the norm.
    peaks_rad_s : ndarray
        Peak frequency per plant, rad/s (``inf``: the feedthrough).
    spectral_abscissas : ndarray
        ``max Re`` of the poles of each recomputed closed loop, rad/s (all negative).
    theta : ndarray
        Optimal parameter vector of ``tunable``.
    tunable : TunableStateSpace or AffineLPV
        The parameterisation.
    alphas : ndarray or None
        Scheduling value per plant.
    starts : tuple of StartRecord
    elapsed_s : float
        Wall-clock time of the search.
    distinct_minima : int
        Number of distinct end points among the starts: end points whose gammas differ by more
        than 0.1 % or whose closed-loop poles (of the plant attaining the max) differ by more than
        1 % of their modulus (:func:`~flexreshape.synthesis.starts.distinct_minima`).
    poles : tuple of PlantPoles
        The pole-region requirement at the returned controller, one entry per covered plant
        (:func:`~flexreshape.synthesis.poles.pole_report`: the covered poles recomputed by
        ``control.feedback``, their largest normalised value, the fixed poles in the band); empty
        without a requirement.
    """

    controller: control.StateSpace | LPVStateSpace
    gamma: float
    gammas: np.ndarray
    peaks_rad_s: np.ndarray
    spectral_abscissas: np.ndarray
    theta: np.ndarray
    tunable: TunableStateSpace | AffineLPV
    alphas: np.ndarray | None
    starts: tuple
    elapsed_s: float
    distinct_minima: int = 1
    poles: tuple = ()

    @property
    def pole_value(self) -> float:
        """Largest normalised value of the pole-region requirement over the covered plants
        (``<= 1``: every covered pole in its region; ``-inf`` without a requirement)."""
        return max((p.value for p in self.poles), default=-np.inf)


def _check_plants(plants, nmeas, ncon):
    if isinstance(plants, control.StateSpace):
        plants = [plants]
    if not isinstance(plants, Sequence) or len(plants) == 0:
        raise TypeError(
            f"hinfstruct: plants must be a control.StateSpace or a non-empty sequence of them, "
            f"got {type(plants).__name__}"
        )
    for name, val in (("nmeas", nmeas), ("ncon", ncon)):
        if not isinstance(val, int | np.integer) or val < 1:
            raise ValueError(f"hinfstruct: {name} must be an integer >= 1, got {val!r}")
    for i, P in enumerate(plants):
        if not isinstance(P, control.StateSpace):
            raise TypeError(
                f"hinfstruct: plants[{i}] must be a control.StateSpace, got {type(P).__name__}"
            )
        if not control.isctime(P):
            raise ValueError(f"hinfstruct: plants[{i}] must be continuous-time, got dt={P.dt}")
        for M, nm in ((P.A, "A"), (P.B, "B"), (P.C, "C"), (P.D, "D")):
            if not np.all(np.isfinite(M)):
                raise ValueError(f"hinfstruct: plants[{i}].{nm} has non-finite entries (NaN/Inf)")
        if nmeas >= P.noutputs or ncon >= P.ninputs:
            raise ValueError(
                f"hinfstruct: plants[{i}] has {P.noutputs} outputs and {P.ninputs} inputs; the "
                f"partition needs nmeas < outputs and ncon < inputs (at least one performance "
                f"channel), got nmeas={nmeas}, ncon={ncon}"
            )
        if (P.ninputs, P.noutputs) != (plants[0].ninputs, plants[0].noutputs):
            raise ValueError(
                f"hinfstruct: every plant must have the same inputs/outputs; plants[0] is "
                f"{plants[0].noutputs}x{plants[0].ninputs}, plants[{i}] is "
                f"{P.noutputs}x{P.ninputs}"
            )
        D22 = partition(P, nmeas, ncon)[-1]
        if np.any(D22 != 0.0):
            raise ValueError(
                f"hinfstruct: plants[{i}] has D22 != 0 (max |D22| = {np.max(np.abs(D22)):.3g}); "
                f"the closed loop is affine in the controller only for D22 = 0: make the "
                f"measurement strictly proper in u (or absorb D22 into the controller)"
            )
    return list(plants)


def _build_tunable(order, nmeas, ncon, structure, lpv):
    if isinstance(structure, TunableStateSpace | AffineLPV):
        tun = structure
        if lpv is not None and isinstance(tun, TunableStateSpace):
            raise ValueError("hinfstruct: lpv is given but structure is a TunableStateSpace; "
                             "pass an AffineLPV (or a dict of patterns)")
        if lpv is None and isinstance(tun, AffineLPV):
            raise ValueError("hinfstruct: structure is an AffineLPV but lpv (the alphas) is None")
    else:
        if not isinstance(order, int | np.integer) or order < 0:
            raise ValueError(f"hinfstruct: order must be an integer >= 0, got {order!r}")
        patterns = {} if structure is None else dict(structure)
        unknown = set(patterns) - {"A", "B", "C", "D"}
        if unknown:
            raise ValueError(
                f"hinfstruct: structure keys must be among 'A', 'B', 'C', 'D', got {sorted(unknown)}"
            )
        cls = TunableStateSpace if lpv is None else AffineLPV
        tun = cls.make(int(order), nmeas, ncon, **patterns)
    if tun.order != order or (tun.n_inputs, tun.n_outputs) != (nmeas, ncon):
        raise ValueError(
            f"hinfstruct: structure has order {tun.order}, {tun.n_inputs} inputs, "
            f"{tun.n_outputs} outputs; expected order {order}, nmeas={nmeas}, ncon={ncon}"
        )
    if tun.n_params == 0:
        raise ValueError("hinfstruct: structure has no free parameter")
    return tun


def _default_theta(tun, rng, scale):
    """The open loop: A_K = -I on the free diagonal, random free B_K, C_K = D_K = 0 (or fixed).

    The controller states are stable and decoupled and the controller has no output, so the closed
    loop is the open loop (stable plants need no stabilisation). B_K must not be zero: the closed
    loop is bilinear in (B_K, C_K), and at B_K = C_K = 0 the gradient with respect to both
    vanishes, so a descent method would never switch the dynamics on. With B_K != 0 the gradient
    with respect to C_K is not zero.
    """
    def one(t):
        K = np.array(t.fixed)
        n = t.order
        d = np.arange(n)
        K[d, d] = np.where(t.free[d, d], -1.0, K[d, d])
        inputs = np.zeros(K.shape, dtype=bool)
        inputs[:n, n:] = True
        inputs &= t.free
        K[inputs] = scale * rng.standard_normal(int(inputs.sum()))
        return K[t.free]
    if isinstance(tun, AffineLPV):
        return np.concatenate([one(tun.K0), np.zeros(tun.K1.n_params)])
    return one(tun)


def _random_start(stab, theta0, scale, rng, margin, halvings: int = 8):
    """``theta0`` plus a random perturbation, shortened by halves until every loop is stable.

    A full-size perturbation of every controller entry destabilises most plants of a lightly
    damped problem, and the spectral-abscissa phase then pushes the controller poles to tens of
    kHz, where the controller is a static gain with no gradient left for its dynamics (measured on
    the paper-size benchmark: all seven random starts ended at 64 where the first reached 22.7;
    docs/synthesis.md). Shortening the random direction keeps the start random and, from a
    stabilising ``theta0``, stabilising; if no length stabilises, the full perturbation is used
    (and stabilised first, as before).
    """
    delta = scale * rng.standard_normal(theta0.size)
    a0 = stab(theta0)[0]
    if not a0 < -margin:
        return theta0 + delta
    for j in range(halvings + 1):
        theta = theta0 + 0.5 ** j * delta
        if stab(theta)[0] < -margin:
            return theta
    return theta0 + delta


def _initial_theta_raw(tun, initial):
    if isinstance(tun, AffineLPV):
        if isinstance(initial, LPVStateSpace):
            return tun.theta_from(initial.K0, initial.K1)
        if isinstance(initial, tuple) and len(initial) == 2:
            return tun.theta_from(*initial)
        if isinstance(initial, control.StateSpace):
            return tun.theta_from(initial)
    elif isinstance(initial, control.StateSpace | tuple):
        return tun.theta_from(initial)
    theta = np.asarray(initial, dtype=float).ravel()
    if theta.size != tun.n_params or not np.all(np.isfinite(theta)):
        raise ValueError(
            f"hinfstruct: initial must be a controller or a finite parameter vector of length "
            f"{tun.n_params}, got size {theta.size}"
        )
    return theta


def _initial_theta(tun, initial):
    try:
        return _initial_theta_raw(tun, initial)
    except (ValueError, TypeError) as exc:
        raise type(exc)(f"hinfstruct: initial does not fit the controller structure: {exc}") from exc


class _Scaled:
    """``theta = scale * x``: the optimiser works on ``x``, whose A_K/B_K entries are in units of
    the plant's characteristic frequency (a diagonal preconditioner, so that one BFGS step size
    suits a controller pole at 1 rad/s and one at 1000 rad/s alike)."""

    def __init__(self, fun, scale):
        self.fun, self.scale = fun, scale

    def __call__(self, x, bound=np.inf):
        f, g = self.fun(self.scale * x, bound)
        return f, None if g is None else self.scale * g

    def bundle(self, x):
        return self.scale[:, None] * self.fun.bundle(self.scale * x)


def _characteristic_frequency(plants) -> float:
    """Median modulus of the nonzero open-loop poles of the first plant (rad/s), 1 if none."""
    lam = np.abs(np.linalg.eigvals(plants[0].A)) if plants[0].nstates else np.array([])
    lam = lam[lam > 1e-12 * max(1.0, float(lam.max(initial=0.0)))]
    return float(np.median(lam)) if lam.size else 1.0


# Relative accuracy of the verified norms: every reported gamma_i satisfies
# gamma_i <= ||T_i||_inf <= gamma_i * (1 + GAMMA_RTOL) (see StructuredDesign.gammas).
_VERIFY_TOL = 5e-8
GAMMA_RTOL = 2.0 * _VERIFY_TOL
# Offsets, in half-power bandwidths |Re p|, from the damped frequency of a lightly damped pole p at
# which sigma_max is evaluated before the level-set iteration of the verification.
_POLE_OFFSETS = np.array([-8.0, -4.0, -2.0, -1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0])
_LIGHT_DAMPING = 0.5


def dense_frequencies(A: np.ndarray, per_decade: int = 10, max_log: int = 400) -> np.ndarray:
    """Frequencies (rad/s) around every lightly damped pole of ``A`` and a log grid over its poles.

    Around each pole ``p`` with damping ratio below 0.5: ``Im p + k |Re p|`` for
    ``k`` in ``_POLE_OFFSETS`` (the peak of a lightly damped mode is within a bandwidth of its damped
    frequency); plus ``per_decade`` points per decade from a tenth of the slowest to ten times the
    fastest pole (at most ``max_log``).
    """
    if A.shape[0] == 0:
        return np.zeros(0)
    lam = np.linalg.eigvals(A)
    mag = np.abs(lam)
    pts = []
    light = (lam.imag > 0) & (-lam.real < _LIGHT_DAMPING * mag)
    for q in lam[light]:
        pts.append(q.imag + _POLE_OFFSETS * (-q.real))
    nz = mag[mag > 0]
    if nz.size:
        lo, hi = np.log10(nz.min() / 10.0), np.log10(nz.max() * 10.0)
        pts.append(np.logspace(lo, hi, int(min(max_log, max(2, per_decade * (hi - lo))))))
    w = np.concatenate(pts) if pts else np.zeros(0)
    return np.unique(w[w >= 0.0])


def verified_norm(sys: control.StateSpace, frequencies=()) -> tuple[float, float]:
    """H-infinity norm of a stable closed loop, verified independently of the optimiser's ``AB13DD``.

    ``sigma_max`` is evaluated on the dense set :func:`dense_frequencies` (every lightly damped pole
    and a log grid) and at ``frequencies`` (e.g. where the optimiser saw the peak); from the best of
    those the level-set iteration of :func:`~flexreshape.analysis.hinf_norm` (its own Hamiltonian or
    even pencil, not SLICOT's) raises the value until the test at ``gamma (1 + GAMMA_RTOL)`` finds
    no imaginary-axis eigenvalue whose level-set interval holds a larger ``sigma_max`` (nor a
    near-axis one at whose frequency it is larger). Returns ``(gamma, peak_rad_s)`` with
    ``gamma = sigma_max(T(j peak))`` attained (refined in extended precision) and
    ``||T||_inf <= gamma (1 + GAMMA_RTOL)`` certified by that test (double-precision eigenvalues,
    counted as imaginary within 1e-6 relative of the axis).

    ``AB13DD`` (SLICOT's Bruinsma–Steinbuch code, which the optimiser uses) is not a valid check:
    at tight tolerances it returns values below the norm (COMPleib DIS5 at order 0: 1002.51, the
    value of the feedthrough, for a closed loop of norm 1035.53; ``tests/synthesis``).
    """
    if sys.nstates == 0:
        return float(np.linalg.norm(sys.D, 2)), 0.0
    w = np.concatenate([dense_frequencies(sys.A), np.ravel(np.asarray(frequencies, dtype=float))])
    g, f = hinf_norm(sys, tol=_VERIFY_TOL, frequencies=w[np.isfinite(w)])
    return float(g), float(f)


def closed_loop(P: control.StateSpace, K: control.StateSpace, nmeas: int, ncon: int):
    """``F_l(P, K)`` with ``u = K y`` (as ``control.hinfsyn``), built by ``StateSpace.lft``.

    ``StateSpace.lft`` refuses controllers with very large gains (its well-posedness test is not
    scale-invariant) although ``D22 = 0`` makes every loop well posed; the textbook block formula
    for ``D22 = 0`` is used then.
    """
    try:
        return P.lft(K, nu=ncon, ny=nmeas)
    except ValueError:
        A, B1, B2, C1, C2, D11, D12, D21, _ = partition(P, nmeas, ncon)
        AK, BK, CK, DK = K.A, K.B, K.C, K.D
        return control.ss(np.block([[A + B2 @ DK @ C2, B2 @ CK], [BK @ C2, AK]]),
                          np.vstack([B1 + B2 @ DK @ D21, BK @ D21]),
                          np.hstack([C1 + D12 @ DK @ C2, D12 @ CK]), D11 + D12 @ DK @ D21)


def hinfstruct(plants, nmeas: int, ncon: int, order: int = 0, *, structure=None, lpv=None,
               starts=4, seed=None, initial=None, init_scale: float = 1.0,
               tol: float = 1e-7, max_iter: int = 300, ftol: float = 1e-6,
               sampling: bool = False, stability_margin: float = 1e-7,
               frequency_scale: float | None = None, method: str = "hybrid",
               minimal: bool = False, warm_start: bool = False, workers: int = 1,
               poles=None, executor=None, verbose: bool = False,
               callback: Callable | None = None) -> StructuredDesign:
    """Structured (and affine LPV) multi-model H-infinity synthesis by nonsmooth optimisation.

    Minimises ``max_i ||F_l(P_i, K(alpha_i))||_inf`` over the free controller entries (paper
    eq. 27 with the uncertainty replaced by samples and ``alpha`` by a grid), keeping every closed
    loop stable.

    Parameters
    ----------
    plants : control.StateSpace or sequence of them
        Continuous-time generalized plants of equal input/output sizes, partitioned as in
        ``control.hinfsyn``: the last ``nmeas`` outputs are measurements, the last ``ncon`` inputs
        controls; ``D22`` must be zero. State dimensions may differ.
    nmeas, ncon : int
        Numbers of measurements (controller inputs) and controls (controller outputs).
    order : int
        Controller order (0: static output feedback).
    structure : dict, TunableStateSpace or AffineLPV, optional
        Free-entry patterns ``{"A": "tridiagonal", "D": "zero", ...}`` (see
        :func:`~flexreshape.synthesis.tunable.pattern_mask`; default all free), or a ready
        parameterisation (then its order must equal ``order``).
    lpv : sequence of float, optional
        The scheduling value ``alpha_i`` of each plant; then the controller is
        ``K(alpha) = K0 + alpha K1`` (eq. 23) with the same patterns for both terms and the plants
        are the frozen ``P(alpha_i)`` (e.g. 5 alphas x 10 uncertainty samples = 50 plants).
    starts : int, str, sequence of str or dict
        An integer ``n``: the initial controller and ``n - 1`` random perturbations of it (each
        shortened by halves, up to 8 times, until it stabilises every plant), i.e. the kinds
        ``["initial"] + ["perturbed"] * (n - 1)``. A sequence of kinds (one start each) or a dict
        ``{kind: count}`` (in the order ``hinfsyn, continuation, initial, random, perturbed``);
        ``"cover"`` is ``("hinfsyn", "initial", "random", "random", "random", "random")``.
        Kinds (``starts.py``):

        - ``"initial"``: ``initial``, or the default open loop below.
        - ``"perturbed"``: ``initial`` plus a random perturbation (as with an integer).
        - ``"hinfsyn"``: the full-order central controller (``control.hinfsyn``, SLICOT
          ``SB10AD``) of each of up to 4 plants, reduced to ``order`` by balanced truncation and
          by DC-matching singular perturbation, in real modal form when ``A_K`` has a pattern,
          projected onto the free entries (``K1 = 0``); of these candidates the one with the
          smallest objective (the second-best for a second ``"hinfsyn"`` entry, ...). Skipped,
          with the reason in its record, when ``SB10AD`` fails on every plant tried (it needs
          ``D12``, ``D21`` of full rank and no ``P12``, ``P21`` zeros on the imaginary axis).
        - ``"random"``: a random controller at the plant's time scales (poles log-uniform over
          its pole moduli, loop gain ``10**U(-1.5, 0.5)``), its output halved until stable.
        - ``"continuation"``: designs of orders ``0, 1, ..., order - 1`` (order 0 from an
          ``"hinfsyn"`` and an ``"initial"`` start, each next order from the last by one fast,
          weakly coupled appended state, ``max_iter`` each); its start is the order
          ``order - 1`` design with one more such state. Needs ``structure`` given as
          ``None`` or a dict and ``order >= 1`` (else skipped).
    seed : int or numpy.random.Generator, optional
        Seeds the random starts (and gradient sampling).
    initial : StateSpace, (K0, K1), LPVStateSpace or ndarray, optional
        Initial controller, which must stabilise every plant. Default: the open loop, i.e.
        ``A_K = -w0 I`` (free diagonal entries), ``B_K`` random (standard deviation
        ``init_scale * w0``), ``C_K = 0``, ``D_K = 0`` (or the fixed values); when that does not
        stabilise, the spectral abscissa is minimised first.
    init_scale : float
        Standard deviation of the random perturbations of the parameters.
    tol : float
        Relative accuracy of each H-infinity norm inside the optimisation.
    max_iter : int
        Iterations (accepted steps) per start, and per stabilisation.
    ftol : float
        Relative decrease over 10 iterations below which the optimiser stops.
    sampling : bool
        Polish the best start by gradient sampling (``n+1`` gradients per step; costly).
    stability_margin : float
        Closed loops must have spectral abscissa below ``-stability_margin`` (rad/s).
    frequency_scale : float, optional
        Characteristic frequency ``w0`` (rad/s) of the problem; the optimiser works on ``A_K / w0``
        and ``B_K / w0`` (so the default start has controller poles at ``-w0``). Default: the
        median modulus of the first plant's nonzero poles.
    method : {"hybrid", "minimax", "bfgs"}
        ``"minimax"``: at every iterate a QP over all active (plant, peak frequency) pieces with
        a damped-BFGS Hessian and proximity control (``minimax.py``; Apkarian & Noll 2006, §4);
        ``"bfgs"``: nonsmooth BFGS with the Lewis–Overton line search on the max (HIFOO's method;
        ``nonsmooth.py``); ``"hybrid"`` (default): BFGS, and when it stops before ``max_iter``
        (a kink, stationarity, or relative decrease below 1e-4 over 10 steps) minimax for the
        remaining iterations (at least 20). The stabilisation phase always uses BFGS on the
        spectral abscissa.
    minimal : bool
        (Default off, see below.) Optimise on a numerically minimal realisation of each plant
        (:func:`~flexreshape.synthesis.realization.minimal_realization`: states whose Hankel
        singular values are at the rounding level are removed; model-matching interconnections
        carry many). The closed-loop transfer functions are the same to working precision and
        every cost of the optimiser falls with the cube of the closed-loop order; the returned
        gammas are always recomputed on the plants as given.
    warm_start : bool
        Evaluate the objective of the BFGS phase from the last peak frequencies: the max is
        certified by the level-set iteration started at the best lower bound over all plants,
        the other plants by one Hamiltonian test each
        (:func:`~flexreshape.synthesis.certified.certified_max`; ``AB13DD`` where a test is
        ambiguous). ``False``: one ``AB13DD`` call per plant.
        Both options change only rounding-level details of the objective, yet a nonsmooth BFGS
        trajectory depends on them (a start perturbed by ``1e-12`` ends about 1 % apart after 300
        iterations), so they are off by default to keep existing results reproducible; together
        they make each iteration 3-5x cheaper on the design problem (``docs/synthesis.md``).
    workers : int
        With ``warm_start``, 2 (or more) runs part of the level-set tests of every evaluation in
        a second, forked process (:class:`~flexreshape.synthesis.certified.LevelSetWorker`);
        the result is the same, bit for bit, as with 1 (default: all in this process).
    poles : PoleRegion or sequence of (PoleRegion or None), optional
        A pole-region requirement (``systune``'s ``TuningGoal.Poles``; ``poles.py``): one region
        for every plant, or one region (None: none) per plant. Its normalised value (``<= 1``
        when every covered pole of a plant lies in that plant's region) joins the minimised
        maximum, and the best start is the one with the smallest ``max(gamma, pole value)``.
        Covered are the poles of the loop of ``K`` with a minimal realisation of each plant's
        ``P22`` whose natural frequency lies in the region's band; the modes of ``P`` that are
        uncontrollable from ``u`` or unobservable from ``y`` are fixed poles, reported in
        :attr:`StructuredDesign.poles`.
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the starts run (:func:`~flexreshape.parallel.map_tasks`; e.g.
        :func:`~flexreshape.parallel.local_pool`). Every start is built here, in order (so the
        random draws are those of a serial run), and then runs as an independent task with a
        fresh objective: the design is the same, bit for bit, with any executor
        (``tests/synthesis/test_hinfstruct_executor.py``). None, or a single start: here, one
        after the other, with ``workers``' level-set worker; in an executor's tasks the level-set
        tests run in the task's process and ``callback`` is not called (the iterations run
        elsewhere).
    verbose : bool
        Print progress (one line per 20 iterations, from the process that runs the start, and
        one here per start).
    callback : callable, optional
        ``callback(Progress)`` after every accepted iteration (of the starts run here).

    Returns
    -------
    StructuredDesign
        Every gamma is recomputed from the closed loops of the returned controller and verified
        independently of the optimiser: ``||F_l(P_i, K)||_inf <= gammas[i] (1 + 1e-7)`` for
        every plant (see :attr:`StructuredDesign.gammas` for exactly what is certified). The
        design returned is the start with the smallest verified gamma. A start whose closed
        loops are not finite, or whose objective stays infinite after stabilisation, is dropped
        (recorded in ``starts``), never fatal.

    Raises
    ------
    TypeError
        Plants that are not ``control.StateSpace``.
    ValueError
        Partitions that do not fit, non-finite or discrete-time plants, ``D22 != 0``, structure or
        ``lpv`` of the wrong size, an initial controller that does not stabilise every plant.
    RuntimeError
        If no start finds a stabilising controller (the message lists why each start failed).

    References
    ----------
    P. Apkarian and D. Noll, "Nonsmooth H-infinity synthesis", IEEE TAC 51 (2006) 71–86.
    J. V. Burke, D. Henrion, A. S. Lewis and M. L. Overton, "HIFOO - a MATLAB package for
    fixed-order controller design and H-infinity optimization", IFAC ROCOND 2006.
    A. S. Lewis and M. L. Overton, Math. Programming 141 (2013) 135–163.
    P. Apkarian, D. Noll and O. Prot, J. Convex Analysis 16 (2009) 641–666 (proximity control).
    Paper §3.1, eqs. (23), (27).
    """
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise ValueError(f"hinfstruct: workers must be an integer >= 1, got {workers!r}")
    worker = LevelSetWorker() if warm_start and workers > 1 and \
        "fork" in mp.get_all_start_methods() else None
    try:
        with blas_limited():
            return _hinfstruct(plants, nmeas, ncon, order, structure, lpv, starts, seed, initial,
                               init_scale, tol, max_iter, ftol, sampling, stability_margin,
                               frequency_scale, method, minimal, warm_start, verbose, callback,
                               worker, executor, poles)
    finally:
        if worker is not None:
            worker.close()


def _hinfstruct(plants, nmeas, ncon, order, structure, lpv, starts, seed, initial, init_scale, tol,
                max_iter, ftol, sampling, stability_margin, frequency_scale, method, minimal,
                warm_start, verbose, callback, worker, executor, poles=None) -> StructuredDesign:
    """:func:`hinfstruct` once its worker is set up (one BLAS thread: the matrices are small)."""
    t_start = time.perf_counter()
    plants = _check_plants(plants, nmeas, ncon)
    alphas = None
    if lpv is not None:
        alphas = np.asarray(lpv, dtype=float).ravel()
        if alphas.size != len(plants) or not np.all(np.isfinite(alphas)):
            raise ValueError(
                f"hinfstruct: lpv must hold one finite alpha per plant ({len(plants)}), got "
                f"{alphas.size} values"
            )
    if method not in ("hybrid", "minimax", "bfgs"):
        raise ValueError(
            f"hinfstruct: method must be 'hybrid', 'minimax' or 'bfgs', got {method!r}")
    kinds = _start_kinds(starts)
    tun = _build_tunable(order, nmeas, ncon, structure, lpv)
    work = ([minimal_realization(P, stability_margin).plant for P in plants] if minimal
            else plants)
    aug = [augment(P, nmeas, ncon, tun.order) for P in work]
    req = _pole_requirement(poles, plants, nmeas, ncon, tun.order)
    obj_phys = MultiModelObjective(aug, tun, alphas, stability_margin=stability_margin, tol=tol,
                                   warm_start=warm_start, worker=worker, poles=req)
    w0 = _characteristic_frequency(plants) if frequency_scale is None else float(frequency_scale)
    if not (np.isfinite(w0) and w0 > 0):
        raise ValueError(f"hinfstruct: frequency_scale must be a positive number, got {w0!r}")
    scale = np.where(tun.in_state_equation(), w0, 1.0)
    obj = _Scaled(obj_phys, scale)
    stab = _Scaled(AbscissaObjective(obj_phys), scale)
    rng = np.random.default_rng(seed)

    if initial is not None:
        theta0 = _initial_theta(tun, initial)
        ev = obj_phys.evaluate(theta0)
        bad = np.flatnonzero(ev.abscissas >= -stability_margin)
        if bad.size:
            raise ValueError(
                f"hinfstruct: initial controller does not stabilise plants {bad.tolist()} "
                f"(closed-loop spectral abscissa {ev.abscissas[bad[0]]:.4g} rad/s >= "
                f"-{stability_margin:g})"
            )
        theta0 = theta0 / scale
    else:
        theta0 = _default_theta(tun, rng, init_scale)

    options = dict(init_scale=init_scale, tol=tol, max_iter=max_iter, ftol=ftol,
                   stability_margin=stability_margin, frequency_scale=w0, method=method,
                   minimal=minimal, warm_start=warm_start, poles=poles)
    sources = _StartSources(plants, nmeas, ncon, order, structure, lpv, tun, obj, stab, scale,
                            stability_margin, rng, options)
    setup = _Setup(tuple((P.A, P.B, P.C, P.D) for P in plants), tuple(aug), nmeas, ncon, order,
                   structure, None if lpv is None else list(lpv), alphas, tun, scale, theta0,
                   options, verbose, None if req is None else tuple(req.regions))
    # every start is built here, in order (the random draws of all starts come from one generator,
    # as before), and then run as an independent task: a fresh objective, its own theta (and, for
    # the continuation, its own seed), so the executor changes where it runs, not what it finds
    slots, tasks = [], []
    for k, kind in enumerate(kinds):
        t_k = time.perf_counter()
        seed_k = None
        if kind == "initial":
            theta, origin = theta0, ""
        elif kind == "perturbed":
            theta, origin = _random_start(stab, theta0, init_scale, rng, stability_margin), ""
        elif kind == "continuation":
            theta, origin = None, sources.continuation_applies()
            if origin is None:
                seed_k, origin = rng.integers(2**32), ""
        else:
            theta, origin = sources.get(kind)
            if theta is not None:
                origin += "; "
        if theta is None and seed_k is None:
            slots.append(StartRecord(k, np.inf, 0, 0, False, f"skipped: {origin}", kind))
            continue
        slots.append(len(tasks))
        tasks.append(_StartTask(k, kind, theta, origin, seed_k, time.perf_counter() - t_k, setup))

    def said(_, out):
        if verbose:
            r = out[0]
            done = f"gamma {r.gamma:.6g} after {r.iterations} iterations" if np.isfinite(r.gamma) \
                else "no stabilising controller"
            print(f"hinfstruct: start {r.start} ({r.kind}): {done} ({r.message})", flush=True)

    if executor is None or len(tasks) <= 1:
        # here: the progress callback and the level-set worker (a single start always runs here)
        outs = map_tasks(functools.partial(_run_start, worker=worker, callback=callback), tasks,
                         None, on_result=said)
    else:
        outs = map_tasks(_run_start, tasks, executor, on_result=said)
    records, best = [], (np.inf, None, None)
    for slot in slots:
        if isinstance(slot, StartRecord):
            records.append(slot)
            continue
        rec, x, checked, score = outs[slot]
        records.append(rec)
        if x is not None and (score < best[0] or best[1] is None):
            best = (score, x, checked)
    if best[1] is None:
        raise RuntimeError(
            f"hinfstruct: none of the {len(kinds)} starts found a controller that stabilises every "
            f"plant ({'; '.join(f'start {r.start}: {r.message}' for r in records)}); try more "
            f"starts, another init_scale or a stabilising initial controller"
        )
    best = (best[0], best[1], (_controller(tun, scale * best[1], alphas), *best[2]))
    _, x, verified = best
    if sampling:
        res = gradient_sampling(obj, x, rng=rng, callback=_reporter(-1, "sampling", callback, verbose))
        if np.isfinite(res.f):
            polished = _verify(plants, nmeas, ncon, tun, scale * res.x, alphas)
            if max(np.max(polished[1]), _pole_score(req, polished[0], alphas, len(plants))) < best[0]:
                x, verified = res.x, polished
    controller, gammas, peaks, absc, _ = verified
    minima = distinct_minima([r.gamma for r in records], [r.poles for r in records])
    regions = () if req is None else pole_report(req, _frozen(controller, alphas, len(plants)))
    return StructuredDesign(controller, float(np.max(gammas)), gammas, peaks, absc, scale * x,
                            tun, alphas, tuple(records), time.perf_counter() - t_start, minima,
                            regions)


def _pole_requirement(poles, plants, nmeas, ncon, order):
    """The :class:`PoleRequirement` of ``hinfstruct``'s ``poles`` (None: no requirement)."""
    if poles is None:
        return None
    regions = [poles] * len(plants) if isinstance(poles, PoleRegion) else list(poles)
    if len(regions) != len(plants) or not all(r is None or isinstance(r, PoleRegion)
                                              for r in regions):
        raise ValueError(f"hinfstruct: poles must be a PoleRegion or one PoleRegion or None per "
                         f"plant ({len(plants)}), got {poles!r}")
    if not any(r is not None for r in regions):
        return None
    return PoleRequirement(plants, regions, nmeas, ncon, order)


def _frozen(controller, alphas, n):
    """The frozen controller of each of ``n`` plants."""
    if isinstance(controller, LPVStateSpace):
        return [controller.at(a) for a in alphas]
    return [controller] * n


def _pole_score(req, controller, alphas, n) -> float:
    """Largest pole-region value of ``controller`` (``-inf`` without a requirement)."""
    if req is None:
        return -np.inf
    return max((p.value for p in pole_report(req, _frozen(controller, alphas, n))), default=-np.inf)


@dataclass(frozen=True, eq=False)
class _Setup:
    """What every start's task needs, picklable (python-control's ``StateSpace`` is not: the
    plants travel as their ``(A, B, C, D)`` arrays and are rebuilt in the task)."""

    plants: tuple
    aug: tuple
    nmeas: int
    ncon: int
    order: int
    structure: object
    lpv: list | None
    alphas: np.ndarray | None
    tun: object
    scale: np.ndarray
    theta0: np.ndarray
    options: dict
    verbose: bool
    regions: tuple | None = None  # the pole regions per plant (the requirement is rebuilt in the task)

    def statespaces(self) -> list:
        return [control.ss(*abcd) for abcd in self.plants]

    def requirement(self, plants):
        """The pole-region requirement on ``plants`` (``self.statespaces()``), or None."""
        if self.regions is None:
            return None
        return PoleRequirement(plants, list(self.regions), self.nmeas, self.ncon, self.tun.order)


@dataclass(frozen=True, eq=False)
class _StartTask:
    """One start: its index and kind, its (scaled) parameter vector, where it came from, the seed
    of an order continuation (which builds its start in the task), and the time its construction
    took here (s)."""

    k: int
    kind: str
    theta: np.ndarray | None
    origin: str
    seed: object
    built_s: float
    setup: _Setup


def _reporter(start, phase, callback, verbose):
    def cb(it, x, f):
        if callback is not None:
            callback(Progress(start, phase, it, float(f)))
        if verbose and it % 20 == 0:
            print(f"hinfstruct: start {start} {phase} iter {it}: {f:.6g}", flush=True)
    return cb


def _run_start(task: _StartTask, worker=None, callback=None):
    """One start from its task: stabilise if needed, optimise, verify (a :func:`map_tasks` task).

    Returns ``(StartRecord, x, (gammas, peaks, abscissas, poles), score)``, ``x`` (scaled
    parameters) and the verification None for a start that was skipped or dropped; ``score`` is
    ``max(gamma, pole-region value)``, by which the best start is chosen. A pure function of the
    task: the objective is built afresh (no peak frequencies carried over from another start).
    """
    with blas_limited():
        return _one_start(task, worker, callback)


def _one_start(task, worker, callback):
    t_k = time.perf_counter() - task.built_s
    st, k, kind = task.setup, task.k, task.kind
    opt = st.options
    margin, max_iter = opt["stability_margin"], opt["max_iter"]
    plants = st.statespaces()
    req = st.requirement(plants)
    obj_phys = MultiModelObjective(list(st.aug), st.tun, st.alphas, stability_margin=margin,
                                   tol=opt["tol"], warm_start=opt["warm_start"], worker=worker,
                                   poles=req)
    obj = _Scaled(obj_phys, st.scale)
    stab = _Scaled(AbscissaObjective(obj_phys), st.scale)
    theta, origin = task.theta, task.origin
    if kind == "continuation":
        theta, origin = _continuation_start(st, task.seed)
        if theta is None:
            return StartRecord(k, np.inf, 0, 0, False, f"skipped: {origin}", kind), None, None, np.inf
        origin += "; "
    iters = evals = 0
    theta, a0 = _finite_start(stab, st.theta0, theta)
    if theta is None:
        # e.g. a random perturbation whose closed loops overflow: dropped, never fatal
        return StartRecord(k, np.inf, 0, 1, False, f"{origin}dropped: the closed loops are not "
                           f"finite at this start", kind), None, None, np.inf
    stabilised = bool(a0 >= -margin)
    f0 = np.inf if stabilised else obj(theta)[0]
    if not np.isfinite(f0):
        # unstable, or stable by the abscissa yet with an infinite objective (a norm routine
        # that sees a pole on the axis): stabilise with a margin, then try again
        stabilised = True
        res = bfgs(stab, theta, max_iter=max_iter, ftol=0.0, gtol=0.0, target=-10.0 * margin - 1e-4,
                   callback=_reporter(k, "stabilise", callback, st.verbose))
        iters, evals = res.iterations, res.evaluations
        theta = res.x
        f0 = obj(theta)[0] if res.f < -margin else np.inf
        evals += 1
        if not np.isfinite(f0):
            why = (f"not stabilised (abscissa {res.f:.3g})" if res.f >= -margin
                   else "dropped: the objective is infinite at the stabilised start")
            return StartRecord(k, np.inf, iters, evals, True, origin + why, kind), None, None, np.inf
    res = _optimise(opt["method"], obj, obj_phys, st.scale, theta, max_iter, opt["ftol"],
                    _reporter(k, "hinf", callback, st.verbose))
    # the start's gamma as the returned design's: verified on its own closed loops, and the
    # best start chosen by that verified value (and the pole region's), not by the optimiser's own
    verified = _verify(plants, st.nmeas, st.ncon, st.tun, st.scale * res.x, st.alphas)
    gamma_k = float(np.max(verified[1]))
    score = max(gamma_k, _pole_score(req, verified[0], st.alphas, len(plants)))
    rec = StartRecord(k, gamma_k, iters + res.iterations, evals + res.evaluations, stabilised,
                      origin + res.message, kind, verified[4], time.perf_counter() - t_k)
    return rec, res.x, verified[1:], score


def _finite_start(stab, theta0, theta, halvings: int = 30):
    """``(theta, abscissa)`` with a finite spectral abscissa: ``theta`` itself, or ``theta`` moved
    back towards ``theta0`` by halves (a random start whose closed loops overflow); ``(None, inf)``
    if no such point is found."""
    a = stab(theta)[0]
    if np.isfinite(a):
        return theta, a
    delta = theta - theta0
    for j in range(1, halvings + 1):
        t = theta0 + 0.5 ** j * delta
        a = stab(t)[0]
        if np.isfinite(a):
            return t, a
    return None, np.inf


def _optimise(method, obj, obj_phys, scale, theta, max_iter, ftol, callback):
    """One start's H-infinity phase: BFGS, the minimax QP step, or BFGS then minimax.

    The hybrid lets BFGS run while it makes progress (it is cheap per step, and on problems whose
    norms are dominated by poles near the stability boundary it was measured to travel faster than
    the minimax step) and hands over to the minimax step when BFGS stops before ``max_iter`` (a
    kink where its line search fails, its stationarity test, or a relative decrease below
    ``_HANDOVER_FTOL`` over 10 steps): there the QP over all active (plant, peak) pieces keeps
    decreasing the max. The minimax phase gets the remaining iterations, at least
    ``_MINIMAX_MIN_ITER``.
    """
    if method == "bfgs":
        return bfgs(obj, theta, max_iter=max_iter, ftol=ftol, bundle=obj.bundle,
                    callback=callback)
    if method == "minimax":
        return minimax(PeakPieces(obj_phys, scale), theta, max_iter=max_iter, ftol=ftol,
                       callback=callback)
    first = bfgs(obj, theta, max_iter=max_iter, ftol=max(ftol, _HANDOVER_FTOL), bundle=None,
                 callback=callback)
    if first.iterations >= max_iter:
        return first
    offset = first.iterations

    def shifted(it, x, f):
        callback(it + offset, x, f)

    second = minimax(PeakPieces(obj_phys, scale), first.x,
                     max_iter=max(max_iter - offset, _MINIMAX_MIN_ITER), ftol=ftol,
                     callback=shifted)
    return OptimResult(second.x, second.f, second.g, offset + second.iterations,
                       first.evaluations + second.evaluations,
                       f"BFGS: {first.message}; minimax: {second.message}")


# the hybrid method: relative decrease over 10 BFGS steps below which minimax takes over, and the
# fewest minimax iterations it then gets
_HANDOVER_FTOL = 1e-4
_MINIMAX_MIN_ITER = 20


def _verify(plants, nmeas, ncon, tun, theta, alphas):
    """Controller for ``theta`` and, per plant, the norm, peak and spectral abscissa of the closed
    loop that ``StateSpace.lft`` builds with it (independent of the optimiser's algebra), the norm
    by :func:`verified_norm` (independent of the optimiser's ``AB13DD``)."""
    controller = _controller(tun, theta, alphas)
    Ks = [controller.at(a) for a in alphas] if isinstance(tun, AffineLPV) \
        else [controller] * len(plants)
    gammas, peaks, absc, all_poles = [], [], [], []
    for P, K in zip(plants, Ks, strict=True):
        cl = closed_loop(P, K, nmeas, ncon)
        poles = np.linalg.eigvals(cl.A) if cl.nstates else np.zeros(0, dtype=complex)
        absc.append(float(np.max(poles.real, initial=-np.inf)))
        g, f = verified_norm(cl) if absc[-1] < 0 else (np.inf, np.nan)
        gammas.append(g)
        peaks.append(f)
        all_poles.append(tuple(complex(p) for p in poles))
    worst = all_poles[int(np.argmax(gammas))]
    return controller, np.array(gammas), np.array(peaks), np.array(absc), worst


def _controller(tun, theta, alphas):
    """The controller (``StateSpace`` or ``LPVStateSpace``) of the parameter vector ``theta``."""
    if isinstance(tun, AffineLPV):
        t0, t1 = tun.split(theta)
        return LPVStateSpace(unpack(tun.K0.matrix(t0), tun.order),
                             unpack(tun.K1.matrix(t1), tun.order))
    return tun.statespace(theta)


_KINDS = ("hinfsyn", "continuation", "initial", "random", "perturbed")
COVER = ("hinfsyn", "initial", "random", "random", "random", "random")


def _start_kinds(starts) -> list[str]:
    """The kind of each start from ``hinfstruct``'s ``starts`` argument."""
    if isinstance(starts, int | np.integer) and not isinstance(starts, bool):
        if starts < 1:
            raise ValueError(f"hinfstruct: starts must be an integer >= 1, got {starts!r}")
        return ["initial"] + ["perturbed"] * (int(starts) - 1)
    if isinstance(starts, str):
        if starts == "cover":
            return list(COVER)
        starts = [starts]
    if isinstance(starts, dict):
        bad = [k for k, v in starts.items() if k not in _KINDS
               or not isinstance(v, int | np.integer) or v < 0]
        if bad:
            raise ValueError(f"hinfstruct: starts dict must map kinds {_KINDS} to counts >= 0, "
                             f"got {starts!r}")
        starts = [k for k in _KINDS for _ in range(int(starts.get(k, 0)))]
    kinds = list(starts) if isinstance(starts, Sequence) else None
    if not kinds or any(k not in _KINDS for k in kinds):
        raise ValueError(
            f"hinfstruct: starts must be an integer >= 1, 'cover', or a non-empty sequence or "
            f"dict of the kinds {_KINDS}, got {starts!r}")
    return kinds


class _StartSources:
    """The starts of kinds ``"hinfsyn"`` and ``"random"``, as scaled parameter vectors with a note
    on where each came from (``(None, why)`` when the kind does not apply); whether an order
    continuation applies (it builds its start in its task, :func:`_continuation_start`)."""

    def __init__(self, plants, nmeas, ncon, order, structure, lpv, tun, obj, stab, scale, margin,
                 rng, options):
        self.plants, self.nmeas, self.ncon, self.order = plants, nmeas, ncon, order
        self.structure, self.lpv, self.tun = structure, lpv, tun
        self.obj, self.stab, self.scale, self.margin = obj, stab, scale, margin
        self.rng, self.options = rng, options
        self._central = None
        self._output = ~tun.in_state_equation()

    def get(self, kind):
        return {"hinfsyn": self._hinfsyn, "random": self._random}[kind]()

    def _hinfsyn(self):
        if self._central is None:
            found, notes = central_controllers(self.plants, self.nmeas, self.ncon)
            cands = []
            for i, eps, K in found:
                reg = f", regularised eps {eps:g}" if eps else ""
                for how, Kr in reductions(K, self.order):
                    try:
                        x = project(Kr, self.tun) / self.scale
                    except ValueError:
                        continue
                    f = self.obj(x)[0]
                    a = self.stab(x)[0]
                    cands.append(((0 if np.isfinite(f) else 1, f if np.isfinite(f) else a), x,
                                  f"hinfsyn on plant {i}{reg} (order {K.nstates}), {how}"))
            cands.sort(key=lambda c: c[0])
            self._central = (cands, "; ".join(notes))
        cands, notes = self._central
        if not cands:
            return None, f"no central controller ({notes})"
        _, x, note = cands.pop(0)
        return x, note

    def _random(self):
        x = random_controller(self.tun, self.plants[0], self.nmeas, self.ncon, self.rng) / self.scale
        for j in range(9):
            xj = np.where(self._output, 0.5 ** j * x, x)
            if self.stab(xj)[0] < -self.margin:
                return xj, f"random at the plant's time scales, output x 2^-{j}"
        return x, "random at the plant's time scales (not stabilising)"

    def continuation_applies(self):
        """None when an order continuation can build a start here, else why not."""
        if self.order < 1 or not (self.structure is None or isinstance(self.structure, dict)):
            return ("continuation needs order >= 1 and structure None or a dict, got order "
                    f"{self.order}")
        return None


def _continuation_start(st: _Setup, seed):
    """The order continuation's start (scaled) and its note, from designs of orders
    ``0, ..., order - 1`` seeded by ``seed``; ``(None, why)`` if the continuation stops."""
    opts = dict(st.options, structure=st.structure, lpv=st.lpv)
    plants = st.statespaces()
    d = hinfstruct(plants, st.nmeas, st.ncon, 0, starts=("hinfsyn", "initial"), seed=seed, **opts)
    path = [f"{d.gamma:.6g}"]
    for k in range(1, st.order):
        try:
            d = hinfstruct(plants, st.nmeas, st.ncon, k, starts=1, seed=seed,
                           initial=_appended(d.controller), **opts)
        except ValueError as exc:
            return None, f"continuation stopped at order {k}: {exc}"
        path.append(f"{d.gamma:.6g}")
    try:
        x = _initial_theta(st.tun, _appended(d.controller)) / st.scale
    except (ValueError, TypeError) as exc:
        return None, f"continuation does not fit the structure: {exc}"
    return x, f"order continuation (gammas {' -> '.join(path)})"


# coupling of the state appended by the order continuation: at 1e-3 the gradient with respect to
# the new B_K, C_K entries (proportional to the other's size) was too small for BFGS to switch the
# state on (a 9-state mixed-sensitivity problem stayed at its order-0 value through order 3)
_CONTINUATION_COUPLING = 0.1


def _appended(K):
    """``K`` with one fast weakly coupled state appended (both terms of an LPV controller; the
    new state of ``K1`` is zero)."""
    if isinstance(K, LPVStateSpace):
        K0 = append_state(K.K0, coupling=_CONTINUATION_COUPLING)
        n = K.K1.nstates
        A1 = np.zeros((n + 1, n + 1))
        A1[:n, :n] = K.K1.A
        K1 = control.ss(A1, np.vstack([np.asarray(K.K1.B).reshape(n, -1),
                                       np.zeros((1, K.K1.ninputs))]),
                        np.hstack([np.asarray(K.K1.C).reshape(-1, n),
                                   np.zeros((K.K1.noutputs, 1))]), K.K1.D)
        return (K0, K1)
    return append_state(K, coupling=_CONTINUATION_COUPLING)
