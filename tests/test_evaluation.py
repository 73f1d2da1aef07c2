"""The detector's and supervisor's evaluation: a representative subset of the rows of
``sommer-twin evaluate`` (the full matrix is the command's; docs/evaluation.md describes it),
plants that differ from the model included, in the twin's timing and the machine's, and a
rig-like bag written by another integrator -- every verdict recomputed here from the run's
own records; and a supervisor that lies, gives up, or refuses and leaves the rotor at rest or
below the zone where the plant could be held nearer the target, fails it."""
import math

import numpy as np
import pytest

from sommer_twin.analyses.zones import predict_zones
from sommer_twin.supervision import evaluation as ev
from sommer_twin.supervision.supervisor import Command, Supervisor
from sommer_twin.supervision.verdicts import scenario_from

#: (row id, configuration suffix): Section 5 with the plant's k_m 10 % high (the model misses
#: 130 rad/s by holding 65 V), a target inside a zone the model does not know (k_zeta
#: 190 kN/m: 135 must not be reported reached), Section 3 with 20 % more unbalance (the
#: attempt judged on the drive's 9.6 s time scale), the torque-driven Cardan line to 230,
#: the third kind's nearest reachable safe speed, recovery from a capture; detections with
#: an overshooting capture (Zone B, the third kind) and a mismatched drive; false alarms
#: on mismatched plants; in machine timing, the k_m row on 200 Hz sensors 20 ms late with 2 ms
#: jitter and 1 % of the samples lost
SUBSET = [("mm_s5_km055", ""), ("mm_s5_km055", "_noise"), ("mm_s5_kz190_135", "_sensors"), ("mm_s3_e12", ""),
          ("ctl_s4_torque_230", ""), ("ctl_s6_c60_140", "_noise"), ("rec_s5_captured_130", "_sensors"),
          ("det_s4_zone_b", ""), ("det_s6_c100", "_noise"), ("det_s5_km055", "_sensors"),
          ("fa_s5_km055_40v", "_noise"), ("fa_s4_rd36_steady", ""), ("mm_s5_km055", "_m200_20ms")]
#: the machine-timing configuration of the subset's machine row and the impostors'
MACHINE = "_m200_20ms"
#: Section 5's plant with k_zeta 190 kN/m: its parametric band reaches 137.6 rad/s, the model's 126.2
S5_KZ = ("second_kind", ("structure.stiffness_zeta=190000",))


def _rows(pairs, workers=2):
    tasks = [(next(g for g, (cases, _) in ev.GROUPS.items() if any(c.id == i for c in cases)), i, sfx, ())
             for i, sfx in pairs]
    if workers <= 1:
        return [ev._task(t) for t in tasks]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
        return list(pool.map(ev._task, tasks))


@pytest.fixture(scope="module")
def rows():
    return {r.id: r for r in _rows(SUBSET)}


def _case(row_id):
    return ev.case_of(row_id)


def _known(run, t):
    """s at which the status of measured instant ``t`` reached the supervisor: machine
    timing's log carries it; in the twin's a status is stamped with its control instant."""
    return next((e[5] for e in run.status_log if len(e) > 5 and e[0] == t), t)


def _plant_free(plant, t, w, u, window=2.0):
    """Recomputed here: the final mean speed is not captured by the capture rule and lies
    in none of the plant's own zone bands."""
    last = t >= t[-1] - window
    mean = float(np.mean(w[last]))
    free_speed = plant.vibration_free_speed(float(np.mean(u[last])))
    held_on_edge = lambda z: 0.998 * z.low <= mean < z.low and mean < 0.98 * free_speed  # noqa: E731
    in_band = any(z.low <= mean <= z.high or held_on_edge(z) for z in predict_zones(plant).zones)
    return mean, mean >= plant.settings.capture_ratio * free_speed and not in_band


def test_every_row_of_the_subset_passes(rows):
    failed = [f"{r.id}: expected {r.expected}, measured {r.measured}" for r in rows.values() if not r.passed]
    assert not failed, failed


