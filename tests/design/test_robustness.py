"""Robust analysis of the design (paper §4.1, Figs. 14, 15, 18) on the small synthetic plant."""

import control
import numpy as np
import pytest

from flexreshape.design.plant import closed_loop, generalized_plant
from flexreshape.design.robustness import (
    analysis_frequencies,
    analyze_design,
    design_closed_loop,
    performance_sweep,
    scale_uncertainty,
    stability_sweep,
    subset_system,
    uncertainty_subsets,
    virtual_sensing,
)
from flexreshape.synthesis import LPVStateSpace

ALPHAS = np.array([-1.0, 0.0, 1.0])


def _controller():
    # a first-order roll-off of gain about 2 V/rad: small against 1/||G|| (~5 V/rad), so every
    # frozen loop is nominally stable, yet large enough that Delta_add and Delta_mul see feedback
    a = 2 * np.pi * 30.0
    K0 = control.ss([[-a]], [[1.0]], [[2.0 * a], [-1.5 * a]], [[0.0], [0.0]])
    K1 = control.ss([[0.0]], [[0.0]], [[0.6 * a], [0.4 * a]], [[0.0], [0.0]])
    return LPVStateSpace(K0, K1)


@pytest.fixture(scope="module")
def loops(small):
    K = _controller()
    Ms = [design_closed_loop(small["G_exp"], small["H"], small["W"], K, a) for a in ALPHAS]
    w = analysis_frequencies(Ms, (2.0, 200.0), n_log=30, n_per_mode=5)
    return {"K": K, "M": Ms, "omega": w, **small}


@pytest.fixture(scope="module")
def sweep(loops):
    return stability_sweep(loops["M"], ALPHAS, loops["omega"])


def _block_slices(usys):
    out, r0, c0 = {}, 0, 0
    for b in usys.blocks:
        out[b.name] = (slice(c0, c0 + b.n_z), slice(r0, r0 + b.n_w))
        r0, c0 = r0 + b.n_w, c0 + b.n_z
    return out


def test_subsets_are_read_from_block_names(loops):
    subs = uncertainty_subsets(loops["M"][0])
    assert subs["modal"] == ("re1", "im1", "re2", "im2")
    assert subs["additive"] == ("add",) and subs["multiplicative"] == ("mul",)
    assert set(subs["combined"]) == {b.name for b in loops["M"][0].blocks}


def test_single_full_block_subset_equals_sigma_max_of_its_channels_in_the_full_loop(loops, sweep):
    # mu of one full complex block is sigma_max (Doyle 1982); the channels of the block are cut out
    # of the full closed loop's M11 by hand, independent of the substitution of the other blocks
    w = loops["omega"]
    for name, subset in (("add", "additive"), ("mul", "multiplicative")):
        peaks = []
        for M in loops["M"]:
            rows, cols = _block_slices(M)[name]
            M11 = M.lft_response(w)[:, rows, cols]
            peaks.append(np.linalg.svd(M11, compute_uv=False)[:, 0].max())
        s = sweep[subset]
        np.testing.assert_allclose(s.peak_upper, peaks, rtol=3e-3)
        np.testing.assert_allclose(s.peak_lower, peaks, rtol=1e-6)


def test_subset_system_equals_loop_built_without_the_other_blocks(loops):
    # substituting the modal and multiplicative blocks at nominal leaves the same additive LFT as
    # keeping only the additive block's channels of the full interconnection
    M = loops["M"][1]
    sub = subset_system(M, ["add"])
    w = loops["omega"][::10]
    F_sub = sub.lft_response(w)
    full = M.lft_response(w)
    sl = _block_slices(M)["add"]
    nz, nw = M.nz, M.nw
    keep_z = list(range(sl[0].start, sl[0].stop)) + list(range(nz, full.shape[1]))
    keep_w = list(range(sl[1].start, sl[1].stop)) + list(range(nw, full.shape[2]))
    np.testing.assert_allclose(F_sub, full[:, keep_z][:, :, keep_w], rtol=1e-8, atol=1e-12)


