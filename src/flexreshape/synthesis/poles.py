"""Pole-region requirement of the structured synthesis (systune's ``TuningGoal.Poles``).

A :class:`PoleRegion` asks every *covered* closed-loop pole ``lambda`` for a minimum decay rate
``-Re lambda >= min_decay``, a minimum damping ratio ``-Re lambda / |lambda| >= min_damping`` and a
maximum natural frequency ``|lambda| <= max_frequency``. Its normalised value is the factor by which the worst covered pole
misses its bounds,

    v(K) = max over covered lambda of max(min_decay / (-Re lambda),
                                          min_damping / zeta(lambda),
                                          |lambda| / max_frequency)

(each term present only when its bound is set; ``+inf`` for a pole with ``Re lambda >= 0``), so
that ``v <= 1`` exactly when every covered pole lies in the region, as ``gamma <= 1`` for the
H-infinity requirements, and ``v = 2`` when the slowest pole decays half as fast as asked. ``v`` is
a spectral-abscissa-type function: locally the maximum of smooth functions of simple eigenvalues,
whose
gradients with respect to the controller come from the left and right eigenvectors,
``d lambda = y^H B2bar dK C2bar x / (y^H x)`` (the derivative of
:func:`~flexreshape.synthesis.closed_loop.abscissa_gradient`). In :func:`hinfstruct` it is one
more piece of the minimised maximum (a soft requirement in ``systune``'s sense, normalised like
the norms): ``max(max_i gamma_i, max_j v_j) < 1`` means that both are met.

Which poles are covered. The closed loop ``F_l(P, K)`` of a generalized plant has, besides the
poles that the controller moves, the poles of the modes of ``P`` that are uncontrollable from the
control inputs ``u`` or unobservable from the measurements ``y`` (a reference model ``H(alpha)``
outside the loop, the weights, the disconnected uncertainty states of a nominal realisation): they
are closed-loop poles for every ``K``. The requirement covers the poles of the loop of ``K`` with a
minimal realisation of the control channel ``P22`` (``u -> y``; SLICOT ``TB01PD`` through
``control.minreal`` with tolerance ``fixed_tol``) whose natural frequency lies in ``band``; the
removed modes are the *fixed* poles, reported by :func:`pole_report`. A fixed pole in the band that
violates the region is a certificate that no controller meets the region on the whole closed loop.

References
----------
P. Apkarian, P. Gahinet and C. Buhr, "Multi-model, multi-objective tuning of fixed-structure
controllers", ECC 2014 (the normalised soft and hard requirements of systune).
J. V. Burke, A. S. Lewis and M. L. Overton, "Optimizing matrix stability", Proc. AMS 129 (2001)
(the spectral abscissa and its subgradient).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg

from ..errors import ArgumentError, DimensionError
from .closed_loop import AugmentedPlant, augment, eigenvalue_sensitivity, partition


@dataclass(frozen=True)
class PoleRegion:
    """A region of the complex plane for the covered closed-loop poles.

    Parameters
    ----------
    min_decay : float
        Least decay rate ``-Re lambda`` (1/s); 0: no bound.
    min_damping : float in [0, 1)
        Least damping ratio ``-Re lambda / |lambda|``; 0: no bound.
    max_frequency : float
        Largest natural frequency ``|lambda|`` (rad/s); ``inf``: no bound.
    band : (float, float)
        Natural frequencies ``lo <= |lambda| <= hi`` (rad/s) of the poles the region applies to;
        ``(0, inf)``: every pole.

    Raises
    ------
    ArgumentError
        A negative or non-finite bound, a damping outside [0, 1), a band that is not
        ``0 <= lo < hi``, or no bound at all.
    """

    min_decay: float = 0.0
    min_damping: float = 0.0
    max_frequency: float = np.inf
    band: tuple = (0.0, np.inf)

    def __post_init__(self):
        who = "PoleRegion"
        if not (np.isscalar(self.min_decay) and np.isfinite(self.min_decay) and self.min_decay >= 0):
            raise ArgumentError(f"{who}: min_decay must be a finite number >= 0 (1/s), "
                                f"got {self.min_decay!r}")
        if not (np.isscalar(self.min_damping) and 0 <= self.min_damping < 1):
            raise ArgumentError(f"{who}: min_damping must lie in [0, 1), got {self.min_damping!r}")
        if not (np.isscalar(self.max_frequency) and self.max_frequency > 0):
            raise ArgumentError(f"{who}: max_frequency must be > 0 (rad/s, inf: no bound), "
                                f"got {self.max_frequency!r}")
        band = tuple(float(b) for b in np.ravel(self.band))
        if len(band) != 2 or not (0 <= band[0] < band[1]) or np.isnan(band[1]):
            raise ArgumentError(f"{who}: band must be (lo, hi) with 0 <= lo < hi (rad/s), "
                                f"got {self.band!r}")
        object.__setattr__(self, "band", band)
        if self.min_decay == 0 and self.min_damping == 0 and not np.isfinite(self.max_frequency):
            raise ArgumentError(f"{who}: sets no bound (min_decay, min_damping and max_frequency "
                                f"are all off)")

    def covers(self, lam: np.ndarray) -> np.ndarray:
        """Whether each eigenvalue's natural frequency lies in :attr:`band`."""
        m = np.abs(np.asarray(lam))
        return (m >= self.band[0]) & (m <= self.band[1])

    def values(self, lam: np.ndarray) -> np.ndarray:
        """Normalised value of each eigenvalue (``<= 1``: in the region; the band is not applied)."""
        lam = np.asarray(lam, dtype=complex)
        return self._terms(lam)[0]

    def _terms(self, lam):
        """``(v, dv/dRe, dv/dIm)`` per eigenvalue: the largest of the set terms and its gradient."""
        re, im = lam.real, lam.imag
        mod = np.maximum(np.abs(lam), 1e-300)
        stable = re < 0
        r = np.where(stable, re, -1.0)  # placeholder where the value is +inf
        cands = []
        if self.min_decay > 0:
            s = self.min_decay
            # v = s / (-re): dv/dre = s / re^2
            cands.append((np.where(stable, -s / r, np.inf), s / (r * r), np.zeros(re.shape)))
        if self.min_damping > 0:
            z = self.min_damping
            # v = z / zeta = -z |lambda| / re: dv/dre = z (|lambda|^2 - re^2) / (|lambda| re^2),
            # dv/dim = -z im / (|lambda| re)
            cands.append((np.where(stable, -z * mod / r, np.inf), z * im * im / (mod * r * r),
                          -z * im / (mod * r)))
        if np.isfinite(self.max_frequency):
            w = self.max_frequency
            cands.append((mod / w, re / (mod * w), im / (mod * w)))
        v = np.stack([c[0] for c in cands])
        k = np.argmax(v, axis=0)
        pick = np.arange(re.size)
        return (v[k, pick], np.stack([c[1] for c in cands])[k, pick],
                np.stack([c[2] for c in cands])[k, pick])


