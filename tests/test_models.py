"""Element models against independent computations (no ROS)."""
import math

import numpy as np
import pytest

from sommer_twin.physics import (CardanParameters, JeffcottParameters, LateralRotorParameters,
                                 MotorParameters, get_model)
from sommer_twin.physics import cardan_driveline, jeffcott_shaft, lateral_rotor
from sommer_twin.physics.integrator import advance_motor, schedule_value
from sommer_twin.physics.motor import drive_array, motor_derivative
from sommer_twin.simulation.profiles import InputProfile
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.simulation.transient import simulate

RNG = np.random.default_rng(7)


def test_lateral_closed_form_equals_coupled_3x3_solve():
    """Eq. 8 solved as the full 3x3 system for x'', y'', theta'' at random states."""
    p = LateralRotorParameters(eccentricity=0.01, unbalance_phase=0.3)
    arr = p.to_array()
    m, ip, e, ph = p.disc_mass, p.polar_inertia, p.eccentricity, p.unbalance_phase
    a, b = p.coupling_arm, p.tilt_arm_squared
    for _ in range(20):
        s = RNG.normal(size=10) * np.array([1e-2] * 4 + [0.5] * 4 + [3.0, 50.0])
        torque = RNG.normal() * 2
        ds = np.zeros(10)
        lateral_rotor.derivative(0.0, s, torque, arr, ds)
        x, y, phx, phy, xd, yd, phxd, phyd, th, thd = s
        fx = -(2 * p.bearing_stiffness_x * x + a * p.bearing_stiffness_x * phy
               + (2 * p.bearing_damping_x + p.disc_damping) * xd + a * p.bearing_damping_x * phyd)
        fy = -(2 * p.bearing_stiffness_y * y - a * p.bearing_stiffness_y * phx
               + (2 * p.bearing_damping_y + p.disc_damping) * yd - a * p.bearing_damping_y * phxd)
        sn, cs = math.sin(th + ph), math.cos(th + ph)
        mat = np.array([[m, 0, -m * e * sn], [0, m, m * e * cs], [-m * e * sn, m * e * cs, ip + m * e * e]])
        rhs = np.array([fx + m * e * thd**2 * cs, fy + m * e * thd**2 * sn, torque - p.spin_damping * thd])
        xdd, ydd, thdd = np.linalg.solve(mat, rhs)
        assert ds[4] == pytest.approx(xdd, rel=1e-10, abs=1e-12)
        assert ds[5] == pytest.approx(ydd, rel=1e-10, abs=1e-12)
        assert ds[9] == pytest.approx(thdd, rel=1e-10, abs=1e-12)
        # the tilt equations match Eq. 2 with the gyroscopic term on theta_dot
        M, C, K = p.matrices(thd)
        q, qd = s[:4], s[4:8]
        qdd = np.linalg.solve(M, -C @ qd - K @ q)
        assert ds[6:8] == pytest.approx(qdd[2:4], rel=1e-10, abs=1e-12)


def test_jeffcott_load_torque_is_eq24_without_material_damping():
    p = JeffcottParameters()
    arr = p.to_array()
    for _ in range(10):
        s = RNG.normal(size=6) * np.array([1e-2, 1e-2, 0.3, 0.3, 5.0, 100.0])
        ds = np.zeros(6)
        load = jeffcott_shaft.derivative(0.0, s, 0.0, arr, ds)
        th = s[4]
        eta = s[0] * math.cos(th) + s[1] * math.sin(th)
        zeta = -s[0] * math.sin(th) + s[1] * math.cos(th)
        assert load == pytest.approx((p.stiffness_eta - p.stiffness_zeta) * eta * zeta, rel=1e-12)
        # Eq. 22: fixed-frame stiffness R k_s R^T
        ks, dk = p.mean_stiffness, p.deviatoric_stiffness
        xdd = -(p.external_damping * s[2] + (ks + dk * math.cos(2 * th)) * s[0] + dk * math.sin(2 * th) * s[1]) / p.disc_mass
        assert ds[2] == pytest.approx(xdd, rel=1e-10)


def test_jeffcott_energy_conserved_without_damping():
    """c = 0, lambda = 0, no drive torque: whirl + spin energy is an invariant."""
    p = JeffcottParameters(external_damping=0.0)
    run = get_model("jeffcott_shaft").kernels.run
    s0 = np.array([0.01, -0.004, 0.05, 0.1, 0.2, 100.0, 0.0])

    def energy(s):
        th = s[4]
        eta = s[0] * math.cos(th) + s[1] * math.sin(th)
        zeta = -s[0] * math.sin(th) + s[1] * math.cos(th)
        return (0.5 * p.disc_mass * (s[2] ** 2 + s[3] ** 2) + 0.5 * p.spin_inertia * s[5] ** 2
                + 0.5 * p.stiffness_eta * eta**2 + 0.5 * p.stiffness_zeta * zeta**2)

    t, s, *_ , n, status = run(s0, 0.0, 1e-5, 100000, 1000, np.array([0.0]), np.array([0.0]), p.to_array(),
                               drive_array(None))
    assert status == 0
    e = [energy(s[k]) for k in range(n)]
    assert max(abs(v - e[0]) for v in e) < 1e-8 * e[0]


