"""Worst-case gains (``wcgain``) on the pipeline's closed loops M(alpha): new path against the old one.

The analyze stage needs eight cases: channels e_p and e_u1, epsilon 0.5 and 1, alpha -1 and 1, on the
coarse worst-case grid of ``analyze_design`` (30 log points + 3 per lightly damped pole, 338 points on
the full run). For each case the benchmark prints the time of ``worst_case_gain``, its bounds, their
ratio and whether the upper bound is certified at all frequencies. The reference is the previous
implementation (per-frequency bisection of the robust-performance mu test), loaded from the git
history of ``src/flexreshape/analysis/worst_case.py`` and run in the same process on the first
``FLEXRESHAPE_BENCH_OLD_CASES`` cases (default 1: it takes minutes per case; 0 skips it).

The loops come from a full ``make reproduce`` run directory (``FLEXRESHAPE_BENCH_RUN``, default
``/tmp/s2final2``); without one the benchmark says so and stops. Timings depend on the load of the
shared 2-core machine (printed); run with one BLAS thread (``OPENBLAS_NUM_THREADS=1``).
Usage: ``python -m benchmarks wcgain``.
"""

import os
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OLD_COMMIT = "878de4c^"  # the last version with per-frequency bisection
CASES = [(ch, e, a) for ch in ("p", "u1") for e in (1.0, 0.5) for a in (-1.0, 1.0)]


def _old_worst_case_gain():
    """The previous ``worst_case_gain`` from git, as a function (None when git has no history)."""
    try:
        src = subprocess.run(
            ["git", "show", f"{OLD_COMMIT}:src/flexreshape/analysis/worst_case.py"],
            cwd=ROOT, capture_output=True, text=True, check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    mod = types.ModuleType("worst_case_bisection")
    sys.modules[mod.__name__] = mod  # dataclasses look their module up there
    exec(compile(src, "worst_case_bisection.py", "exec"), mod.__dict__)  # noqa: S102
    return mod.worst_case_gain


def pipeline_cases(run_dir):
    from flexreshape import stages
    from flexreshape.design.robustness import (
        analysis_frequencies,
        channel_system,
        design_closed_loop,
        generalized_plant,
    )
    from flexreshape.pipeline import Context, default_config

    ctx = Context(Path(run_dir), default_config(quick=False))
    G_exp, _, ref, weights = stages._design_inputs(ctx)
    K = stages._designed_controller(ctx)
    loops = {a: design_closed_loop(G_exp, ref, weights, K, a) for a in (-1.0, 0.0, 1.0)}
    three = [loops[-1.0], loops[0.0], loops[1.0]]
    # The grids of analyze_design: the stability grid's range, then the coarse worst-case grid.
    omega = analysis_frequencies(three, n_log=100, n_per_mode=7)
    w_wc = analysis_frequencies(three, (omega[0] / (2 * np.pi), omega[-1] / (2 * np.pi)),
                                n_log=30, n_per_mode=3)
    gp = generalized_plant(G_exp, ref, weights, alpha=-1.0)
    names = (gp.input_names, gp.output_names)
    chans = {(ch, a): channel_system(loops[a], ch, *names) for ch in ("p", "u1") for a in (-1.0, 1.0)}
    return chans, w_wc


def _report(tag, t, cpu, r):
    ratio = r.upper / r.lower if np.isfinite(r.upper) and r.lower > 0 else float("nan")
    return (f"{tag}: {t:7.1f} s wall, {cpu:7.1f} s CPU, bounds [{r.lower:.5g}, {r.upper:.5g}] (upper/lower {ratio:.4f}), "
            f"fully certified {r.fully_certified}, critical {r.critical_frequency:.4f} rad/s, "
            f"{r.omega.size} points")


def main():
    from flexreshape.analysis import worst_case_gain
    from flexreshape.design.robustness import scale_uncertainty

    run_dir = os.environ.get("FLEXRESHAPE_BENCH_RUN", "/tmp/s2final2")
    if not (Path(run_dir) / "models" / "G_exp.npz").exists():
        print(f"no full-run models in {run_dir} (set FLEXRESHAPE_BENCH_RUN): nothing to measure")
        return
    n_old = int(os.environ.get("FLEXRESHAPE_BENCH_OLD_CASES", "1"))
    old = _old_worst_case_gain() if n_old > 0 else None
    print(f"load average at start: {os.getloadavg()[0]:.1f} (2 cores)")
    chans, w_wc = pipeline_cases(run_dir)
    print(f"worst-case grid: {w_wc.size} frequencies; M: {chans[('p', -1.0)].M.nstates} states, "
          f"{chans[('p', -1.0)].nz} uncertainty channels, blocks {len(chans[('p', -1.0)].blk)}")
    total = 0.0
    for i, (ch, e, a) in enumerate(CASES):
        C = scale_uncertainty(chans[(ch, a)], e)
        t0, c0 = time.perf_counter(), time.process_time()
        r = worst_case_gain(C, w_wc)
        t, cpu = time.perf_counter() - t0, time.process_time() - c0
        total += cpu
        print(_report(f"[{ch:2s} eps {e:g} alpha {a:+g}] new", t, cpu, r), flush=True)
        if old is not None and i < n_old:
            t0, c0 = time.perf_counter(), time.process_time()
            r_old = old(C, w_wc)
            t_old, cpu_old = time.perf_counter() - t0, time.process_time() - c0
            print(_report(f"[{ch:2s} eps {e:g} alpha {a:+g}] old", t_old, cpu_old, r_old), flush=True)
            print(f"  speed-up (CPU) {cpu_old / cpu:.1f}x; new lower / old lower "
                  f"{r.lower / r_old.lower:.4f}, new upper / old upper {r.upper / r_old.upper:.4f}",
                  flush=True)
    # With one BLAS thread the CPU time is what an idle core would take.
    print(f"eight cases: {total:.1f} s CPU in total (target <= 8 s per case on an idle core)")
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
