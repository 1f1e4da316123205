"""Design recipes: the ESA plate's gives the design stage's settings, bad files are refused with
the file and the key named, and the recipe's content is part of the design stage's record."""

import inspect
import re
import tomllib

import numpy as np
import pytest

from flexreshape.cli import main
from flexreshape.design import DecayFloor, design_controller
from flexreshape.design.recipe import ESA_PLATE, SCHEMA, RecipeError, load_recipe

# the literal settings of the design stage before the recipe existed (stages.py, commit 60f944c)
STABILITY = (-0.875, -0.75, -0.625, -0.375, -0.25, -0.125, 0.125, 0.25, 0.375, 0.625, 0.75, 0.875)
BEFORE_FULL = dict(n_samples=0, starts=1, max_iter=900, step_iter=60, lower_bound="nominal",
                   lower_bound_runs=1, stability_alphas=STABILITY, stability_weight=1.0, minimal=True,
                   warm_start=True, robust_alphas=(-1.0, -0.5, 0.0, 0.5, 1.0), robust_blocks="auto",
                   robust_level=0.8, robust_rounds=3, robust_iter=150, robust_max=10,
                   robust_accept=0.95, robust_extra=2, robust_method="channels")
# the quick run: the full run's modal start with four stability alphas, 300 iterations, no
# full-order levels and no robust phase (docs/getting-started.md, "Quick mode")
QUICK_CUTS = dict(stability_alphas=(-0.75, -0.25, 0.25, 0.75), max_iter=300, lower_bound="none",
                  robust_alphas=(), poles=None)
# added since: the settling requirement of Fig. 19 as a decay floor on every alpha of the design
POLES = DecayFloor(tuple(np.linspace(-1.0, 1.0, 17)), 0.85, (5.0, 25.0), 0.0)


def _effective(opts):
    """design_controller's keywords with its defaults filled in and the effort weight resolved."""
    defaults = {k: p.default for k, p in inspect.signature(design_controller).parameters.items()
                if p.default is not inspect.Parameter.empty and p.kind is p.KEYWORD_ONLY}
    eff = {**defaults, "minimal": False, "warm_start": False, **opts}
    if eff["stability_effort_weight"] is None:
        eff["stability_effort_weight"] = eff["stability_weight"]
    if not eff["stability_alphas"]:
        # without stability plants their weights enter nothing
        eff.update(stability_alphas=(), stability_weight=None, stability_effort_weight=None)
    if not eff["robust_alphas"]:
        eff = {k: v for k, v in eff.items() if not k.startswith("robust_")}
    if eff["initial"] is not None or not eff["continuation"]:
        eff.update(continuation=None, step_iter=None, growth=None)  # the continuation does not run
    return {k: tuple(v) if isinstance(v, list) else v for k, v in eff.items()}


@pytest.mark.parametrize("quick", [False, True])
def test_esa_plate_recipe_gives_the_settings_of_the_design_stage_before_it(quick):
    r = load_recipe()
    opts = r.design_options(quick)
    initial, damping, fallback = r.start(quick)
    assert fallback is True
    # the stage built modal_initial(ref, 6, ny, nu, damping=0.3, rng=seed)
    assert (initial, damping, opts["order"]) == ("modal", 0.3, 6)
    before = {**BEFORE_FULL, "initial": "modal", "poles": POLES, **(QUICK_CUTS if quick else {})}
    opts = {**opts, "initial": "modal"}
    assert _effective(opts) == _effective(before)


def test_default_recipe_is_the_esa_plate_file_shipped_with_the_package():
    assert load_recipe().path == ESA_PLATE and ESA_PLATE.name == "esa_plate.toml"
    assert load_recipe(ESA_PLATE).settings == load_recipe().settings


def test_every_setting_of_the_esa_plate_recipe_has_a_comment_above_it():
    lines = ESA_PLATE.read_text().splitlines()
    table = None
    seen = {}
    for i, line in enumerate(lines):
        m = re.match(r"\[([a-z.]+)\]", line)
        if m:
            table = m.group(1)
            continue
        m = re.match(r"([a-z_]+) = ", line)
        if m and not table.startswith("quick"):
            assert lines[i - 1].startswith("# "), f"[{table}] {m.group(1)} has no comment"
            seen.setdefault(table, []).append(m.group(1))
    assert {t: sorted(k) for t, k in seen.items()} == {t: sorted(s) for t, s in SCHEMA.items()}


def test_quick_tables_override_single_keys():
    r = load_recipe()
    assert r.values(True)["tuning"]["max_iter"] == 300 and r.values(False)["tuning"]["max_iter"] == 900
    assert r.values(True)["tuning"]["starts"] == r.values(False)["tuning"]["starts"] == 1