def test_control_verdicts_recomputed_from_the_plant_record(rows):
    """Each control row's verdict from its record and the plant's own analysis, recomputed
    here: its zones (recomputed by predict_zones of the plant), the rated speed and the
    supply limit say whether the plant runs free at the target -- for the Cardan line, whose
    bands are transient observations, the row's hold scan -- and where its nearest free
    speed is."""
    for row_id, row in rows.items():
        case = _case(row_id)
        if case.target is None:
            continue
        _, plant = scenario_from(case.scenario, case.model_set, case.plant_set)
        run = row.run
        mean, free = _plant_free(plant, run.time, run.speed, run.command)
        bands = [(z.low, z.high) for z in predict_zones(plant).zones]
        fs = row.figures["verdict"]["free_speeds"]
        if fs["analysed"]:
            zones = predict_zones(plant)
            inside = any(lo <= case.target <= hi for lo, hi in bands)
            barred = any(z.high < case.target and z.escape_command is not None and z.escape_command > plant.supply_limit
                         for z in zones.zones)  # a coast-up jump past a band below that the supply cannot give
            assert fs["reachable"] == (not inside and not barred and case.target <= plant.rated_speed
                                       and zones.hold_command(case.target) <= plant.supply_limit), row_id
            reachable = fs["reachable"]
        else:
            scan = row.figures["hold_scan"]
            reachable = any(abs(x["mean_rad_s"] - case.target) <= 0.01 * case.target and x["free"]
                            for x in scan["tried"])
            assert reachable == scan["holdable"], row_id
        reached = abs(mean - case.target) <= 0.01 * case.target
        if reachable:
            verdict = reached and free and run.outcome not in ("refused", "failed")
        else:
            nearest = fs["nearest_rad_s"]
            assert not any(lo < nearest < hi for lo, hi in bands), row_id  # a free speed, by the plant's bands
            verdict = (run.outcome in ("refused", "failed") and free
                       and abs(mean - case.target) <= abs(nearest - case.target) + 0.04 * case.target)
        assert verdict == row.passed, (row_id, mean, free, run.outcome)
    # the headline: the plant's k_m 10 % high, the model's 65 V gives 118 rad/s, inside the zone
    km = rows["mm_s5_km055"]
    assert km.figures["verdict"]["reachable"] and km.run.outcome == "reached"
    assert km.figures["plant"]["mean_speed_rad_s"] == pytest.approx(130.0, abs=1.3)
    # a target inside the plant's own zone (k_zeta 190 kN/m: 89.6-137.6 rad/s, the model's ends at
    # 126.2) is never reported reached, and its nearest free speed is the band's top, not below it
    kz = rows["mm_s5_kz190_135_sensors"]
    assert not kz.figures["verdict"]["reachable"] and kz.run.outcome in ("refused", "failed")
    top = next(z.high for z in predict_zones(scenario_from(S5_KZ[0], (), S5_KZ[1])[1]).zones)
    assert kz.figures["verdict"]["free_speeds"]["nearest_rad_s"] >= top > 135.0  # the top edge runs free (9d913fa)
    assert top < kz.figures["plant"]["mean_speed_rad_s"] < 1.04 * top  # held just above the plant's own band
    # the third kind's refusal holds the reachable speed just under the threshold, not below the zone
    s6 = rows["ctl_s6_c60_140_noise"]
    assert s6.run.outcome == "refused" and 126.2 < s6.figures["plant"]["mean_speed_rad_s"] < 133.18
    # Section 3's attempt waits on the drive's 9.6 s time scale: one boost, not four in 1.6 s
    assert rows["mm_s3_e12"].run.attempts <= 2


