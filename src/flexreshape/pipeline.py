"""The design cycle of the paper as stages with artifacts on disk (design.md §2 and §6).

Each stage reads the artifacts of the stages before it from the run directory and writes its own.
A stage whose inputs (configuration and upstream artifacts) did not change is not recomputed; the
``force`` flag recomputes everything. A stage that is not implemented yet is reported as missing
and writes nothing: the summary never holds a number that was not computed.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__

# The paper's figures beside ours (design.md §3, key "paper").
PAPER = {
    "modes_hz": {
        "first_bending": 10.2,
        "actuator_modes": [35.0, 35.0],
        "torsion": 45.0,
        "second_bending": 63.0,
        "note": "approximate values read from the paper's text and Fig. 9; six modes below 110 Hz",
    },
    "fit_nrmse": 98.0,
    "gexp_order": 14,
    "gamma": 0.989,
    "controller_order": 6,
    "mu_peak_upper": 0.56,
    "stability_margin": 1 / 0.56,
    "settling_ratio": {"1.0": 100.0},
    "control_rms_limit_v": 0.1,
    "sensor_bias_rad": 6.55e-6,
}


@dataclass
class Stage:
    """One step of the cycle.

    ``inputs`` must have run for the stage to run; ``optional`` inputs are used when they ran
    (their results enter the cache key either way), so a failed grey-box calibration does not
    take the validation down with it.
    """

    name: str
    run: Callable[[Context], dict]
    inputs: tuple[str, ...] = ()
    issue: int | None = None
    description: str = ""
    optional: tuple[str, ...] = ()


@dataclass
class Context:
    out: Path
    config: dict
    force: bool = False
    log: Callable[[str], None] = field(default=lambda msg: print(msg, flush=True))
    results: dict = field(default_factory=dict)
    cache: dict = field(default_factory=dict)  # in-process objects shared by stages (not saved)

    def path(self, *parts) -> Path:
        p = self.out.joinpath(*parts)
        p.parent.mkdir(parents=True, exist_ok=True)
        return p


class StageMissing(RuntimeError):
    """Raised by a stage whose implementation has not landed yet."""


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, np.integer)):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None  # strict JSON has no NaN/Inf: a value that was not computed is null
    return x


def code_digest() -> str:
    """Hash of the package's source: a stage computed by other code is not reused."""
    h = hashlib.sha256()
    root = Path(__file__).parent
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def run_stages(stages: list[Stage], ctx: Context) -> dict:
    """Run ``stages`` in order with caching; return ``{stage: status}``."""
    status = {}
    code = code_digest()
    state_dir = ctx.out / ".stages"
    state_dir.mkdir(parents=True, exist_ok=True)
    for i, st in enumerate(stages, 1):
        upstream = {n: ctx.results.get(n, {}).get("_digest") for n in st.inputs + st.optional}
        if any(status.get(n) in ("missing", "failed") for n in st.inputs):
            status[st.name] = "missing"
            ctx.log(f"[{i}/{len(stages)}] {st.name}: skipped, an input stage is missing")
            continue
        key = _digest({"stage": st.name, "config": ctx.config, "upstream": upstream, "code": code})
        state_file = state_dir / f"{st.name}.json"
        if not ctx.force and state_file.exists():
            saved = json.loads(state_file.read_text())
            if saved.get("_key") == key:
                ctx.results[st.name] = saved["result"]
                status[st.name] = "cached"
                ctx.log(f"[{i}/{len(stages)}] {st.name}: inputs unchanged, reused")
                continue
        ctx.log(f"[{i}/{len(stages)}] {st.name}: {st.description} ...")
        t0 = time.perf_counter()
        try:
            result = st.run(ctx)
        except StageMissing as exc:
            status[st.name] = "missing"
            ctx.log(f"    missing: {exc}")
            continue
        except Exception:  # a failing stage must not hide what the others computed
            status[st.name] = "failed"
            ctx.log(f"    FAILED:\n{traceback.format_exc()}")
            continue
        elapsed = time.perf_counter() - t0
        result = _jsonable(dict(result))
        result["_runtime_s"] = elapsed
        result["_digest"] = key
        ctx.results[st.name] = result
        state_file.write_text(json.dumps({"_key": key, "result": result}, indent=1))
        status[st.name] = "done"
        ctx.log(f"    done in {elapsed:.1f} s")
    return status


