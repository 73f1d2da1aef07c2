"""Benchmark: the sensor front-end live (3 x 1 kHz JointStates) and ``sommer-twin detect`` offline.

Live: the three state streams of a Section 5 rotor at 1 kHz with jittered stamps, as raw
CDR messages in arrival order, fed one at a time as a node's raw subscriptions would:
``add_cdr`` + ``blocks()`` per message, and the same with the capture detector on every
block (:class:`~sommer_twin.supervision.frontend.MeasuredDetection`).  Baseline measured
in the same run: decoding alone (``unpack_joint_state`` and the slices ``add_cdr`` takes).
Prints us per message, the ratio to decoding, and the CPU share of one core at
3,000 messages/s.

Offline: a rig-like 70 s bag at 500 Hz (``calibration.rig``: jittered wall-clock stamps,
1 % noise, a 0.3 s logging gap, the rig's topic names) through ``detect``: reading and
decoding the bag (the baseline), the front-end and detector, the zone prediction, and the
whole command as a process; each as x real time.

Warm-up first (the detector's compiled kernels load or compile on first use), then the
best of ``--repeat`` runs.  Figures only, no assertions.

    .venv/bin/python bench/bench_frontend.py [--seconds 20] [--bag-seconds 70] [--repeat 3]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RATE = 1000.0
REMAP = ["motor/state:=/rig/drive/joint_states", "rotor/state:=/rig/rotor/joint_states",
         "rotor/whirl:=/rig/rotor/proximity"]


def live_messages(seconds: float, seed: int = 1):
    """[(stream, raw CDR)] of the three streams at 1 kHz, 20 % stamp jitter, in stamp order."""
    from sommer_twin.interface.cdr import joint_state_payloads

    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / RATE)
    rows = []
    for stream, names in (("motor/state", ("armature", "shaft")), ("rotor/state", ("spin",)),
                          ("rotor/whirl", ("x", "y"))):
        tt = np.sort(np.maximum(t + rng.uniform(-0.2, 0.2, t.size) / RATE, 0.0))
        stamps = 1_765_000_000_000_000_000 + np.round(tt * 1e9).astype(np.int64)
        w = 90.0 + 2.0 * np.sin(tt)
        n = len(names)
        pos = np.column_stack([np.cos(w * tt), np.sin(w * tt)])[:, :n] * 1e-2
        vel = np.column_stack([2.0 + 0.1 * np.sin(tt), w])[:, :n] if n == 2 else w[:, None]
        eff = np.column_stack([np.full(tt.size, 60.0), np.ones(tt.size)]) if stream == "motor/state" else None
        if stream == "rotor/state":
            eff = np.zeros((tt.size, 1))
        if stream == "rotor/whirl":
            vel = np.zeros((tt.size, 2))
        payloads = joint_state_payloads(stamps, names, pos, vel, eff)
        rows += [(int(s), stream, p) for s, p in zip(stamps, payloads)]
    rows.sort(key=lambda r: r[0])
    return [(stream, p) for _, stream, p in rows]


def timed(fn, repeat: int) -> tuple[float, float]:
    """(wall s, CPU s) of the call with the least CPU time of ``repeat`` calls of ``fn``
    (on a shared machine the wall time counts the time others had the core)."""
    best = None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        fn()
        w, c = time.perf_counter() - w0, time.process_time() - c0
        if best is None or c < best[1]:
            best = (w, c)
    return best


def bench_live(seconds: float, repeat: int) -> None:
    from sommer_twin.interface.cdr import unpack_joint_state
    from sommer_twin.simulation.scenario import load_scenario
    from sommer_twin.supervision.frontend import MeasuredDetection, SensorFrontEnd

    msgs = live_messages(seconds)
    n = len(msgs)
    scenario = load_scenario("second_kind")

    def decode_only():
        for _, raw in msgs:
            f, v = unpack_joint_state(raw)
            (p, w, e), (np_, nv, ne) = f.starts, f.counts
            v[0] * 1_000_000_000 + v[1], v[p:p + np_], v[w:w + nv], v[e:e + ne]

    blocks = []

    def frontend_only():
        fe = SensorFrontEnd.for_scenario(scenario)
        add, take = fe.add_cdr, fe.blocks
        for stream, raw in msgs:
            add(stream, raw)
            blocks.extend(take())

    zones = MeasuredDetection(scenario).zones
    statuses = []

    def with_detector():
        run = MeasuredDetection(scenario, zones=zones)
        add, update = run.add_cdr, run.update
        for stream, raw in msgs:
            add(stream, raw)
            statuses.extend(update())

    with_detector()  # warm-up: the detector's kernels, the codec's formats
    statuses.clear()
    results = []
    for name, fn in (("decoding alone (baseline)", decode_only), ("front-end: add_cdr + blocks", frontend_only),
                     ("front-end + capture detector", with_detector)):
        blocks.clear()
        statuses.clear()
        wall, cpu = timed(fn, repeat)
        results.append((name, wall, cpu))
    base = results[0][2]
    print(f"live: {n} messages ({seconds:g} s of 3 x {RATE:g} Hz JointStates, jittered), least CPU of {repeat}")
    for name, wall, cpu in results:
        us = cpu / n * 1e6
        share = cpu / seconds  # CPU s per s of data = share of one core at real time
        print(f"  {name:<32} {us:6.2f} us/message CPU ({wall / n * 1e6:6.2f} wall)  {cpu / base:5.2f}x decoding  "
              f"{share:6.1%} of a core at 3 x 1 kHz")
    print(f"  ({len(statuses) // repeat if repeat else 0} statuses per run; goal: under 10 % of a core)")


def bench_offline(bag_seconds: float, repeat: int) -> None:
    from dataclasses import replace

    from sommer_twin.analyses.zones import predict_zones
    from sommer_twin.calibration.rig import SAMPLE_RIG_BAG, record_rig_bag
    from sommer_twin.cli.detect import detect_bag
    from sommer_twin.recording.bag_reader import RecordedBag
    from sommer_twin.simulation.scenario import load_scenario
    from sommer_twin.supervision.frontend import STREAMS, StreamNames
    from sommer_twin.supervision.timeline import detect_streams

    work = Path(tempfile.mkdtemp(prefix="bench_frontend_"))
    bag = work / "rig_70s"
    recipe = replace(SAMPLE_RIG_BAG, duration=bag_seconds, gaps=((14.0, 14.3),))
    t0 = time.perf_counter()
    record_rig_bag(bag, recipe)
    print(f"\noffline: a {bag_seconds:g} s rig bag at {recipe.rate_hz:g} Hz written in "
          f"{time.perf_counter() - t0:.1f} s "
          f"({sum(f.stat().st_size for f in bag.iterdir()) / 1e6:.1f} MB)")
    names = StreamNames({s: t for s, t in (r.split(":=") for r in REMAP)})
    scenario = load_scenario("second_kind")
    zones = predict_zones(scenario)
    detect_bag(bag, scenario, remap=REMAP)  # warm-up

    def read():
        rb = RecordedBag.read(bag)
        return {s: rb.joint_states(names.topic(s)) for s in STREAMS}

    streams = read()
    timeline = [None]

    def detect():
        timeline[0] = detect_streams(scenario, streams, names, zones=zones)

    rows = [("read + decode the bag (baseline)", timed(read, repeat)[1]),
            ("front-end + detector", timed(detect, repeat)[1]),
            ("zone prediction (once per run)", timed(lambda: predict_zones(scenario), repeat)[1]),
            ("detect_bag, all in one call", timed(lambda: detect_bag(bag, "second_kind", remap=REMAP), repeat)[1])]
    duration = timeline[0].duration
    base = rows[0][1]
    for name, wall in rows:
        print(f"  {name:<34} {wall:6.3f} s CPU  {duration / wall:7.0f}x real time  {wall / base:5.2f}x reading")
    cmd = [sys.executable, "-m", "sommer_twin.cli", "detect", str(bag), "--scenario", "second_kind"]
    for r in REMAP:
        cmd += ["--remap", r]
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=str(ROOT))
        walls.append(time.perf_counter() - t0)
    imports = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import sommer_twin.cli, sommer_twin.supervision.frontend, "
                        "sommer_twin.analyses.stability"], check=True, cwd=str(ROOT))
        imports.append(time.perf_counter() - t0)
    print(f"  {'sommer-twin detect, the process':<34} {min(walls):6.3f} s wall "
          f"{duration / min(walls):6.0f}x real time  "
          f"(goal >= 50x); of which starting Python and its imports {min(imports):.3f} s")
    caps = ", ".join(f"{a:.2f}-{b:.2f}" for a, b in timeline[0].captured_intervals)
    print(f"  ({timeline[0].time.size} statuses over {duration:.1f} s; captured {caps} s)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="s of 3 x 1 kHz data for the live figures")
    ap.add_argument("--bag-seconds", type=float, default=70.0, help="s of the rig bag for the offline figures")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    bench_live(args.seconds, args.repeat)
    bench_offline(args.bag_seconds, args.repeat)


if __name__ == "__main__":
    main()
