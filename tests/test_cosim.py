"""Co-simulation (split motor / structure stepping, the node protocol) against the
monolithic kernel: the coupling scheme's fidelity, without ROS."""
from functools import lru_cache

import numpy as np
import pytest

from sommer_twin.cosim.run import cosimulate
from sommer_twin.cosim.steppers import ExchangeClock, Extrapolator, MotorStepper, StructureStepper
from sommer_twin.cosim.voltage import SupplyLimits, VoltageSupply
from sommer_twin.physics import ParameterError
from sommer_twin.simulation.profiles import InputProfile
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.simulation.threshold import escape_threshold
from sommer_twin.simulation.transient import simulate

# (scenario, overrides, bracket, duration): escape thresholds checked within 0.5 %
THRESHOLDS = [
    ("second_kind", [], (82.0, 84.0), 40.0),
    ("third_kind_c100", [], (68.5, 71.0), 40.0),
    ("first_kind_torsional", [], (740.0, 790.0), 40.0),
    ("first_kind_torsional", ["drive.kind=motor"], (2400.0, 2500.0), 60.0),
    ("first_kind_torsional", ["drive.kind=motor"], (1300.0, 1400.0), 60.0),
    ("first_kind_lateral", [], (44.6, 44.9), 300.0),
]




@lru_cache(maxsize=None)
def monolithic_threshold(name, overrides, bracket, duration):
    """The monolithic kernel's escape threshold of a THRESHOLDS case, bisected to 1e-4 of
    its bracket's low end (computed once per test session: several tests bracket it)."""
    sc = load_scenario(name, list(overrides))
    return escape_threshold(sc, *bracket, tol=bracket[0] * 1e-4, duration=duration)


@pytest.mark.parametrize("name, overrides, bracket, duration", THRESHOLDS,
                         ids=[f"{t[0]}{'-motor' if t[1] else ''}-{t[2][0]:g}" for t in THRESHOLDS])
def test_cosimulated_threshold_within_half_percent(name, overrides, bracket, duration):
    sc = load_scenario(name, overrides)
    mono = monolithic_threshold(name, tuple(overrides), bracket, duration)
    below = cosimulate(sc, mono.threshold * 0.995, duration=duration).summary()
    above = cosimulate(sc, mono.threshold * 1.005, duration=duration).summary()
    assert below.captured, f"co-sim escapes at -0.5 % of {mono.threshold:.3f}"
    assert not above.captured, f"co-sim captured at +0.5 % of {mono.threshold:.3f}"
    # and the post-escape mean speed agrees too
    ref = simulate(sc, mono.threshold * 1.005, duration=duration).summary()
    assert above.mean_speed == pytest.approx(ref.mean_speed, rel=5e-3)


@pytest.mark.parametrize("name, command", [
    ("second_kind", 40.0), ("second_kind", 60.0), ("second_kind_kappa04", 40.0), ("third_kind", 100.0),
    ("third_kind_c100", 80.0), ("first_kind_torsional", 300.0), ("first_kind_torsional", 540.0),
])
def test_cosimulated_mean_speed_within_half_percent(name, command):
    sc = load_scenario(name)
    a = simulate(sc, command, duration=40.0).summary()
    b = cosimulate(sc, command, duration=40.0).summary()
    assert b.mean_speed == pytest.approx(a.mean_speed, rel=5e-3)
    assert b.captured == a.captured


def test_zero_order_hold_is_worse_than_the_chosen_scheme():
    """The documented reason for quadratic extrapolation of the torque: ZOH drifts
    (motor-driven Zone A, the extrapolated coupling at 1 kHz)."""
    sc = load_scenario("first_kind_torsional", ["drive.kind=motor"])
    mono = escape_threshold(sc, 1300.0, 1400.0, tol=0.2, duration=60.0)
    v = mono.threshold * 1.004
    old = dict(duration=60.0, exchange_rate_hz=1000.0, coupling="extrapolated")
    assert not cosimulate(sc, v, extrapolation_order=2, **old).summary().captured
    assert cosimulate(sc, v, extrapolation_order=0, **old).summary().captured


