"""The stage runner: the content-addressed cache, forced recomputation, missing and failing
stages, and what the stages of stages.py read and write (the run-directory breakage tests are in
test_run_directory.py)."""

import ast
import json
from pathlib import Path

import pytest

from flexreshape import pipeline, stages
from flexreshape.pipeline import (
    Context,
    Stage,
    StageMissing,
    read_record,
    run_stages,
    sha256_file,
    summary_from,
)


@pytest.fixture(autouse=True)
def _pinned_code_digest(monkeypatch):
    # other engineers editing the shared checkout must not invalidate records mid-test
    monkeypatch.setattr(pipeline, "code_digest", lambda: "pinned")
    monkeypatch.setattr(pipeline, "function_digest", lambda f: "pinned")


def _quiet(out, config, **kw):
    return Context(out, config, log=lambda m: None, **kw)


def _counting_stage(counter, value, key=None):
    def run(ctx):
        counter.append(1)
        if key is not None:
            ctx.config[key]
        return {"summary": {"answer": value}}

    return run


def test_unchanged_stage_is_reused_and_force_recomputes(tmp_path):
    calls = []
    st = [Stage("a", _counting_stage(calls, 3.0, key="x"), (), 0, "a")]
    assert run_stages(st, _quiet(tmp_path, {"x": 1})) == {"a": "done"}
    ctx2 = _quiet(tmp_path, {"x": 1})
    assert run_stages(st, ctx2) == {"a": "cached"}
    assert len(calls) == 1 and ctx2.results["a"]["summary"]["answer"] == 3.0
    assert run_stages(st, _quiet(tmp_path, {"x": 2})) == {"a": "done"}
    run_stages(st, _quiet(tmp_path, {"x": 2}, force=True))
    assert len(calls) == 3


def test_only_the_settings_a_stage_reads_are_its_inputs(tmp_path):
    calls = []
    st = [Stage("a", _counting_stage(calls, 1.0, key="x"), (), 0, "a")]
    run_stages(st, _quiet(tmp_path, {"x": 1, "y": 1}))
    assert run_stages(st, _quiet(tmp_path, {"x": 1, "y": 2})) == {"a": "cached"}
    assert run_stages(st, _quiet(tmp_path, {"x": 1.5, "y": 2})) == {"a": "done"}
    rec, _ = read_record(tmp_path, "a")
    assert rec["config"] == {"x": 1.5}

    # a key asked for and absent is recorded as absent: giving it later reruns the stage
    def reads_optional(ctx):
        return {"summary": {"z": ctx.config.get("z", 0)}}

    st = [Stage("b", reads_optional, (), 0, "b")]
    run_stages(st, _quiet(tmp_path, {}))
    assert run_stages(st, _quiet(tmp_path, {})) == {"b": "cached"}
    assert run_stages(st, _quiet(tmp_path, {"z": 0})) == {"b": "done"}


def test_missing_stage_and_its_dependents_write_no_numbers(tmp_path):
    def missing(ctx):
        raise StageMissing("not here")

    st = [
        Stage("a", missing, (), 4, "a"),
        Stage("b", _counting_stage([], 1.0), ("a",), 5, "b"),
        Stage("c", _counting_stage([], 2.0), (), 6, "c"),
    ]
    ctx = _quiet(tmp_path, {})
    status = run_stages(st, ctx)
    assert status == {"a": "missing", "b": "skipped", "c": "done"}
    summary = summary_from(ctx, status)
    assert summary["answer"] == 2.0 and summary["missing"] == ["a", "b"]
    assert summary["stage_reasons"] == {"a": "not here", "b": "its input stage a is missing"}
    json.dumps(summary)


def test_failing_stage_does_not_stop_the_others_and_keeps_its_traceback(tmp_path):
    def boom(ctx):
        raise RuntimeError("boom")

    st = [Stage("a", boom, (), 1, "a"), Stage("c", _counting_stage([], 2.0), (), 6, "c")]
    ctx = _quiet(tmp_path, {})
    assert run_stages(st, ctx) == {"a": "failed", "c": "done"}
    assert ctx.states["a"].reason == "RuntimeError: boom"
    rec, _ = read_record(tmp_path, "a")
    assert rec["status"] == "failed" and "Traceback" in rec["traceback"] and "boom" in rec["traceback"]


