"""Reproduction rows of the analyses: every acceptance number passes, figures are saved."""
from sommer_twin.reproduce.analyses import analysis_checks
from sommer_twin.reproduce.report import Check


def test_all_checks_pass_and_figures_exist(tmp_path):
    checks = analysis_checks(tmp_path, quick=True)
    assert checks and all(isinstance(c, Check) for c in checks)
    failed = [f"{c.id}: chapter {c.chapter}, twin {c.twin}" for c in checks if not c.passed]
    assert not failed, failed
    ids = {c.id for c in checks}
    for needed in ("S3-crit-1BW", "S3-crit-1FW", "S3-crit-2BW", "S3-V-1BW-up", "S3-V-1FW-up",
                   "S3-V-1BW-down", "S3-V-1FW-down", "S3-jump-1BW", "S3-jump-1FW", "S3-band1-low",
                   "S3-band2-high", "S3-oppoints-40V", "S5-c60-u1", "S5-c0-u2", "S5-k04-u1",
                   "S6-c60-th", "S6-c100-th", "S4-omega-n0", "S4-a8"):
        assert needed in ids
    for c in checks:
        if c.figure:
            assert (tmp_path / c.figure).stat().st_size > 1000