@pytest.mark.parametrize("rate, coupling", [(1000.0, "extrapolated"), (250.0, "armature")])
def test_motor_ramp_shows_the_five_zones_when_cosimulated(rate, coupling):
    """Fig. 13's ramp (at 250 Hz the torque extrapolation loses zone A; the armature
    coupling, whose voltage extrapolation is exact inside a ramp, keeps all five)."""
    from sommer_twin.reproduce.transients import cardan_zones

    sc = load_scenario("first_kind_torsional", ["drive.kind=motor"])
    res = cosimulate(sc, InputProfile.ramp(50.0, 4000.0, hold=40.0, back_to=0.0), duration=200.0,
                     exchange_rate_hz=rate, coupling=coupling)
    zones = cardan_zones(res, sc.structure.natural_frequency)
    assert all(zones[z] is not None for z in ("A", "B1", "B2", "C", "D"))
    times = [zones[z].time for z in ("A", "B1", "B2", "C", "D")]
    assert times == sorted(times)


def test_extrapolator_orders():
    e = Extrapolator(2, 1.0)
    for t in (0.0, 1.0, 2.0):
        e.push(3.0 + 2.0 * t - 0.5 * t * t)
    # quadratic through the last three samples, in tau = t - 2
    v0, rate, curv = e.coefficients()
    assert (v0, rate, curv) == pytest.approx((3.0 + 4.0 - 2.0, 2.0 - 2.0, -0.5))
    lin = Extrapolator(1, 1.0)
    lin.push(1.0)
    assert lin.coefficients() == (1.0, 0.0, 0.0)  # start-up: a hold
    lin.push(3.0)
    assert lin.coefficients() == (3.0, 2.0, 0.0)
    with pytest.raises(ParameterError):
        Extrapolator(3, 1.0)


def test_exchange_clock_validation():
    assert ExchangeClock.from_rate(1000).period_ns == 1_000_000
    for bad in (0, -5, float("nan"), 3.0e6, 7.0):
        with pytest.raises(ParameterError):
            ExchangeClock.from_rate(bad)


def test_voltage_supply_limits_and_rejections():
    s = VoltageSupply(SupplyLimits(max_voltage=100.0, max_slew_v_per_s=1000.0))
    assert s.start(0.0) == 0.0
    assert not s.command(float("nan"), "motor/voltage_cmd", 0.0)
    assert "motor/voltage_cmd" in s.warnings[-1] and "non-finite" in s.warnings[-1]
    assert s.command(150.0, "motor/voltage_cmd", 0.0)
    assert "max_voltage" in s.warnings[-1]
    assert s.target(1.0) == 100.0
    applied = [s.advance(0.001 * (k + 1), 0.001) for k in range(200)]
    assert applied[0] == pytest.approx(1.0)  # 1000 V/s for 1 ms
    assert "max_slew_v_per_s" in s.warnings[-1]
    assert applied[-1] == 100.0
    assert not s.profile([0.0, 1.0, 0.5], "motor/voltage_profile", 0.2)
    assert s.profile([0.0, 100.0, 1.0, 50.0], "motor/voltage_profile", 0.2)
    assert s.target(0.7) == pytest.approx(75.0)


def test_divergence_keeps_the_last_good_state():
    from sommer_twin.cosim.steppers import MotorSample, SimulationDiverged, StructureStepper

    sc = load_scenario("second_kind", ["simulation.whirl_limit=0.2"])
    clock = ExchangeClock.from_rate(1000)
    rotor = StructureStepper(sc, clock, coupling="extrapolated")
    rotor.state[0] = 0.19999  # just inside the limit, moving outwards
    rotor.state[2] = 50.0
    good = rotor.state.copy()
    with pytest.raises(SimulationDiverged, match="whirl_limit"):
        rotor.step(0, MotorSample(0, 0.0, 0.0, 0.0, 0.0, 0.0, 60.0, 0.0))
    assert np.array_equal(rotor.state, good) and rotor.k == 0
    rotor.state[1] = float("nan")
    with pytest.raises(SimulationDiverged, match="non-finite"):
        rotor.step(0, MotorSample(0, 0.0, 0.0, 0.0, 0.0, 0.0, 60.0, 0.0))