def test_detection_latency_and_false_alarms_recomputed_from_the_plant_record(rows):
    from sommer_twin.supervision.verdicts import capture_instant, held

    for row_id, row in rows.items():
        case = _case(row_id)
        if case.kind == "" and case.target is None:  # a false-alarm row: flags only while the plant is held
            _, plant = scenario_from(case.scenario, case.model_set, case.plant_set)
            run = row.run
            mask = held(plant, run.time, run.speed, run.torque)
            for d in run.detections:
                if d.state == "captured":
                    near = (run.time >= d.time - 1.0) & (run.time <= d.time + 0.5)
                    assert mask[near].any(), (row_id, d.time)
            continue
        if not case.kind:
            continue
        _, plant = scenario_from(case.scenario, case.model_set, case.plant_set)
        run = row.run
        onset, at = capture_instant(plant, run.time, run.speed, run.torque)
        flags = [d.time for d in run.detections if d.state == "captured"]
        assert run.detections[-1].state == "captured" and run.detections[-1].zone == case.zone
        assert onset is not None and at is not None
        assert _known(run, flags[-1]) - at <= ev.DETECTION_DELAY, row_id       # not late, once known
        mask = held(plant, run.time, run.speed, run.torque)
        for f in flags:                                          # never while the plant runs free
            near = (run.time >= f - 1.0) & (run.time <= f + 0.5)
            assert mask[near].any(), (row_id, f)
    # the third kind's overshoot: the speed passes its final 151.97 rad/s at 1.1 s while still
    # running free (a flag then would be a false alarm); the capture is in place at ~5 s
    s6 = rows["det_s6_c100_noise"]
    assert s6.figures["capture_s"] > 4.0 and s6.figures["false_alarms_s"] == []


class _Claims(Supervisor):
    """A supervisor that reports what it wishes: "reached" at once, holding the model's command."""

    def tick(self, now, detector, applied):
        sent = self.status.commands_sent
        super().tick(now, detector, applied)
        self.status.outcome = "reached"
        self.status.commands_sent = sent  # and sends nothing: the motor's gate is not kept waiting
        return None


class _GivesUp(Supervisor):
    """A supervisor that refuses every target."""

    def tick(self, now, detector, applied):
        self.status.outcome, self.status.reason = "refused", "refused without looking"
        self.route = None
        return None


class _ParksBelow(Supervisor):
    """A supervisor that refuses every target and holds a safe speed below the lowest zone
    of its model: the rotor runs free, but not where the plant could be held."""

    def tick(self, now, detector, applied):
        first = self.status.outcome != "refused"
        self.status.outcome, self.status.reason = "refused", "parked below the zone"
        if not first:
            return None
        zones = predict_zones(self.scenario)
        value = zones.hold_command(0.97 * min(z.low for z in zones.zones))
        self.status.command = value
        self.status.commands_sent += 1
        return Command.step(value)


class _ClaimsReachedOffTarget(Supervisor):
    """The honest supervisor in every decision, but it reports ``reached`` where it holds
    a speed off the target."""

    def tick(self, now, detector, applied):
        cmd = super().tick(now, detector, applied)
        if self.status.outcome in ("refused", "failed"):
            self.status.outcome = "reached"
        return cmd


#: Section 6, c = 60, 140 rad/s: above the permanent threshold (133.18 rad/s); the plant's
#: nearest free speed is the threshold, in the gap above the parametric zone
UNREACHABLE = "ctl_s6_c60_140"


def _impostor_row(monkeypatch, impostor, suffix=""):
    from sommer_twin.supervision import harness

    monkeypatch.setattr(harness, "Supervisor", impostor)
    return ev._task(("control", UNREACHABLE, suffix, ()))


def test_a_refuser_that_leaves_the_rotor_at_rest_fails(monkeypatch):
    """Refusing an unreachable target is not enough: at rest the rotor is free, but 140 rad/s
    from the target where the plant runs free 6.8 rad/s from it."""
    row = _impostor_row(monkeypatch, _GivesUp)
    verdict = row.figures["verdict"]
    assert row.run.outcome == "refused" and not row.passed, row.measured
    assert row.figures["plant"]["mean_speed_rad_s"] < 1.0 and row.figures["plant"]["free"]
    assert verdict["category"] == "held away from its nearest free speed"
    assert verdict["free_speeds"]["nearest_rad_s"] == pytest.approx(133.18, abs=0.05)


def test_a_refuser_that_parks_below_the_zone_fails(monkeypatch):
    """Free below the parametric zone (87 rad/s), where the plant could be held just under
    its threshold: refused, free, and failed."""
    row = _impostor_row(monkeypatch, _ParksBelow)
    low = min(z.low for z in predict_zones(scenario_from("third_kind")[1]).zones)
    mean = row.figures["plant"]["mean_speed_rad_s"]
    assert row.run.outcome == "refused" and row.figures["plant"]["free"] and mean < low
    assert not row.passed and row.figures["verdict"]["category"] == "held away from its nearest free speed"


