"""``sommer-twin supervise`` (the five-node graph on a target) and ``sommer-twin evaluate``."""
from __future__ import annotations

import math

from ..interface.parameters import EXCHANGE_RATE
from .common import add_plant_args, add_scenario_args, finite, number, positive, write_json

__all__ = ["register", "add_sensor_args", "sensor_settings"]


def add_sensor_args(p) -> None:
    p.add_argument("--noise", type=number("--noise", lambda v: 0 <= v < 0.5, "in [0, 0.5)"), default=0.0,
                   help="sensor noise: additive Gaussian noise on voltage, current, speeds and whirl, 1-sigma as a "
                        "fraction of each channel's running RMS (a rig's model; default 0)")
    p.add_argument("--sensor-rate-hz", type=number("--sensor-rate-hz", lambda v: v >= 0, ">= 0"), default=0.0,
                   help="sensor sample rate in Hz, dividing the exchange rate (default 0: every exchange)")
    p.add_argument("--delay", type=number("--delay", lambda v: v >= 0, ">= 0"), default=0.0,
                   help="measurement delay in s (default 0)")


def sensor_settings(args):
    from ..supervision.sensors import SensorSettings

    return SensorSettings(noise=args.noise, rate_hz=args.sensor_rate_hz, delay=args.delay)


def _cmd_supervise(args) -> int:
    from ..tools.supervise import supervise

    run = supervise(args.scenario, args.overrides, target=args.target, duration=args.duration,
                    target_time=args.at, voltage=args.voltage, sensors=sensor_settings(args),
                    plant_overrides=args.plant_overrides, exchange_rate_hz=args.exchange_rate_hz, bag=args.bag,
                    domain_id=args.domain_id)
    ttt = run["time_to_target_s"]
    plant = run["plant"]["set"]
    print(f"{run['scenario']}: target {args.target:g} rad/s -> {run['outcome'].upper()} after {run['attempts']} "
          f"boost{'s' if run['attempts'] != 1 else ''}"
          + (f" (plant: {' '.join(plant)})" if plant else ""))
    print(f"  plant: {run['final_mean_speed_rad_s']:.2f} rad/s over the final 2 s "
          f"({'at' if run['at_target'] else 'NOT at'} the target), final whirl {run['final_whirl']:.3g}, "
          f"time to target {'-' if ttt is None else f'{ttt:.1f} s'}, peak whirl {run['peak_whirl']:.3g}, "
          f"energy {run['energy_j'] / 1e3:.2f} kJ")
    print(f"  reason: {run['reason']}")
    verdict = run.get("verdict")
    if verdict:
        free = verdict["free_speeds"]
        print(f"  verdict (the plant's record and analysis): {verdict['category'].upper()} -- "
              + (f"the plant runs free at {args.target:g} rad/s" if free["reachable"] else
                 f"the target is {free['why']}; nearest free speed "
                 + ("-" if free["nearest_rad_s"] is None else f"{free['nearest_rad_s']:.2f} rad/s")))
    for p in run["plan"]:
        print(f"  t {p['time_s']:7.2f} s  {p['mode']:8s} {p['plan']}")
    for d in run["detections"]:
        zone = f" {d['kind']} {d['zone']}" if d["zone"] else ""
        print(f"  t {d['time_s']:7.2f} s  detector: {d['state']}{zone}")
    write_json(args.json, dict(run))
    # the exit status is the plant's: reached where its analysis says it runs free, else held
    # free at its nearest free speed -- never the supervisor's word
    return 0 if verdict and verdict["passed"] else 1


GROUPS = ("detection", "false_alarm", "control", "bag", "fit", "loop")
#: the sensor configurations of the supervision rows, by their --configuration names
CONFIGURATION_NAMES = ("exact", "_noise", "_sensors", "_noise_sensors", "_m500_5ms", "_m200_20ms", "_m1k_drops")


