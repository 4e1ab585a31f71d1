"""``brooks report``'s builder (brooks.launch.report.build_report) from given metrics, and that
every claim names a shipped scenario and a check that parses."""

from __future__ import annotations

from pathlib import Path

from brooks.launch.claims import CLAIMS, SCENARIOS, Claim
from brooks.launch.report import build_report, fmt, judge
from brooks.launch.scenario import load_scenario, parse_checks

ROOT = Path(__file__).resolve().parents[2]
TWO = (
    Claim("5.1, Fig. 12a", "turns left", "head_on", "avoid_first_state", "== TURN_LEFT"),
    Claim("5.1, Fig. 12a", "to 135 deg", "head_on", "avoid_first_turn_deg", ">= 130", "yields"),
    Claim("5.4", "maps", "mapping", "map_line_coverage", ">= 0.5"),
)


def test_the_table_sets_each_claim_beside_the_measured_figure():
    metrics = {
        "head_on": {
            "avoid_first_state": "TURN_LEFT",
            "avoid_first_turn_deg": 90.224,
            "checks": [{"metric": "x", "want": ">= 1 and < 2", "actual": 1.5, "ok": True}],
        },
        "mapping": None,  # the run gave no metrics.json
    }
    text = build_report(metrics, {"head_on": "experiments/head_on.png"}, {"head_on": "d"}, TWO)
    rows = [line for line in text.splitlines() if line.startswith("| ") and "`" in line]
    assert len([r for r in rows if r.split("|")[1].strip().isdigit()]) == 3
    assert "| TURN_LEFT | yes |  |" in text
    assert "| 90.224 | no | yields |" in text  # differs, and says why
    assert "| not run | not run |" in text
    assert "1 of 3 claims agree." in text
    assert "![head_on](experiments/head_on.png)" in text
    assert "| `x` | `>= 1 and < 2` | 1.5 | yes |" in text
    assert build_report(metrics, {}, {}, TWO) == build_report(metrics, {}, {}, TWO)


def test_an_unexplained_difference_is_flagged():
    claim = Claim("5.2", "goes round", "oct", "centre_orbit_deg", ">= 360")
    assert judge(claim, {"centre_orbit_deg": 100.0})[1:] == ("no", judge(claim, {})[2])
    assert "regression" in judge(claim, {"centre_orbit_deg": 100.0})[2]
    assert judge(claim, {})[0] == "absent"  # a metric the run did not give
    assert fmt(0.0012345) == "0.00123" and fmt(458.356) == "458.356" and fmt(1.0) == "1"


def test_every_claim_names_a_shipped_scenario_and_a_valid_check():
    assert set(SCENARIOS) == {c.scenario for c in CLAIMS}
    for name in SCENARIOS:
        assert load_scenario(ROOT / "scenarios" / f"{name}.toml").options.mode == "lockstep"
    for c in CLAIMS:
        assert parse_checks(c.check)


def test_the_tuned_scenarios_run_follow_tuned():
    from brooks.services.behaviours.follow import TUNED

    for name in ("follow_octagon_cone_tuned", "mapping_octagon"):
        sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        assert sc.options.params["follow"] == {k: str(v) for k, v in TUNED.items()}
    base = load_scenario(ROOT / "scenarios" / "follow_octagon_cone.toml")
    assert "follow" not in (base.options.params or {})  # the report's follow, as the baseline