def test_outputs_go_through_staging_and_are_hashed_in_the_record(tmp_path):
    seen = {}

    def writer(ctx):
        p = ctx.path("models", "m.json")
        seen["staged"] = p
        p.write_text('{"a": 1}')
        return {"summary": {}, "artifacts": [str(p)]}

    run_stages([Stage("w", writer, (), None, "w")], _quiet(tmp_path, {}))
    assert ".stages" in seen["staged"].parts and not seen["staged"].exists()
    rec, _ = read_record(tmp_path, "w")
    assert rec["outputs"] == {"models/m.json": sha256_file(tmp_path / "models" / "m.json")}
    assert rec["result"]["artifacts"] == ["models/m.json"]
    assert not (tmp_path / ".stages" / "w.partial").exists() and not (tmp_path / ".stages" / "w.running").exists()


def test_a_stage_that_writes_the_run_directory_directly_fails(tmp_path):
    def rogue(ctx):
        (ctx.out / "sneaky.txt").write_text("x")
        return {"summary": {"v": 1}}

    ctx = _quiet(tmp_path, {})
    assert run_stages([Stage("r", rogue, (), None, "r")], ctx) == {"r": "failed"}
    assert "sneaky.txt outside its staging directory" in ctx.states["r"].reason
    assert "v" not in summary_from(ctx)


def test_a_stage_may_read_only_files_a_valid_record_vouches_for(tmp_path):
    def writer(ctx):
        ctx.path("m.txt").write_text("1")
        return {}

    def reader(ctx):
        return {"summary": {"m": ctx.input("m.txt").read_text()}}

    st = [Stage("w", writer, (), None, "w"), Stage("r", reader, ("w",), None, "r")]
    ctx = _quiet(tmp_path, {})
    assert run_stages(st, ctx) == {"w": "done", "r": "done"}
    assert set(read_record(tmp_path, "r")[0]["inputs"]) == {"m.txt"}
    (tmp_path / "m.txt").write_text("2")  # not what w wrote
    ctx = _quiet(tmp_path, {})
    assert run_stages(st[1:], ctx, require_inputs=False) == {"r": "failed"}
    assert "m.txt is not verified: stage w, which writes it, is stale" in ctx.states["r"].reason
    assert "m" not in summary_from(ctx)


def test_stage_code_never_names_the_run_directory_for_writing():
    """stages.py reads through ctx.input and writes through ctx.path / ctx.write_dir /
    ctx.output_dir; a ``ctx.out`` in its code would bypass the cache's verification."""
    tree = ast.parse(Path(stages.__file__).read_text())
    uses = [n.lineno for n in ast.walk(tree)
            if isinstance(n, ast.Attribute) and n.attr == "out" and isinstance(n.value, ast.Name)
            and n.value.id == "ctx"]
    assert uses == []


def test_the_calibrated_gsys_is_an_input_of_the_stages_that_use_it(tmp_path):
    """analyze and validate read models/G_sys_calibrated.json when the grey-box stage is valid
    (issue 17: analyze did not hash it); a changed calibration reruns them."""
    def greybox(ctx):
        ctx.path("models", "G_sys_calibrated.json").write_text(json.dumps({"k": ctx.config["k"]}))
        return {}

    def probe(ctx):
        return {"summary": {"gsys": stages._calibrated_gsys_values(ctx)}}

    st = [Stage("greybox", greybox, (), None, "g"), Stage("probe", probe, (), None, "p", optional=("greybox",))]
    ctx = _quiet(tmp_path, {"k": 1})
    run_stages(st, ctx)
    assert summary_from(ctx)["gsys"] == {"k": 1}
    assert "models/G_sys_calibrated.json" in read_record(tmp_path, "probe")[0]["inputs"]
    ctx = _quiet(tmp_path, {"k": 2})
    assert run_stages(st, ctx) == {"greybox": "done", "probe": "done"}
    assert summary_from(ctx)["gsys"] == {"k": 2}
    # without a valid grey-box result the nominal G_sys is used, and that too is recorded
    ctx = _quiet(tmp_path, {"k": 2})
    assert run_stages(st[1:], ctx) == {"probe": "done"}
    assert summary_from(ctx)["gsys"] is None


