"""The verdict table: each headline number against the paper's claim, met or not, quick runs marked."""

import pytest

from flexreshape.report.verdict import (
    NRMSE_TOLERANCE,
    format_verdicts,
    is_quick,
    verdict_line,
    verdicts,
)

# A run that reproduces the paper's numbers exactly.
PAPER_RUN = {
    "gamma": 0.989,
    "mu_peak_upper": 0.56,
    "mu_fully_certified": True,
    "settling_ratio": {"-0.5": 40.0, "1.0": 100.0},
    "control_rms_v": {"alpha=-1.00/e0": [0.02, 0.03], "alpha=+1.00/e0": [0.01, 0.01]},
    "coil_max_rms_v": {"alpha=-1.00/e0": [0.06, 0.07]},
    "rms_limit_v": 0.1,
    "fit_nrmse": [98.0, 98.0],
    "gexp_order": 14,
    "controller_order": 6,
    "frf_band_coverage_gexp": {"-1.0": [{"channel": 0, "fraction_in_band": 0.97},
                                        {"channel": 1, "fraction_in_band": 0.96}]},
}


def _one(summary, key):
    (v,) = [v for v in verdicts(summary) if v.key == key]
    return v


def test_the_papers_own_numbers_meet_every_criterion():
    vs = verdicts(PAPER_RUN)
    assert [v.key for v in vs] == ["gamma", "mu_peak_upper", "settling_ratio", "frf_band_coverage_gexp",
                                   "control_rms_v", "coil_max_rms_v", "fit_nrmse", "gexp_order",
                                   "controller_order"]
    assert all(v.met is True for v in vs), [(v.quantity, v.shown) for v in vs if not v.met]
    assert not any(v.quick for v in vs)
    assert verdict_line(vs).startswith("Verdict: 9 of 9 criteria against the paper met")


@pytest.mark.parametrize("key, value", [
    ("gamma", 1.0),
    ("mu_peak_upper", 1.0),
    ("settling_ratio", {"1.0": 99.9, "-0.5": 500.0}),
    ("frf_band_coverage_gexp", {"1.0": [{"channel": 0, "fraction_in_band": 0.99},
                                        {"channel": 1, "fraction_in_band": 0.9499}]}),
    ("control_rms_v", {"alpha=+0.50/e1": [0.01, 0.1]}),
    ("coil_max_rms_v", {"alpha=+0.50/e1": [0.1000001, 0.01]}),
    ("fit_nrmse", [98.0 - NRMSE_TOLERANCE - 0.1, 98.0 - NRMSE_TOLERANCE - 0.1]),
    ("gexp_order", 13),
    ("controller_order", 8),
])
def test_each_criterion_fails_just_past_its_limit(key, value):
    v = _one({**PAPER_RUN, key: value}, key)
    assert v.met is False and v.mark == "NOT MET"
    others = [w for w in verdicts({**PAPER_RUN, key: value}) if w.key != key]
    assert all(w.met for w in others)
    assert v.quantity in verdict_line(verdicts({**PAPER_RUN, key: value}))


def test_settling_ratio_is_read_at_alpha_one_whatever_the_key_spelling():
    for k in ("1", "1.0", "+1.00"):
        v = _one({"settling_ratio": {"-0.5": 1.0, k: 120.0}}, "settling_ratio")
        assert v.value == 120.0 and v.met is True
    assert _one({"settling_ratio": {"-0.5": 500.0}}, "settling_ratio").met is None


def test_an_absent_or_non_numeric_value_is_not_computed_not_failed():
    vs = verdicts({})
    assert all(v.met is None and v.value is None and v.shown == "not computed" for v in vs)
    assert "0 of 9" in verdict_line(vs) and "not computed" in verdict_line(vs)
    bad = _one({"gamma": "<b>x</b>", "fit_nrmse": [98.0, float("nan")]}, "gamma")
    assert bad.met is None and "not a number" in bad.shown
    assert _one({"fit_nrmse": [98.0, float("nan")]}, "fit_nrmse").met is None
    assert _one({"gexp_order": True}, "gexp_order").met is None