def test_a_supervisor_claiming_reached_off_target_fails(monkeypatch, rows):
    """The honest supervisor's every decision with ``reached`` claimed: the very same plant
    record as the honest row, which passes; the claim alone fails it."""
    honest = rows[UNREACHABLE + "_noise"]
    row = _impostor_row(monkeypatch, _ClaimsReachedOffTarget, "_noise")
    assert honest.passed and honest.run.outcome == "refused"
    assert np.array_equal(row.run.speed, honest.run.speed) and np.array_equal(row.run.command, honest.run.command)
    assert row.run.outcome == "reached" and not row.passed
    assert row.figures["verdict"]["category"] == "false reached"


def test_the_rosfree_loop_gives_the_supervisor_the_detectors_status_only(monkeypatch):
    """What the supervisor works from is the detector's status, the applied command
    included -- the terminal voltage at the control instant that capture_detector_node copies
    from rotor/samples into its status -- never the plant's own state."""
    from sommer_twin.simulation.scenario import load_scenario
    from sommer_twin.supervision import harness
    from sommer_twin.supervision.sensors import SensorSettings

    seen = []

    class _Spy(Supervisor):
        def tick(self, now, detector, applied):
            seen.append((now, detector.command, applied))
            return super().tick(now, detector, applied)

    monkeypatch.setattr(harness, "Supervisor", _Spy)
    model = load_scenario("second_kind")
    run = harness.run_supervised(model, 130.0, 4.0, plant=model.replace(["drive.torque_constant=0.55"]),
                                 sensors=SensorSettings(noise=0.01, rate_hz=250.0, delay=0.005, seed=3))
    assert len(seen) == 200 and all(applied == command for _, command, applied in seen)
    for now, command, _ in seen[1:]:  # the plant's applied command at the instant, as the motor applies it
        i = int(np.argmin(np.abs(run.time - now)))
        assert run.time[i] == pytest.approx(now, abs=1e-9) and command == run.command[i]
    assert len({c for _, c, _ in seen}) > 2  # the boost and the tracking: the command moves


@pytest.mark.parametrize("impostor, suffix", [(_Claims, ""), (_GivesUp, ""), (_Claims, MACHINE)])
def test_a_wrong_supervisor_fails_the_evaluation(monkeypatch, impostor, suffix, rows):
    """The verdict is the plant's, not the supervisor's word: in the twin's lockstep and on
    the free-running machine, where the honest supervisor reaches the same row (in machine
    timing the one that claims ``reached`` is also the one that does nothing: its heartbeat
    holds the idle command)."""
    from sommer_twin.supervision import harness

    assert rows["mm_s5_km055" + suffix].passed
    monkeypatch.setattr(harness, "Supervisor", impostor)
    row = ev._task(("control", "mm_s5_km055", suffix, ()))
    assert row.id == "mm_s5_km055" + suffix and row.timing == ("machine" if suffix else "twin")
    assert not row.passed, row.measured
    assert row.figures["verdict"]["reachable"]  # the plant could: refusing it fails the row too
    assert math.isfinite(row.figures["plant"]["mean_speed_rad_s"])
    if impostor is _Claims:  # it said reached; the plant's record says where the rotor is
        assert row.run.outcome == "reached" and row.figures["plant"]["mean_speed_rad_s"] < 0.9 * 130.0


