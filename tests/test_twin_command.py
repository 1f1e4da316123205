"""`flexreshape twin` writes the paper's identification experiments as recording files that
`flexreshape identify` and `load_recording` read as they are, with the samples the identify
stage of `reproduce` uses."""

import numpy as np
import pytest

from flexreshape import pipeline, stages
from flexreshape.cli import main
from flexreshape.ident import Recording, load_recording


@pytest.fixture(autouse=True)
def _pinned_code_digest(monkeypatch):
    monkeypatch.setattr(pipeline, "code_digest", lambda: "pinned")
    monkeypatch.setattr(pipeline, "function_digest", lambda f: "pinned")


@pytest.fixture(scope="module")
def twin_files(tmp_path_factory):
    out = tmp_path_factory.mktemp("twin") / "recs"
    assert main(["twin", "--quick", "--seed", "3", "--out", str(out)]) == 0
    return out


def test_twin_writes_three_recordings_in_the_documented_format(twin_files):
    files = sorted(twin_files.glob("*.npz"))
    assert [f.name for f in files] == [f"identification_{k}.npz" for k in (1, 2, 3)]
    with np.load(files[0]) as z:
        assert sorted(z.files) == ["fs_hz", "meta", "u", "y"]
    for k, f in enumerate(files, 1):
        r = load_recording(f)
        assert type(r) is Recording and r.fs_hz == 2000.0 and r.u.shape[1] == 2 and r.y.shape[1] == 1
        # the file says what it is: which experiment, and that its records are the short ones
        assert r.meta == {"experiment": k, "kind": "identification", "seed": 3, "structure": r.meta["structure"],
                          "quick": True}
        assert np.all(np.isfinite(r.y)) and np.ptp(r.y) > 0


def test_twin_files_hold_the_samples_the_identify_stage_uses(twin_files, tmp_path):
    ctx = pipeline.Context(tmp_path / "run", pipeline.default_config(quick=True, seed=3), log=lambda m: None)
    _, recs = stages.twin_identification_recordings(ctx, length_scale=stages.SHORT_RECORDS)
    for k, rec in enumerate(recs, 1):
        f = load_recording(twin_files / f"identification_{k}.npz")
        np.testing.assert_array_equal(f.u, rec.u)
        np.testing.assert_array_equal(f.y, rec.y)
        # and the chunked directory the stage wrote reads as the same recording
        d = load_recording(tmp_path / "run" / "recordings" / f"identification_{k}")
        np.testing.assert_array_equal(d.y, f.y)


def test_identify_reads_the_twin_files_and_directories_as_they_are(twin_files, tmp_path, monkeypatch):
    seen = []

    def stub(ctx, recs):
        seen.append([(r.source, r.u.shape, r.y.shape, r.fs_hz) for r in recs])
        ctx.path("models", "G_exp.npz").write_bytes(b"stub")
        return {"summary": {"identification_samples": [r.n_samples for r in recs]}}

    monkeypatch.setattr(stages, "identify_recordings", stub)
    files = sorted(map(str, twin_files.glob("*.npz")))
    assert main(["identify", *files, "--out", str(tmp_path / "run")]) == 0
    assert [s[0] for s in seen[0]] == files and all(s[2][1] == 1 and s[3] == 2000.0 for s in seen[0])
    # a twin's chunked recording directory is a recording too
    ctx = pipeline.Context(tmp_path / "tw", pipeline.default_config(quick=True, seed=3), log=lambda m: None)
    stages.twin_identification_recordings(ctx, length_scale=stages.SHORT_RECORDS)
    dirs = sorted(str(p) for p in (tmp_path / "tw" / "recordings").iterdir())
    assert main(["identify", *dirs, "--out", str(tmp_path / "run2")]) == 0
    assert [s[1:] for s in seen[1]] == [s[1:] for s in seen[0]]


def test_twin_refuses_an_out_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    assert main(["twin", "--quick", "--out", str(f)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a file, not a directory" in err[0]


def test_an_interrupted_twin_names_the_experiments_it_kept(tmp_path, monkeypatch, capsys):
    real = stages.twin_identification_recordings

    def interrupted(ctx, **kw):
        keep = kw["keep"]

        def once(rec):
            keep(rec)
            raise KeyboardInterrupt

        return real(ctx, **{**kw, "keep": once})

    monkeypatch.setattr(stages, "twin_identification_recordings", interrupted)
    assert main(["twin", "--quick", "--out", str(tmp_path / "recs")]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "interrupted (Ctrl-C); kept" in err[0] and "identification_1.npz" in err[0]
    assert [p.name for p in (tmp_path / "recs").iterdir()] == ["identification_1.npz"]


def test_a_warning_is_one_line_of_the_log(tmp_path, monkeypatch, capsys):
    """An interrupted twin recording directory is identified with a warning, one log line."""
    def stub(ctx, recs):
        ctx.path("models", "G_exp.npz").write_bytes(b"stub")
        return {"summary": {}}

    monkeypatch.setattr(stages, "identify_recordings", stub)
    ctx = pipeline.Context(tmp_path / "tw", pipeline.default_config(quick=True, seed=3), log=lambda m: None)
    stages.twin_identification_recordings(ctx, length_scale=stages.SHORT_RECORDS)
    d = tmp_path / "tw" / "recordings" / "identification_1"
    (d / "complete.json").unlink()
    capsys.readouterr()
    assert main(["identify", str(d), "--out", str(tmp_path / "run")]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    warned = [ln for ln in captured.out.splitlines() if ln.startswith("warning: ")]
    assert warned and all("the recording was interrupted" in ln for ln in warned)
