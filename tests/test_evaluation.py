"""The detector's and supervisor's evaluation suite, through ``sommer-twin evaluate --json``:
every row passes at 1 kHz, with 1 % measurement noise and at a 250 Hz exchange."""
import json

import pytest

from sommer_twin.cli import main

ROWS = {
    "detection": ["det_s3_1bw", "det_s3_1fw", "det_s4_zone_a", "det_s4_zone_b", "det_s5", "det_s6_c60", "det_s6_c100"],
    "false_alarm": ["fa_s3_slow_below_1bw", "fa_s5_fast_ramp", "fa_s5_escape", "fa_s5_80rad_s"],
    "control": ["ctl_s5_130", "ctl_s3_60", "ctl_s3_80", "ctl_s3_70", "ctl_s6_c100_140", "ctl_s6_c100_160",
                "ctl_s6_c60_140", "ctl_s4_motor_230", "rec_s5_captured_130"],
}


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluate") / "evaluation.json"
    code = main(["evaluate", "--json", str(out)])
    return code, json.loads(out.read_text())["rows"]


def test_every_row_is_present_in_every_configuration(suite):
    _, rows = suite
    ids = {r["id"] for r in rows}
    for suffix in ("", "_noise", "_250hz"):
        for group in ROWS.values():
            for row_id in group:
                assert row_id + suffix in ids
    for r in rows:
        assert set(r) >= {"id", "scenario", "what", "expected", "measured", "pass"}


@pytest.mark.parametrize("suffix", ["", "_noise", "_250hz"])
def test_every_row_passes(suite, suffix):
    _, rows = suite
    failed = [f"{r['id']}: expected {r['expected']}, measured {r['measured']}"
              for r in rows if r["id"].endswith(suffix) and (suffix or not r["id"].endswith(("_noise", "_250hz")))
              and not r["pass"]]
    assert not failed, failed


def test_outcomes_and_detections_are_what_the_rows_claim(suite):
    """The verdicts are checked here against the rows' own figures, not taken on trust."""
    code, rows = suite
    assert code == 0
    by = {r["id"]: r for r in rows}
    for row_id in ROWS["detection"]:
        delay = by[row_id]["figures"]["delay_s"]
        assert delay is not None and delay <= 2.0, row_id
    sup = {k: by[k]["figures"]["supervised"] for k in ROWS["control"]}
    assert sup["ctl_s5_130"]["outcome"] == "reached" and abs(sup["ctl_s5_130"]["final_mean_speed_rad_s"] - 130) < 1.3
    # open-loop ramping never gets to 130 rad/s in Section 5; a step to the hold voltage neither
    assert by["ctl_s5_130"]["figures"]["ramp"]["outcome"] == "not reached"
    assert by["ctl_s5_130"]["figures"]["step"]["outcome"] == "not reached"
    assert sup["ctl_s3_70"]["outcome"] == "refused" and sup["ctl_s3_70"]["final_mean_speed_rad_s"] < 68.9
    assert sup["ctl_s6_c100_160"]["outcome"] == "refused" and sup["ctl_s6_c100_160"]["final_mean_speed_rad_s"] < 151.9
    assert sup["ctl_s6_c60_140"]["outcome"] == "refused" and sup["ctl_s6_c60_140"]["final_mean_speed_rad_s"] < 89.6
    assert sup["ctl_s4_motor_230"]["outcome"] == "reached"
    assert sup["rec_s5_captured_130"]["outcome"] == "reached"
    for key in ("time_to_target_s", "peak_whirl", "energy_j"):
        assert sup["ctl_s5_130"][key] is not None and sup["ctl_s5_130"][key] > 0
