"""Compiled fixed-step RK4 kernels: monolithic and split (co-simulation) stepping.

Every structure module provides ``derivative(t, s, drive_torque, p, ds) -> load_torque``
and every drive is :func:`~sommer_twin.physics.motor.motor_derivative`.  This module
composes them into numba-compiled kernels:

``run``
    Monolithic integration of structure + drive.  The composite state is the structure
    state followed by the armature current.  The drive input (voltage in V, or torque
    in N·m for a torque source) is a piecewise-linear schedule evaluated at every RK4
    stage, so ramps and steps are integrated exactly as specified.

``advance_structure`` / ``advance_motor``
    The same equations split into two subsystems, for separate motor and rotor nodes
    that exchange coupling variables every ``exchange`` seconds.  Each advances its own
    state over one exchange interval with sub-steps, taking its peer's variable as a
    polynomial in time (``value0 + rate (t - t0) + curvature (t - t0)^2``: zero-order
    hold, linear or quadratic extrapolation).  The structure side also accepts a
    *drive admittance* G in N·m·s so that the drive torque seen inside the interval is
    ``T0 + T_rate (t - t0) - G (omega - omega0)``: for the static motor G = k_m^2/R_m
    makes the split exact.

``advance_coupled``
    The structure side of the *armature coupling*: one exchange interval of the
    structure together with the drive's own equation (Eq. 17/25, or Eq. 3 for the
    static circuit), in the monolithic state layout (structure states, then the armature
    current), under the terminal voltage as a polynomial in time -- the monolithic
    kernel's arithmetic over one interval, with the voltage exchanged instead of the
    torque (see :mod:`sommer_twin.cosim.steppers`).  One entry point per structure and
    drive kind (:func:`coupled_kernel_for`).

Why numba: the node set steps these models every millisecond and threshold searches
need hundreds of transients; a compiled RK4 is many times faster than ``solve_ivp``
(``bench/bench_kernel.py`` prints by how much).

Why module-level kernels with a model id: numba caches compiled code on disk only for
module-level functions, not for closures.  ``run`` and ``advance_structure`` therefore
take ``(model, n, spin)`` -- the structure's index in :data:`STRUCTURES`, its number of
states and the index of its spin speed -- and :func:`structure_derivative` dispatches
on ``model`` to that module's ``derivative``.  Every process (CLI call, node, Dask
worker) then loads the kernels from the cache in ~0.1 s instead of compiling them for
seconds (see :mod:`.compile` for how the cache follows edits of the structure files).
:func:`kernels_for` binds the three leading arguments, so callers keep the
per-structure signatures.  The arithmetic is unchanged, operation for operation, from
the earlier per-structure closures: results are bit-for-bit the same.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from . import cardan_driveline, jeffcott_shaft, lateral_rotor, motor
from .compile import kernel
from .motor import INDUCTIVE_MOTOR, STATIC_MOTOR, TORQUE_SOURCE, motor_derivative, steady_current

__all__ = [
    "schedule_value", "Kernels", "kernels_for", "make_kernels", "model_id", "generic_run", "generic_advance_structure",
    "advance_motor", "advance_motor_linear", "drive_rates", "generic_advance_coupled", "coupled_kernel_for",
    "STRUCTURES", "STATUS_OK", "STATUS_NONFINITE",
]

STATUS_OK = 0
STATUS_NONFINITE = 1


@kernel
def schedule_value(times, values, t):
    """Piecewise-linear schedule value at ``t`` (held constant outside its span).

    Repeated times encode steps: at the repeated instant the later value applies.
    """
    n = times.shape[0]
    if n == 1 or t <= times[0]:
        return values[0]
    if t >= times[n - 1]:
        return values[n - 1]
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if times[mid] <= t:
            lo = mid
        else:
            hi = mid
    span = times[hi] - times[lo]
    if span <= 0.0:
        return values[hi]
    return values[lo] + (values[hi] - values[lo]) * (t - times[lo]) / span


# -- structure dispatch --------------------------------------------------------------
#: the structure modules with compiled kernels; a model's id is its index here
STRUCTURES = (lateral_rotor, cardan_driveline, jeffcott_shaft)
LATERAL_ROTOR = 0
CARDAN_DRIVELINE = 1
JEFFCOTT_SHAFT = 2

_DEPENDS = (motor, lateral_rotor, cardan_driveline, jeffcott_shaft)


def model_id(module) -> int:
    """Integer id of a structure module for the compiled kernels (index in STRUCTURES)."""
    for k, m in enumerate(STRUCTURES):
        if m is module:
            return k
    raise ValueError(f"no compiled kernels for structure module {module.__name__}: "
                     "add it to sommer_twin.physics.integrator.STRUCTURES and structure_derivative")


@kernel(depends=_DEPENDS, inline="always")
def structure_derivative(model, t, s, drive_torque, ps, ds):
    """``derivative(t, s, drive_torque, p, ds) -> load_torque`` of structure ``model``."""
    if model == LATERAL_ROTOR:
        return lateral_rotor.derivative(t, s, drive_torque, ps, ds)
    if model == CARDAN_DRIVELINE:
        return cardan_driveline.derivative(t, s, drive_torque, ps, ds)
    return jeffcott_shaft.derivative(t, s, drive_torque, ps, ds)


@kernel(depends=_DEPENDS, inline="always")
def coupled_rhs(model, n, spin, t, s, command, ps, pd, ds):
    """Structure + drive right-hand side; returns (drive torque, load torque) in N·m."""
    di, torque = motor_derivative(pd, s[n], command, s[spin])
    # structures read s[0:n] and write ds[0:n] only: no slicing on the hot path
    load = structure_derivative(model, t, s, torque, ps, ds)
    ds[n] = di
    return torque, load


@kernel(depends=_DEPENDS, inline="always")
def generic_run(model, n, spin, s0, t0, dt, n_steps, record_every, sched_t, sched_v, ps, pd):
    """Monolithic RK4 of structure ``model`` (``n`` states, speed at ``spin``) + drive.

    Returns (t, states, command, drive_torque, load_torque, n_recorded, status).
    """
    m = n + 1
    n_rec = n_steps // record_every + 1
    rec_t = np.empty(n_rec)
    rec_s = np.empty((n_rec, m))
    rec_u = np.empty(n_rec)
    rec_tq = np.empty(n_rec)
    rec_ld = np.empty(n_rec)
    s = s0.copy()
    static = int(pd[0]) == STATIC_MOTOR
    k1 = np.empty(m); k2 = np.empty(m); k3 = np.empty(m); k4 = np.empty(m)
    tmp = np.empty(m)
    t = t0
    u = schedule_value(sched_t, sched_v, t)
    if static:
        s[n] = steady_current(pd, u, s[spin])
    tq, ld = coupled_rhs(model, n, spin, t, s, u, ps, pd, k1)
    rec_t[0] = t; rec_s[0, :] = s; rec_u[0] = u; rec_tq[0] = tq; rec_ld[0] = ld
    j = 1
    half = 0.5 * dt
    for step in range(1, n_steps + 1):
        u1 = schedule_value(sched_t, sched_v, t)
        u2 = schedule_value(sched_t, sched_v, t + half)
        u4 = schedule_value(sched_t, sched_v, t + dt)
        coupled_rhs(model, n, spin, t, s, u1, ps, pd, k1)
        for q in range(m):
            tmp[q] = s[q] + half * k1[q]
        coupled_rhs(model, n, spin, t + half, tmp, u2, ps, pd, k2)
        for q in range(m):
            tmp[q] = s[q] + half * k2[q]
        coupled_rhs(model, n, spin, t + half, tmp, u2, ps, pd, k3)
        for q in range(m):
            tmp[q] = s[q] + dt * k3[q]
        coupled_rhs(model, n, spin, t + dt, tmp, u4, ps, pd, k4)
        for q in range(m):
            s[q] += dt / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
        t = t0 + step * dt
        if static:
            s[n] = steady_current(pd, u4, s[spin])
        if step % record_every == 0:
            tq, ld = coupled_rhs(model, n, spin, t, s, u4, ps, pd, k1)
            finite = np.isfinite(tq) and np.isfinite(ld)
            for q in range(m):
                if not np.isfinite(s[q]):
                    finite = False
            if not finite:
                return rec_t, rec_s, rec_u, rec_tq, rec_ld, j, STATUS_NONFINITE
            rec_t[j] = t; rec_s[j, :] = s; rec_u[j] = u4; rec_tq[j] = tq; rec_ld[j] = ld
            j += 1
    return rec_t, rec_s, rec_u, rec_tq, rec_ld, j, STATUS_OK


@kernel(depends=_DEPENDS, inline="always")
def structure_rhs(model, spin, t, s, t0, torque0, torque_rate, torque_curvature, admittance, speed0, ps, ds):
    """Structure right-hand side under the interval's torque polynomial and admittance."""
    tau = t - t0
    torque = torque0 + (torque_rate + torque_curvature * tau) * tau - admittance * (s[spin] - speed0)
    return structure_derivative(model, t, s, torque, ps, ds)