def control_loop(P: control.StateSpace, nmeas: int, ncon: int, order: int, fixed_tol: float = 0.0):
    """``(loop, fixed)``: the controller's loop with a minimal ``P22`` of ``P``, and the fixed poles.

    ``loop`` is an :class:`~flexreshape.synthesis.closed_loop.AugmentedPlant` of the minimal
    realisation of ``P22 = (A, B2, C2)`` (``control.minreal``, SLICOT ``TB01PD``, tolerance
    ``fixed_tol``; 0: SLICOT's default) with one dummy performance channel, so that
    ``loop.Abar + loop.B2bar @ Kbar @ loop.C2bar`` is the state matrix of the loop of ``P22`` and
    the packed controller ``Kbar`` (``u = K y``). ``fixed`` holds the eigenvalues of ``A`` that the
    reduction removed: the modes uncontrollable from ``u`` or unobservable from ``y``, which are
    poles of ``F_l(P, K)`` for every ``K`` (matched by nearest eigenvalue, so a removed mode that
    repeats a kept one is listed once).
    """
    A, _, B2, _, C2, *_ = partition(P, nmeas, ncon)
    G = control.ss(A, B2, C2, np.zeros((nmeas, ncon)))
    Gm = control.minreal(G, tol=fixed_tol if fixed_tol > 0 else None, verbose=False)
    n = Gm.nstates
    Am = np.asarray(Gm.A).reshape(n, n)
    Bm = np.asarray(Gm.B).reshape(n, ncon)
    Cm = np.asarray(Gm.C).reshape(nmeas, n)
    full = list(np.linalg.eigvals(A)) if A.shape[0] else []
    for mu in (np.linalg.eigvals(Am) if n else []):
        full.pop(int(np.argmin(np.abs(np.array(full) - mu))))
    Ploop = control.ss(Am, np.hstack([np.zeros((n, 1)), Bm]), np.vstack([np.zeros((1, n)), Cm]),
                       np.zeros((1 + nmeas, 1 + ncon)))
    if n == 0:
        Ploop = control.ss([], [], [], np.zeros((1 + nmeas, 1 + ncon)))
    return augment(Ploop, nmeas, ncon, order), np.array(full, dtype=complex)