def test_mu_note_compares_with_the_papers_056():
    v = _one({"mu_peak_upper": 0.8882}, "mu_peak_upper")
    assert v.met is True and v.paper == "< 0.56"
    assert "1.59 times the paper's 0.56" in v.note and "1.13x" in v.note and "1.79x" in v.note
    below = _one({"mu_peak_upper": 0.5}, "mu_peak_upper")
    assert "0.89 times the paper's 0.56" in below.note and "2.00x" in below.note
    unstable = _one({"mu_peak_upper": 1.25}, "mu_peak_upper")
    assert unstable.met is False and "0.80x the modelled uncertainty can destabilise" in unstable.note
    uncertified = _one({"mu_peak_upper": 0.5, "mu_fully_certified": False}, "mu_peak_upper")
    assert "not certified" in uncertified.note


def test_control_rms_names_the_experiment_that_peaks():
    v = _one(PAPER_RUN, "control_rms_v")
    assert v.value == 0.03 and "alpha=-1.00/e0" in v.shown


@pytest.mark.parametrize("summary, quick", [
    ({}, False),
    ({"settings": {"twin": {"quick": False}, "identify": {"quick": False}}}, False),
    ({"settings": {"twin": {"quick": False}, "identify": {"quick": True}}}, True),
    ({"mode": "quick"}, True),
    ({"mode": "full", "settings": "garbled"}, False),
])
def test_quick_runs_are_recognised_from_mode_or_stage_settings(summary, quick):
    assert is_quick(summary) is quick
    vs = verdicts({**PAPER_RUN, **summary})
    assert all(v.quick is quick for v in vs)
    text = format_verdicts(vs)
    assert (text.count("(quick)") == len(vs)) is quick
    assert ("Quick run" in text) is quick


def test_format_verdicts_is_one_row_per_verdict_and_ends_with_the_verdict_line():
    vs = verdicts({**PAPER_RUN, "gamma": 1.03})
    lines = format_verdicts(vs).splitlines()
    assert lines[0].split() == ["Quantity", "This", "run", "Paper", "Criterion", "Verdict"]
    rows = lines[2:2 + len(vs)]
    assert [r.startswith(v.quantity) for r, v in zip(rows, vs, strict=True)] == [True] * len(vs)
    assert rows[0].rstrip().endswith("NOT MET") and all(r.rstrip().endswith("met") for r in rows[1:])
    assert lines[-1] == verdict_line(vs)
    assert "8 of 9" in lines[-1] and "gamma" in lines[-1]


def test_verdicts_refuses_what_is_not_a_summary():
    with pytest.raises(TypeError, match="summary"):
        verdicts([1, 2])


def test_band_verdict_states_the_certified_limit_and_the_epsilon_floor():
    run = {**PAPER_RUN,
           "frf_band_coverage_gexp": {"1.0": [{"channel": 0, "fraction_in_band": 0.40},
                                              {"channel": 1, "fraction_in_band": 0.60}]},
           "frf_band_epsilon_floor_gexp": {"1.0": [{"floor": 0.2, "max_fraction": [0.62, 0.8, 0.97]},
                                                   {"floor": 0.15, "max_fraction": [0.71, 0.96]}]}}
    v = _one(run, "frf_band_coverage_gexp")
    assert v.met is False and v.value == 0.40
    assert "no member of the set explains more than 62%" in v.note
    assert "unreachable" in v.note and "epsilon > 0.2" in v.note
    # an outer fraction at or above the requirement claims nothing unreachable
    run["frf_band_epsilon_floor_gexp"] = {"1.0": [{"floor": 0.0, "max_fraction": [0.97]},
                                                  {"floor": 0.0, "max_fraction": [0.99]}]}
    note = _one(run, "frf_band_coverage_gexp").note
    assert "unreachable" not in note and "more than 97%" in note and "needs epsilon" not in note
