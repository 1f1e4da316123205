"""Speed and quality of ``flexreshape.synthesis.hinfstruct``, its three optimisers side by side.

1. A problem of the paper's size (§3.1): a synthetic plate-like plant family (15 lightly damped
   modes, two actuators, one angle sensor) in a model-matching interconnection with an adaptable
   reference model H(alpha), 5 alpha values x 10 uncertainty samples = 50 plants with 44 states, a
   6th-order affine LPV controller with tridiagonal A_K0, A_K1 (72 parameters): closed loops of 50
   states. Reported per method (BFGS, hybrid, minimax, one start each): gamma, wall time (target
   < 60 s on 2 cores) also in units of one AB13DD call timed in the same run; gamma against the
   number of starts (minimax).
2. Order-0 gammas on COMPleib problems beside the published values, per method.
3. The evaluation speed-up (``paths``): the same start, the same iterations, once with the old code
   path (``minimal=False, warm_start=False``, the defaults: every plant as given, one ``AB13DD``
   call per plant and evaluation) and once with ``minimal=True, warm_start=True`` (numerically
   minimal plants, certified warm-started max), on the design problem of ``flexreshape.design`` built from the synthetic plate of
   ``tests/design`` (5 grid alphas + 4 stability-only alphas, as the pipeline's design stage) and
   on the plate family of 1. Reported: the time ratio old/new and the gamma ratio new/old.

4. ``fast_path``: hinfstruct's defaults against ``minimal=True, warm_start=True`` on the
   paper-size problem and on order-0 COMPleib problems with independent references (issue 6).

Run: ``python -m benchmarks synthesis`` (with ``OPENBLAS_NUM_THREADS=1`` on a shared machine, as
``make`` sets it: threaded BLAS on these small matrices is many times slower when oversubscribed).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import control
import numpy as np
import scipy.io
import slycot

from flexreshape.synthesis import AffineLPV, hinfstruct
from flexreshape.synthesis.closed_loop import augment, closed_loop_matrices
from flexreshape.synthesis.objective import MultiModelObjective

TWO_PI = 2.0 * np.pi
# Modal frequencies (Hz) of the plate-like plant: first bending ~10 Hz, two actuator modes ~35 Hz,
# torsion ~45 Hz, second bending ~63 Hz (paper §2), then higher modes.
FREQS_HZ = np.array([10.2, 34.6, 35.6, 45.0, 63.0, 98.0, 131.0, 170.0, 212.0, 260.0, 315.0,
                     372.0, 436.0, 505.0, 580.0])
ZETA = 0.01


def _modal(freqs_hz, zetas, b, c):
    """Block-diagonal modal realisation, modal coordinates q_i with y = c q, qdd = ... + b u."""
    n = len(freqs_hz)
    A = np.zeros((2 * n, 2 * n))
    B = np.zeros((2 * n, b.shape[1]))
    C = np.zeros((c.shape[0], 2 * n))
    for i, (f, z) in enumerate(zip(freqs_hz, zetas, strict=True)):
        w = TWO_PI * f
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-w * w, -2.0 * z * w]]
        B[2 * i + 1] = b[i] * w * w     # unit static modal gain scale
        C[:, 2 * i] = c[:, i]
    return A, B, C


def _reference(alpha):
    """H(alpha): the first 5 modes with alpha-dependent poles (paper eq. 22, affine f_i, g_i).

    alpha = +1: first bending damped to 30 % and moved to 14 Hz; alpha = -1: actuator modes and
    second bending damped by a factor 20; torsion unchanged.
    """
    f = FREQS_HZ[:5].copy()
    z = np.full(5, ZETA)
    hi_f, hi_z = f.copy(), z.copy()
    hi_f[0], hi_z[0] = 14.0, 0.3
    lo_f, lo_z = f.copy(), z.copy()
    lo_z[[1, 2, 4]] = 20 * ZETA
    # real and imaginary parts affine in alpha through the three points alpha = -1, 0, 1
    def poles(fr, ze):
        w = TWO_PI * fr
        return -ze * w, w * np.sqrt(1 - ze * ze)
    re0, im0 = poles(f, z)
    re1, im1 = poles(hi_f, hi_z) if alpha >= 0 else poles(lo_f, lo_z)
    a = abs(alpha)
    re, im = re0 + a * (re1 - re0), im0 + a * (im1 - im0)
    w = np.hypot(re, im)
    return w / TWO_PI, -re / w


def plate_family(n_alpha=5, n_samples=10, seed=0):
    """Generalized plants P(alpha_j, delta_k) of the model-matching problem, and their alphas.

    Inputs [r1, r2, n, u1, u2], outputs [e_p, e_u1, e_u2, y] with
    y = G (u + r) + W_n n,  e_p = W_p (y - H(alpha) r),  e_u = W_u u.
    Uncertainty: modal frequencies +-0.5 %, damping +-30 %, modal gains +-10 % (uniform, seeded).
    """
    rng = np.random.default_rng(seed)
    nm = FREQS_HZ.size
    b = 0.05 * rng.standard_normal((nm, 2)) / (1 + np.arange(nm))[:, None] ** 0.5
    b[:5] = [[1.0, 0.8], [0.5, -0.4], [-0.4, 0.6], [0.3, -0.3], [0.4, 0.35]]
    c = np.concatenate([[1.0, 0.6, 0.6, 0.5, 0.5], 0.3 * rng.standard_normal(nm - 5)])[None]
    b[:, :] *= 1e-2                          # actuator volts -> rad at DC (~10 mrad/V scale)
    c *= 1e2
    wc = TWO_PI * 90.0                       # W_p: 2nd-order low-pass, tracking up to ~90 Hz
    Wp = control.ss(control.tf([wc * wc], [1.0, 1.4 * wc, wc * wc]))
    Wu = control.ss(control.tf([1.0 / (TWO_PI * 30), 0.05], [1.0 / (TWO_PI * 3000), 1.0]))
    wn = 0.01
    alphas = np.linspace(-1.0, 1.0, n_alpha)
    deltas = [np.zeros((3, nm))] + [rng.uniform(-1, 1, (3, nm)) for _ in range(n_samples - 1)]
    plants, plant_alphas = [], []
    for alpha in alphas:
        fh, zh = _reference(alpha)
        Ah, Bh, Ch = _modal(fh, zh, b[:5], c[:, :5])
        for d in deltas:
            Ag, Bg, Cg = _modal(FREQS_HZ * (1 + 0.005 * d[0]), ZETA * (1 + 0.3 * d[1]),
                                b * (1 + 0.1 * d[2])[:, None], c)
            plants.append(_interconnect(Ag, Bg, Cg, Ah, Bh, Ch, Wp, Wu, wn))
            plant_alphas.append(alpha)
    return plants, np.array(plant_alphas)


def _interconnect(Ag, Bg, Cg, Ah, Bh, Ch, Wp, Wu, wn):
    ng, nh, npp, nu_ = Ag.shape[0], Ah.shape[0], Wp.nstates, Wu.nstates
    n = ng + nh + npp + 2 * nu_
    ig, ih, ip, iu = 0, ng, ng + nh, ng + nh + npp
    A = np.zeros((n, n))
    B = np.zeros((n, 5))                     # [r1, r2, n, u1, u2]
    C = np.zeros((4, n))                     # [e_p, e_u1, e_u2, y]
    D = np.zeros((4, 5))
    A[ig:ih, ig:ih] = Ag
    B[ig:ih, 0:2] = Bg
    B[ig:ih, 3:5] = Bg
    A[ih:ip, ih:ip] = Ah
    B[ih:ip, 0:2] = Bh
    # tracking error e = Cg xg - Ch xh + wn n enters W_p
    A[ip:iu, ip:iu] = Wp.A
    A[ip:iu, ig:ih] = Wp.B @ Cg
    A[ip:iu, ih:ip] = -Wp.B @ Ch
    B[ip:iu, 2] = Wp.B[:, 0] * wn
    C[0, ip:iu] = Wp.C[0]
    C[0, ig:ih] += Wp.D[0, 0] * Cg[0]
    C[0, ih:ip] -= Wp.D[0, 0] * Ch[0]
    D[0, 2] = Wp.D[0, 0] * wn
    for k in range(2):                       # one W_u per control channel
        s = slice(iu + k * nu_, iu + (k + 1) * nu_)
        A[s, s] = Wu.A
        B[s, 3 + k] = Wu.B[:, 0]
        C[1 + k, s] = Wu.C[0]
        D[1 + k, 3 + k] = Wu.D[0, 0]
    C[3, ig:ih] = Cg[0]
    D[3, 2] = wn
    return control.ss(A, B, C, D)


def _cost_ratio(plants, alphas, tun):
    """Time of one objective evaluation (50 closed loops) / time of one AB13DD call on one."""
    obj = MultiModelObjective([augment(P, 1, 2, tun.order) for P in plants], tun, alphas)
    theta = np.zeros(tun.n_params)
    theta[: tun.K0.n_params] = tun.K0.theta_from(
        (-TWO_PI * 10 * np.eye(6), 1e-3 * np.ones((6, 1)), 1e-3 * np.ones((2, 6)), np.zeros((2, 1))))
    Acl, Bcl, Ccl, Dcl = closed_loop_matrices(augment(plants[0], 1, 2, 6),
                                              tun.matrix(theta, alphas[0]))
    n = Acl.shape[0]
    reps = 20
    t0 = time.perf_counter()
    for _ in range(reps):
        slycot.ab13dd("C", "I", "N", "D", n, Bcl.shape[1], Ccl.shape[0], Acl, np.eye(n), Bcl,
                      Ccl, Dcl, 1e-7)
    t_ref = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(3):
        obj(theta)
    t_obj = (time.perf_counter() - t0) / 3
    return t_obj, t_ref


def _solve(plants, alphas, tun, method, starts, seed, max_iter, init_scale):
    """One hinfstruct run; returns the design and the wall time at which each start ended."""
    t0 = time.perf_counter()
    stamps = {}

    def cb(p):
        stamps[p.start] = time.perf_counter() - t0
    d = hinfstruct(plants, 1, 2, 6, structure=tun, lpv=alphas, starts=starts, seed=seed,
                   max_iter=max_iter, init_scale=init_scale, method=method, callback=cb)
    return d, stamps, time.perf_counter() - t0


def paper_size(starts=3, seed=0, max_iter=150, init_scale=0.1, methods=("bfgs",)):
    plants, alphas = plate_family()
    tun = AffineLPV.make(6, 1, 2, A="tridiagonal")
    print(f"paper-size problem: {len(plants)} plants x {plants[0].nstates} states, controller "
          f"order {tun.order}, {tun.n_params} parameters, closed loops of "
          f"{plants[0].nstates + tun.order} states")
    t_obj, t_ref = _cost_ratio(plants, alphas, tun)
    print(f"  one objective evaluation {1e3 * t_obj:.1f} ms = {t_obj / t_ref:.1f} x one AB13DD call "
          f"({1e3 * t_ref:.2f} ms) -> {t_obj / (len(plants) * t_ref):.2f} x AB13DD per closed loop")
    open_loop = max(control.linfnorm(P[:3, :3])[0] for P in plants)
    print(f"  open loop (K = 0) gamma = {open_loop:.4f}")
    # Load-independent measure: the shared machine's speed varies several-fold with the other
    # jobs on it, so wall times are also given in units of one AB13DD call timed in this run.
    print(f"  one start per method ({max_iter} iterations, init_scale {init_scale}, seed {seed}):")
    print("  method    gamma     iterations  evaluations  wall s  x 60 s target  AB13DD-call units"
          "  stop")
    for method in methods:
        d, _, el = _solve(plants, alphas, tun, method, 1, seed, max_iter, init_scale)
        r = d.starts[0]
        print(f"  {method:8s} {d.gamma:9.4f}  {r.iterations:10d}  {r.evaluations:11d}  {el:6.1f}"
              f"  {el / 60:13.2f}  {el / t_ref:17.0f}  {r.message}")
    d, t_end, elapsed = _solve(plants, alphas, tun, "minimax", starts, seed, max_iter, init_scale)
    r0 = d.starts[0]
    print(f"  minimax  {r0.gamma:9.4f}  {r0.iterations:10d}  {r0.evaluations:11d}  "
          f"{t_end.get(0, elapsed):6.1f}  {t_end.get(0, elapsed) / 60:13.2f}  "
          f"{t_end.get(0, elapsed) / t_ref:17.0f}  {r0.message}")
    print(f"  gamma against the number of starts (minimax, {starts} starts in {elapsed:.1f} s):")
    best = np.inf
    print("  starts  best gamma  (this start)  iterations  evaluations  cumulative s")
    for r in d.starts:
        best = min(best, r.gamma)
        print(f"  {r.start + 1:6d}  {best:10.4f}  ({r.gamma:10.4f})  {r.iterations:10d}  "
              f"{r.evaluations:11d}  {t_end.get(r.start, float('nan')):12.1f}")
    per_alpha = [d.gammas[alphas == a].max() for a in np.unique(alphas)]
    print("  gamma per alpha: " + ", ".join(f"{a:+.1f}: {g:.4f}"
                                             for a, g in zip(np.unique(alphas), per_alpha,
                                                             strict=True)))
    print(f"  recomputed closed loops: max spectral abscissa {d.spectral_abscissas.max():.3g} rad/s")
    return d


# Order-0 values quoted (from memory, UNVERIFIED: the printed tables could not be retrieved, see
# docs/synthesis.md "Reference values") as those of Apkarian & Noll, "Nonsmooth H-inf synthesis",
# IEEE TAC 51 (2006), and Burke, Henrion, Lewis & Overton, "HIFOO", IFAC ROCOND 2006 (COMPleib,
# Leibfritz 2004).
PUBLISHED = {"AC2": 0.1115, "AC4": 0.9355, "AC6": 4.114, "AC8": 2.005, "AC15": 15.22,
             "HE1": 0.1539, "HE3": 0.8061, "REA1": 0.8699, "DIS1": 4.193}


def _compleib_plant(root: Path, name: str):
    """COMPleib problem ``name`` as one hinfsyn-partitioned StateSpace, with ny and nu
    (the convention of ../shared/benchmarks/compleib/SOURCE.md, D22 = 0)."""
    dat = scipy.io.loadmat(root / f"{name}.mat")
    A, B1, B, C1, C, D11, D12, D21 = (np.atleast_2d(dat[k]).astype(float) for k in
                                      ("A", "B1", "B", "C1", "C", "D11", "D12", "D21"))
    ny, nu = C.shape[0], B.shape[1]
    P = control.ss(A, np.hstack([B1, B]), np.vstack([C1, C]),
                   np.block([[D11, D12], [D21, np.zeros((ny, nu))]]))
    return P, ny, nu


def compleib(starts=10, seed=0, methods=("bfgs", "minimax", "hybrid")):
    root = Path("/work/shared/benchmarks/compleib")
    print(f"COMPleib static output feedback ({starts} starts, seed {seed}); 'worst' is the worst "
          f"start, a measure of how reliably one start converges:")
    print("  problem  nx  method    gamma     published  ratio   worst start  time s")
    for name, ref in PUBLISHED.items():
        P, ny, nu = _compleib_plant(root, name)
        for method in methods:
            t0 = time.perf_counter()
            d = hinfstruct(P, ny, nu, 0, starts=starts, seed=seed, max_iter=1000, method=method)
            worst = max(r.gamma for r in d.starts)
            print(f"  {name:7s} {P.nstates:3d}  {method:8s} {d.gamma:9.4f}  {ref:9.4f}  "
                  f"{d.gamma / ref:6.4f}  {worst:11.4f}  {time.perf_counter() - t0:6.2f}")


def _design_plants():
    """The design stage's multi-model problem on the synthetic plate of ``tests/design``: nominal
    ``P(alpha)`` at the grid alphas and, with the performance rows scaled by 0.2, at the
    stability-only alphas between them (as ``design_controller`` builds them), state-balanced."""
    import scipy.linalg

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "design"))
    import synthetic

    from flexreshape.design import design_weights, generalized_plant, reference_model

    H = reference_model(synthetic.nominal_plant())
    W = design_weights(synthetic.noise_weight(), 0.05)
    G = synthetic.uncertain_plant()
    plants, alphas = [], []
    for a, weight in [(a, 1.0) for a in (-1.0, -0.5, 0.0, 0.5, 1.0)] + \
                     [(a, 0.2) for a in (-0.75, -0.25, 0.25, 0.75)]:
        gp = generalized_plant(G, H, W, alpha=a, epsilon=0.1)
        P = gp.nominal()
        rows = np.r_[np.full(P.noutputs - gp.nmeas, weight), np.ones(gp.nmeas)]
        _, (sc, _) = scipy.linalg.matrix_balance(P.A, separate=True, permute=False)
        plants.append(control.ss(P.A / sc[:, None] * sc[None, :], P.B / sc[:, None],
                                 rows[:, None] * P.C * sc[None, :], rows[:, None] * P.D))
        alphas.append(a)
    return plants, np.array(alphas), gp.nmeas, gp.ncon


def paths(max_iter=60):
    """Old evaluation path against the default, same start and iterations (module docstring, 3)."""
    print(f"evaluation paths, one start, {max_iter} iterations each (old: minimal=False, "
          f"warm_start=False, the defaults; new: minimal=True, warm_start=True):")
    print("  problem               plants x states (minimal)  gamma old   gamma new   ratio new/old"
          "  time old s  time new s  speed-up")
    from flexreshape.synthesis.realization import minimal_realization

    design = _design_plants()
    plate, plate_alphas = plate_family(n_samples=2)
    for name, (plants, alphas, nmeas, ncon) in (("design (synthetic)", design),
                                                 ("plate family", (plate, plate_alphas, 1, 2))):
        sizes = [minimal_realization(P, 1e-7).plant.nstates for P in plants]
        out = {}
        for label, opts in (("old", dict(minimal=False, warm_start=False)),
                            ("new", dict(minimal=True, warm_start=True))):
            t0 = time.perf_counter()
            d = hinfstruct(plants, nmeas, ncon, 6, structure={"A": "tridiagonal"}, lpv=alphas,
                           starts=1, seed=0, max_iter=max_iter, init_scale=0.1, **opts)
            out[label] = (d.gamma, time.perf_counter() - t0)
        (g_old, t_old), (g_new, t_new) = out["old"], out["new"]
        print(f"  {name:20s}  {len(plants):3d} x {plants[0].nstates:3d} ({min(sizes)}-{max(sizes)})"
              f"{'':10s}{g_old:10.5f}  {g_new:10.5f}  {g_new / g_old:13.5f}  {t_old:10.1f}"
              f"  {t_new:10.1f}  {t_old / t_new:8.2f}")


# Order-0 values with an independent reference (tests/synthesis): the global optimum of the two-gain
# problems (test_compleib_global: log-polar grid + Nelder-Mead; HE1: its high-gain infimum), the
# full-order LMI optimum where the order-0 design attains it (test_compleib_multigain: AC2,
# HF2D_IS7, HF2D_IS8) and the Sobol + Nelder-Mead minimum (test_compleib_multigain: AC15, MFP,
# NN15). Computed by those tests' code on 2026-12-12, docs/synthesis.md.
REFERENCES = {"AC4": 0.9354671, "AC7": 0.0650907, "AC17": 6.6124279, "HE1": 0.15382085,
              "NN5": 266.54447, "NN17": 11.218214, "AC2": 0.1114893, "HF2D_IS7": 36.550118,
              "HF2D_IS8": 91.296586, "AC15": 15.1687087, "MFP": 31.5899227, "NN15": 0.0980896}


def fast_path(seeds=(0,), max_iter=150, problems=tuple(REFERENCES)):
    """hinfstruct's defaults against ``minimal=True, warm_start=True``, everything else equal.

    Paper-size problem: one start per seed (hybrid, ``max_iter``, ``init_scale 0.1``), the CPU
    time of this process (less sensitive than wall time to the other jobs on a shared machine)
    and the wall time of the fast path as ratios of the default's, measured right before it.
    COMPleib order 0: ``hinfstruct(P, ny, nu, 0)`` as a user calls it (4 starts, seed 0, 300
    iterations), gamma over the reference above and the CPU time ratio.
    """
    fast = dict(minimal=True, warm_start=True)
    plants, alphas = plate_family()
    tun = AffineLPV.make(6, 1, 2, A="tridiagonal")
    print(f"default (minimal=False, warm_start=False) against the fast path ({fast}):")
    print(f"  paper-size problem, 1 start, {max_iter} iterations, init_scale 0.1, hybrid:")
    print("  seed  gamma default  gamma fast  fast / default  CPU s default  CPU s fast"
          "  CPU fast / default  wall fast / default")
    for seed in seeds:
        out = []
        for opts in ({}, fast):
            w0, c0 = time.perf_counter(), time.process_time()
            d = hinfstruct(plants, 1, 2, 6, structure=tun, lpv=alphas, starts=1, seed=seed,
                           max_iter=max_iter, init_scale=0.1, **opts)
            out.append((d.gamma, time.process_time() - c0, time.perf_counter() - w0))
        (g0, c0_, w0_), (g1, c1_, w1_) = out
        print(f"  {seed:4d}  {g0:13.5f}  {g1:10.5f}  {g1 / g0:14.5f}  {c0_:13.1f}  {c1_:10.1f}"
              f"  {c1_ / c0_:18.2f}  {w1_ / w0_:19.2f}", flush=True)
    root = Path("/work/shared/benchmarks/compleib")
    print("  COMPleib order 0, hinfstruct(P, ny, nu, 0) defaults (4 starts, seed 0):")
    print("  problem  gains  reference   default / ref  fast / ref  CPU s default  CPU s fast"
          "  CPU fast / default")
    for name in problems:
        P, ny, nu = _compleib_plant(root, name)
        out = []
        for opts in ({}, fast):
            c0 = time.process_time()
            d = hinfstruct(P, ny, nu, 0, seed=0, **opts)
            out.append((d.gamma, time.process_time() - c0))
        (g0, t0_), (g1, t1_) = out
        ref = REFERENCES[name]
        print(f"  {name:8s} {nu * ny:5d}  {ref:10.7g}  {g0 / ref:13.7f}  {g1 / ref:10.7f}  "
              f"{t0_:13.2f}  {t1_:10.2f}  {t1_ / t0_:18.2f}", flush=True)


def main():
    paths()
    paper_size()
    compleib()
    fast_path()


if __name__ == "__main__":
    main()
