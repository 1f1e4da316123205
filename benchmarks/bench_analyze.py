"""The analyze stage and its main pieces: this tree against an older one, serial against a pool.

Parts (``FLEXRESHAPE_BENCH_ANALYZE_PARTS``, comma-separated, default ``alphas,pool``), on the
closed loops M(alpha) of a full run directory:

- ``alphas``: ``robust_stability`` of the whole Delta with the interval certificate (what the
  stage does per alpha) at ``FLEXRESHAPE_BENCH_ALPHAS`` (default -1, -0.4, 0.4, 1: an even count,
  so that the two workers of ``pool`` get equal shares), once with the package as it was at
  ``FLEXRESHAPE_BENCH_OLD`` (default ``fe1eba6``; ``git archive`` of ``src/flexreshape`` into a
  temporary directory) and once with this tree, each in a subprocess with one BLAS thread,
  alternating which goes first: CPU time, bounds, grid points added, ``fully_certified``;
- ``pool``: ``stability_sweep`` (combined Delta, certified) over those alphas, and two of the
  stage's worst-case gains, serially and in a 2-process pool (:func:`flexreshape.parallel.local_pool`)
  in this process, one after the other: wall times (the pool's start-up, about 2 s of imports per
  worker, not included), CPU time of the serial run and of each worker, and whether the results
  are equal bit for bit. On a loaded machine the wall ratio says little (the pool's processes
  share the cores with everything else); the CPU ratio serial / larger worker is the speed-up an
  idle machine with two free cores gives.
- ``stage``: the whole analyze stage (``stages.analyze_stage`` on a copy of the run directory) with
  the old package (serial: it has no pool) and with this tree on every usable core (and serially,
  ``FLEXRESHAPE_WORKERS=1``, with ``FLEXRESHAPE_BENCH_STAGE_SERIAL=1``); wall time, CPU time of
  all its processes, and the summary's mu bounds, margin and worst-case bounds of each. Minutes
  per run.

The run directory is ``FLEXRESHAPE_BENCH_RUN`` (default ``/tmp/s8/run_base``: a finished
``flexreshape reproduce`` directory; it is only read, copies go to a temporary directory).
Timings depend on the load of the machine (printed); compare the ratios measured in one run.
Usage: ``python -m benchmarks analyze``.
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OLD_COMMIT = os.environ.get("FLEXRESHAPE_BENCH_OLD", "fe1eba6")
RUN = os.environ.get("FLEXRESHAPE_BENCH_RUN", "/tmp/s8/run_base")
ALPHAS = [float(a) for a in os.environ.get("FLEXRESHAPE_BENCH_ALPHAS", "-1,-0.4,0.4,1").split(",")]

# One robust_stability call in a worker: the loop and grid of analyze_design.
_RS_WORKER = r"""
import json, sys, time
from pathlib import Path
from flexreshape import stages
from flexreshape.analysis import robust_stability
from flexreshape.design.robustness import analysis_frequencies, design_closed_loop
from flexreshape.pipeline import Context, default_config
run, alpha = sys.argv[1], float(sys.argv[2])
ctx = Context(Path(run), default_config(quick=False))
G_exp, _, ref, weights = stages._design_inputs(ctx)
K = stages._designed_controller(ctx)
three = [design_closed_loop(G_exp, ref, weights, K, a) for a in (-1.0, 0.0, 1.0)]
omega = analysis_frequencies(three, n_log=100, n_per_mode=7)
M = design_closed_loop(G_exp, ref, weights, K, alpha)
t0 = time.process_time()
rs = robust_stability(M, omega, seed=0, certify_intervals=True)
cpu = time.process_time() - t0
print(json.dumps({"cpu": cpu, "upper": rs.mu_upper_peak, "lower": rs.mu_lower_peak,
                  "added": int(rs.omega.size - omega.size), "full": bool(rs.fully_certified)}))
"""

# The analyze stage on a run directory (a plain Context, as the pipeline gives it).
_STAGE_WORKER = r"""
import json, resource, sys, time
from pathlib import Path
from flexreshape import stages
from flexreshape.pipeline import Context, default_config

def children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime

if __name__ == "__main__":
    ctx = Context(Path(sys.argv[1]), default_config(quick=False), log=lambda m: None,
                  results={"design": {}, "greybox": {}})
    t0, c0, k0 = time.perf_counter(), time.process_time(), children_cpu()
    s = stages.analyze_stage(ctx)["summary"]
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0 + children_cpu() - k0
    wc = {f"{ch}/{e}": [v["lower"], v["upper"]] for ch, d in s["worst_case"].items()
          for e, v in d.items()}
    print(json.dumps({"wall": wall, "cpu": cpu, "mu": [s["mu_peak_lower"], s["mu_peak_upper"]],
                      "margin": s["stability_margin"], "certified": s["mu_fully_certified"],
                      "wc": wc}))
"""


def _load():
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def _env(src, **extra):
    return dict(os.environ, PYTHONPATH=str(src), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                MKL_NUM_THREADS="1", MPLBACKEND="Agg", **extra)


def _worker(code, args, src, **extra):
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], env=_env(src, **extra),
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _old_tree(tmp):
    """``src`` of OLD_COMMIT extracted into tmp, or None if git cannot provide it."""
    try:
        tar = subprocess.run(["git", "archive", OLD_COMMIT, "src/flexreshape"], cwd=ROOT,
                             capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tmp)], input=tar, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return Path(tmp) / "src"


def _loops(run):
    from flexreshape import stages
    from flexreshape.design.robustness import analysis_frequencies, design_closed_loop
    from flexreshape.pipeline import Context, default_config

    ctx = Context(Path(run), default_config(quick=False))
    G_exp, _, ref, weights = stages._design_inputs(ctx)
    K = stages._designed_controller(ctx)
    three = [design_closed_loop(G_exp, ref, weights, K, a) for a in (-1.0, 0.0, 1.0)]
    omega = analysis_frequencies(three, n_log=100, n_per_mode=7)
    w_wc = analysis_frequencies(three, (omega[0] / (2 * np.pi), omega[-1] / (2 * np.pi)),
                                n_log=30, n_per_mode=3)
    return G_exp, ref, weights, K, omega, w_wc


def _warm(_):
    """Import the analysis in a pool worker (spawn starts a fresh interpreter): not timed. Returns
    the worker's pid and CPU time so far; the sleep makes every worker take one of these tasks."""
    import flexreshape.design.robustness  # noqa: F401

    time.sleep(1.0)
    return os.getpid(), time.process_time()


def _equal(a, b):
    import dataclasses

    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) and not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            return False
    return True


def alphas(old_src):
    print(f"robust_stability per alpha (certified), CPU s; old = {OLD_COMMIT}, new = this tree")
    print("| alpha | old CPU | new CPU | old / new | old [lower, upper] | new [lower, upper] | "
          "points added old / new | certified old / new |")
    print("|---|---|---|---|---|---|---|---|")
    for i, a in enumerate(ALPHAS):
        order = [("old", old_src), ("new", ROOT / "src")]
        res = {}
        for name, src in (order if i % 2 == 0 else order[::-1]):
            res[name] = _worker(_RS_WORKER, [RUN, a], src) if src is not None else None
        o, n = res["old"], res["new"]
        if o is None:
            print(f"| {a:+.1f} | - | {n['cpu']:.1f} | - | - | [{n['lower']:.5f}, {n['upper']:.5f}] | "
                  f"- / {n['added']} | - / {n['full']} |")
            continue
        print(f"| {a:+.1f} | {o['cpu']:.1f} | {n['cpu']:.1f} | {o['cpu'] / n['cpu']:.2f} | "
              f"[{o['lower']:.5f}, {o['upper']:.5f}] | [{n['lower']:.5f}, {n['upper']:.5f}] | "
              f"{o['added']} / {n['added']} | {o['full']} / {n['full']} |", flush=True)