def region_pieces(loop: AugmentedPlant, Kbar: np.ndarray, region: PoleRegion, level: float = -np.inf):
    """The covered poles of ``loop`` closed by ``Kbar`` whose value reaches ``level``, as pieces.

    Returns
    -------
    list of (value, eigenvalue, G)
        One entry per covered eigenvalue with ``Im >= 0`` (a conjugate pair has one value) and value
        ``>= level``, highest first; ``G`` is ``d value / d Kbar`` (simple eigenvalue; at a
        defective one ``y^H x`` is floored as in ``abscissa_gradient``, a direction of the right
        sign).
    """
    Acl = loop.Abar + loop.B2bar @ Kbar @ loop.C2bar
    if Acl.shape[0] == 0:
        return []
    w, vl, vr = scipy.linalg.eig(Acl, left=True, right=True)
    v, dre, dim = region._terms(w)
    keep = region.covers(w) & (w.imag >= -1e-12 * np.maximum(1.0, np.abs(w))) & (v >= level)
    out = []
    for k in np.flatnonzero(keep)[np.argsort(-v[keep])]:
        G = np.real((dre[k] - 1j * dim[k]) * eigenvalue_sensitivity(loop, vr[:, k], vl[:, k]))
        out.append((float(v[k]), complex(w[k]), G))
    return out