@kernel(depends=_DEPENDS, inline="always")
def generic_advance_structure(model, n, spin, s, t0, dt, n_sub, torque0, torque_rate, torque_curvature,
                      admittance, speed0, ps):
    """Advance the structure state ``s`` in place by ``n_sub`` RK4 steps of ``dt``.

    Returns the load torque (N·m) at the end of the interval, NaN if any state
    became non-finite.
    """
    k1 = np.empty(n); k2 = np.empty(n); k3 = np.empty(n); k4 = np.empty(n)
    tmp = np.empty(n)
    half = 0.5 * dt
    t = t0
    for step in range(n_sub):
        structure_rhs(model, spin, t, s, t0, torque0, torque_rate, torque_curvature, admittance, speed0, ps, k1)
        for q in range(n):
            tmp[q] = s[q] + half * k1[q]
        structure_rhs(model, spin, t + half, tmp, t0, torque0, torque_rate, torque_curvature, admittance, speed0,
                      ps, k2)
        for q in range(n):
            tmp[q] = s[q] + half * k2[q]
        structure_rhs(model, spin, t + half, tmp, t0, torque0, torque_rate, torque_curvature, admittance, speed0,
                      ps, k3)
        for q in range(n):
            tmp[q] = s[q] + dt * k3[q]
        structure_rhs(model, spin, t + dt, tmp, t0, torque0, torque_rate, torque_curvature, admittance, speed0,
                      ps, k4)
        for q in range(n):
            s[q] += dt / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
        t = t0 + (step + 1) * dt
    load = structure_rhs(model, spin, t, s, t0, torque0, torque_rate, torque_curvature, admittance, speed0, ps, k1)
    for q in range(n):
        if not np.isfinite(s[q]):
            return np.nan  # a non-finite state shows as a NaN load torque
    return load


