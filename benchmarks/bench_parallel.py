"""The task kinds of ``flexreshape.parallel`` on 1 and 2 dask workers, and a cost model for 100.

Four kinds of independent tasks, each run serially and on a ``LocalCluster`` of 1 and 2 workers
(results checked bit for bit against the serial run):

- ``mu``: mu_bounds over frequency chunks (below);
- ``starts``: the starts of a multi-start ``hinfstruct`` (``bench_synthesis.plate_family`` with
  N_STARTS_ALPHA alphas x 2 samples, order 2, starts ``initial`` + 3 ``perturbed``, START_ITER
  iterations each; one task per start);
- ``robust``: the design's per-alpha coarse robust-stability analyses (``_robust_task`` through
  ``shared_map``) and ``experiments``: the validation's closed-loop twin experiments, one per alpha
  (``closed_loop_experiments``), both on the models and controller of a finished run
  (``FLEXRESHAPE_BENCH_RUN``; skipped without one).

For each: the task count, the time of each task, the bytes of a task's input (its shared inputs
included: ``flexreshape.parallel.Shared``) and output, and the time to pickle and unpickle them;
then ``T(100)`` of the model below for 100 such tasks.

The stack is ``bench_mu``'s paper-structure family (14 real scalars x2 + 4 complex scalars, 32 x 32)
on N_FREQ log-spaced frequencies, cut into chunks of CHUNK consecutive points (one task each; warm
starts run inside a chunk, each chunk starts cold). Measured in this run: serially, and on a
``dask.distributed.LocalCluster(n_workers=W, threads_per_worker=1, processes=True)`` for W = 1, 2
(results checked bit for bit against the serial run), the size of a task's input and output when
pickled, and the time to pickle and unpickle them. From these, the model printed at the end:

    T(W) = ceil(n_tasks / W) * (t_cold + (CHUNK - 1) * t_warm) + n_tasks * (t_ser + t_sched)

(the overheads counted as serial: the client pickles the tasks, one scheduler dispatches them)

with t_cold / t_warm the cost of a chunk's first (cold) and following (warm) points and t_sched the
scheduler's per-task overhead (measured here as T(1) minus the serial time, per task).

Timings depend on the machine load (shared 2-core machine): the load average is printed; the 2-worker
scaling on 2 cores cannot exceed 2 and is lower under load. Usage: ``python -m benchmarks parallel``
(FLEXRESHAPE_BENCH_PARALLEL_FREQ points, 200 default; needs ``pip install 'flexreshape[dask]'``).
"""

import importlib
import math
import os
import pickle
import time

import numpy as np

from benchmarks.bench_mu import BLK, paper_like_system
from flexreshape.analysis import mu_bounds
from flexreshape.analysis.mu import _bounds_chunk

CHUNK = 25
N_STARTS_ALPHA = 3
START_ITER = 40
ALPHAS = (-1.0, -0.5, 0.0, 0.5, 1.0)


def _timed(f):
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


def _same(a, b):
    return all(
        np.array_equal(x, y)
        for x, y in zip(
            (a.upper, a.lower, a.D, a.G, a.delta),
            (b.upper, b.lower, b.D, b.G, b.delta),
            strict=True,
        )
    )


def _two_worker_bound(t_tasks):
    """Makespan of the tasks on two workers in submission order (each takes the next free task)."""
    free = [0.0, 0.0]
    for t in t_tasks:
        k = free.index(min(free))
        free[k] += t
    return max(free)


def _warm_up():
    mu_bounds(np.eye(2) * 0.5, [[-1, 0], [1, 0]], maxiter=5)


def main():
    try:
        import distributed
    except ImportError:
        print("dask.distributed is not installed (pip install 'flexreshape[dask]'): skipped")
        return
    _mu(distributed)
    _kinds(distributed)