class PoleRequirement:
    """The region of each covered plant, on the loops of :func:`control_loop`.

    Parameters
    ----------
    plants : sequence of control.StateSpace
        The generalized plants of the synthesis (``control.hinfsyn`` partition).
    regions : sequence of PoleRegion or None
        One per plant (None: the plant is not covered).
    nmeas, ncon, order : int
    fixed_tol : float
        Tolerance of the minimal realisation of ``P22`` (0: SLICOT's default).

    Raises
    ------
    DimensionError
        If ``regions`` does not have one entry per plant.
    """

    def __init__(self, plants, regions, nmeas: int, ncon: int, order: int, fixed_tol: float = 0.0):
        regions = list(regions)
        if len(regions) != len(plants):
            raise DimensionError(f"PoleRequirement: regions must hold one entry per plant "
                                 f"({len(plants)}), got {len(regions)}")
        for i, r in enumerate(regions):
            if r is not None and not isinstance(r, PoleRegion):
                raise ArgumentError(f"PoleRequirement: regions[{i}] must be a PoleRegion or None, "
                                    f"got {type(r).__name__}")
        self.regions = regions
        self.nmeas, self.ncon, self.order = nmeas, ncon, order
        self.covered = [i for i, r in enumerate(regions) if r is not None]
        self.loops, self.fixed = {}, {}
        for i in self.covered:
            self.loops[i], self.fixed[i] = control_loop(plants[i], nmeas, ncon, order, fixed_tol)

    def pieces(self, Kbars, level: float = -np.inf) -> list:
        """``(value, plant, eigenvalue, G)`` of every covered pole at or above ``level``, highest
        first; ``Kbars[i]`` is plant ``i``'s packed controller."""
        out = []
        for i in self.covered:
            out += [(v, i, lam, G) for v, lam, G in region_pieces(self.loops[i], Kbars[i],
                                                                  self.regions[i], level)]
        out.sort(key=lambda t: -t[0])
        return out

    def value(self, Kbars) -> tuple[float, int]:
        """``(max value, plant)`` over the covered plants (``-inf``, -1 when no pole is covered)."""
        best = (-np.inf, -1)
        for i in self.covered:
            loop = self.loops[i]
            Acl = loop.Abar + loop.B2bar @ Kbars[i] @ loop.C2bar
            if not np.all(np.isfinite(Acl)):
                return np.inf, i
            lam = np.linalg.eigvals(Acl) if Acl.shape[0] else np.zeros(0, complex)
            lam = lam[self.regions[i].covers(lam)]
            if lam.size:
                best = max(best, (float(np.max(self.regions[i].values(lam))), i))
        return best

    def nearest(self, Kbar, i: int, lam: complex):
        """``(value, eigenvalue, G)`` of plant ``i``'s covered pole nearest ``lam`` (None: none)."""
        found = region_pieces(self.loops[i], Kbar, self.regions[i])
        if not found:
            return None
        lam = complex(lam.real, abs(lam.imag))
        return min(found, key=lambda t: abs(t[1] - lam))


@dataclass(frozen=True)
class PlantPoles:
    """The pole region of one covered plant at the returned controller.

    Attributes
    ----------
    plant : int
        Index of the plant.
    region : PoleRegion
    value : float
        Largest normalised value of the covered poles (``<= 1``: all in the region; ``-inf``: no
        pole in the band).
    covered : ndarray
        The covered poles: those of ``control.feedback(P22_min, K, sign=+1)``, ``P22_min`` the
        minimal control channel of :func:`control_loop`, with natural frequency in the band.
    fixed : ndarray
        Fixed poles (modes of ``P`` uncontrollable from ``u`` or unobservable from ``y``) in the
        band.
    fixed_value : float
        Largest normalised value of those (``> 1``: no controller meets the region on the whole
        closed loop; ``-inf``: none in the band).
    """

    plant: int
    region: PoleRegion
    value: float
    covered: np.ndarray
    fixed: np.ndarray
    fixed_value: float


def pole_report(requirement: PoleRequirement, controllers) -> tuple:
    """:class:`PlantPoles` of each covered plant for the frozen ``controllers[i]`` (StateSpace).

    The covered poles are recomputed by ``control.feedback`` of the minimal control channel and
    the controller (positive feedback, ``u = K y``), not by the optimiser's packed algebra.
    """
    out = []
    for i in requirement.covered:
        loop, r = requirement.loops[i], requirement.regions[i]
        n = loop.n_states
        G = control.ss(loop.Abar[:n, :n], loop.B2bar[:n, loop.order:], loop.C2bar[loop.order:, :n],
                       np.zeros((requirement.nmeas, requirement.ncon)))
        cl = control.feedback(G, controllers[i], sign=1)
        lam = np.linalg.eigvals(np.asarray(cl.A)) if cl.nstates else np.zeros(0, complex)
        lam = lam[r.covers(lam)]
        fx = requirement.fixed[i]
        fx = fx[r.covers(fx)]
        out.append(PlantPoles(i, r, float(np.max(r.values(lam))) if lam.size else -np.inf, lam, fx,
                              float(np.max(r.values(fx))) if fx.size else -np.inf))
    return tuple(out)
