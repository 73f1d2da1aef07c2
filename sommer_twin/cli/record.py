"""``sommer-twin record``, ``sommer-twin replay`` and ``sommer-twin bags make``.

record   ``--out DIR [--topics T ...] [--scenario NAME --set K=V ...]``: record the
         running twin until Ctrl-C/SIGTERM (or ``--duration`` s of simulated time);
         ``--recover DIR`` finalises a bag left by a killed recorder
replay   ``BAG [--save FILE.rrd | --spawn | --serve-web | --connect URL]``: the bag as a
         Rerun recording on the ``sim_time`` timeline with the twin's blueprint
bags     ``make [--out bags/] [--only KIND ...]``: the sample bags, from the twin itself
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from ..tools.sample_bags import SAMPLE_BAGS, make_sample_bag
from .common import positive

__all__ = ["register"]


# -- subcommands ---------------------------------------------------------------------------------
def _cmd_record(args) -> int:
    if args.recover:
        from ..recording.recovery import recover

        if not Path(args.recover).is_dir():
            print(f"error: --recover {args.recover}: no such bag directory", file=sys.stderr)
            return 2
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
    from ..nodes.recorder_node import RecorderNode
    from ..recording.topics import DEFAULT_TOPICS
    from ..ros.session import RosSession

    with RosSession() as ros:
        node = ros.add(RecorderNode(out=args.out, topics=args.topics or list(DEFAULT_TOPICS),
                                    scenario=args.scenario or "", overrides=args.overrides,
                                    chunk_interval=args.chunk_interval, context=ros.context))
        print(f"recording to {args.out} (Ctrl-C to stop)", flush=True)
        rec = node.recorder
        span = None if args.duration is None else int(round(args.duration * 1e9))

        def done() -> bool:  # --duration counts from the first message recorded
            return node.finished or (span is not None and rec.first_ns is not None
                                     and rec.latest_ns - rec.first_ns >= span)

        ros.spin_until(done)
        if ros.stopped and ros.ok and not node.finished:
            node.drain(ros)
        ros.remove(node)
        if rec.error:
            print(f"error: {rec.error}", file=sys.stderr)
            return 2
        first = 0 if rec.first_ns is None else rec.first_ns
        print(f"recorded {rec.message_count} messages ({first * 1e-9:.3f}-{rec.latest_ns * 1e-9:.3f} s simulated) "
              f"to {args.out}", flush=True)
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
    p.add_argument("--duration", type=positive("--duration"),
                   help="stop after this much simulated time (s), counted from the first message recorded")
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
                              description="Sample bags: " + "; ".join(f"{k}: {v.description}" for k, v in SAMPLE_BAGS.items()))
    sub = p.add_subparsers(dest="bags_command", required=True)
    m = sub.add_parser("make", help="run the twin for every sample bag and record it")
    m.add_argument("--out", default=str(Path(__file__).resolve().parents[2] / "bags"), help="directory (default bags/)")
    m.add_argument("--only", nargs="+", metavar="KIND", help=f"subset of: {', '.join(SAMPLE_BAGS)}")
    m.add_argument("--duration", type=float, help="override every bag's simulated duration (s)")
    m.set_defaults(func=_cmd_bags)