def test_material_damping_dissipates_and_loads_the_drive():
    """Rotating-frame damping: the net power into the shaft equals the spin power loss."""
    p = JeffcottParameters(material_damping=0.002, external_damping=0.0)
    s = np.array([0.01, 0.003, -0.2, 0.4, 0.7, 140.0])
    ds = np.zeros(6)
    load = jeffcott_shaft.derivative(0.0, s, 0.0, p.to_array(), ds)
    th, w = s[4], s[5]
    eta = s[0] * math.cos(th) + s[1] * math.sin(th)
    zeta = -s[0] * math.sin(th) + s[1] * math.cos(th)
    er = s[2] * math.cos(th) + s[3] * math.sin(th) + w * zeta
    zr = -s[2] * math.sin(th) + s[3] * math.cos(th) - w * eta
    # d/dt (whirl KE + strain energy) + spin power loss = -dissipation (lambda k v_rot^2)
    dke = p.disc_mass * (s[2] * ds[2] + s[3] * ds[3])
    dpe = p.stiffness_eta * eta * er + p.stiffness_zeta * zeta * zr
    spin_power = load * w
    dissipation = p.material_damping * (p.stiffness_eta * er**2 + p.stiffness_zeta * zr**2)
    assert dke + dpe - spin_power == pytest.approx(-dissipation, rel=1e-9)


def test_cardan_speed_ratio_mean_is_one_and_bounds():
    cb, sb2 = math.cos(1.0), math.sin(1.0) ** 2
    th = np.linspace(0, 2 * np.pi, 20001)[:-1]
    g = np.array([cardan_driveline.speed_ratio(cb, sb2, v) for v in th])
    assert g.mean() == pytest.approx(1.0, rel=1e-9)  # a_0 / 2 = 1 (Eq. 18)
    assert g.min() == pytest.approx(math.cos(1.0)) and g.max() == pytest.approx(1 / math.cos(1.0))


def test_cardan_straight_line_oscillates_at_omega_n0():
    """beta = 0: free twist oscillation at sqrt(k_t (1/J_m + 1/J_d)) = 176.21 rad/s."""
    p = CardanParameters(joint_angle=0.0, material_damping=0.0, load_damping=0.0)
    assert p.natural_frequency == pytest.approx(176.21, abs=0.01)
    run = get_model("cardan_driveline").kernels.run
    s0 = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    t, s, *_, n, status = run(s0, 0.0, 1e-5, 200000, 1, np.array([0.0]), np.array([0.0]), p.to_array(), drive_array(None))
    twist = s[:n, 4]
    crossings = np.nonzero(np.diff(np.sign(twist)) > 0)[0]
    period = np.mean(np.diff(t[crossings]))
    assert 2 * np.pi / period == pytest.approx(p.natural_frequency, rel=1e-3)


def test_motor_circuits():
    static = drive_array(MotorParameters(0.5, 5.0, 0.0))
    di, torque = motor_derivative(static, 123.0, 60.0, 100.0)
    assert di == 0.0 and torque == pytest.approx(0.5 * (60 - 50) / 5)
    ind = drive_array(MotorParameters(0.5, 5.0, 0.01))
    di, torque = motor_derivative(ind, 1.0, 60.0, 100.0)
    assert di == pytest.approx((60 - 50 - 5) / 0.01) and torque == 0.5
    # armature current relaxes to (V - k_m w)/R with time constant L/R
    i, tq = advance_motor(0.0, 0.0, 1e-5, 2000, np.array([0.0]), np.array([60.0]), 100.0, 0.0, 0.0, ind)
    assert i == pytest.approx(2.0 * (1 - math.exp(-0.02 / 0.002)), rel=1e-6)


def test_schedule_steps_and_ramps():
    prof = InputProfile.ramp(50.0, 4000.0, hold=40.0, back_to=0.0)
    for t, v in [(0, 0), (40, 2000), (80, 4000), (100, 4000), (160, 2000), (300, 0)]:
        assert schedule_value(prof.times, prof.values, float(t)) == pytest.approx(v)
    step = InputProfile.step(100.0, 60.0, at=1.0)
    assert schedule_value(step.times, step.values, 0.999) == 100.0
    assert schedule_value(step.times, step.values, 1.0) == 60.0


def test_split_kernels_follow_polynomial_inputs():
    """advance_structure with a quadratic torque equals the monolithic kernel driven by
    the same torque as a finely sampled schedule (torque source)."""
    sc = load_scenario("first_kind_torsional")
    _, advance_structure, _ = sc.model.kernels
    run = sc.model.kernels.run
    ps = sc.structure.to_array()
    c0, c1, c2 = 300.0, 50.0, -20.0
    s = sc.initial_state()[:-1].copy()
    advance_structure(s, 0.0, 1e-4, 10000, c0, c1, c2, 0.0, 0.0, ps)
    t = np.linspace(0.0, 1.0, 100001)
    _, rec, *_, n, _ = run(sc.initial_state(), 0.0, 1e-4, 10000, 10000, t, c0 + c1 * t + c2 * t * t, ps,
                           drive_array(None))
    assert s == pytest.approx(rec[n - 1, :-1], rel=1e-7, abs=1e-9)