def _mu(distributed):
    n = int(os.environ.get("FLEXRESHAPE_BENCH_PARALLEL_FREQ", "200"))
    print(f"load average at start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    w = np.logspace(0, np.log10(2000.0), n)
    S = np.asarray(paper_like_system().lft_response(w))[:, :32, :32]
    n_tasks = math.ceil(n / CHUNK)
    print(f"stack: {n} frequencies of the 32x32 paper structure, {n_tasks} tasks of {CHUNK} points")

    t_serial, ref = _timed(lambda: mu_bounds(S, BLK, chunk_size=CHUNK))
    t_tasks = [
        _timed(lambda i=i: _bounds_chunk((S[i : i + CHUNK], BLK, 0, 400, 0.0)))[0]
        for i in range(0, n, CHUNK)
    ]
    print(
        f"  serial (executor=None): {t_serial:.2f} s; the tasks one by one: "
        f"{', '.join(f'{t:.1f}' for t in t_tasks)} s (a two-worker run takes at least "
        f"{_two_worker_bound(t_tasks):.1f} s of them)"
    )
    # per-point costs: a chunk's cold first point and its warm followers
    t_one, _ = _timed(lambda: _bounds_chunk((S[:1], BLK, 0, 400, 0.0)))
    t_cold = t_one
    t_warm = max(t_serial / n_tasks - t_cold, 0.0) / (CHUNK - 1)
    task = (S[:CHUNK], BLK, 0, 400, 0.0)
    out = _bounds_chunk(task)
    blob_in, blob_out = pickle.dumps(task), pickle.dumps(out)
    t_ser, _ = _timed(
        lambda: [pickle.loads(pickle.dumps(x)) for x in (task, out) for _ in range(10)]
    )
    t_ser /= 10
    print(
        f"  per point: cold {1e3 * t_cold:.0f} ms, warm {1e3 * t_warm:.1f} ms; per task: input "
        f"{len(blob_in) / 1e3:.0f} kB, output {len(blob_out) / 1e3:.0f} kB, pickle + unpickle "
        f"{1e3 * t_ser:.2f} ms"
    )
    times = {}
    for workers in (1, 2):
        with (
            distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster,
            distributed.Client(cluster) as client,
        ):
            # workers up, flexreshape imported and its first-call costs paid on every worker (a
            # one-off ~1-2 s per worker, not a per-task cost)
            client.run(_warm_up)
            t, got = _timed(lambda c=client: mu_bounds(S, BLK, chunk_size=CHUNK, executor=c))
        times[workers] = t
        print(f"  dask, {workers} worker(s): {t:.2f} s, identical to serial: {_same(got, ref)}")
    print(f"scaling 1 -> 2 workers: {times[1] / times[2]:.2f}x (ideal 2 on an idle 2-core machine)")
    t_sched = max(times[1] - t_serial, 0.0) / n_tasks
    print(
        f"scheduler + transfer overhead per task (dask 1 worker - serial, warmed-up workers): "
        f"{1e3 * t_sched:.0f} ms"
    )

    # the model for 1000 frequencies on a 100-worker cluster
    nf, workers = 1000, 100
    print(f"model, {nf} frequencies on {workers} workers (T = rounds x task time + overheads):")
    for chunk in (10, 25, 100):
        nt = math.ceil(nf / chunk)
        rounds = math.ceil(nt / workers)
        t_task = t_cold + (chunk - 1) * t_warm
        # counted as serial (client-side pickling, one scheduler): the pessimistic case
        overhead = nt * (t_ser * chunk / CHUNK + t_sched)
        t_model = rounds * t_task + overhead
        print(
            f"  chunk {chunk:3d}: {nt:4d} tasks, {rounds} round(s) of {t_task:.2f} s + overhead "
            f"{overhead:.2f} s = {t_model:.2f} s (serial here: {nt * t_task:.1f} s); "
            f"data {nt * (len(blob_in) + len(blob_out)) * chunk / CHUNK / 1e6:.0f} MB"
        )
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


def _ser_cost(task, out, reps=5):
    """(input bytes, output bytes, pickle + unpickle time of both, s)."""
    bi, bo = pickle.dumps(task), pickle.dumps(out)
    t, _ = _timed(lambda: [pickle.loads(pickle.dumps(x)) for x in (task, out) for _ in range(reps)])
    return len(bi), len(bo), t / reps


def _on_clusters(distributed, run, same):
    """``run(executor)`` twice on 1 and 2 workers: {workers: (first, second) seconds}; the first
    call pays the workers' one-off costs (imports, first unpickling of the shared inputs), the
    second is the warm cost. Each result is checked by ``same``."""
    times = {}
    for workers in (1, 2):
        with (
            distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster,
            distributed.Client(cluster) as client,
        ):
            client.run(_warm_up)
            t1, got1 = _timed(lambda c=client: run(c))
            t2, got2 = _timed(lambda c=client: run(c))
        times[workers] = (t1, t2)
        print(f"  dask, {workers} worker(s): {t1:.2f} s cold, {t2:.2f} s warm, identical to serial: "
              f"{same(got1) and same(got2)}")
    return times


def _report(kind, t_serial, t_tasks, times, cost):
    n_in, n_out, t_ser = cost
    n = len(t_tasks)
    warm = {w: t[1] for w, t in times.items()}
    t_sched = max(warm[1] - t_serial, 0.0) / n
    t_once = max(times[1][0] - warm[1], 0.0)
    mean = float(np.mean(t_tasks))
    # 100 tasks of this kind on 100 workers: one round of the slowest task after each worker's
    # one-off start, the per-task overheads counted as serial (one client, one scheduler)
    t100 = t_once + max(t_tasks) + 100 * (t_ser + t_sched)
    print(f"  {kind}: {n} tasks of {', '.join(f'{t:.2f}' for t in t_tasks)} s; input {n_in / 1e3:.0f} kB,"
          f" output {n_out / 1e3:.0f} kB, pickle + unpickle {1e3 * t_ser:.1f} ms; scaling 1 -> 2 "
          f"workers (warm) {warm[1] / warm[2]:.2f}x (two-worker bound {t_serial / _two_worker_bound(t_tasks):.2f}x);"
          f" overhead per task {1e3 * t_sched:.0f} ms, per worker once {t_once:.2f} s")
    print(f"  model, 100 tasks of {mean:.2f} s (max {max(t_tasks):.2f} s) on 100 workers: "
          f"{t_once:.2f} + {max(t_tasks):.2f} s + 100 x ({1e3 * t_ser:.1f} + {1e3 * t_sched:.0f}) ms = "
          f"{t100:.1f} s (serial {100 * mean:.0f} s); data {100 * (n_in + n_out) / 1e6:.1f} MB")


def _kinds(distributed):
    from benchmarks.bench_synthesis import plate_family
    from flexreshape.synthesis import hinfstruct

    print(f"load average: {os.getloadavg()[0]:.1f}")
    plants, alphas = plate_family(n_alpha=N_STARTS_ALPHA, n_samples=2)
    kw = dict(structure={"A": "tridiagonal"}, lpv=list(alphas), starts=4, seed=0,
              max_iter=START_ITER, minimal=True, warm_start=True)
    t_serial, ref = _timed(lambda: hinfstruct(plants, 1, 2, 2, **kw))
    t_tasks = [r.elapsed_s for r in ref.starts]
    print(f"starts: {len(plants)} plants, serial {t_serial:.2f} s (gamma {ref.gamma:.6g})")

    def same(d):
        return np.array_equal(d.theta, ref.theta) and [r.gamma for r in d.starts] == [r.gamma for r in ref.starts]

    times = _on_clusters(distributed, lambda c: hinfstruct(plants, 1, 2, 2, executor=c, **kw), same)
    out = (ref.starts[0], ref.theta, (ref.gammas, ref.peaks_rad_s, ref.spectral_abscissas, ref.starts[0].poles))
    _report("starts", t_serial, t_tasks, times, _ser_cost(_one_start_task(plants, kw), out))

    run = os.environ.get("FLEXRESHAPE_BENCH_RUN")
    if not run:
        print("robust, experiments: FLEXRESHAPE_BENCH_RUN (a finished run directory) not set: skipped")
        return
    _run_kinds(distributed, run)
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


def _one_start_task(plants, kw):
    """The task of start 0 of ``hinfstruct(plants, 1, 2, 2, **kw)`` (what a worker receives)."""
    hs = importlib.import_module("flexreshape.synthesis.hinfstruct")  # the module, not the function
    got = []
    orig = hs.map_tasks

    def capture(func, items, executor=None, on_result=None):
        got.extend(items)
        return orig(func, items, None, on_result)

    hs.map_tasks = capture
    try:
        hs.hinfstruct(plants, 1, 2, 2, **dict(kw, starts=["initial", "initial"], max_iter=1))
    finally:
        hs.map_tasks = orig
    return got[0]


class _Stamps:
    """``on_result`` of a serial map: the time each task ended, hence each task's duration."""

    def __init__(self):
        self.t = [time.perf_counter()]

    def __call__(self, i, result):
        self.t.append(time.perf_counter())

    def durations(self):
        return list(np.diff(self.t))


def _run_kinds(distributed, run):
    from flexreshape import stages
    from flexreshape.design.problem import ReshapingProblem, _robust_task
    from flexreshape.parallel import Shared, shared_map
    from flexreshape.pipeline import Context

    ctx = Context(run, {"quick": False, "seed": 0, "gexp_order": 14, "ident_rms_v": 0.05})
    G_exp, _, ref, weights = stages._design_inputs(ctx)
    K = stages._designed_controller(ctx)
    problem = ReshapingProblem(G_exp, ref, weights, alphas=ALPHAS, n_samples=0, order=6, seed=0)
    inputs = {"problem": problem, "controller": K}
    stamps = _Stamps()
    t_serial, rs = _timed(lambda: shared_map(_robust_task, ALPHAS, inputs, on_result=stamps))
    t_tasks = stamps.durations()
    print(f"robust: {len(ALPHAS)} alphas of the run {run}, serial {t_serial:.2f} s")
    times = _on_clusters(distributed, lambda c: shared_map(_robust_task, ALPHAS, inputs, c),
                         lambda got: all(np.array_equal(a.mu_upper, b.mu_upper) for a, b in zip(got, rs, strict=True)))
    _report("robust", t_serial, t_tasks, times, _ser_cost((Shared(inputs), ALPHAS[0]), rs[0]))

    _experiments_kind(distributed, ctx, K)


def _experiments_kind(distributed, ctx, K):
    import control

    from flexreshape import stages
    from flexreshape.ident import paper_schedule
    from flexreshape.parallel import Shared
    from flexreshape.runtime import TustinExactController
    from flexreshape.synthesis import LPVStateSpace
    from flexreshape.validation.experiments import closed_loop_experiments

    tb = stages.twin_of(ctx)
    # the controller that runs on the twin is -K (the design measures y_k = -(y + n)), as the
    # validate stage builds it
    neg = [control.ss(S.A, S.B, -S.C, -S.D) for S in (K.K0, K.K1)]
    Kd = TustinExactController(LPVStateSpace(*neg), dt=1.0 / tb.fs)
    sched = paper_schedule(stages._ident_rms_v(ctx), n_experiments=1,
                           length_scale=stages.FULL_RUN.validation_length_scale, rng=1000)
    stamps = _Stamps()
    t_serial, exps = _timed(lambda: closed_loop_experiments(tb, Kd, sched, ALPHAS,
                                                            on_result=lambda: stamps(0, None)))
    t_tasks = stamps.durations()
    shared = {"testbed": tb, "controller": Kd, "schedule": sched, "path": "exact", "seed": 0}
    print(f"experiments: {len(ALPHAS)} closed-loop runs of {sched.u[0].shape[0]} samples, serial {t_serial:.2f} s")

    def same(got):
        return all(np.array_equal(got[a][0].recording.y, exps[a][0].recording.y) for a in ALPHAS)

    times = _on_clusters(distributed, lambda c: closed_loop_experiments(tb, Kd, sched, ALPHAS, executor=c), same)
    _report("experiments", t_serial, t_tasks, times,
            _ser_cost((Shared(shared), (ALPHAS[0], 0, None)), exps[ALPHAS[0]][0]))


if __name__ == "__main__":
    main()