def test_sampled_perturbations_inside_the_margin_keep_every_loop_stable(loops, sweep):
    comb = sweep["combined"]
    margin = comb.margin[0]
    assert comb.margin[0] <= comb.margin[1]
    rng = np.random.default_rng(3)
    scale = 0.98 * min(margin, 1e6)
    for M in loops["M"]:
        for _ in range(15):
            values = {}
            for b in M.blocks:
                el = b.element
                if b.kind == "real":
                    values[b.name] = el.value(scale * rng.uniform(-1, 1))
                else:
                    X = rng.standard_normal((el.rows, el.cols))
                    values[b.name] = el.bound * scale * X / np.linalg.norm(X, 2)
            poles = M.substitute(values).nominal().poles()
            assert np.all(poles.real < 0)


def test_destabilizing_perturbation_of_the_lower_bound_makes_the_loop_singular(loops, sweep):
    comb = sweep["combined"]
    k = int(np.argmax(comb.peak_lower))
    a, f_hz, _ = comb.critical
    M = loops["M"][k]
    rs_delta = _delta_matrix(M, comb.destabilizing[k])
    M11 = M.lft_response([2 * np.pi * f_hz])[0, :M.nz, :M.nw]
    smin = np.linalg.svd(np.eye(M.nz) - M11 @ rs_delta, compute_uv=False)[-1]
    assert smin < 1e-6
    np.testing.assert_allclose(np.linalg.norm(rs_delta, 2), 1 / comb.mu_peak_lower, rtol=1e-6)


def _delta_matrix(M, per_block):
    D = np.zeros((M.nw, M.nz), dtype=complex)
    for b in M.blocks:
        zs, ws = _block_slices(M)[b.name]
        v = per_block[b.name]
        D[ws, zs] = v * np.eye(b.repeat) if np.ndim(v) == 0 else v
    return D


@pytest.fixture(scope="module")
def perf(loops):
    gp = generalized_plant(loops["G_exp"], loops["H"], loops["W"], alpha=0.0)
    return performance_sweep(loops["M"][1:2], ALPHAS[1:2], loops["omega"][::2], epsilons=(0.5,),
                             names=(gp.input_names, gp.output_names))


def test_worst_case_samples_never_exceed_the_upper_bound(loops, perf):
    from flexreshape.design.robustness import channel_system

    gp = generalized_plant(loops["G_exp"], loops["H"], loops["W"], alpha=0.0)
    rng = np.random.default_rng(7)
    for ch in ("p", "u1"):
        p = perf[(ch, 0.5)]
        C = channel_system(loops["M"][1], ch, gp.input_names, gp.output_names).scaled(0.5)
        worst = np.zeros(p.omega.size)
        for _ in range(200):
            D = np.zeros((C.nw, C.nz), dtype=complex)
            for b in C.blocks:
                zs, ws = _block_slices(C)[b.name]
                if b.kind == "real":
                    D[ws, zs] = rng.uniform(-1, 1) * np.eye(b.repeat)
                else:
                    X = rng.standard_normal((b.n_w, b.n_z)) + 1j * rng.standard_normal((b.n_w, b.n_z))
                    D[ws, zs] = X / np.linalg.norm(X, 2)
            F = C.evaluate(p.omega, D)
            worst = np.maximum(worst, np.linalg.svd(F, compute_uv=False)[:, 0])
        assert np.all(worst <= p.upper[0] * (1 + 1e-6))
        assert np.all(p.nominal[0] <= p.upper[0] * (1 + 1e-6))


def test_worst_case_perturbation_realised_as_lti_reproduces_the_lower_bound(loops, perf):
    from flexreshape.design.robustness import channel_system

    gp = generalized_plant(loops["G_exp"], loops["H"], loops["W"], alpha=0.0)
    p = perf[("p", 0.5)]
    C = channel_system(loops["M"][1], "p", gp.input_names, gp.output_names).scaled(0.5)
    wc = p.critical_frequency[0]
    values = C.realize_perturbation(p.delta[0], wc)
    sys = C.substitute(values).nominal()
    assert np.all(sys.poles().real < 0)
    gain = np.linalg.svd(np.atleast_2d(sys(1j * wc)), compute_uv=False)[0]
    np.testing.assert_allclose(gain, p.peak_lower[0], rtol=1e-6)