def test_progress_reaches_the_renderer_with_the_running_stage(tmp_path):
    seen = []

    def counted(ctx):
        for k in range(3):
            ctx.progress(k + 1, 3, "steps")
        return {"summary": {}}

    ctx = _quiet(tmp_path, {}, on_progress=lambda *a: seen.append(a))
    run_stages([Stage("a", counted, (), 0, "a")], ctx)
    assert seen == [("a", 1, 3, "steps"), ("a", 2, 3, "steps"), ("a", 3, 3, "steps")]
    # without a renderer, progress is a debug line of the flexreshape logger
    import logging

    records = []
    handler = logging.Handler()
    handler.emit = records.append
    pipeline.logger.addHandler(handler)
    old = pipeline.logger.level
    pipeline.logger.setLevel(logging.DEBUG)
    try:
        _quiet(tmp_path, {}).progress(1, 2, "things")
    finally:
        pipeline.logger.removeHandler(handler)
        pipeline.logger.setLevel(old)
    assert [r.getMessage() for r in records] == ["    : things 1/2"]


def test_the_summary_says_whether_the_run_was_quick(tmp_path):
    st = [Stage("a", lambda ctx: {"summary": {"n": ctx.config["quick"]}}, (), 0, "a")]
    for quick, mode in ((True, "quick"), (False, "full")):
        summary = pipeline.run_pipeline(tmp_path / mode, st, {"quick": quick}, log=lambda m: None)
        assert summary["mode"] == mode
        assert json.loads((tmp_path / mode / "summary.json").read_text())["mode"] == mode
    assert pipeline.run_mode([{"seed": 0}]) == "full"
    # a stage that finds its inputs short (the recordings of `twin --quick`) makes the run quick
    short = [Stage("a", lambda ctx: {"summary": {"mode": "quick"}}, (), 0, "a")]
    assert pipeline.run_pipeline(tmp_path / "short", short, {"quick": False}, log=lambda m: None)["mode"] == "quick"


def test_messages_that_count_drive_the_progress_of_their_stage(tmp_path):
    seen, said = [], []
    ctx = Context(tmp_path, {}, log=said.append, on_progress=lambda *a: seen.append(a))
    say = stages._relay(ctx)
    say("robust stability [modal] alpha = +1.00 (6/12): mu in [1.573, 1.591]")
    say("worst-case gain [p, epsilon = 1] alpha = +1.00 (1/2): gain unbounded")
    say("start 0 hinf iteration 25: 3.2885")
    assert said[0] == "    robust stability [modal] alpha = +1.00 (6/12): mu in [1.573, 1.591]" and len(said) == 3
    assert seen == [("", 6, 12, "robust stability"), ("", 1, 2, "worst-case gain")]


def test_a_packaged_file_is_checked_in_the_package_that_reads_the_record(tmp_path, monkeypatch):
    """A record made by one checkout names a packaged file (the default recipe or structure) by
    its place in the package, so another checkout compares its own copy: a changed copy there
    reruns the stage even while the first checkout's file still exists unchanged."""
    a, b = tmp_path / "checkout_a", tmp_path / "checkout_b"
    for root, text in ((a, "x = 1\n"), (b, "x = 2\n")):
        (root / "recipes").mkdir(parents=True)
        (root / "recipes" / "r.toml").write_text(text)
    calls = []

    def reads(ctx):
        calls.append(1)
        ctx.input_file(pipeline._package_root() / "recipes" / "r.toml")
        return {"summary": {}}

    st = [Stage("s", reads, (), 0, "s")]
    out = tmp_path / "run"
    monkeypatch.setattr(pipeline, "_package_root", lambda: a)
    assert run_stages(st, _quiet(out, {})) == {"s": "done"}
    rec, _ = read_record(out, "s")
    assert list(rec["inputs"]) == ["package:recipes/r.toml"]
    assert run_stages(st, _quiet(out, {})) == {"s": "cached"}
    monkeypatch.setattr(pipeline, "_package_root", lambda: b)  # the other checkout: its file differs
    assert run_stages(st, _quiet(out, {})) == {"s": "done"} and len(calls) == 2
    monkeypatch.setattr(pipeline, "_package_root", lambda: a)  # back: a's "x = 1" is not the recorded "x = 2"
    assert run_stages(st, _quiet(out, {})) == {"s": "done"}
    (b / "recipes" / "r.toml").write_text("x = 1\n")  # b's copy now equals a's: either checkout reuses
    monkeypatch.setattr(pipeline, "_package_root", lambda: b)
    assert run_stages(st, _quiet(out, {})) == {"s": "cached"} and len(calls) == 3
