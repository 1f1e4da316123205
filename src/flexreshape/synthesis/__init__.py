"""Structured and LPV controller synthesis by nonsmooth multi-model H-infinity optimisation.

Public API: :func:`hinfstruct` (the synthesis), :class:`StructuredDesign` (its result),
:class:`TunableStateSpace`, :func:`static_gain`, :class:`AffineLPV` (the tunable blocks),
:class:`LPVStateSpace` (a tuned ``K0 + alpha K1``), :func:`pattern_mask`, :class:`PoleRegion` (a
pole-region requirement) and :class:`PlantPoles` (its value at a tuned controller).
"""

from .hinfstruct import LPVStateSpace, Progress, StartRecord, StructuredDesign, hinfstruct
from .poles import PlantPoles, PoleRegion
from .tunable import AffineLPV, TunableStateSpace, pattern_mask, static_gain

__all__ = [
    "AffineLPV",
    "LPVStateSpace",
    "PlantPoles",
    "PoleRegion",
    "Progress",
    "StartRecord",
    "StructuredDesign",
    "TunableStateSpace",
    "hinfstruct",
    "pattern_mask",
    "static_gain",
]
