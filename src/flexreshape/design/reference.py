"""Adaptable reference model H(alpha) (paper §3.1 item 3, eq. 22, Fig. 11).

H(alpha) keeps the input/output matrices ``B_i, C_i`` of the modal form (eq. 3) of the nominal
plant ``G_yu`` for its ``m`` modes up to ``f_max_hz`` (paper: 70 Hz, m = 4) and moves their
eigenvalues ``lambda_i = f_i(alpha) +- j g_i(alpha)`` affinely in ``alpha`` in [-1, 1].

Interpretation (recorded in docs/design.md): a mode that the paper changes "for alpha = -1" (or
"+1") takes its open-loop eigenvalue at the other end of the interval and the target eigenvalue at
the named end, with the eigenvalue interpolated linearly in between. This is the only affine
reading that keeps every frozen H(alpha) stable: extrapolating a 100x damping increase past the
open loop would put a pole in the right half-plane. A changed complex pair enters the state matrix
as ``alpha * [[df, dg], [-dg, df]]``, a rank-2 term, so each changed pair costs two repetitions of
alpha and the paper's three changed pairs give n_H = 6.

The modal form is identification's (:func:`flexreshape.ident.modal_form`, MATLAB ``canon``), the
same one that builds ``G_exp``. Within a 2 x 2 block the modal coordinates are fixed only up to a
scaled rotation, which commutes with every ``[[s, w], [-w, s]]`` block and hence with ``A0`` and
``A1``: the scaling that form chooses (equal input and output norms per mode) changes ``B_i, C_i``
but not the transfer function of any frozen ``H(alpha)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np

from flexreshape.errors import ArgumentError
from flexreshape.ident.modal import ModalForm, modal_form
from flexreshape.uncertain import UncertainSystem, UReal, uss

__all__ = [
    "ModalForm",
    "ModeTarget",
    "ReferenceModel",
    "esa_plate_modes",
    "modal_form",
    "paper_mode_targets",
    "reference_model",
]


def _check_statespace(sys, arg, *, allow_static=False):
    """A finite continuous-time StateSpace (a TransferFunction is converted), or an error naming the
    argument ``arg``."""
    if isinstance(sys, control.TransferFunction):
        sys = control.ss(sys)
    if not isinstance(sys, control.StateSpace):
        raise TypeError(f"{arg} must be a control.StateSpace or TransferFunction, got {type(sys).__name__}")
    if not control.isctime(sys):
        raise ArgumentError(f"{arg} must be continuous-time, got dt={sys.dt}")
    for name in "ABCD":
        if not np.all(np.isfinite(getattr(sys, name))):
            raise ArgumentError(f"{arg}.{name} contains NaN or Inf")
    if sys.nstates == 0 and not allow_static:
        raise ArgumentError(f"{arg} must have at least one state, got a static gain")
    return sys


@dataclass(frozen=True)
class ModeTarget:
    """How one mode of the reference model moves with alpha.

    Attributes
    ----------
    index : int
        Block index in the modal form (0 = lowest natural frequency).
    alpha_end : {-1, 1}
        The end of the alpha interval at which the target is reached. A mode may have one target
        at each end; at an end without a target it has its open-loop eigenvalue.
    damping_factor : float
        Target damping ratio divided by the open-loop one (> 0).
    frequency_hz : float or None
        Target natural frequency (Hz); None keeps the open-loop one.
    """

    index: int
    alpha_end: int
    damping_factor: float = 1.0
    frequency_hz: float | None = None


def esa_plate_modes():
    """The kinds of the ESA plate's FEM modes, from its structure file (computed once, ~1 s).

    Returns
    -------
    flexreshape.structure.StructureModes
        Of ``load_structure()`` (package data ``flexreshape/structures/esa_plate.toml``): first
        bending 10.24 Hz (target 14.0 Hz), actuator modes 33.5 and 36.5 Hz, torsion 45.3 Hz,
        second bending 62.4 Hz, band top 70.0 Hz.
    """
    global _ESA_MODES
    if _ESA_MODES is None:
        from flexreshape.structure import load_structure, structure_modes

        spec = load_structure()
        _ESA_MODES = structure_modes(spec.params, first_bending_raise=spec.first_bending_raise,
                                     band_top_ratio=spec.band_top_ratio)
    return _ESA_MODES


_ESA_MODES = None


def paper_mode_targets(frequencies_hz, damping=None, *, modes=None, cluster: float = 0.03,
                       first_mode_low: float = 50.0) -> tuple[ModeTarget, ...]:
    """The targets of paper §3.1 item 3 for modes classified by the structure's FEM modes.

    Each mode takes the kind of the structure's FEM mode nearest to it in log frequency
    (:meth:`~flexreshape.structure.StructureModes.kind_of`; kinds from the mode shapes,
    :func:`~flexreshape.structure.structure_modes`). The lowest mode (first bending) is damped
    100x and raised to ``modes.first_bending_target_hz`` at alpha = 1 (ESA plate: 14 Hz); actuator
    modes and bending modes above the first (ESA plate: ~35 Hz and the second bending, ~63 Hz) are
    damped 20x ("over an order of magnitude") at alpha = -1; torsion modes (ESA plate: ~45 Hz)
    and modes above ``modes.band_top_hz`` (ESA plate: 70 Hz) keep their open-loop values. On the ESA plate's modes this gives the targets of the paper's
    frequency bands (25-40 Hz and 55-70 Hz damped, 40-55 Hz kept) for every mode near a FEM mode;
    the kinds switch at the geometric means of neighbouring FEM frequencies (18.5, 40.6, 53.1 Hz)
    instead of 25, 40 and 55 Hz.

    The paper does not say where the first bending mode sits at alpha = -1. With its open-loop
    eigenvalue there, the affine path (eq. 22) passes, just above alpha = -1, through a resonance
    still almost as lightly damped as the plate's (0.05 % on the twin) but already moved in
    frequency: a sharp peak the plate does not have, which no controller within the effort bound
    can create. :func:`~flexreshape.design.performance_limit` proves it: on the twin's G_exp no
    LTI controller gets below 2.8 at alpha = -0.875 (docs/design.md). ``first_mode_low`` damps
    the first mode at alpha = -1 instead (at its open-loop frequency), as the paper's §4.2 reading
    of alpha = -1 ("the controller focuses more on dampening the first bending mode") suggests.

    A fit of a very lightly damped resonance can place several poles on it: the Hann window of
    the spectral estimate widens the peak of a mode damped below its frequency resolution, and the
    fit matches that biased shape with two or three close pairs (docs/ident.md). Such a cluster is
    one physical mode. Given ``damping``, every mode within ``cluster`` (relative) of the lowest
    frequency gets the first-bending target with one common target eigenvalue (100 times the
    largest damping of the cluster, at the target frequency), so that at alpha = 1 the cluster
    merges into a single pole whose residue is the sum of theirs (at alpha = -1 each keeps its own
    frequency).

    Parameters
    ----------
    frequencies_hz : array_like
        Natural frequencies (Hz) of the modal blocks kept in H, sorted.
    damping : array_like, optional
        Their damping ratios; needed to treat a cluster at the first bending mode as one mode.
        Without it only the lowest block is the first bending mode.
    modes : StructureModes, optional
        The structure's FEM modes and their kinds (:func:`flexreshape.structure.structure_modes`);
        default the ESA plate's (:func:`esa_plate_modes`).
    cluster : float
        Relative frequency width of the first-bending cluster.
    first_mode_low : float
        Damping factor of the first bending mode (each mode of its cluster) at alpha = -1, at its
        open-loop frequency; 1 keeps its open-loop eigenvalue there. The default 50 keeps the
        pointwise limit of performance below 0.82 for every alpha on the twin (30: 0.94; 10: 1.54).

    Returns
    -------
    tuple of ModeTarget

    Raises
    ------
    ValueError
        Non-positive or non-finite frequencies, damping of another length, or a bad cluster width.

    References
    ----------
    Paper §3.1 item 3, Figs. 9 and 11.
    """
    f = np.asarray(frequencies_hz, dtype=float).ravel()
    if f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError(f"paper_mode_targets: frequencies_hz must be positive and finite, got {f}")
    if not (np.isscalar(cluster) and np.isfinite(cluster) and 0 <= cluster < 0.5):
        raise ValueError(f"paper_mode_targets: cluster must be a relative width in [0, 0.5), got {cluster!r}")
    if isinstance(first_mode_low, bool) or not (np.isscalar(first_mode_low) and np.isfinite(first_mode_low)
                                                and first_mode_low > 0):
        raise ValueError(f"paper_mode_targets: first_mode_low must be a positive damping factor, "
                         f"got {first_mode_low!r}")
    modes = esa_plate_modes() if modes is None else modes
    f_target = float(modes.first_bending_target_hz)
    first = [0]
    if damping is not None:
        z = np.asarray(damping, dtype=float).ravel()
        if z.shape != f.shape or not np.all(np.isfinite(z)) or np.any(z <= 0):
            raise ValueError(f"paper_mode_targets: damping must hold one positive ratio per frequency "
                             f"({f.size}), got {damping!r}")
        first = [i for i in range(f.size) if f[i] <= f[0] * (1.0 + cluster)]
        z_target = 100.0 * float(np.max(z[first]))
        targets = [ModeTarget(i, 1, z_target / z[i], f_target) for i in first]
    else:
        targets = [ModeTarget(0, 1, 100.0, f_target)]
    if first_mode_low != 1.0:
        targets += [ModeTarget(t.index, -1, float(first_mode_low)) for t in list(targets)]
    for i, fi in enumerate(f):
        if i in first or fi > modes.band_top_hz:
            continue
        if modes.kind_of(float(fi)) in ("actuator", "bending"):
            targets.append(ModeTarget(i, -1, 20.0))
    return tuple(targets)


@dataclass(frozen=True, eq=False)
class ReferenceModel:
    """The adaptable reference model ``H(alpha) = (alpha I_nH) * H_check`` (eq. 22).

    Attributes
    ----------
    usys : UncertainSystem
        H as an upper LFT in the UReal ``alpha`` (range [-1, 1]) with minimal repetition.
    A0, A1 : ndarray
        ``A_H(alpha) = A0 + alpha A1`` (block diagonal, modal coordinates).
    B, C : ndarray
        The ``B_i``, ``C_i`` of the kept modes of ``G_yu`` (eq. 3).
    open_loop_eigenvalues : ndarray of complex
        Eigenvalues of the kept modes of ``G_yu`` (upper half-plane), rad/s.
    targets : tuple of ModeTarget
    f_max_hz : float
    """

    usys: UncertainSystem
    A0: np.ndarray
    A1: np.ndarray
    B: np.ndarray
    C: np.ndarray
    open_loop_eigenvalues: np.ndarray
    targets: tuple
    f_max_hz: float

    @property
    def n_modes(self) -> int:
        """m, the number of modal blocks kept (paper: 4)."""
        return len(self.open_loop_eigenvalues)

    @property
    def repetitions(self) -> int:
        """n_H, the repetition of alpha in the LFT (paper: 6)."""
        return sum(b.repeat for b in self.usys.blocks)

    def at(self, alpha: float) -> control.StateSpace:
        """Frozen ``H(alpha)`` as a ``control.StateSpace`` (modal coordinates).

        Raises
        ------
        ValueError
            If ``alpha`` is not a finite real number in [-1, 1].
        """
        a = _check_alpha(alpha, "ReferenceModel.at")
        return control.ss(self.A0 + a * self.A1, self.B, self.C, np.zeros((self.C.shape[0],
                                                                         self.B.shape[1])))

    def eigenvalues(self, alpha: float) -> np.ndarray:
        """Upper-half-plane eigenvalues of each modal block of ``H(alpha)``, rad/s."""
        a = _check_alpha(alpha, "ReferenceModel.eigenvalues")
        A = self.A0 + a * self.A1
        out, i = [], 0
        while i < A.shape[0]:
            if i + 1 < A.shape[0] and A[i, i + 1] != 0.0:
                out.append(complex(A[i, i], abs(A[i, i + 1])))
                i += 2
            else:
                out.append(complex(A[i, i], 0.0))
                i += 1
        return np.array(out)


def _check_alpha(alpha, who):
    if isinstance(alpha, bool) or np.ndim(alpha) != 0 or not np.isreal(alpha):
        raise ValueError(f"{who}: alpha must be a real number in [-1, 1], got {alpha!r}")
    a = float(alpha)
    if not np.isfinite(a) or abs(a) > 1.0 + 1e-12:
        raise ValueError(f"{who}: alpha must be a real number in [-1, 1], got {alpha!r}")
    return a


def _target_eigenvalue(lam: complex, t: ModeTarget) -> complex:
    wn = abs(lam)
    zeta = -lam.real / wn
    wn_t = wn if t.frequency_hz is None else 2 * np.pi * float(t.frequency_hz)
    zeta_t = zeta * float(t.damping_factor)
    if not 0.0 < zeta_t < 1.0:
        raise ValueError(
            f"reference_model: target damping ratio of mode {t.index} is {zeta_t:.3g} "
            f"(open loop {zeta:.3g} x {t.damping_factor}); it must lie in (0, 1) to stay a complex pair"
        )
    return complex(-zeta_t * wn_t, wn_t * np.sqrt(1.0 - zeta_t**2))


def reference_model(G_yu, targets: Sequence[ModeTarget] | None = None, *, f_max_hz: float = 70.0,
                    name: str = "alpha") -> ReferenceModel:
    """Build the adaptable reference model H(alpha) of eq. (22) from the nominal plant.

    Parameters
    ----------
    G_yu : control.StateSpace or TransferFunction
        Nominal open-loop plant (rad per V), any realisation; it is put into modal form (eq. 3).
    targets : sequence of ModeTarget, optional
        Mode changes; default :func:`paper_mode_targets` of the kept modes.
    f_max_hz : float
        Modes with natural frequency up to this value (Hz) are kept in H (paper: 70 Hz).
    name : str
        Name of the scheduling UReal (range [-1, 1]).

    Returns
    -------
    ReferenceModel

    Raises
    ------
    TypeError
        ``G_yu`` not an LTI system, ``targets`` not ModeTarget objects.
    ValueError
        No complex mode below ``f_max_hz``, a real eigenvalue being retargeted, a target index out of
        range or repeated, an ``alpha_end`` other than -1/1, a non-positive factor or frequency, or a
        target damping ratio outside (0, 1). ``G_yu`` must be stable.

    References
    ----------
    Paper §3.1 item 3, eq. (22), Fig. 11.
    """
    G_yu = _check_statespace(G_yu, "G_yu")
    if not (np.isfinite(f_max_hz) and f_max_hz > 0):
        raise ValueError(f"reference_model: f_max_hz must be positive and finite, got {f_max_hz!r}")
    if np.max(np.linalg.eigvals(G_yu.A).real) >= 0:
        raise ValueError("reference_model: G_yu must be stable (all poles in Re s < 0)")
    mf = modal_form(G_yu)
    kept = [k for k, f in enumerate(mf.frequencies_hz) if f <= f_max_hz]
    if not kept:
        raise ValueError(f"reference_model: G_yu has no mode up to f_max_hz = {f_max_hz} Hz "
                         f"(lowest {mf.frequencies_hz.min():.3g} Hz)")
    eig = mf.eigenvalues[kept]
    if targets is None:
        targets = paper_mode_targets(np.abs(eig) / (2 * np.pi))
    targets = tuple(targets)
    seen = set()
    for t in targets:
        if not isinstance(t, ModeTarget):
            raise TypeError(f"reference_model: targets must be ModeTarget objects, got {type(t).__name__}")
        if not (isinstance(t.index, int | np.integer) and 0 <= t.index < len(kept)):
            raise ValueError(f"reference_model: target index {t.index!r} out of range 0..{len(kept) - 1}")
        if t.alpha_end not in (-1, 1):
            raise ValueError(f"reference_model: alpha_end must be -1 or 1, got {t.alpha_end!r}")
        if (t.index, t.alpha_end) in seen:
            raise ValueError(f"reference_model: mode {t.index} is targeted twice at alpha = {t.alpha_end}")
        seen.add((t.index, t.alpha_end))
        if not (np.isfinite(t.damping_factor) and t.damping_factor > 0):
            raise ValueError(f"reference_model: damping_factor must be positive, got {t.damping_factor!r}")
        if t.frequency_hz is not None and not (np.isfinite(t.frequency_hz) and t.frequency_hz > 0):
            raise ValueError(f"reference_model: frequency_hz must be positive, got {t.frequency_hz!r}")
        if eig[t.index].imag == 0.0:
            raise ValueError(f"reference_model: mode {t.index} is a real eigenvalue; only complex "
                             f"pairs can be retargeted in damping and frequency")
    idx = np.concatenate([np.arange(mf.slices[k].start, mf.slices[k].stop) for k in kept])
    A0 = mf.A[np.ix_(idx, idx)].copy()
    A1 = np.zeros_like(A0)
    B, C = mf.B[idx, :], mf.C[:, idx]
    offsets = np.cumsum([0] + [mf.slices[k].stop - mf.slices[k].start for k in kept])
    ends = {}
    for t in targets:
        ends.setdefault(t.index, {})[t.alpha_end] = _target_eigenvalue(eig[t.index], t)
    for index, at_end in ends.items():
        lam = eig[index]
        lo, hi = at_end.get(-1, lam), at_end.get(1, lam)
        # lambda(alpha) = (lo + hi)/2 + alpha (hi - lo)/2: lo at alpha = -1, hi at alpha = 1
        mid = 0.5 * (lo + hi)
        slope = 0.5 * (hi - lo)
        i = offsets[index]
        A0[i:i + 2, i:i + 2] = [[mid.real, mid.imag], [-mid.imag, mid.real]]
        A1[i:i + 2, i:i + 2] = [[slope.real, slope.imag], [-slope.imag, slope.real]]
    alpha = UReal(name, 0.0, range=(-1.0, 1.0))
    D = np.zeros((C.shape[0], B.shape[1]))
    usys = uss(A0 + alpha * A1, B, C, D) if np.any(A1) else UncertainSystem(control.ss(A0, B, C, D))
    return ReferenceModel(usys, A0, A1, B, C, eig, targets, float(f_max_hz))
