"""Gamma against the number of starts of ``hinfstruct`` on the paper-size problem (issue 6, item 4).

The problem is ``bench_synthesis.plate_family``: 5 alphas x 10 uncertainty samples = 50 plants of
44 states, a 6th-order affine LPV controller with tridiagonal ``A_K0``, ``A_K1`` (72 parameters),
closed loops of 50 states.

One ``hinfstruct`` call with ``starts = max(STARTS)`` is made, and the first ``k`` of its starts
*are* the run ``starts=k``: start 0 is the default initial controller and start ``j`` adds the
``j``-th draw of the seeded generator to it, so no start depends on how many follow (the
optimiser itself draws no random numbers unless ``sampling=True``). The time of ``k`` starts is
the wall time at which ``hinfstruct`` finished start ``k - 1`` (stamped when its verbose line
"start j: gamma ..." is printed, i.e. after that start's gamma has been recomputed); the ratio
is against the single-start time of the same run. Every gamma is the recomputed closed-loop
value (``StructuredDesign.starts[j].gamma``).

Reported per ``k`` in ``STARTS``: best gamma, worst gamma and spread ``(worst - best) / best``
over the first ``k`` stabilised starts, how many of them found no stabilising controller, wall time and its ratio to one start; and per start its gamma,
iterations, evaluations, whether it first had to be stabilised and why it stopped.

The iteration budget is reduced (``MAX_ITER`` per start, below the 150 at which one minimax start
of this problem is stationary in ``bench_synthesis``) to keep the run to a few minutes on the
shared machine; the output says so.

Run: ``python -m benchmarks synthesis_starts`` (with ``OPENBLAS_NUM_THREADS=1``).
"""

from __future__ import annotations

import contextlib
import io
import re
import time

import numpy as np

from benchmarks.bench_synthesis import plate_family
from flexreshape.synthesis import AffineLPV, hinfstruct

STARTS = (1, 2, 4, 8)
MAX_ITER = 100
METHOD = "minimax"
INIT_SCALE = 1.0       # hinfstruct's default: what a user gets with ``starts=k``
SEED = 0


class _StartClock(io.TextIOBase):
    """A stdout that records the wall time at which hinfstruct reports the end of each start."""

    _done = re.compile(r"hinfstruct: start (\d+): (gamma|no stabilising)")

    def __init__(self, t0):
        self.t0, self.ends, self._buf = t0, {}, ""

    def write(self, s):
        self._buf += s
        *lines, self._buf = self._buf.split("\n")
        for line in lines:
            m = self._done.match(line)
            if m:
                self.ends[int(m.group(1))] = time.perf_counter() - self.t0
        return len(s)


def gamma_against_starts(starts=STARTS, max_iter=MAX_ITER, method=METHOD, init_scale=INIT_SCALE,
                         seed=SEED):
    plants, alphas = plate_family()
    tun = AffineLPV.make(6, 1, 2, A="tridiagonal")
    n = max(starts)
    print(f"paper-size problem: {len(plants)} plants x {plants[0].nstates} states, "
          f"{tun.n_params} parameters; method {method}, init_scale {init_scale}, seed {seed}")
    print(f"  REDUCED iteration budget: max_iter = {max_iter} per start (one minimax start is "
          f"stationary after about 145 iterations at init_scale 0.1, docs/synthesis.md)")
    t0 = time.perf_counter()
    clock = _StartClock(t0)
    with contextlib.redirect_stdout(clock):
        d = hinfstruct(plants, 1, 2, 6, structure=tun, lpv=alphas, starts=n, seed=seed,
                       max_iter=max_iter, init_scale=init_scale, method=method, verbose=True)
    total = time.perf_counter() - t0
    ends = [clock.ends.get(j, np.nan) for j in range(n)]
    print("  start  gamma (recomputed)  iterations  evaluations  stabilised  ends at s  stop")
    for r in d.starts:
        print(f"  {r.start:5d}  {r.gamma:18.5f}  {r.iterations:10d}  {r.evaluations:11d}  "
              f"{str(r.stabilised):10s}  {ends[r.start]:9.1f}  {r.message}")
    gam = np.array([r.gamma for r in d.starts])
    print("  starts  best gamma  worst gamma  spread %  not stabilised  wall s  time / 1 start"
          "  best / 1 start")
    for k in starts:
        g = gam[:k][np.isfinite(gam[:k])]
        best, worst = (g.min(), g.max()) if g.size else (np.inf, np.inf)
        print(f"  {k:6d}  {best:10.5f}  {worst:11.5f}  {100 * (worst - best) / best:8.3f}  "
              f"{k - g.size:14d}  {ends[k - 1]:6.1f}  {ends[k - 1] / ends[0]:14.2f}  "
              f"{best / gam[0]:14.5f}")
    print(f"  returned design: gamma {d.gamma:.5f} (best start by the optimiser's value); "
          f"max closed-loop spectral abscissa {d.spectral_abscissas.max():.3g} rad/s; "
          f"total {total:.1f} s")
    return d


def main():
    gamma_against_starts()


if __name__ == "__main__":
    main()
