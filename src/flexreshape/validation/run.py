"""The whole validation of paper §4.2 in one call: experiments, estimates, predictions, figures, numbers.

``run_validation`` is what a pipeline stage calls: it runs the closed-loop experiments at every
alpha with the identification signals as r, estimates the closed-loop FRFs and control spectra,
predicts them from G_exp (and G_sys for Fig. 17a), runs the sine-release experiment, fits the
decays, and writes Figs. 16, 17a, 17b and 19 when given a directory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from flexreshape.analysis import DeviationBound
from flexreshape.errors import NotStableError
from flexreshape.ident.excitation import ExcitationSchedule
from flexreshape.parallel import TaskStream, shared_call
from flexreshape.testbed import EsaTestbed
from flexreshape.uncertain import UncertainSystem

from .band import epsilon_floor, frf_band_coverage, frf_error_decomposition, true_closed_loops
from .experiments import PAPER_ALPHAS, _experiment_task, experiment_plan
from .frf import closed_loop_frf, frf_agreement
from .prediction import band_samples, closed_loop_lft, predicted_closed_loop
from .release import release_fits, sine_release_experiment
from .settling import settling_ratio
from .spectra import (
    disturbance_psd,
    measured_control_spectrum,
    predicted_control_spectrum,
    reference_psd,
)
from .summary import control_rms_summary

__all__ = ["ValidationRun", "run_validation"]


@dataclass(frozen=True)
class ValidationRun:
    """Everything ``run_validation`` computed.

    Attributes
    ----------
    experiments : dict alpha -> tuple of ClosedLoopExperiment
    frfs : dict alpha -> ClosedLoopFRF
    predictions : dict alpha -> PredictedResponse
        From G_exp, epsilon-scaled band.
    prediction_gsys : PredictedResponse or None
        From G_sys at alpha = -1 (Fig. 17a).
    spectra : dict alpha -> (measured ControlSpectrum, predicted ControlSpectrum)
        For alpha in {-1, 0, 1} that were run (Fig. 17b).
    release : SineRelease
    fits : (DecayFit, dict alpha -> DecayFit)
    summary : dict
        JSON-ready: ``settling_ratio`` and ``decay_rate_1_s``, ``settling_time_s`` keyed by
        ``str(alpha)`` ("1.0", as the pipeline's ``paper`` entry), ``control_rms_v`` and the coil
        checks of ``control_rms_summary``, FRF agreement (``frf_agreement_gexp``: band +- 0.5 dB
        over ``f_range_hz``), the band metric (``frf_band_coverage_gexp``: confidence interval
        meets the band, over ``band_range_hz``), its error split against the twin's exact loop
        (``frf_error_decomposition_gexp``), control RMS measured vs predicted.
    figures : tuple of Path
        The figure files written (each figure once per format; empty without ``out_dir``).
    """

    experiments: dict
    frfs: dict
    predictions: dict
    prediction_gsys: object
    spectra: dict
    release: object
    fits: tuple
    summary: dict
    figures: tuple = field(default_factory=tuple)


def _finite(experiments) -> bool:
    """All recordings of one alpha's experiments finite (the loop did not diverge)."""
    exps = experiments if isinstance(experiments, (tuple, list)) else (experiments,)
    return all(np.all(np.isfinite(e.recording.y)) and np.all(np.isfinite(e.recording.u)) for e in exps)


def _or_none(compute):
    """``compute().__dict__``, or None where no measured point is coherent enough to compare."""
    try:
        return compute().__dict__
    except ValueError:
        return None


def run_validation(testbed: EsaTestbed, controller, schedule: ExcitationSchedule, G_exp, *, G_sys=None,
                   alphas: Sequence[float] = PAPER_ALPHAS, release_alphas: Sequence[float] = (-0.5, 1.0),
                   epsilon: float = 0.1, n_samples: int = 30, f_range_hz=(5.0, 200.0),
                   band_range_hz=(5.0, 80.0), confidence: float = 0.95, seed: int = 0,
                   out_dir=None, figure_formats=None, release_kwargs: dict | None = None,
                   executor=None, on_experiment=None) -> ValidationRun:
    """Run the closed-loop validation of paper §4.2 on the twin.

    Parameters
    ----------
    testbed : EsaTestbed
    controller : discrete LPV controller (see ``frozen_controller``)
    schedule : ExcitationSchedule
        The identification signals, used as r.
    G_exp : UncertainSystem or control.StateSpace
        Identified plant (u -> y), for the predictions (``plant_response="sampled"``).
    G_sys : UncertainSystem or control.StateSpace, optional
        Analytical plant for Fig. 17a (behind a ZOH).
    alphas : sequence of float
        Scheduling values of the FRF experiments (paper: -1, -0.5, 0, 0.5, 1).
    release_alphas : sequence of float
        Scheduling values of the sine-release experiment (paper: -0.5, 1).
    epsilon : float
        Uncertainty scaling of the predicted band (paper: 0.1).
    n_samples : int
        Uncertain samples per band.
    f_range_hz : (float, float)
        Band of the FRF predictions and figures (Hz).
    band_range_hz : (float, float)
        Frequencies of the band metric (``frf_band_coverage``), Hz; the requirement's 5-80 Hz.
    confidence : float
        Level of the measured FRF's confidence interval in the band metric.
    seed : int
        Seeds the disturbances and the uncertain samples.
    out_dir : str or Path, optional
        Writes ``fig16_closed_loop_frfs``, ``fig16_band_detail`` (with an UncertainSystem G_exp),
        ``fig17a_models`` (with G_sys),
        ``fig17b_control_asd``, ``fig19_sine_release``, one file per format of ``figure_formats``.
    figure_formats : str, sequence of str or None
        Formats of the figures (:func:`~flexreshape.figure_files.figure_formats`; None: PNG).
    release_kwargs : dict, optional
        Passed to ``sine_release_experiment`` (f_hz, amplitude_v, quiet_s, excite_s, decay_s).
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        Where the independent pieces run, in one queue (:class:`~flexreshape.parallel.TaskStream`):
        the closed-loop experiments (one task per alpha and schedule experiment), the predictions
        with their uncertain bands (one task per alpha, and G_sys's, queued once the first
        experiment gives the FRF grid), the epsilon floors of each alpha (queued once its
        experiment and prediction are in) and the detail figure's outer band; the noise record,
        spectra and sine release run here meanwhile. The band's samples are drawn here before any
        task runs, and each experiment has its own disturbance seed, so the results are the same,
        bit for bit, with any executor (``tests/validation/test_validation_executor.py``). None:
        here, one after the other.
    on_experiment : callable(int), optional
        Called here with the number of twin experiments just finished (the closed-loop runs one by
        one, then the noise record, then the release runs), for progress reports.

    Returns
    -------
    ValidationRun

    Raises
    ------
    NotStableError
        If the closed loop diverges on the twin at every alpha, or every release run diverges.
    TypeError, ValueError
        The errors of the functions it calls (their typed subclasses of ValueError).

    References
    ----------
    Paper §4.2, Figs. 16, 17 and 19.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 16]))

    def count(n=1):
        if on_experiment is not None:
            on_experiment(n)

    a_req, exp_jobs, exp_inputs = experiment_plan(testbed, controller, schedule, alphas, seed=seed)
    a_req = list(dict.fromkeys(float(a) for a in a_req))
    n_per = len(schedule.u)
    # The bands' samples are drawn here from one generator, in the order of the alphas and then
    # G_sys's, before any task runs: what a task computes never depends on when it runs.
    samples = {a: band_samples(G_exp, epsilon, n_samples, rng) for a in a_req}
    sys_samples = band_samples(G_sys, epsilon, n_samples, rng) if G_sys is not None and -1.0 in samples else None
    floors_wanted = isinstance(G_exp, UncertainSystem)
    stream = TaskStream(executor)
    run_exp = shared_call(_experiment_task, exp_inputs, executor)
    for job in exp_jobs:
        stream.submit(("experiment", job[0], job[1]), run_exp, job)
    # One queue: the predictions go in as soon as the first experiment gives the FRF grid, the
    # epsilon floors of an alpha as soon as its experiments and prediction are in; the sine release
    # and the spectra run here while the workers finish.
    runs, all_exps, frfs, preds, floors, floors_asked = {}, {}, {}, {}, {}, set()
    p_sys = radius = main_side = None
    f = in_band = run_pred = run_floor = None
    for key, value in stream.finished():
        kind, a = key[0], key[1]
        if kind == "experiment":
            runs[(a, key[2])] = value
            count()
            if all((a, j) in runs for j in range(n_per)):
                all_exps[a] = tuple(runs[(a, j)] for j in range(n_per))
                if _finite(all_exps[a]):
                    frfs[a] = closed_loop_frf(all_exps[a])
            if f is None and frfs:
                lo, hi = f_range_hz
                grid = next(iter(frfs.values())).f_hz
                f = grid[(grid >= lo) & (grid <= hi)]
                in_band = (f >= band_range_hz[0]) & (f <= band_range_hz[1])
                floors_wanted = floors_wanted and bool(np.any(in_band))
                run_pred = shared_call(_prediction_task, {"plants": {"G_exp": G_exp, "G_sys": G_sys},
                                                          "controller": controller, "f_hz": f,
                                                          "epsilon": epsilon}, executor)
                if floors_wanted:
                    run_floor = shared_call(_floor_task, {"G_exp": G_exp, "controller": controller,
                                                          "f_hz": f[in_band], "epsilon": epsilon,
                                                          "band_range_hz": band_range_hz,
                                                          "confidence": confidence}, executor)
                for b in samples:
                    stream.submit(("prediction", b), run_pred, ("G_exp", b, "sampled", samples[b]))
                if sys_samples is not None:
                    stream.submit(("prediction_gsys", -1.0), run_pred, ("G_sys", -1.0, "zoh", sys_samples))
        elif kind == "prediction":
            preds[a] = value
        elif kind == "prediction_gsys":
            p_sys = value
        elif kind == "floors":
            floors[a] = value
        elif kind == "radius":
            radius = value
        if floors_wanted and a in frfs and a in preds and a not in floors_asked:
            floors_asked.add(a)
            stream.submit(("floors", a), run_floor, (a, frfs[a], _in_band(preds[a], in_band)))
        if main_side is None and len(all_exps) == len(a_req):
            stable = [b for b in a_req if b in frfs]
            if not stable:
                raise NotStableError(f"the closed loop diverged on the twin at every alpha "
                                     f"{sorted(all_exps)} (unstable loops; see the robust analysis)")
            if floors_wanted and out_dir is not None:
                # the outer band of the detail figure, at the last alpha that ran
                stream.submit(("radius", stable[-1]), run_floor, (stable[-1], None, None))
            main_side = _main_side(testbed, controller, schedule, G_exp, {b: all_exps[b] for b in stable},
                                   release_alphas, seed, release_kwargs, count)
    # A loop that is unstable on the twin diverges (the coil limit caps u, the controller state
    # grows until it overflows): it is reported, not turned into FRFs. On hardware the runtime
    # controller's watchdog would have tripped.
    unstable = sorted(a for a in a_req if a not in frfs)
    exps = {a: all_exps[a] for a in a_req if a in frfs}
    preds = {a: preds[a] for a in exps}
    if -1.0 not in frfs:
        p_sys = None
    _, spectra, release = main_side
    detail = None
    if radius is not None:
        a_d = list(exps)[-1]
        full = np.full((f.size, 2), np.nan)
        full[in_band] = radius
        detail = replace(preds[a_d], T_ry_radius=full)
    bad_release = sorted(a for a, r in release.closed_loop.items() if not np.all(np.isfinite(r.y)))
    if bad_release:
        release = replace(release, closed_loop={a: r for a, r in release.closed_loop.items()
                                                if a not in bad_release})
    summary = control_rms_summary(exps)
    summary["closed_loop_unstable_alphas"] = [float(a) for a in unstable]
    summary["release_unstable_alphas"] = [float(a) for a in bad_release]
    try:
        if not release.closed_loop:
            raise NotStableError("every closed-loop release run diverged on the twin")
        ol_fit, cl_fits = release_fits(release)
    except ValueError as exc:
        # a decay that the fit cannot resolve gives no ratio, not a made-up one
        ol_fit, cl_fits, ratio = None, {}, {}
        summary["settling_ratio"] = None
        summary["settling_error"] = str(exc)
    else:
        ratio = settling_ratio(ol_fit, cl_fits)
        summary["settling_ratio"] = {str(float(a)): float(v) for a, v in ratio.items()}
        summary["decay_rate_1_s"] = {"open_loop": ol_fit.decay_rate_1_s,
                                     **{str(float(a)): v.decay_rate_1_s for a, v in cl_fits.items()}}
        summary["settling_time_s"] = {"open_loop": ol_fit.settling_time_s,
                                      **{str(float(a)): v.settling_time_s for a, v in cl_fits.items()}}
    def agreement(measured, predicted, channel):
        # None where no measured frequency is coherent enough to compare (a short or noisy record)
        try:
            return frf_agreement(measured, predicted, channel=channel).__dict__
        except ValueError:
            return None

    summary["frf_agreement_gexp"] = {
        str(float(a)): [agreement(frfs[a], preds[a], c) for c in (0, 1)] for a in exps}
    if p_sys is not None:
        summary["frf_agreement_gsys_alpha_-1"] = agreement(frfs[-1.0], p_sys, 0)

    def band(measured, predicted, channel, T_true=None):
        kw = {"channel": channel, "f_range_hz": band_range_hz, "coherence_min": 0.9, "confidence": confidence}
        try:
            if T_true is None:
                return frf_band_coverage(measured, predicted, **kw).__dict__
            return frf_error_decomposition(measured, predicted, T_true, **kw).__dict__
        except ValueError:
            return None

    # How large the uncertainty set would at least have to be for its band to hold 95 % of the
    # measured points (its first entry, at epsilon, is the certified bound on the band metric).
    summary["frf_band_epsilon_floor_gexp"] = {str(float(a)): floors[a] for a in exps if a in floors}
    truth = true_closed_loops(testbed, controller, list(exps), f)
    summary["frf_band_coverage_gexp"] = {
        str(float(a)): [band(frfs[a], preds[a], c) for c in (0, 1)] for a in exps}
    summary["frf_error_decomposition_gexp"] = {
        str(float(a)): [band(frfs[a], preds[a], c, truth[a]) for c in (0, 1)] for a in exps}
    if p_sys is not None:
        summary["frf_band_coverage_gsys_alpha_-1"] = band(frfs[-1.0], p_sys, 0)
    summary["control_rms_measured_predicted_v"] = {
        str(float(a)): {"measured": m.crms[-1].tolist(), "predicted": p.crms[-1].tolist()} for a, (m, p) in spectra.items()}
    figures = ()
    if out_dir is not None:
        from . import figures as fg

        out = Path(out_dir)
        fmt = figure_formats
        figs = [*fg.figure16_closed_loop_frfs(out / "fig16_closed_loop_frfs.png", frfs, preds, f_range_hz=f_range_hz,
                                              formats=fmt)]
        if detail is not None:
            figs.extend(fg.figure16_band_detail(out / "fig16_band_detail.png", frfs[detail.alpha], detail,
                                                f_range_hz=band_range_hz, formats=fmt))
        if p_sys is not None:
            figs.extend(fg.figure17a_model_comparison(out / "fig17a_models.png", frfs[-1.0],
                                                      {"G_exp": preds[-1.0], "G_sys": p_sys}, f_range_hz=f_range_hz,
                                                      formats=fmt))
        if spectra:
            figs.extend(fg.figure17b_control_spectra(out / "fig17b_control_asd.png",
                                                     {a: v[0] for a, v in spectra.items()},
                                                     {a: v[1] for a, v in spectra.items()}, formats=fmt))
        figs.extend(fg.figure19_sine_release(out / "fig19_sine_release.png", release, settling=ratio or None,
                                             formats=fmt))
        figures = tuple(figs)
    return ValidationRun(exps, frfs, preds, p_sys, spectra, release, (ol_fit, cl_fits), summary, figures)


def _floor_task(inputs: dict, job):
    """``job = (alpha, measured FRF, prediction on the band's frequencies)``: the epsilon floors
    of both channels at that alpha (:func:`run_validation`); with ``(alpha, None, None)``, the
    outer band's radius at epsilon there (the detail figure's)."""
    alpha, frf, pred = job
    G = inputs["G_exp"]
    N = closed_loop_lft(G, inputs["controller"], alpha, inputs["f_hz"])
    if frf is None:
        return DeviationBound(N, G.blk).radius(inputs["epsilon"])[:, 0, :]
    return [_or_none(lambda c=c: epsilon_floor(frf, pred, N, G.blk, channel=c,
                                               f_range_hz=inputs["band_range_hz"],
                                               confidence=inputs["confidence"]))
            for c in (0, 1)]


def _in_band(pred, keep):
    """The prediction on the frequencies ``keep`` (a mask of its grid)."""
    return replace(pred, f_hz=pred.f_hz[keep], T_ry=pred.T_ry[keep], T_ry_samples=pred.T_ry_samples[:, keep])


def _main_side(testbed, controller, schedule, G_exp, exps, release_alphas, seed, release_kwargs, count):
    """What :func:`run_validation` computes here while the workers run the floors: the noise
    record, the control spectra at alpha -1, 0, 1 and the sine release. Returns
    ``(y_noise, spectra, release)``."""
    # Output disturbance: an open-loop record with u = 0 (in closed loop the noise phase is S d).
    n_noise = max([ph.stop - ph.start for ph in schedule.phases if ph.kind == "noise"] + [2**15])
    y_noise = testbed.noise_record(n_noise, seed=[int(seed), 17]).y
    count()
    spectra = {}
    for a in (-1.0, 0.0, 1.0):
        if a not in exps:
            continue
        m = measured_control_spectrum(exps[a])
        nps = 2 * (m.f_hz.size - 1)
        fr, rpsd = reference_psd(exps[a], nperseg=nps)
        # The noise record gets its own Welch window (at least 7 averages); its density is
        # interpolated onto the grid of the closed-loop records.
        fd, dpsd = disturbance_psd(y_noise, testbed.fs)
        dpsd = np.interp(fr, fd, dpsd)
        pr = predicted_closed_loop(G_exp, controller, a, fr, n_samples=0)
        spectra[a] = (m, predicted_control_spectrum(pr, rpsd, dpsd))
    release = sine_release_experiment(testbed, controller, release_alphas, seed=seed, **(release_kwargs or {}))
    count(1 + len(release.closed_loop))
    return y_noise, spectra, release


def _prediction_task(inputs: dict, job):
    """One prediction of :func:`run_validation`: ``job = (plant, alpha, plant response, band samples)``."""
    plant, alpha, mode, samples = job
    return predicted_closed_loop(inputs["plants"][plant], inputs["controller"], alpha, inputs["f_hz"],
                                 epsilon=inputs["epsilon"], plant_response=mode, samples=samples)