def _write(tmp_path, edit):
    text = edit(ESA_PLATE.read_text())
    p = tmp_path / "mine.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(("edit", "message"), [
    (lambda t: t.replace("max_iter = 900", "max_iterations = 900"),
     r"unknown key 'max_iterations' in \[tuning\]"),
    (lambda t: t.replace("max_iter = 900", "max_iter = 900.5"), r"\[tuning\] max_iter must be an integer"),
    (lambda t: t.replace("minimal = true", 'minimal = "yes"'), r"\[tuning\] minimal must be true or false"),
    (lambda t: t.replace("level = 0.8", "level = 1.5"), r"\[robust\] level must be a value in \(0, 1\]"),
    (lambda t: t.replace("alphas = [-1.0, -0.5, 0.0, 0.5, 1.0]\n# Random", "alphas = [-2.0]\n# Random"),
     r"\[problem\] alphas must be a list of alphas in \[-1, 1\], got \[-2.0\]"),
    (lambda t: t.replace('initial = "modal"', 'initial = "random"'),
     r"\[start\] initial must be one of 'modal', 'zero'"),
    (lambda t: t.replace("max_iter = 300", "max_iter = 0"), r"\[quick.tuning\] max_iter must be a value"),
    (lambda t: t.replace("extra = 2\n", ""), r"\[robust\] lacks extra"),
    (lambda t: t.replace('method = "channels"', 'method = "dk"'),
     r"\[robust\] method must be one of 'channels', 'worst_case'"),
    (lambda t: t + "\n[quick.tunning]\nmax_iter = 3\n", r"unknown table \[quick.tunning\]"),
    (lambda t: t + "\n[solver]\nx = 1\n", r"unknown table \[solver\]"),
    (lambda t: t.replace("order = 6", "order = "), "not valid TOML"),
    (lambda t: t.replace("fraction = 0.85", "fraction = 0"), r"\[poles\] fraction must be a value"),
    (lambda t: t.replace("band_hz = [5.0, 25.0]", "band_hz = [25.0, 5.0]"),
     r"\[poles\] band_hz must be a list \[lo, hi\]"),
    (lambda t: t.replace("min_damping = 0.0", "min_damping = 1.0"), r"\[poles\] min_damping must be a value"),
])
def test_a_bad_recipe_is_refused_naming_the_file_and_the_key(tmp_path, edit, message):
    p = _write(tmp_path, edit)
    with pytest.raises(RecipeError, match=message) as info:
        load_recipe(p)
    assert str(p) in str(info.value)
    assert isinstance(info.value, ValueError)


def test_a_user_recipe_changes_one_setting(tmp_path):
    p = _write(tmp_path, lambda t: t.replace("max_iter = 900", "max_iter = 500"))
    r = load_recipe(p)
    assert r.design_options()["max_iter"] == 500
    assert r.design_options(True)["max_iter"] == 300
    none = load_recipe(_write(tmp_path, lambda t: t.replace("accept = 0.95", "accept = 0")))
    assert none.design_options()["robust_accept"] is None
    names = load_recipe(_write(tmp_path, lambda t: t.replace('blocks = "auto"', 'blocks = ["im1"]')))
    assert names.design_options()["robust_blocks"] == ("im1",)
    assert load_recipe().design_options()["robust_method"] == "channels"
    wc = load_recipe(_write(tmp_path, lambda t: t.replace('method = "channels"', 'method = "worst_case"')))
    assert wc.design_options()["robust_method"] == "worst_case"
    off = load_recipe(_write(tmp_path, lambda t: t.replace("alphas = [-1.0, -0.875, -0.75, -0.625, -0.5, -0.375,"
                                                           " -0.25, -0.125, 0.0, 0.125, 0.25, 0.375, 0.5,\n"
                                                           "          0.625, 0.75, 0.875, 1.0]", "alphas = []")))
    assert "poles" not in off.design_options()


def test_a_changed_recipe_reruns_the_stage_that_reads_it(tmp_path):
    from flexreshape.pipeline import Stage, default_config, run_one
    from flexreshape.stages import design_recipe

    def probe(ctx):
        return {"summary": {"probe_max_iter": design_recipe(ctx).design_options()["max_iter"]},
                "artifacts": []}

    stage = Stage("recipe_probe", probe, (), 18, "reads the design recipe")
    recipe = _write(tmp_path, lambda t: t)
    cfg = {**default_config(), "design_recipe": str(recipe)}
    out = tmp_path / "run"
    log = []
    assert run_one(out, stage, cfg, log=log.append)["stages"]["recipe_probe"] == "done"
    assert run_one(out, stage, cfg, log=log.append)["stages"]["recipe_probe"] == "cached"
    recipe.write_text(recipe.read_text().replace("max_iter = 900", "max_iter = 901"))
    s = run_one(out, stage, cfg, log=log.append)
    assert s["stages"]["recipe_probe"] == "done"
    rec = tomllib.loads(recipe.read_text())
    assert rec["tuning"]["max_iter"] == 901
    # without the setting the ESA plate's recipe is read: another input, so the stage reruns
    assert run_one(out, stage, default_config(), log=log.append)["stages"]["recipe_probe"] == "done"
    assert run_one(out, stage, default_config(), log=log.append)["stages"]["recipe_probe"] == "cached"


@pytest.mark.parametrize("command", ["design", "reproduce"])
def test_cli_refuses_a_bad_recipe_before_touching_the_run_directory(tmp_path, capsys, command):
    p = _write(tmp_path, lambda t: t.replace("rounds = 3", "rounds = -1"))
    out = tmp_path / "run"
    assert main([command, "--recipe", str(p), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(p) in err[0] and "[robust] rounds" in err[0]
    assert not out.exists()
    assert main([command, "--recipe", str(tmp_path / "none.toml"), "--out", str(out)]) == 1
    assert "none.toml does not exist" in capsys.readouterr().err