def pool():
    from flexreshape.design.plant import generalized_plant
    from flexreshape.design.robustness import (
        design_closed_loop,
        performance_sweep,
        stability_sweep,
        uncertainty_subsets,
    )
    from flexreshape.parallel import local_pool

    G_exp, ref, weights, K, omega, w_wc = _loops(RUN)
    loops = [design_closed_loop(G_exp, ref, weights, K, a) for a in ALPHAS]
    comb = {"combined": uncertainty_subsets(loops[0])["combined"]}
    gp = generalized_plant(G_exp, ref, weights, alpha=-1.0)
    wc_loops = [loops[int(np.argmin(np.abs(np.array(ALPHAS) - a)))] for a in (-1.0, 1.0)]

    def stab(ex):
        return stability_sweep(loops, ALPHAS, omega, subsets=comb, certify=True, executor=ex)

    def perf(ex):
        return performance_sweep(wc_loops, [-1.0, 1.0], w_wc, channels=("p",), epsilons=(1.0,),
                                 names=(gp.input_names, gp.output_names), executor=ex)

    print(f"\nserial against a 2-process pool (load {_load():.1f})")
    print("| piece | serial wall s | pool wall s | wall ratio | serial CPU s | pool CPU s per worker | "
          "serial CPU / larger worker CPU | identical |")
    print("|---|---|---|---|---|---|---|---|")
    for label, run in ((f"stability_sweep, {len(ALPHAS)} alphas", stab),
                       ("worst-case gains, e_p, epsilon 1, alpha -1 and 1", perf)):
        t0, c0 = time.perf_counter(), time.process_time()
        ser = run(None)
        t_ser, c_ser = time.perf_counter() - t0, time.process_time() - c0
        with local_pool(2) as ex:
            before = dict(ex.map(_warm, range(2)))
            t0 = time.perf_counter()
            par = run(ex)
            t_par = time.perf_counter() - t0
            after = dict(ex.map(_warm, range(2)))
        # CPU per worker during the timed part: on an idle 2-core machine the pool's wall time is
        # about the larger of the two (the work per worker), the serial one the CPU of the serial run
        work = [after[p] - before[p] for p in before if p in after]
        same = all(_equal(ser[k], par[k]) for k in ser)
        print(f"| {label} | {t_ser:.1f} | {t_par:.1f} | {t_ser / t_par:.2f} | {c_ser:.1f} | "
              f"{' + '.join(f'{w:.1f}' for w in work)} | {c_ser / max(work):.2f} | {same} |", flush=True)


def stage(old_src):
    print(f"\nthe analyze stage on a copy of {RUN} (load {_load():.1f} at start)")
    print("| code | workers | wall s | CPU s (all processes) | mu [lower, upper] | margin | certified | "
          "worst case [lower, upper] |")
    print("|---|---|---|---|---|---|---|---|")
    runs = [("old " + OLD_COMMIT, old_src, "1"), ("new", ROOT / "src", "")]
    if os.environ.get("FLEXRESHAPE_BENCH_STAGE_SERIAL") == "1":
        runs.insert(1, ("new", ROOT / "src", "1"))
    for label, src, workers in runs:
        if src is None:
            continue
        with tempfile.TemporaryDirectory() as tmp:
            run = Path(tmp) / "run"
            shutil.copytree(RUN, run, ignore=shutil.ignore_patterns("figures", "report.html"))
            extra = {"FLEXRESHAPE_WORKERS": workers} if workers else {}
            r = _worker(_STAGE_WORKER, [run], src, **extra)
        wc = ", ".join(f"{k} [{lo:.4f}, {up:.4f}]" for k, (lo, up) in r["wc"].items())
        print(f"| {label} | {workers or 'all'} | {r['wall']:.1f} | {r['cpu']:.1f} | "
              f"[{r['mu'][0]:.5f}, {r['mu'][1]:.5f}] | "
              f"[{r['margin'][0]:.4f}, {r['margin'][1]:.4f}] | {r['certified']} | {wc} |", flush=True)
    print(f"(load {_load():.1f} at end)")


def main():
    if not (Path(RUN) / "controller.json").exists():
        print(f"skipped: {RUN} is not a finished run directory (set FLEXRESHAPE_BENCH_RUN)")
        return
    parts = os.environ.get("FLEXRESHAPE_BENCH_ANALYZE_PARTS", "alphas,pool").split(",")
    with tempfile.TemporaryDirectory() as tmp:
        old_src = _old_tree(tmp)
        if old_src is None:
            print(f"(git archive {OLD_COMMIT} failed: new code only)")
        if "alphas" in parts:
            alphas(old_src)
        if "pool" in parts:
            pool()
        if "stage" in parts:
            stage(old_src)


if __name__ == "__main__":
    main()