@kernel(depends=(motor,), inline="always")
def drive_rates(kind, drive, current, command, speed):
    """:func:`~sommer_twin.physics.motor.motor_derivative` with the drive ``kind`` given
    (a compile-time constant where the caller passes one): the same arithmetic, operation
    for operation, so results are bit for bit the same (``tests/test_cosim.py`` holds it
    to that), without the branch on ``drive[0]`` at every RK4 stage.

    Returns (di_a/dt in A/s, electromagnetic torque in N·m) of Eq. 3/17/25.
    """
    if kind == TORQUE_SOURCE:
        return 0.0, command
    km = drive[1]
    if kind == STATIC_MOTOR:
        return 0.0, km * (command - km * speed) / drive[2]
    return (command - km * speed - drive[2] * current) / drive[3], km * current


@kernel(depends=_DEPENDS, inline="always")
def generic_advance_coupled(kind, model, n, spin, s, t0, dt, n_sub, command0, command_rate, command_curvature, ps,
                            pd, rate):
    """Advance structure and drive together over one exchange interval, in place.

    The armature coupling's structure side: ``s`` holds the ``n`` structure states
    followed by the armature current i_a in A (the monolithic layout of :func:`generic_run`),
    advanced by ``n_sub`` RK4 steps of ``dt`` s of the structure's equations with the
    drive's (:func:`drive_rates` of drive ``kind``: Eq. 17/25, L_m di_a/dt = V - k_m omega -
    R_m i_a, tau = k_m i_a; Eq. 3 for the static circuit, whose current is set to its
    steady value after every step as :func:`generic_run` does; the torque itself for a
    torque source) -- :func:`coupled_rhs`'s arithmetic.  The drive input (terminal voltage
    in V, or torque in N·m) is the polynomial ``command0 + command_rate tau +
    command_curvature tau^2`` in ``tau = t - t0``, evaluated at every RK4 stage.

    Returns the load torque (N·m) at the end of the interval, NaN if any state became
    non-finite, and fills ``rate`` (``n`` values) with the structure's state derivative
    there under zero drive torque: what a rotor sample reports (its whirl rates).
    """
    m = n + 1
    work = np.empty((5, m))  # one allocation: the four RK4 stages and the stage state
    k1 = work[0]; k2 = work[1]; k3 = work[2]; k4 = work[3]; tmp = work[4]
    half = 0.5 * dt
    tau = 0.0
    for step in range(n_sub):
        t = t0 + tau
        a2 = tau + half
        a4 = tau + dt
        u1 = command0 + (command_rate + command_curvature * tau) * tau
        u2 = command0 + (command_rate + command_curvature * a2) * a2
        u4 = command0 + (command_rate + command_curvature * a4) * a4
        di, torque = drive_rates(kind, pd, s[n], u1, s[spin])
        structure_derivative(model, t, s, torque, ps, k1)
        k1[n] = di
        for q in range(m):
            tmp[q] = s[q] + half * k1[q]
        di, torque = drive_rates(kind, pd, tmp[n], u2, tmp[spin])
        structure_derivative(model, t + half, tmp, torque, ps, k2)
        k2[n] = di
        for q in range(m):
            tmp[q] = s[q] + half * k2[q]
        di, torque = drive_rates(kind, pd, tmp[n], u2, tmp[spin])
        structure_derivative(model, t + half, tmp, torque, ps, k3)
        k3[n] = di
        for q in range(m):
            tmp[q] = s[q] + dt * k3[q]
        di, torque = drive_rates(kind, pd, tmp[n], u4, tmp[spin])
        structure_derivative(model, t + dt, tmp, torque, ps, k4)
        k4[n] = di
        for q in range(m):
            s[q] += dt / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
        if kind == STATIC_MOTOR:
            s[n] = steady_current(pd, u4, s[spin])
        tau = (step + 1) * dt
    for q in range(m):
        if not np.isfinite(s[q]):
            return np.nan  # a non-finite state shows as a NaN load torque
    return structure_derivative(model, t0 + tau, s, 0.0, ps, rate)


