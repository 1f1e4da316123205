"""The reshaping design as a problem object with the design phases as verbs on it (paper §3.1).

A :class:`ReshapingProblem` holds what eq. (27) is posed on: the uncertain plant ``G_exp`` (or
``G_sys``), the reference model ``H(alpha)`` (eq. 22), the weights, the frozen alpha grid, the
epsilon-scaled uncertainty samples per alpha and the controller structure of eq. (23) (order,
tridiagonal ``A0`` and ``A1``). The phases of the design are short methods on it, in the manner of
RobustAndOptimalControl.jl's ``LQGProblem``:

- :meth:`~ReshapingProblem.plants` -- the multi-model plants ``P_i(alpha_i)`` (eqs. 25, 27);
- :meth:`~ReshapingProblem.initial_controller` -- the modal start of eq. (23);
- :meth:`~ReshapingProblem.tune`, :meth:`~ReshapingProblem.continuation` -- performance tuning of
  the multi-model problem (27), directly or by a homotopy in the width of the alpha interval;
- :meth:`~ReshapingProblem.robust_stability_phase` -- requirement R1 with complex-uncertainty
  channel plants (:mod:`.robust_channels`), ending with :meth:`~ReshapingProblem.acceptance_mu`;
- :meth:`~ReshapingProblem.full_order_levels`, :meth:`~ReshapingProblem.parrott_levels` -- what no
  controller of the structure (hinfsyn) or of any kind (Parrott) can beat on the same plants.

:func:`design_controller` (at the end of this module) is their composition.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import control
import numpy as np

from flexreshape.synthesis import LPVStateSpace, StructuredDesign, hinfstruct
from flexreshape.uncertain import UncertainSystem

from .plant import generalized_plant
from .pole_floor import DecayFloor
from .pool import default_workers, for_tasks, shared_chain, shared_map
from .synthesis import ReshapingDesign, _balanced, _worst_norm, full_order_bound, modal_initial
from .weights import DesignWeights

__all__ = ["DesignPlants", "ReshapingProblem", "RobustPhase", "WorstCasePhase", "design_controller"]


@dataclass(frozen=True)
class DesignPlants:
    """The plants of the multi-model problem (27) at one width of the alpha grid.

    Attributes
    ----------
    plants : tuple of control.StateSpace
        State-balanced generalized plants, ``control.hinfsyn`` partition: per grid alpha the
        nominal plant and the uncertainty samples, then the stability-only plants.
    alphas : tuple of float
        The alpha of each plant (``K(alpha)`` is evaluated there).
    groups : tuple of tuple of int
        The indices of each grid alpha's plants (nominal first).
    nmeas, ncon : int
    """

    plants: tuple
    alphas: tuple
    groups: tuple
    nmeas: int
    ncon: int


@dataclass(frozen=True)
class RobustPhase:
    """Settings of :meth:`ReshapingProblem.robust_stability_phase` (requirement R1).

    Attributes
    ----------
    alphas : tuple of float in [-1, 1]
        Alphas whose real-parameter extremes are screened.
    level : float in (0, 1]
        D-scaled channel norm at or above which an (alpha, real values) joins the problem.
    rounds : int
        Rounds of screening, D fitting and re-tuning.
    iterations : int
        Optimiser iterations per round.
    max_channels : int
        Most channel plants kept.
    blocks : None, tuple of str, or "auto"
        Real blocks screened: every one, the named ones, or those with at least 10 % of the mu
        margin sensitivity (:meth:`ReshapingProblem.limiting_blocks`).
    accept : float, optional
        mu level of the acceptance test after the rounds (None: no test).
    extra : int
        Most extra rounds (each at 0.9 times the last level) while the test fails.
    """

    alphas: tuple
    level: float = 0.9
    rounds: int = 2
    iterations: int = 150
    max_channels: int = 6
    blocks: object = None
    accept: float | None = None
    extra: int = 2


@dataclass(frozen=True)
class WorstCasePhase:
    """Settings of :meth:`ReshapingProblem.worst_case_rounds` (requirement R1 by worst-case samples).

    Attributes
    ----------
    alphas : tuple of float in [-1, 1]
        Alphas of the certified mu analysis of every round.
    target : float > 0
        mu level to reach: the rounds stop when the certified upper bound at every alpha of
        ``alphas`` lies below it (robust stability for every ``||Delta|| < 1 / target``).
    rounds : int
        Most re-tunings.
    iterations : int
        Optimiser iterations per re-tuning.
    per_round : int
        Most worst-case plants added per round (the alphas of the largest upper bounds first).
    tracking_weight : float in [0, 1]
        Factor on the tracking outputs ``e_p`` of the worst-case plants. Default 0: R1 asks for
        stability, and tracking ``H(alpha)`` with the plant's modes shifted by most of their
        uncertainty is not possible (paper §4.1, Fig. 15a; on the twin, weight 1 took gamma from
        0.99 to 4.2 in three rounds while mu rose, docs/robustness.md).
    effort_weight : float in (0, 1]
        Factor on the effort outputs ``e_u``: a loop near instability has a large coil voltage
        peak, and the worst-case effort stays within about twice the nominal (Fig. 15b), so 0.5
        lets it reach ``2 gamma``.
    """

    alphas: tuple
    target: float = 0.8
    rounds: int = 4
    iterations: int = 150
    per_round: int = 5
    tracking_weight: float = 0.0
    effort_weight: float = 0.5


@dataclass(frozen=True, eq=False)
class ReshapingProblem:
    """The multi-model H-infinity problem (27) of the reshaping design.

    Parameters
    ----------
    G_exp : UncertainSystem or control.StateSpace
        Uncertain plant (eq. 8, or ``G_sys`` of eq. 21), rad per V, strictly proper.
    reference : ReferenceModel
        ``H(alpha)`` (eq. 22).
    weights : DesignWeights
    alphas : sequence of float in [-1, 1]
        Frozen scheduling values of the design grid.
    n_samples : int
        Random samples of ``epsilon Delta`` per alpha, in addition to the nominal plant.
    epsilon : float in [0, 1]
        Scaling of the uncertainty (eq. 27, requirement R2).
    order : int
        Controller order n_qk of eq. (23) (paper: 6).
    seed : int or numpy.random.Generator
        Draws one uncertainty-sample seed per grid alpha (the same samples at every width of the
        grid); a Generator is advanced, so it can go on to seed the verbs' random starts.
    stability_alphas : sequence of float in [-1, 1]
        Extra alphas whose nominal plants enter with the tracking outputs scaled by
        ``stability_weight`` and the effort outputs by ``stability_effort_weight`` (default:
        ``stability_weight``): eq. (27) is a sup over alpha, the grid enforces it at points.
    stability_weight, stability_effort_weight : float in (0, 1]
    options : dict
        Further keywords of :func:`~flexreshape.synthesis.hinfstruct` (``minimal``, ``verbose``).
    progress : callable(str), optional
        Receives a line per step and every 25 optimiser iterations.
    poles : DecayFloor, optional
        A decay floor on the loop poles (:mod:`.pole_floor`), a pole-region requirement of every
        tuning on the grid and stability plants at its alphas (the robust phases' channel and
        worst-case plants do not carry it).
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the independent tasks run: the per-alpha analyses of the robust phases, the
        per-plant levels (:func:`~flexreshape.design.pool.shared_map`) and the starts of
        :meth:`tune` (:func:`~flexreshape.synthesis.hinfstruct`'s ``executor``). None: here, one
        after the other. The results do not depend on it.

    Raises
    ------
    ValueError
        A bad grid, sample count or weight.

    References
    ----------
    Paper §3.1, eqs. (23), (25)-(27).
    """

    G_exp: object
    reference: object
    weights: DesignWeights
    alphas: Sequence[float] = (-1.0, -0.5, 0.0, 0.5, 1.0)
    n_samples: int = 3
    epsilon: float = 0.1
    order: int = 6
    seed: object = 0
    stability_alphas: Sequence[float] = ()
    stability_weight: float = 0.2
    stability_effort_weight: float | None = None
    options: dict = field(default_factory=dict)
    progress: Callable[[str], None] | None = None
    poles: DecayFloor | None = None
    executor: object = field(default=None, repr=False, compare=False)
    sample_seeds: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        who = "ReshapingProblem"
        grid = np.asarray(self.alphas, dtype=float).ravel()
        if grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(np.abs(grid) > 1.0):
            raise ValueError(f"{who}: alphas must be a non-empty sequence of values in [-1, 1], "
                             f"got {self.alphas!r}")
        n = self.n_samples
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise ValueError(f"{who}: n_samples must be an integer >= 0, got {n!r}")
        stab = np.asarray(self.stability_alphas, dtype=float).ravel()
        if not np.all(np.isfinite(stab)) or np.any(np.abs(stab) > 1.0):
            raise ValueError(f"{who}: stability_alphas must be values in [-1, 1], got {self.stability_alphas!r}")
        for name in ("stability_weight", "stability_effort_weight"):
            v = getattr(self, name)
            if not (v is None and name == "stability_effort_weight") and not (np.isscalar(v) and 0 < v <= 1):
                raise ValueError(f"{who}: {name} must lie in (0, 1], got {v!r}")
        if self.poles is not None and not isinstance(self.poles, DecayFloor):
            raise ValueError(f"{who}: poles must be a DecayFloor or None, got {type(self.poles).__name__}")
        object.__setattr__(self, "alphas", grid)
        object.__setattr__(self, "stability_alphas", stab)
        # one sample seed per grid point, reused at every continuation step: the same Delta samples
        seeds = np.random.default_rng(self.seed).integers(0, 2**63 - 1, size=grid.size)
        object.__setattr__(self, "sample_seeds", seeds)

    def _say(self, msg: str) -> None:
        if self.progress is not None:
            self.progress(msg)

    # ------------------------------------------------------------------ the plants

    def plants(self, scale: float = 1.0) -> DesignPlants:
        """The multi-model plants of eq. (27) on the grid ``scale * alphas``.

        At each grid alpha: the nominal generalized plant (eq. 25, Fig. 10) and ``n_samples``
        closed uncertainty samples ``epsilon Delta``; then one nominal plant per stability alpha,
        its tracking outputs ``e_p`` scaled by ``stability_weight`` and its effort outputs ``e_u``
        by ``stability_effort_weight``, so that its norm is rarely the active one but its
        closed-loop poles are held in the left half-plane by the optimiser's stability constraint.
        Every plant is state-balanced (a similarity: no transfer function changes).

        Parameters
        ----------
        scale : float in [0, 1]
            Width of the grid (the continuation's homotopy parameter; 1: the design grid).

        Returns
        -------
        DesignPlants
        """
        G, H, W, eps = self.G_exp, self.reference, self.weights, self.epsilon
        n_draw = int(self.n_samples) if eps > 0 else 0
        plants, plant_alpha, groups, sizes = [], [], [], None
        for a, sd in zip(self.alphas, self.sample_seeds, strict=True):
            gp = generalized_plant(G, H, W, alpha=float(scale * a), epsilon=eps)
            sizes = (gp.nmeas, gp.ncon)
            ps = [_balanced(P) for P in gp.samples(n_draw, int(sd))]
            groups.append(tuple(range(len(plants), len(plants) + len(ps))))
            plants.extend(ps)
            plant_alpha.extend([float(scale * a)] * len(ps))
        w_p = self.stability_weight
        w_u = w_p if self.stability_effort_weight is None else self.stability_effort_weight
        for a in self.stability_alphas:
            P = generalized_plant(G, H, W, alpha=float(scale * a), epsilon=eps).nominal()
            n_perf = P.noutputs - sizes[0]
            # outputs [e_p (n_perf - ncon); e_u (ncon); y_k (nmeas)]
            rows = np.r_[np.full(n_perf - sizes[1], w_p), np.full(sizes[1], w_u), np.ones(sizes[0])]
            plants.append(_balanced(control.ss(P.A, P.B, rows[:, None] * P.C, rows[:, None] * P.D)))
            plant_alpha.append(float(scale * a))
        return DesignPlants(tuple(plants), tuple(plant_alpha), tuple(groups), *sizes)

    def pole_regions(self, plant_alphas, extra: int = 0):
        """``hinfstruct``'s ``poles`` for plants of alphas ``plant_alphas`` followed by ``extra``
        plants without the requirement (None without a :class:`DecayFloor`)."""
        if self.poles is None:
            return None
        return self.poles.regions(self.reference, plant_alphas) + [None] * int(extra)

    def gamma_per_alpha(self, design: StructuredDesign) -> np.ndarray:
        """Worst closed-loop norm of ``design`` over each grid alpha's plants (the stability-only
        plants, which carry scaled norms, are left out)."""
        return np.array([np.max(design.gammas[list(g)]) for g in self.plants_groups()])

    def plants_groups(self) -> tuple:
        """The plant indices of each grid alpha (as in :meth:`plants`, without building them)."""
        n = 1 + (int(self.n_samples) if self.epsilon > 0 else 0)
        return tuple(tuple(range(k * n, (k + 1) * n)) for k in range(self.alphas.size))

    # ------------------------------------------------------------------ the phases

    def initial_controller(self, *, damping: float = 0.3, gain: float = 1.0, seed=None) -> LPVStateSpace:
        """A stable tridiagonal start of eq. (23) with its poles at the modes ``H(alpha)`` moves.

        ``K0`` of order ``self.order`` from :func:`~flexreshape.design.synthesis.modal_initial`
        (one block of damping ``damping`` per retargeted mode of eq. 22, random ``B0``, ``C0`` of
        size ``gain``), ``K1 = 0``. Without it, :meth:`tune` starts from ``K = 0`` (stabilising
        since ``G_exp`` is stable) and :meth:`continuation` is the better route.

        Returns
        -------
        LPVStateSpace
        """
        ny, nu = self.G_exp.shape
        return LPVStateSpace(*modal_initial(self.reference, self.order, ny, nu, damping=damping,
                                            gain=gain, rng=seed))

    def tune(self, initial=None, *, max_iter: int = 300, starts: int = 2, scale: float = 1.0,
             seed=None) -> StructuredDesign:
        """Performance tuning: minimise ``max_i ||F_l(P_i, K(alpha_i))||_inf`` (eq. 27, multi-model).

        Nonsmooth optimisation (:func:`~flexreshape.synthesis.hinfstruct`) of the entries of
        ``K(alpha) = K0 + alpha K1`` (eq. 23, tridiagonal ``A0``, ``A1``) over :meth:`plants`.

        Parameters
        ----------
        initial : LPVStateSpace, (K0, K1) or None
            Start (None: ``K = 0`` and ``starts - 1`` random starts).
        max_iter, starts : int
        scale : float
            Width of the alpha grid (:meth:`plants`).
        seed : int or numpy.random.Generator
            The random starts.

        Returns
        -------
        StructuredDesign

        References
        ----------
        Paper eqs. (23), (27); P. Apkarian and D. Noll, IEEE TAC 51 (2006) 71-86.
        """
        dp = self.plants(scale)
        self._say(f"alpha grid x {scale:.3g}: {len(dp.plants)} plants, up to {max_iter} iterations x "
                  f"{starts} start(s)")

        def cb(p):
            if p.iteration % 25 == 0:
                self._say(f"  start {p.start} {p.phase} iteration {p.iteration}: {p.value:.5g}")

        res = hinfstruct(list(dp.plants), dp.nmeas, dp.ncon, self.order, structure={"A": "tridiagonal"},
                         lpv=list(dp.alphas), starts=starts, seed=seed, initial=initial,
                         max_iter=max_iter, callback=cb, poles=self.pole_regions(dp.alphas),
                         executor=self.executor, **self.options)
        self._say(f"  gamma {res.gamma:.5g}")
        return res

    def continuation(self, widths=(0.1, 0.25, 0.4, 0.55, 0.7, 0.85), *, step_iter: int = 150,
                     max_iter: int = 300, starts: int = 2, growth: float = 1.5,
                     seed=None) -> tuple[StructuredDesign, tuple]:
        """Performance tuning by a homotopy in the width of the alpha interval (eq. 27).

        A frozen design at alpha = 0 (``K1`` idle), then the grids ``h * alphas`` for the growing
        ``widths`` and finally 1, each started from the previous controller with ``K1`` rescaled
        by ``done / h``: alpha enters ``P(alpha)`` only through ``H(alpha)``, outside the loop, so
        every closed loop of the start is a stable closed loop of the last step. A step is halved
        when its start does not stabilise its plants or, for steps of at least 0.05, starts above
        ``growth`` times the last gamma. A direct start on the full grid stalls in poor local
        minima (docs/design.md).

        Parameters
        ----------
        widths : sequence of float in (0, 1)
            Intermediate grid widths.
        step_iter : int
            Iterations of each intermediate step (one start).
        max_iter, starts : int
            Iterations and starts of the last step on the full grid (and of the frozen one: starts).
        growth : float
        seed : int or numpy.random.Generator

        Returns
        -------
        (StructuredDesign, tuple of (float, float))
            The last step's result and ``(width, gamma)`` of every step.

        Raises
        ------
        RuntimeError
            If a step below 1e-3 still does not stabilise the plants of the next grid.
        """
        res = self.tune(None, max_iter=step_iter, starts=starts, scale=0.0, seed=seed)
        path = [(0.0, float(res.gamma))]
        done, todo = 0.0, sorted(float(c) for c in widths if 0.0 < c < 1.0) + [1.0]
        while todo:
            h = todo[0]
            dp = self.plants(h)
            K = res.controller
            ratio = done / h if done > 0 else 0.0
            init = LPVStateSpace(K.K0, control.ss(K.K1.A * ratio, K.K1.B * ratio, K.K1.C * ratio,
                                                  K.K1.D * ratio)) if done > 0 else K
            start = _worst_norm(list(dp.plants), list(dp.alphas), init, dp.nmeas, dp.ncon)
            # a start much worse than where the last step ended is too far for a local method:
            # take a smaller step (steps below 0.05 are only refused for instability, down to 1e-3)
            too_far = not np.isfinite(start) or (start > growth * res.gamma and h - done >= 0.05)
            if too_far:
                if h - done < 1e-3:
                    raise RuntimeError(
                        f"ReshapingProblem.continuation: stalled at alpha scale {done:.4g}: the "
                        f"controller does not stabilise the plants of the next step")
                todo.insert(0, 0.5 * (done + h))
                continue
            todo.pop(0)
            last = not todo
            self._say(f"grid x {h:.3g}: start at {start:.5g} (last step ended at {res.gamma:.5g})")
            res = self.tune(init, max_iter=max_iter if last else step_iter,
                            starts=starts if last else 1, scale=h, seed=seed)
            path.append((h, float(res.gamma)))
            done = h
        return res, tuple(path)

    def _coarse_robust_stability(self, K, alpha):
        """``(M, robust_stability(M))`` of the design loop at ``alpha`` on a coarse grid dense at its
        lightly damped poles (``rs`` is None when the nominal loop is unstable)."""
        from flexreshape.analysis import robust_stability

        from .robustness import analysis_frequencies, design_closed_loop

        M = design_closed_loop(self.G_exp, self.reference, self.weights, K, float(alpha))
        if np.max(np.linalg.eigvals(M.nominal().A).real) >= 0:
            return M, None
        return M, robust_stability(M, omega=analysis_frequencies([M], n_log=60, n_per_mode=7))

    def _robust_stabilities(self, controller: LPVStateSpace, alphas) -> list:
        """:meth:`_coarse_robust_stability`'s ``rs`` at each of ``alphas`` (in worker processes)."""
        return shared_map(_robust_task, [float(a) for a in alphas], self._task_inputs(controller),
                          self.executor)

    def _task_inputs(self, controller) -> dict:
        """The shared inputs of the per-alpha tasks (the problem without its callback)."""
        return {"problem": for_tasks(self) if self.executor is not None else self,
                "controller": controller}

    def acceptance_mu(self, controller: LPVStateSpace, alphas) -> tuple[float, float]:
        """Acceptance test of requirement R1: the largest mu upper bound over ``alphas``.

        mu of ``M(alpha) = F_u`` of eq. (26) closed with the whole (unscaled) Delta, on a coarse
        grid dense at the loop's lightly damped poles (0.1 % below the certified sweep on the
        twin). Below 1 at an alpha, the loop is robustly stable there (eq. 27 with epsilon = 1).

        Returns
        -------
        (mu, alpha) : (float, float)
            The worst mu upper bound and its alpha (``inf`` and that alpha if a nominal loop is
            unstable).
        """
        worst = (-np.inf, np.nan)
        for a, rs in zip(alphas, self._robust_stabilities(controller, alphas), strict=True):
            if rs is None:
                return np.inf, float(a)
            worst = max(worst, (float(np.max(rs.mu_upper)), float(a)))
        return worst

    def limiting_blocks(self, controller: LPVStateSpace, alphas, threshold: float = 10.0) -> list:
        """Real blocks of ``G_exp`` that take at least ``threshold`` % of the mu margin sensitivity
        (:func:`~flexreshape.analysis.sensitivity.margin_sensitivity`, robstab's
        ``info.Sensitivity``) at the critical frequency of some alpha, most sensitive first."""
        real = {b.name for b in self.G_exp.blocks if b.kind == "real"}
        names: dict = {}
        found = shared_chain(_robust_task, _sensitivity_task, [float(a) for a in alphas],
                             self._task_inputs(controller), self.executor)
        for a, got in zip(alphas, found, strict=True):
            if got is None:
                continue  # no margin to share out: the nominal loop itself is unstable
            mu, w_crit, sens = got
            for n, p in sens.percent.items():
                if n in real and p >= threshold:
                    names[n] = max(names.get(n, 0.0), p)
            self._say(f"  alpha {float(a):+g}: mu {mu:.4g} at {w_crit / 2 / np.pi:.4g} Hz; limiting "
                      + ", ".join(f"{n} {p:.0f} %" for n, p in sens.dominant(3)))
        return sorted(names, key=lambda n: -names[n])

    def robust_stability_phase(self, start: StructuredDesign, phase: RobustPhase, *,
                               seed=None) -> tuple[StructuredDesign, tuple]:
        """Requirement R1 of eq. (27): re-tuning with complex-uncertainty channel plants.

        Each round sets the screened real blocks to the ends of their ranges at ``phase.alphas``
        (:func:`~flexreshape.design.robust_channels.screen_real_samples`), keeps the (alpha, real
        values) whose D-scaled complex channel ``||D T_zw D^-1||_inf`` reaches ``phase.level``
        (at most ``phase.max_channels``), fits D for each (the last round's D as a candidate) and
        re-tunes from the current controller on the performance plants plus the channel plants,
        whose outputs are scaled by ``gamma_start / level`` so that they weigh like the
        performance at the level it reached. After ``phase.rounds`` rounds, the optional
        acceptance test (:meth:`acceptance_mu` below ``phase.accept``) adds rounds at 0.9 times
        the last level, at most ``phase.extra``.

        Parameters
        ----------
        start : StructuredDesign
            The performance design (:meth:`tune` or :meth:`continuation`).
        phase : RobustPhase
        seed : int or numpy.random.Generator

        Returns
        -------
        (StructuredDesign, tuple of dict)
            The last result and the channels of the last round: ``alpha``, ``real_values``,
            ``scaled_norm`` (below 1 proves stability for every complex Delta at those real
            values) and ``d``.

        Raises
        ------
        ValueError
            If ``G_exp`` has no complex uncertainty blocks.
        """
        from .robust_channels import (
            channel_loop,
            complex_channel,
            d_scaling,
            pad_channels,
            screen_real_samples,
        )

        G = self.G_exp
        if not isinstance(G, UncertainSystem) or not any(b.kind in ("complex", "full") for b in G.blocks):
            raise ValueError("ReshapingProblem.robust_stability_phase: needs a G_exp with complex "
                             "uncertainty blocks")
        dp = self.plants(1.0)
        plants, nmeas, ncon = list(dp.plants), dp.nmeas, dp.ncon
        r_alphas = np.asarray(phase.alphas, dtype=float).ravel()
        res, level, accept = start, phase.level, phase.accept
        gamma_nom = float(res.gamma)
        chosen, records, last_d = [], (), {}
        blocks = phase.blocks
        if isinstance(blocks, str):
            blocks = self.limiting_blocks(res.controller, r_alphas)
            self._say(f"robust blocks from the margin sensitivity: {blocks}")
            if not blocks:
                return res, records
        rnd, planned = 0, int(phase.rounds)
        while True:
            if rnd >= planned:
                if accept is None or rnd >= planned + int(phase.extra):
                    break
                mu, at = self.acceptance_mu(res.controller, r_alphas)
                self._say(f"robust acceptance: mu upper bound {mu:.4g} (alpha {at:+g}) against {accept:g}")
                if mu < accept:
                    break
                level *= 0.9
            rnd += 1
            scale = gamma_nom / level
            K = res.controller
            found = screen_real_samples(G, self.reference, self.weights, K, r_alphas, level=level,
                                        names=blocks, nmeas=nmeas, ncon=ncon)
            known = [(a, tuple(sorted(v.items()))) for a, v in chosen]
            new = [(a, v) for g, a, v in found if (a, tuple(sorted(v.items()))) not in known
                   and np.isfinite(g)]
            chosen += new[:max(0, phase.max_channels - len(chosen))]
            self._say(f"robust round {rnd}: {len(found)} real extremes at or above {level:g} "
                      f"(worst {found[0][0]:.4g} at alpha {found[0][1]:+g}, {found[0][2]})" if found else
                      f"robust round {rnd}: every real extreme below {level:g}")
            if not found or not chosen:
                break
            channels = [complex_channel(G, self.reference, self.weights, a, v) for a, v in chosen]
            n_w, n_z = channels[0].n_w, channels[0].n_z
            n_dist = plants[0].ninputs - ncon
            n_perf = plants[0].noutputs - nmeas
            padded = [pad_channels(P, n_w, n_z, n_dist, n_perf, nmeas, ncon) for P in plants]
            extra, ds = [], []
            for ch in channels:
                T = channel_loop(ch, K.at(ch.alpha), nmeas, ncon)
                key = (ch.alpha, tuple(sorted(ch.real_values.items())))
                # the last round's D is a candidate: refitting at a new peak alone can come out worse
                d, _, _ = d_scaling(T, ch.w_sizes, ch.z_sizes, d0=last_d.get(key), polish=True)
                last_d[key] = d
                ds.append(d)
                extra.append(_balanced(pad_channels(None, n_w, n_z, n_dist, n_perf, nmeas, ncon,
                                                    channel=ch, d=d, scale=scale)))
            self._say(f"  {len(extra)} channel plants (outputs x {scale:.4g}); re-tuning from the current K")
            res = hinfstruct(padded + extra, nmeas, ncon, self.order, structure={"A": "tridiagonal"},
                             lpv=list(dp.alphas) + [ch.alpha for ch in channels], starts=1, seed=seed,
                             initial=K, max_iter=int(phase.iterations),
                             poles=self.pole_regions(dp.alphas, len(extra)), **self.options)
            records = tuple(
                {"alpha": ch.alpha, "real_values": dict(ch.real_values),
                 "scaled_norm": float(res.gammas[len(padded) + k] / scale), "d": [float(x) for x in d]}
                for k, (ch, d) in enumerate(zip(channels, ds, strict=True)))
            norms = ", ".join(f"{r['scaled_norm']:.3g}" for r in records)
            self._say(f"  gamma {res.gamma:.5g}; scaled channel norms {norms}")
        return res, records

    def worst_case_rounds(self, start: StructuredDesign, phase: WorstCasePhase, *,
                          seed=None) -> tuple[StructuredDesign, tuple]:
        """Requirement R1 of eq. (27) by the paper's sample-analyse-add loop (§3.1, eq. 21 text).

        The multi-model problem (27) replaces the sup over ``Delta`` by samples; the paper then
        checks the tuned controller with a mu analysis, adds every uncertainty that invalidates
        the requirement to the samples and tunes again, until none is found or a number of rounds
        is reached. Here, per round:

        1. the certified mu analysis (:func:`~flexreshape.analysis.robust_stability` with interval
           certificates) of ``M(alpha)`` (eq. 26, the whole Delta of ``G_exp``, epsilon = 1) at
           every alpha of ``phase.alphas``, on the grid of :meth:`acceptance_mu`;
        2. if every upper bound lies below ``phase.target``, the rounds stop: the loop is
           robustly stable for ``||Delta|| < 1 / target`` at those alphas (on the grid, and between
           its points where the record says ``fully_certified``);
        3. else, at each alpha whose upper bound reaches the target (at most ``phase.per_round``,
           largest first), the destabilising perturbation of the analysis (real parameters as
           values, complex blocks as all-pass systems, :meth:`UncertainSystem.realize_perturbation`)
           is scaled to the size ``1 / target``, the boundary of the ball that the target asks to
           be stabilised. Where the present controller does not stabilise it there (the lower
           bound reaches the target as well, so the ball holds a destabilising perturbation), it is
           placed at 0.95 of its destabilising size instead (and shrunk by 0.9 until it is
           stabilised): the optimiser needs a stabilising start. The perturbed plant
           ``P(alpha, Delta_wc)``, its tracking outputs scaled by ``phase.tracking_weight`` and
           its effort outputs by ``phase.effort_weight``, joins the multi-model plants for good;
        4. the controller is re-tuned from the present one on all plants (one start,
           ``phase.iterations`` iterations).

        After the last re-tuning the analysis runs once more, so the last record is the
        certificate of the returned controller.

        Parameters
        ----------
        start : StructuredDesign
            The performance design (:meth:`tune` or :meth:`continuation`).
        phase : WorstCasePhase
        seed : int or numpy.random.Generator

        Returns
        -------
        (StructuredDesign, tuple of dict)
            The last result and one record per analysis: ``round`` (0 for the start),
            ``mu_upper`` and ``mu_lower`` (peaks over the alphas: the certified upper bound and
            the largest verified lower bound), ``alpha`` and ``frequency_hz`` of the largest upper
            bound, ``fully_certified`` (the upper bounds hold between the grid points, at every
            alpha), ``per_alpha`` (``alpha -> [lower, upper]``), ``gamma`` of the analysed
            controller (its largest norm over every plant, the worst-case ones included),
            ``reached`` (every upper bound below the target) and ``added``: per
            worst-case plant its ``alpha``, ``size`` (normalised), ``frequency_hz``, the
            physical real values and its weighted closed-loop norm before the re-tuning.

        Raises
        ------
        ValueError
            If ``G_exp`` is not uncertain, or the settings are out of range.

        References
        ----------
        Paper §3.1 (the multi-model approach and its mu check), eqs. (26), (27); §4.1 (mu).
        """
        who = "ReshapingProblem.worst_case_rounds"
        G = self.G_exp
        if not isinstance(G, UncertainSystem) or not G.blocks:
            raise ValueError(f"{who}: needs an uncertain G_exp")
        r_alphas = np.asarray(phase.alphas, dtype=float).ravel()
        if r_alphas.size == 0 or np.any(np.abs(r_alphas) > 1.0):
            raise ValueError(f"{who}: phase.alphas must be a non-empty sequence in [-1, 1], "
                             f"got {phase.alphas!r}")
        if (not (np.isfinite(phase.target) and phase.target > 0) or not 0 <= phase.tracking_weight <= 1
                or not 0 < phase.effort_weight <= 1):
            raise ValueError(f"{who}: phase.target must be > 0, phase.tracking_weight in [0, 1] and "
                             f"phase.effort_weight in (0, 1], got {phase.target!r}, "
                             f"{phase.tracking_weight!r}, {phase.effort_weight!r}")
        dp = self.plants(1.0)
        plants, p_alphas, nmeas, ncon = list(dp.plants), list(dp.alphas), dp.nmeas, dp.ncon
        # outputs [e_p (n_perf - ncon); e_u (ncon); y_k (nmeas)]
        n_perf = plants[0].noutputs - nmeas
        rows = np.r_[np.full(n_perf - ncon, float(phase.tracking_weight)),
                     np.full(ncon, float(phase.effort_weight)), np.ones(nmeas)]
        res, records = start, []
        for rnd in range(int(phase.rounds) + 1):
            K = res.controller
            found = list(zip(r_alphas.tolist(), self._robust_stabilities(K, r_alphas), strict=True))
            ups = [rs.mu_upper_peak if rs is not None else np.inf for _, rs in found]
            los = [rs.mu_lower_peak if rs is not None else np.inf for _, rs in found]
            k = int(np.argmax(ups))
            rs_k = found[k][1]
            rec = {"round": rnd, "mu_upper": float(ups[k]), "mu_lower": float(np.max(los)),
                   "alpha": found[k][0],
                   "frequency_hz": float(rs_k.omega[int(np.argmax(rs_k.mu_upper))] / (2 * np.pi))
                   if rs_k is not None else float("nan"),
                   "fully_certified": all(rs is not None and rs.fully_certified for _, rs in found),
                   "per_alpha": {f"{a:g}": [float(lo), float(up)]
                                 for (a, _), lo, up in zip(found, los, ups, strict=True)},
                   "gamma": float(res.gamma), "reached": bool(ups[k] < phase.target), "added": []}
            records.append(rec)
            self._say(f"worst-case round {rnd}: certified mu in [{rec['mu_lower']:.4g}, "
                      f"{rec['mu_upper']:.4g}] (alpha {rec['alpha']:+g}, {rec['frequency_hz']:.4g} Hz), "
                      f"target {phase.target:g}, gamma {res.gamma:.5g}")
            if rec["reached"] or rnd == int(phase.rounds) or not np.all(np.isfinite(ups)):
                break
            order = [i for i in np.argsort(ups)[::-1] if ups[i] >= phase.target][:int(phase.per_round)]
            for i in order:
                a, rs = found[i]
                got = self._worst_case_plant(G, K, a, rs, phase.target, rows, nmeas, ncon)
                if got is None:
                    continue
                P, info = got
                plants.append(P)
                p_alphas.append(a)
                rec["added"].append(info)
            self._say(f"  {len(rec['added'])} worst-case plants added ({len(plants)} plants); "
                      f"re-tuning from the current K")
            if not rec["added"]:
                break
            res = hinfstruct(plants, nmeas, ncon, self.order, structure={"A": "tridiagonal"},
                             lpv=p_alphas, starts=1, seed=seed, initial=K,
                             max_iter=int(phase.iterations),
                             poles=self.pole_regions(dp.alphas, len(plants) - len(dp.plants)),
                             **self.options)
        return res, tuple(records)

    def _worst_case_plant(self, G, K, alpha, rs, target, rows, nmeas, ncon):
        """``(P(alpha, Delta_wc), record)`` for :meth:`worst_case_rounds` (None: no usable one)."""
        if rs is None or not np.isfinite(rs.margin_upper) or not np.any(rs.destabilizing):
            return None
        Q = np.asarray(rs.destabilizing, dtype=complex) / rs.margin_upper
        size = min(1.0 / target, 0.95 * rs.margin_upper)
        gp = generalized_plant(G, self.reference, self.weights, alpha=float(alpha), epsilon=1.0)
        M = gp.usys
        Q = _nearly_real_blocks(M, Q)
        for _ in range(12):
            try:
                values = M.realize_perturbation(size * Q, rs.critical_frequency)
                P = M.substitute(values)
            except ValueError:
                return None
            P = P.nominal() if isinstance(P, UncertainSystem) else P
            P = _balanced(control.ss(P.A, P.B, rows[:, None] * P.C, rows[:, None] * P.D))
            norm = _worst_norm([P], [float(alpha)], K, nmeas, ncon)
            if np.isfinite(norm):
                real = {b.name: float(values[b.name]) for b in M.blocks if b.kind == "real"}
                return P, {"alpha": float(alpha), "size": float(size),
                           "frequency_hz": float(rs.critical_frequency / (2 * np.pi)),
                           "real_values": real, "norm_before": float(norm)}
            size *= 0.9
        return None

    # ------------------------------------------------------------------ the levels

    def full_order_levels(self, which: str = "nominal", *, runs: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """Full-order hinfsyn level per grid alpha: no controller of any order or structure does
        better on those plants, so ``gamma(alpha) >= level(alpha)`` measures what the structure
        of eq. (23) costs.

        Parameters
        ----------
        which : {"nominal", "all"}
            The plants of each alpha used (each costs one hinfsyn).
        runs : int
            SB10AD runs per plant (:func:`~flexreshape.design.synthesis.full_order_bound`).

        Returns
        -------
        (achieved, reported) : ndarray
            Per alpha, ``max_i`` of the norm that hinfsyn's controller of each plant achieves and
            of the gamma SB10AD reports (NaN where SB10AD failed on every plant: a warning names
            the alpha).
        """
        if which not in ("nominal", "all"):
            raise ValueError(f"ReshapingProblem.full_order_levels: which must be 'nominal' or 'all', "
                             f"got {which!r}")
        dp = self.plants(1.0)
        lb = np.full(self.alphas.size, np.nan)
        reported = np.full(self.alphas.size, np.nan)
        tasks = [(k, i) for k, g in enumerate(dp.groups) for i in (g[:1] if which == "nominal" else g)]
        levels = shared_map(_level_task, [i for _, i in tasks],
                            {"plants": dp.plants, "sizes": (dp.nmeas, dp.ncon), "runs": runs},
                            self.executor)
        for k in range(len(dp.groups)):
            vals = []
            for (kk, _), got in zip(tasks, levels, strict=True):
                if kk != k:
                    continue
                if isinstance(got, str):
                    # SB10AD fails on some lightly damped plants: the level stays unknown (NaN)
                    warnings.warn(f"ReshapingProblem.full_order_levels: no full-order level at alpha = "
                                  f"{self.alphas[k]:g}: {got}", stacklevel=2)
                else:
                    vals.append(got)
            if vals:
                lb[k] = max(v[0] for v in vals)
                reported[k] = max(v[1] for v in vals)
        return lb, reported

    def parrott_levels(self, which: str = "nominal") -> np.ndarray:
        """Limit of performance per grid alpha (Parrott's theorem, paper §3.2): the largest
        :func:`~flexreshape.design.limits.performance_limit` peak over each alpha's plants. No LTI
        controller, of any order, structure or causality, reaches a closed-loop norm below it, so
        it lies below :meth:`full_order_levels` as well.

        Parameters
        ----------
        which : {"nominal", "all"}

        Returns
        -------
        ndarray
        """
        from .limits import performance_limit

        if which not in ("nominal", "all"):
            raise ValueError(f"ReshapingProblem.parrott_levels: which must be 'nominal' or 'all', "
                             f"got {which!r}")
        dp = self.plants(1.0)
        return np.array([max(performance_limit(dp.plants[i], nmeas=dp.nmeas, ncon=dp.ncon).peak
                             for i in (g[:1] if which == "nominal" else g)) for g in dp.groups])


def _level_task(inputs: dict, i: int):
    """:func:`full_order_bound` of plant ``i`` (its ValueError's message when SB10AD fails; a
    :func:`shared_map` task)."""
    nmeas, ncon = inputs["sizes"]
    try:
        return full_order_bound(inputs["plants"][i], nmeas, ncon, runs=inputs["runs"])
    except ValueError as exc:
        return str(exc)


def _robust_task(inputs: dict, alpha: float):
    """``rs`` of :meth:`ReshapingProblem._coarse_robust_stability` (a :func:`shared_map` task)."""
    return inputs["problem"]._coarse_robust_stability(inputs["controller"], alpha)[1]


def _sensitivity_task(inputs: dict, alpha: float, rs):
    """``(mu peak, critical frequency, margin sensitivity)`` of the loop at ``alpha`` for
    :meth:`ReshapingProblem.limiting_blocks`, from its ``rs`` (:func:`_robust_task`; None:
    unstable nominal loop; the second step of a :func:`shared_chain` task)."""
    from flexreshape.analysis.sensitivity import margin_sensitivity

    from .robustness import design_closed_loop

    if rs is None:
        return None
    p = inputs["problem"]
    M = design_closed_loop(p.G_exp, p.reference, p.weights, inputs["controller"], float(alpha))
    return float(np.max(rs.mu_upper)), float(rs.critical_frequency), \
        margin_sensitivity(M, [rs.critical_frequency])


def _nearly_real_blocks(usys: UncertainSystem, delta: np.ndarray, tol: float = 0.02) -> np.ndarray:
    """``delta`` with every complex block whose imaginary part is below ``tol`` of its norm made
    real (a scalar: its real part; a full block: the real rank-one matrix nearest its real part,
    same norm). The all-pass of a complex value with phase near 0 or pi has a pole near s = 0
    (:func:`~flexreshape.uncertain.perturbation.realize_perturbation`), which no optimiser can tell
    from an unstable one; a static real value moves the block's value by at most ``tol``."""
    out = np.array(delta, dtype=complex)
    r0 = c0 = 0
    for b in usys.blocks:
        sl = (slice(r0, r0 + b.n_w), slice(c0, c0 + b.n_z))
        B = out[sl]
        size = float(np.linalg.norm(B, 2))
        if b.kind != "real" and size > 0 and np.linalg.norm(B.imag, 2) <= tol * size:
            if b.kind == "complex":
                out[sl] = B.real
            else:
                U, sv, Vh = np.linalg.svd(B.real)
                out[sl] = size * np.outer(U[:, 0], Vh[0])
        r0, c0 = r0 + b.n_w, c0 + b.n_z
    return out


def design_controller(G_exp, reference, weights: DesignWeights, *,
                      alphas: Sequence[float] = (-1.0, -0.5, 0.0, 0.5, 1.0), n_samples: int = 3,
                      epsilon: float = 0.1, order: int = 6, starts: int = 2, max_iter: int = 300,
                      seed=0, initial=None, lower_bound: str = "nominal",
                      continuation=(0.1, 0.25, 0.4, 0.55, 0.7, 0.85), step_iter: int = 150,
                      growth: float = 1.5, lower_bound_runs: int = 3,
                      stability_alphas: Sequence[float] = (), stability_weight: float = 0.2,
                      stability_effort_weight: float | None = None,
                      robust_alphas: Sequence[float] = (), robust_level: float = 0.9,
                      robust_rounds: int = 2, robust_iter: int = 150, robust_max: int = 6,
                      robust_blocks=None, robust_accept: float | None = None, robust_extra: int = 2,
                      robust_method: str = "channels", poles: DecayFloor | None = None,
                      verbose: bool = False, progress=None, workers: int | None = None,
                      executor=None,
                      **hinfstruct_options) -> ReshapingDesign:
    """Tune the structured LPV controller K(alpha) of eq. (23) on the multi-model problem (27).

    The composition of the verbs of :class:`~flexreshape.design.problem.ReshapingProblem`:
    ``continuation`` (or ``tune`` from ``initial``), ``robust_stability_phase`` or
    ``worst_case_rounds`` (``robust_method``) when ``robust_alphas`` are given, then
    ``full_order_levels``; one generator seeded by ``seed`` draws
    the uncertainty samples and then every random start, in that order.

    Parameters
    ----------
    G_exp : UncertainSystem or control.StateSpace
        Uncertain experimental plant (eq. 8), rad per V, strictly proper.
    reference : ReferenceModel
        ``H(alpha)`` (eq. 22).
    weights : DesignWeights
    alphas : sequence of float in [-1, 1]
        Frozen scheduling values of the design grid.
    n_samples : int
        Random samples of ``epsilon Delta`` per alpha, in addition to the nominal plant.
    epsilon : float in [0, 1]
        Scaling of the uncertainty (eq. 27, requirement R2).
    order : int
        Controller order n_qk (paper: 6).
    starts, max_iter : int
        Passed to :func:`~flexreshape.synthesis.hinfstruct`.
    seed : int or numpy.random.Generator
        Seeds the uncertainty samples and the random starts.
    initial : LPVStateSpace, (K0, K1) or None
        Initial controller; it disables the continuation. Default: continuation from hinfstruct's
        default start (``A = -I``, other entries 0: ``K = 0``, stabilising since ``G_exp`` is stable).
    continuation : sequence of float in (0, 1), or None/()
        Widths of the intermediate alpha grids (``scale * alphas``) of the homotopy: a frozen
        design at alpha = 0 first, then each scaled grid started from the previous controller
        (a step is halved when the previous controller does not stabilise its plants, or, for
        steps of at least 0.05, when it starts above ``growth`` times the previous step's gamma).
        A direct
        start on the full grid stalls in poor local minima (measured in docs/design.md).
    step_iter : int
        BFGS iterations of each intermediate step.
    lower_bound : {"nominal", "all", "none"}
        Plants at each alpha on which the full-order hinfsyn bound is computed (it costs one
        ``hinfsyn`` per plant).
    lower_bound_runs : int
        SB10AD runs per plant (:func:`full_order_bound`'s ``runs``).
    stability_alphas : sequence of float in [-1, 1]
        Extra alphas where the nominal loop is kept stable: their plants enter the multi-model
        problem with the performance outputs scaled by ``stability_weight`` (the constraints of
        eq. 27 hold at the frozen grid values only, and an affine K(alpha) tuned on a few of them
        can lose stability in between).
    stability_weight : float in (0, 1]
    stability_effort_weight : float in (0, 1], optional
        Factor on the effort outputs ``e_u`` of those plants instead (default: ``stability_weight``).
        1 keeps the coil-voltage bound, and with it the bias weight's bound on the static gain, at
        the in-between alphas as well: an affine K(alpha) can have a real pole pass near s = 0
        between the grid values (|K(0)| = 1.9e4 V/rad at alpha = 0.2 in a full run, mu 1.55 there
        at 1e-4 Hz, where the grid values had 1.8e3 and 970; docs/design.md).
    robust_alphas : sequence of float in [-1, 1]
        Alphas of the robust-stability phase (requirement R1, :mod:`.robust_channels`): after the
        performance design, each real block of ``G_exp`` is set to the ends of its range in turn,
        the D-scaled complex-uncertainty channel of the controller is computed there, and the
        (alpha, real values) whose scaled norm reaches ``robust_level`` join the multi-model
        problem as channel plants (at most ``robust_max``, growing over ``robust_rounds`` rounds
        of ``robust_iter`` iterations each, D refitted every round). Their outputs are scaled by
        ``gamma_nominal / robust_level``, so that they weigh like the performance at the level the
        performance design reached. Empty (default): no robust phase.
    robust_level : float in (0, 1]
    robust_rounds, robust_iter, robust_max : int
    robust_blocks : None, sequence of str, or "auto"
        The real blocks whose extremes are screened: None every real block of ``G_exp``; names; or
        ``"auto"``: the real blocks that take at least 10 % of the mu margin sensitivity
        (:func:`~flexreshape.analysis.sensitivity.margin_sensitivity`, robstab's
        ``info.Sensitivity``) of the performance design at its critical frequency, at any of the
        ``robust_alphas``. The constant-D channel is as tight as the complex mu for a block whose
        worst case sits at one frequency (the first bending mode's frequency; docs/design.md) and
        far too conservative for others (6.5 against a mu of 1.2), so screening every block
        spends the design on channels that do not set the margin.
    robust_accept : float, optional
        Acceptance test after the robust rounds: the mu upper bound of every robust alpha's
        closed loop (combined uncertainty, a coarse grid dense at the loop's lightly damped poles:
        0.1 % below the certified sweep on the twin) must lie below it. Each failure runs one more
        round at 0.9 times the last level, at most ``robust_extra`` times. None (default): the
        rounds are not checked (the constant-D channels alone do not bound mu: in docs/design.md
        four of seven designs ended above 1).
    robust_extra : int
    poles : DecayFloor, optional
        The settling requirement as a pole region (:mod:`.pole_floor`): at its alphas, the
        closed-loop poles that ``K(alpha)`` moves in its band must decay at least ``fraction``
        times as fast as ``H(alpha)``'s slowest pole there. It joins every tuning (the
        normalised value is one more term of the minimised maximum); the design's
        ``structured.poles`` reports it. None (default): no such requirement.
    robust_method : {"channels", "worst_case"}
        The robust phase: ``"channels"`` the constant-D channel plants above
        (:meth:`~ReshapingProblem.robust_stability_phase`); ``"worst_case"`` the paper's loop of
        certified mu analysis, worst-case plants and re-tuning
        (:meth:`~ReshapingProblem.worst_case_rounds`): ``robust_alphas`` are analysed,
        ``robust_level`` is the mu target, ``robust_rounds`` the most re-tunings of
        ``robust_iter`` iterations, ``robust_max`` the most worst-case plants per round;
        ``robust_blocks``, ``robust_accept`` and ``robust_extra`` are not used. The design's
        ``robust_channels`` then holds the round records.
    verbose : bool
    progress : callable(str), optional
        Receives a line per continuation step and every 25 optimiser iterations (the pipeline
        stage logs them).
    workers : int, optional
        Processes of :func:`~flexreshape.synthesis.hinfstruct`'s level-set tests (a forked
        worker, ``workers`` of hinfstruct); default: the cores this process may use. The design
        does not depend on it.
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the independent tasks run (:class:`ReshapingProblem`'s ``executor``: the per-alpha
        robust analyses, the levels, the starts of a multi-start tuning); None: here. The design
        does not depend on it.
    **hinfstruct_options
        Further keywords of :func:`~flexreshape.synthesis.hinfstruct` (e.g. ``method``).

    Returns
    -------
    ReshapingDesign

    Raises
    ------
    ValueError
        Bad grid, sizes, ``lower_bound``, and the errors of :func:`generalized_plant` and
        :func:`~flexreshape.synthesis.hinfstruct`.
    RuntimeError
        If the continuation cannot advance.

    References
    ----------
    Paper §3.1, eqs. (23), (27); P. Apkarian and D. Noll, IEEE TAC 51 (2006) 71-86.
    """
    _check_arguments(G_exp, alphas, n_samples, lower_bound, stability_alphas, stability_weight,
                     stability_effort_weight, robust_alphas, robust_level, robust_accept, robust_extra,
                     robust_blocks, robust_method)

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    workers = default_workers() if workers is None else workers
    problem = ReshapingProblem(G_exp, reference, weights, alphas, n_samples, epsilon, order, seed=rng,
                               stability_alphas=stability_alphas, stability_weight=stability_weight,
                               stability_effort_weight=stability_effort_weight,
                               options={"verbose": verbose, "workers": workers, **hinfstruct_options},
                               progress=progress, executor=executor, poles=poles)
    if initial is None and continuation:
        res, path = problem.continuation(continuation, step_iter=step_iter, max_iter=max_iter,
                                         starts=starts, growth=growth, seed=rng)
    else:
        res, path = problem.tune(initial, max_iter=max_iter, starts=starts, seed=rng), ()
    robust = ()
    if len(robust_alphas) and robust_method == "worst_case":
        phase = WorstCasePhase(tuple(float(a) for a in robust_alphas), float(robust_level),
                               int(robust_rounds), int(robust_iter), int(robust_max))
        res, robust = problem.worst_case_rounds(res, phase, seed=rng)
    elif len(robust_alphas):
        phase = RobustPhase(tuple(robust_alphas), robust_level, robust_rounds, robust_iter, robust_max,
                            robust_blocks, robust_accept, robust_extra)
        res, robust = problem.robust_stability_phase(res, phase, seed=rng)
    nan = np.full(problem.alphas.size, np.nan)
    lb, reported = (nan, nan) if lower_bound == "none" else \
        problem.full_order_levels(lower_bound, runs=lower_bound_runs)
    return ReshapingDesign(res.controller, float(np.max(problem.gamma_per_alpha(res))), problem.alphas,
                           problem.gamma_per_alpha(res), lb, reported, float(epsilon), int(n_samples),
                           res, path, time.perf_counter() - t0, robust)


def _check_arguments(G_exp, alphas, n_samples, lower_bound, stability_alphas, stability_weight,
                     stability_effort_weight, robust_alphas, robust_level, robust_accept, robust_extra,
                     robust_blocks, robust_method="channels") -> None:
    """design_controller's refusals, in its own argument names (ValueError)."""
    who = "design_controller"
    grid = np.asarray(alphas, dtype=float).ravel()
    if grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(np.abs(grid) > 1.0):
        raise ValueError(f"{who}: alphas must be a non-empty sequence of values in [-1, 1], got {alphas!r}")
    if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer) or n_samples < 0:
        raise ValueError(f"{who}: n_samples must be an integer >= 0, got {n_samples!r}")
    if lower_bound not in ("nominal", "all", "none"):
        raise ValueError(f"{who}: lower_bound must be 'nominal', 'all' or 'none', got {lower_bound!r}")
    stab_grid = np.asarray(stability_alphas, dtype=float).ravel()
    if not np.all(np.isfinite(stab_grid)) or np.any(np.abs(stab_grid) > 1.0):
        raise ValueError(f"{who}: stability_alphas must be values in [-1, 1], got {stability_alphas!r}")
    if not (np.isscalar(stability_weight) and 0 < stability_weight <= 1):
        raise ValueError(f"{who}: stability_weight must lie in (0, 1], got {stability_weight!r}")
    effort_weight = stability_weight if stability_effort_weight is None else stability_effort_weight
    if not (np.isscalar(effort_weight) and 0 < effort_weight <= 1):
        raise ValueError(f"{who}: stability_effort_weight must lie in (0, 1], got "
                         f"{stability_effort_weight!r}")
    r_alphas = np.asarray(robust_alphas, dtype=float).ravel()
    if not np.all(np.isfinite(r_alphas)) or np.any(np.abs(r_alphas) > 1.0):
        raise ValueError(f"{who}: robust_alphas must be values in [-1, 1], got {robust_alphas!r}")
    if not r_alphas.size:
        return
    if not (np.isscalar(robust_level) and 0 < robust_level <= 1):
        raise ValueError(f"{who}: robust_level must lie in (0, 1], got {robust_level!r}")
    if robust_accept is not None and (isinstance(robust_accept, bool) or not np.isscalar(robust_accept)
                                      or not robust_accept > 0):
        raise ValueError(f"{who}: robust_accept must be None or a positive mu level, got {robust_accept!r}")
    if isinstance(robust_extra, bool) or not isinstance(robust_extra, int | np.integer) or robust_extra < 0:
        raise ValueError(f"{who}: robust_extra must be an integer >= 0, got {robust_extra!r}")
    if robust_method not in ("channels", "worst_case"):
        raise ValueError(f"{who}: robust_method must be 'channels' or 'worst_case', got {robust_method!r}")
    if robust_method == "worst_case":
        if not isinstance(G_exp, UncertainSystem) or not G_exp.blocks:
            raise ValueError(f"{who}: robust_method 'worst_case' needs an uncertain G_exp")
        return
    if not isinstance(G_exp, UncertainSystem) or not any(b.kind in ("complex", "full")
                                                         for b in G_exp.blocks):
        raise ValueError(f"{who}: robust_alphas needs a G_exp with complex uncertainty blocks")
    real = [b.name for b in G_exp.blocks if b.kind == "real"]
    if isinstance(robust_blocks, str):
        if robust_blocks != "auto":
            raise ValueError(f"{who}: robust_blocks must be None, 'auto' or a sequence of real "
                             f"block names, got {robust_blocks!r}")
    elif robust_blocks is not None:
        bad = [n for n in robust_blocks if n not in real]
        if bad or not len(robust_blocks):
            raise ValueError(f"{who}: robust_blocks must name real blocks of G_exp {real}, "
                             f"got {list(robust_blocks)!r}")
