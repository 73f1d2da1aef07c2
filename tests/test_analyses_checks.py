"""Reproduction rows of the analyses (full mode, as in the report), judged against the tests' own chapter values
(``chapter_values.yaml``); figures are saved."""
import pytest

from chapter import VALUES, judge
from sommer_twin.reproduce.analyses import analysis_checks

@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("analyses")
    return {c.id: c for c in analysis_checks(out, quick=False)}, out


@pytest.mark.parametrize("check_id", sorted(VALUES["analyses"]))
def test_chapter_value(rows, check_id):
    by_id, out = rows
    row = by_id[check_id]
    problems = judge(row, VALUES["analyses"][check_id])
    assert not problems, f"{row.quantity}: " + "; ".join(problems)
    if row.figure:
        assert (out / row.figure).stat().st_size > 1000


def test_every_row_is_judged(rows):
    by_id, _ = rows
    assert sorted(by_id) == sorted(VALUES["analyses"])


def test_the_judge_fails_rows_that_miss():
    """The judge looks at the values, not at the row's own verdict."""
    from sommer_twin.reproduce.report import Check

    row = Check("x", "5.4", "q", 83.1, 83.4, 0.5, True, measured={"captured": [True, True], "a": 1.0, "b": 2.0,
                                                                   "speeds": [89.6, 91.0]})
    assert judge(row, {"chapter": 83.1, "abs": 0.1})
    assert judge(row, {"range": [83.0, 83.1]})
    assert judge(row, {"measured": {"captured": [True, False]}})
    assert judge(row, {"greater": [["a", "b"]]})
    assert judge(row, {"chapter": 89.66, "abs": 0.5, "each": "speeds"})
    assert judge(row, {"zones_in_order": ["A"]})
    assert judge(row, {"abs": 1.0})  # a malformed entry is a failure, not a pass
    assert not judge(row, {"chapter": 83.1, "abs": 0.5})