def test_scaled_loop_equals_loop_of_the_epsilon_scaled_plant(loops):
    K = loops["K"].at(0.5)
    G, H, W = loops["G_exp"], loops["H"], loops["W"]
    ref = closed_loop(generalized_plant(G, H, W, alpha=0.5, epsilon=0.3), K)
    got = closed_loop(generalized_plant(G, H, W, alpha=0.5), K).scaled(0.3)
    w = loops["omega"][::15]
    # compare the LFTs where they act: F_u at the same random normalised perturbation
    D = _delta_matrix(got, {b.name: (0.7 if b.kind == "real" else 0.8 * np.eye(b.n_w, b.n_z))
                            for b in got.blocks})
    np.testing.assert_allclose(got.evaluate(w, D), ref.evaluate(w, D), rtol=1e-7, atol=1e-14)


def test_virtual_sensing_matches_the_interconnection_built_with_python_control():
    from flexreshape.structure import gsys_statespace

    G = gsys_statespace(outputs=("y", "z1", "z2"))
    a = 2 * np.pi * 20.0
    K = control.ss([[-a]], [[1.0]], [[3e2], [-2e2]], [[0.0], [0.0]])
    W_r = control.append(control.ss(control.tf([1e-3], [1 / (2 * np.pi * 50), 1])),
                         control.ss(control.tf([1e-3], [1 / (2 * np.pi * 50), 1])))
    w = 2 * np.pi * np.array([3.0, 10.0, 34.0, 45.0, 90.0])
    vs = virtual_sensing(G, K, W_r, w, alphas=(0.0,))
    Gy, Gz = G[0, :], G[1:, :]
    S_in = control.feedback(control.ss([], [], [], np.eye(2)), K * Gy, sign=-1)
    T = Gz * S_in * W_r
    ref = np.array([T(1j * wk) for wk in w])
    # the cross-actuator strokes are 1e-5 of the direct ones: compare relative to each frequency's largest
    tol = 1e-7 * np.abs(ref).max(axis=(1, 2), keepdims=True)
    assert np.all(np.abs(vs.closed_loop[0] - ref) <= tol)
    ol = np.array([(Gz * W_r)(1j * wk) for wk in w])
    assert np.all(np.abs(vs.open_loop - ol) <= 1e-7 * np.abs(ol).max(axis=(1, 2), keepdims=True))
    np.testing.assert_allclose(vs.asd_closed[0], np.linalg.norm(ref, axis=-1), rtol=1e-6)
    assert vs.closed_loop_stable[0] == bool(np.all(T.poles().real < 0))


def test_analyze_design_summary_and_figures(loops, tmp_path):
    msgs = []
    res = analyze_design(loops["G_exp"], loops["H"], loops["W"], loops["K"], alphas=ALPHAS[1:],
                         omega=loops["omega"][::4], epsilons=(1.0,), wc_alphas=(0.0,),
                         out_dir=tmp_path, progress=msgs.append)
    s = res.summary
    assert s["mu_peak_lower"] <= s["mu_peak_upper"]
    np.testing.assert_allclose(s["stability_margin"], [1 / s["mu_peak_upper"], 1 / s["mu_peak_lower"]])
    assert set(s["mu_subsets"]) == {"modal", "additive", "multiplicative", "combined"}
    for sub in s["mu_subsets"].values():
        # a subset of the uncertainty can only need a larger perturbation to destabilise
        assert sub["mu_peak_lower"] <= s["mu_peak_upper"] * (1 + 1e-9)
    assert s["worst_case"]["p"]["1"]["lower"] <= s["worst_case"]["p"]["1"]["upper"]
    # mu is homogeneous in the ranges and its one-sided derivatives are sublinear: the block
    # sensitivities add up to at least 100 % (exactly 100 where the bound is differentiable)
    sens = s["mu_sensitivity"]["percent"]
    assert set(sens) == {b.name for b in loops["G_exp"].blocks}
    assert min(sens.values()) >= -0.5 and sum(sens.values()) >= 98.0
    assert {"fig14a", "fig14b", "fig15"} <= set(res.figures)
    assert all(len(ps) == 1 and ps[0].exists() and ps[0].stat().st_size > 10_000 for ps in res.figures.values())
    assert len(msgs) >= 4 * 2


