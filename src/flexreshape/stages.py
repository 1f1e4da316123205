"""The stages of ``flexreshape reproduce`` on the digital twin.

Each stage returns ``{"summary": {...}, "artifacts": [...]}``; values in ``summary`` go to
``summary.json``, which the report reads. A stage whose building blocks have not landed
raises :class:`~flexreshape.pipeline.StageMissing` and writes nothing; the stage commands of
the CLI call the same functions on a user's run directory.

Stages read the run directory through ``ctx.input`` (verified against the records of the stages
that wrote the files, and recorded as inputs) and write through ``ctx.path``, ``ctx.write_dir``
and ``ctx.output_dir`` (a staging directory the pipeline moves into place when the stage has
finished); ``ctx.out`` is never written by a stage (pipeline.py).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass

import numpy as np

from .pipeline import Context, Stage


@dataclass(frozen=True)
class RunSettings:
    """The settings of the identify, greybox, analyze and validate stages that a quick run
    (``--quick``) changes: :data:`FULL_RUN` and :data:`QUICK_RUN`, chosen by :func:`run_settings`.
    The design stage's settings are the design recipe's (``[quick.*]`` tables for a quick run).

    The quick values keep what carries the result (identification records long enough to resolve
    the 0.05 %-damped first bending mode, a certified mu bound) and cut what does not; what each
    cut costs and saves is measured in docs/getting-started.md, "Quick mode".

    Attributes
    ----------
    ident_length_scale : float
        Factor on every phase length of the paper's identification experiments (Fig. 2a; 1: the
        paper's 2^19 noise and 2^21 excitation samples per actuator).
    greybox_rounds : int
        Rounds of the grey-box calibration (``calibrate_greybox``'s ``max_rounds``).
    greybox_samples : int
        Sampled plants per round of the grey-box calibration (its ``n_samples``).
    analysis_alphas : int or None
        Alphas of the mu sweep, evenly over [-1, 1]; None: the setting ``analysis_alphas``
        (default 21).
    subset_alphas : tuple of float or None
        Alphas of the single-subset mu sweeps (Fig. 14b); None: ``analyze_design``'s default
        (the grid alphas nearest -1, -0.5, 0, 0.5, 1).
    wc_alphas : tuple of float
        Alphas of the worst-case gains (Fig. 15).
    epsilons : tuple of float
        Uncertainty scalings of the worst-case gains; empty: no worst-case gains (no Fig. 15, no
        ``worst_case`` in the summary).
    certify : bool
        Interval certificates of the mu upper bound between the frequency points
        (``mu_fully_certified``); without, the bound holds at the frequency points only.
    mu_frequencies : tuple of int or None
        ``(n_log, n_per_mode)`` of the mu sweep's frequency grid (``analysis_frequencies``);
        None: ``analyze_design``'s default grid.
    validation_length_scale : float
        Factor on the phase lengths of the closed-loop experiments (one schedule experiment per
        alpha, paper §4.2).
    validation_samples : int
        Sampled plants of the predicted closed-loop FRF bands (Figs. 16, 17).
    """

    ident_length_scale: float
    greybox_rounds: int
    greybox_samples: int
    analysis_alphas: int | None
    subset_alphas: tuple | None
    wc_alphas: tuple
    epsilons: tuple
    certify: bool
    mu_frequencies: tuple | None
    validation_length_scale: float
    validation_samples: int


#: The full run's settings.
FULL_RUN = RunSettings(ident_length_scale=1.0, greybox_rounds=2, greybox_samples=4, analysis_alphas=None,
                       subset_alphas=None, wc_alphas=(-1.0, 1.0), epsilons=(0.5, 1.0), certify=True,
                       mu_frequencies=None, validation_length_scale=1 / 2, validation_samples=30)

#: The quick run's settings (``--quick``): the paper's identification records (the quick run's
#: G_exp is the full run's), one grey-box round, the mu sweep on the five design alphas with fewer
#: frequencies but certified between them, the single-subset sweeps at alpha = 0 only, no
#: worst-case gains, and closed-loop records of 1/16 of the paper's length.
QUICK_RUN = RunSettings(ident_length_scale=1.0, greybox_rounds=1, greybox_samples=2, analysis_alphas=5,
                        subset_alphas=(0.0,), wc_alphas=(1.0,), epsilons=(), certify=True,
                        mu_frequencies=(50, 5), validation_length_scale=1 / 16, validation_samples=10)


#: Length scale of the short identification records of ``flexreshape twin --quick`` (a look at the
#: recording format; too short to resolve the first bending mode, so what is identified from them
#: is marked quick and is not comparable with the paper's numbers).
SHORT_RECORDS = 1 / 16


def run_settings(ctx: Context) -> RunSettings:
    """:data:`QUICK_RUN` when the run's setting ``quick`` is set, else :data:`FULL_RUN`."""
    return QUICK_RUN if ctx.config["quick"] else FULL_RUN


def structure_of(ctx: Context):
    """The run's structure file: the one named by the setting ``structure`` (``--structure``), else
    the ESA plate's (``flexreshape/structures/esa_plate.toml``). Read through ``ctx.input_file``,
    so its content is part of the record of every stage that asks: a changed file reruns them."""
    from .structure import ESA_PLATE_STRUCTURE, load_structure

    return load_structure(ctx.input_file(ctx.config.get("structure") or ESA_PLATE_STRUCTURE))


def structure_modes_of(ctx: Context):
    """The kinds of the run's structure's FEM modes (:func:`~flexreshape.structure.structure_modes`)."""
    from .structure import structure_modes

    spec = structure_of(ctx)
    key = ("structure_modes", spec.path, spec.path.read_bytes())
    if key not in ctx.cache:
        ctx.cache[key] = structure_modes(spec.params, first_bending_raise=spec.first_bending_raise,
                                         band_top_ratio=spec.band_top_ratio)
    return ctx.cache[key]


def twin_of(ctx: Context):
    """The digital twin of this run's structure file (deterministic in the seed and the file;
    built once per process)."""
    from .testbed import EsaTestbed

    spec = structure_of(ctx)
    key = ("twin", ctx.config["seed"], spec.path, spec.path.read_bytes())
    if key not in ctx.cache:
        ctx.cache[key] = EsaTestbed.from_structure(spec, seed=ctx.config["seed"])
    return ctx.cache[key]


def figure_formats_of(ctx: Context) -> tuple[str, ...]:
    """The formats the running stage writes its figures in: those of the setting ``figure_formats``
    (``--format``; default PNG), and a PNG for report.html when they are PDF only
    (:func:`~flexreshape.figure_files.run_formats`). Read through ``ctx.config``, so the setting is
    part of the record of every stage that writes figures: another format reruns them."""
    from .figure_files import run_formats

    return run_formats(ctx.config.get("figure_formats"))


def _twin(ctx: Context) -> dict:
    from .figure_files import as_strings
    from .structure import mode_shape_figure, model_frequencies

    ctx.log("    plate FEM with mirror and proof masses, modal reduction, truth plant at 2 kHz")
    tb = twin_of(ctx)
    modes = model_frequencies(tb.nominal, n_modes=6)
    truth = model_frequencies(tb.truth, n_modes=6)
    ctx.log("    mode shapes (Fig. 9)")
    fig = mode_shape_figure(ctx.path("figures", "fig09_mode_shapes.png"), tb.nominal, n_modes=6,
                            formats=figure_formats_of(ctx))
    return {
        "summary": {
            "modes_hz": modes,
            "twin": {
                "structure": tb.structure.name,
                "seed": tb.seed,
                "truth_modes_hz": truth,
                "truth_plant_modes_hz": tb.plant.modes_hz,
                "fs_hz": tb.fs,
            },
        },
        "artifacts": as_strings(fig),
    }


_COUNT = re.compile(r"\((\d+)/(\d+)\)")


def _relay(ctx: Context):
    """A ``progress`` callback for the building blocks that report in sentences (grey-box, design,
    analysis): each message is a log line, and one that counts, ``"robust stability [modal]
    alpha = +1.00 (6/12): ..."``, is also ``ctx.progress(6, 12, "robust stability")``."""
    def say(msg: str) -> None:
        ctx.log("    " + msg)
        m = _COUNT.search(msg)
        if m is not None:
            label = re.split(r"\s[\[(]|\salpha\b|:", msg[:m.start()], maxsplit=1)[0].strip()
            ctx.progress(int(m.group(1)), int(m.group(2)), label or "steps")
    return say


def twin_identification_recordings(ctx: Context, *, chunked: bool = True, keep=None, length_scale=None):
    """The paper's three open-loop identification experiments (Fig. 2a) on this run's twin
    (:func:`twin_of`), with the inputs of :func:`~flexreshape.ident.paper_schedule`, their lengths
    times ``length_scale`` (default :func:`run_settings`' ``ident_length_scale``; the paper's length
    in full and quick runs alike, :data:`SHORT_RECORDS` for ``flexreshape twin --quick``).

    With ``chunked`` each experiment is written chunk by chunk as the recording directory
    ``recordings/identification_<k>`` (``ctx.output_dir``: inside a stage, its staging
    directory); otherwise it is kept in memory (``flexreshape twin`` saves it as an .npz file).
    The same seed gives the same samples either way. ``keep``: called with each recording as its
    experiment finishes (so that an interrupted run keeps the finished ones).

    Returns
    -------
    (ExcitationSchedule, list of Recording)
        The schedule and one recording per experiment, ``y`` as (n_samples, 1); ``meta`` says
        the experiment, seed, structure and whether the records are shorter than the paper's
        (``quick``).
    """
    from dataclasses import replace

    from .ident import paper_schedule

    tb = twin_of(ctx)
    seed = ctx.config["seed"]
    scale = run_settings(ctx).ident_length_scale if length_scale is None else float(length_scale)
    sched = paper_schedule(_ident_rms_v(ctx), length_scale=scale, rng=seed)
    recs = []
    label = "open-loop experiments"
    ctx.progress(0, len(sched.u), label)
    for i, u in enumerate(sched.u):
        ctx.log(f"    open-loop experiment {i + 1}/{len(sched.u)}: {u.shape[0]} samples "
                f"({u.shape[0] / tb.fs / 60:.1f} min at {tb.fs:.0f} Hz)")
        name = f"identification_{i + 1}"
        # written whole: files of an older recording under this name go when the stage commits
        target = ctx.output_dir("recordings", name) if chunked else None
        rec = tb.open_loop(u, out=target, seed=[seed, 1, i],
                           meta={"experiment": i + 1, "kind": "identification"})
        recs.append(replace(rec.as_identification(source=f"recordings/{name}" if chunked else name),
                            meta={"experiment": i + 1, "kind": "identification", "seed": seed,
                                  "structure": tb.structure.name, "quick": scale < 1}))
        if keep is not None:
            keep(recs[-1])
        ctx.progress(i + 1, len(sched.u), label)
    return sched, recs


def _ident_rms_v(ctx: Context) -> float:
    """RMS (V) of the identification inputs, which are also the closed-loop references r.

    0.05 V: the coil voltage r + u must stay below the actuator's 0.1 V RMS limit (paper §3.1),
    so the references leave room for the controller.
    """
    return float(ctx.config.get("ident_rms_v", 0.05))


def identify_recordings(ctx: Context, recs) -> dict:
    """Identification of paper §2.2.1 on recordings (the twin's or a user's): G_exp, W_n, Figs. 2-4.

    Writes ``models/G_exp.npz``, ``models/G_yu.npz``, ``models/W_n.npz`` and the figures under
    ``ctx.write_dir``; returns the stage result (``"mode": "quick"`` in its summary when a
    recording's ``meta`` says it is a short one of ``flexreshape twin --quick``).
    """
    from .figure_files import as_strings
    from .ident import (
        additive_weights,
        experimental_model,
        identify,
        modal_spread,
        multiplicative_weights,
        sensor_bias,
    )
    from .ident.figures import write_figures
    from .uncertain import save_uncertain

    steps = "identification steps"
    ctx.progress(0, 4, steps)
    ctx.log("    spectral estimates, vector fits, balanced reduction, modal form")
    several = len(recs) > 1
    idn = identify(recs, order=ctx.config.get("gexp_order", 14), strictly_proper=True,
                   per_experiment=several)
    ctx.progress(1, 4, steps)
    ctx.log("    uncertainty models (modal, additive, multiplicative)")
    n_u = recs[0].u.shape[1]
    # r_R, r_I from how far each mode moves between the experiments (a floor where they agree)
    spread = modal_spread(idn.plant.modal, [f.modal for f in idn.experiment_fits]) if several else None
    model = experimental_model(
        idn.plant.modal,
        additive_weights([idn.frfs(j) for j in range(n_u)], idn.plant.system),
        multiplicative_weights(n_u),
        **({} if spread is None else {"real_percent": spread.real_percent,
                                      "imag_percent": spread.imag_percent}),
    )
    ctx.progress(2, 4, steps)
    ctx.cache["identification"] = (idn, model)
    save_uncertain(ctx.path("models", "G_exp.npz"), model.G_exp)
    save_uncertain(ctx.path("models", "G_yu.npz"), idn.plant.system)
    if idn.noise_weight is not None:
        save_uncertain(ctx.path("models", "W_n.npz"), idn.noise_weight.system)
    # the static misalignment bias of the sensor (Fig. 2b), which W_n (7-160 Hz) does not hold
    bias = sensor_bias(recs)
    bias_rad = None if np.all(np.isnan(bias)) else np.nanmax(np.abs(bias), axis=0).tolist()
    ctx.path("models", "sensor_bias.json").write_text(json.dumps(
        {"bias_rad": bias_rad, "per_experiment_rad": [[None if np.isnan(v) else float(v) for v in row]
                                                      for row in bias]}, indent=1))
    ctx.progress(3, 4, steps)
    ctx.log("    figures (Figs. 2-4)")
    figs = write_figures(idn, recs, model, ctx.write_dir / "figures", rng=ctx.config["seed"],
                         formats=figure_formats_of(ctx))
    ctx.progress(4, 4, steps)
    short = [r.source or f"recordings[{i}]" for i, r in enumerate(recs) if r.meta.get("quick") is True]
    if short:
        ctx.log(f"    {', '.join(short)}: short records (--quick); the identified numbers "
                "are not comparable with the paper's")
    return {
        "summary": {
            **({"mode": "quick"} if short else {}),
            "fit_nrmse": list(idn.plant.nrmse),
            "fit_nrmse_pooled": list(idn.plant.nrmse_pooled),
            "gexp_order": int(idn.plant.system.nstates),
            "gexp_blocks": [[b.name, b.kind, b.repeat] for b in model.G_exp.blocks],
            "identification_samples": [int(r.n_samples) for r in recs],
            "noise_weight_coverage": None if idn.noise_weight is None else idn.noise_weight.coverage,
            "sensor_bias_rad": bias_rad,
            "modal_uncertainty": None if spread is None else {
                "frequencies_hz": spread.frequencies_hz.tolist(),
                "real_deviation_percent": [None if d != d else float(d) for d in spread.real_dev_percent],
                "imag_deviation_percent": [None if d != d else float(d) for d in spread.imag_dev_percent],
                "real_percent": spread.real_percent.tolist(),
                "imag_percent": spread.imag_percent.tolist(),
            },
        },
        "artifacts": as_strings(figs.values()),
    }


def _identify(ctx: Context) -> dict:
    _, recs = twin_identification_recordings(ctx)
    return identify_recordings(ctx, recs)


def greybox_stage(ctx: Context) -> dict:
    """Grey-box calibration of G_sys against G_exp (paper §2.2.3, eq. 21, Figs. 7b and 8).

    The twin's true parameters are passed as plain values only to report each parameter's error
    before and after; the calibration itself sees G_exp alone.
    """
    from .figure_files import as_strings
    from .structure import calibrate_greybox
    from .uncertain import load_uncertain

    tb = twin_of(ctx)
    G_exp = load_uncertain(ctx.input("models", "G_exp.npz"))
    rs = run_settings(ctx)
    res = calibrate_greybox(G_exp, truth=tb.truth, basis_params=tb.nominal, epsilon=0.05,
                            out_dir=ctx.write_dir / "figures", figure_formats=figure_formats_of(ctx),
                            seed=ctx.config["seed"], max_rounds=rs.greybox_rounds,
                            n_samples=rs.greybox_samples, progress=_relay(ctx))
    values = {k: float(v) for k, v in res.after.items()}
    ctx.path("models", "G_sys_calibrated.json").write_text(json.dumps(values, indent=1))
    summary = {k: v for k, v in res.summary.items()
               if k in ("greybox_parameters", "greybox_parameter_error_percent", "toward_truth",
                        "worst_case_weighted_error", "rounds", "shift_rad_s")}
    summary["greybox"] = res.summary
    return {"summary": summary, "artifacts": as_strings(res.figures.values())}


def _calibrated_gsys_values(ctx: Context):
    """The grey-box stage's calibrated parameter values, or None (nominal G_sys) if it did not run."""
    if "greybox" not in ctx.results:
        return None
    p = ctx.input("models", "G_sys_calibrated.json", optional=True)
    return None if p is None else json.loads(p.read_text())


def _identified_models(ctx: Context):
    """G_exp, nominal G_yu and W_n of the identification stage, from the run directory."""
    from .uncertain import load_uncertain

    G_exp = load_uncertain(ctx.input("models", "G_exp.npz"))
    # G_yu as identified (eq. 3): G_exp's nominal realization also carries the states of the
    # uncertainty weights, which would enter H(alpha) as spurious modes
    G_yu = load_uncertain(ctx.input("models", "G_yu.npz")).nominal()
    wn_path = ctx.input("models", "W_n.npz", optional=True)
    W_n = load_uncertain(wn_path).nominal() if wn_path is not None else None
    return G_exp, G_yu, W_n


def _sensor_bias(ctx: Context):
    """The identified static sensor bias per output (rad), or None (no noise phase, older runs)."""
    p = ctx.input("models", "sensor_bias.json", optional=True)
    return json.loads(p.read_text()).get("bias_rad") if p is not None else None


def _design_inputs(ctx: Context):
    """G_exp, G_yu, H(alpha) and the weights of the design (deterministic in the identified models)."""
    from .design import design_weights, modal_form, paper_mode_targets, reference_model

    G_exp, G_yu, W_n = _identified_models(ctx)
    if W_n is None:
        raise ValueError("design: the identification recordings had no noise phase, so there is no W_n")
    # The paper's targets (eq. 22) per kept mode, the modes classified by the structure's FEM modes
    # (ESA plate: up to 70 Hz); a heavily damped fitted pole that the target factor would push past
    # critical damping is kept unchanged instead.
    modes = structure_modes_of(ctx)
    mf = modal_form(G_yu)
    kept = [k for k, f in enumerate(mf.frequencies_hz) if f <= modes.band_top_hz]
    # (config "first_mode_damping_low": the first bending mode's damping factor at alpha = -1; with
    # 1, its open-loop value, no controller gets below 2.8 at alpha = -0.875 on the twin: the
    # affine path asks for a shifted, barely damped peak there; docs/design.md)
    low = ctx.config.get("first_mode_damping_low", 50.0)
    targets = [t for t in paper_mode_targets(mf.frequencies_hz[kept], mf.damping[kept], modes=modes,
                                             first_mode_low=low)
               if mf.damping[kept[t.index]] * t.damping_factor < 0.9]
    # the sensor's static bias joins W_n (design.bias_weight): without it the design is free to
    # give K(alpha) a static gain that turns the bias into a constant coil voltage (docs/design.md)
    # (config "bias_effort_v": the static coil voltage the bias may cause; 0 or None: no bias term)
    effort = ctx.config.get("bias_effort_v", 0.01)
    weights = design_weights(W_n, _ident_rms_v(ctx), bias_rad=_sensor_bias(ctx) if effort else None,
                             bias_effort_v=effort or 0.01)
    return G_exp, G_yu, reference_model(G_yu, targets, f_max_hz=modes.band_top_hz), weights


def _designed_controller(ctx: Context):
    """K(alpha) = K0 + alpha K1 (continuous) from the run's controller.json."""
    from .runtime import load_controller_json
    from .synthesis import LPVStateSpace

    cf = load_controller_json(ctx.input("controller.json"))
    K0, K1 = cf.continuous.parts()
    return LPVStateSpace(K0, K1)


def design_recipe(ctx: Context):
    """The run's design recipe: the file named by the setting ``design_recipe`` (``--recipe``), else
    the ESA plate's (``flexreshape/recipes/esa_plate.toml``). Read through ``ctx.input_file``, so
    its content is part of the stage's record: a changed recipe reruns the stage."""
    from .design.recipe import ESA_PLATE, load_recipe

    path = ctx.config.get("design_recipe") or ESA_PLATE
    return load_recipe(ctx.input_file(path))


def design_stage(ctx: Context) -> dict:
    from .design import design_controller, modal_initial, write_design_artifacts
    from .parallel import local_pool
    from .synthesis import LPVStateSpace

    G_exp, G_yu, ref, weights = _design_inputs(ctx)
    quick = ctx.config["quick"]
    # every setting of the synthesis comes from the recipe (what each does: its comments; why:
    # docs/design.md, "The design recipe")
    recipe = design_recipe(ctx)
    opts = recipe.design_options(quick)
    initial, damping, fallback_direct = recipe.start(quick)
    if initial == "modal":
        ny, nu = G_exp.shape
        opts["initial"] = LPVStateSpace(*modal_initial(ref, opts["order"], ny, nu, damping=damping,
                                                       rng=ctx.config["seed"]))
    ctx.log(f"    reference model with {ref.repetitions} alpha repetitions; tuning K(alpha) "
            f"({'quick' if quick else 'full'} settings of {recipe.path})")
    say = _relay(ctx)

    fallback = None
    # the independent tasks (per-alpha robust analyses, levels, the limit sweep, the starts of a
    # multi-start tuning) go to the pool the analyze stage uses (or the --scheduler cluster); the
    # tuning itself runs here, with its forked level-set worker. The design does not depend on it.
    with local_pool() as pool:
        try:
            des = design_controller(G_exp, ref, weights, seed=ctx.config["seed"], progress=say,
                                    executor=pool, **opts)
        except (RuntimeError, ValueError) as exc:
            # the alpha continuation can stall, and a modal start may not stabilise every plant
            # (hinfstruct needs a stabilising start); a direct start from K = 0, which the stable
            # plant makes stabilising, always runs
            if not fallback_direct or (isinstance(exc, ValueError) and "does not stabilise" not in str(exc)):
                raise
            fallback = str(exc)
            ctx.log(f"    {exc}\n    retrying with a direct start from K = 0 on the full alpha grid")
            des = design_controller(G_exp, ref, weights, seed=ctx.config["seed"], progress=say,
                                    executor=pool, **{**opts, "continuation": (), "initial": None})
        res = write_design_artifacts(ctx.write_dir, G_yu, ref, weights, des, G_exp=G_exp,
                                     figure_formats=figure_formats_of(ctx), executor=pool)
    res["summary"]["design_continuation_failure"] = fallback
    res["summary"]["nominally_unstable_alphas"] = _unstable_alphas(G_exp, ref, weights, des.controller,
                                                                   np.linspace(-1.0, 1.0, 41))
    return res


def _unstable_alphas(G_exp, ref, weights, K, alphas) -> list:
    """The ``alphas`` at which the nominal closed loop of K(alpha) is unstable."""
    from .design import closed_loop, generalized_plant

    bad = []
    for a in alphas:
        gp = generalized_plant(G_exp, ref, weights, alpha=float(a), epsilon=0.0)
        M = closed_loop(gp, K.at(float(a))).nominal()
        if M.nstates and np.max(np.linalg.eigvals(M.A).real) >= 0:
            bad.append(float(a))
    return bad


def analyze_stage(ctx: Context) -> dict:
    """Robust analysis of the design (paper §4.1): mu over alpha and frequency for the whole Delta
    and each subset (Fig. 14), worst-case performance (Fig. 15), virtual sensing with G_sys (Fig. 18)."""
    from .design import analyze_design
    from .design.robustness import analysis_frequencies, design_closed_loop
    from .parallel import local_pool
    from .structure import gsys_statespace

    G_exp, G_yu, ref, weights = _design_inputs(ctx)
    K = _designed_controller(ctx)
    rs = run_settings(ctx)
    # Fig. 18 needs the proof-mass strokes: the calibrated physical model when the grey-box ran
    G_sys = gsys_statespace(_calibrated_gsys_values(ctx), outputs=("y", "z1", "z2"),
                            basis_params=structure_of(ctx).params)
    n_alpha = rs.analysis_alphas or int(ctx.config.get("analysis_alphas", 21))
    grid = np.linspace(-1.0, 1.0, n_alpha)
    # mu measures the distance to instability of a nominally stable loop: alphas whose nominal
    # loop is unstable are reported, not analysed
    unstable = _unstable_alphas(G_exp, ref, weights, K, grid)
    alphas = np.array([a for a in grid if float(a) not in unstable])
    if alphas.size == 0:
        raise ValueError(f"analyze: the nominal closed loop is unstable at every alpha of {grid.tolist()}")
    omega = None
    if rs.mu_frequencies is not None:
        # the grid analyze_design builds by default, with fewer points (the loops at -1, 0, 1)
        n_log, n_per_mode = rs.mu_frequencies
        ends = [float(alphas[np.argmin(np.abs(alphas - a))]) for a in (-1.0, 0.0, 1.0)]
        omega = analysis_frequencies([design_closed_loop(G_exp, ref, weights, K, a) for a in ends],
                                     n_log=n_log, n_per_mode=n_per_mode)
    # The eight worst-case gains (channel, epsilon, alpha) of the full run cost 52 s of CPU on these
    # loops, 12 s the largest (docs/performance.md). The independent analyses run on every usable
    # core (FLEXRESHAPE_WORKERS); the results do not depend on how many.
    with local_pool() as pool:
        res = analyze_design(G_exp, ref, weights, K, G_sys=G_sys, alphas=alphas, omega=omega,
                             subset_alphas=None if rs.subset_alphas is None else np.array(rs.subset_alphas),
                             wc_alphas=np.array(rs.wc_alphas), epsilons=rs.epsilons,
                             certify=rs.certify, seed=ctx.config["seed"], out_dir=ctx.write_dir / "figures",
                             figure_formats=figure_formats_of(ctx), progress=_relay(ctx), executor=pool)
    sm = dict(res.summary)
    summary = {k: sm[k] for k in ("mu_peak_upper", "mu_peak_lower", "stability_margin") if k in sm}
    # True only when every alpha's upper bound is proven between the frequency points too (the
    # interval certificate, RunSettings.certify); without it the bound holds at the points only
    summary["mu_fully_certified"] = bool(sm.get("fully_certified", False))
    for k in ("mu_peak_alpha", "mu_peak_frequency_hz", "mu_critical_alpha", "mu_critical_frequency_hz",
              "mu_subsets", "worst_case", "mu_sensitivity"):
        if k in sm:
            summary[k] = sm[k]
    summary["robust_analysis"] = sm
    summary["analysis_unstable_alphas"] = unstable
    if unstable:
        # no stability margin at all where the nominal loop is unstable
        summary["mu_peak_upper"], summary["mu_peak_lower"] = float("inf"), float("inf")
        summary["stability_margin"] = [0.0, 0.0]
    from .figure_files import as_strings

    figs = res.figures.values() if isinstance(res.figures, dict) else res.figures
    return {"summary": summary, "artifacts": as_strings(figs)}


def validate_stage(ctx: Context) -> dict:
    """Closed-loop experiments on the twin at 2 kHz (paper §4.2, Figs. 16, 17, 19)."""
    import control

    from .ident import paper_schedule
    from .parallel import local_pool
    from .runtime import TustinExactController
    from .structure import uncertain_gsys
    from .synthesis import LPVStateSpace
    from .uncertain import load_uncertain
    from .validation import run_validation
    from .validation.run import PAPER_ALPHAS

    tb = twin_of(ctx)
    G_exp = load_uncertain(ctx.input("models", "G_exp.npz"))
    K = _designed_controller(ctx)

    # The design measures y_k = -(y + n) (design/plant.py); the twin feeds the controller y itself,
    # so the controller that runs on the twin is -K.
    def neg(S):
        return control.ss(S.A, S.B, -S.C, -S.D)

    K_twin = LPVStateSpace(neg(K.K0), neg(K.K1))
    # Paper eq. (24) evaluated exactly (an n x n solve per alpha): the affine fit of the Tustin
    # matrices (tustin_lpv, what controller.json stores) had a 109 % controller error at alpha = -1
    # on the 600-iteration design, and its loop there diverged on the twin (docs/design.md)
    Kd = TustinExactController(K_twin, dt=1.0 / tb.fs)
    # one schedule experiment per alpha keeps the five-alpha campaign within the run budget
    sched = paper_schedule(_ident_rms_v(ctx), n_experiments=1,
                           length_scale=run_settings(ctx).validation_length_scale,
                           rng=ctx.config["seed"] + 1000)
    G_sys = uncertain_gsys(values=_calibrated_gsys_values(ctx), basis_params=tb.nominal)
    ctx.log(f"    closed-loop experiments on the twin at alpha = {', '.join(f'{a:g}' for a in PAPER_ALPHAS)}, "
            "a noise record and the sine release; then the predicted FRFs and spectra")
    # the closed-loop experiments and the predictions' bands run on the pool the analyze stage uses
    # (or the --scheduler cluster); the numbers do not depend on it
    total, done = len(PAPER_ALPHAS) + 4, [0]
    ctx.progress(0, total, "twin experiments")

    def counted(n):
        done[0] += n
        ctx.progress(done[0], max(total, done[0]), "twin experiments")

    with local_pool() as pool:
        res = run_validation(tb, Kd, sched, G_exp, G_sys=G_sys, n_samples=run_settings(ctx).validation_samples,
                             seed=ctx.config["seed"], out_dir=ctx.write_dir / "figures",
                             figure_formats=figure_formats_of(ctx), executor=pool, on_experiment=counted)
    return {"summary": dict(res.summary), "artifacts": [str(p) for p in res.figures]}


# what the pool tasks of the design, analyze and validate stages import
_TASK_MODULES = ("flexreshape.design.problem", "flexreshape.design.robustness", "flexreshape.validation.run")


def default_stages() -> list[Stage]:
    return [
        Stage("twin", _twin, (), 4, "digital twin: FEM assembly, modes, truth plant"),
        Stage("identify", _identify, ("twin",), 5, "identification experiments and G_exp"),
        Stage("greybox", greybox_stage, ("identify", "twin"), 8, "grey-box calibration of G_sys (eq. 21)"),
        Stage("design", design_stage, ("identify",), 7, "reference model, weights, K(alpha) synthesis"),
        Stage("analyze", analyze_stage, ("design",), 8, "mu analysis of the design", optional=("greybox",)),
        Stage("validate", validate_stage, ("design", "twin"), 9, "closed-loop experiments on the twin",
              optional=("greybox",)),
    ]


def reproduce(out, *, quick=False, force=False, seed=0, log=None, debug=False, config=None,
              on_progress=None) -> dict:
    """Run the whole cycle (:func:`default_stages`) on the digital twin into the run directory
    ``out`` and return its summary. ``config`` replaces
    :func:`~flexreshape.pipeline.default_config` (``quick`` and ``seed`` are then ignored).
    ``log``: where the progress lines go (default: the ``flexreshape`` logger at INFO);
    ``on_progress``: :attr:`~flexreshape.pipeline.Context.on_progress`."""
    from pathlib import Path

    from .pipeline import default_config, logger, run_pipeline

    stages = default_stages()
    say = log if log is not None else logger.info
    cfg = default_config(quick=quick, seed=seed) if config is None else dict(config)
    summary = run_pipeline(out, stages, cfg, force=force, log=say, debug=debug, on_progress=on_progress,
                           preload=_TASK_MODULES)
    missing = [s.name for s in stages if summary["stages"].get(s.name) == "missing"]
    if missing:
        say("stages without a result: " + ", ".join(missing))
    say(f"wrote {Path(out) / 'summary.json'} and {Path(out) / 'report.html'}")
    return summary
