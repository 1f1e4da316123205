"""Robust-stability channels for the multi-model design (paper eq. 27, requirement R1).

The mu analysis of the nominal designs (docs/robustness.md) found the margin set by a real modal
parameter at the end of its range (the first mode's frequency shifted by its full 2 %) together with
the complex additive and multiplicative blocks. Samples of the complex blocks cannot hold that: the
destabilising complex perturbation is sharp in frequency and phase, and a controller that detunes
one sample by a hair satisfies it while the supremum over the set stays. The complex blocks are
instead covered by the scaled small-gain condition of H-infinity design, at fixed values of the
real parameters:

    ||D T_zw(delta_real, alpha) D^-1||_inf < 1   =>   stable for every complex Delta, ||Delta|| <= 1

where ``T_zw`` is the closed loop from the outputs ``w`` of the complex blocks to their inputs ``z``
and ``D`` a constant positive diagonal scaling (one entry per scalar block). These channels become
extra plants of the multi-model problem; the real parameters are sampled where the analysis puts
the worst case (the ends of their ranges), and ``D`` is refitted from the current controller
between rounds, as in D-K iteration with constant scalings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import control
import numpy as np
import scipy.optimize as so

from flexreshape.analysis import hinf_norm
from flexreshape.uncertain import UncertainSystem

from .plant import generalized_plant

__all__ = ["ComplexChannel", "channel_loop", "complex_channel", "d_scaling", "pad_channels", "scaled",
           "screen_real_samples"]


@dataclass(frozen=True, eq=False)
class ComplexChannel:
    """The generalized plant at one alpha with the real blocks fixed and the complex ones open.

    Attributes
    ----------
    alpha : float
    real_values : dict
        Normalised values (in [-1, 1]) of the real blocks that are not at their nominal.
    plant : control.StateSpace
        Inputs ``[w (n_w); d; u_k]``, outputs ``[z (n_z); e; y_k]`` (the Delta channels first).
    w_sizes, z_sizes : tuple of int
        Per complex block, its number of outputs ``w`` and inputs ``z``.
    block_names : tuple of str
    """

    alpha: float
    real_values: dict
    plant: control.StateSpace
    w_sizes: tuple
    z_sizes: tuple
    block_names: tuple

    @property
    def n_w(self) -> int:
        return int(sum(self.w_sizes))

    @property
    def n_z(self) -> int:
        return int(sum(self.z_sizes))


def complex_channel(G_exp: UncertainSystem, reference, weights, alpha: float,
                    real_values: Mapping[str, float] | None = None) -> ComplexChannel:
    """``P(alpha)`` with the real blocks of ``G_exp`` at ``real_values`` and the complex ones open.

    Parameters
    ----------
    G_exp : UncertainSystem
    reference, weights
        As for :func:`~flexreshape.design.generalized_plant`.
    alpha : float in [-1, 1]
    real_values : mapping, optional
        Block name -> normalised value in [-1, 1]; the other real blocks stay nominal.

    Returns
    -------
    ComplexChannel

    Raises
    ------
    ValueError
        A name that is not a real block of G_exp, a value outside [-1, 1], or no complex blocks.
    """
    who = "complex_channel"
    if not isinstance(G_exp, UncertainSystem):
        raise TypeError(f"{who}: G_exp must be an UncertainSystem, got {type(G_exp).__name__}")
    P = generalized_plant(G_exp, reference, weights, alpha=alpha, epsilon=1.0).usys
    return _open_complex(P, float(alpha), dict(real_values or {}), who)


def _open_complex(P: UncertainSystem, alpha: float, real_values: dict, who: str) -> ComplexChannel:
    """:func:`complex_channel` on an already assembled ``P(alpha)`` (uncertain, epsilon = 1)."""
    blocks = {b.name: b for b in P.blocks}
    for name, v in real_values.items():
        if name not in blocks or blocks[name].kind != "real":
            raise ValueError(f"{who}: real_values names {name!r}, which is not a real block of G_exp "
                             f"{sorted(n for n, b in blocks.items() if b.kind == 'real')}")
        if not (np.isfinite(v) and -1.0 <= v <= 1.0):
            raise ValueError(f"{who}: real_values[{name!r}] must lie in [-1, 1], got {v!r}")
    values = {n: (b.element.value(real_values[n]) if n in real_values else b.element.nominal)
              for n, b in blocks.items() if b.kind == "real"}
    Pc = P.substitute(values) if values else P
    if not isinstance(Pc, UncertainSystem) or not Pc.blocks:
        raise ValueError(f"{who}: G_exp has no complex blocks to open")
    if any(b.kind not in ("complex", "full") or (b.kind == "complex" and b.n_w != 1)
           for b in Pc.blocks):
        raise ValueError(f"{who}: only complex scalar and full blocks are supported, got "
                         f"{[(b.name, b.kind, b.n_w) for b in Pc.blocks]}")
    return ComplexChannel(alpha, real_values, Pc.M, tuple(int(b.n_w) for b in Pc.blocks),
                          tuple(int(b.n_z) for b in Pc.blocks), tuple(b.name for b in Pc.blocks))


def channel_loop(ch: ComplexChannel, K: control.StateSpace, nmeas: int, ncon: int) -> control.StateSpace:
    """Closed loop ``w -> z`` of the complex blocks with the frozen controller ``K``."""
    CL = ch.plant.lft(K, nu=ncon, ny=nmeas)
    nw, nz = ch.n_w, ch.n_z
    return control.ss(CL.A, CL.B[:, :nw], CL.C[:nz], CL.D[:nz, :nw])


def scaled(T: control.StateSpace, d, w_sizes, z_sizes) -> control.StateSpace:
    """``D_z T D_w^-1`` with block ``j`` scaled by ``d_j`` on its ``z`` rows and ``w`` columns."""
    dw = np.repeat(np.asarray(d, dtype=float), w_sizes)
    dz = np.repeat(np.asarray(d, dtype=float), z_sizes)
    return control.ss(T.A, T.B / dw[None, :], dz[:, None] * T.C, dz[:, None] * T.D / dw[None, :])


def d_scaling(T: control.StateSpace, w_sizes=None, z_sizes=None, *, d0=None,
              passes: int = 4, polish: bool = False) -> tuple[np.ndarray, float, float]:
    """Constant block-scalar scaling of the closed loop ``w -> z`` of complex (full) blocks.

    ``D = diag(d_j I)`` minimises ``sigma_max(D_z T(j w_p) D_w^-1)`` at a peak frequency ``w_p``
    (the complex mu upper bound there; Nelder-Mead on ``log d`` with ``d_1 = 1``). The first
    ``w_p`` is the peak of ``||T||_inf`` (or of the loop scaled by ``d0``); each further pass moves
    ``w_p`` to the peak of the loop scaled by the best D so far and re-optimises there, since a D
    fitted at the unscaled peak can leave a higher peak elsewhere. The smallest scaled H-infinity
    norm found is returned, so the result never exceeds that of ``d0`` or of one pass. Pointwise
    optima at single frequencies can alternate between two peaks without approaching the minimax
    D; ``polish`` then minimises the scaled H-infinity norm itself over ``log d`` (Nelder-Mead,
    one Hamiltonian norm per evaluation).

    Parameters
    ----------
    T : control.StateSpace
        ``n_z x n_w`` closed loop.
    w_sizes, z_sizes : sequence of int, optional
        Per block, its ``w`` and ``z`` sizes (default: scalar blocks, ``T`` square).
    d0 : array_like, optional
        A previous scaling (e.g. the last design round's), a candidate and the first start.
    passes : int
        Peak-frequency passes (>= 1).
    polish : bool
        Minimise ``||D_z T D_w^-1||_inf`` over D from the best pass (a few hundred norms).

    Returns
    -------
    d : ndarray
    scaled_norm : float
        ``||D_z T D_w^-1||_inf``.
    unscaled_norm : float
    """
    w_sizes = [1] * T.ninputs if w_sizes is None else list(w_sizes)
    z_sizes = [1] * T.noutputs if z_sizes is None else list(z_sizes)
    if sum(w_sizes) != T.ninputs or sum(z_sizes) != T.noutputs or len(w_sizes) != len(z_sizes):
        raise ValueError(f"d_scaling: block sizes {w_sizes}, {z_sizes} do not fit a "
                         f"{T.noutputs}x{T.ninputs} T")
    g, wp = hinf_norm(T)
    nb = len(w_sizes)
    if nb == 1:
        return np.ones(1), float(g), float(g)
    best_d, best = np.ones(nb), float(g)
    if d0 is not None:
        d0 = np.asarray(d0, dtype=float).ravel()
        if d0.size != nb or not np.all(np.isfinite(d0)) or np.any(d0 <= 0):
            raise ValueError(f"d_scaling: d0 must hold {nb} positive numbers, got {d0!r}")
        d0 = d0 / d0[0]
        g0, wp = hinf_norm(scaled(T, d0, w_sizes, z_sizes))
        if g0 < best:
            best_d, best = d0, float(g0)
    x = np.log(best_d[1:])
    for _ in range(max(1, int(passes))):
        Tw = np.asarray(T(1j * wp)).reshape(T.noutputs, T.ninputs)

        def f(x, Tw=Tw):
            e = np.exp(np.r_[0.0, x])
            dz, dw = np.repeat(e, z_sizes), np.repeat(e, w_sizes)
            return np.linalg.norm(dz[:, None] * Tw / dw[None, :], 2)

        r = so.minimize(f, x, method="Nelder-Mead",
                        options={"xatol": 1e-5, "fatol": 1e-9, "maxiter": 400 * nb})
        d = np.exp(np.r_[0.0, r.x])
        gd, wp_new = hinf_norm(scaled(T, d, w_sizes, z_sizes))
        if gd < best:
            best_d, best = d, float(gd)
        # stop when the peak of the scaled loop is where D was fitted: another pass changes nothing
        if gd <= r.fun * (1 + 1e-6):
            break
        x, wp = np.log(best_d[1:]), wp_new
    if polish:
        def h(x):
            return float(hinf_norm(scaled(T, np.exp(np.r_[0.0, x]), w_sizes, z_sizes), tol=1e-6)[0])

        r = so.minimize(h, np.log(best_d[1:]), method="Nelder-Mead",
                        options={"xatol": 1e-4, "fatol": 1e-7 * best, "maxiter": 150 * nb})
        if r.fun < best:
            best_d, best = np.exp(np.r_[0.0, r.x]), float(r.fun)
    return best_d, best, float(g)


def pad_channels(P: control.StateSpace | None, n_w: int, n_z: int, n_dist: int, n_perf: int,
                 nmeas: int, ncon: int,
                 *, channel: ComplexChannel | None = None, d=None, scale: float = 1.0,
                 perf_weight: float = 1.0) -> control.StateSpace:
    """A plant on the common signal layout ``[w; d; u_k] -> [z; e; y_k]`` of the robust design.

    Parameters
    ----------
    P : control.StateSpace
        A performance plant ``[d; u_k] -> [e; y_k]`` (``channel`` None: its ``w``/``z`` are zero), or
        the plant of ``channel``.
    n_w, n_z, n_dist, n_perf, nmeas, ncon : int
        Sizes of ``w``, ``z``, ``d``, ``e``, ``y_k``, ``u_k``.
    channel : ComplexChannel, optional
        When given, the plant keeps only its ``w -> z`` channels, scaled to
        ``scale * D z`` and ``D^-1 w`` (``d`` the diagonal of D), and its ``d``/``e`` are zero.
    perf_weight : float
        Factor on the performance outputs of a performance plant.

    Returns
    -------
    control.StateSpace
    """
    if channel is None:
        A, B, C, D = P.A, P.B, P.C, P.D
        rows = np.r_[np.full(n_perf, perf_weight), np.ones(nmeas)]
        B2 = np.hstack([np.zeros((P.nstates, n_w)), B])
        D2 = np.hstack([np.zeros((P.noutputs, n_w)), D])
        C2 = np.vstack([np.zeros((n_z, P.nstates)), rows[:, None] * C])
        D2 = np.vstack([np.zeros((n_z, D2.shape[1])), rows[:, None] * D2])
        return control.ss(A, B2, C2, D2)
    M = channel.plant
    nw, nz = channel.n_w, channel.n_z
    if (nw, nz) != (n_w, n_z):
        raise ValueError(f"pad_channels: the channel has {nw} w and {nz} z signals, the layout "
                         f"{n_w} and {n_z}")
    d = np.ones(len(channel.w_sizes)) if d is None else np.asarray(d, dtype=float)
    dw, dz = np.repeat(d, channel.w_sizes), np.repeat(d, channel.z_sizes)
    B = np.hstack([M.B[:, :nw] / dw[None, :], np.zeros((M.nstates, n_dist)), M.B[:, -ncon:]])
    C = np.vstack([scale * dz[:, None] * M.C[:nz], np.zeros((n_perf, M.nstates)), M.C[-nmeas:]])
    D = np.zeros((C.shape[0], B.shape[1]))
    D[:nz, :nw] = scale * dz[:, None] * M.D[:nz, :nw] / dw[None, :]
    D[:nz, -ncon:] = scale * dz[:, None] * M.D[:nz, -ncon:]
    D[-nmeas:, :nw] = M.D[-nmeas:, :nw] / dw[None, :]
    D[-nmeas:, -ncon:] = M.D[-nmeas:, -ncon:]
    return control.ss(M.A, B, C, D)


def screen_real_samples(G_exp: UncertainSystem, reference, weights, K, alphas: Sequence[float], *,
                        names: Sequence[str] | None = None, level: float = 1.0, nmeas: int = 1,
                        ncon: int | None = None) -> list:
    """Real-parameter extremes at which the scaled complex channel of ``K`` reaches ``level``.

    Every real block of ``G_exp`` (or those of ``names``) is set to -1 and +1 alone, at every alpha
    of ``alphas``; the D-scaled norm of its complex channel is computed with ``K(alpha)``. The
    analysis found the margin at such extremes (docs/robustness.md); this is the screening that
    picks which ones enter the design.

    Returns
    -------
    list of (scaled_norm, alpha, {name: value})
        Those at or above ``level``, largest first.
    """
    real = [b.name for b in G_exp.blocks if b.kind == "real"]
    names = real if names is None else list(names)
    ncon = G_exp.shape[1] if ncon is None else ncon
    found = []
    for a in alphas:
        Ka = K.at(float(a)) if hasattr(K, "at") else K
        # one P(alpha) per alpha; each extreme only substitutes its real values into it
        P = generalized_plant(G_exp, reference, weights, alpha=float(a), epsilon=1.0).usys
        for name in names:
            for v in (-1.0, 1.0):
                ch = _open_complex(P, float(a), {name: v}, "screen_real_samples")
                T = channel_loop(ch, Ka, nmeas, ncon)
                if T.nstates and np.max(np.linalg.eigvals(T.A).real) >= 0:
                    found.append((np.inf, float(a), {name: v}))
                    continue
                _, g, _ = d_scaling(T, ch.w_sizes, ch.z_sizes)
                if g >= level:
                    found.append((g, float(a), {name: v}))
    return sorted(found, key=lambda t: -t[0])
