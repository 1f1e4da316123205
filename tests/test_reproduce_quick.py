"""`reproduce --quick` end to end on the twin: a complete, strictly valid run directory whose
design a user can trust.

One run of the whole cycle (twin, identification, design, analysis, validation) with the quick
settings (``stages.QUICK_RUN`` and the recipe's ``[quick.*]`` tables), about two minutes on an
idle machine. Its headline numbers are held against the full run's, recorded with the commit that
produced them in ``tests/data/full_run_reference.json``: a certified mu upper bound below 1, gamma
within 15 % of the full run's, fit NRMSE of at least 95 %, a settling ratio of at least 30 at
alpha = 1. The robust-stability claim is also tried with an independent method: random members
of the uncertainty set, closed with K(alpha) at alphas off the analysis grid, must be stable.
"""

import ctypes
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from flexreshape import stages
from flexreshape.design.robustness import design_closed_loop
from flexreshape.parallel import WORKERS_ENV
from flexreshape.pipeline import Context, default_config
from flexreshape.runtime import TustinExactController, load_controller_json
from flexreshape.stages import reproduce
from runtime.c_library import load_controller_library, new_state

# the module fixture runs once per xdist worker: keep its tests on one (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("quick_reproduce")

# design.md §3, "summary.json keys"
REQUIRED = ("modes_hz", "fit_nrmse", "gexp_order", "gamma", "gamma_per_alpha", "controller_order",
            "mu_peak_upper", "mu_peak_lower", "stability_margin", "settling_ratio", "control_rms_v",
            "runtime_s", "paper")


REFERENCE = json.loads((Path(__file__).parent / "data" / "full_run_reference.json").read_text())
FULL = REFERENCE["full_run"]