# -- one specialised entry point per structure and kernel -------------------------------
# The generic bodies above are inlined (numba IR) into these, with the model id, state
# size and spin index as compile-time constants: the branch on the model folds away and
# the state loops get constant trip counts, as fast as a per-structure closure was
# (a runtime model id costs ~1.8x per step), and each is cached on disk.
def _layout(module) -> tuple[int, int]:
    """(number of states, spin index) of a structure module: from its ``MODEL`` if it
    declares one, else from its ``STATE_NAMES`` and ``SPIN_INDEX``."""
    model = getattr(module, "MODEL", None)
    if model is not None:
        return len(model.state_names), int(model.spin_index)
    return len(module.STATE_NAMES), int(module.SPIN_INDEX)


_N_LATERAL, _SPIN_LATERAL = _layout(lateral_rotor)
_N_CARDAN, _SPIN_CARDAN = _layout(cardan_driveline)
_N_JEFFCOTT, _SPIN_JEFFCOTT = _layout(jeffcott_shaft)


@kernel(depends=_DEPENDS)
def run_lateral_rotor(s0, t0, dt, n_steps, record_every, sched_t, sched_v, ps, pd):
    """:func:`generic_run` of the lateral rotor (Section 3)."""
    return generic_run(LATERAL_ROTOR, _N_LATERAL, _SPIN_LATERAL,
                       s0, t0, dt, n_steps, record_every, sched_t, sched_v, ps, pd)


@kernel(depends=_DEPENDS)
def run_cardan_driveline(s0, t0, dt, n_steps, record_every, sched_t, sched_v, ps, pd):
    """:func:`generic_run` of the Cardan driveline (Section 4)."""
    return generic_run(CARDAN_DRIVELINE, _N_CARDAN, _SPIN_CARDAN,
                       s0, t0, dt, n_steps, record_every, sched_t, sched_v, ps, pd)


@kernel(depends=_DEPENDS)
def run_jeffcott_shaft(s0, t0, dt, n_steps, record_every, sched_t, sched_v, ps, pd):
    """:func:`generic_run` of the asymmetric Jeffcott shaft (Sections 5-6)."""
    return generic_run(JEFFCOTT_SHAFT, _N_JEFFCOTT, _SPIN_JEFFCOTT,
                       s0, t0, dt, n_steps, record_every, sched_t, sched_v, ps, pd)


