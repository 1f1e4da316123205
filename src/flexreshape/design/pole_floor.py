"""The settling requirement of the design as a pole region: a decay floor scaled by ``H(alpha)``.

The paper's requirements (eq. 27) bound the weighted tracking error in the frequency domain; they
do not ask the loop for the settling speed of Fig. 19, and on the twin they allow a slow first-mode
pole where ``H(alpha)`` decays fast (docs/design.md, "Settling and the pole floor"). A
:class:`DecayFloor` adds that request to the multi-model problem: at each of its alphas, the
covered closed-loop poles (those that ``K(alpha)`` moves, in the band, see
:mod:`flexreshape.synthesis.poles`) must decay at least ``fraction`` times as fast as the slowest
pole of ``H(alpha)`` in the same band, ``-Re lambda >= fraction * sigma_H(alpha)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ArgumentError
from ..synthesis.poles import PlantPoles, PoleRegion

__all__ = ["DecayFloor", "pole_summary"]


@dataclass(frozen=True)
class DecayFloor:
    """A decay-rate floor on the design loops' poles, per alpha a fraction of ``H(alpha)``'s own.

    Parameters
    ----------
    alphas : sequence of float in [-1, 1]
        The alphas whose design plants (grid and stability plants at exactly these values) carry
        the requirement; empty: none.
    fraction : float > 0
        Floor ``sigma_min(alpha) = fraction * sigma_H(alpha)``, ``sigma_H(alpha)`` the least decay
        rate ``-Re`` (1/s) of the poles of ``H(alpha)`` whose natural frequency lies in the band.
    band_hz : (float, float)
        Natural frequencies (Hz) of the poles the floor applies to (those of ``H(alpha)`` and of
        the loop alike).
    min_damping : float in [0, 1)
        A damping-ratio floor on the same poles as well (0: none).

    Raises
    ------
    ArgumentError
        Alphas outside [-1, 1], a fraction that is not positive, a band that is not
        ``0 <= lo < hi``, a damping outside [0, 1).
    """

    alphas: Sequence[float] = ()
    fraction: float = 0.75
    band_hz: tuple = (5.0, 25.0)
    min_damping: float = 0.0

    def __post_init__(self):
        who = "DecayFloor"
        a = np.asarray(self.alphas, dtype=float).ravel()
        if not np.all(np.isfinite(a)) or np.any(np.abs(a) > 1.0):
            raise ArgumentError(f"{who}: alphas must be values in [-1, 1], got {self.alphas!r}")
        object.__setattr__(self, "alphas", tuple(float(x) for x in a))
        if not (np.isscalar(self.fraction) and np.isfinite(self.fraction) and self.fraction > 0):
            raise ArgumentError(f"{who}: fraction must be a number > 0, got {self.fraction!r}")
        band = tuple(float(b) for b in np.ravel(self.band_hz))
        if len(band) != 2 or not (0 <= band[0] < band[1]):
            raise ArgumentError(f"{who}: band_hz must be (lo, hi) with 0 <= lo < hi (Hz), "
                                f"got {self.band_hz!r}")
        object.__setattr__(self, "band_hz", band)
        if not (np.isscalar(self.min_damping) and 0 <= self.min_damping < 1):
            raise ArgumentError(f"{who}: min_damping must lie in [0, 1), got {self.min_damping!r}")

    def floor(self, reference, alpha: float) -> float:
        """``fraction * sigma_H(alpha)`` (1/s).

        Raises
        ------
        ArgumentError
            If ``H(alpha)`` has no pole in the band.
        """
        lam = np.asarray(reference.eigenvalues(float(alpha)))
        w = 2 * np.pi * np.asarray(self.band_hz)
        lam = lam[(np.abs(lam) >= w[0]) & (np.abs(lam) <= w[1])]
        if lam.size == 0:
            raise ArgumentError(f"DecayFloor: H({alpha:g}) has no pole in band_hz {self.band_hz}")
        return float(self.fraction * np.min(-lam.real))

    def region(self, reference, alpha: float) -> PoleRegion:
        """The :class:`~flexreshape.synthesis.poles.PoleRegion` at ``alpha``."""
        return PoleRegion(min_decay=self.floor(reference, alpha), min_damping=self.min_damping,
                          band=tuple(2 * np.pi * b for b in self.band_hz))

    def regions(self, reference, plant_alphas) -> list:
        """One region (or None) per plant of alpha ``plant_alphas[i]``."""
        out = []
        for a in plant_alphas:
            hit = any(abs(float(a) - b) <= 1e-12 for b in self.alphas)
            out.append(self.region(reference, a) if hit else None)
        return out


def pole_summary(poles: Sequence[PlantPoles], plant_alphas) -> list:
    """JSON-ready records of :attr:`~flexreshape.synthesis.StructuredDesign.poles`: per covered
    plant its ``alpha``, ``floor_1_s``, ``value`` (``<= 1``: met), the slowest covered pole
    (``slowest_hz``, ``slowest_decay_1_s``) and the fixed poles in the band that violate it."""
    out = []
    for p in poles:
        lam = p.covered
        k = int(np.argmax(lam.real)) if lam.size else -1
        bad = p.fixed[p.region.values(p.fixed) > 1.0] if p.fixed.size else p.fixed
        out.append({
            "plant": int(p.plant), "alpha": float(plant_alphas[p.plant]),
            "floor_1_s": float(p.region.min_decay), "value": float(p.value), "met": bool(p.value <= 1.0),
            "slowest_hz": float(abs(lam[k]) / (2 * np.pi)) if k >= 0 else None,
            "slowest_decay_1_s": float(-lam[k].real) if k >= 0 else None,
            "fixed_violating": [[float(abs(q) / (2 * np.pi)), float(-q.real)] for q in bad
                                if q.imag >= 0]})
    return out
