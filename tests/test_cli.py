"""The command line on a user's own recordings (not the twin): identify, then report; its errors
(one line naming the file, no traceback, non-zero exit) and its cache (options and files are
inputs of the stage records)."""

import json

import numpy as np
import pytest

from flexreshape import pipeline, stages
from flexreshape.cli import main
from flexreshape.ident import ModalPlant, Recording, paper_schedule, save_recording
from flexreshape.pipeline import Stage, read_record, run_one

FS = 2000.0


@pytest.fixture(autouse=True)
def _pinned_code_digest(monkeypatch):
    # other engineers editing the shared checkout must not invalidate records mid-test
    monkeypatch.setattr(pipeline, "code_digest", lambda: "pinned")
    monkeypatch.setattr(pipeline, "function_digest", lambda f: "pinned")


@pytest.fixture(scope="module")
def recording_files(tmp_path_factory):
    plant = ModalPlant(f_hz=[10.2, 35.0, 45.0, 63.0], zeta=[0.02, 0.01, 0.008, 0.006],
                       gains=np.array([[4e-5, 3e-5], [2e-6, -1e-6], [-3e-6, 2e-6], [1e-6, -1.5e-6]]),
                       fs_hz=FS)
    sched = paper_schedule(0.05, length_scale=1 / 32, n_pause=2**14, rng=0)
    rng = np.random.default_rng(1)
    root = tmp_path_factory.mktemp("rig")
    paths = []
    for i, u in enumerate(sched.u):
        y = plant.simulate(u) + 1e-8 * rng.standard_normal(u.shape[0])
        paths.append(save_recording(root / f"exp{i + 1}.npz", Recording(u, y[:, None], FS)))
    return plant, paths


@pytest.fixture(scope="module")
def identified(recording_files, tmp_path_factory):
    """A run directory after a real `identify` on the recordings (order 8)."""
    _, paths = recording_files
    out = tmp_path_factory.mktemp("ident") / "run"
    mp = pytest.MonkeyPatch()
    mp.setattr(pipeline, "code_digest", lambda: "pinned")
    mp.setattr(pipeline, "function_digest", lambda f: "pinned")
    try:
        assert main(["identify", *map(str, paths), "--out", str(out), "--order", "8"]) == 0
    finally:
        mp.undo()
    return out


def _one_error_line(capsys, *needles):
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def test_identify_on_user_recordings_writes_gexp_and_a_summary(recording_files, identified):
    plant, paths = recording_files
    out = identified
    assert (out / "models" / "G_exp.npz").exists() and (out / "report.html").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stages"] == {"identify": "done"} and summary["gexp_order"] == 8
    assert summary["missing"] == []
    from flexreshape.uncertain import load_uncertain

    G = load_uncertain(out / "models" / "G_yu.npz").nominal()
    f_model = np.sort(np.abs(np.linalg.eigvals(G.A)))[::2] / (2 * np.pi)
    np.testing.assert_allclose(f_model, plant.f_hz, rtol=5e-3)  # the known plant's modes
    # the record holds the recordings' hashes and the options
    rec, _ = read_record(out, "identify")
    assert {str(p.resolve()) for p in paths} <= set(rec["inputs"])
    assert rec["config"]["fs_hz"] is None and rec["config"]["gexp_order"] == 8
    assert {"models/G_exp.npz", "models/G_yu.npz", "models/W_n.npz", "models/sensor_bias.json"} <= set(rec["outputs"])