@kernel(depends=_DEPENDS)
def advance_lateral_rotor(s, t0, dt, n_sub, torque0, torque_rate, torque_curvature, admittance, speed0, ps):
    """:func:`generic_advance_structure` of the lateral rotor."""
    return generic_advance_structure(LATERAL_ROTOR, _N_LATERAL, _SPIN_LATERAL, s, t0, dt, n_sub, torque0,
                                     torque_rate, torque_curvature, admittance, speed0, ps)


@kernel(depends=_DEPENDS)
def advance_cardan_driveline(s, t0, dt, n_sub, torque0, torque_rate, torque_curvature, admittance, speed0, ps):
    """:func:`generic_advance_structure` of the Cardan driveline."""
    return generic_advance_structure(CARDAN_DRIVELINE, _N_CARDAN, _SPIN_CARDAN, s, t0, dt, n_sub, torque0,
                                     torque_rate, torque_curvature, admittance, speed0, ps)


@kernel(depends=_DEPENDS)
def advance_jeffcott_shaft(s, t0, dt, n_sub, torque0, torque_rate, torque_curvature, admittance, speed0, ps):
    """:func:`generic_advance_structure` of the Jeffcott shaft."""
    return generic_advance_structure(JEFFCOTT_SHAFT, _N_JEFFCOTT, _SPIN_JEFFCOTT, s, t0, dt, n_sub, torque0,
                                     torque_rate, torque_curvature, admittance, speed0, ps)


# The armature coupling's kernels: one per structure and drive kind, the kind a constant
# too (its branches fold away: ~12 % of a step); each is compiled on first use only, so a
# scenario compiles the one it runs.


@kernel(depends=_DEPENDS)
def advance_coupled_lateral_rotor_torque_source(s, t0, dt, n_sub, command0, command_rate, command_curvature,
                                                ps, pd, rate):
    """:func:`generic_advance_coupled` of the lateral rotor and a torque source."""
    return generic_advance_coupled(TORQUE_SOURCE, LATERAL_ROTOR, _N_LATERAL, _SPIN_LATERAL, s, t0, dt, n_sub,
                                   command0, command_rate, command_curvature, ps, pd, rate)


@kernel(depends=_DEPENDS)
def advance_coupled_lateral_rotor_static_motor(s, t0, dt, n_sub, command0, command_rate, command_curvature,
                                               ps, pd, rate):
    """:func:`generic_advance_coupled` of the lateral rotor and the static circuit."""
    return generic_advance_coupled(STATIC_MOTOR, LATERAL_ROTOR, _N_LATERAL, _SPIN_LATERAL, s, t0, dt, n_sub,
                                   command0, command_rate, command_curvature, ps, pd, rate)


@kernel(depends=_DEPENDS)
def advance_coupled_lateral_rotor_inductive_motor(s, t0, dt, n_sub, command0, command_rate, command_curvature,
                                                  ps, pd, rate):
    """:func:`generic_advance_coupled` of the lateral rotor and the inductive circuit."""
    return generic_advance_coupled(INDUCTIVE_MOTOR, LATERAL_ROTOR, _N_LATERAL, _SPIN_LATERAL, s, t0, dt, n_sub,
                                   command0, command_rate, command_curvature, ps, pd, rate)


@kernel(depends=_DEPENDS)
def advance_coupled_cardan_driveline_torque_source(s, t0, dt, n_sub, command0, command_rate, command_curvature,
                                                   ps, pd, rate):
    """:func:`generic_advance_coupled` of the Cardan driveline and a torque source."""
    return generic_advance_coupled(TORQUE_SOURCE, CARDAN_DRIVELINE, _N_CARDAN, _SPIN_CARDAN, s, t0, dt, n_sub,
                                   command0, command_rate, command_curvature, ps, pd, rate)


@kernel(depends=_DEPENDS)
def advance_coupled_cardan_driveline_static_motor(s, t0, dt, n_sub, command0, command_rate, command_curvature,
                                                  ps, pd, rate):
    """:func:`generic_advance_coupled` of the Cardan driveline and the static circuit."""
    return generic_advance_coupled(STATIC_MOTOR, CARDAN_DRIVELINE, _N_CARDAN, _SPIN_CARDAN, s, t0, dt, n_sub,
                                   command0, command_rate, command_curvature, ps, pd, rate)