def test_motor_divergence_raises_and_keeps_the_last_good_state():
    """Both steppers keep one contract: a non-finite armature state raises, k stays."""
    from sommer_twin.cosim.steppers import MotorStepper, ShaftSample, SimulationDiverged

    sc = load_scenario("second_kind")
    clock = ExchangeClock.from_rate(1000)
    motor = MotorStepper(sc, clock)
    motor.supply.schedule([0.0], [60.0])
    first = motor.start()
    sample = motor.step(0, ShaftSample(0, 0.0, 0.0))
    assert sample.k == 1 and np.isfinite(sample.current)
    with pytest.raises(SimulationDiverged, match="armature"):
        motor.step(1, ShaftSample(1, 0.001, float("inf")))
    assert motor.k == 1 and motor.sample() == sample and first.k == 0
    # and the plain co-simulation loop stops on it like the node does
    res = cosimulate(sc.replace(["initial.spin_speed=1e308", "drive.inductance=1e-9"]), 60.0, duration=0.01)
    assert res.status == 1 and np.all(np.isfinite(res.states))


def test_extrapolator_undoes_a_push_exactly():
    """A failed step forgets its value and gets back the one the push dropped."""
    e = Extrapolator(2, 1e-3)
    for v in (1.0, 4.0, 9.0):
        e.push(v)
    before = e.coefficients()
    e.push(16.0)
    assert e.history == [16.0, 9.0, 4.0]
    e.pop()
    assert e.history == [9.0, 4.0, 1.0] and e.coefficients() == before
    with pytest.raises(IndexError):
        e.pop()  # one undo per push
    short = Extrapolator(2, 1e-3)
    short.push(2.0)
    short.pop()
    assert short.history == []


def test_supply_target_is_the_schedule_kernels_value_everywhere():
    """The held ends are read in Python, the ramps by the kernel: bit for bit the kernel's value."""
    from sommer_twin.physics.integrator import schedule_value

    s = VoltageSupply(SupplyLimits(max_voltage=1e4, max_slew_v_per_s=1e9))
    s.schedule([0.5, 1.0, 1.0, 2.0], [10.0, 30.0, 50.0, -20.0])
    times = np.concatenate([np.linspace(-1.0, 3.0, 4001), [0.5, 1.0, 2.0, np.nextafter(2.0, 3.0)]])
    for t in times:
        assert s.target(t) == schedule_value(s._times, s._values, float(t)), t
    s.command(42.0, "test", 1.5)  # a new schedule is seen at once
    assert s.target(1.0) == 42.0 and s.target(9.0) == 42.0
    s.set_limits(SupplyLimits(max_voltage=40.0, max_slew_v_per_s=1e9))  # new values only
    assert s.target(9.0) == 40.0


@pytest.mark.parametrize("coupling", ["armature", "extrapolated"])
def test_rotor_sample_topic_arrays_are_the_models_of_its_state(coupling):
    """The rotor's topic arrays, derived when asked, are those of the full state and its rate."""
    for name in ("second_kind", "first_kind_lateral", "first_kind_torsional"):
        sc = load_scenario(name)
        clock = ExchangeClock.from_rate(1000)
        from sommer_twin.cosim.steppers import MotorStepper, StructureStepper

        motor, rotor = MotorStepper(sc, clock), StructureStepper(sc, clock, coupling=coupling)
        motor.supply.schedule([0.0], [sc.command])
        m, r = motor.start(), rotor.start()
        for k in range(50):
            m, r = motor.step(k, r), rotor.step(k, m)
        model, s = sc.model, np.array(r.state)
        ds = np.zeros_like(s)
        load = model.derivative(0.0, s, 0.0, sc.structure.to_array(), ds)
        pos, vel, eff = r.joint_state()
        assert pos == tuple(float(s[a]) for a, _ in model.spin_joint_index)
        assert vel == tuple(float(s[w]) for _, w in model.spin_joint_index) and r.shaft_speed == vel[0]
        assert eff == tuple(float(e) for e in model.joint_efforts(s, load, sc.structure)) and r.load_torque == load
        assert r.whirl_state() == (tuple(float(s[i]) for i in model.whirl_index),
                                   tuple(float(ds[i]) for i in model.whirl_index))
        assert (r.joint_position, r.joint_velocity, r.joint_effort) == (pos, vel, eff)
        assert model.joint_state(s, load, sc.structure) == (pos, vel, eff)  # arrays are read as floats too
        assert r.whirl_magnitude == float(model.whirl_magnitude(s))