def _cmd_population(args) -> int:
    """``evaluate --population N``: plants drawn around each scenario's model, supervised to
    its targets through the sweep runner, judged on each plant's record and analysis."""
    import signal
    import sys
    from pathlib import Path

    from ..physics.parameter_set import ParameterError
    from ..supervision.population import PopulationSpec, report, run_population, summarize_population

    others = [name for name, given in (("--only", args.only), ("--group", args.group),
                                       ("--configuration", args.configuration), ("--plant-set", args.plant_overrides),
                                       ("--markdown", args.markdown), ("--json", args.json)) if given]
    if args.timing != "both":
        others.append("--timing")
    if others:
        raise ParameterError(f"--population draws its own plants and writes its own tables (DIR/population.md): "
                             f"{', '.join(others)} do not apply")
    if not args.out:
        raise ParameterError("--population needs --out DIR (its rows are stored there, resumable)")
    if args.scheduler and args.workers is not None:
        raise ParameterError("--workers sizes the embedded cluster: omit it with --scheduler")
    workers = 2 if args.workers is None else args.workers
    if workers < 0:
        raise ParameterError(f"--workers must be >= 0 (0: serial, no Dask), got {workers}")
    spec = PopulationSpec.create(args.population_scenario or None, n=args.population, spread=args.spread,
                                 seed=args.seed)

    def stop(signum, frame):  # SIGTERM ends the run like Ctrl-C: finished points stay stored
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        run, results = run_population(spec, args.out, scheduler=args.scheduler,
                                      workers=None if args.scheduler else workers, resume=args.resume,
                                      progress=not args.quiet)
    finally:
        signal.signal(signal.SIGTERM, previous)
    if results is None:
        print(f"interrupted: {run.stored_before + run.computed} of {run.points_total} runs stored in {run.out_dir}; "
              "run the same command with --resume to compute the rest", file=sys.stderr)
        return 130
    print(report(results, spec))
    print(f"\npopulation: {run.points_total} runs ({run.stored_before} already stored, {run.computed} computed) in "
          f"{run.elapsed_s:.1f} s on {run.mode}")
    print(f"  table    {run.table}\n  report   {Path(args.out) / 'population.md'}\n  figure   {run.figure}")
    summary = summarize_population(results)
    return 0 if all(s["passed"] == s["runs"] for s in summary.values()) else 1


def _cmd_evaluate(args) -> int:
    from pathlib import Path

    if args.population is not None:
        return _cmd_population(args)
    args.workers = 2 if args.workers is None else args.workers
    from ..calibration import detection
    from ..calibration import evaluation as calibration
    from ..supervision.evaluation import EvaluationRow, evaluate, markdown, table
    from ..supervision.evaluation import GROUPS as SUPERVISION

    configs = None if not args.configuration else ["" if c == "exact" else c for c in args.configuration]
    groups = set(args.group or GROUPS)
    only = set(args.only) if args.only else None
    ids = {c.id for g in groups & set(SUPERVISION) for c in SUPERVISION[g][0]}
    rows = evaluate(ids=ids if only is None else ids & only, configurations=configs, workers=args.workers,
                    plant_set=args.plant_overrides, timing=args.timing) if groups & set(SUPERVISION) else []
    # the bags are their own sensors: they run in machine timing unless --configuration picks others
    bags = (detection.bag_rows(ids=only, workers=args.workers, plant_set=args.plant_overrides)
            if "bag" in groups and args.timing != "twin" and not args.configuration else [])
    rows = rows + bags
    fits = loops = []
    if "fit" in groups and not args.plant_overrides:
        fits = calibration.fit_rows(ids=only, workers=args.workers)
    if "loop" in groups and not args.plant_overrides:
        loops = calibration.loop_rows(ids=only, workers=args.workers)
    extra = [EvaluationRow(r["id"], r["scenario"], r["what"], r["expected"], r["measured"], r["pass"], r["figures"])
             for r in fits + loops]
    if not rows and not extra:
        print("error: no evaluation row matches --only/--group"
              + (f" in --timing {args.timing}" if args.timing != "both" else "")
              + (" and takes every --plant-set key" if args.plant_overrides else ""))
        return 2
    print(table(rows + extra))
    write_json(args.json, {"rows": [r.to_dict() for r in rows + extra]})
    if args.markdown:
        parts = [markdown([r for r in rows if r.timing != "bag"])] if len(rows) > len(bags) else []
        if bags:
            parts.append(detection.bag_table(bags))
        if fits:
            parts.append(calibration.table(fits))
        if loops:
            parts.append(calibration.loop_table(loops))
        Path(args.markdown).write_text("\n\n".join(parts) + "\n")
    return 0 if all(r.passed for r in rows + extra) else 1