@kernel(depends=_DEPENDS)
def advance_coupled_cardan_driveline_inductive_motor(s, t0, dt, n_sub, command0, command_rate, command_curvature,
                                                     ps, pd, rate):
    """:func:`generic_advance_coupled` of the Cardan driveline and the inductive circuit."""
    return generic_advance_coupled(INDUCTIVE_MOTOR, CARDAN_DRIVELINE, _N_CARDAN, _SPIN_CARDAN, s, t0, dt, n_sub,
                                   command0, command_rate, command_curvature, ps, pd, rate)


@kernel(depends=_DEPENDS)
def advance_coupled_jeffcott_shaft_torque_source(s, t0, dt, n_sub, command0, command_rate, command_curvature,
                                                 ps, pd, rate):
    """:func:`generic_advance_coupled` of the Jeffcott shaft and a torque source."""
    return generic_advance_coupled(TORQUE_SOURCE, JEFFCOTT_SHAFT, _N_JEFFCOTT, _SPIN_JEFFCOTT, s, t0, dt, n_sub,
                                   command0, command_rate, command_curvature, ps, pd, rate)


@kernel(depends=_DEPENDS)
def advance_coupled_jeffcott_shaft_static_motor(s, t0, dt, n_sub, command0, command_rate, command_curvature,
                                                ps, pd, rate):
    """:func:`generic_advance_coupled` of the Jeffcott shaft and the static circuit."""
    return generic_advance_coupled(STATIC_MOTOR, JEFFCOTT_SHAFT, _N_JEFFCOTT, _SPIN_JEFFCOTT, s, t0, dt, n_sub,
                                   command0, command_rate, command_curvature, ps, pd, rate)


@kernel(depends=_DEPENDS)
def advance_coupled_jeffcott_shaft_inductive_motor(s, t0, dt, n_sub, command0, command_rate, command_curvature,
                                                   ps, pd, rate):
    """:func:`generic_advance_coupled` of the Jeffcott shaft and the inductive circuit."""
    return generic_advance_coupled(INDUCTIVE_MOTOR, JEFFCOTT_SHAFT, _N_JEFFCOTT, _SPIN_JEFFCOTT, s, t0, dt, n_sub,
                                   command0, command_rate, command_curvature, ps, pd, rate)


#: model id -> drive kind -> advance_coupled, in the order of STRUCTURES and of the drive kinds
_COUPLED_ENTRY_POINTS = (
    (advance_coupled_lateral_rotor_torque_source,
     advance_coupled_lateral_rotor_static_motor,
     advance_coupled_lateral_rotor_inductive_motor),
    (advance_coupled_cardan_driveline_torque_source,
     advance_coupled_cardan_driveline_static_motor,
     advance_coupled_cardan_driveline_inductive_motor),
    (advance_coupled_jeffcott_shaft_torque_source,
     advance_coupled_jeffcott_shaft_static_motor,
     advance_coupled_jeffcott_shaft_inductive_motor),
)


def coupled_kernel_for(structure_derivative, drive_kind: int) -> Callable:
    """The compiled :func:`generic_advance_coupled` of the structure whose module-level
    ``derivative`` this is and of ``drive_kind`` (:data:`~.motor.TORQUE_SOURCE`,
    :data:`~.motor.STATIC_MOTOR` or :data:`~.motor.INDUCTIVE_MOTOR`):
    ``advance_coupled(s, t0, dt, n_sub, command0, command_rate, command_curvature, ps, pd,
    rate) -> load torque`` (s, V or N·m and their rates, N·m)."""
    if drive_kind not in (TORQUE_SOURCE, STATIC_MOTOR, INDUCTIVE_MOTOR):
        raise ValueError(f"unknown drive kind {drive_kind!r}")
    for ident, module in enumerate(STRUCTURES):
        if module.derivative is structure_derivative:
            return _COUPLED_ENTRY_POINTS[ident][int(drive_kind)]
    raise ValueError(f"no compiled kernels for {structure_derivative!r}: add its module to "
                     "sommer_twin.physics.integrator.STRUCTURES and structure_derivative")


#: model id -> (run, advance_structure), in the order of STRUCTURES
_ENTRY_POINTS = (
    (run_lateral_rotor, advance_lateral_rotor),
    (run_cardan_driveline, advance_cardan_driveline),
    (run_jeffcott_shaft, advance_jeffcott_shaft),
)