def _numbers(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _numbers(v)
    elif isinstance(x, (list, tuple)):
        for v in x:
            yield from _numbers(v)
    else:
        yield x


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    # in the test run both cores are busy with test workers: the run's own pool and level-set
    # worker would only compete with them (the pool paths have their own tests)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(WORKERS_ENV, "1")
        reproduce(out, quick=True, log=lambda msg: None)
    return out


def test_quick_reproduce_runs_every_stage(quick_run):
    summary = json.loads((quick_run / "summary.json").read_text())
    assert summary["missing"] == []
    assert set(summary["stages"].values()) == {"done"}


@pytest.mark.parametrize("key", REQUIRED)
def test_quick_summary_key_is_present_and_finite(quick_run, key):
    summary = json.loads((quick_run / "summary.json").read_text())
    assert key in summary, key
    values = list(_numbers(summary[key]))
    assert values, f"{key} is empty"
    if key == "paper":
        return
    for v in values:
        # strict JSON writes a non-finite value as null; a string would be a message, not a number
        assert isinstance(v, (int, float)) and not isinstance(v, bool), (key, v)
        assert math.isfinite(v), (key, v)


def test_quick_summary_covers_each_alpha_stage_and_experiment(quick_run):
    summary = json.loads((quick_run / "summary.json").read_text())
    assert set(summary["runtime_s"]) == set(summary["stages"])
    assert len(summary["gamma_per_alpha"]) >= 3
    assert set(summary["settling_ratio"]) == {"-0.5", "1.0"}  # the alphas of the paper's Fig. 19
    assert len(summary["control_rms_v"]) == 5  # alpha in {-1, -0.5, 0, 0.5, 1}
    assert len(summary["modes_hz"]) == 6 and len(summary["fit_nrmse"]) == 2
    lo, hi = summary["stability_margin"]
    assert lo == pytest.approx(1 / summary["mu_peak_upper"]) and hi == pytest.approx(1 / summary["mu_peak_lower"])
    assert summary["mu_peak_lower"] <= summary["mu_peak_upper"] * (1 + 1e-9)
    # the frequency-wise (Parrott) limit lies under the Hamiltonian norm of the designed loop at
    # every alpha of the sweep; at the design's own alphas (nominal plants only in quick mode) the
    # sweep's norm is the design's gamma, computed there by the certified multi-plant maximum
    limit, achieved = summary["performance_limit_per_alpha"], summary["gamma_alpha_sweep"]
    assert len(limit) == 21 and set(limit) == set(achieved)
    for a in limit:
        assert achieved[a] >= limit[a] * (1 - 1e-9), a
    for a, g in summary["gamma_per_alpha"].items():
        assert achieved[a] == pytest.approx(g, rel=1e-4), a


def test_quick_report_and_controller_file_are_written(quick_run):
    text = (quick_run / "report.html").read_text()
    assert "Figures beside the paper" in text
    for name in ("fig2a_", "fig3_", "fig09_", "fig11_", "fig12_", "fig13_", "fig16_", "fig19_"):
        assert any(p.name.startswith(name) for p in (quick_run / "figures").glob("*.png")), name
    ctrl = json.loads((quick_run / "controller.json").read_text())
    assert ctrl  # loaded back by the runtime tests; here: written and valid JSON


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no system C compiler")
def test_quick_run_ships_a_c_controller_equal_to_its_controller_json(quick_run, tmp_path):
    """The run's controller.c and the exact eq. (24) controller loaded from its controller.json give
    the same output to 1e-12 on a sequence with alpha moving, as the firmware would run it."""
    c = load_controller_json(quick_run / "controller.json").controller()
    assert isinstance(c, TustinExactController)
    so = load_controller_library(quick_run / "controller.c", "flexreshape_k", tmp_path)
    state = new_state(so, "flexreshape_k")
    rng = np.random.default_rng(5)
    N = 2000
    y = 1e-6 * rng.standard_normal((N, c.ninputs))
    alpha = np.concatenate([np.full(500, -1.0), np.linspace(-1.0, 1.0, 1000), np.full(500, 1.0)])
    yb, ub = (ctypes.c_double * c.ninputs)(), (ctypes.c_double * c.noutputs)()
    err = 0.0
    for k in range(N):
        yb[:] = list(y[k])
        code = so.flexreshape_k_step(state, yb, float(alpha[k]), ub)
        u = c.step(y[k], alpha[k])
        assert code == c.fault_code
        err = max(err, float(np.max(np.abs(np.array(ub[:]) - u))))
    assert c.fault is None
    assert err <= 1e-12


def _summary(run):
    return json.loads((run / "summary.json").read_text())


def test_quick_design_has_a_certified_mu_bound_below_one(quick_run):
    """Robust stability over the analysis grid: the upper bound is certified between the frequency
    points (mu_fully_certified), every loop of the grid is nominally stable, and it stays stable at
    the 41 alphas of the design stage's check."""
    s = _summary(quick_run)
    assert s["mu_fully_certified"] is True
    assert s["robust_analysis"]["fully_certified"] is True
    assert s["analysis_unstable_alphas"] == [] and s["nominally_unstable_alphas"] == []
    assert s["mu_peak_upper"] < 1.0, s["mu_peak_upper"]


def test_quick_gamma_is_within_15_percent_of_the_full_runs(quick_run):
    assert _summary(quick_run)["gamma"] <= 1.15 * FULL["gamma"]


def test_quick_identification_fits_the_records(quick_run):
    s = _summary(quick_run)
    assert min(s["fit_nrmse"]) >= 95.0, s["fit_nrmse"]
    # the paper's records, so the full run's G_exp (docs/getting-started.md, "Quick mode")
    assert s["identification_samples"] == [2**19 + 2 * (2**21 + 2**16)] * 3
    assert s["fit_nrmse"] == pytest.approx(FULL["fit_nrmse"], abs=0.01)


def test_quick_settling_ratio_at_alpha_one(quick_run):
    ratio = _summary(quick_run)["settling_ratio"]["1.0"]
    assert ratio >= 30.0, ratio


def test_quick_loops_are_stable_for_sampled_perturbations_off_the_grid(quick_run):
    """Independent of the mu analysis: 12 random members of the uncertainty set of G_exp (real
    parameters over their ranges, complex blocks as norm-bounded all-passes), closed with K(alpha)
    at alphas between the analysis grid points, have every pole in the open left half-plane, as
    a certified mu upper bound below 1 says they must (the poles also see frequencies below the
    sweep's 1 Hz: with stability plants at +-0.25, +-0.75 only, an earlier design had a
    controller pole near s = 0 at alpha = 0.2, docs/design.md)."""
    ctx = Context(quick_run, default_config(quick=True), log=lambda m: None)
    G_exp, _, ref, weights = stages._design_inputs(ctx)
    K = stages._designed_controller(ctx)
    rng = np.random.default_rng(11)
    for a in (-0.9, -0.3, 0.1, 0.2, 0.35, 0.8):
        for M in design_closed_loop(G_exp, ref, weights, K, a).sample(2, rng=rng):
            assert np.max(np.linalg.eigvals(M.A).real) < 0, a
