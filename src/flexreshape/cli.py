"""The ``flexreshape`` command line.

``reproduce`` runs the whole cycle on the digital twin; ``twin`` writes the twin's identification
experiments as recording files. The stage commands work on a run directory of their own and on a
user's data: ``identify`` (recordings -> G_exp), ``design`` (G_exp -> K(alpha)), ``analyze`` (mu
robust stability of the design), ``simulate`` (closed-loop experiments of the design on the twin)
and ``report`` (summary.json and report.html from what is there).

The stages' lines go through the ``flexreshape`` logger to stdout (``--quiet``: errors and the
verdict only; ``--verbose``: the cache's decisions too); their counted steps
(``Context.progress``) show as a bar with the percentage and the time left on a terminal, as a
line every few seconds otherwise. Errors are one line on stderr.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
import traceback
import warnings
from pathlib import Path

# One BLAS thread unless the user chose otherwise: the stages do many small dense solves, where
# threaded OpenBLAS was measured 10-100x slower on two cores (docs/analysis.md). It only takes effect when
# numpy is first imported after this line, as in the console script.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


class CliError(Exception):
    """A refusal of the command line: printed as one line, exit code 1."""


_QUICK_NOTE = ("quick run (--quick): the paper's identification records, a shorter design, analysis and "
               "validation; its numbers are not all comparable with the paper's")


class _Handler(logging.Handler):
    """Log lines to the current stdout, through tqdm so that a progress bar is redrawn below them."""

    def emit(self, record):
        try:
            from tqdm import tqdm

            tqdm.write(self.format(record), file=sys.stdout)
            sys.stdout.flush()
        except Exception:  # noqa: BLE001 - logging must never end the run
            self.handleError(record)


def _setup_logging(args) -> None:
    from .pipeline import logger

    for h in [h for h in logger.handlers if isinstance(h, _Handler)]:
        logger.removeHandler(h)
    h = _Handler()
    h.setFormatter(logging.Formatter("%(message)s"))
    logger.addHandler(h)
    logger.propagate = False
    quiet, verbose = getattr(args, "quiet", False), getattr(args, "verbose", False)
    logger.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)


class _Progress:
    """``Context.on_progress`` for the terminal: one tqdm bar per counted step of a stage, with the
    percentage and the time left; on a stream that is not a terminal (a log file, a pipe), the same
    numbers as a log line at most every 2 s and at the end."""

    BAR = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}]"
    LINE = "{desc}: {percentage:3.0f}% ({n_fmt}/{total_fmt}), {elapsed} elapsed, {remaining} left"

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.key = None
        self.bar = None
        self.n0 = 0
        self.t0 = self.last = 0.0

    def __call__(self, stage: str, done: int, total: int, label: str) -> None:
        if not self.enabled:
            return
        from tqdm import tqdm

        from .pipeline import logger

        desc = f"    {stage or 'twin'}: {label}"
        if (stage, label) != self.key:
            # counts that start above 0 (a building block that reports each step when it ends)
            # estimate the time left from the steps seen after the first report
            self.close()
            self.key, self.n0, self.t0, self.last = (stage, label), done, time.monotonic(), 0.0
            if sys.stdout.isatty():
                import shutil

                # a terminal that reports no size (0 x 0) gets a bar of 100 columns, not none
                size = shutil.get_terminal_size((100, 24))
                self.bar = tqdm(total=total, initial=done, desc=desc, bar_format=self.BAR, file=sys.stdout,
                                leave=False, ncols=size.columns, nrows=size.lines)
        if self.bar is not None:
            self.bar.total = total
            self.bar.update(done - self.bar.n)
        else:
            now = time.monotonic()
            if done > self.n0 and (done >= total or now - self.last >= 2.0):
                logger.info(tqdm.format_meter(done, total, now - self.t0, prefix=desc, bar_format=self.LINE,
                                              initial=self.n0))
                self.last = now
        if done >= total:
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.bar, self.key = None, None


_PROGRESS = _Progress()


def _say(msg: str) -> None:
    from .pipeline import logger

    logger.info(msg)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    from .pipeline import logger

    logger.warning(f"warning: {message}")


def _print_verdict(args, summary) -> None:
    """The verdict table against the paper and its one-line verdict (``--quiet``: the line only)."""
    from .report.verdict import format_verdicts, verdict_line, verdicts

    vs = verdicts(summary)
    print(verdict_line(vs) if getattr(args, "quiet", False) else "\n" + format_verdicts(vs), flush=True)


def _failed(args, summary) -> int:
    """Exit code 1 when a stage failed (each named on stderr with its reason), else 0; the verdict
    against the paper is printed first."""
    _print_verdict(args, summary)
    reasons = summary.get("stage_reasons", {})
    bad = [n for n, v in summary["stages"].items() if v == "failed"]
    for n in bad:
        print(f"flexreshape {args.command}: stage {n} failed: {reasons.get(n, '?')} (traceback in "
              f"{Path(args.out) / '.stages' / (n + '.json')}; --debug prints it)", file=sys.stderr)
    return 1 if bad else 0


def _reproduce(args) -> int:
    from .stages import reproduce

    cfg = _config(args)
    if cfg["quick"]:
        _say(_QUICK_NOTE)
    return _failed(args, reproduce(args.out, force=args.force, debug=args.debug, config=cfg,
                                   on_progress=_PROGRESS))


_KEPT: list = []  # the files an interrupted `twin` command has written


def _twin(args) -> int:
    """``flexreshape twin``: the paper's three identification experiments on the twin as recording
    files ``DIR/identification_<k>.npz`` (u: coil voltages u1, u2 in V; y: angle in rad; fs_hz)."""
    from .ident import save_recording
    from .pipeline import Context
    from .stages import SHORT_RECORDS, twin_identification_recordings

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} is a file, not a directory")
    cfg = _config(args)
    out.mkdir(parents=True, exist_ok=True)
    if cfg["quick"]:
        _say("quick (--quick): records 1/16 of the paper's length; what is identified from them is not "
             "comparable with the paper's numbers")
    _KEPT.clear()

    def keep(rec):
        _KEPT.append(save_recording(out / f"{rec.source}.npz", rec))
        _say(f"    wrote {_KEPT[-1]}")

    ctx = Context(out, cfg, on_progress=_PROGRESS)
    _say(f"twin of {Path(cfg.get('structure') or 'the ESA plate').name} (seed {cfg['seed']}): "
               "the paper's three open-loop identification experiments (Fig. 2a)")
    _, recs = twin_identification_recordings(ctx, chunked=False, keep=keep,
                                             length_scale=SHORT_RECORDS if cfg["quick"] else 1.0)
    print(f"wrote {len(recs)} recordings ({recs[0].fs_hz:g} Hz, u1, u2 in V, y in rad) to {out}; identify "
          f"them with: flexreshape identify {out / 'identification_*.npz'} --out RUN", flush=True)
    return 0


def _recipe_setting(path) -> str:
    """The absolute path of a design recipe, checked before the run directory is touched."""
    from .design.recipe import RecipeError, load_recipe

    p = Path(path)
    if not p.is_file():
        raise CliError(f"recipe {p} does not exist" if not p.exists() else f"recipe {p} is not a file")
    try:
        load_recipe(p)
    except RecipeError as exc:
        raise CliError(str(exc)) from exc
    return str(p.resolve())


def _structure_setting(path) -> str:
    """The absolute path of a structure file, checked before the run directory is touched."""
    from .errors import StructureFileError
    from .structure import load_structure

    p = Path(path)
    if not p.is_file():
        raise CliError(f"structure {p} does not exist" if not p.exists() else f"structure {p} is not a file")
    try:
        load_structure(p)
    except StructureFileError as exc:
        raise CliError(str(exc)) from exc
    return str(p.resolve())


def _formats_setting(value) -> list:
    """The figure formats of ``--format``, checked before the run directory is touched."""
    from .errors import ArgumentError
    from .figure_files import figure_formats

    try:
        return list(figure_formats(value, name="--format"))
    except ArgumentError as exc:
        raise CliError(str(exc)) from None


def _config(args) -> dict:
    from .pipeline import default_config

    cfg = default_config(quick=getattr(args, "quick", False), seed=getattr(args, "seed", 0))
    if getattr(args, "format", None) is not None:
        cfg["figure_formats"] = _formats_setting(args.format)
    if getattr(args, "recipe", None) is not None:
        cfg["design_recipe"] = _recipe_setting(args.recipe)
    if getattr(args, "structure", None) is not None:
        cfg["structure"] = _structure_setting(args.structure)
    if getattr(args, "order", None) is not None:
        cfg["gexp_order"] = int(args.order)
    if getattr(args, "rms_v", None) is not None:
        cfg["ident_rms_v"] = float(args.rms_v)
    return cfg


def _identify_stage(ctx) -> dict:
    """The identify command's stage: the recordings named in the settings, read (and hashed)
    inside the stage, so that a changed file, list or --fs-hz reruns it."""
    from .ident import load_recording
    from .stages import identify_recordings

    fs = ctx.config["fs_hz"]
    recs = []
    for p in map(Path, ctx.config["recordings"]):
        if p.is_dir():  # a twin's recording directory: each of its files is an input
            for f in sorted(p.iterdir()):
                if f.is_file() and not f.name.startswith("."):
                    ctx.input_file(f)
            recs.append(load_recording(p, fs_hz=fs))
        else:
            recs.append(load_recording(ctx.input_file(p), fs_hz=fs))
    return identify_recordings(ctx, recs)


def _identify(args) -> int:
    from .ident import load_recording
    from .pipeline import Stage, one_line, run_one

    paths = [Path(p) for p in args.recordings]
    for p in paths:
        if not p.exists():
            raise CliError(f"recording {p} does not exist")
    # read every file before the run directory is touched: a bad one is refused with its name
    for p in paths:
        try:
            load_recording(p, fs_hz=args.fs_hz)
        except Exception as exc:
            msg = one_line(exc)
            raise CliError(msg if str(p) in msg else f"recording {p}: {msg}") from exc
    cfg = _config(args)
    cfg["recordings"] = [str(p.resolve()) for p in paths]
    cfg["fs_hz"] = args.fs_hz
    from .stages import default_stages

    stage = Stage("identify", _identify_stage, (), 5, f"identification of {len(paths)} recording(s)")
    return _failed(args, run_one(args.out, stage, cfg, force=args.force, debug=args.debug,
                                 known=default_stages(), on_progress=_PROGRESS))


# the run-directory files each stage command needs, and the command that makes them
_IDENT = "run `flexreshape identify` (or `reproduce` on the twin) first"
_DESIGN = "run `flexreshape design` (or `reproduce`) first"
_NEEDS = {
    "design": {"models/G_exp.npz": _IDENT, "models/G_yu.npz": _IDENT},
    "analyze": {"models/G_exp.npz": _IDENT, "controller.json": _DESIGN},
    "validate": {"models/G_exp.npz": _IDENT, "controller.json": _DESIGN},
}


def _stage_command(name):
    def run(args) -> int:
        from .pipeline import run_one
        from .stages import default_stages

        stage = next(s for s in default_stages() if s.name == name)
        cfg = _config(args)
        if cfg["quick"]:
            _say(_QUICK_NOTE)
        summary = run_one(args.out, stage, cfg, force=args.force, debug=args.debug,
                          requires=_NEEDS.get(name), known=default_stages(), on_progress=_PROGRESS)
        return _failed(args, summary)

    return run


def _report(args) -> int:
    from .pipeline import report
    from .stages import default_stages

    summary = report(args.out, default_stages())
    bad = {n: s for n, s in summary["stages"].items() if s not in ("done", "cached")}
    if bad:
        reasons = summary.get("stage_reasons", {})
        for n, s in bad.items():
            _say(f"{n}: {s}" + (f" ({reasons[n]})" if reasons.get(n) else ""))
    _say(f"wrote {Path(args.out) / 'summary.json'} and {Path(args.out) / 'report.html'}")
    _print_verdict(args, summary)
    return 0


def _kept(args) -> str:
    """What an interrupted command leaves: the finished stages of the run directory, or the files
    the twin command wrote."""
    import json

    if args.command == "twin":
        return (f"kept {', '.join(str(p) for p in _KEPT)} (finished experiments)" if _KEPT
                else "no experiment had finished; nothing written")
    summary = Path(args.out) / "summary.json"
    try:
        stages = json.loads(summary.read_text())["stages"]
    except (OSError, ValueError, KeyError, TypeError):
        return f"no finished stage is kept in {args.out}"
    done = [n for n, s in stages.items() if s in ("done", "cached")]
    cut = [n for n, s in stages.items() if s in ("killed", "running")]
    return ((f"kept the finished stages {', '.join(done)} in {args.out}" if done
             else f"no finished stage is kept in {args.out}")
            + (f"; {', '.join(cut)} stopped without a result" if cut else "")
            + f" ({summary}); the same command continues from there")


def _common(p, *, seed=True, quick=True):
    p.add_argument("--out", default="run", metavar="DIR", help="run directory (default: run)")
    p.add_argument("--force", action="store_true",
                   help="recompute even if the inputs, outputs and settings verify unchanged")
    if quick:
        p.add_argument("--quick", action="store_true",
                       help="the quick settings: a shorter design, analysis and validation "
                            "(docs/getting-started.md, 'Quick mode')")
    if seed:
        p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    _debug(p)


def _recipe(p):
    p.add_argument("--recipe", default=None, metavar="FILE",
                   help="design recipe (TOML) with every setting of the K(alpha) synthesis (default: "
                   "the ESA plate's, flexreshape/recipes/esa_plate.toml; copy it to change one). "
                   "Its content enters the design stage's record: a changed recipe reruns the design")


def _structure(p):
    p.add_argument("--structure", default=None, metavar="FILE",
                   help="structure file (TOML) of the physical model and the twin: plate, actuators, "
                   "mirror, noise (default: the ESA plate's, flexreshape/structures/esa_plate.toml; "
                   "examples/structures/ has it and a steel plate; docs/structures.md). Its content "
                   "enters the record of every stage that reads it: a changed file reruns them")


def _format(p):
    p.add_argument("--format", default=None, metavar="FMT",
                   help="file format of the figures in DIR/figures: png (default), svg or pdf, or a "
                   "comma list such as png,pdf (one file per format). A run asked for pdf only also "
                   "gets a png of each figure, which report.html shows, with the pdf linked beside "
                   "it. The formats are a setting of the stages that write figures: another --format "
                   "on an existing run directory (no --format is png) reruns them and the stages "
                   "after them, and their files in the old formats go")


def _scheduler(p):
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the independent tasks (mu sweeps over alpha and uncertainty subsets, "
                   "margin sensitivities, worst-case gains; the design's per-alpha robust analyses, "
                   "levels, limit sweep and multi-start tunings; the validation's closed-loop "
                   "experiments and predicted bands) on the dask.distributed cluster whose "
                   "scheduler listens at ADDRESS (e.g. tcp://10.0.0.5:8786; needs "
                   "pip install 'flexreshape[dask]'). The results are the same, bit for bit, as on "
                   "this machine's process pool (FLEXRESHAPE_WORKERS processes, default one per core)")


SCHEDULER_TIMEOUT_S = 15  # how long --scheduler waits for the scheduler to answer


def _use_scheduler(address: str) -> None:
    """Check that a dask scheduler answers at ``address`` (before any stage runs) and make
    :func:`flexreshape.parallel.local_pool` use it."""
    from .parallel import SCHEDULER_ENV
    from .pipeline import one_line

    try:
        from dask.distributed import Client
    except ImportError:
        raise CliError("--scheduler needs dask.distributed: pip install 'flexreshape[dask]'") from None
    try:
        Client(address, timeout=f"{SCHEDULER_TIMEOUT_S}s", set_as_default=False).close()
    except (OSError, ValueError, TypeError) as exc:
        raise CliError(f"--scheduler: no dask scheduler answers at {address!r} ({one_line(exc)})") from None
    os.environ[SCHEDULER_ENV] = address


def _debug(p):
    p.add_argument("--debug", action="store_true",
                   help="print the traceback of an error or of a failed stage")
    talk = p.add_mutually_exclusive_group()
    talk.add_argument("--quiet", "-q", action="store_true",
                      help="print only errors and the verdict (no progress lines or bars)")
    talk.add_argument("--verbose", "-v", action="store_true",
                      help="also print the debug log (which files and settings each stage's record verified)")


_RECORDING_HELP = """\
A recording is one experiment: a noise-only phase, then one excitation phase per actuator
(the paper's Fig. 2a). It is a file of one of these kinds (names in any letter case):
  .npz / .mat (MATLAB save -v7)  variables
  .csv                           a header line of column names, one row per sample; comma,
                                 semicolon, tab or whitespace separated (detected); numbers
                                 with a decimal point (decimal commas are refused); optional
                                 '# fs = 2000' comment lines first; '[unit]' after a name ignored
  a directory                    a twin's chunked recording (meta.json, chunk_*.npz)
holding
  inputs   u (n x m) or u1, u2, ..., un  coil voltages (V)
  output   y (n x k) or y1, ..., yk      measured angle (rad)
  rate     fs, Fs, FS or fs_hz (Hz), or a time vector t, time, Time or 'time [s]' (s);
           --fs-hz if the file has neither
e.g. MATLAB: save('exp1.mat', 'Fs', 'u1', 'u2', 'y');  `flexreshape twin --out DIR` writes
three such files from the digital twin."""

_RUN_DIR_HELP = (
    "The run directory is a content-addressed cache: each stage's record (DIR/.stages/<stage>.json) "
    "holds the sha256 of every file and setting it read and of every file it wrote, and a stage is "
    "reused only when all of them verify; otherwise it reruns. A run with other settings (--seed, "
    "--quick, ...) in a directory that holds an older run starts clean: the new settings become the "
    "directory's, every result made with the old ones is listed as stale in summary.json and "
    "report.html (with the reason, never with its old numbers) and is recomputed when the run gets "
    "to it. Use a separate --out to keep both runs.")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="flexreshape",
        description="Robust and adaptable dynamic response reshaping of flexible structures: "
        "identification, mu analysis and structured LPV H-infinity design, on the ESA plate "
        "testbed's digital twin or on your own recordings. Frequencies are in Hz, angles in rad, "
        "voltages in V.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"flexreshape {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    rep = sub.add_parser(
        "reproduce", help="run the whole design cycle of the paper on the digital twin",
        description="Run identification, design, analysis and closed-loop validation on the twin "
        "and write DIR/summary.json, DIR/report.html and the figures DIR/figures/*.png (--format: "
        "svg, pdf). " + _RUN_DIR_HELP)
    _recipe(rep)
    _structure(rep)
    _format(rep)
    _scheduler(rep)
    _common(rep)
    rep.set_defaults(func=_reproduce)

    twn = sub.add_parser(
        "twin", help="write the twin's three identification experiments as recording files",
        description="Runs the paper's three open-loop identification experiments (Fig. 2a: a "
        "noise-only phase, then each actuator excited in turn, 5-200 Hz) on the digital twin and "
        "writes them as DIR/identification_1.npz, _2.npz, _3.npz in the recording format that "
        "`flexreshape identify` reads (u: coil voltages u1, u2 in V, n x 2; y: angle in rad; "
        "fs_hz = 2000). The same --seed and --structure give the samples `reproduce` identifies.")
    twn.add_argument("--out", required=True, metavar="DIR", help="directory for the recording files")
    twn.add_argument("--quick", action="store_true",
                     help="records 1/16 of the paper's length (a smoke run; not comparable with the paper)")
    twn.add_argument("--seed", type=int, default=0, help="random seed of the twin and its noise (default 0)")
    _structure(twn)
    _debug(twn)
    twn.set_defaults(func=_twin)

    idf = sub.add_parser(
        "identify", help="identify the uncertain plant G_exp from open-loop recordings",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Welch H1 FRFs and coherence, noise weight W_n, vector fits, balanced reduction\n"
        "to the modal form (eq. 3) and the modal/additive/multiplicative uncertainty model\n"
        "(eqs. 4-8). Writes DIR/models/G_exp.npz, G_yu.npz, W_n.npz and Figs. 2-4. The\n"
        "recordings' content, their list and --fs-hz/--order are inputs of the stage's\n"
        "record: changing any of them reruns it.\n\n" + _RECORDING_HELP)
    idf.add_argument("recordings", nargs="+",
                     help="recording files (.npz, .mat, .csv) or twin recording directories, one per experiment")
    idf.add_argument("--fs-hz", type=float, default=None, help="sampling rate if the files lack it")
    idf.add_argument("--order", type=int, default=None,
                     help="order of G_yu (default 14, the paper's order)")
    _format(idf)
    _common(idf, quick=False)
    idf.set_defaults(func=_identify)

    des = sub.add_parser(
        "design", help="tune the structured LPV controller K(alpha) on DIR/models/G_exp.npz",
        description="Reference model H(alpha) (eq. 22), weights W_r, W_u, W_p (§3.1), generalized "
        "plant P(alpha) (Fig. 10), order-6 tridiagonal K0 + alpha K1 by nonsmooth multi-model "
        "H-infinity optimisation (eq. 27), Tustin at 2 kHz; writes DIR/controller.json and "
        "Figs. 11-13.")
    des.add_argument("--rms-v", type=float, default=None,
                     help="RMS of the identification/reference signals in V (default 0.05)")
    _recipe(des)
    _structure(des)
    _format(des)
    _common(des)
    des.set_defaults(func=_stage_command("design"))

    ana = sub.add_parser(
        "analyze", help="mu robust stability of the design over the alpha range",
        description="Upper and lower mu bounds of M(alpha) * Delta over frequency, with the D-G "
        "certificates and the destabilising perturbation (§4.1), at 21 alpha values (3 with "
        "--quick).")
    _structure(ana)
    _format(ana)
    _scheduler(ana)
    _common(ana)
    ana.set_defaults(func=_stage_command("analyze"))

    sim = sub.add_parser(
        "simulate", help="closed-loop experiments of the design on the digital twin",
        description="Runs DIR/controller.json at 2 kHz against the twin with the identification "
        "signals as references (alpha in -1, -0.5, 0, 0.5, 1), estimates the closed-loop FRFs and "
        "control spectra against the predictions, and the 10.2 Hz sine-release test (Figs. 16, "
        "17, 19).")
    _structure(sim)
    _format(sim)
    _common(sim)
    sim.set_defaults(func=_stage_command("validate"))

    rpt = sub.add_parser(
        "report", help="write DIR/summary.json and DIR/report.html from the stages already run",
        description="Collects the valid stage results in DIR (every input and output verified by "
        "its sha256) and writes the report that sets each headline number beside the paper's; a "
        "failed, killed or stale stage is listed with its reason and without numbers. Nothing is run.")
    rpt.add_argument("--out", default="run", metavar="DIR", help="run directory (default: run)")
    _debug(rpt)
    rpt.set_defaults(func=_report)

    args = parser.parse_args(argv)
    _setup_logging(args)
    _PROGRESS.enabled = not args.quiet
    try:
        if getattr(args, "scheduler", None):
            _use_scheduler(args.scheduler)
        with warnings.catch_warnings():
            # a warning (a dead channel, an interrupted recording) is one line of the log
            warnings.showwarning = _show_warning
            return args.func(args)
    except KeyboardInterrupt:
        _PROGRESS.close()
        if args.debug:
            traceback.print_exc()
        print(f"flexreshape {args.command}: interrupted (Ctrl-C); {_kept(args)}", file=sys.stderr)
        return 130
    except Exception as exc:
        _PROGRESS.close()
        if args.debug:
            raise
        from .pipeline import RunDirectoryError, UnverifiedInput, one_line

        hint = "" if isinstance(exc, (CliError, RunDirectoryError, UnverifiedInput)) else \
            " (--debug prints the traceback)"
        print(f"flexreshape {args.command}: {one_line(exc)}{hint}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