class Kernels(NamedTuple):
    """The compiled kernels of one structure model, bound to its id and state layout.

    ``run(s0, t0, dt, n_steps, record_every, sched_t, sched_v, ps, pd)`` -- monolithic
    RK4; ``advance_structure(s, t0, dt, n_sub, torque0, torque_rate, torque_curvature,
    admittance, speed0, ps)`` -- one exchange interval of the structure alone;
    ``advance_motor`` -- the armature circuit alone (the same for every structure).
    Units as in the module docstring (s, V or N·m, rad/s, N·m·s).
    """

    run: Callable
    advance_structure: Callable
    advance_motor: Callable


def make_kernels(structure_derivative, n_structure: int, spin_index: int) -> Kernels:
    """``(run, advance_structure, advance_motor)`` of the structure whose module-level
    ``derivative`` this is: its cached entry points (the signature of the earlier
    closure factory, kept for callers that hold a model's ``derivative``)."""
    for module in STRUCTURES:
        if module.derivative is structure_derivative:
            return kernels_for(module, n_structure, spin_index)
    raise ValueError(f"no compiled kernels for {structure_derivative!r}: add its module to "
                     "sommer_twin.physics.integrator.STRUCTURES and structure_derivative")


def kernels_for(module, n_structure: int, spin_index: int) -> Kernels:
    """:class:`Kernels` of one structure module (loaded from numba's disk cache).

    Parameters
    ----------
    module : module
        A structure module listed in :data:`STRUCTURES`.
    n_structure : int
        Number of structure states.
    spin_index : int
        Index of the drive-shaft speed (rad/s) in the structure state.
    """
    ident = model_id(module)
    if (n_structure, spin_index) != _layout(module):
        raise ValueError(f"{module.__name__}: state layout ({n_structure}, {spin_index}) differs from the "
                         f"module's {_layout(module)}")
    run, advance = _ENTRY_POINTS[ident]
    return Kernels(run=run, advance_structure=advance, advance_motor=advance_motor)


@kernel(depends=(motor,))
def advance_motor(current, t0, dt, n_sub, sched_t, sched_v, speed0, speed_rate, speed_curvature, pd):
    """Advance the armature current over one exchange interval (RK4 sub-steps).

    The shaft speed inside the interval is the polynomial
    ``speed0 + speed_rate (t - t0) + speed_curvature (t - t0)^2``.  Returns
    ``(current, torque)`` at the end of the interval; the static circuit and the torque
    source return their algebraic values.
    """
    half = 0.5 * dt
    t = t0
    i = current
    for step in range(n_sub):
        a1 = t - t0
        a2 = a1 + half
        a4 = a1 + dt
        w1 = speed0 + (speed_rate + speed_curvature * a1) * a1
        w2 = speed0 + (speed_rate + speed_curvature * a2) * a2
        w4 = speed0 + (speed_rate + speed_curvature * a4) * a4
        u1 = schedule_value(sched_t, sched_v, t)
        u2 = schedule_value(sched_t, sched_v, t + half)
        u4 = schedule_value(sched_t, sched_v, t + dt)
        a, _ = motor_derivative(pd, i, u1, w1)
        b, _ = motor_derivative(pd, i + half * a, u2, w2)
        c, _ = motor_derivative(pd, i + half * b, u2, w2)
        d, _ = motor_derivative(pd, i + dt * c, u4, w4)
        i += dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
        t = t0 + (step + 1) * dt
    u = schedule_value(sched_t, sched_v, t)
    a = t - t0
    w = speed0 + (speed_rate + speed_curvature * a) * a
    if int(pd[0]) == STATIC_MOTOR:
        i = steady_current(pd, u, w)
    _, torque = motor_derivative(pd, i, u, w)
    return i, torque


@kernel(depends=(motor,))
def advance_motor_linear(current, t0, dt, n_sub, t1, v0, v1, speed0, speed_rate, speed_curvature, pd):
    """:func:`advance_motor` with the terminal voltage linear from ``v0`` at ``t0`` to ``v1``
    at ``t1`` (V, s): the co-simulation's exchange interval, without building the two-point
    schedule arrays in Python (four numpy item writes cost more than this call)."""
    sched_t = np.empty(2)
    sched_v = np.empty(2)
    sched_t[0] = t0
    sched_t[1] = t1
    sched_v[0] = v0
    sched_v[1] = v1
    return advance_motor(current, t0, dt, n_sub, sched_t, sched_v, speed0, speed_rate, speed_curvature, pd)
