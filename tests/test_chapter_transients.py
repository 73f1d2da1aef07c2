"""Acceptance: the chapter's transient numbers (Sections 3-6), one test per report row.

The rows are computed by the same code that writes ``sommer-twin reproduce``'s report
(full mode, including the half-step convergence rows), once per section.
"""
import pytest

from sommer_twin.reproduce import transients

SECTIONS = {
    "3": (transients.section3, [
        "s3_step_threshold_1bw", "s3_post_jump_speed_1bw", "s3_knife_edge_1bw", "s3_dominant_whirl_1bw",
        "s3_convergence_1bw", "s3_step_threshold_1fw", "s3_post_jump_speed_1fw", "s3_knife_edge_1fw",
        "s3_dominant_whirl_1fw", "s3_convergence_1fw"]),
    "4": (transients.section4, [
        "s4_mean_speed_200", "s4_mean_speed_300", "s4_mean_speed_474", "s4_mean_speed_480",
        "s4_mean_speed_540", "s4_mean_speed_770", "s4_zone_a_capture_escape", "s4_peak_twist_474",
        "s4_zone_b_capture_540", "s4_escape_time_480", "s4_zone_b_escape_torque", "s4_convergence_zone_b",
        "s4_motor_ramp_zones"]),
    "5": (transients.section5, [
        "s5_linear_below_44_83", "s5_capture_speed", "s5_escape_threshold", "s5_whirl_zero_on_escape",
        "s5_convergence", "s5_coast_down_boundary", "s5_coast_down_capture", "s5_kappa04_capture_speed",
        "s5_kappa04_escape"]),
    "6": (transients.section6, [
        "s6_c60_never_escapes", "s6_c100_escape_threshold", "s6_c100_permanent_capture", "s6_c100_convergence"]),
}

_cache = {}


def _rows(section, tmp_path_factory):
    if section not in _cache:
        fn, _ = SECTIONS[section]
        out = tmp_path_factory.mktemp(f"section{section}")
        _cache[section] = ({c.id: c for c in fn(out, quick=False, workers=2)}, out)
    return _cache[section]


@pytest.mark.parametrize("section, check_id", [(s, cid) for s, (_, ids) in SECTIONS.items() for cid in ids])
def test_chapter_value(section, check_id, tmp_path_factory):
    rows, out = _rows(section, tmp_path_factory)
    assert check_id in rows, f"report has no row {check_id}"
    c = rows[check_id]
    assert c.passed, f"{c.quantity}: chapter {c.chapter} twin {c.twin} tolerance {c.tolerance}"
    if c.figure:
        assert (out / c.figure).stat().st_size > 10_000


def test_every_row_is_tested(tmp_path_factory):
    for section, (_, ids) in SECTIONS.items():
        rows, _ = _rows(section, tmp_path_factory)
        assert sorted(rows) == sorted(ids)