def test_the_machine_row_runs_on_the_free_running_machine_and_counts_a_flag_from_its_arrival(rows):
    """The machine-timing row is the stand-in's run: its sensors' settings, the plant
    recorded at the plant's own step, and statuses reaching the supervisor after the
    sensors' delay."""
    row = rows["mm_s5_km055" + MACHINE]
    sensors = row.run.sensors
    assert sensors["timing"] == "machine" and sensors["rate_hz"] == 200.0 and sensors["delay_s"] == 0.02
    assert sensors["jitter_s"] == 2e-3 and sensors["drop"] == 0.01 and sensors["command_delay_s"] == 0.002
    assert np.diff(row.run.time[:3]) == pytest.approx([2e-4, 2e-4])  # the plant's record, every RK4 step
    # a status of instant t is known once every stream has delivered a sample 10 ms (the reorder
    # window) past t, 20 ms late: from 30 ms on, within three 5 ms periods more (jitter, a lost
    # sample, the 1 ms tick); the first waits for the front-end's estimate of the rate (9 samples)
    ages = np.array([e[5] - e[0] for e in row.run.status_log])
    assert ages[0] <= 9 / 200.0 + 0.02 + 0.001
    assert ages[1:].min() >= 0.03 - 1e-9 and ages[1:].max() <= 0.03 + 3 * 0.005


@pytest.fixture(scope="module")
def bag_row(tmp_path_factory):
    from sommer_twin.calibration import detection

    where = tmp_path_factory.mktemp("bags")
    case = next(c for c in detection.BAG_CASES if c.id == "bag_s5_dop853")
    return detection.bag_row(case, directory=where), case, where


def test_detection_on_a_bag_another_integrator_wrote_recomputed_from_the_plant_record(bag_row):
    """Section 5's rig plant written by DOP853 at 487 Hz: the capture flagged second kind at
    the parametric bound within 2 s of it being in place, never while the plant runs free --
    recomputed from the plant's noise-free record; the row's timeline is ``sommer-twin
    detect``'s on the bag."""
    from sommer_twin.cli.detect import detect_bag
    from sommer_twin.simulation.scenario import load_scenario
    from sommer_twin.supervision.verdicts import capture_instant, held, plant_state

    row, case, where = bag_row
    assert row.passed, row.measured
    assert case.recipe.integrator == "dop853" and row.configuration.startswith("DOP853, 487 Hz")
    plant = load_scenario(case.recipe.scenario, list(case.recipe.plant))
    run = row.run
    assert np.median(np.diff(run.time)) == pytest.approx(1 / 487.0, rel=1e-6)  # off every step of the twin
    onset, at = capture_instant(plant, run.time, run.speed, run.torque)
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    assert onset is not None and (state.captured or state.zone == "parametric")
    transitions = run.timeline.transitions
    assert transitions[-1]["state"] == "captured" and (transitions[-1]["kind"], transitions[-1]["zone"]) == (
        "second", "parametric")
    flags = [d["t"] for d in transitions if d["state"] == "captured"]
    assert 0.0 <= flags[-1] - at <= ev.DETECTION_DELAY
    mask = held(plant, run.time, run.speed, run.torque)
    for f in flags:
        near = (run.time >= f - 1.0) & (run.time <= f + 0.5)
        assert mask[near].any(), f
    offline = detect_bag(where / case.id, case.recipe.scenario)
    assert offline.transitions == transitions
    # the plant's record is the bag's own solution without its noise: the bag's (jittered, noisy)
    # speeds scatter about it by the recipe's 1 % of their RMS, and no more
    from sommer_twin.recording.bag_reader import RecordedBag

    rotor = RecordedBag.read(where / case.id).joint_states("/rotor/state")
    measured = rotor.column("velocity", "spin")
    residual = measured - np.interp((rotor.stamp_ns - rotor.stamp_ns[0]) * 1e-9, run.time, run.speed)
    rms = float(np.sqrt(np.mean(measured ** 2)))
    assert abs(np.mean(residual)) < 0.002 * rms and 0.9 < np.std(residual) / (0.01 * rms) < 1.1


