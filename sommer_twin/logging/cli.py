"""``sommer-twin record``, ``sommer-twin replay`` and ``sommer-twin bags make``.

``register(subparsers)`` adds the three subcommands to the main ``sommer-twin``
parser; ``main(argv)`` runs them standalone (``python -m sommer_twin.logging.cli``).

record   ``--out DIR [--topics T ...] [--scenario NAME --set K=V ...]``: record the
         running twin until Ctrl-C/SIGTERM (or ``--duration`` s of simulated time);
         ``--recover DIR`` finalises a bag left by a killed recorder
replay   ``BAG [--save FILE.rrd | --spawn | --serve-web | --connect URL]``: the bag as a
         Rerun recording on the ``sim_time`` timeline with the twin's blueprint
bags     ``make [--out bags/] [--only KIND ...]``: the sample bags, from the twin itself
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from pathlib import Path

__all__ = ["register", "main", "SAMPLE_BAGS", "make_sample_bag"]


# -- sample bags ---------------------------------------------------------------------------------
def _ramp_points(rate, top, hold):
    up = top / rate
    return [0.0, 0.0, up, top, up + hold, top, 2 * up + hold, 0.0]


#: name -> (scenario, overrides, motor/rotor node parameters, duration s, description)
SAMPLE_BAGS = {
    "first_kind_lateral": (
        "first_kind_lateral", ["input.command=50.0"], {"voltage_profile": [0.0, 50.0]}, 20.0,
        "coast-up from rest at a 50 V step (above the 44.74 V 1FW escape): through 1BW (48.8 rad/s) "
        "and 1FW (68.9 rad/s)"),
    "first_kind_torsional": (
        "first_kind_torsional", ["drive.kind=motor"],
        {"voltage_profile": _ramp_points(100.0, 4000.0, 10.0), "exchange_rate_hz": 250.0}, 90.0,
        "geared motor ramp 100 V/s to 4 kV, hold 10 s, down at 100 V/s: zones A, B1, B2, C, D "
        "(exchange at 250 Hz to keep the 90 s run under 5 MB; zones shift by < 4 s vs 1 kHz)"),
    "second_kind": (
        "second_kind", [], {"voltage_profile": [0.0, 60.0, 8.0, 60.0, 8.0, 30.0, 11.0, 30.0, 11.0, 90.0]}, 22.0,
        "60 V: capture at the parametric instability (89.6 rad/s); 30 V from 8 s drops the speed below "
        "the band, the step to 90 V at 11 s escapes to 180 rad/s (a step from the captured state alone "
        "does not escape, even at 300 V)"),
    "third_kind_c100": (
        "third_kind_c100", ["input.command=76.0"], {"voltage_profile": [0.0, 76.0]}, 12.0,
        "c = 100, 76 V (just above the 75.9 V threshold): permanent capture near 151.9 rad/s"),
}


def make_sample_bag(name: str, out_dir, domain_id: int | None = None, duration: float | None = None) -> Path:
    """Run the twin in-process for one sample bag and record it into ``out_dir/name``."""
    from ..nodes.recorder_node import RecorderNode
    from ..ros.graph import InProcessTwin

    scenario, overrides, node_params, dur, _ = SAMPLE_BAGS[name]
    dur = dur if duration is None else duration
    out = Path(out_dir) / name
    if out.exists():
        import shutil

        shutil.rmtree(out)
    holder = []

    def recorder(ctx):
        node = RecorderNode(out=str(out), scenario=scenario, overrides=overrides, context=ctx,
                            compression_level=19)
        holder.append(node)
        return node

    node_params = {**node_params, "stop_time": float(dur)}  # the publish counts freeze at the end
    with InProcessTwin(scenario, overrides, node_parameters=node_params, extra_nodes=[recorder],
                       domain_id=domain_id) as twin:
        twin.run_until(dur)
        if not twin.wait_until_recorded(holder[0].recorder, timeout=60):
            raise RuntimeError(f"sample bag {name}: the recorder did not receive every message within 60 s")
        holder[0].close()
    return out


# -- subcommands ---------------------------------------------------------------------------------
def _cmd_record(args) -> int:
    if args.recover:
        from .recovery import recover

        rep = recover(args.recover, force=args.force)
        if rep.recovered:
            end = "-" if rep.end_time_ns is None else f"{rep.end_time_ns * 1e-9:.3f} s"
            print(f"recovered {rep.messages} messages in {rep.chunks} chunks up to {end} "
                  f"({rep.dropped_bytes} unreadable bytes dropped): {rep.path}")
        else:
            print(f"{rep.path}: already complete, nothing to do")
        return 0
    if not args.out:
        print("error: record needs --out DIR (or --recover DIR)", file=sys.stderr)
        return 2
    if Path(args.out).exists():
        print(f"error: {args.out} exists already, not overwriting", file=sys.stderr)
        return 2
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor

    from ..nodes.recorder_node import RecorderNode
    from .topics import DEFAULT_TOPICS

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = {"flag": False}

    def on_signal(signum, frame):
        stop["flag"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        node = RecorderNode(out=args.out, topics=args.topics or list(DEFAULT_TOPICS), scenario=args.scenario or "",
                            overrides=args.overrides, chunk_interval=args.chunk_interval, context=context)
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        print(f"recording to {args.out} (Ctrl-C to stop)", flush=True)
        limit = math.inf if args.duration is None else int(round(args.duration * 1e9))
        while not stop["flag"] and node.recorder.latest_ns < limit:
            try:
                executor.spin_once(timeout_sec=0.05)
            except ExternalShutdownException:
                break
        if stop["flag"] and context.ok():
            node.drain(executor)
    finally:
        if node is not None:
            node.destroy_node()
            n = node.recorder.message_count
            print(f"recorded {n} messages ({node.recorder.latest_ns * 1e-9:.3f} s simulated) to {args.out}",
                  flush=True)
        for s, h in old.items():
            signal.signal(s, h)
        if context.ok():
            rclpy.shutdown(context=context)
    return 0


def _cmd_replay(args) -> int:
    from ..viz.replay import replay

    if not (args.save or args.spawn or args.serve_web or args.connect):
        args.save = str(Path(args.bag).with_suffix("").name) + ".rrd"
    stats = replay(args.bag, save=args.save, spawn=args.spawn, serve_web=args.serve_web, connect=args.connect,
                   scenario=args.scenario, overrides=args.overrides)
    where = ", ".join(x for x in (args.save and f"saved {args.save}", args.spawn and "viewer spawned",
                                  args.connect and f"sent to {args.connect}",
                                  args.serve_web and "serving the web viewer") if x)
    print(f"{stats.messages} messages in {stats.seconds:.2f} s ({stats.rate:,.0f} msg/s), "
          f"scenario {stats.scenario or 'unknown'}: {where}")
    if args.serve_web:
        print("Ctrl-C to stop serving", flush=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass
    return 0


def _cmd_bags(args) -> int:
    names = args.only or list(SAMPLE_BAGS)
    for name in names:
        if name not in SAMPLE_BAGS:
            print(f"error: unknown sample bag {name!r} (known: {', '.join(SAMPLE_BAGS)})", file=sys.stderr)
            return 2
    for name in names:
        t0 = time.perf_counter()
        out = make_sample_bag(name, args.out, duration=args.duration)
        size = sum(f.stat().st_size for f in out.iterdir())
        print(f"{name}: {size / 1e6:.2f} MB in {time.perf_counter() - t0:.1f} s -> {out}", flush=True)
    return 0


def register(subparsers) -> None:
    """Add ``record``, ``replay`` and ``bags`` to the ``sommer-twin`` subparsers."""
    p = subparsers.add_parser("record", help="record the twin's topics into a rosbag2/MCAP bag",
                              description="Record the running twin (raw CDR, simulated-time log times, zstd "
                                          "chunks) until Ctrl-C/SIGTERM; or finalise a crashed bag with --recover.")
    p.add_argument("--out", help="bag directory to create")
    p.add_argument("--topics", nargs="+", help="topics to record (default: every interface topic)")
    p.add_argument("--scenario", help="scenario of the run, stored in the bag for the replay's reference lines")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override of the run (stored with --scenario; repeatable)")
    p.add_argument("--duration", type=float, help="stop after this much simulated time (s)")
    p.add_argument("--chunk-interval", type=float, default=0.25,
                   help="simulated seconds per MCAP chunk (crash loss bound; default 0.25)")
    p.add_argument("--recover", metavar="DIR", help="rebuild summary and metadata.yaml of a killed recorder's bag")
    p.add_argument("--force", action="store_true", help="with --recover: rewrite even a complete bag")
    p.set_defaults(func=_cmd_record)

    p = subparsers.add_parser("replay", help="turn a bag into a Rerun recording with the twin's blueprint",
                              description="Replay a bag in Rerun on the simulated-time timeline.")
    p.add_argument("bag", help="bag directory or .mcap file")
    p.add_argument("--save", metavar="FILE.rrd", help="write an .rrd file (default when no sink is given)")
    p.add_argument("--spawn", action="store_true", help="spawn a Rerun viewer")
    p.add_argument("--serve-web", action="store_true", help="serve a web viewer (until Ctrl-C)")
    p.add_argument("--connect", metavar="URL", help="send to a viewer's gRPC URL, e.g. rerun+http://host:9876/proxy")
    p.add_argument("--scenario", help="scenario for the reference lines if the bag does not name one")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override of --scenario (repeatable)")
    p.set_defaults(func=_cmd_replay)

    p = subparsers.add_parser("bags", help="make the sample bags in bags/ from the twin",
                              description="Sample bags: " + "; ".join(f"{k}: {v[4]}" for k, v in SAMPLE_BAGS.items()))
    sub = p.add_subparsers(dest="bags_command", required=True)
    m = sub.add_parser("make", help="run the twin for every sample bag and record it")
    m.add_argument("--out", default=str(Path(__file__).resolve().parents[2] / "bags"), help="directory (default bags/)")
    m.add_argument("--only", nargs="+", metavar="KIND", help=f"subset of: {', '.join(SAMPLE_BAGS)}")
    m.add_argument("--duration", type=float, help="override every bag's simulated duration (s)")
    m.set_defaults(func=_cmd_bags)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="sommer-twin", description=__doc__.splitlines()[0])
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (FileNotFoundError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