def test_bad_input_raises(loops):
    M = loops["M"][0]
    with pytest.raises(ValueError, match="subset_system: keep"):
        subset_system(M, ["nope"])
    with pytest.raises(ValueError, match="scale_uncertainty: epsilon"):
        scale_uncertainty(M, -0.1)
    with pytest.raises(ValueError, match="analysis_frequencies: f_range_hz"):
        analysis_frequencies([M], (10.0, 1.0))
    with pytest.raises(ValueError, match="^alphas must be a non-empty array in \\[-1, 1\\]"):
        stability_sweep([M], [2.0], loops["omega"])
    with pytest.raises(ValueError, match="stability_sweep: 1 loops for 2 alphas"):
        stability_sweep([M], [0.0, 1.0], loops["omega"])
    with pytest.raises(TypeError, match="uncertainty_subsets: usys"):
        uncertainty_subsets(M.nominal())
    with pytest.raises(ValueError, match="virtual_sensing: G_sys must have the outputs"):
        virtual_sensing(control.ss([[-1.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]]), loops["K"],
                        loops["W"].W_r, [1.0])
    with pytest.raises(TypeError, match="analyze_design: G_exp"):
        analyze_design(M.nominal(), loops["H"], loops["W"], loops["K"])


def test_scaling_beyond_the_destabilising_size_reports_an_unbounded_gain(loops, sweep):
    # eps * mu_lower >= 1: the verified destabilising perturbation, scaled into eps * Delta,
    # makes I - M11 Delta singular, so no finite worst-case gain exists
    comb = sweep["combined"]
    k = 1
    eps = 1.01 / comb.peak_lower[k]
    res = performance_sweep(loops["M"][k:k + 1], ALPHAS[k:k + 1], loops["omega"][::10],
                            epsilons=(eps,), mu_lower=comb.peak_lower[k:k + 1])
    p = res[("p", eps)]
    assert np.isinf(p.peak_upper[0]) and np.isinf(p.peak_lower[0])
    assert np.all(np.isinf(p.upper))


def test_modal_subset_brackets_mu_of_the_hand_cut_real_channels(loops, sweep):
    # the modal blocks' channels cut out of the full loop's M11, with mu_bounds as second method:
    # the two bracket the same mu, so each lower bound lies below the other upper bound
    from flexreshape.analysis import mu_bounds

    s = sweep["modal"]
    k = int(np.argmax(s.peak_upper))
    j = int(np.argmax(s.mu_upper[k]))
    M = loops["M"][k]
    sl = _block_slices(M)
    rows = np.concatenate([np.arange(M.nz)[sl[n][0]] for n in s.blocks])
    cols = np.concatenate([np.arange(M.nw)[sl[n][1]] for n in s.blocks])
    M11 = M.lft_response([s.omega[j]])[0][np.ix_(rows, cols)]
    ref = mu_bounds(M11, [[-b.repeat, 0] for b in M.blocks if b.name in s.blocks])
    assert ref.lower > 0
    assert ref.lower <= s.mu_upper[k, j] * (1 + 1e-9)
    if np.isfinite(s.mu_lower[k, j]):
        assert s.mu_lower[k, j] <= ref.upper * (1 + 1e-9)


