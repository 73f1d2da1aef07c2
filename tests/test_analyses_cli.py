"""``sommer-twin analyze ...``: JSON with the named keys, PNG, exit code 2 on bad input."""
import argparse
import json

import pytest

from sommer_twin.cli import main
from sommer_twin.cli.analyze import register

RUNS = [
    ("campbell", ["--points", "150"], ["critical_speeds_rad_s"]),
    ("response", ["--points", "150"], ["amplitudes", "phases_rad", "normalised_amplitudes"]),
    ("steady-state", ["--points", "800", "--voltage", "40"], ["jumps", "unreachable_bands_rad_s",
                                                              "operating_points"]),
    ("stability", ["--points", "301", "--scenario", "third_kind", "--method", "both"],
     ["boundaries_rad_s", "permanent_threshold_rad_s"]),
    ("stability-map", ["--kappa-points", "30", "--omega-points", "40"], ["unstable_region", "kappa", "omega_star"]),
    ("ujoint", [], ["coefficients", "omega_n0_rad_s", "resonance_speeds_rad_s"]),
]


@pytest.mark.parametrize("name,extra,keys", RUNS)
def test_subcommand_writes_json_and_png(tmp_path, capsys, name, extra, keys):
    js, png = tmp_path / "out.json", tmp_path / "out.png"
    rc = main(["analyze", name, *extra, "--json", str(js), "--plot", str(png)])
    assert rc == 0
    data = json.loads(js.read_text())
    for k in keys:
        assert k in data
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert capsys.readouterr().out.strip()


def test_values_in_json(tmp_path):
    js = tmp_path / "c.json"
    assert main(["analyze", "campbell", "--scenario", "first_kind_lateral", "--json", str(js)]) == 0
    crit = json.loads(js.read_text())["critical_speeds_rad_s"]
    assert crit[0]["mode"] == "1BW" and abs(crit[0]["speed"] - 48.8) < 0.2
    js = tmp_path / "s.json"
    assert main(["analyze", "stability", "--set", "structure.external_damping=100",
                 "--set", "structure.material_damping=0.002", "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    assert d["boundaries_rad_s"][:2] == pytest.approx([90.0, 125.7], abs=0.1)
    assert d["permanent_threshold_rad_s"] == pytest.approx(151.9, abs=0.1)


def test_path_overlay_from_csv(tmp_path):
    csv = tmp_path / "path.csv"
    csv.write_text("# voltage,speed\n0,0\n34.64,69.28\n102,69.28\n102,204\n")
    png = tmp_path / "m.png"
    assert main(["analyze", "stability-map", "--scenario", "second_kind_kappa04", "--kappa-points", "20",
                 "--omega-points", "30", "--omega-star-max", "2.4", "--path", str(csv), "--plot", str(png)]) == 0
    assert png.exists()


@pytest.mark.parametrize("argv", [
    ["analyze", "campbell", "--set", "structure.nonsense=3"],
    ["analyze", "stability", "--set", "structure.disc_mass=-1"],
    ["analyze", "steady-state", "--set", "structure.bearing_stiffness_x=abc"],
    ["analyze", "ujoint", "--scenario", "no_such_scenario"],
    ["analyze", "stability", "--scenario", "first_kind_lateral"],
    ["analyze", "stability-map", "--path", "/nonexistent/path.csv"],
    ["analyze", "campbell", "--set", "novalue"],
])
def test_bad_input_exit_code_2_one_line(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ")
    assert len(err.strip().splitlines()) == 1


def test_register_into_foreign_parser():
    parser = argparse.ArgumentParser(prog="sommer-twin")
    sub = parser.add_subparsers(dest="command")
    register(sub)
    args = parser.parse_args(["analyze", "ujoint", "--harmonics", "2"])
    assert callable(args.func) and args.harmonics == 2


def test_unwritable_output_exit_code_2(capsys, tmp_path):
    (tmp_path / "a_file").write_text("")
    assert main(["analyze", "ujoint", "--json", str(tmp_path / "a_file" / "u.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: cannot write") and len(err.strip().splitlines()) == 1