def summary_from(ctx: Context, status: dict) -> dict:
    """The summary.json content: only values that a stage computed, plus the paper's figures."""
    summary: dict = {"flexreshape_version": __version__, "stages": status, "runtime_s": {}}
    for name, res in ctx.results.items():
        summary["runtime_s"][name] = res.get("_runtime_s")
        for k, v in res.get("summary", {}).items():
            summary[k] = v
    summary["missing"] = [n for n, s in status.items() if s in ("missing", "failed")]
    summary["paper"] = PAPER
    return summary


def write_summary(ctx: Context, status: dict) -> dict:
    summary = summary_from(ctx, status)
    ctx.path("summary.json").write_text(json.dumps(_jsonable(summary), indent=2))
    return summary


def default_config(*, quick=False, seed=0) -> dict:
    """The configuration of the stages: record lengths, seed, G_exp order, input amplitude (V)."""
    # The paper's order 14 in both modes. With the leakage-free LPM estimate (session 3) order 14
    # keeps the 45 Hz torsion mode and fits 99.3 / 98.4 % (docs/ident.md); with the Welch estimate
    # it had lost that mode to pole pairs fitting the window bias of the first peak, and the
    # session-2 full run used the automatic order instead.
    return {"quick": bool(quick), "seed": int(seed), "gexp_order": 14, "ident_rms_v": 0.05}


def load_results(ctx: Context) -> dict:
    """Stage results already in ``ctx.out/.stages`` (what earlier commands computed): ``{stage: status}``."""
    status = {}
    for f in sorted((ctx.out / ".stages").glob("*.json")):
        saved = json.loads(f.read_text())
        ctx.results[f.stem] = saved["result"]
        status[f.stem] = "cached"
    return status


def run_one(out, stage: Stage, config: dict, *, force=False, log=None) -> dict:
    """Run one stage on the run directory ``out`` and rewrite summary.json and report.html.

    The stage's cache key is its configuration and the package source (the CLI stage commands
    on user data have no upstream stage objects to chain).
    """
    from .report.html import write_report
    from .stages import default_stages

    ctx = Context(Path(out), dict(config), force=force)
    if log is not None:
        ctx.log = log
    ctx.out.mkdir(parents=True, exist_ok=True)
    status = load_results(ctx)
    status.update(run_stages([stage], ctx))
    summary = write_summary(ctx, status)
    known = {s.name for s in default_stages()}
    write_report(ctx, summary, default_stages() + ([stage] if stage.name not in known else []))
    return summary


def reproduce(out, *, quick=False, force=False, seed=0, log=None) -> dict:
    """Run the whole cycle on the digital twin and write the run directory (design.md §6)."""
    from .stages import default_stages

    ctx = Context(Path(out), default_config(quick=quick, seed=seed), force=force)
    if log is not None:
        ctx.log = log
    ctx.out.mkdir(parents=True, exist_ok=True)
    stages = default_stages()
    status = run_stages(stages, ctx)
    summary = write_summary(ctx, status)
    from .report.html import write_report

    write_report(ctx, summary, stages)
    missing = summary["missing"]
    if missing:
        ctx.log(
            "stages not available yet: "
            + ", ".join(f"{s.name} (issue {s.issue})" for s in stages if s.name in missing)
        )
    ctx.log(f"wrote {ctx.out / 'summary.json'} and {ctx.out / 'report.html'}")
    return summary


if __name__ == "__main__":  # pragma: no cover
    reproduce(sys.argv[1] if len(sys.argv) > 1 else "run")