# -- the armature coupling (issue 25): the structure integrates the drive's circuit ------------------
#: (THRESHOLDS index, exchange rate Hz, relative bracket): the cases the torque extrapolation loses
#: at 250 Hz (Section 5 +0.66 %, Zone A -1.8 %, Zone B beyond 3 %) and the hardest at 100 Hz
ARMATURE_THRESHOLDS = [(0, 250.0, 1e-3), (4, 250.0, 1e-3), (3, 250.0, 1e-3), (3, 100.0, 3e-3)]


@pytest.mark.parametrize("index, rate, margin", ARMATURE_THRESHOLDS,
                         ids=[f"{THRESHOLDS[i][0]}{'-motor' if THRESHOLDS[i][1] else ''}-{THRESHOLDS[i][2][0]:g}"
                              f"-{r:g}Hz" for i, r, _ in ARMATURE_THRESHOLDS])
def test_armature_coupling_threshold_at_low_exchange_rates(index, rate, margin):
    """At 250 Hz the armature coupling holds the monolithic escape threshold within 0.1 %
    (0.3 % at 100 Hz), where the torque extrapolation is 0.66 % to beyond 3 % off."""
    name, overrides, bracket, duration = THRESHOLDS[index]
    sc = load_scenario(name, overrides)
    mono = monolithic_threshold(name, tuple(overrides), bracket, duration)
    below = cosimulate(sc, mono.threshold * (1 - margin), duration=duration, exchange_rate_hz=rate,
                       coupling="armature").summary()
    above = cosimulate(sc, mono.threshold * (1 + margin), duration=duration, exchange_rate_hz=rate,
                       coupling="armature").summary()
    assert below.captured, f"co-sim escapes at -{margin:.1%} of {mono.threshold:.3f}"
    assert not above.captured, f"co-sim captured at +{margin:.1%} of {mono.threshold:.3f}"
    ref = simulate(sc, mono.threshold * (1 + margin), duration=duration).summary()
    assert above.mean_speed == pytest.approx(ref.mean_speed, rel=1e-3)


@pytest.mark.parametrize("name, overrides, command", [
    ("second_kind", [], 83.1), ("third_kind_c100", [], 70.0), ("first_kind_torsional", ["drive.kind=motor"], 1330.0),
    ("first_kind_torsional", [], 770.0), ("first_kind_lateral", [], 44.7),
])
def test_armature_coupling_is_the_monolithic_kernel_under_a_constant_command(name, overrides, command):
    """Under a constant voltage (or torque) the extrapolated command is that constant
    exactly, and the structure's step is the monolithic RK4's arithmetic: the record equals
    the monolithic kernel's at every exchange instant, bit for bit, at any exchange rate
    that is a whole number of time steps (the inductive, static and torque drives)."""
    sc = load_scenario(name, overrides)
    mono = simulate(sc, command, duration=2.0)
    for rate in (250.0, 100.0):
        res = cosimulate(sc, command, duration=2.0, exchange_rate_hz=rate, coupling="armature")
        at = np.searchsorted(mono.time, res.time - 1e-9)
        assert np.allclose(mono.time[at], res.time, rtol=0.0, atol=1e-12)
        assert np.array_equal(res.states, mono.states[at])
        assert np.array_equal(res.drive_torque, mono.drive_torque[at])
        assert np.array_equal(res.load_torque, mono.load_torque[at])
    if sc.drive is not None:  # the torque extrapolation is not (for a torque source it is exact too)
        old = cosimulate(sc, command, duration=2.0, exchange_rate_hz=250.0, coupling="extrapolated")
        assert not np.array_equal(old.states, mono.states[np.searchsorted(mono.time, old.time - 1e-9)])


