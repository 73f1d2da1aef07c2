"""Acceptance: the chapter's transient numbers (Sections 3-6), one test per report row.

The rows are computed by the code that writes ``sommer-twin reproduce``'s report (full
mode, including the half-step convergence rows), once per section; each is judged
against ``chapter_values.yaml`` (the tests' own numbers and tolerances), never by the
row's own verdict.
"""
import pytest

from chapter import VALUES, judge
from sommer_twin.reproduce import transients

SECTIONS = {"3": transients.section3, "4": transients.section4, "5": transients.section5, "6": transients.section6}
CASES = [(s, cid) for s, ids in VALUES["transients"].items() for cid in ids]
_cache = {}


def _rows(section, tmp_path_factory):
    if section not in _cache:
        out = tmp_path_factory.mktemp(f"section{section}")
        _cache[section] = ({c.id: c for c in SECTIONS[section](out, quick=False, workers=2)}, out)
    return _cache[section]


@pytest.mark.parametrize("section, check_id", CASES)
def test_chapter_value(section, check_id, tmp_path_factory):
    rows, out = _rows(section, tmp_path_factory)
    assert check_id in rows, f"report has no row {check_id}"
    row = rows[check_id]
    problems = judge(row, VALUES["transients"][section][check_id])
    assert not problems, f"{row.quantity}: " + "; ".join(problems)
    if row.figure:
        assert (out / row.figure).stat().st_size > 10_000


def test_every_row_is_judged(tmp_path_factory):
    for section, ids in VALUES["transients"].items():
        rows, _ = _rows(section, tmp_path_factory)
        assert sorted(rows) == sorted(ids)
