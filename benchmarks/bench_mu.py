"""Mixed-mu robust-stability sweeps: speed against the LMI path, bound accuracy against the LMI optimum.

1. Structure of the paper's Delta = diag(Delta_mod, Delta_add, Delta_mul) (§2.3): 14 real scalars each
   repeated twice + 4 complex scalars (M11 32 x 32). M is a random lightly damped (zeta = 1 %) stable
   system with 8 modes, so that mu has resonant peaks. ``robust_stability`` over 1000 log-spaced
   frequencies with the interval certificate; the LMI path (cvxpy + Clarabel, bisection on beta) at
   the sweep's peak frequency, extrapolated to 1000 frequencies; the gap of the sweep's peak and of
   ``mu_bounds`` to the LMI optimum there; the gap between the peak lower and upper bounds.
2. Closed loops of the size the pipeline's analyze stage sees (``robust_stability(usys, omega=None,
   certify_intervals=True)``, default grid): the synthetic plate of tests/design (plate-like plant,
   reference model, design weights) closed by a full-order H-infinity controller (78 states,
   20 x 19 structure), and a 60-state system with the paper's 32 x 32 structure and zeta = 0.5 %.
   Reported against one full-accuracy ``mu_bounds`` call on the same structure (same run).

3. ``mu_bounds`` on a stack: the family of 1 on N_STACK = 1000 log-spaced frequencies
   (1 .. 2000 rad/s), time, D-G objective evaluations per point and median gap upper / lower - 1,
   with the BLAS threading the environment gives (``OPENBLAS_NUM_THREADS`` unset) and with
   ``OPENBLAS_NUM_THREADS=1``; against the previous code (``git archive`` of
   FLEXRESHAPE_BENCH_OLD_REF on sys.path of a subprocess; default c152aea, the batched stack code
   before the cheaper bump cold starts; 42b111c is the sequential sweep) on the same stack in the
   same run: the time ratio and the new / old upper and lower bounds per point, and both at the
   point of the LMI reference below.

4. The stack's lower bounds against an independent maximisation (``lower`` part, not in the default
   parts): the sigma_min continuation of tests/analysis/smin_reference.py (maximise beta with
   sigma_min(beta I - Q M) = 0 over the admissible Q, L-BFGS-B at fixed beta), from the returned
   perturbation and from N_REF_RANDOM random ones at every REF_EVERY-th point, and from N_REF_410
   random ones at point 410: the median gap with the best lower bound of both, and the maxima reached.

Timings depend on the machine load (shared 2-core machine): the load average is printed.
Usage: ``python -m benchmarks mu`` (FLEXRESHAPE_BENCH_LMI_POINTS = number of LMI frequencies, 1 default;
set 0 to skip the LMI path, which takes several minutes per frequency; FLEXRESHAPE_BENCH_MU_PARTS =
comma-separated parts to run, "sweep,loops,stack" default; "lower" for 4).
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import control
import numpy as np

from flexreshape.analysis import mu_bounds, robust_stability
from flexreshape.uncertain import UncertainSystem

BLK = [[-2, 0]] * 14 + [[1, 0]] * 4
N_FREQ = 1000
N_STACK = 1000
OLD_REF = os.environ.get("FLEXRESHAPE_BENCH_OLD_REF", "c152aea")
# Point 410 of the stack (22.6 rad/s): D-G LMI optimum 7.27619 (cvxpy/Clarabel, bisection to 1e-5,
# tests/analysis/lmi_reference.py; about 9 minutes per point here, so not rerun by default).
LMI_POINT, LMI_VALUE = 410, 7.27619
ROOT = Path(__file__).resolve().parents[1]
REF_EVERY, N_REF_RANDOM, N_REF_410 = 20, 2, 20


def paper_like_system(seed=3, n_modes=8, zeta=0.01):
    rng = np.random.default_rng(seed)
    n = 2 * n_modes
    A = np.zeros((n, n))
    wn = np.sort(rng.uniform(5.0, 400.0, n_modes))
    for i, w in enumerate(wn):
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0.0, 1.0], [-(w**2), -2 * zeta * w]]
    B = rng.standard_normal((n, 33)) * wn.repeat(2)[:, None] * 0.02
    C = rng.standard_normal((33, n)) * 0.05
    D = 0.02 * rng.standard_normal((33, 33))
    return UncertainSystem.from_lft(control.ss(A, B, C, D), BLK)


def plate_closed_loop():
    """Synthetic plate of tests/design closed by a full-order H-inf controller (SB10AD), alpha = 0."""
    sys.path.insert(0, str(ROOT / "tests" / "design"))
    import synthetic  # test helper: plate-like plant with modal UReals and UComplex blocks

    from flexreshape.design import closed_loop, generalized_plant
    from flexreshape.design.reference import reference_model
    from flexreshape.design.weights import design_weights

    G = synthetic.nominal_plant()
    W = design_weights(synthetic.noise_weight(), 0.05)
    gp = generalized_plant(synthetic.uncertain_plant(), reference_model(G), W, alpha=0.0)
    K = control.hinfsyn(gp.nominal(), gp.nmeas, gp.ncon)[0]
    return closed_loop(gp, K)


def _timed(f):
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


def paper_structure_sweep():
    usys = paper_like_system()
    omega = np.logspace(0, np.log10(2000.0), N_FREQ)
    t_rs, rs = _timed(lambda: robust_stability(usys, omega))
    print(f"structure: 14 real scalars x2 + 4 complex scalars, M11 32x32, {usys.M.nstates} states")
    print(
        f"robust_stability over {N_FREQ} frequencies (interval certificate on): {t_rs:.2f} s, "
        f"{len(rs.omega)} points after gap filling, fully certified: {rs.fully_certified} "
        f"(target <= 10 s)"
    )
    print(
        f"  mu peak in [{rs.mu_lower_peak:.4f}, {rs.mu_upper_peak:.4f}]: upper/lower - 1 = "
        f"{100 * (rs.mu_upper_peak / rs.mu_lower_peak - 1):.2f} %, critical frequency "
        f"{rs.critical_frequency:.3f} rad/s"
    )
    w_peak = float(rs.omega[int(np.argmax(rs.mu_upper))])
    M11 = usys.lft_response(np.array([w_peak]))[0, :32, :32]
    t_full, full = _timed(lambda: mu_bounds(M11, BLK))
    print(
        f"mu_bounds at the sweep's largest upper bound ({w_peak:.3f} rad/s), cold start: "
        f"{t_full:.2f} s, upper {full.upper:.5f}, lower {full.lower:.5f}"
    )
    n_lmi = int(os.environ.get("FLEXRESHAPE_BENCH_LMI_POINTS", "1"))
    if n_lmi <= 0:
        return t_full
    sys.path.insert(0, str(ROOT / "tests" / "analysis"))
    from lmi_reference import lmi_mu_upper  # cvxpy: benchmark/test dependency only

    w_lmi = [w_peak, float(omega[N_FREQ // 3])][:n_lmi]
    M_lmi = usys.lft_response(np.array(w_lmi))[:, :32, :32]
    t_lmi, lmi = _timed(lambda: [lmi_mu_upper(Mk, BLK, rel_tol=1e-5) for Mk in M_lmi])
    t_lmi /= len(w_lmi)
    print(
        f"LMI path (cvxpy/Clarabel bisection to 1e-5): {t_lmi:.1f} s per frequency "
        f"({len(w_lmi)} measured), extrapolated to {N_FREQ}: {t_lmi * N_FREQ:.0f} s; "
        f"speed-up of the certified sweep: {t_lmi * N_FREQ / t_rs:.0f}x (target >= 1000x)"
    )
    print(
        f"  at {w_peak:.3f} rad/s: LMI {lmi[0]:.5f}; mu_bounds upper / LMI - 1 = "
        f"{100 * (full.upper / lmi[0] - 1):+.3f} %; certified sweep peak (incl. the 0.1 % interval "
        f"inflation) / LMI - 1 = {100 * (rs.mu_upper_peak / lmi[0] - 1):+.3f} % (target <= 0.5 %); "
        f"LMI / peak lower bound - 1 = {100 * (lmi[0] / rs.mu_lower_peak - 1):.2f} %"
    )
    for w, ref, Mk in zip(w_lmi[1:], lmi[1:], M_lmi[1:], strict=True):
        b = mu_bounds(Mk, BLK).upper
        print(
            f"  at {w:.3f} rad/s: LMI {ref:.5f}; mu_bounds upper / LMI - 1 = {100 * (b / ref - 1):+.3f} %"
        )
    return t_full


def pipeline_size_loops(t_full_32):
    print(
        "closed loops of the pipeline's size, robust_stability(omega=None, certify_intervals=True):"
    )
    cases = [
        ("60 states, paper structure 32x32, zeta 0.5 %", paper_like_system(7, 30, 0.005), t_full_32)
    ]
    try:
        M = plate_closed_loop()
        Mp = M.lft_response(np.array([2 * np.pi * 10.0]))[0, : M.nz, : M.nw]
        t_ref, _ = _timed(lambda: mu_bounds(Mp, M.blk))
        cases.append((f"synthetic plate + H-inf K, {M.M.nstates} states, {M.nz}x{M.nw}", M, t_ref))
    except Exception as exc:  # the design package or SB10AD unavailable: report and go on
        print(f"  (synthetic plate closed loop not built: {exc})")
    for label, usys, t_ref in cases:
        t, rs = _timed(lambda u=usys: robust_stability(u))
        print(
            f"  {label}: {t:.2f} s for {len(rs.omega)} frequencies = {t / t_ref:.1f} single-frequency "
            f"mu_bounds calls; mu in [{rs.mu_lower_peak:.4g}, {rs.mu_upper_peak:.4g}], fully "
            f"certified: {rs.fully_certified}"
        )


_STACK_CHILD = r"""
import json, sys, time
import numpy as np
from flexreshape.analysis import mu_bounds
try:  # count the matrices evaluated by the batched D-G objective (absent in the sequential sweep)
    from flexreshape.analysis.mu_stack import StackUpperSolver
    count = [0]
    objective = StackUpperSolver.objective
    def counted(self, M, X, tau, scale):
        count[0] += X.shape[0]
        return objective(self, M, X, tau, scale)
    StackUpperSolver.objective = counted