def test_armature_coupling_settles_after_a_command_step():
    """A command landing between two exchanges is the one thing the structure cannot know
    in time (Jacobi): the voltage it extrapolates over that interval and the next is off.
    The speed error is a transient of those intervals (the torque extrapolation's is the
    same size) and is gone once the voltage holds again: the extrapolation reproduces a
    constant, and the errors of the two intervals cancel in the charge they carry.  The
    monolithic reference gets the supply's own voltage, linear over the interval the
    command lands in; 30 -> 40 V keeps Section 5 below its zone (80 rad/s at the end)."""
    sc = load_scenario("second_kind")
    rate = 250.0
    profile = InputProfile.from_points([(0.0, 30.0), (3.0, 30.0), (3.0 + 1.0 / rate, 40.0)])
    mono = simulate(sc, profile, duration=6.0)
    res = cosimulate(sc, profile, duration=6.0, exchange_rate_hz=rate, coupling="armature")
    error = np.abs(res.reported_speed - np.interp(res.time, mono.time, mono.reported_speed))
    t = res.time
    assert np.max(error[t < 3.0]) < 1e-9  # before the step: the monolithic kernel (up to the interpolation)
    assert 1e-3 < np.max(error[t >= 3.0]) < 0.1  # rad/s: one interval's voltage, 4 ms of 10 V
    assert np.max(error[t >= 4.0]) < 1e-4
    assert res.reported_speed[-1] == pytest.approx(80.0, abs=0.05)  # rad/s: V / k_m, the step taken


def test_armature_rotor_resumes_from_its_state_and_current():
    """A rotor resuming exchange k from its state and armature current (what its sample
    holds) and the motor's two samples before k steps on exactly as the one that ran."""
    sc = load_scenario("first_kind_torsional", ["drive.kind=motor"])
    clock = ExchangeClock.from_rate(250.0)
    motor, rotor = MotorStepper(sc, clock), StructureStepper(sc, clock, coupling="armature")
    motor.supply.schedule([0.0, 0.2], [0.0, 1330.0])  # a ramp: the voltage extrapolation matters
    m, r = motor.start(), rotor.start()
    motors, rotors = [m], [r]
    for k in range(60):
        m, r = motor.step(k, r), rotor.step(k, m)
        motors.append(m)
        rotors.append(r)
    k = 30
    own = rotors[k]
    fresh = StructureStepper(sc, clock, coupling="armature")
    back = fresh.resume(k, list(own.state) + [own.armature_current], motors[k - 2:k])
    assert (back.state, back.state_rate, back.load_torque, back.armature_current) == \
        (own.state, own.state_rate, own.load_torque, own.armature_current)
    for j in range(k, 60):
        got = fresh.step(j, motors[j])
        assert (got.state, got.armature_current, got.load_torque) == \
            (rotors[j + 1].state, rotors[j + 1].armature_current, rotors[j + 1].load_torque)
    with pytest.raises(ValueError, match="armature current"):
        StructureStepper(sc, clock, coupling="armature").resume(k, own.state, motors[k - 2:k])
    assert np.isnan(StructureStepper(sc, clock, coupling="extrapolated").start().armature_current)  # no drive state