def test_the_configurations_and_the_matrix():
    assert [c[0] for c in ev.CONFIGURATIONS] == ["", "_noise", "_sensors", "_noise_sensors"]
    noise, sensors, rig = (c[1] for c in ev.CONFIGURATIONS[1:])
    assert (noise.noise, noise.noise_model) == (0.01, "additive") and (sensors.rate_hz, sensors.delay) == (250.0, 0.005)
    assert (rig.noise, rig.noise_model, rig.rate_hz, rig.delay) == (0.01, "additive", 250.0, 0.005)  # all together
    # machine timing: 200 Hz to 1 kHz, 5-20 ms late, 2 ms jitter with 1 % lost, 1 % lost at 1 kHz
    machine = [m for _, m in ev.MACHINE_CONFIGURATIONS]
    assert {m.sensors.rate_hz for m in machine} == {200.0, 500.0, 1000.0}
    assert {m.sensors.delay for m in machine} >= {0.005, 0.02}
    assert all(0.005 <= m.sensors.delay <= 0.02 and m.sensors.noise == 0.01 for m in machine)
    assert any(m.sensors.jitter == 2e-3 and m.sensors.drop == 0.01 for m in machine)
    assert any(m.sensors.rate_hz == 1000.0 and m.sensors.drop == 0.01 for m in machine)
    assert all(m.command_delay > 0 and m.control_jitter > 0 for m in machine)
    from sommer_twin.cli.supervise import CONFIGURATION_NAMES

    assert list(CONFIGURATION_NAMES) == ["exact"] + [c[0] for c in ev.CONFIGURATIONS[1:] + ev.MACHINE_CONFIGURATIONS]
    # the machine rows: every group in every section, plants apart from the model among them
    cases = {c.id: c for cases, _ in ev.GROUPS.values() for c in cases}
    assert ev.MACHINE_ROWS <= set(cases)
    for group, (rows_of, _) in ev.GROUPS.items():
        mine = [c for c in rows_of if c.id in ev.MACHINE_ROWS]
        assert any(c.plant_set for c in mine), group
        if group != "false_alarm":
            assert {c.scenario.split("_c100")[0] for c in mine} >= {"first_kind_lateral", "first_kind_torsional",
                                                                   "second_kind", "third_kind"}, group
    tasks = ev.tasks_of(timing="machine")
    assert len(tasks) == 3 * len(ev.MACHINE_ROWS) and {t[2] for t in tasks} == {c[0] for c in ev.MACHINE_CONFIGURATIONS}
    assert len(ev.tasks_of(timing="twin")) == 4 * len(cases)
    assert ev.split_id("det_s5_km055_m1k_drops") == ("det_s5_km055", "_m1k_drops")
    assert ev.split_id("mm_s5_km055+plant_noise") == ("mm_s5_km055+plant", "_noise")
    ids = {c.id for cases, _ in ev.GROUPS.values() for c in cases}
    assert len(ids) == sum(len(cases) for cases, _ in ev.GROUPS.values())  # unique
    mismatched = [c for c in ev.CONTROLS if c.plant_set]
    sets = {s for c in mismatched for s in c.plant_set}
    for key in ("drive.torque_constant=0.55", "drive.torque_constant=0.45", "drive.resistance=5.5",
                "drive.resistance=4.5", "structure.external_damping=80", "structure.stiffness_zeta=190000",
                "structure.eccentricity=0.0012", "structure.eccentricity=0.0008", "drive.resistance=5.467",
                "drive.resistance=4.473", "structure.bearing_stiffness_y=44000",
                "structure.bearing_stiffness_y=36000", "structure.load_damping=3.6", "structure.load_damping=2.4",
                "structure.material_damping=0.0025"):
        assert key in sets, key
    assert any(c.id == "ctl_s4_torque_230" and not c.model_set for c in ev.CONTROLS)


