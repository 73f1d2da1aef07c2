"""``sommer-twin play``: a bag's messages published at their recorded pace (``ros2 bag play``'s stand-in).

::

    sommer-twin play BAG [--rate R] [--remap PUBLISHED:=BAG_TOPIC ...] [--clock [HZ]] [--topics T ...]
        [--window T0:T1] [--loop] [--delay S] [--wait-for-subscribers S] [--domain-id N]

The playing is :mod:`sommer_twin.tools.play` (rclpy, raw CDR); exit status 0 at the end
of the bag, 130 on Ctrl-C, 2 with one ``error:`` line on bad input.
"""
from __future__ import annotations

import argparse

from .common import domain_id, number, positive

__all__ = ["register"]


def _cmd_play(args) -> int:
    from ..calibration.recorded import parse_window
    from ..tools.play import play

    window = parse_window(args.window) if args.window is not None else None
    return play(args.bag, rate=args.rate, remap=args.remap, clock_hz=args.clock, topics=args.topics,
                window=window, loop=args.loop, delay=args.delay, domain_id=args.domain_id,
                wait_for_subscribers=args.wait_for_subscribers)


def _clock_rate(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--clock must be a rate in Hz, got '{text}'") from None
    if not (0 < v <= 10000):
        raise argparse.ArgumentTypeError(f"--clock must be in (0, 10000] Hz, got '{text}'")
    return v


def register(sub) -> None:
    p = sub.add_parser(
        "play", help="publish a bag's messages at their recorded pace (as ros2 bag play does)",
        description="Publish every message of a bag (raw CDR, header stamps as recorded) at the pace of its log "
                    "times, scaled by --rate, each topic with the QoS it was offered with when recorded (reliable, "
                    "volatile, depth 10 where the bag says none). Exit status 0 at the end, 130 on Ctrl-C.")
    p.add_argument("bag", metavar="BAG", help="rosbag2 bag directory (or its .mcap file)")
    p.add_argument("--rate", type=positive("--rate"), default=1.0, metavar="R",
                   help="pace factor: 2 plays twice as fast (default 1)")
    p.add_argument("--remap", action="append", default=[], metavar="PUBLISHED:=BAG_TOPIC",
                   help="publish the bag's topic under another name, the name published on the left as in "
                        "fit --remap, e.g. motor/state:=/rig/drive/joint_states (repeatable)")
    p.add_argument("--clock", type=_clock_rate, nargs="?", const=40.0, default=None, metavar="HZ",
                   help="publish /clock from the log time at HZ (default 40 Hz; the bag's own /clock is then not "
                        "played)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics of the bag")
    p.add_argument("--window", metavar="T0:T1", help="play only T0-T1 s from the bag's first message (either side "
                                                     "may be empty)")
    p.add_argument("--loop", action="store_true", help="play again from the start at the end, until Ctrl-C")
    p.add_argument("--delay", type=number("--delay", lambda v: 0 <= v < 3600, "in [0, 3600) s"), default=0.5,
                   metavar="S", help="s between creating the publishers and the first message, for discovery "
                                     "(default 0.5)")
    p.add_argument("--wait-for-subscribers", type=number("--wait-for-subscribers", lambda v: 0 <= v < 3600,
                                                         "in [0, 3600) s"), default=0.0, metavar="S",
                   help="wait up to S s until a played topic has a subscriber, then the --delay (a reader "
                        "started first then gets the bag from its start; default 0: no wait)")
    p.add_argument("--domain-id", type=domain_id, default=None, metavar="N",
                   help="ROS_DOMAIN_ID to publish on (default: the environment's)")
    p.set_defaults(func=_cmd_play)
