"""The multi-model objective ``max_i ||F_l(P_i, K(alpha_i))||_inf`` and its subgradient.

Also the stabilisation objective ``max_i max Re eig(Acl_i)``. Both work on the parameter vector of
a :class:`~flexreshape.synthesis.tunable.TunableStateSpace` or
:class:`~flexreshape.synthesis.tunable.AffineLPV` and share the closed-loop algebra of
``closed_loop.py``. An optional pole-region requirement
(:class:`~flexreshape.synthesis.poles.PoleRequirement`) joins the maximum as one more normalised
function of the closed loops (its value ``<= 1`` when met, as the norms). Plants of equal dimensions are stacked so that the closed-loop matrices and the
stability test (eigenvalues) of all of them are computed by batched numpy calls; the H-infinity
norm of each closed loop is one call of SLICOT ``AB13DD``; the gradient is formed only for the
plants that attain the maximum (within ``active_tol``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .certified import certified_max
from .closed_loop import (
    AugmentedPlant,
    ModalLoop,
    abscissa_gradient,
    closed_loop_matrices,
    hinf_below,
    hinf_peak,
    local_peaks,
    near_peaks,
    same_frequency,
    sigma_gradient,
    sigma_pieces,
    track_peak,
)
from .tunable import AffineLPV, TunableStateSpace


@dataclass(frozen=True)
class Evaluation:
    """Objective details at one parameter vector.

    Attributes
    ----------
    value : float
        ``max_i gamma_i`` (``inf`` when a closed loop is not stable).
    gammas : ndarray
        H-infinity norm of each closed loop (``inf`` for unstable ones).
    peaks_rad_s : ndarray
        Peak frequency of each closed loop, rad/s (``inf``: feedthrough; ``nan``: unstable).
    abscissas : ndarray
        Spectral abscissa of each closed loop, rad/s.
    pole_value : float
        Largest normalised value of the pole-region requirement (``-inf`` without one); it is
        part of ``value``.
    """

    value: float
    gammas: np.ndarray
    peaks_rad_s: np.ndarray
    abscissas: np.ndarray
    pole_value: float = -np.inf


class MultiModelObjective:
    """``theta -> (max_i gamma_i, subgradient)`` over a list of plants (optionally with alphas).

    Parameters
    ----------
    plants : sequence of AugmentedPlant
        Augmented for the controller order.
    tunable : TunableStateSpace or AffineLPV
    alphas : ndarray or None
        Scheduling value per plant (required for ``AffineLPV``).
    stability_margin : float
        A closed loop counts as stable when its spectral abscissa is below ``-stability_margin``
        (rad/s).
    tol : float
        Relative accuracy of each norm (``AB13DD``).
    active_tol : float
        Plants within ``active_tol * max`` of the max contribute to the subgradient (averaged), which
        makes the direction less sensitive to which of two nearly equal peaks is reported.
    warm_start : bool
        With ``active_tol = 0``, evaluate the max by :func:`~flexreshape.synthesis.certified.
        certified_max` from the peak frequencies of the last evaluation (one Hamiltonian
        eigenvalue test for most plants) instead of one ``AB13DD`` call per plant; the value is
        certified to the same relative ``tol``.
    worker : LevelSetWorker, optional
        With ``warm_start``, runs part of those eigenvalue tests in a second process (the
        values are the same, bit for bit).
    poles : PoleRequirement, optional
        A pole-region requirement on the same plants: its value (largest normalised value of a
        covered pole) joins the maximum, its gradient (from the eigenvectors of that pole) the
        subgradient when it is the max.
    """

    def __init__(self, plants, tunable, alphas=None, *, stability_margin=1e-7, tol=1e-7,
                 active_tol=0.0, warm_start=False, worker=None, poles=None):
        self.plants = list(plants)
        self.tunable = tunable
        self.alphas = None if alphas is None else np.asarray(alphas, dtype=float)
        self.stability_margin = float(stability_margin)
        self.tol = float(tol)
        self.active_tol = float(active_tol)
        self.warm_start = bool(warm_start)
        self.worker = worker
        self.poles = poles
        self.n_evaluations = 0
        self.n_certified_fallbacks = 0
        self._order = np.arange(len(self.plants))
        # peak frequency of each plant at the last full evaluation: sigma_max there is a cheap
        # lower bound of the norm at a nearby point (rad/s; nan until known)
        self._peaks = np.full(len(self.plants), np.nan)
        # plants with equal state dimension are stacked for the batched closed-loop algebra
        self._groups = []
        sizes = np.array([p.Abar.shape[0] for p in self.plants])
        for n in np.unique(sizes):
            idx = np.flatnonzero(sizes == n)
            stack = {name: np.stack([getattr(self.plants[i], name) for i in idx])
                     for name in ("Abar", "B1bar", "B2bar", "C1bar", "C2bar", "D11", "D12bar",
                                  "D21bar")}
            self._groups.append((idx, stack))

    def controller_matrices(self, theta: np.ndarray) -> np.ndarray:
        """Packed controller matrix per plant, shape ``(n_plants, rows, cols)``."""
        if isinstance(self.tunable, AffineLPV):
            t0, t1 = self.tunable.split(theta)
            K0 = self.tunable.K0.matrix(t0)
            K1 = self.tunable.K1.matrix(t1)
            return K0[None] + self.alphas[:, None, None] * K1[None]
        return np.broadcast_to(self.tunable.matrix(theta), (len(self.plants),) + self.tunable.shape)

    def closed_loops(self, theta: np.ndarray):
        """Per-plant lists ``(Acl, Bcl, Ccl, Dcl)`` and the spectral abscissas (ndarray)."""
        K = self.controller_matrices(theta)
        m = len(self.plants)
        Acl, Bcl, Ccl, Dcl = [None] * m, [None] * m, [None] * m, [None] * m
        absc = np.empty(m)
        for idx, S in self._groups:
            Kg = K[idx]
            KC = Kg @ S["C2bar"]
            KD = Kg @ S["D21bar"]
            A = S["Abar"] + S["B2bar"] @ KC
            B = S["B1bar"] + S["B2bar"] @ KD
            C = S["C1bar"] + S["D12bar"] @ KC
            D = S["D11"] + S["D12bar"] @ KD
            if not A.shape[-1]:
                absc[idx] = -np.inf
            else:
                # a runaway line-search step can overflow the closed-loop matrices: such a point is
                # infeasible (abscissa +inf), not an error of the eigenvalue solver
                ok = np.all(np.isfinite(A), axis=(-2, -1))
                a = np.full(len(idx), np.inf)
                if ok.any():
                    a[ok] = np.max(np.linalg.eigvals(A[ok]).real, axis=-1)
                absc[idx] = a
            for j, i in enumerate(idx):
                Acl[i], Bcl[i], Ccl[i], Dcl[i] = A[j], B[j], C[j], D[j]
        return Acl, Bcl, Ccl, Dcl, absc

    def pole_value(self, theta: np.ndarray) -> tuple[float, int]:
        """``(value, plant)`` of the pole-region requirement (``(-inf, -1)`` without one)."""
        if self.poles is None:
            return -np.inf, -1
        return self.poles.value(self.controller_matrices(theta))

    def pole_pieces(self, theta: np.ndarray, level: float) -> list:
        """``(value, plant, eigenvalue, dvalue/dtheta)`` of every covered pole at or above
        ``level``, highest first (empty without a requirement)."""
        if self.poles is None:
            return []
        return [(v, i, lam, self._pick(G, i))
                for v, i, lam, G in self.poles.pieces(self.controller_matrices(theta), level)]

    def _pick(self, G: np.ndarray, i: int) -> np.ndarray:
        if isinstance(self.tunable, AffineLPV):
            return self.tunable.pick(G, self.alphas[i])
        return self.tunable.pick(G)

    def evaluate(self, theta: np.ndarray) -> Evaluation:
        """Norms, peaks and abscissas of all closed loops (no gradient)."""
        Acl, Bcl, Ccl, Dcl, absc = self.closed_loops(theta)
        gam = np.full(len(self.plants), np.inf)
        peak = np.full(len(self.plants), np.nan)
        for i in range(len(self.plants)):
            if absc[i] < -self.stability_margin:
                gam[i], peak[i] = hinf_peak(Acl[i], Bcl[i], Ccl[i], Dcl[i], self.tol)
        fp = self.pole_value(theta)[0]
        return Evaluation(float(max(np.max(gam), fp)), gam, peak, absc, fp)

    def __call__(self, theta: np.ndarray, bound: float = np.inf):
        """``(f, g)`` with ``f = max_i gamma_i`` (``inf`` if any closed loop is unstable).

        With a finite ``bound`` (a line search's sufficient-decrease level) the evaluation stops
        as soon as ``f >= bound`` is certain and returns a lower bound of ``f`` that reaches
        ``bound`` with ``g = None`` (enough to reject the trial step): first ``sigma_max`` at each
        plant's peak frequency of the last full evaluation (one complex solve each; the peaks of
        a nearby point move little), then the norms in decreasing order of their last values.
        This saves most norm computations on rejected steps. The pole-region value (a few small
        eigenvalue problems) is computed first.
        """
        self.n_evaluations += 1
        Acl, Bcl, Ccl, Dcl, absc = self.closed_loops(theta)
        if np.any(absc >= -self.stability_margin):
            return np.inf, None
        fp = self.pole_value(theta)[0]
        if fp >= bound:
            return fp, None
        if self.warm_start and self.active_tol == 0.0:
            return self._certified_call(theta, bound, Acl, Bcl, Ccl, Dcl, fp)
        gam = np.empty(len(self.plants))
        peak = np.empty(len(self.plants))
        for i in self._order:
            gam[i], peak[i] = hinf_peak(Acl[i], Bcl[i], Ccl[i], Dcl[i], self.tol)
            if gam[i] >= bound:
                return float(gam[i]), None
        self._order = np.argsort(-gam)
        self._peaks = peak
        fmax = float(max(np.max(gam), fp))
        active = np.flatnonzero(gam >= fmax * (1.0 - self.active_tol))
        g = np.zeros(theta.size)
        for i in active:
            _, G = sigma_gradient(self.plants[i], Acl[i], Bcl[i], Ccl[i], Dcl[i], peak[i])
            g += self._pick(G, i)
        n_active = active.size
        if fp >= fmax * (1.0 - self.active_tol):
            g += self.pole_pieces(theta, fp)[0][3]
            n_active += 1
        return fmax, g / n_active

    def _certified_call(self, theta, bound, Acl, Bcl, Ccl, Dcl, fp=-np.inf):
        """``__call__`` by :func:`~flexreshape.synthesis.certified.certified_max` from the last
        peaks: the max is certified to ``tol``, the other plants only below it; ``fp`` is the
        pole-region value, which wins when it is larger than the norms."""
        loops = list(zip(Acl, Bcl, Ccl, Dcl, strict=True))
        res = certified_max(loops, [[w] for w in self._peaks], self.tol, bound, worker=self.worker)
        self.n_certified_fallbacks += res.fallbacks
        if res.exceeded:
            return res.value, None
        self._order = np.argsort(-res.lower)
        self._peaks = res.frequencies
        if fp > res.value:
            return fp, self.pole_pieces(theta, fp)[0][3]
        i = res.index
        _, G = sigma_gradient(self.plants[i], Acl[i], Bcl[i], Ccl[i], Dcl[i], res.frequency)
        return res.value, self._pick(G, i)

    def bundle(self, theta: np.ndarray, eps: float = 1e-3, max_plants: int = 8) -> np.ndarray:
        """Subgradients at every eps-active peak of every eps-active plant, shape ``(n, k)``.

        The Clarke subdifferential of ``max_i ||T_i||_inf`` at a kink is the convex hull of the
        gradients of ``sigma_max`` at all active peaks of all active plants (Apkarian & Noll 2006,
        §3); the peaks come from :func:`~flexreshape.synthesis.closed_loop.near_peaks`. Used when
        BFGS stalls; at most ``max_plants`` plants (the largest norms) are included, because a peak
        search costs far more than one norm.
        """
        Acl, Bcl, Ccl, Dcl, absc = self.closed_loops(theta)
        gp = [hinf_peak(Acl[i], Bcl[i], Ccl[i], Dcl[i], self.tol) for i in range(len(self.plants))]
        gam = np.array([g for g, _ in gp])
        fmax = max(float(gam.max()), self.pole_value(theta)[0])
        cols = [g for _, _, _, g in self.pole_pieces(theta, fmax * (1.0 - eps))]
        active = np.flatnonzero(gam >= fmax * (1.0 - eps))
        for i in active[np.argsort(-gam[active])][:max_plants]:
            for w in near_peaks(Acl[i], Bcl[i], Ccl[i], Dcl[i], gp[i][0], gp[i][1], eps):
                _, G = sigma_gradient(self.plants[i], Acl[i], Bcl[i], Ccl[i], Dcl[i], w)
                cols.append(self._pick(G, i))
        return np.array(cols).T


class AbscissaObjective:
    """``theta -> (max_i max Re eig(Acl_i), subgradient)``: minimised to find a stabilising start."""

    def __init__(self, objective: MultiModelObjective):
        self.obj = objective

    def __call__(self, theta: np.ndarray, bound: float = np.inf):
        Acl, _, _, _, absc = self.obj.closed_loops(theta)
        i = int(np.argmax(absc))
        if not np.isfinite(absc[i]):
            return np.inf, None  # overflowed closed loop: reject the step
        a, G = abscissa_gradient(self.obj.plants[i], Acl[i])
        return a, self.obj._pick(G, i)


def plant_closed_loop(plant: AugmentedPlant, tunable, theta, alpha=None):
    """``(Acl, Bcl, Ccl, Dcl)`` of one plant (for tests and verification)."""
    if isinstance(tunable, TunableStateSpace):
        K = tunable.matrix(theta)
    else:
        K = tunable.matrix(theta, alpha)
    return closed_loop_matrices(plant, K)


@dataclass(frozen=True, eq=False)
class PeakState:
    """Everything the minimax step needs at one accepted point: the true max ``f``, per-plant norms
    and ``AB13DD`` peaks (``nan`` for plants only certified below the active level), the closed
    loops and (filled lazily) their modal forms; ``theta`` (physical parameters) and the pole-region
    value ``pole_value`` (``-inf`` without a requirement) for the pole pieces."""

    f: float
    gammas: np.ndarray
    peaks_rad_s: np.ndarray
    loops: tuple
    modal: dict
    theta: np.ndarray | None = None
    pole_value: float = -np.inf


class PeakPieces:
    """The multi-model H-infinity objective as a max of smooth pieces, for :func:`minimax.minimax`.

    A piece is a pair ``(plant i, frequency w)``: ``x -> sigma_max(T_i(x, jw))`` with ``w`` the
    local peak of ``sigma_max`` that it tracks. The pieces at a point are the local peaks within
    ``plant_tol * f`` of the max ``f`` of every plant whose norm is within ``plant_tol * f`` of
    ``f`` (at most ``max_per_plant`` per plant), always including the ``AB13DD`` peak. With a
    pole-region requirement, every covered pole whose value is within ``plant_tol * f`` of ``f`` is
    a piece as well, labelled ``("poles", plant, eigenvalue)`` and tracked to the nearest covered
    pole at the next point. Works on the scaled parameters ``x = theta / scale``.

    Parameters
    ----------
    objective : MultiModelObjective
    scale : ndarray
        ``theta = scale * x``.
    plant_tol : float
        Relative width of the active set (plants and peaks).
    max_per_plant : int
    """

    def __init__(self, objective: MultiModelObjective, scale: np.ndarray, *,
                 plant_tol: float = 0.05, max_per_plant: int = 4):
        self.obj = objective
        self.scale = np.asarray(scale, dtype=float)
        self.plant_tol = float(plant_tol)
        self.max_per_plant = int(max_per_plant)
        self._last = None           # per-plant norm (or certified bound) at the last point
        self._last_f = np.inf

    def evaluate(self, x: np.ndarray, bound: float = np.inf, probes=()):
        """``(PeakState, None)``, or ``(None, label)`` once ``f(x) >= bound`` is certain.

        Rejection is decided as cheaply as possible: an unstable closed loop, then
        ``sigma_max`` at the probe pieces' frequencies (each a lower bound of that plant's norm),
        then the norms in decreasing order of their last values.
        """
        obj = self.obj
        obj.n_evaluations += 1
        theta = self.scale * x
        Acl, Bcl, Ccl, Dcl, absc = obj.closed_loops(theta)
        if np.any(absc >= -obj.stability_margin):
            return None, ("stability", int(np.argmax(absc)))
        fp, ip = obj.pole_value(theta)
        if fp >= bound:
            top = obj.pole_pieces(theta, fp)
            return None, ("poles", int(ip), top[0][2]) if top else None
        if np.isfinite(bound):
            for lab in probes:
                i, w = lab[0], lab[1]
                if i in ("stability", "poles"):
                    continue
                s = _sigma_at(Acl[i], Bcl[i], Ccl[i], Dcl[i], w)
                if s >= bound:
                    return None, (i, w)
        m = len(obj.plants)
        gam, peak = np.full(m, np.nan), np.full(m, np.nan)
        upper = np.empty(m)
        fmax = fp  # f >= the pole value, so plants certified below it are inactive
        for i in obj._order:
            # a plant that was well below the max last time is only certified below the active
            # level (one Hamiltonian eigenvalue test instead of an AB13DD iteration)
            if self._last is not None and self._last[i] < (1.0 - 2.0 * self.plant_tol) * \
                    self._last_f and np.isfinite(fmax):
                level = (1.0 - self.plant_tol) * min(fmax, bound)
                if hinf_below(Acl[i], Bcl[i], Ccl[i], Dcl[i], level):
                    upper[i] = level
                    continue
            gam[i], peak[i] = hinf_peak(Acl[i], Bcl[i], Ccl[i], Dcl[i], obj.tol)
            upper[i] = gam[i]
            fmax = max(fmax, gam[i])
            if gam[i] >= bound:
                return None, (int(i), float(peak[i]))
        self._last, self._last_f = upper, fmax
        obj._order = np.argsort(-upper)
        return PeakState(float(fmax), gam, peak, tuple(zip(Acl, Bcl, Ccl, Dcl, strict=True)),
                         {}, theta, fp), None

    def _modal(self, state: PeakState, i: int) -> ModalLoop:
        if i not in state.modal:
            state.modal[i] = ModalLoop.of(*state.loops[i])
        return state.modal[i]

    def _gradients(self, state: PeakState, i: int, w: float) -> list:
        return [(v, self.scale * self.obj._pick(G, i))
                for v, G in sigma_pieces(self.obj.plants[i], *state.loops[i], w)]

    @staticmethod
    def _labels(i, w, n):
        """Labels of the pieces of one peak: ``(i, w)`` for the top singular pair, ``(i, w, k)``
        for the pieces of a (nearly) double singular value."""
        return [(i, w)] + [(i, w, k) for k in range(1, n)]

    def pieces(self, state: PeakState, tracked=()):
        """Values ``F``, gradients ``G`` (columns) and labels of the active pieces at ``state``."""
        level = state.f * (1.0 - self.plant_tol)
        F, cols, labels = [], [], []

        def add(i, w):
            if (i, w) in labels:
                return
            items = self._gradients(state, i, w)
            for (v, g), lab in zip(items, self._labels(i, w, len(items)), strict=True):
                F.append(v)
                cols.append(g)
                labels.append(lab)
        # pieces tracked from the last point stay while within 4x the active band: pieces added as
        # cutting planes often sit just below the band and would otherwise be rediscovered by a
        # failed trial step at every iteration. Stability pieces serve only the iteration whose
        # trial step left the domain: kept, they pin the iterates near the boundary (measured on
        # the design problem).
        keep = state.f * (1.0 - 4.0 * self.plant_tol)
        active = set(np.flatnonzero(state.gammas >= level).tolist())
        main = [lab for lab in tracked if len(lab) == 2 and lab[0] != "stability"]
        for i, w in main:
            if i not in active:
                w = float(track_peak(self._modal(state, i), w))
                if _sigma_at(*state.loops[i], w) >= keep:
                    add(i, w)
        for i in sorted(active):
            i = int(i)
            extra = [state.peaks_rad_s[i]] + [w for j, w in main if j == i]
            found = local_peaks(self._modal(state, i), level, extra, max_peaks=self.max_per_plant)
            ws = [float(w) for w, _ in found]
            wp = float(state.peaks_rad_s[i])
            if not any(same_frequency(w, wp, 1e-5) for w in ws):
                ws.append(wp)
            for w in ws:
                add(i, w)
        if state.pole_value >= keep:
            found = self.obj.pole_pieces(state.theta, keep)
            tracked_poles = [lab for lab in tracked if lab[0] == "poles"]
            for v, i, lam, g in found:
                near = any(lab[1] == i and abs(lab[2] - lam) <= 0.05 * max(1.0, abs(lam))
                           for lab in tracked_poles)
                if v >= level or near:
                    F.append(v)
                    cols.append(self.scale * g)
                    labels.append(("poles", int(i), lam))
        return np.array(F), np.array(cols).T, labels

    def piece(self, state: PeakState, label, existing=()):
        """One piece at ``state``, its frequency tracked from ``label``'s to the nearby peak.

        When the tracked peak is (within a relative ``1e-4``) the frequency of one of the
        ``existing`` labels of the same plant, that label is returned: the same peak must not
        enter the model twice under two labels.
        """
        i, w = label[0], label[1]
        if i == "stability":
            return self._stability_piece(state, w)
        if i == "poles":
            return self._pole_piece(state, w, label[2], existing)
        k = label[2] if len(label) == 3 else 0
        w = float(track_peak(self._modal(state, i), w))
        for lab in existing:
            j, q = lab[0], lab[1]
            if j == i and same_frequency(q, w, 1e-4):
                w = q
                break
        items = self._gradients(state, i, w)
        if k >= len(items):          # the double singular value has split: its top piece
            k = 0
        v, g = items[k]
        return v, g, self._labels(i, w, len(items))[k]

    def _pole_piece(self, state: PeakState, i: int, lam: complex, existing=()):
        """The covered pole of plant ``i`` nearest ``lam`` as a piece (``(0, 0, label)`` when the
        plant has no covered pole left: no cutting plane)."""
        obj = self.obj
        got = obj.poles.nearest(obj.controller_matrices(state.theta)[i], i, lam)
        if got is None:
            return 0.0, np.zeros(self.scale.size), ("poles", int(i), lam)
        v, mu, G = got
        for lab in existing:
            if lab[0] == "poles" and lab[1] == i and abs(lab[2] - mu) <= 1e-4 * max(1.0, abs(mu)):
                mu = lab[2]
                break
        return v, self.scale * obj._pick(G, i), ("poles", int(i), mu)

    def _stability_piece(self, state: PeakState, i: int):
        """The stability of closed loop ``i`` as a piece of the max.

        The norms need not grow near the stability boundary (a closed-loop pole can be nearly
        uncontrollable from ``w`` or unobservable from ``z``), so a step of the QP can leave the
        domain although every norm piece predicts a decrease. With ``a`` the spectral abscissa and
        ``da`` its gradient, the piece ``f / 2 + (f / |a|) da' d`` exceeds ``f`` (so it is active
        in the QP, whose optimum has ``t < f``) exactly when the linearised step would move the
        rightmost pole more than half-way to the imaginary axis.
        """
        a, G = abscissa_gradient(self.obj.plants[i], state.loops[i][0])
        g = self.scale * self.obj._pick(G, i)
        weight = state.f / max(abs(a), 1e-300)
        return 0.5 * state.f, weight * g, ("stability", int(i))


def _sigma_at(Acl, Bcl, Ccl, Dcl, w):
    """``sigma_max(T(jw))`` by one complex solve (a lower bound of the H-infinity norm)."""
    if not np.isfinite(w):
        return float(np.linalg.norm(Dcl, 2))
    T = Dcl + Ccl @ np.linalg.solve(1j * w * np.eye(Acl.shape[0]) - Acl, Bcl.astype(complex))
    return float(np.linalg.norm(T, 2))
