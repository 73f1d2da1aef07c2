"""The supervisor's settings: every threshold it decides by, with its unit and its reason.

One frozen dataclass, :class:`SupervisorSettings`, read by every part of the supervisor
(:mod:`.route`, :mod:`.tracker`, :mod:`.modes`, :mod:`.knowledge`).  Times are either s
or *drive time constants* tau (the model's slowest drive + rotor time constant, 0.4 s in
Sections 5-6, 9.6 s in Section 3): a rule about how fast the machine closes a speed gap
is written in tau, so that it means the same on a slow drive and a fast one.  Fractions
are dimensionless; speeds rad/s; commands V (or N·m for a torque drive).

:func:`supervisor_settings` builds the settings of a scenario's machine (its supply limit
as ``max_voltage``): the node, ``sommer-twin warm`` and the ROS-free loops all build them
there.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..physics.parameter_set import ParameterError

__all__ = ["SupervisorSettings", "supervisor_settings"]

#: settings that are fractions in (0, 1)
_FRACTIONS = ("speed_tolerance", "safety_margin", "boost_margin", "window_depth", "boost_step", "passage_clearance",
              "dip_margin", "dip_clear", "dip_whirl", "rising_closing", "stall_rate", "progress_step", "learn_margin",
              "steady_rate", "gain_steady", "free_settled", "command_resolution", "probe_span")
#: settings that are finite and > 0
_POSITIVE = ("tolerance_floor", "settle_time", "dwell", "lead_periods", "scan_span", "dip_quiet", "attempt_time",
             "boost_timeout", "boost_timeout_floor", "relapse_time", "probe_watch", "probe_growth", "probe_decay",
             "retry_watch", "stall_time", "min_time", "give_up_time", "give_up_after",
             "whirl_growing",
             "gain_settle", "control_gain", "ramp_time", "max_voltage", "max_slew_v_per_s", "detector_timeout")


@dataclass(frozen=True)
class SupervisorSettings:
    """Supervisor tuning.  Each field: its unit, then why it has this value."""

    # -- at the goal ------------------------------------------------------------------------------
    #: fraction of the goal: "at the goal" within it -- the evaluation's verdict on the plant is 1 %
    speed_tolerance: float = 0.01
    #: rad/s: "at the goal" never narrower than this -- 1 % of a slow goal is finer than the
    #: speed ripple of a whirling shaft
    tolerance_floor: float = 0.5
    #: s at the goal before it counts as reached: five detector windows' worth of the speed staying put
    settle_time: float = 2.0

    # -- safe speeds, boosts ----------------------------------------------------------------------
    #: fraction kept outside a band edge for a safe speed -- the zones' edges move by a few %
    #: with damping and stiffness the model does not know exactly (k_zeta +19 %: 126 -> 138 rad/s)
    safety_margin: float = 0.03
    #: fraction above an escaping window's low edge (and above the goal's hold command) a boost
    #: goes -- a window's edge is a capture too, and the plant is not the model
    boost_margin: float = 0.05
    #: fraction of a closed window's width a boost goes into it at most -- its far edge is a
    #: capture again (Section 5 at c = 80: 73.8-75.5 V escape, 75.6 V is captured)
    window_depth: float = 0.4
    #: fraction: the next boost this far above one that failed -- a step well clear of the
    #: last one, so that four boosts span +52 %
    boost_step: float = 0.15
    #: s at the boost once past the zone, for the whirl to die out (a parametric whirl decays in
    #: a few of the shaft's damping times, 0.1-0.3 s)
    dwell: float = 1.0
    #: control periods the speed is extrapolated over to cut a boost before the next zone or the
    #: rated speed: the decision lands one period later and the drive's current takes another
    lead_periods: float = 2.0
    #: fraction above a band's top a plan table's step must end to count as past the zone --
    #: the detector's evidence needs the speed clear of the edge
    passage_clearance: float = 0.01
    #: the plan tables scan step commands up to this multiple of the hold command of the band's
    #: top -- far past any escape of the chapter (Section 5: 83.1 V against 63.1 V, x 1.3)
    scan_span: float = 3.0

    # -- the dip ----------------------------------------------------------------------------------
    #: fraction below the hold command of the zone's low edge the dip goes -- clear of the
    #: capture speed, whose command the model knows only to its gain
    dip_margin: float = 0.1
    #: fraction of ``dip_margin`` below the zone's low edge the speed must fall before a boost:
    #: half -- the dip's command aims a whole margin below, the speed needs only to be clear
    dip_clear: float = 0.5
    #: the dip lasts until the whirl is below this fraction of its captured value (a developed
    #: parametric whirl of 17 mm has then fallen to 0.17 mm: the next boost starts from rest)
    dip_whirl: float = 0.01
    #: drive time constants below the zone with the whirl not growing that count as faded too
    #: (a whirl the unbalance keeps up does not fall by ``dip_whirl``)
    dip_quiet: float = 2.0

    # -- attempts and their bounds ----------------------------------------------------------------
    #: boosts per target (a count) -- four span +52 % over the first (``boost_step``): a zone
    #: four boosts do not carry the rotor past is not the model's zone
    max_attempts: int = 4
    #: drive time constants a capture in a boost may last with the speed not rising before the
    #: boost has failed -- three time constants close 95 % of a speed gap (Section 3: 29 s)
    attempt_time: float = 3.0
    #: closing (fraction of the drive's free acceleration) above which a captured rotor in a
    #: boost counts as still rising -- the detector's own stagnation bound
    rising_closing: float = 0.15
    #: drive time constants a third-kind capture acted on may go on at the goal held under it
    #: (the detector still saying captured, the speed swinging about the goal) before that goal
    #: counts as above the plant's threshold too -- a whirl grown past the threshold leaves the
    #: capture in a few of its decay times once under it (Section 6 at c = 100, a plant's 154.2
    #: rad/s threshold probed at 160, held at 150.8: captured 2.2 s = 5.4 of them more); ten
    relapse_time: float = 10.0
    #: drive time constants a boost may take to carry the rotor past the zone (at least
    #: ``boost_timeout_floor``) -- a step from rest settles in 12 of them (the plan tables' scan)
    boost_timeout: float = 12.0
    #: s: the least ``boost_timeout`` -- the Cardan line recaptures in Zone B up to ~20 s after a step
    boost_timeout_floor: float = 20.0
    #: s: the least any timer counted in drive time constants lasts (the attempt time, the ramp)
    #: -- Section 5's 0.4 s is shorter than the detector's 1 s window
    min_time: float = 1.0
    #: fraction of the goal per drive time constant: a boost past the zone whose speed rises
    #: slower has levelled off (short of the goal, it needs a higher boost or the PI)
    stall_rate: float = 0.01
    #: drive time constants into a boost before it can have levelled off -- the speed closes 63 %
    #: of its gap in one
    stall_time: float = 1.0
    #: drive time constants in one mode without the speed approaching that mode's goal (at least
    #: ``give_up_after``), after which the target has failed (or a concluded target's fallback is
    #: given up for the nearest free speed below): no run is left undecided while nothing changes
    #: -- ten: a PI whose reset time is one closes its error in a few (Section 3's hold of 80
    #: rad/s past 1FW, R +10 %, 1 % noise, took 4.9 of them, 47 s, to settle)
    give_up_time: float = 10.0
    #: s of the plant's time: the least ``give_up_time`` -- longer than every plan's own timer
    #: on a fast drive (a dip takes 1-2 s, a boost times out after 20 s)
    give_up_after: float = 20.0
    #: fraction of the goal by which the distance to a mode's goal must shrink below its best so
    #: far to count as progress -- half the tolerance: finer than the goal, coarser than noise
    progress_step: float = 0.005

    # -- what captures teach (:mod:`.knowledge`) --------------------------------------------------
    #: fraction: a capture counts as outside a predicted band only this far past its edge, and
    #: moves the edge this far past where it was seen -- the detector's ``at_zone``
    learn_margin: float = 0.02
    #: fraction of the speed per drive time constant: a captured speed changing slower is held
    #: where it sits -- where its zone's capture edge is
    steady_rate: float = 0.02
    #: 1/s: a whirl growing faster is no free run (the detector's ``growth_rate``)
    whirl_growing: float = 0.5
    #: fraction above the model's third-kind (permanent-instability) threshold a target may lie
    #: for the supervisor to probe the plant's threshold -- approach the target on a tracked ramp
    #: and learn the threshold from the capture -- instead of refusing on the model's word: the
    #: plants of a +-20 % population (k_m, R, c, k_zeta, lambda) have their thresholds within
    #: -3 % .. +7 % of the model's (Section 6 at c = 100: 147.2-163.0 against 151.9 rad/s); a
    #: target further above is refused as before (and within the supply and the rated speed always)
    probe_span: float = 0.1
    #: s a probed target is watched at, once held, for its whirl to grow: a threshold a little
    #: under the target grows the whirl too slowly for the detector's 1 s window (0.1 % under:
    #: 0.013/s, 3.4 -> 5.9 um in 34 s), a regression of the log whirl over this long does see it
    probe_watch: float = 15.0
    #: 1/s: the probed target's whirl growing faster over ``probe_watch`` puts the threshold
    #: under the target -- a third of the slowest growth the population showed (0.013/s), far
    #: above what the fit of a decaying or steady whirl gives (<= 0)
    probe_growth: float = 0.005
    #: s a goal is watched at once retried, a relapse having dragged the rotor off it into
    #: another zone's band (from above the plant's threshold, or from under it at c = 60), for
    #: the fit of its log whirl to decide: 1 % over the threshold the whirl grows at 0.15/s
    #: (population plant 25, 148.8 rad/s against 147.2: 0.4 -> 0.9 mm in 5 s), under it the
    #: whirl a boost left decays at 0.5/s -- a third of ``probe_watch``, for the relapse has put
    #: the goal in doubt already and every second there may be above the threshold
    retry_watch: float = 5.0
    #: 1/s: a whirl decaying faster than this (growth below minus it), the rotor free above
    #: every other zone while a probe approaches or holds its goal, shows the plant's threshold
    #: above that speed -- the lower bound a probe's capture reading is never taken under: a
    #: capture at c = 60 is confirmed after its whirl has dragged the speed 1-4 % below where it
    #: began to grow.  The detector's own ``growth_rate`` (0.5/s), mirrored: its 1 s window reads
    #: a free whirl 4 % under the threshold at -0.6/s with +-0.5/s of noise, a slow growth
    #: (0.013/s, 0.1 % over it) does not read so
    probe_decay: float = 0.5

    # -- the speed tracker (:mod:`.tracker`) ------------------------------------------------------
    #: PI proportional gain, in units of the model's hold slope d command / d speed -- below 1:
    #: the feedforward does most of the work, the loop only what the model gets wrong
    control_gain: float = 0.7
    #: drive time constants of the reference ramp from the present speed to the goal (at least
    #: ``min_time``) -- the drive closes a gap in about one
    ramp_time: float = 1.0
    #: (low, high): the PI's command stays between these multiples of its feedforward (its
    #: integral held where it saturates) -- a machine needing more than twice the model's hold
    #: command is not the model's machine
    command_range: tuple = (0.5, 2.0)
    #: fraction: a command change smaller than this is not sent -- a new profile every control
    #: period for 0.01 % would flood the motor's queue for nothing
    command_resolution: float = 1e-4
    #: fraction of the speed per drive time constant: the rotor counts as settled for learning
    #: the drive's gain -- the gain is a ratio of speeds, 0.2 % of error
    gain_steady: float = 0.002
    #: drive time constants in hold before the gain is learned (the ramp's transient gone)
    gain_settle: float = 2.0
    #: fraction: the free reference within this of its steady speed counts as settled, so that
    #: the measured speed over the model's speed for the command is the drive's gain
    free_settled: float = 0.02
    #: (low, high): the drive's gain (measured speed / the model's speed for the command), as
    #: learned while holding and as estimated from a free run -- one pair: beyond +-30 % the
    #: drive is not the model's, and an estimate there is a whirl's load, not the drive's gain
    #: (the runs of Sections 3-6 with k_m and R +-10 % learn 0.90-1.11)
    gain_limits: tuple = (0.7, 1.3)

    # -- the machine ------------------------------------------------------------------------------
    #: V (or N·m): the motor's max_voltage (:func:`supervisor_settings`: the machine's supply limit)
    max_voltage: float = 5000.0
    #: V/s: the motor's slew limit (the motor node's ``max_slew_v_per_s``: the supervisor's steps
    #: reach the drive at this rate)
    max_slew_v_per_s: float = 1.0e5
    #: s without a detector status before the supervisor holds the present voltage -- 100 control
    #: periods: a detector that misses them is stale, not late
    detector_timeout: float = 2.0

    def __post_init__(self):
        for name in _FRACTIONS:
            v = getattr(self, name)
            if not (0.0 < v < 1.0):
                raise ParameterError(f"supervisor {name} must be in (0, 1), got {v!r}")
        for name in _POSITIVE:
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ParameterError(f"supervisor {name} must be > 0, got {v!r}")
        for name in ("command_range", "gain_limits"):
            lo, hi = getattr(self, name)
            if not (0 < lo <= 1.0 <= hi and math.isfinite(hi)):
                raise ParameterError(f"supervisor {name} must be (low, high) with 0 < low <= 1 <= high, "
                                     f"got {getattr(self, name)!r}")
        if int(self.max_attempts) < 1:
            raise ParameterError(f"supervisor max_attempts must be >= 1, got {self.max_attempts!r}")

    def tolerance(self, goal: float) -> float:
        """rad/s: how near ``goal`` (rad/s) the speed counts as at it."""
        return max(self.speed_tolerance * goal, self.tolerance_floor)

    def drive_time(self, count: float, tau: float) -> float:
        """s: ``count`` drive time constants of ``tau`` s, at least :attr:`min_time`."""
        return max(count * tau, self.min_time)

    def give_up_span(self, tau: float) -> float:
        """s without progress after which a mode gives up, for a drive of time constant ``tau`` s."""
        return max(self.give_up_time * tau, self.give_up_after)


def supervisor_settings(scenario, max_voltage: float | None = None, max_slew_v_per_s: float = 1.0e5,
                        **settings) -> SupervisorSettings:
    """The settings a supervisor of ``scenario``'s machine runs with: ``max_voltage``
    defaults to the machine's supply limit (and may not exceed it), as the motor's does;
    ``settings`` are any other :class:`SupervisorSettings` fields.  The supervisor node,
    ``sommer-twin warm`` and the ROS-free loop all build them here, so the plan tables a
    warm-up caches are the ones a node looks up."""
    supply = scenario.supply_limit
    value = supply if max_voltage is None else float(max_voltage)
    if value > supply * (1 + 1e-12):
        raise ParameterError(f"max_voltage {value:g} {scenario.command_unit} is above the machine's supply limit "
                             f"{supply:g} {scenario.command_unit} ({scenario.supply_limit_key})")
    return SupervisorSettings(max_voltage=value, max_slew_v_per_s=float(max_slew_v_per_s), **settings)