def register(sub) -> None:
    p = sub.add_parser("supervise", help="motor, rotor, clock, capture detector and supervisor on a speed target",
                       description="Run the five nodes in lockstep in one process (as fast as they go) with a "
                                   "speed target for the supervisor, and print the outcome: reached, refused "
                                   "(a speed the machine cannot hold), failed, or unfinished (a plan still "
                                   "running at --duration), with what the plant's own record shows. Exit status "
                                   "0 only when the plant's record passes: the target reached where the plant's "
                                   "own analysis says it runs free, else refused or failed with the rotor free at "
                                   "the plant's nearest free speed (within 4 % of the target).")
    add_scenario_args(p)
    add_plant_args(p)
    p.add_argument("--target", type=number("--target", lambda v: math.isfinite(v) and v >= 0, "a speed >= 0"),
                   required=True, help="speed target in rad/s")
    p.add_argument("--at", type=finite("--at"), default=0.0, help="simulated time (s) the target is given")
    p.add_argument("--voltage", type=finite("--voltage"),
                   help="command (V, or N·m for a torque drive) applied from t = 0 (default: the scenario's "
                        "input.command)")
    p.add_argument("--duration", type=positive("--duration"), default=40.0, help="simulated time in s (default 40)")
    add_sensor_args(p)
    p.add_argument("--exchange-rate-hz", type=positive("--exchange-rate-hz"), default=EXCHANGE_RATE.default,
                   help=f"motor/rotor exchange rate, Hz ({EXCHANGE_RATE.default:g}: docs/timing.md, \"Rates\")")
    p.add_argument("--domain-id", type=int, default=None, help="run the in-process graph on this ROS_DOMAIN_ID, visible to ROS tools (default: a private "
                        "graph no other process sees or disturbs, so runs can go on side by side)")
    p.add_argument("--json", help="write outcome, reason, plan, detections, plant and model sets, energy as JSON")
    p.add_argument("--bag", metavar="DIR", help="record the run (state, detector and supervisor topics)")
    p.set_defaults(func=_cmd_supervise)

    p = sub.add_parser("evaluate", help="the detector's and supervisor's evaluation suite",
                       description="Detection, false alarms and control, on plants equal to the model and on "
                                   "plants that differ from it, every verdict from the plant's own record; in the "
                                   "twin's lockstep with exact sensors, 1 % additive noise on every channel, 250 Hz "
                                   "sensors 5 ms late, and the three together; in machine timing (a free-running "
                                   "stand-in, rig-like sensors at 200 Hz to 1 kHz, 5-20 ms late, with jitter and lost "
                                   "samples); detection on "
                                   "rig-like bags of mismatched plants, one written by scipy's DOP853. Then the "
                                   "calibration: fits of rig-like bags of mismatched plants, and the loop record -> "
                                   "fit -> supervise with the fit.")
    p.add_argument("--json", help='write {"rows": [{"id", "scenario", "what", "expected", "measured", "pass", '
                                  '"figures"}]}')
    p.add_argument("--markdown", metavar="FILE", help="write the rows as Markdown tables (one per timing, one "
                                                      "column per configuration; the bag rows with their bag)")
    p.add_argument("--only", action="append", default=[], metavar="ID",
                   help="run only this row (its id without a configuration suffix; repeatable)")
    p.add_argument("--configuration", action="append", default=[], choices=CONFIGURATION_NAMES,
                   help="run only this sensor configuration of the supervision rows (repeatable; default all of "
                        "--timing's): exact, _noise, _sensors, _noise_sensors in the twin's timing; _m500_5ms, "
                        "_m200_20ms, _m1k_drops in machine timing (the bag rows run only without --configuration)")
    p.add_argument("--timing", choices=("twin", "machine", "both"), default="both",
                   help="the supervision rows in the twin's lockstep, in machine timing (a representative subset, "
                        "and the bag rows), or both (default)")
    p.add_argument("--group", action="append", default=[], choices=GROUPS,
                   help="run only this group (repeatable; default all: the detector's, the supervisor's, detection "
                        "on rig-like bags, the calibration's fits of mismatched plants, and the loop record -> fit "
                        "-> supervise)")
    p.add_argument("--plant-set", dest="plant_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="make every row's plant differ further from its model (the rows whose scenario takes the "
                        "key; their ids get +plant), e.g. drive.resistance=5.5 (repeatable)")
    p.add_argument("--workers", type=int, default=None,
                   help="parallel processes (default 2); with --population the embedded Dask cluster's workers "
                        "(0: serial, no Dask)")
    g = p.add_argument_group("a population of machines (on Dask, like a sweep)")
    g.add_argument("--population", type=int, metavar="N",
                   help="draw N plants around each scenario's model (k_m, R, c, e, k_zeta, lambda where the "
                        "structure has them, each uniform within --spread) and supervise each to the scenario's "
                        "targets, judged on each plant's record and its own analysis; needs --out")
    g.add_argument("--spread", default="20%", help="each factor uniform within +- this of the model's value: a "
                                                   "fraction or a percentage (default 20%%)")
    g.add_argument("--population-scenario", action="append", default=[], metavar="NAME[=T1,T2]",
                   help="a scenario and its targets in rad/s (repeatable; default second_kind=130,150, "
                        "first_kind_lateral=60,80, third_kind_c100=140,160)")
    g.add_argument("--seed", type=int, default=0, help="seed of the plants' draws (default 0)")
    g.add_argument("--out", metavar="DIR", help="result directory: Parquet rows, population.md, supervision.png")
    g.add_argument("--resume", action="store_true", help="skip the runs already stored in DIR")
    g.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster, e.g. tcp://HOST:8786")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_evaluate)