def test_armature_divergence_keeps_the_last_good_state():
    from sommer_twin.cosim.steppers import MotorSample, SimulationDiverged

    sc = load_scenario("second_kind", ["simulation.whirl_limit=0.2"])
    rotor = StructureStepper(sc, ExchangeClock.from_rate(250.0), coupling="armature")
    rotor.state[0] = 0.19999  # just inside the limit, moving outwards
    rotor.state[2] = 50.0
    rotor.drive_state[-1] = 3.0
    good = rotor.drive_state.copy()
    with pytest.raises(SimulationDiverged, match="whirl_limit"):
        rotor.step(0, MotorSample(0, 0.0, 0.0, 0.0, 0.0, 0.0, 60.0, 0.0))
    assert np.array_equal(rotor.drive_state, good) and rotor.k == 0 and rotor._voltage.history == []
    rotor.drive_state[-1] = float("nan")
    with pytest.raises(SimulationDiverged, match="non-finite"):
        rotor.step(0, MotorSample(0, 0.0, 0.0, 0.0, 0.0, 0.0, 60.0, 0.0))


def test_coupling_is_checked():
    sc = load_scenario("second_kind")
    with pytest.raises(ParameterError, match="coupling must be one of"):
        StructureStepper(sc, ExchangeClock.from_rate(1000), coupling="gauss-seidel")
    with pytest.raises(ParameterError, match="coupling"):
        cosimulate(sc, 60.0, duration=0.01, coupling="")


def test_difference_coefficients_are_the_same_polynomial_and_exact_for_constants():
    e = Extrapolator(2, 2e-3)
    for t in (0.0, 1.0, 2.0):
        e.push(3.0 + 2.0 * t - 0.5 * t * t)
    assert e.difference_coefficients() == pytest.approx(e.coefficients(), rel=1e-12)
    for order in (0, 1, 2):
        for value in (44.7, 83.1, 1322.3, -0.1):
            c = Extrapolator(order, 4e-3)
            for _ in range(3):
                c.push(value)
                assert c.difference_coefficients() == (value, 0.0, 0.0)


def test_drive_rates_are_the_motor_derivative_bit_for_bit():
    """The armature coupling's kernels take the drive kind as a constant; their drive
    arithmetic must stay the circuit's own (Eq. 3/17/25), operation for operation."""
    from sommer_twin.physics.integrator import drive_rates
    from sommer_twin.physics.motor import MotorParameters, drive_array, motor_derivative

    rng = np.random.default_rng(25)
    for drive in (None, MotorParameters(0.497, 4.97, 0.0), MotorParameters(5.0, 10.0, 0.01), MotorParameters()):
        pd = drive_array(drive)
        for current, command, speed in rng.normal(0.0, 100.0, size=(200, 3)):
            assert drive_rates(int(pd[0]), pd, current, command, speed) == motor_derivative(pd, current, command, speed)


# -- the defaults and the record between exchanges (issue 25, item 2) ------------------------------
def test_the_plain_loop_defaults_to_the_armature_coupling_at_250_hz():
    """The nodes' defaults (docs/timing.md, "Rates"): the same record as asking for them."""
    from sommer_twin.cosim.steppers import DEFAULT_COUPLING, DEFAULT_EXCHANGE_RATE_HZ
    from sommer_twin.interface.parameters import parameter_spec

    assert (DEFAULT_COUPLING, DEFAULT_EXCHANGE_RATE_HZ) == ("armature", 250.0)
    assert parameter_spec("rotor_node", "exchange_rate_hz").default == DEFAULT_EXCHANGE_RATE_HZ
    assert parameter_spec("rotor_node", "coupling").default == DEFAULT_COUPLING
    sc = load_scenario("second_kind")
    a = cosimulate(sc, 60.0, duration=0.5)
    b = cosimulate(sc, 60.0, duration=0.5, exchange_rate_hz=250.0, coupling="armature")
    assert a.time.size == 126 and np.array_equal(a.states, b.states) and np.array_equal(a.command, b.command)