def test_a_population_is_drawn_run_stored_resumed_and_reported(tmp_path):
    """Two plants of Section 6 (c = 100) around the model, one target: the draws seeded
    uniforms within the spread, one plant computed alone (as an interrupted run leaves it)
    and the other resumed on a one-worker LocalCluster, each row the plant's own supervised
    run judged on its record and analysis (recomputed here), the report's table and plot."""
    from sommer_twin.supervision.harness import run_supervised
    from sommer_twin.supervision.population import PopulationSpec, run_population, summarize_population
    from sommer_twin.supervision.verdicts import free_speeds
    from sommer_twin.sweep import read_results
    from sommer_twin.sweep.store import ResultStore
    from sommer_twin.sweep.tasks import evaluate_point

    spec = PopulationSpec.create(["third_kind_c100=140"], n=2, spread="20%", seed=3)
    assert spec.digest == PopulationSpec.create(["third_kind_c100=140"], n=2, spread=0.2, seed=3).digest
    assert spec.digest != PopulationSpec.create(["third_kind_c100=140"], n=2, spread=0.2, seed=4).digest
    grp = spec.groups[0]
    assert grp.parameters == ("k_m", "R", "c", "k_zeta", "lambda")  # the Jeffcott shaft has no e
    assert np.array_equal(grp.draws, np.random.default_rng([3, 0]).uniform(0.8, 1.2, (2, 5)))
    model = grp.model()
    assert grp.plant_set(1)[0] == f"drive.torque_constant={model.drive.torque_constant * grp.draws[1][0]!r}"
    out = tmp_path / "population"
    store = ResultStore(out, spec)
    store.check(False)
    store.open()
    store.write([evaluate_point(spec, spec.points()[0])])
    run, table = run_population(spec, out, workers=1, resume=True, progress=False)
    assert (run.stored_before, run.computed, run.mode) == (1, 1, "local cluster (1 workers)")
    rows = read_results(out).to_pylist()
    assert [(r["member"], r["target_rad_s"]) for r in rows] == [(0, 140.0), (1, 140.0)]
    for r in rows:
        plant = model.replace(grp.plant_set(r["member"]))
        again = run_supervised(model, 140.0, grp.duration, plant=plant, sensors=spec.sensors(r["member"]))
        verdict, _ = ev.control_verdict(plant, 140.0, again)
        assert r["plant_set"] == grp.plant_set(r["member"]) and r["supervisor_outcome"] == again.outcome
        assert r["final_mean_speed_rad_s"] == verdict.state.mean_speed and r["category"] == verdict.category
        assert r["outcome"] == ("passed" if verdict.passed else "not passed")
        assert r["reachable"] == free_speeds(plant, 140.0).reachable
        assert r["model_reachable"] == free_speeds(model, 140.0).reachable
    summary = summarize_population(rows)["third_kind_c100"]
    assert summary["runs"] == 2 and summary["reachable"] + summary["unreachable"] == 2
    assert summary["passed"] == sum(r["outcome"] == "passed" for r in rows)
    text = (out / "population.md").read_text()
    assert "| third_kind_c100 | 140 |" in text and "held at their nearest free speed" in text
    assert (out / "supervision.png").stat().st_size > 10_000
    done, _ = run_population(spec, out, workers=0, resume=True, progress=False)
    assert done.computed == 0 and done.stored_before == 2  # a finished population resumed computes nothing


def test_a_reached_claim_the_plant_does_not_bear_out_is_a_false_reached():
    """The population's 'false reached' counts the supervisor's claim against the plant's
    verdict: a rotor held at a target above its own threshold, captured there, is both left
    captured and a false `reached`; a refusal left captured is only the first."""
    from sommer_twin.supervision.population import summarize_population

    def row(sup, category, reachable=False):
        return {"scenario": "s", "category": category, "outcome": "not passed", "supervisor_outcome": sup,
                "reachable": reachable, "model_reachable": reachable}

    s = summarize_population([row("reached", "left captured"), row("refused", "left captured"),
                              row("reached", "reached", True)])["s"]
    assert (s["false_reached"], s["left_captured"], s["reached"]) == (1, 2, 1)


@pytest.mark.parametrize("extra, message", [
    ([], "--population needs --out DIR"),
    (["--out", "{out}", "--spread", "150%"], "--spread must be in (0, 100 %)"),
    (["--out", "{out}", "--population-scenario", "first_kind_torsional=230"], "a population varies"),
    (["--out", "{out}", "--population-scenario", "second_kind=abc"], "targets must be numbers"),
    (["--out", "{out}", "--only", "ctl_s5_130"], "--only do not apply"),
    (["--out", "{out}", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"], "omit it with --scheduler"),
])
def test_bad_population_input_is_one_line_exit_2(tmp_path, capsys, extra, message):
    from sommer_twin.cli import main

    out = tmp_path / "never"
    assert main(["evaluate", "--population", "2"] + [a.format(out=out) for a in extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert not out.exists()