def test_unchanged_inputs_are_reused_and_report_rebuilds_the_same_summary(recording_files, identified, tmp_path):
    import shutil

    _, paths = recording_files
    out = shutil.copytree(identified, tmp_path / "run")
    assert main(["identify", *map(str, paths), "--out", str(out), "--order", "8"]) == 0
    assert json.loads((out / "summary.json").read_text())["stages"]["identify"] == "cached"
    assert main(["report", "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["gexp_order"] == 8


def test_design_reads_every_identified_model_and_a_changed_one_is_refused(identified, tmp_path, capsys):
    """design's inputs are G_exp, G_yu, W_n and the sensor bias (issue 17: it did not see a changed
    sensor_bias.json or G_yu.npz); a file altered after identification is refused, not used."""
    import shutil

    out = shutil.copytree(identified, tmp_path / "run")

    def probe(ctx):
        G_exp, G_yu, ref, weights = stages._design_inputs(ctx)
        return {"summary": {"probe_states": int(G_yu.nstates)}}

    run_one(out, Stage("probe", probe, ("identify",), None, "design inputs"), pipeline.default_config(),
            log=lambda m: None)
    rec, _ = read_record(out, "probe")
    # the identified models, and the packaged structure file the reference model's targets come
    # from (named by its place in the package, so another checkout checks its own copy)
    assert set(rec["inputs"]) == {"models/G_exp.npz", "models/G_yu.npz", "models/W_n.npz",
                                  "models/sensor_bias.json", "package:structures/esa_plate.toml"}
    for name in ("sensor_bias.json", "G_yu.npz"):
        d = shutil.copytree(out, tmp_path / name)
        p = d / "models" / name
        p.write_bytes(p.read_bytes()[:-8] + b"\x00" * 8)
        rep = pipeline.report(d)
        assert rep["stages"] == {"identify": "stale", "probe": "stale"}
        assert f"output models/{name} was altered" in rep["stage_reasons"]["identify"]
        assert "probe_states" not in rep and "gexp_order" not in rep
        capsys.readouterr()
        assert main(["design", "--out", str(d)]) == 1
        _one_error_line(capsys, "G_exp.npz is not verified", "identify is stale", name)


def _stub_identification(monkeypatch, calls):
    def stub(ctx, recs):  # reads what the real identification reads: the order and the seed
        calls.append(recs[0].fs_hz)
        ctx.config.get("gexp_order", 14), ctx.config["seed"]
        ctx.path("models", "G_exp.npz").write_bytes(b"model at %g Hz" % recs[0].fs_hz)
        return {"summary": {"ident_fs_hz": recs[0].fs_hz}}

    monkeypatch.setattr(stages, "identify_recordings", stub)


def _no_rate_recordings(tmp_path, n=2):
    paths = []
    rng = np.random.default_rng(0)
    for i in range(n):
        p = tmp_path / f"norate{i}.npz"
        np.savez(p, u=rng.standard_normal((4000, 2)) * 0.05, y=rng.standard_normal(4000) * 1e-6)
        paths.append(str(p))
    return paths


def test_changed_options_and_files_rerun_identify(tmp_path, monkeypatch):
    """`identify --fs-hz 500` after `--fs-hz 2000` identifies again (issue 17: it reused the
    2000 Hz model), as do a changed recording and another list of recordings."""
    calls = []
    _stub_identification(monkeypatch, calls)
    paths = _no_rate_recordings(tmp_path)
    out = str(tmp_path / "run")
    status = lambda: json.loads((tmp_path / "run" / "summary.json").read_text())  # noqa: E731
    assert main(["identify", *paths, "--fs-hz", "2000", "--out", out]) == 0
    assert main(["identify", *paths, "--fs-hz", "2000", "--out", out]) == 0
    assert status()["stages"]["identify"] == "cached" and calls == [2000.0]
    assert main(["identify", *paths, "--fs-hz", "500", "--out", out]) == 0
    assert status()["stages"]["identify"] == "done" and status()["ident_fs_hz"] == 500.0
    assert main(["identify", *paths, "--fs-hz", "500", "--order", "10", "--out", out]) == 0
    assert status()["stages"]["identify"] == "done"
    assert main(["identify", *paths[:1], "--fs-hz", "500", "--order", "10", "--out", out]) == 0
    assert status()["stages"]["identify"] == "done"
    np.savez(paths[0], u=np.ones((4000, 2)) * 0.01, y=np.ones(4000) * 1e-6)
    assert main(["identify", *paths[:1], "--fs-hz", "500", "--order", "10", "--out", out]) == 0
    assert status()["stages"]["identify"] == "done" and len(calls) == 5


def test_errors_are_one_line_naming_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 this is not a zip archive")
    cases = [
        (["identify", str(tmp_path / "nope.npz"), "--out", str(tmp_path / "r")], ("nope.npz", "does not exist")),
        (["identify", str(bad), "--out", str(tmp_path / "r")], ("bad.npz",)),
        (["design", "--out", str(tmp_path / "r2")], ("G_exp.npz is missing", "flexreshape identify")),
        (["report", "--out", str(tmp_path / "empty")], ("holds no stage results",)),
    ]
    for argv, needles in cases:
        capsys.readouterr()
        assert main(argv) == 1, argv
        _one_error_line(capsys, f"flexreshape {argv[0]}:", *needles)
    assert not (tmp_path / "r" / ".stages").exists()  # a refused recording touches nothing
    # --out that is a file
    f = tmp_path / "afile"
    f.write_text("x")
    capsys.readouterr()
    assert main(["analyze", "--out", str(f)]) == 1
    _one_error_line(capsys, str(f))


def test_a_damaged_manifest_is_refused_by_report_and_rebuilt_by_a_run(tmp_path, monkeypatch, capsys):
    calls = []
    _stub_identification(monkeypatch, calls)
    paths = _no_rate_recordings(tmp_path, 1)
    out = tmp_path / "run"
    assert main(["identify", *paths, "--fs-hz", "2000", "--out", str(out)]) == 0
    m = out / ".stages" / "_manifest.json"
    m.write_text(m.read_text()[:30])
    capsys.readouterr()
    assert main(["report", "--out", str(out)]) == 1
    _one_error_line(capsys, "_manifest.json is damaged", "settings are unknown")
    assert main(["identify", *paths, "--fs-hz", "2000", "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["stages"] == {"identify": "cached"}
    assert main(["report", "--out", str(out)]) == 0


def test_a_failed_stage_is_one_line_and_exit_1_and_debug_shows_the_traceback(tmp_path, monkeypatch, capsys):
    def broken(ctx, recs):
        raise ValueError("identification: the fit diverged")

    monkeypatch.setattr(stages, "identify_recordings", broken)
    paths = _no_rate_recordings(tmp_path, 1)
    out = tmp_path / "run"
    capsys.readouterr()
    assert main(["identify", *paths, "--fs-hz", "2000", "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert "Traceback" not in captured.out + captured.err
    line = _one_error_line_from(captured.err)
    assert "stage identify failed: identification: the fit diverged" in line and "identify.json" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stages"] == {"identify": "failed"} and summary["missing"] == ["identify"]
    assert main(["identify", *paths, "--fs-hz", "2000", "--out", str(out), "--debug"]) == 1
    assert "Traceback" in capsys.readouterr().out


def _one_error_line_from(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_ctrl_c_exits_130_with_one_line(tmp_path, monkeypatch, capsys):
    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(stages, "reproduce", interrupted)
    assert main(["reproduce", "--out", str(tmp_path / "run")]) == 130
    _one_error_line(capsys, "interrupted (Ctrl-C)")


def test_recordings_kept_inside_the_run_directory_are_inputs_like_any_other(tmp_path, monkeypatch):
    calls = []
    _stub_identification(monkeypatch, calls)
    out = tmp_path / "run"
    out.mkdir()
    paths = _no_rate_recordings(out, 1)
    assert main(["identify", *paths, "--fs-hz", "2000", "--out", str(out)]) == 0
    rec, _ = read_record(out, "identify")
    assert "norate0.npz" in rec["inputs"]  # relative: the directory may move
    assert main(["identify", *paths, "--fs-hz", "2000", "--out", str(out)]) == 0 and len(calls) == 1
    np.savez(paths[0], u=np.ones((4000, 2)) * 0.01, y=np.ones(4000) * 1e-6)
    assert main(["identify", *paths, "--fs-hz", "2000", "--out", str(out)]) == 0 and len(calls) == 2


# ---------------------------------------------------------------- what a run prints


@pytest.fixture()
def fake_cycle(monkeypatch):
    import run_dir_fake

    monkeypatch.setattr(stages, "default_stages", run_dir_fake.fake_stages)


def test_version_is_the_package_version(capsys):
    from flexreshape import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"flexreshape {__version__}"


def test_a_run_shows_progress_and_ends_with_the_verdict(tmp_path, capsys, fake_cycle):
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert "quick run (--quick)" in lines[0] and "not all comparable with the paper's" in lines[0]
    # percentage and time left of the counted steps (here a log line: stdout is not a terminal)
    assert any("gen: chunks: 100% (3/3)" in ln and "left" in ln for ln in lines), out
    assert "Quantity" in out and "Criterion" in out  # the verdict table
    assert lines[-1].startswith("Verdict: ") and "Quick run: the notes say which numbers are not comparable" in lines[-1]
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["mode"] == "quick"


def test_quiet_prints_only_the_verdict_and_verbose_the_debug_log(tmp_path, capsys, fake_cycle):
    assert main(["reproduce", "--quiet", "--out", str(tmp_path / "a")]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip().splitlines() == [captured.out.strip()] and captured.out.startswith("Verdict: ")
    assert captured.err == ""
    assert main(["reproduce", "--verbose", "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "inputs and outputs verified, reused" in out and "verified against" in out  # a debug line
    assert main(["reproduce", "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "inputs and outputs verified, reused" in out and "verified against" not in out


def test_identify_help_documents_the_recording_format(capsys):
    with pytest.raises(SystemExit):
        main(["identify", "--help"])
    out = capsys.readouterr().out
    for needle in ("u1, u2, ..., un", "fs, Fs, FS or fs_hz", "'time [s]'", "semicolon", "decimal point",
                   "twin's chunked recording"):
        assert needle in out, needle


def _figure_stage(ctx):
    """A stage that draws one small figure in the run's formats (as the real stages do)."""
    from matplotlib.figure import Figure

    from flexreshape.figure_files import as_strings, figure_style, save_figure

    with figure_style():
        fig = Figure(figsize=(4, 3))
        ax = fig.subplots()
        ax.plot([0.0, 1.0], [0.0, float(ctx.config["seed"]) + 1.0], label="line")
        ax.set_xlabel("time (s)")
        ax.legend()
        files = save_figure(fig, ctx.path("figures", "fig3_tiny.png"), stages.figure_formats_of(ctx))
    return {"summary": {"tiny": 1.0}, "artifacts": as_strings(files)}


@pytest.fixture()
def figure_cycle(monkeypatch):
    monkeypatch.setattr(stages, "default_stages", lambda: [Stage("gen", _figure_stage, (), None, "one figure")])


def _report_figure_links(out):
    import re

    text = (out / "report.html").read_text()
    srcs = re.findall(r'<img src="(figures/[^"]+)"', text)
    hrefs = re.findall(r'<a href="(figures/[^"]+)"', text)
    return text, srcs, hrefs


@pytest.mark.parametrize("fmt, written, shown", [
    ("svg", {"svg"}, "svg"),
    ("png,pdf", {"png", "pdf"}, "png"),
    ("pdf", {"pdf", "png"}, "png"),  # PDF only: a PNG for the report beside it
    ("SVG, pdf", {"svg", "pdf"}, "svg"),
])
def test_format_writes_each_figure_in_the_formats_and_the_report_names_real_files(
        tmp_path, figure_cycle, fmt, written, shown):
    from test_figure_files import CHECK

    out = tmp_path / "run"
    assert main(["reproduce", "--quiet", "--format", fmt, "--out", str(out)]) == 0
    files = {p.suffix[1:]: p for p in (out / "figures").iterdir()}
    assert set(files) == written
    for kind, p in files.items():
        CHECK[kind](p)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outputs"]["gen"] == sorted(f"figures/fig3_tiny.{k}" for k in written)
    assert summary["settings"]["gen"]["figure_formats"] == [k.strip().lower() for k in fmt.split(",")]
    text, srcs, hrefs = _report_figure_links(out)
    assert srcs == [f"figures/fig3_tiny.{shown}"]
    # every figure file is linked from the report, and every link names a file that exists
    assert {h for h in hrefs} == {f"figures/fig3_tiny.{k}" for k in written}
    assert all((out / h).is_file() for h in hrefs + srcs)
    assert ("wrote a PNG of each beside it" in text) == (fmt == "pdf")


def test_another_format_reruns_the_figure_stage_and_removes_the_old_files(tmp_path, figure_cycle, capsys):
    out = tmp_path / "run"
    assert main(["reproduce", "--format", "png,pdf", "--out", str(out)]) == 0
    assert main(["reproduce", "--format", "png,pdf", "--out", str(out)]) == 0
    assert "inputs and outputs verified, reused" in capsys.readouterr().out
    assert main(["reproduce", "--format", "svg", "--out", str(out)]) == 0
    log = capsys.readouterr().out
    assert "figure_formats" in log and "runs:" in log
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["fig3_tiny.svg"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stages"]["gen"] == "done" and summary["outputs"]["gen"] == ["figures/fig3_tiny.svg"]
    # no option: the default, PNG, which is again another setting
    assert main(["reproduce", "--out", str(out)]) == 0
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["fig3_tiny.png"]


@pytest.mark.parametrize("bad", ["jpg", "", "png,", "png;pdf"])
@pytest.mark.parametrize("command", ["reproduce", "design", "analyze", "simulate"])
def test_a_bad_format_is_one_error_naming_the_option_and_the_accepted_values(tmp_path, capsys, command, bad):
    out = tmp_path / "run"
    assert main([command, "--format", bad, "--out", str(out)]) == 1
    _one_error_line(capsys, "--format", "accepted: png, svg, pdf")
    assert not out.exists()  # refused before the run directory is touched


def test_identify_refuses_a_bad_format_before_it_touches_the_run_directory(tmp_path, capsys):
    paths = _no_rate_recordings(tmp_path, n=1)
    out = tmp_path / "run"
    assert main(["identify", *paths, "--fs-hz", "2000", "--format", "gif", "--out", str(out)]) == 1
    _one_error_line(capsys, "--format 'gif'", "accepted: png, svg, pdf")
    assert not out.exists()


@pytest.mark.parametrize("command", ["reproduce", "identify", "design", "analyze", "simulate"])
def test_every_figure_writing_command_documents_format_and_its_rerun(capsys, command):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--format FMT" in out and "png (default), svg or pdf" in out and "reruns them" in out
