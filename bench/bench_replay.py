"""Benchmark: bag -> Rerun .rrd conversion rate of ``sommer-twin replay --save``.

Writes a synthetic bag of N messages (the twin's four 1 kHz streams: motor/state,
rotor/state, rotor/whirl, /clock; default N = 1,000,000 = 250 s of simulated time),
converts it with :func:`sommer_twin.viz.replay.replay` and prints messages/s, plus the
same conversion through a per-message deserialise-and-log path on a sample for the
ratio.  Figures only, no assertions.

    PYTHONPATH=. .venv/bin/python bench/bench_replay.py [--messages 1000000]
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path


def per_message_rate(bag, limit: int = 20000) -> float:
    """Messages/s of the naive path: rosbags deserialise + one rr.log per message."""
    import rerun as rr
    from rosbags.rosbag2 import Reader

    from sommer_twin.recording.topics import typestore

    ts = typestore()
    rec = rr.RecordingStream("bench_naive")
    rec.set_sinks(rr.FileSink(os.devnull))
    t0 = time.perf_counter()
    n = 0
    with Reader(bag) as reader:
        for conn, stamp, data in reader.messages():
            if conn.msgtype == "sensor_msgs/msg/JointState":
                msg = ts.deserialize_cdr(data, conn.msgtype)
                rec.set_time("sim_time", duration=stamp * 1e-9)
                rr.log(conn.topic + "/v0", rr.Scalars(float(msg.velocity[0])), recording=rec)
            n += 1
            if n >= limit:
                break
    rec.flush()
    return n / (time.perf_counter() - t0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=1_000_000)
    ap.add_argument("--keep", help="directory to keep the bag and .rrd in")
    args = ap.parse_args(argv)
    os.environ.setdefault("HOME", tempfile.mkdtemp())  # rerun writes its analytics config there
    from sommer_twin.recording.synthetic import synthetic_bag
    from sommer_twin.viz.replay import replay

    work = Path(args.keep or tempfile.mkdtemp(prefix="bench_replay_"))
    bag = work / "bench_bag"
    t0 = time.perf_counter()
    n = synthetic_bag(bag, args.messages // 4)
    t_write = time.perf_counter() - t0
    size = sum(f.stat().st_size for f in bag.iterdir())
    print(f"bag: {n} messages, {size / 1e6:.1f} MB, written in {t_write:.2f} s ({n / t_write:,.0f} msg/s)")
    rrd = work / "bench.rrd"
    stats = replay(bag, save=rrd)
    print(f"replay --save: {stats.messages} messages in {stats.seconds:.2f} s = {stats.rate:,.0f} msg/s "
          f"(target >= 200,000), .rrd {rrd.stat().st_size / 1e6:.1f} MB")
    naive = per_message_rate(bag)
    print(f"per-message deserialise + rr.log: {naive:,.0f} msg/s; columnar/naive = {stats.rate / naive:.1f}x")


if __name__ == "__main__":
    main()
