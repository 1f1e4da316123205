"""The design stage's synthesis on a run's identified models, on one process and on two.

``design_controller`` with the pipeline's recipe (``recipes/esa_plate.toml``: modal start, 17
plants, warm-started certified max, the channels robust phase, the hinfsyn levels) and then the
21-alpha limit sweep, once with ``workers=1`` and no executor (every task in this process: the
arithmetic of the serial code) and once with ``workers=2`` (the level-set tests split with a forked
``LevelSetWorker``) and a two-process spawn pool (``local_pool(2)``: the robust phase's per-alpha
mu analyses, the levels and the sweep; the pool is started before the clock, as the design stage
starts it once for the stage). The two designs are compared bit for bit; the report gives the wall-clock and
main-process CPU time of each phase and the ratios.

Timings depend on the machine load (the machine is shared): the load average is printed before
and after; two workers cannot do better than 2x on two cores, and do worse when other work runs.

Usage: ``python -m benchmarks design_stage`` with ``FLEXRESHAPE_BENCH_RUN`` a run directory whose
identify stage has finished (default ``runs/latest``) and optionally
``FLEXRESHAPE_BENCH_DESIGN_ITER`` (optimiser iterations, default the recipe's 900; fewer for a
quick look).
"""

import os
import time

import numpy as np

from flexreshape import stages
from flexreshape.design import design_controller, limit_sweep, modal_initial
from flexreshape.parallel import local_pool
from flexreshape.pipeline import Context
from flexreshape.synthesis import LPVStateSpace


def _inputs(run):
    ctx = Context(run, {"quick": False, "seed": 0, "gexp_order": 14, "ident_rms_v": 0.05})
    G_exp, _, ref, weights = stages._design_inputs(ctx)
    recipe = stages.design_recipe(ctx)
    opts = recipe.design_options(False)
    _, damping, _ = recipe.start(False)
    ny, nu = G_exp.shape
    opts["initial"] = LPVStateSpace(*modal_initial(ref, opts["order"], ny, nu, damping=damping, rng=0))
    if os.environ.get("FLEXRESHAPE_BENCH_DESIGN_ITER"):
        opts["max_iter"] = int(os.environ["FLEXRESHAPE_BENCH_DESIGN_ITER"])
    return G_exp, ref, weights, opts


def _run(G_exp, ref, weights, opts, workers, executor):
    marks = []

    def mark(msg):
        # the phases: tuning until its gamma line, the robust phase until the levels start
        marks.append((time.perf_counter(), time.process_time(), msg))

    t0, c0 = time.perf_counter(), time.process_time()
    des = design_controller(G_exp, ref, weights, seed=0, progress=mark, workers=workers,
                            executor=executor, **opts)
    t1, c1 = time.perf_counter(), time.process_time()
    sw = limit_sweep(G_exp, ref, weights, np.linspace(-1.0, 1.0, 21), des.controller,
                     executor=executor)
    t2, c2 = time.perf_counter(), time.process_time()
    tuned = next((m for m in marks if m[2].strip().startswith("gamma")), marks[-1])
    robust = marks[-1]
    phases = {"tune": (tuned[0] - t0, tuned[1] - c0),
              "robust phase": (robust[0] - tuned[0], robust[1] - tuned[1]),
              "levels": (t1 - robust[0], c1 - robust[1]),
              "limit sweep": (t2 - t1, c2 - c1),
              "total": (t2 - t0, c2 - c0)}
    return des, sw, phases


def main():
    run = os.environ.get("FLEXRESHAPE_BENCH_RUN", "runs/latest")
    G_exp, ref, weights, opts = _inputs(run)
    print(f"run {run}: {opts['max_iter']} iterations; load average {os.getloadavg()}")
    out = {}
    for w in (1, 2):
        with local_pool(w) as ex:
            if ex is not None:
                list(ex.map(abs, range(2 * w)))    # processes started off the clock (imports: first task)
            out[w] = _run(G_exp, ref, weights, opts, w, ex)
        print(f"{w} worker(s): gamma {out[w][0].gamma!r}; wall / cpu (s) "
              + ", ".join(f"{k} {a:.1f} / {b:.1f}" for k, (a, b) in out[w][2].items())
              + f"; load average {os.getloadavg()}", flush=True)
    (d1, s1, p1), (d2, s2, p2) = out[1], out[2]
    same = (np.array_equal(d1.structured.theta, d2.structured.theta)
            and np.array_equal(d1.structured.gammas, d2.structured.gammas)
            and np.array_equal(d1.lower_bound_per_alpha, d2.lower_bound_per_alpha, equal_nan=True)
            and np.array_equal(s1.achieved, s2.achieved) and np.array_equal(s1.limit, s2.limit))
    print(f"gamma {d1.gamma!r} (1 worker) {d2.gamma!r} (2 workers); designs and sweeps identical: {same}")
    print(f"{'phase':14s} {'1 worker wall / cpu (s)':>24s} {'2 workers wall / cpu (s)':>25s} {'wall ratio':>10s}")
    for k in p1:
        (w1, c1), (w2, c2) = p1[k], p2[k]
        print(f"{k:14s} {w1:12.1f} / {c1:9.1f} {w2:13.1f} / {c2:9.1f} {w1 / w2:10.2f}")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
