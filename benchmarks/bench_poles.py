"""Cost of the pole-region requirement in the design's objective, against the objective without it.

On a run's design plants (the recipe's 17 plants, minimal realisations, warm-started certified max)
the objective ``(f, g)`` of ``hinfstruct``'s BFGS phase and the minimax phase's evaluation and
piece set are computed at the same 20 points near the run's controller, once without and once with
the recipe's decay floor; the report gives CPU time per call and the ratio with / without (the
reference in the same process, so the machine's load cancels to first order).

Usage: ``python -m benchmarks poles`` with ``FLEXRESHAPE_BENCH_RUN`` a run directory whose design
stage has finished (default ``runs/latest``).
"""

import os
import time

import numpy as np

from flexreshape import stages
from flexreshape.design.problem import ReshapingProblem
from flexreshape.pipeline import Context
from flexreshape.synthesis.closed_loop import augment
from flexreshape.synthesis.hinfstruct import _pole_requirement
from flexreshape.synthesis.objective import MultiModelObjective, PeakPieces
from flexreshape.synthesis.realization import minimal_realization
from flexreshape.synthesis.tunable import AffineLPV


def _objectives(run):
    ctx = Context(run, {"quick": False, "seed": 0})
    G_exp, _, ref, weights = stages._design_inputs(ctx)
    opts = stages.design_recipe(ctx).design_options(False)
    K = stages._designed_controller(ctx)
    prob = ReshapingProblem(G_exp, ref, weights, opts["alphas"], opts["n_samples"], opts["epsilon"],
                            opts["order"], stability_alphas=opts["stability_alphas"],
                            stability_weight=opts["stability_weight"],
                            stability_effort_weight=opts["stability_effort_weight"], poles=opts["poles"])
    dp = prob.plants()
    tun = AffineLPV.make(opts["order"], dp.nmeas, dp.ncon, A="tridiagonal")
    aug = [augment(minimal_realization(P, 1e-7).plant, dp.nmeas, dp.ncon, tun.order) for P in dp.plants]
    req = _pole_requirement(prob.pole_regions(dp.alphas), list(dp.plants), dp.nmeas, dp.ncon, tun.order)
    theta = tun.theta_from(K.K0, K.K1)
    make = [lambda r=r: MultiModelObjective(aug, tun, list(dp.alphas), warm_start=True, poles=r)
            for r in (None, req)]
    return make, theta


def _time(fn, points):
    c0 = time.process_time()
    for x in points:
        fn(x)
    return (time.process_time() - c0) / len(points)


def main():
    run = os.environ.get("FLEXRESHAPE_BENCH_RUN", "runs/latest")
    make, theta = _objectives(run)
    rng = np.random.default_rng(0)
    points = [theta * (1 + 1e-3 * rng.standard_normal(theta.size)) for _ in range(20)]
    rows = []
    for label in ("BFGS objective (f, g)", "minimax evaluate + pieces"):
        cost = []
        for m in make:
            obj = m()
            obj(points[0])  # warm frequencies
            if label.startswith("BFGS"):
                cost.append(_time(obj, points))
            else:
                pp = PeakPieces(obj, np.ones(theta.size))
                cost.append(_time(lambda x, pp=pp: pp.pieces(pp.evaluate(x)[0]), points))
        rows.append((label, *cost))
    print(f"load average {os.getloadavg()[0]:.2f}; {theta.size} parameters, 20 points")
    print(f"{'call':28s} {'without (ms)':>13s} {'with (ms)':>10s} {'ratio':>6s}")
    for label, a, b in rows:
        print(f"{label:28s} {1e3 * a:13.2f} {1e3 * b:10.2f} {b / a:6.3f}")
