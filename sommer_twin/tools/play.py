"""``sommer-twin play``: publish a bag at its recorded pace (``ros2 bag play`` is not on PyPI).

The schedule is :func:`~sommer_twin.recording.playback.plan_playback` (ROS-free); this
module is its rclpy plumbing, through the package's session
(:class:`~sommer_twin.ros.session.RosSession`): one node, one publisher per topic with
the topic's recorded QoS, each message published as its recorded CDR bytes (rclpy's
``Publisher.publish`` takes serialized bytes), so stamps are as recorded; ``/clock``
from the log time with ``clock_hz``.  Ctrl-C or SIGTERM stops it (exit status 130).
"""
from __future__ import annotations

import time

import numpy as np

from ..interface import topics as itf
from ..interface.cdr import encode_clock
from ..recording.playback import plan_playback

__all__ = ["play"]

#: s: the longest sleep between two looks at the schedule and the stop request
_TICK = 0.05
#: s a reliable publisher is given at the end to have every message acknowledged
_ACK_WAIT = 1.0


def play(bag, rate: float = 1.0, remap=(), clock_hz: float | None = None, topics=None, window=None,
         loop: bool = False, delay: float = 0.5, domain_id: int | None = None, out=None,
         wait_for_subscribers: float = 0.0) -> int:
    """Publish ``bag``'s messages at their recorded pace; returns 0 at the end, 130 when
    stopped (SIGINT/SIGTERM).

    Parameters
    ----------
    bag : str or Path
    rate : float
        Pace factor.
    remap : sequence of str
        ``PUBLISHED:=BAG_TOPIC``.
    clock_hz : float, optional
        Publish ``/clock`` (the log time of the playback position) at this rate, Hz.
    topics : sequence of str, optional
        Only these topics.
    window : (float, float), optional
        s from the bag's first message.
    loop : bool
        Start again at the end, until stopped.
    delay : float
        s of wall time between creating the publishers and the first message (discovery).
    wait_for_subscribers : float
        s to wait, before the ``delay``, until a played topic has a subscriber (0: do not
        wait; a reader of several topics matches them within the ``delay``): what a reader
        started beforehand needs not to miss the bag's start, however long discovery takes.
    domain_id : int, optional
    out : callable, optional
        Where the progress lines go (default: print to stdout).
    """
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.duration import Duration

    from ..ros.session import RosSession
    from ..ros.topics import create_publisher, message_class, qos_profile

    say = out or (lambda line: print(line, flush=True))
    plan = plan_playback(bag, rate, remap, topics, window, clock=clock_hz is not None)
    with RosSession(domain_id=domain_id) as ros:
        from rclpy.node import Node

        node = ros.add(Node("sommer_twin_play", context=ros.context))
        pubs = []
        for name, published, msgtype, qos in zip(plan.topics, plan.published, plan.msgtypes, plan.qos):
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError, ValueError):
                plan.notes.append(f"{name}: no message type {msgtype} installed here: not played")
                pubs.append(None)
                continue
            pubs.append(node.create_publisher(cls, published, qos_profile(qos)))
        clock_pub = create_publisher(node, itf.CLOCK) if clock_hz else None
        for line in plan.describe():
            say(f"  {line}")
        for note in plan.notes:
            say(f"  {note}")
        say(f"playing {len(plan)} messages over {plan.duration:.2f} s (rate {plan.rate:g}"
            + (f", /clock at {clock_hz:g} Hz" if clock_hz else "") + ")")
        if wait_for_subscribers > 0:
            live = [pub for pub in pubs if pub is not None]
            if not ros.spin_until(lambda: ros.stopped or any(pub.get_subscription_count() for pub in live),
                                  timeout=wait_for_subscribers):
                say(f"  no subscriber on any played topic after {wait_for_subscribers:g} s: playing anyway")
        ros.spin_until(lambda: ros.stopped, timeout=delay)
        if ros.stopped:
            return 130
        offsets = plan.offsets()
        sent = 0
        while True:
            got = _play_once(plan, offsets, pubs, clock_pub, clock_hz, ros, RCLError)
            sent += got
            if ros.stopped or not loop:
                break
        for pub in pubs:
            if pub is not None and ros.ok:
                try:
                    pub.wait_for_all_acked(Duration(seconds=_ACK_WAIT))
                except RCLError:  # pragma: no cover - the context went meanwhile
                    pass
        say(f"played {sent} messages" + (" (stopped)" if ros.stopped else ""))
        return 130 if ros.stopped else 0


def _play_once(plan, offsets, pubs, clock_pub, clock_hz, ros, rcl_error) -> int:
    """One pass over the schedule; returns the messages published."""
    n, i, sent = offsets.size, 0, 0
    period = 1.0 / clock_hz if clock_hz else None
    next_clock = 0.0
    start = time.monotonic()
    while i < n or (period is not None and next_clock <= offsets[-1]):
        if ros.stopped or not ros.ok:
            break
        now = time.monotonic() - start
        j = int(np.searchsorted(offsets, now, side="right"))
        if period is not None and next_clock <= now:
            _publish(clock_pub, encode_clock(plan.log_time_at(next_clock)), rcl_error, ros)
            next_clock = max(next_clock + period, now - period)  # no burst after a stall
        for m in range(i, j):
            pub = pubs[int(plan.which[m])]
            if pub is not None and _publish(pub, plan.payload(m), rcl_error, ros):
                sent += 1
        i = max(i, j)
        wake = min(offsets[i] if i < n else np.inf, next_clock if period is not None else np.inf)
        if not np.isfinite(wake):
            break
        pause = wake - (time.monotonic() - start)
        if pause > 0:
            time.sleep(min(pause, _TICK))
    return sent


def _publish(pub, data: bytes, rcl_error, ros) -> bool:
    """Publish raw bytes; a publish racing the context's shutdown is dropped."""
    try:
        pub.publish(data)
        return True
    except rcl_error:
        if ros.ok:
            raise
        return False