def _same(a, b):
    """Field by field: arrays equal bit for bit (NaN where NaN), dicts and tuples of them too."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    elif a is None or isinstance(a, (str, bool)):
        assert a == b
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.fixture(scope="module")
def pool():
    import concurrent.futures as cf
    import multiprocessing

    with cf.ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as ex:
        yield ex


@pytest.mark.extended  # make test-all: the same pool path is covered by a cheaper test here
def test_stability_sweep_in_a_process_pool_equals_the_serial_sweep(loops, sweep, pool):
    import dataclasses

    par = stability_sweep(loops["M"], ALPHAS, loops["omega"], executor=pool)
    assert par.keys() == sweep.keys()
    for name, s in sweep.items():
        for f in dataclasses.fields(s):
            _same(getattr(s, f.name), getattr(par[name], f.name))


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
def test_certified_sweep_in_a_process_pool_equals_the_serial_one_and_keeps_its_meaning(loops, pool):
    # one alpha, the interval certificate on: same peak, same certificate, in and out of the pool
    import dataclasses

    args = (loops["M"][2:], ALPHAS[2:], loops["omega"][::3])
    kw = {"subsets": {"combined": uncertainty_subsets(loops["M"][2])["combined"]}, "certify": True}
    ser, par = stability_sweep(*args, **kw)["combined"], stability_sweep(*args, executor=pool, **kw)["combined"]
    for f in dataclasses.fields(ser):
        _same(getattr(ser, f.name), getattr(par, f.name))
    assert ser.fully_certified.all()
    # the certified level holds between the grid points: a dense grid's cheap bounds stay below it
    from flexreshape.analysis import mu_bounds

    M = subset_system(loops["M"][2], kw["subsets"]["combined"])
    w = np.linspace(loops["omega"][0], loops["omega"][-1], 60)
    dense = mu_bounds(M.lft_response(w)[:, :M.nz, :M.nw], M.blk, maxiter=40)
    assert np.all(dense.lower <= ser.peak_upper[0] * (1 + 1e-9))


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
def test_performance_sweep_and_sensitivity_in_a_process_pool_equal_the_serial_ones(loops, perf, pool):
    import dataclasses

    from flexreshape.analysis.sensitivity import margin_sensitivity

    gp = generalized_plant(loops["G_exp"], loops["H"], loops["W"], alpha=0.0)
    par = performance_sweep(loops["M"][1:2], ALPHAS[1:2], loops["omega"][::2], epsilons=(0.5,),
                            names=(gp.input_names, gp.output_names), executor=pool)
    assert par.keys() == perf.keys()
    for key, p in perf.items():
        for f in dataclasses.fields(p):
            _same(getattr(p, f.name), getattr(par[key], f.name))
    w = [loops["omega"][len(loops["omega"]) // 2]]
    a, b = margin_sensitivity(loops["M"][1], w), margin_sensitivity(loops["M"][1], w, executor=pool)
    assert a.percent == b.percent and a.mu_widened == b.mu_widened and a.mu_peak == b.mu_peak


def test_analyze_design_in_one_queue_of_a_process_pool_equals_the_serial_analysis(loops, pool):
    # the stability and worst-case tasks share one queue (worst-case gains start when their
    # alpha's combined mu is in); an epsilon beyond 1 / mu_lower takes the unbounded branch
    import dataclasses

    eps = 50.0
    kw = dict(alphas=ALPHAS[1:], omega=loops["omega"][::4], epsilons=(0.5, eps), wc_alphas=(0.0,),
              subset_alphas=(0.0,))
    ref = analyze_design(loops["G_exp"], loops["H"], loops["W"], loops["K"], **kw)
    got = analyze_design(loops["G_exp"], loops["H"], loops["W"], loops["K"], executor=pool, **kw)
    assert ref.performance.keys() == got.performance.keys()
    for key in ref.stability:
        for f in dataclasses.fields(ref.stability[key]):
            _same(getattr(ref.stability[key], f.name), getattr(got.stability[key], f.name))
    for key in ref.performance:
        for f in dataclasses.fields(ref.performance[key]):
            _same(getattr(ref.performance[key], f.name), getattr(got.performance[key], f.name))
    _same(ref.summary, got.summary)
    # the stream decides boundedness as performance_sweep does from the same lower bounds
    comb = got.stability["combined"]
    k = int(np.flatnonzero(np.isclose(comb.alphas, 0.0))[0])
    assert eps * comb.peak_lower[k] >= 1.0
    assert np.all(np.isinf(got.performance[("p", eps)].peak_upper))
    assert np.all(np.isfinite(got.performance[("p", 0.5)].peak_upper))