except ImportError:
    count = [-1]
S = np.load(sys.argv[1])
blk = json.loads(sys.argv[2])
t0 = time.perf_counter()
r = mu_bounds(S, blk)
t = time.perf_counter() - t0
np.save(sys.argv[3], np.array([r.upper, r.lower]))
print(json.dumps(dict(t=t, evals=count[0] / S.shape[0])))
"""


def _stack_run(S, src, openblas_one, workdir, tag):
    """mu_bounds(S, BLK) in a subprocess with the package at ``src``.

    Returns (time, upper, lower, evaluations of the D-G objective per point; -1 if not counted).
    """
    env = {
        k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
    }
    if openblas_one:
        env["OPENBLAS_NUM_THREADS"] = "1"
    env["PYTHONPATH"] = str(src)
    f_in, f_out = Path(workdir) / f"{tag}_in.npy", Path(workdir) / f"{tag}_out.npy"
    np.save(f_in, S)
    out = subprocess.run(
        [sys.executable, "-c", _STACK_CHILD, str(f_in), json.dumps(BLK), str(f_out)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    up, lo = np.load(f_out)
    return rec["t"], up, lo, rec["evals"]


def _median_gap(up, lo):
    ok = lo > 0
    return float(np.median(up[ok] / lo[ok] - 1.0)), int(ok.sum())


def stack_bounds():
    """mu_bounds on the 1000-point stack, this code (both threading settings) against the old code."""
    usys = paper_like_system()
    omega = np.logspace(0, np.log10(2000.0), N_STACK)
    S = np.asarray(usys.lft_response(omega))[:, :32, :32]
    new_src = ROOT / "src"
    with tempfile.TemporaryDirectory() as tmp:
        old_src = Path(tmp) / "old"
        old_src.mkdir()
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", OLD_REF, "src"], capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(old_src)], input=archive, check=True)
        t_old, up_old, lo_old, ev_old = _stack_run(S, old_src / "src", False, tmp, "old")
        t_new, up, lo, ev = _stack_run(S, new_src, False, tmp, "new")
        t_one, up1, lo1, _ = _stack_run(S, new_src, True, tmp, "new1")
    g_old, _ = _median_gap(up_old, lo_old)
    g, n_lo = _median_gap(up, lo)
    g1, _ = _median_gap(up1, lo1)
    print(f"stack of {N_STACK} frequencies, 32x32 paper structure (threading unset unless stated):")
    print(
        f"  code at {OLD_REF}: {t_old:.1f} s, {ev_old:.1f} D-G evaluations per point, median gap "
        f"{100 * g_old:.2f} %"
    )
    print(
        f"  this code: {t_new:.1f} s (target <= 10 s), {ev:.1f} D-G evaluations per point, median "
        f"gap {100 * g:.2f} % (target <= 2 %; {n_lo} points with a lower bound); old / new time = "
        f"{t_old / t_new:.2f}x"
    )
    print(
        f"  this code, OPENBLAS_NUM_THREADS=1: {t_one:.1f} s, median gap {100 * g1:.2f} %; "
        f"unset / =1 = {t_new / t_one:.2f}"
    )
    ru, rl = up / up_old, lo / np.where(lo_old > 0, lo_old, np.nan)
    q = [0.0, 0.5, 1.0]
    print(
        f"  new / old upper bound per point: min, median, max = "
        f"{', '.join(f'{v:.5f}' for v in np.quantile(ru, q))}; lower: "
        f"{', '.join(f'{v:.5f}' for v in np.nanquantile(rl, q))}"
    )
    k = int(np.argmax(up))
    print(
        f"  peak {up[k]:.4f} at {omega[k]:.2f} rad/s with lower {lo[k]:.4f} (old code: "
        f"{up_old[k]:.4f}, {lo_old[k]:.4f})"
    )
    p = LMI_POINT
    print(
        f"  point {p} ({omega[p]:.2f} rad/s), LMI {LMI_VALUE}: this code upper / LMI - 1 = "
        f"{100 * (up[p] / LMI_VALUE - 1):+.3f} %, lower {lo[p]:.4f} (LMI / lower - 1 = "
        f"{100 * (LMI_VALUE / lo[p] - 1):.2f} %); old code upper / LMI - 1 = "
        f"{100 * (up_old[p] / LMI_VALUE - 1):+.3f} %"
    )
    # Points whose gap at the LMI-level upper bound is above 2 %: the old code's upper bounds are
    # within 0.03 % of the LMI optimum where it was measured, so its gaps stand in for the LMI's.
    lmi_gap = up_old / np.maximum(lo, lo_old) - 1.0
    print(
        f"  gap upper / best lower of both codes - 1, old upper: median {100 * np.median(lmi_gap):.2f} %, "
        f"{100 * np.mean(lmi_gap > 0.02):.0f} % of the points above 2 %"
    )


def stack_lower_reference():
    """The stack's lower bounds against the sigma_min continuation (independent of the package)."""
    sys.path.insert(0, str(ROOT / "tests" / "analysis"))
    from smin_reference import channels, smin_lower

    usys = paper_like_system()
    omega = np.logspace(0, np.log10(2000.0), N_STACK)
    S = np.asarray(usys.lft_response(omega))[:, :32, :32]
    r = mu_bounds(S, BLK)
    chan, nq, _ = channels(BLK)
    first = np.array([np.flatnonzero(chan == i)[0] for i in range(chan.max() + 1)])

    def params(k):
        d = np.diag(r.delta[k]) * r.lower[k]
        return np.concatenate([d[first[:nq]].real, np.angle(d[first[nq:]])])

    t0 = time.perf_counter()
    ks = np.arange(0, N_STACK, REF_EVERY)
    best = np.array(r.lower, dtype=float)
    for k in ks:
        b0 = 0.97 * r.lower[k] if r.lower[k] > 0 else 0.5 * r.upper[k]
        starts = [params(k)] if r.lower[k] > 0 else []
        beta, _, _ = smin_lower(S[k], BLK, b0, n_starts=N_REF_RANDOM, seed=int(k), starts=starts)
        best[k] = max(best[k], beta)
    gap, gap_ref = r.upper[ks] / r.lower[ks] - 1.0, r.upper[ks] / best[ks] - 1.0
    gain = best[ks] / r.lower[ks] - 1.0
    print(
        f"lower bounds against the sigma_min continuation at every {REF_EVERY}th point "
        f"({ks.size} points, from the returned perturbation and {N_REF_RANDOM} random starts, "
        f"{time.perf_counter() - t0:.0f} s): median gap {100 * np.median(gap):.2f} % -> "
        f"{100 * np.median(gap_ref):.2f} % with the best of both; lower raised by median "
        f"{100 * np.median(gain):.3f} %, max {100 * np.max(gain):.2f} % (at "
        f"{omega[ks[np.argmax(gain)]]:.1f} rad/s)"
    )
    p = LMI_POINT
    beta, _, reached = smin_lower(S[p], BLK, 0.99 * r.lower[p], n_starts=N_REF_410, seed=1)
    print(
        f"  point {p}: {len(reached)} of {N_REF_410} random starts reach {0.99 * r.lower[p]:.4f}; "
        f"their maxima {min(reached):.5f} .. {max(reached):.5f}; the stack's lower bound "
        f"{r.lower[p]:.5f}; LMI / best - 1 = {100 * (LMI_VALUE / max(beta, r.lower[p]) - 1):.2f} %"
    )


def main():
    parts = os.environ.get("FLEXRESHAPE_BENCH_MU_PARTS", "sweep,loops,stack").split(",")
    print(f"load average at start: {os.getloadavg()[0]:.1f} (2 cores)")
    if "sweep" in parts:
        t_full = paper_structure_sweep()
        if "loops" in parts:
            pipeline_size_loops(t_full)
    if "stack" in parts:
        stack_bounds()
    if "lower" in parts:
        stack_lower_reference()
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