@pytest.mark.parametrize("name, overrides, command", [
    ("second_kind", [], 60.0), ("first_kind_torsional", ["drive.kind=motor"], 1330.0),
    ("first_kind_torsional", [], 770.0),
])
def test_the_1_khz_record_at_250_hz_is_the_integrations_own_states(name, overrides, command):
    """state_rate_hz = 4 x the exchange: the exchange instants are those of the run without
    the record, bit for bit, and the instants between them are the RK4 sub-step states --
    under a constant command, in the armature coupling, the monolithic kernel's own 1 kHz
    record, bit for bit (an interpolation would not be)."""
    sc = load_scenario(name, overrides)
    plain = cosimulate(sc, command, duration=2.0)
    record = cosimulate(sc, command, duration=2.0, state_rate_hz=1000.0)
    assert record.time.size == 2001 and np.array_equal(np.round(record.time * 1e9), np.arange(2001) * 1e6)
    for field in ("time", "states", "command", "drive_torque", "load_torque"):
        assert np.array_equal(getattr(record, field)[::4], getattr(plain, field)), field
    mono = simulate(sc, command, duration=2.0)
    assert mono.time.size == 2001
    assert np.array_equal(record.states, mono.states)
    assert np.array_equal(record.drive_torque, mono.drive_torque) and np.array_equal(record.load_torque, mono.load_torque)
    between = np.arange(2001) % 4 != 0
    halfway = np.interp(record.time, plain.time, plain.states[:, sc.model.spin_index])
    assert not np.array_equal(halfway[between], record.states[between, sc.model.spin_index])


def test_the_record_between_exchanges_in_a_ramp_and_in_the_extrapolated_coupling():
    """Inside a ramp and in the torque extrapolation too the exchange instants do not
    depend on the record, and the motor's between instants are its own integration's."""
    sc = load_scenario("first_kind_torsional", ["drive.kind=motor"])
    ramp = InputProfile.ramp(50.0, 1400.0)
    for coupling in ("armature", "extrapolated"):
        plain = cosimulate(sc, ramp, duration=3.0, coupling=coupling)
        record = cosimulate(sc, ramp, duration=3.0, coupling=coupling, state_rate_hz=500.0)
        assert np.array_equal(record.states[::2], plain.states) and np.array_equal(record.command[::2], plain.command)
        mono = simulate(sc, ramp, duration=3.0)  # a 1 kHz record: the between instants are its 2 + 4 j ms
        speed, at = sc.model.spin_index, slice(2, None, 4)
        assert np.array_equal(np.round(record.time[1::2] * 1e9), np.round(mono.time[at] * 1e9))
        assert np.max(np.abs(record.states[1::2, speed] - mono.states[at, speed])) < 0.5  # rad/s, fidelity
        assert np.allclose(record.command[1::2], mono.command[at], rtol=1e-12, atol=1e-9)  # V: the ramp


def test_record_and_clock_rates_are_checked():
    clock = ExchangeClock.from_rate(250.0)
    assert (clock.records(0.0), clock.records(250.0), clock.records(1000.0)) == (1, 1, 4)
    assert (clock.clock_exchanges(50.0), clock.clock_exchanges(125.0), clock.clock_exchanges(250.0)) == (5, 2, 1)
    for bad in (100.0, 300.0, -250.0, float("nan")):
        with pytest.raises(ParameterError, match="state_rate_hz must be 0"):
            clock.records(bad)
    for bad in (100.0, 500.0, 0.0, float("inf")):
        with pytest.raises(ParameterError, match="clock_rate_hz must divide"):
            clock.clock_exchanges(bad)
    with pytest.raises(ParameterError, match="state_rate_hz must be 0"):
        clock.records(750.0)  # 3 instants 4/3 ms apart: not whole nanoseconds
    sc = load_scenario("second_kind")  # 20 RK4 steps of 0.2 ms per 4 ms interval: 3 or 8 record instants are off them
    with pytest.raises(ParameterError, match="do not fall on its 20 RK4 steps"):
        StructureStepper(sc, clock, records_per_exchange=3)
    with pytest.raises(ParameterError, match="do not fall on its 20 RK4 steps"):
        cosimulate(sc, 60.0, duration=0.1, state_rate_hz=2000.0)
