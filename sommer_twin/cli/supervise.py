"""``sommer-twin supervise`` (the five-node graph on a target) and ``sommer-twin evaluate``."""
from __future__ import annotations

from .common import add_scenario_args, finite, positive, write_json

__all__ = ["register"]


def _cmd_supervise(args) -> int:
    from ..tools.supervise import supervise

    run = supervise(args.scenario, args.overrides, target=args.target, duration=args.duration,
                    target_time=args.at, voltage=args.voltage, noise=args.noise,
                    exchange_rate_hz=args.exchange_rate_hz, bag=args.bag, domain_id=args.domain_id)
    ttt = run["time_to_target_s"]
    print(f"{run['scenario']}: target {args.target:g} rad/s -> {run['outcome'].upper()}: "
          f"{run['final_mean_speed_rad_s']:.2f} rad/s, time to target "
          f"{'-' if ttt is None else f'{ttt:.1f} s'}, peak whirl {run['peak_whirl']:.3g}, "
          f"energy {run['energy_j'] / 1e3:.2f} kJ")
    print(f"  reason: {run['reason']}")
    for p in run["plan"]:
        print(f"  t {p['time_s']:7.2f} s  {p['mode']:8s} {p['plan']}")
    for d in run["detections"]:
        zone = f" {d['kind']} {d['zone']}" if d["zone"] else ""
        print(f"  t {d['time_s']:7.2f} s  detector: {d['state']}{zone}")
    write_json(args.json, dict(run))
    return 0 if run["outcome"] in ("reached", "refused") else 1


def _cmd_evaluate(args) -> int:
    from ..supervision.evaluation import evaluate_all, table

    rows = evaluate_all(workers=args.workers)
    print(table(rows))
    write_json(args.json, {"rows": [r.to_dict() for r in rows]})
    return 0 if all(r.passed for r in rows) else 1


def register(sub) -> None:
    p = sub.add_parser("supervise", help="motor, rotor, clock, capture detector and supervisor on a speed target",
                       description="Run the five nodes in lockstep in one process (as fast as they go) with a "
                                   "speed target for the supervisor, and print the outcome: reached, refused "
                                   "(a speed the machine cannot hold) or failed.")
    add_scenario_args(p)
    p.add_argument("--target", type=finite("--target"), required=True, help="speed target in rad/s")
    p.add_argument("--at", type=finite("--at"), default=0.0, help="simulated time (s) the target is given")
    p.add_argument("--voltage", type=finite("--voltage"), help="voltage (V) applied from t = 0 (default 0)")
    p.add_argument("--duration", type=positive("--duration"), default=40.0, help="simulated time in s (default 40)")
    p.add_argument("--noise", type=finite("--noise"), default=0.0,
                   help="multiplicative measurement noise (1-sigma fraction) on what the detector sees")
    p.add_argument("--exchange-rate-hz", type=positive("--exchange-rate-hz"), default=1000.0)
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID of the in-process graph")
    p.add_argument("--json", help="write outcome, reason, plan, detections, energy as JSON")
    p.add_argument("--bag", metavar="DIR", help="record the run (state, detector and supervisor topics)")
    p.set_defaults(func=_cmd_supervise)

    p = sub.add_parser("evaluate", help="the detector's and supervisor's evaluation suite",
                       description="Detection, false alarms, control against open-loop alternatives and "
                                   "recovery, at 1 kHz, with 1 %% measurement noise and at 250 Hz.")
    p.add_argument("--json", help='write {"rows": [{"id", "scenario", "what", "expected", "measured", "pass"}]}')
    p.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    p.set_defaults(func=_cmd_evaluate)
