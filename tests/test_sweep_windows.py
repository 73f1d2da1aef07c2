"""escape_windows / ``threshold --all-edges``: every edge of a several-window case.

Transients of 20 s with a 5 s summary window: for these cases the classification of
every step in the scanned ranges is the same as with the scenario files' 60 s / 10 s
(checked at 0.1 V resolution for c = 80, at 0.25 V for third_kind_c100), at a third of
the cost.  The scan spacing is the resolution: a window narrower than it can fall
between two scan points (at 1 V spacing the 0.4 V window of third_kind_c100 near 66 V
does).
"""
import json

import pytest

from sommer_twin.cli import main
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.simulation.threshold import classify, escape_threshold, escape_windows

SHORT = {"simulation.duration": 20.0, "simulation.summary_window": 5.0}


def _agrees_with_bisection(sc, w, tol):
    """Each edge is where a single-bracket search puts it, and its bracket ends are what
    they claim (escape_threshold needs captured below, so it checks the escape edges)."""
    for e in w.edges:
        assert e.upper.command - e.lower.command <= tol
        lo, hi = classify(sc, e.lower.command), classify(sc, e.upper.command)
        assert (lo.captured, hi.captured) == (e.escapes_above, not e.escapes_above)
        if e.escapes_above:  # an independent bisection from a wider bracket
            th = escape_threshold(sc, e.lower.command - 0.3, e.upper.command, tol=tol)
            assert abs(th.threshold - e.command) <= tol


def test_issue_case_c80_has_three_edges_and_two_windows():
    """Section 5, c = 80 N·s/m: 73.8-75.5 V escape, 75.6-81.3 V captured, >= 81.4 V escapes."""
    sc = load_scenario("second_kind", {"structure.external_damping": 80.0, **SHORT})
    w = escape_windows(sc, 70.0, 90.0, n_scan=41, tol=0.02)
    assert [e.escapes_above for e in w.edges] == [True, False, True]
    assert [round(e.command, 1) for e in w.edges] == [73.7, 75.5, 81.4]
    assert 73.7 < w.windows[0].low <= 73.8 and 75.5 <= w.windows[0].high < 75.6
    assert 81.3 < w.windows[1].low <= 81.45 and w.windows[1].high == 90.0 and w.windows[1].open_high
    assert not w.windows[0].open_low and not w.windows[0].open_high
    _agrees_with_bisection(sc, w, 0.02)
    # the issue's point: one bisection answers whichever edge its bracket holds
    assert escape_threshold(sc, 50.0, 74.5, tol=0.02).threshold == pytest.approx(73.73, abs=0.03)
    assert escape_threshold(sc, 76.0, 200.0, tol=0.02).threshold == pytest.approx(81.40, abs=0.03)


def test_third_kind_c100_narrow_window_below_the_escape():
    """Section 6, c = 100: besides the escape from 69.9 V (chapter) a 0.4 V window near 66 V,
    and from ~84.4 V the permanent capture near 151.9 rad/s counts as captured."""
    sc = load_scenario("third_kind_c100", SHORT)
    w = escape_windows(sc, 64.0, 86.0, n_scan=89, tol=0.02)  # 0.25 V spacing
    assert [e.escapes_above for e in w.edges] == [True, False, True, False]
    lo1, hi1, esc, perm = (e.command for e in w.edges)
    assert 65.5 < lo1 < hi1 < 66.3 and hi1 - lo1 < 0.6
    assert esc == pytest.approx(69.89, abs=0.03)  # the chapter's 69.9 V (docs/analyses.md: 69.89)
    assert 84.0 < perm < 85.0
    assert classify(sc, perm + 0.05).mean_speed == pytest.approx(151.9, abs=0.5)
    _agrees_with_bisection(sc, w, 0.02)


def test_threshold_all_edges_cli_json(tmp_path, capsys):
    js = tmp_path / "edges.json"
    rc = main(["threshold", "--scenario", "second_kind", "--set", "structure.external_damping=80",
               "--set", "simulation.summary_window=5", "--duration", "20", "--lo", "72", "--hi", "84",
               "--all-edges", "--scan", "13", "--tol", "0.05", "--workers", "1", "--json", str(js)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "3 edges" in out and "escapes above" in out and "captured above" in out
    d = json.loads(js.read_text())
    assert [round(e["command"], 1) for e in d["edges"]] == [73.7, 75.5, 81.4]
    bounds = [v for w in d["escape_windows"] for v in (w["low"], w["high"])]
    assert bounds == pytest.approx([73.73, 75.53, 81.41, 84.0], abs=0.05)
    assert d["transients"] == 13 + 3 * 5


@pytest.mark.parametrize("args, message", [
    (["--lo", "80", "--hi", "70"], "hi > lo"),
    (["--lo", "70", "--hi", "80", "--scan", "1"], "at least 2 points"),
])
def test_all_edges_bad_range_is_one_line_exit_2(args, message, capsys):
    rc = main(["threshold", "--scenario", "second_kind", "--all-edges", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: ") and message in err[0]
