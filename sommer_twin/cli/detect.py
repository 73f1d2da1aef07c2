"""``sommer-twin detect``: the capture detector over a recorded run, offline.

::

    sommer-twin detect BAG --scenario NAME [--set KEY=VALUE ...] [--remap TWIN:=BAG ...]
        [--control-period S] [--sample-rate-hz HZ] [--max-gap S] [--reorder-window S]
        [--json FILE] [--plot FILE.png]

Reads the bag's ``motor/state``, ``rotor/state`` and ``rotor/whirl`` (or the rig's topics
and joints they are remapped to, ``fit --remap``'s syntax) with the package's MCAP
reader -- the armature current from ``rotor/state``'s ``armature`` joint where it has one
(the twin's own bags in the armature coupling: the twin's current, which the live
detector took), else from ``motor/state`` -- feeds them through the sensor front-end a live detector uses
(:mod:`sommer_twin.supervision.frontend`) and prints the capture timeline
(:mod:`sommer_twin.supervision.timeline`).  :func:`detect_bag` is the same as a call.
"""
from __future__ import annotations

from .common import SET_HELP, number, positive, write_json

__all__ = ["register", "detect_bag"]


def detect_bag(bag, scenario, overrides=(), remap=(), settings=None, detector_settings=None):
    """The capture timeline of a bag.

    Parameters
    ----------
    bag : str or Path
        A rosbag2 directory (one ``.mcap``) or the ``.mcap`` file.
    scenario : str or Scenario
        The model the detector is given: a scenario name or path, or a loaded one.
    overrides : sequence of str
        ``KEY=VALUE`` on top of ``scenario`` (when given by name).
    remap : sequence of str
        ``TWIN:=BAG`` topic and joint names (:func:`sommer_twin.calibration.recorded.parse_remaps`).
    settings : FrontEndSettings, optional
    detector_settings : DetectorSettings, optional

    Returns
    -------
    CaptureTimeline
    """
    from ..calibration.recorded import parse_remaps
    from ..physics.parameter_set import ParameterError
    from ..recording.bag_reader import RecordedBag
    from ..simulation.scenario import load_scenario
    from ..interface.topics import ROTOR_STATE
    from ..supervision.frontend import STREAMS, StreamNames
    from ..supervision.timeline import detect_streams

    model = load_scenario(scenario, list(overrides)) if isinstance(scenario, str) else scenario
    topics, joints = parse_remaps(remap)
    names = StreamNames(topics, joints)
    recorded = RecordedBag.read(bag)
    streams = {}
    for stream in STREAMS:
        topic = names.topic(stream)
        if topic not in recorded.topics:
            hint = "" if stream in topics else f"; map the bag's with --remap {stream}:=TOPIC"
            raise ParameterError(f"{bag}: no topic {topic} for {stream} (its topics: "
                                 f"{', '.join(sorted(recorded.topics)) or 'none'}){hint}")
        streams[stream] = recorded.joint_states(topic)
    if names.joint("armature") in streams[ROTOR_STATE.name].names:
        # the twin's own bag, armature coupling: the twin's current is the rotor's (the live detector's)
        names = StreamNames(topics, joints, current=ROTOR_STATE.name)
    timeline = detect_streams(model, streams, names, settings, detector_settings)
    if not timeline.time.size:
        raise ParameterError(f"{bag}: no control period could be formed from its streams"
                             + (f" ({'; '.join(timeline.warnings)})" if timeline.warnings else ""))
    return timeline


def _cmd_detect(args) -> int:
    from ..supervision.frontend import FrontEndSettings

    settings = FrontEndSettings(control_period=args.control_period, sample_rate_hz=args.sample_rate_hz,
                                reorder_window=args.reorder_window, max_gap=args.max_gap,
                                latency=max(0.25, args.max_gap + args.reorder_window))
    timeline = detect_bag(args.bag, args.scenario, args.overrides, args.remap, settings)
    print(f"{args.bag}: " + timeline.text())
    write_json(args.json, dict(timeline.to_dict(), bag=str(args.bag), set=list(args.overrides)))
    if args.json:
        print(f"  timeline json   {args.json}")
    if args.plot:
        timeline.plot(args.plot)
        print(f"  plot            {args.plot}")
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "detect", help="run the capture detector over a recorded run (a rosbag2/MCAP bag), offline",
        description="Run the capture detector over a bag's motor/state, rotor/state and rotor/whirl (or a rig's "
                    "JointState topics remapped to them), resampled onto the detector's grid by the sensor "
                    "front-end a live detector uses, faster than real time. Prints the capture timeline: each "
                    "change of state (s from the bag's first sample) with its kind, zone and reason, the captured "
                    "intervals, and the gaps after which the detector started afresh.")
    p.add_argument("bag", metavar="BAG", help="rosbag2 bag directory (or its .mcap file)")
    p.add_argument("--scenario", required=True, metavar="NAME",
                   help="the model the detector is given: a scenario name in config/ or a YAML path")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)
    p.add_argument("--remap", action="append", default=[], metavar="TWIN:=BAG",
                   help="the bag's name for a twin topic or joint, e.g. motor/state:=/rig/drive/joint_states or "
                        "spin:=rotor_shaft (repeatable)")
    p.add_argument("--control-period", type=positive("--control-period"), default=0.02, metavar="S",
                   help="s per status (one block of samples; default 0.02)")
    p.add_argument("--sample-rate-hz", type=number("--sample-rate-hz", lambda v: v >= 0 and v < float("inf"),
                                                   ">= 0 (0: the bag's own rate)"), default=0.0, metavar="HZ",
                   help="rate of the detector's sample grid (default 0: the fastest topic's own rate)")
    p.add_argument("--max-gap", type=positive("--max-gap"), default=0.05, metavar="S",
                   help="s: shorter gaps are bridged by interpolation, longer ones stop the statuses and the detector "
                        "starts afresh after them (default 0.05)")
    p.add_argument("--reorder-window", type=number("--reorder-window", lambda v: 0 <= v < float("inf"), ">= 0"),
                   default=0.01, metavar="S",
                   help="s a message may be logged behind a newer one of its topic and still be taken (default 0.01)")
    p.add_argument("--json", metavar="FILE", help="write the transitions and captured intervals as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="speed, whirl and the state over time")
    p.set_defaults(func=_cmd_detect)
