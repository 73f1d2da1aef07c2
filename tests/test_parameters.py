"""Scenario loading and validation: one-line errors naming the key."""
import subprocess
import sys

import pytest

from sommer_twin.physics import MotorParameters, ParameterError
from sommer_twin.simulation.scenario import load_scenario, scenario_names

ALL = ["first_kind_lateral", "first_kind_torsional", "second_kind", "second_kind_kappa04",
       "third_kind", "third_kind_c100"]


def test_all_scenarios_ship_and_load():
    assert set(ALL) <= set(scenario_names())
    for name in ALL:
        sc = load_scenario(name)
        assert sc.name == name
        assert len(sc.initial_state()) == len(sc.state_names)


def test_inferred_table_values():
    lat = load_scenario("first_kind_lateral")
    km, r = lat.drive.torque_constant, lat.drive.resistance
    assert km / r == pytest.approx(0.100)
    assert km**2 / r + lat.structure.spin_damping == pytest.approx(0.0502)
    s5 = load_scenario("second_kind")
    assert (s5.drive.torque_constant, s5.drive.resistance, s5.drive.inductance) == (0.5, 5.0, 0.01)
    assert s5.structure.spin_inertia == 0.02
    k4 = load_scenario("second_kind_kappa04").structure
    assert k4.non_circularity == pytest.approx(0.4)
    assert load_scenario("third_kind_c100").structure.external_damping == 100.0


@pytest.mark.parametrize("override, words", [
    ("structure.disc_mass=-1", ["structure.disc_mass", "> 0"]),
    ("drive.resistance=0", ["drive.resistance", "> 0"]),
    ("structure.masss=3", ["unknown key", "structure.masss"]),
    ("initial.warp=1", ["unknown key", "initial.warp"]),
    ("drive.kind=steam", ["drive.kind"]),
    ("structure.disc_mass=abc", ["structure.disc_mass", "number"]),
    ("structure.disc_mass=.nan", ["structure.disc_mass", "finite"]),
    ("simulation.capture_ratio=1.5", ["simulation.capture_ratio"]),
    ("nosection=1", ["unknown key"]),
])
def test_invalid_values_name_the_key(override, words):
    with pytest.raises(ParameterError) as info:
        load_scenario("second_kind", [override])
    msg = str(info.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


def test_parameter_records_validate_on_construction():
    with pytest.raises(ParameterError, match="drive.inductance"):
        MotorParameters(inductance=-1.0)


def test_overrides_apply_and_replace_revalidates():
    sc = load_scenario("second_kind", ["structure.external_damping=100", "initial.spin_speed=200"])
    assert sc.structure.external_damping == 100.0
    assert sc.initial_state()[sc.state_names.index("spin_speed")] == 200.0
    again = sc.replace(["drive.resistance=5.1"])
    assert again.drive.resistance == 5.1 and again.structure.external_damping == 100.0
    with pytest.raises(ParameterError):
        sc.replace(["drive.resistance=-2"])


def test_unknown_scenario():
    with pytest.raises(ParameterError, match="unknown scenario 'nope'"):
        load_scenario("nope")


@pytest.mark.parametrize("argv", [
    ["simulate", "--scenario", "second_kind", "--set", "structure.disc_mass=-1", "--voltage", "60"],
    ["simulate", "--scenario", "nope", "--voltage", "60"],
    ["simulate", "--scenario", "second_kind", "--torque", "60"],
    ["threshold", "--scenario", "second_kind", "--lo", "84", "--hi", "90", "--duration", "5"],
])
def test_cli_errors_are_one_line(argv):
    proc = subprocess.run([sys.executable, "-m", "sommer_twin.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr


def test_cli_rejects_nonfinite_voltage():
    proc = subprocess.run([sys.executable, "-m", "sommer_twin.cli", "simulate", "--scenario", "second_kind",
                           "--voltage", "nan"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "--voltage must be finite" in proc.stderr
    assert "Traceback" not in proc.stderr
