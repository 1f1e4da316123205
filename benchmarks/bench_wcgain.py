"""Worst-case gains (``wcgain``) on the pipeline's closed loops M(alpha): this tree against an older one.

The analyze stage needs eight cases: channels e_p and e_u1, epsilon 0.5 and 1, alpha -1 and 1, on the
coarse worst-case grid of ``analyze_design`` (30 log points + 3 per lightly damped pole). For each case
the benchmark prints the CPU time of ``worst_case_gain``, its bounds, their ratio and whether the upper
bound is certified at all frequencies, for the working tree ("new") and for the package as it was at
``FLEXRESHAPE_BENCH_OLD`` (default ``15a5bac``, the end of session 3: closed-form skewed-mu bound with a
dense BFGS; ``git archive`` of ``src/flexreshape`` into a temporary directory). Both run in worker
subprocesses of the same benchmark run, one case at a time, alternating which goes first, so they see
the same load; the CPU time is measured inside the worker around the ``worst_case_gain`` call only.

The loops come from full ``make reproduce`` run directories (``FLEXRESHAPE_BENCH_RUN``, comma-separated;
default ``/tmp/s3/full4`` (32 uncertainty channels: 14 real scalars repeated twice, 4 complex) and
``/tmp/s2final2`` (52 channels: two 10-fold repeated real scalars, 12 repeated twice, 4 complex));
directories without models are skipped. ``FLEXRESHAPE_BENCH_CASES`` selects case indices (0-7, default
all). Timings depend on the load of the shared 2-core machine (printed); the workers run with one BLAS
thread. Usage: ``python -m benchmarks wcgain``.
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OLD_COMMIT = os.environ.get("FLEXRESHAPE_BENCH_OLD", "15a5bac")
CASES = [(ch, e, a) for ch in ("p", "u1") for e in (1.0, 0.5) for a in (-1.0, 1.0)]
RUNS = "/tmp/s3/full4,/tmp/s2final2"


def pipeline_cases(run_dir):
    """Performance channels of the pipeline's loops at alpha = -1, 1 and the worst-case grid."""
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


def _worker(run_dir, index):
    """Run one case with whatever ``flexreshape`` is first on sys.path; print one JSON line.

    ``index`` 0-7 is a worst-case gain case; "rs-1" / "rs+1" is ``robust_stability`` of the loop at
    alpha = -1 / +1 (default grid, interval certificate), as the analyze stage calls it.
    """
    from flexreshape.analysis import robust_stability, worst_case_gain
    from flexreshape.design.robustness import scale_uncertainty

    chans, w_wc = pipeline_cases(run_dir)
    if isinstance(index, str):
        C = chans[("p", float(index[2:]))]
        c0 = time.process_time()
        r = robust_stability(C)
        cpu = time.process_time() - c0
        print("RESULT " + json.dumps(dict(cpu=cpu, lower=r.margin_lower, upper=r.margin_upper,
                                          full=bool(r.fully_certified), n=int(r.omega.size))),
              flush=True)
        return
    ch, e, a = CASES[index]
    C = scale_uncertainty(chans[(ch, a)], e)
    c0 = time.process_time()
    r = worst_case_gain(C, w_wc)
    cpu = time.process_time() - c0
    info = dict(cpu=cpu, lower=r.lower, upper=r.upper, full=bool(r.fully_certified),
                wc=r.critical_frequency, n=int(r.omega.size), grid=int(w_wc.size),
                states=int(C.M.nstates), nz=int(C.nz), blocks=len(C.blk))
    print("RESULT " + json.dumps(info), flush=True)


def _run(src, run_dir, index):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(src), str(ROOT)]))
    out = subprocess.run([sys.executable, "-c",
                          "import sys; from benchmarks.bench_wcgain import _worker; "
                          f"_worker({str(run_dir)!r}, {index!r})"],
                         env=env, capture_output=True, text=True, cwd=ROOT)
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"worker failed on {run_dir} case {index}:\n{out.stderr[-2000:]}")


def _old_tree(tmp):
    """``src`` of the package at OLD_COMMIT, extracted into tmp (None when git has no history)."""
    try:
        tar = subprocess.run(["git", "archive", OLD_COMMIT, "src/flexreshape"], cwd=ROOT,
                             capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=tar, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return Path(tmp) / "src"


def _fmt(r):
    ratio = r["upper"] / r["lower"] if np.isfinite(r["upper"]) and r["lower"] > 0 else float("nan")
    return (f"{r['cpu']:6.1f} s CPU [{r['lower']:.6g}, {r['upper']:.6g}] ({ratio:.4f}) "
            f"{'certified' if r['full'] else 'not certified'}, {r['n']} points")


def main():
    runs = [r for r in os.environ.get("FLEXRESHAPE_BENCH_RUN", RUNS).split(",")
            if (Path(r) / "models" / "G_exp.npz").exists()]
    if not runs:
        print("no full-run models (set FLEXRESHAPE_BENCH_RUN): nothing to measure")
        return
    sel = [int(i) for i in os.environ.get("FLEXRESHAPE_BENCH_CASES", "0,1,2,3,4,5,6,7").split(",")]
    print(f"load average at start: {os.getloadavg()[0]:.1f} (2 cores); old = {OLD_COMMIT}")
    with tempfile.TemporaryDirectory() as tmp:
        old_src = _old_tree(tmp)
        for run_dir in runs:
            tot = {"new": 0.0, "old": 0.0}
            for n, i in enumerate(sel):
                ch, e, a = CASES[i]
                order = [("new", ROOT / "src"), ("old", old_src)]
                if n % 2:
                    order.reverse()
                res = {tag: _run(src, run_dir, i) for tag, src in order if src is not None}
                if n == 0:
                    r = res["new"]
                    print(f"{run_dir}: {r['states']} states, {r['nz']} uncertainty channels in "
                          f"{r['blocks']} blocks, {r['grid']} grid points")
                for tag in ("new", "old"):
                    if tag in res:
                        tot[tag] += res[tag]["cpu"]
                        print(f"  [e_{ch:2s} eps {e:g} alpha {a:+g}] {tag}: {_fmt(res[tag])}", flush=True)
                if "old" in res and np.isfinite(res["old"]["upper"]):
                    o, w = res["old"], res["new"]
                    print(f"    CPU old/new {o['cpu'] / w['cpu']:.2f}x; upper new/old "
                          f"{w['upper'] / o['upper']:.5f}; lower new/old {w['lower'] / o['lower']:.5f}",
                          flush=True)
            print(f"  total CPU: new {tot['new']:.1f} s, old {tot['old']:.1f} s "
                  f"(target <= 8 s per bounded case)")
            if os.environ.get("FLEXRESHAPE_BENCH_RS", "1") == "1":
                for n, tag_a in enumerate(("rs-1", "rs+1")):
                    order = [("new", ROOT / "src"), ("old", old_src)]
                    if n % 2:
                        order.reverse()
                    res = {tag: _run(src, run_dir, tag_a) for tag, src in order if src is not None}
                    for tag in ("new", "old"):
                        if tag in res:
                            r = res[tag]
                            print(f"  [robust_stability alpha {tag_a[2:]}] {tag}: {r['cpu']:6.1f} s CPU, "
                                  f"margin [{r['lower']:.5g}, {r['upper']:.5g}], "
                                  f"{'certified' if r['full'] else 'not certified'}, {r['n']} points",
                                  flush=True)
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
