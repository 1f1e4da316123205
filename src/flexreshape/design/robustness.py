"""Robust analysis of the reshaping design before deployment (paper §4.1, Figs. 14, 15, 18).

- :func:`stability_sweep`: mu bounds of ``M(alpha) * Delta`` over an alpha grid and a dense frequency
  grid, for the whole Delta of ``G_exp`` and for each of its subsets (Delta_mod, Delta_add, Delta_mul
  alone; the others at their nominal, zero normalised perturbation) -> :class:`StabilitySweep`;
- :func:`performance_sweep`: certified worst-case gains of ``[d_r{1} d_n] -> e_p`` and ``-> e_u{1}``
  for scaled uncertainty sets ``epsilon Delta`` -> :class:`PerformanceSweep`;
- :func:`virtual_sensing`: the proof-mass strokes ``d_r -> [z1 z2]`` of the physical model ``G_sys``
  in the Fig. 10 loop, open and closed -> :class:`VirtualSensing`;
- :func:`analyze_design`: all of it for the pipeline -> :class:`RobustAnalysis` (arrays, summary,
  figure paths).

Every bound comes from the public analysis core (:func:`flexreshape.analysis.robust_stability`,
:func:`flexreshape.analysis.worst_case_gain`), so upper bounds carry D-G certificates and lower
bounds explicit perturbations; this module only arranges the loops, subsets, channels and grids.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexreshape.analysis import robust_stability, worst_case_gain
from flexreshape.analysis.frequency_grid import analysis_grid
from flexreshape.analysis.sensitivity import margin_sensitivity
from flexreshape.parallel import TaskStream, map_tasks
from flexreshape.uncertain import UncertainSystem

from ._alpha import _check_alphas, _controller_at
from .plant import closed_loop, generalized_plant
from .virtual_sensing import VirtualSensing, _freqresp, virtual_sensing

__all__ = [
    "PerformanceSweep",
    "RobustAnalysis",
    "StabilitySweep",
    "VirtualSensing",
    "analysis_frequencies",
    "analyze_design",
    "performance_sweep",
    "scale_uncertainty",
    "stability_sweep",
    "subset_system",
    "uncertainty_subsets",
    "virtual_sensing",
]

# Block names of G_exp (ident/uncertainty.py): modal UReals <prefix>_re<i> / <prefix>_im<i> (or
# re<i> / im<i>), additive UComplex add<j>, input-multiplicative UComplex mul<j>.
_GROUPS = (("modal", re.compile(r"(^|_)(re|im)\d+$")), ("additive", re.compile(r"^add\d*$")),
           ("multiplicative", re.compile(r"^mul\d*$")))
# Fig. 15 channels: name -> (inputs of M, output of M) by the signal names of generalized_plant.
CHANNELS = {"p": (("d_r1", "d_n1"), "e_p1"), "u1": (("d_r1", "d_n1"), "e_u1")}


def _progress(progress, msg):
    if progress is not None:
        progress(msg)


def uncertainty_subsets(usys) -> dict:
    """Names of the blocks of each uncertainty subset of ``G_exp`` (paper eq. 18, Fig. 14b).

    Parameters
    ----------
    usys : UncertainSystem
        ``G_exp`` or a closed loop built from it (block names are kept by the interconnections).

    Returns
    -------
    dict
        ``"combined"`` (all blocks) and ``"modal"``, ``"additive"``, ``"multiplicative"`` (those
        present) -> tuple of block names, read from ``usys.blocks``.

    Raises
    ------
    TypeError
        If usys is not an UncertainSystem.
    ValueError
        If it has no blocks, or a block that fits none of the naming patterns (pass explicit
        subsets to :func:`stability_sweep` then).
    """
    if not isinstance(usys, UncertainSystem):
        raise TypeError(f"uncertainty_subsets: usys must be an UncertainSystem, got {type(usys).__name__}")
    names = [b.name for b in usys.blocks]
    if not names:
        raise ValueError("uncertainty_subsets: usys has no uncertainty blocks")
    out = {"combined": tuple(names)}
    for group, pattern in _GROUPS:
        members = tuple(n for n in names if pattern.search(n))
        if members:
            out[group] = members
    unknown = sorted(set(names) - {n for g, m in out.items() if g != "combined" for n in m})
    if unknown:
        raise ValueError(f"uncertainty_subsets: blocks {unknown} match none of the modal "
                         f"(*_re<i>, *_im<i>), additive (add<j>) or multiplicative (mul<j>) names")
    return out


def subset_system(usys: UncertainSystem, keep: Sequence[str]) -> UncertainSystem:
    """``usys`` with every block not in ``keep`` substituted at its nominal (zero normalised delta).

    Parameters
    ----------
    usys : UncertainSystem
    keep : sequence of str
        Names of the blocks that stay uncertain.

    Returns
    -------
    UncertainSystem
        With the blocks of ``keep`` only (MATLAB: ``usubs`` of the others at their nominal).

    Raises
    ------
    ValueError
        If a name of ``keep`` is not a block of usys, or keep is empty.
    """
    names = [b.name for b in usys.blocks]
    keep = tuple(keep)
    bad = [k for k in keep if k not in names]
    if not keep or bad:
        raise ValueError(f"subset_system: keep must name blocks of usys {names}, got {list(keep)}")
    return usys.fix([n for n in names if n not in keep])


def scale_uncertainty(usys: UncertainSystem, epsilon: float) -> UncertainSystem:
    """``epsilon Delta * M``: the uncertainty set scaled by ``epsilon`` (paper eq. 27, Fig. 15).

    ``usys.scaled(epsilon)``: each block keeps its physical meaning over the scaled range.

    Raises
    ------
    ValueError
        If epsilon is not a finite number > 0.
    """
    if isinstance(epsilon, bool) or np.ndim(epsilon) != 0 or not np.isfinite(epsilon) or epsilon <= 0:
        raise ValueError(f"scale_uncertainty: epsilon must be a finite number > 0, got {epsilon!r}")
    return usys.scaled(float(epsilon))


def analysis_frequencies(systems, f_range_hz=(1.0, 500.0), *, n_log: int = 80,
                         n_per_mode: int = 9) -> np.ndarray:
    """Common frequency grid (rad/s) for mu sweeps of several closed loops.

    A log grid over ``f_range_hz`` plus ``n_per_mode`` points around every lightly damped pole
    (zeta < 0.2) of every system inside the range, spread over +-8 half-power bandwidths
    (:func:`flexreshape.analysis.frequency_grid.analysis_grid`), so that resonant peaks are
    sampled near their maxima (design.md §4).

    Parameters
    ----------
    systems : sequence of UncertainSystem or control.StateSpace
    f_range_hz : (float, float)
        Lowest and highest frequency (Hz).
    n_log, n_per_mode : int

    Returns
    -------
    ndarray
        Sorted unique frequencies (rad/s) in the range.

    Raises
    ------
    ValueError
        For a range that is not 0 < f_lo < f_hi, or non-positive counts.
    """
    lo, hi = (float(f) for f in f_range_hz)
    if not (0 < lo < hi and np.isfinite(hi)):
        raise ValueError(f"analysis_frequencies: f_range_hz must satisfy 0 < lo < hi, got {f_range_hz!r}")
    if n_log < 2 or n_per_mode < 1:
        raise ValueError(f"analysis_frequencies: n_log >= 2 and n_per_mode >= 1 expected, got "
                         f"{n_log}, {n_per_mode}")
    w_lo, w_hi = 2 * np.pi * lo, 2 * np.pi * hi
    grids = [np.logspace(np.log10(w_lo), np.log10(w_hi), n_log)]
    for S in systems:
        A = np.asarray((S.M if isinstance(S, UncertainSystem) else S).A, dtype=float)
        grids.append(analysis_grid(A, n_log=2, n_per_mode=n_per_mode, omega_range=(w_lo, w_hi)))
    w = np.unique(np.concatenate(grids))
    return w[(w >= w_lo) & (w <= w_hi)]


def design_closed_loop(G_exp, reference, weights, K, alpha: float) -> UncertainSystem:
    """``M(alpha)`` of eq. (26) with the full uncertainty of G_exp (epsilon = 1)."""
    gp = generalized_plant(G_exp, reference, weights, alpha=float(alpha), epsilon=1.0)
    return closed_loop(gp, _controller_at(K, alpha))


def _nearest(alphas, targets):
    """Sorted unique indices of the alphas closest to the targets."""
    return np.array(sorted({int(np.argmin(np.abs(alphas - t))) for t in np.atleast_1d(targets)}))


def _on_grid(omega, rs_omega, values):
    """Values of a result at our grid points (the analysis core may add certification points)."""
    idx = np.searchsorted(rs_omega, omega)
    idx = np.clip(idx, 0, rs_omega.size - 1)
    if not np.allclose(rs_omega[idx], omega, rtol=1e-12, atol=0):
        raise RuntimeError("the analysis result does not contain the requested frequency grid")
    return np.asarray(values)[idx]


@dataclass(frozen=True)
class StabilitySweep:
    """Mu bounds of one uncertainty subset over alpha and frequency (Fig. 14).

    Attributes
    ----------
    subset : str
    blocks : tuple of str
        The blocks kept uncertain.
    alphas : ndarray (n_a,)
    omega : ndarray (n_w,)
        rad/s.
    mu_upper : ndarray (n_a, n_w)
        Certified upper bounds at the grid points (tight near each alpha's peak; elsewhere the
        certified Osborne bound, see :func:`flexreshape.analysis.robust_stability`).
    mu_lower : ndarray (n_a, n_w)
        Verified lower bounds, NaN where the sweep did not compute one.
    peak_upper, peak_lower : ndarray (n_a,)
        Per-alpha peak bounds (peak_upper with the interval-certificate inflation when certified).
    critical_frequency : ndarray (n_a,)
        rad/s of each alpha's largest lower bound.
    destabilizing : tuple of dict
        Per alpha, the destabilising perturbation per block (normalised units), size
        ``1 / peak_lower``.
    fully_certified : ndarray of bool (n_a,)
        The upper bound holds between the grid points too (Hamiltonian interval test).
    """

    subset: str
    blocks: tuple
    alphas: np.ndarray
    omega: np.ndarray
    mu_upper: np.ndarray
    mu_lower: np.ndarray
    peak_upper: np.ndarray
    peak_lower: np.ndarray
    critical_frequency: np.ndarray
    destabilizing: tuple
    fully_certified: np.ndarray

    @property
    def mu_peak_upper(self) -> float:
        return float(np.max(self.peak_upper))

    @property
    def mu_peak_lower(self) -> float:
        return float(np.max(self.peak_lower))

    @property
    def peak_alpha(self) -> float:
        """Alpha of the largest upper bound."""
        return float(self.alphas[int(np.argmax(self.peak_upper))])

    @property
    def peak_frequency_hz(self) -> float:
        """Frequency (Hz) of the largest upper bound on the grid, at ``peak_alpha``."""
        k = int(np.argmax(self.peak_upper))
        return float(self.omega[int(np.argmax(self.mu_upper[k]))] / (2 * np.pi))

    @property
    def critical(self) -> tuple:
        """(alpha, frequency Hz, perturbation dict) where the largest lower bound is attained."""
        k = int(np.argmax(self.peak_lower))
        return float(self.alphas[k]), float(self.critical_frequency[k] / (2 * np.pi)), self.destabilizing[k]

    @property
    def margin(self) -> tuple:
        """Stability margin interval [1 / mu_peak_upper, 1 / mu_peak_lower] (design.md §4)."""
        up, lo = self.mu_peak_upper, self.mu_peak_lower
        return (1.0 / up if up > 0 else np.inf, 1.0 / lo if lo > 0 else np.inf)


def _stability_task(item):
    """One (subset, alpha) of :func:`stability_sweep`: a pure function of its item, for map_tasks."""
    usys, omega, seed, certify = item
    return robust_stability(usys, omega, seed=seed, certify_intervals=certify)


def stability_sweep(loops: Sequence[UncertainSystem], alphas, omega, *, subsets: Mapping | None = None,
                    subset_alphas=None, certify: bool = False, seed: int = 0,
                    progress: Callable | None = None, executor=None) -> dict:
    """Robust stability of ``M(alpha) * Delta`` for each uncertainty subset (paper §4.1, Fig. 14).

    Parameters
    ----------
    loops : sequence of UncertainSystem
        ``M(alpha_k)`` for each alpha (eq. 26), same blocks.
    alphas : array_like (n_a,)
        The scheduling values of ``loops`` (for the record).
    omega : array_like
        Frequency grid (rad/s), e.g. :func:`analysis_frequencies`.
    subsets : mapping name -> block names, optional
        Default :func:`uncertainty_subsets` (combined, and modal, additive, multiplicative alone).
    subset_alphas : array_like, optional
        Alphas (the closest of ``alphas`` are used) at which the subsets other than
        ``"combined"`` are analysed; default all of ``alphas``.
    certify : bool
        Extend every upper bound to frequency intervals (Hamiltonian test; slower).
    seed : int
        Seed of the lower-bound restarts.
    progress : callable(str), optional
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the (subset, alpha) analyses run (:func:`flexreshape.parallel.map_tasks`); each is
        independent of the others, so the results are the same, bit for bit, for every executor.

    Returns
    -------
    dict
        subset name -> :class:`StabilitySweep`.

    Raises
    ------
    ValueError
        Mismatched lengths, bad alphas or omega, an unstable nominal loop (from the analysis core).

    References
    ----------
    Paper §4.1 and Fig. 14; MATLAB ``robstab`` / ``mussv``.
    """
    plan = _StabilityPlan(loops, alphas, omega, subsets, subset_alphas, certify, seed)
    results = map_tasks(_stability_task, plan.tasks, executor,
                        on_result=lambda i, rs: plan.report(progress, i, rs))
    return plan.sweeps(results)


class _StabilityPlan:
    """The (subset, alpha) tasks of :func:`stability_sweep` and the sweeps from their results."""

    def __init__(self, loops, alphas, omega, subsets, subset_alphas, certify, seed):
        alphas = _check_alphas(alphas)
        loops = list(loops)
        if len(loops) != alphas.size:
            raise ValueError(f"stability_sweep: {len(loops)} loops for {alphas.size} alphas")
        self.alphas = alphas
        self.omega = omega = np.unique(np.asarray(omega, dtype=float).ravel())
        self.subsets = uncertainty_subsets(loops[0]) if subsets is None else dict(subsets)
        picked = (np.arange(alphas.size) if subset_alphas is None
                  else _nearest(alphas, _check_alphas(subset_alphas, "subset_alphas")))
        self.plan = {name: (np.arange(alphas.size) if name == "combined" else picked) for name in self.subsets}
        self.jobs = [(name, int(k)) for name in self.subsets for k in self.plan[name]]
        self.tasks = [(subset_system(loops[k], self.subsets[name]), omega, seed, certify) for name, k in self.jobs]

    def report(self, progress, i, rs):
        name, k = self.jobs[i]
        _progress(progress, f"robust stability [{name}] alpha = {self.alphas[k]:+.2f} ({i + 1}/{len(self.jobs)}): "
                            f"mu in [{rs.mu_lower_peak:.4g}, {rs.mu_upper_peak:.4g}]")

    def sweeps(self, results) -> dict:
        omega, out = self.omega, {}
        for name, blocks in self.subsets.items():
            rows = []
            idx = self.plan[name]
            for rs in (r for (n, _), r in zip(self.jobs, results, strict=True) if n == name):
                lo = _on_grid(omega, rs.omega, rs.mu_lower).astype(float)
                lo[lo <= 0] = np.nan
                rows.append((_on_grid(omega, rs.omega, rs.mu_upper), lo, rs))
            out[name] = StabilitySweep(
                subset=name, blocks=tuple(blocks), alphas=self.alphas[idx], omega=omega,
                mu_upper=np.array([r[0] for r in rows]), mu_lower=np.array([r[1] for r in rows]),
                peak_upper=np.array([r[2].mu_upper_peak for r in rows]),
                peak_lower=np.array([r[2].mu_lower_peak for r in rows]),
                critical_frequency=np.array([r[2].critical_frequency for r in rows]),
                destabilizing=tuple(r[2].destabilizing_blocks for r in rows),
                fully_certified=np.array([bool(r[2].fully_certified) for r in rows]),
            )
        return out


@dataclass(frozen=True)
class _Unbounded:
    """Stand-in result of a worst-case gain that a destabilising perturbation makes infinite."""

    upper: float = np.inf
    lower: float = np.inf
    critical_frequency: float = np.nan
    delta: object = None
    fully_certified: bool = False


_UNSTABLE = _Unbounded()


@dataclass(frozen=True)
class PerformanceSweep:
    """Worst-case gain bounds of one channel for one uncertainty scaling (Fig. 15).

    Attributes
    ----------
    channel : str
        ``"p"`` (``[d_r{1} d_n] -> e_p``) or ``"u1"`` (``-> e_u{1}``).
    epsilon : float
        Uncertainty scaling (``||Delta|| <= epsilon``).
    alphas, omega : ndarray
        rad/s for omega.
    upper, lower : ndarray (n_a, n_w)
        Certified upper / verified lower bounds on the worst-case *weighted* gain per frequency
        (lower NaN where not computed; upper ``inf`` where robust stability fails at that scaling).
    nominal : ndarray (n_a, n_w)
        Nominal weighted gain.
    unweight : ndarray (n_w,)
        ``|w_p(j w)|`` (rad per unit ASD) or ``|w_u(j w)|`` (V): multiplies a weighted gain into the
        gain of ``p`` or ``u{1}`` itself.
    peak_upper, peak_lower : ndarray (n_a,)
        Worst-case H-inf bounds per alpha (over all frequencies when fully certified).
    critical_frequency : ndarray (n_a,)
        rad/s.
    delta : tuple of ndarray
        Per alpha, the admissible worst-case perturbation at the critical frequency.
    fully_certified : ndarray of bool (n_a,)
    curve_omega, curve_upper, curve_lower : ndarray
        Tight per-frequency bounds (rad/s; weighted gains) at the alpha of the largest peak, each
        from its own single-frequency worst-case analysis. (``upper`` is tight only near each
        alpha's peak: elsewhere it is the first certified test level.) Empty when not computed.
    """

    channel: str
    epsilon: float
    alphas: np.ndarray
    omega: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    nominal: np.ndarray
    unweight: np.ndarray
    peak_upper: np.ndarray
    peak_lower: np.ndarray
    critical_frequency: np.ndarray
    delta: tuple
    fully_certified: np.ndarray
    curve_omega: np.ndarray = field(default_factory=lambda: np.zeros(0))
    curve_upper: np.ndarray = field(default_factory=lambda: np.zeros(0))
    curve_lower: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def worst_upper(self) -> float:
        return float(np.max(self.peak_upper))

    @property
    def worst_lower(self) -> float:
        return float(np.max(self.peak_lower))


def channel_system(M: UncertainSystem, channel: str, input_names, output_names) -> UncertainSystem:
    """The Fig. 15 channel of ``M(alpha)``, picked by signal name (generalized_plant's names)."""
    if channel not in CHANNELS:
        raise ValueError(f"channel_system: channel must be one of {sorted(CHANNELS)}, got {channel!r}")
    ins, out = CHANNELS[channel]
    own_in = [n for n in input_names if not n.startswith("u_k")]
    own_out = [n for n in output_names if not n.startswith("y_k")]
    cols = [own_in.index(n) for n in ins if n in own_in]
    return M[[own_out.index(out)], cols]


def performance_sweep(loops: Sequence[UncertainSystem], alphas, omega, *, channels=("p", "u1"),
                      epsilons=(0.25, 0.5, 0.75, 1.0), names=None, unweight=None,
                      mu_lower=None, curve_points: int = 0, seed: int = 0,
                      progress: Callable | None = None, executor=None) -> dict:
    """Worst-case gains of the Fig. 15 channels for scaled uncertainty sets (paper §4.1).

    Parameters
    ----------
    loops : sequence of UncertainSystem
        ``M(alpha_k)`` with epsilon = 1.
    alphas : array_like
    omega : array_like
        rad/s.
    channels : sequence of {"p", "u1"}
    epsilons : sequence of float > 0
        Scalings of the uncertainty set.
    names : (input_names, output_names), optional
        Signal names of the generalized plant; default those of :func:`generalized_plant` for a
        1x2 plant.
    unweight : mapping channel -> ndarray (n_w,), optional
        ``|w_p|`` / ``|w_u|`` at omega (stored with the result for the figures).
    mu_lower : array_like (n_a,), optional
        Verified robust-stability lower bounds (combined Delta) of the loops. Where
        ``epsilon * mu_lower >= 1`` a perturbation of size ``<= epsilon`` destabilises the loop, so
        the worst-case gain is infinite: it is recorded as ``inf`` (both bounds) without a sweep.
    curve_points : int
        Number of frequencies (thinned from omega) with tight single-frequency bounds at the
        alpha of the largest peak (the curves of Fig. 15); 0 for none.
    seed : int
    progress : callable(str), optional
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the (channel, epsilon, alpha) worst-case gains run
        (:func:`flexreshape.parallel.map_tasks`); the results are the same for every executor.

    Returns
    -------
    dict
        ``(channel, epsilon)`` -> :class:`PerformanceSweep`.

    Raises
    ------
    ValueError
        Bad alphas, epsilons or channel names; unstable nominal loops (analysis core).

    References
    ----------
    Paper §4.1, Fig. 15; main loop theorem (Zhou, Doyle, Glover 1996, Thm. 11.9); MATLAB ``wcgain``.
    """
    plan = _PerformancePlan(loops, alphas, omega, channels, epsilons, names, unweight, curve_points, seed)
    got = {c: None for c in plan.cases if plan.unbounded(c, mu_lower)}
    todo = [c for c in plan.cases if c not in got]

    def report(i, wc):
        got[todo[i]] = wc
        plan.report(progress, got, mu_lower)

    map_tasks(_worst_case_task, [plan.task(c) for c in todo], executor, on_result=report)
    plan.report(progress, got, mu_lower)
    return plan.sweeps(got)


class _PerformancePlan:
    """The (channel, epsilon, alpha) cases of :func:`performance_sweep` and the sweeps from their
    results (None for a case whose gain a destabilising perturbation makes unbounded)."""

    def __init__(self, loops, alphas, omega, channels, epsilons, names, unweight, curve_points, seed):
        alphas = _check_alphas(alphas)
        loops = list(loops)
        if len(loops) != alphas.size:
            raise ValueError(f"performance_sweep: {len(loops)} loops for {alphas.size} alphas")
        eps = [float(e) for e in epsilons]
        if not eps or any(not np.isfinite(e) or e <= 0 for e in eps):
            raise ValueError(f"performance_sweep: epsilons must be finite and > 0, got {epsilons!r}")
        if names is None:
            names = (("d_r1", "d_r2", "d_n1", "u_k1", "u_k2"), ("e_p1", "e_u1", "e_u2", "y_k1"))
        self.alphas, self.eps, self.channels = alphas, eps, tuple(channels)
        self.omega = np.unique(np.asarray(omega, dtype=float).ravel())
        self.chans = {ch: [channel_system(M, ch, *names) for M in loops] for ch in channels}
        self.unweight, self.curve_points, self.seed = unweight, curve_points, seed
        # every (channel, epsilon, alpha index) in report order
        self.cases = [(ch, e, k) for ch in channels for e in eps for k in range(alphas.size)]
        self._told = 0

    @staticmethod
    def unbounded(case, mu_lower) -> bool:
        """A perturbation of size <= epsilon is known to destabilise the loop (no sweep)."""
        return mu_lower is not None and case[1] * float(mu_lower[case[2]]) >= 1.0

    def task(self, case):
        ch, e, k = case
        return self.chans[ch][k].scaled(e), self.omega, self.seed

    def report(self, progress, got, mu_lower):
        """Progress lines, in report order, of the cases whose results are in."""
        while self._told < len(self.cases) and self.cases[self._told] in got:
            ch, e, k = self.cases[self._told]
            wc = got[self.cases[self._told]]
            self._told += 1
            head = (f"worst-case gain [{ch}, epsilon = {e:g}] alpha = {self.alphas[k]:+.2f} "
                    f"({self._told}/{len(self.cases)}): ")
            if wc is None:
                _progress(progress, head + f"not robustly stable (mu >= {mu_lower[k]:.4g} > "
                                           "1/epsilon), gain unbounded")
            else:
                _progress(progress, head + f"[{wc.lower:.4g}, {wc.upper:.4g}]")

    def sweeps(self, got) -> dict:
        omega, alphas, out = self.omega, self.alphas, {}
        for ch in self.channels:
            nominal = np.array([np.linalg.svd(_freqresp(C.nominal(), omega), compute_uv=False)[:, 0]
                                for C in self.chans[ch]])
            for e in self.eps:
                rows = []
                for k in range(alphas.size):
                    wc = got[(ch, e, k)]
                    if wc is None:
                        rows.append((np.full(omega.size, np.inf), np.full(omega.size, np.nan),
                                     _UNSTABLE))
                        continue
                    lo = _on_grid(omega, wc.omega, wc.lower_per_freq).astype(float)
                    lo[lo <= 0] = np.nan
                    rows.append((_on_grid(omega, wc.omega, wc.upper_per_freq), lo, wc))
                curve = _curve(self.chans[ch], rows, omega, e, self.curve_points, self.seed)
                out[(ch, e)] = PerformanceSweep(
                    channel=ch, epsilon=e, alphas=alphas, omega=omega,
                    upper=np.array([r[0] for r in rows]), lower=np.array([r[1] for r in rows]),
                    nominal=nominal,
                    unweight=(np.ones(omega.size) if self.unweight is None else np.asarray(self.unweight[ch])),
                    peak_upper=np.array([r[2].upper for r in rows]),
                    peak_lower=np.array([r[2].lower for r in rows]),
                    critical_frequency=np.array([r[2].critical_frequency for r in rows]),
                    delta=tuple(r[2].delta for r in rows),
                    fully_certified=np.array([bool(r[2].fully_certified) for r in rows]),
                    curve_omega=curve[0], curve_upper=curve[1], curve_lower=curve[2],
                )
        return out


def _run_sweeps(splan, pplan, wc_idx, progress, executor):
    """The stability and worst-case tasks of :func:`analyze_design` in one queue.

    The combined sweeps at the worst-case alphas go first: their verified lower bounds decide
    which worst-case gains are unbounded (:meth:`_PerformancePlan.unbounded`, as
    :func:`performance_sweep` decides from ``mu_lower``), and the others start as soon as those
    are in, ahead of the remaining stability tasks (larger epsilon first: the longer bisections).
    Returns ``(stability results by job index, worst-case results by case)``, the same for every
    executor.
    """
    positions: dict = {}
    for j, k in enumerate(wc_idx):
        positions.setdefault(k, []).append(j)
    mu_lower = np.full(len(wc_idx), np.nan)
    jobs = splan.jobs
    first = [i for i, (n, k) in enumerate(jobs) if n == "combined" and k in positions and pplan is not None]
    stream = TaskStream(executor)
    for i in first + sorted(set(range(len(jobs))) - set(first)):
        stream.submit(("stab", i), _stability_task, splan.tasks[i])
    stab_res, got, told = {}, {}, 0
    for key, value in stream.finished():
        if key[0] == "wc":
            got[key[1]] = value
            pplan.report(progress, got, mu_lower)
            continue
        i = key[1]
        stab_res[i] = value
        while told in stab_res:
            splan.report(progress, told, stab_res[told])
            told += 1
        name, k = jobs[i]
        if pplan is None or name != "combined" or k not in positions:
            continue
        for j in positions[k]:
            mu_lower[j] = value.mu_lower_peak
            for case in (c for c in pplan.cases if c[2] == j):
                if pplan.unbounded(case, mu_lower):
                    got[case] = None
                else:
                    stream.submit(("wc", case), _worst_case_task, pplan.task(case), priority=1.0 + case[1])
        pplan.report(progress, got, mu_lower)
    return stab_res, got


def _worst_case_task(item):
    """One (channel, epsilon, alpha) of :func:`performance_sweep`, for map_tasks."""
    usys, omega, seed = item
    return worst_case_gain(usys, omega, seed=seed)


def _curve(chans, rows, omega, eps, n, seed):
    """Single-frequency worst-case bounds at the alpha of the largest finite peak."""
    peaks = np.array([r[2].upper for r in rows])
    if n <= 0 or not np.any(np.isfinite(peaks)):
        return np.zeros(0), np.zeros(0), np.zeros(0)
    k = int(np.argmax(np.where(np.isfinite(peaks), peaks, -np.inf)))
    C = chans[k].scaled(eps)
    idx = np.unique(np.round(np.linspace(0, omega.size - 1, min(n, omega.size))).astype(int))
    w = omega[idx]
    up, lo = np.empty(w.size), np.empty(w.size)
    for i, wk in enumerate(w):
        r = worst_case_gain(C, [wk], seed=seed)
        up[i], lo[i] = r.upper_per_freq[np.argmin(np.abs(r.omega - wk))], r.lower
    return w, up, lo


@dataclass(frozen=True)
class RobustAnalysis:
    """Everything of the robust analysis of paper §4.1 (Figs. 14, 15, 18).

    Attributes
    ----------
    stability : dict
        Subset name -> :class:`StabilitySweep` (``"combined"`` is the full Delta).
    performance : dict
        ``(channel, epsilon)`` -> :class:`PerformanceSweep`.
    sensing : VirtualSensing or None
    summary : dict
        JSON-ready numbers (see :func:`analyze_design`).
    figures : dict
        Figure name -> path (empty without ``out_dir``).
    """

    stability: dict
    performance: dict
    sensing: VirtualSensing | None
    summary: dict
    figures: dict = field(default_factory=dict)


def _jsonable(v):
    """A perturbation entry for summary.json: a float (real block) or [re, im] (nested for a matrix)."""
    if np.isrealobj(v) and np.ndim(v) == 0:
        return float(v)
    v = np.asarray(v, dtype=complex)
    return np.stack([v.real, v.imag], axis=-1).tolist()


def _summary(stab: dict, perf: dict, sensing, n_omega, wc_alphas) -> dict:
    comb = stab["combined"]
    c_alpha, c_f, c_delta = comb.critical
    subsets = {}
    for name, s in stab.items():
        subsets[name] = {"mu_peak_upper": s.mu_peak_upper, "mu_peak_lower": s.mu_peak_lower,
                         "stability_margin": list(s.margin), "alpha": s.peak_alpha,
                         "frequency_hz": s.peak_frequency_hz,
                         "fully_certified": bool(np.all(s.fully_certified))}
    worst = {}
    for (ch, e), p in perf.items():
        worst.setdefault(ch, {})[f"{e:g}"] = {
            "upper": p.worst_upper, "lower": p.worst_lower,
            "alpha": float(p.alphas[int(np.argmax(p.peak_upper))]),
            "frequency_hz": float(p.critical_frequency[int(np.argmax(p.peak_lower))] / (2 * np.pi)),
            "robustly_stable": bool(np.all(np.isfinite(p.peak_lower))),
            # [lower, upper] per alpha: the max over alpha is inf as soon as one alpha is unbounded
            "per_alpha": {f"{a:g}": [float(lo), float(up)]
                          for a, lo, up in zip(p.alphas, p.peak_lower, p.peak_upper, strict=True)},
            "nominal": float(np.max(p.nominal)),
            "fully_certified": bool(np.all(p.fully_certified)),
        }
    out = {
        "mu_peak_upper": comb.mu_peak_upper,
        "mu_peak_lower": comb.mu_peak_lower,
        "stability_margin": list(comb.margin),
        "mu_peak_alpha": comb.peak_alpha,
        "mu_peak_frequency_hz": comb.peak_frequency_hz,
        "mu_critical_alpha": c_alpha,
        "mu_critical_frequency_hz": c_f,
        "mu_destabilizing": {k: _jsonable(v) for k, v in c_delta.items()},
        "mu_subsets": subsets,
        "worst_case": worst,
        "worst_case_alphas": [float(a) for a in wc_alphas],
        "analysis_alphas": [float(a) for a in comb.alphas],
        "analysis_frequencies": int(n_omega),
        "fully_certified": bool(np.all(comb.fully_certified)),
    }
    if sensing is not None:
        out["virtual_sensing_peak_stroke_m"] = {
            "open_loop": [float(x) for x in sensing.asd_open.max(axis=0)],
            **{f"alpha={a:g}": [float(x) for x in sensing.asd_closed[k].max(axis=0)]
               for k, a in enumerate(sensing.alphas)},
        }
    return out


def analyze_design(G_exp, reference, weights, K, *, G_sys=None, alphas=None, omega=None,
                   epsilons=(0.25, 0.5, 0.75, 1.0), wc_alphas=None, wc_omega=None,
                   subsets: Mapping | None = None, subset_alphas=None, curve_points: int = 0,
                   certify: bool = False, seed: int = 0,
                   out_dir=None, figure_formats=None,
                   progress: Callable | None = None, executor=None) -> RobustAnalysis:
    """Robust analysis of ``K(alpha)`` on ``G_exp`` before deployment (paper §4.1).

    Parameters
    ----------
    G_exp : UncertainSystem
        Uncertain experimental plant (eq. 8), rad per V.
    reference : ReferenceModel
        ``H(alpha)`` (eq. 22).
    weights : DesignWeights
    K : LPV controller with ``.at(alpha)`` (e.g. synthesis.LPVStateSpace) or control.StateSpace
    G_sys : control.StateSpace or UncertainSystem, optional
        Physical model with outputs ``[y, z1, z2]`` for Fig. 18; skipped when None.
    alphas : array_like, optional
        Robust-stability grid; default 21 values in [-1, 1] (issue 8).
    omega : array_like, optional
        rad/s; default :func:`analysis_frequencies` of the loops over 1-500 Hz.
    epsilons : sequence of float
        Uncertainty scalings of Fig. 15.
    wc_alphas : array_like, optional
        Alphas of the worst-case gains (each costs a certified bisection per frequency);
        default -1, -0.5, 0, 0.5, 1 (those of ``alphas`` closest to them).
    wc_omega : array_like, optional
        rad/s for the worst-case gains; default a coarse :func:`analysis_frequencies` grid (30 log
        points, 3 per lightly damped pole) over the range of ``omega``: the worst-case analysis
        extends its certificate between the points itself.
    subsets : mapping, optional
        Uncertainty subsets (default :func:`uncertainty_subsets`).
    subset_alphas : array_like, optional
        Alphas of the single-subset sweeps (Fig. 14b); default the ones of ``alphas`` closest to
        -1, -0.5, 0, 0.5, 1 (the modal subset alone, 28 real scalars, is the slowest sweep).
    curve_points : int
        Frequencies of tight per-frequency worst-case curves at the worst alpha (Fig. 15); each
        is a single-frequency :func:`worst_case_gain` whose interval certificate covers all
        frequencies from one point, i.e. slow (minutes on the synthetic plant for 40): default 0.
    certify : bool
        Interval certificates between grid points (``fully_certified``); slower.
    seed : int
    out_dir : path, optional
        Writes Figs. 14a, 14b, 15 and 18 there.
    figure_formats : str, sequence of str or None
        Their formats (:func:`~flexreshape.figure_files.figure_formats`; None: PNG).
    progress : callable(str), optional
        Called with a line per analysed loop.
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the independent pieces run, e.g. ``with flexreshape.parallel.local_pool() as ex``:
        the (subset, alpha) stability analyses and the (channel, epsilon, alpha) worst-case gains
        in one queue (:class:`~flexreshape.parallel.TaskStream`; a worst-case gain starts as soon
        as its alpha's whole-Delta analysis is in), then the per-block margin sensitivities. The
        results are the same, bit for bit, for every executor.

    Returns
    -------
    RobustAnalysis
        ``summary`` has ``mu_peak_upper``, ``mu_peak_lower``, ``stability_margin`` (``[1/upper,
        1/lower]``), ``mu_peak_alpha``, ``mu_peak_frequency_hz``, ``mu_critical_*`` and
        ``mu_destabilizing`` (where the lower bound is attained), ``mu_subsets``, ``worst_case``
        (channel -> epsilon -> bounds on the weighted worst-case gain), ``fully_certified``.

    Raises
    ------
    TypeError, ValueError
        Wrong argument types or values (alphas outside [-1, 1], bad epsilons), an unstable
        nominal closed loop.

    References
    ----------
    Paper §4.1, Figs. 14, 15, 18; eqs. (18), (26), (27).
    """
    alphas = np.linspace(-1.0, 1.0, 21) if alphas is None else _check_alphas(alphas)
    if not isinstance(G_exp, UncertainSystem) or not G_exp.blocks:
        raise TypeError(f"analyze_design: G_exp must be an UncertainSystem with blocks, "
                        f"got {type(G_exp).__name__}")
    _progress(progress, f"building M(alpha) for {alphas.size} alphas")
    loops = [design_closed_loop(G_exp, reference, weights, K, a) for a in alphas]
    omega = (analysis_frequencies([loops[k] for k in _nearest(alphas, (-1.0, 0.0, 1.0))],
                                  n_log=100, n_per_mode=7) if omega is None
             else np.unique(np.asarray(omega, dtype=float).ravel()))
    five = (-1.0, -0.5, 0.0, 0.5, 1.0)
    # worst_case_gain certifies its upper bound between grid points (gaps get new points), so a
    # coarse grid is enough there; each point costs a certified bisection
    w_wc = (analysis_frequencies([loops[k] for k in _nearest(alphas, (-1.0, 0.0, 1.0))],
                                 (omega[0] / (2 * np.pi), omega[-1] / (2 * np.pi)), n_log=30,
                                 n_per_mode=3)
            if wc_omega is None else np.unique(np.asarray(wc_omega, dtype=float).ravel()))
    _progress(progress, f"robust stability on {omega.size} frequencies "
                        f"({omega[0] / (2 * np.pi):.3g}-{omega[-1] / (2 * np.pi):.3g} Hz), "
                        f"worst-case gains on {w_wc.size}")
    wc_idx = _nearest(alphas, five if wc_alphas is None else _check_alphas(wc_alphas, "wc_alphas"))
    unweight = {"p": 1.0 / np.abs(_freqresp(weights.W_p, w_wc)[:, 0, 0]),
                "u1": 1.0 / np.abs(_freqresp(weights.W_u, w_wc)[:, 0, 0])}
    gp = generalized_plant(G_exp, reference, weights, alpha=float(alphas[0]))
    splan = _StabilityPlan(loops, alphas, omega, subsets, five if subset_alphas is None else subset_alphas,
                           certify, seed)
    pplan = (_PerformancePlan([loops[k] for k in wc_idx], alphas[wc_idx], w_wc, ("p", "u1"), epsilons,
                              (gp.input_names, gp.output_names), unweight, curve_points, seed)
             if epsilons else None)
    stab_res, got = _run_sweeps(splan, pplan, [int(k) for k in wc_idx], progress, executor)
    stab = splan.sweeps([stab_res[i] for i in range(len(splan.jobs))])
    # which blocks limit the margin (robstab's info.Sensitivity), at the alpha and frequency where
    # the combined lower bound peaks
    comb = stab["combined"]
    k_c = int(np.argmax(comb.peak_lower))
    k_loop = int(np.flatnonzero(np.isclose(alphas, comb.alphas[k_c]))[0])
    sens = margin_sensitivity(loops[k_loop], [comb.critical_frequency[k_c]], seed=seed,
                              executor=executor)
    _progress(progress, "margin sensitivity at alpha = {:+.2f}, {:.4g} Hz: {}".format(
        comb.alphas[k_c], comb.critical_frequency[k_c] / (2 * np.pi),
        ", ".join(f"{n} {v:.0f} %" for n, v in sens.dominant(3))))
    perf = pplan.sweeps(got) if pplan is not None else {}
    sensing = None
    if G_sys is not None:
        _progress(progress, "virtual sensing (Fig. 18)")
        w_vs = 2 * np.pi * np.logspace(0, np.log10(200.0), 800)
        sensing = virtual_sensing(G_sys, K, weights.W_r, w_vs)
    summary = _summary(stab, perf, sensing, omega.size, alphas[wc_idx])
    summary["mu_sensitivity"] = {
        "alpha": float(comb.alphas[k_c]),
        "frequency_hz": float(comb.critical_frequency[k_c] / (2 * np.pi)),
        # percent decrease of the margin per percent wider range, largest first
        "percent": dict(sens.dominant(len(sens.percent))),
    }
    figures = {}
    if out_dir is not None:
        from .robust_figures import write_robust_figures

        figures = write_robust_figures(Path(out_dir), stab, perf, sensing, formats=figure_formats)
    return RobustAnalysis(stability=stab, performance=perf, sensing=sensing, summary=summary,
                          figures=figures)
