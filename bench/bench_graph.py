"""Real-time factor of the lockstep node set at each tree's default rates (second kind,
60 V), optionally beside a reference commit measured in the same run.

Each tree runs as its own defaults have it (this one: the armature coupling at 250 Hz,
the state topics at every exchange, /clock at 50 Hz; 0ee727c and before: the torque
extrapolation at 1 kHz, /clock at every exchange), so a ratio is what a user of each gets.

Prints, for this tree and (``--reference DIR``) a worktree of another commit:
  * the monolithic compiled integration (baseline, no ROS),
  * the plain co-simulation loop (``cosim.run.cosimulate``, the node protocol without
    ROS), warm (kernels loaded, one short run first), best of three 10 s runs,
  * the three-node set (clock, motor, rotor) in one process (EventsExecutor) and as
    three processes,
  * the five-node supervised set (+ capture_detector, supervisor; the motor in
    supervised lockstep) in one process and as five processes, where the tree has it,
  * CPU per node process in real-time mode (real_time_factor 1), with ``--cpu``.
Each figure is the best of ``--repeat`` (3) measurements, each in a fresh process, every
repetition measuring each figure once, the trees alternating (current, reference,
reference, current, ...), so a regression shows as a ratio measured side by side on the
same loaded machine.  With ``--paired``, also the supervised graph against the bare one
in one process from alternating 0.5 s segments of the two twins side by side
(:func:`measure_paired`), and the same as node processes, one graph stopped (SIGSTOP)
while the other runs (:func:`measure_paired_processes`): this machine's speed drifts by a
third within a minute, and pairs a second apart see the same machine.  Node processes are
timed by a probe that reads no topic while they are timed (:func:`measure_processes`:
``rotor/state`` until t = 1 s, then the rotor process's own run time until it goes idle at
its stop time; a reader of the state stream ``rotor/state`` took CPU from the graph and pulled
the two graphs' figures together), the paired ones from ``rotor/samples`` (50 messages
per simulated second).  Every rate is given per
wall second and per CPU second of the measured process(es) (for node processes, all of
them together): on a machine shared with other jobs the wall figures follow the load,
the CPU figures mostly the code.  Graph rates are taken
from 1 s of simulated time on (start-up and the supervisor's plan tables excluded).
Figures only; nothing is asserted.

Run:  .venv/bin/python bench/bench_graph.py --reference ../wt-ref   (a ``git worktree``
of the reference commit; its own ``.venv/bin/python`` is used if it has one, else this
interpreter, and the tree is put first on ``PYTHONPATH`` for the measuring process and
the node processes it starts; each measurement reports which ``sommer_twin`` it
imported, and a mismatch is an error).
"""
from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
DOMAIN = 77
RESULT = "BENCH_RESULT "
#: (key, label, unit of the ratio column)
FIGURES = [
    ("mono", "monolithic compiled RK4 (baseline)"),
    ("loop", "plain co-simulation loop (no ROS), warm"),
    ("one3", "three nodes, one process"),
    ("proc3", "three nodes, three processes"),
    ("one5", "five nodes (supervised), one process"),
    ("proc5", "five nodes (supervised), five processes"),
]


# -- measurements (run in a fresh process whose sommer_twin is the tree under test) ----------
def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _best_of_three(run, simulated: float) -> tuple[float, float]:
    """(simulated s per wall s, per CPU s of this process), each the best of three runs."""
    wall = cpu = float("inf")
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        run()
        wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    return simulated / wall, simulated / cpu


def measure_mono(sim: float) -> tuple[float, float]:
    from sommer_twin.simulation.scenario import load_scenario
    from sommer_twin.simulation.transient import simulate

    sc = load_scenario("second_kind")
    simulate(sc, 60.0, duration=0.01)
    return _best_of_three(lambda: simulate(sc, 60.0, duration=60.0), 60.0)


def measure_loop(sim: float) -> tuple[float, float]:
    from sommer_twin.cosim.run import cosimulate
    from sommer_twin.simulation.scenario import load_scenario

    sc = load_scenario("second_kind")
    cosimulate(sc, 60.0, duration=0.5)  # warm: kernels loaded, every code path run once
    return _best_of_three(lambda: cosimulate(sc, 60.0, duration=10.0), 10.0)


def _exchange_rate() -> float:
    """Hz, the default exchange rate of the tree under test (1000 in trees that predate
    the parameter table, whose nodes exchanged at 1 kHz)."""
    try:
        from sommer_twin.interface.parameters import parameter_spec
    except ImportError:
        return 1000.0
    return float(parameter_spec("rotor_node", "exchange_rate_hz").default)


def _in_process_twin():
    try:
        from sommer_twin.nodes.graph import InProcessTwin
    except ImportError:  # before the interface/ros split
        from sommer_twin.ros.graph import InProcessTwin
    return InProcessTwin


def _supports_supervised() -> bool:
    import inspect

    return "supervised" in inspect.signature(_in_process_twin()).parameters


def measure_one(sim: float, supervised: bool) -> tuple[float | None, float | None]:
    """(simulated s per wall s, per CPU s of the process, DDS threads included)."""
    InProcessTwin = _in_process_twin()
    if supervised and not _supports_supervised():
        return None, None
    kwargs = {"supervised": True} if supervised else {}
    with InProcessTwin("second_kind", node_parameters={"voltage_profile": [0.0, 60.0]}, domain_id=DOMAIN,
                       **kwargs) as twin:
        twin.run_until(1.0, timeout=120)
        t0, c0 = time.perf_counter(), time.process_time()
        twin.run_until(1.0 + sim, timeout=600)
        return sim / (time.perf_counter() - t0), sim / (time.process_time() - c0)


def measure_paired(sim: float, segment: float = 0.5) -> dict:
    """The supervised graph against the bare one in one process, in alternating segments:
    both twins built side by side (two domains), run to t = 1 s, then ``segment`` s of
    simulated time each in turn (the order swapped every pair) until each has run ``sim``
    s.  On a shared machine whose speed drifts by a third within a minute, the pairs see
    the same machine; best-of-three runs minutes apart do not.  Returns the ratio of the
    supervised graph's real-time factor to the bare one's over all segments, and the
    median of the pairs' ratios."""
    import statistics

    InProcessTwin = _in_process_twin()
    if not _supports_supervised():
        return {}
    params = {"voltage_profile": [0.0, 60.0]}
    with InProcessTwin("second_kind", node_parameters=params, domain_id=DOMAIN) as bare, \
            InProcessTwin("second_kind", node_parameters=params, domain_id=DOMAIN + 1, supervised=True) as sup:
        bare.run_until(1.0, timeout=120)
        sup.run_until(1.0, timeout=120)
        walls = {"bare": [], "sup": []}
        t = 1.0
        for i in range(int(round(sim / segment))):
            t += segment
            for label, twin in ((("bare", bare), ("sup", sup)) if i % 2 == 0 else (("sup", sup), ("bare", bare))):
                t0 = time.perf_counter()
                twin.run_until(t, timeout=600)
                walls[label].append(time.perf_counter() - t0)
    pairs = [b / s for b, s in zip(walls["bare"], walls["sup"])]
    return {"ratio": sum(walls["bare"]) / sum(walls["sup"]), "median": statistics.median(pairs),
            "rtf": len(pairs) * segment / sum(walls["bare"]), "rtf_sup": len(pairs) * segment / sum(walls["sup"])}


def _params_file(path: Path, node_parameters: dict) -> Path:
    from sommer_twin.tools import launch

    write = getattr(launch, "twin_params_file", None) or launch.write_params_file
    return write(path, "second_kind", None, node_parameters)


def _stamp_ns(raw: bytes) -> int:
    """header.stamp (ns) of a serialized JointState: it leads the CDR after the 4-byte
    encapsulation header (int32 sec, uint32 nanosec, little-endian) -- read here so the
    probe imports nothing of the tree it times, whose codecs may predate this bench."""
    sec, nanosec = struct.unpack_from("<iI", raw, 4)
    return sec * 1_000_000_000 + nanosec


def _runtime_ns(pid: int) -> int:
    """ns the process's main thread (the executor: every callback, every step) has run."""
    return int(Path(f"/proc/{pid}/schedstat").read_text().split()[0])


def measure_processes(sim: float, rtf: float, supervised: bool, wall_limit: float = 300.0,
                      poll: float = 0.005, idle_after: float = 0.5):
    """(simulated s per wall s from t = 1 s on, CPU share per node) of the node set as processes
    (None, {} for a tree without the supervised set).

    The probe reads no topic while the graph is timed: a reader of the stream ``rotor/state``
    costs the rotor a third reader and takes CPU the two cores lack (it pulled the
    supervised and bare figures together), and ``rotor/samples`` is not in every tree.  It
    reads ``rotor/state`` (volatile) until t = 1 s and drops the subscription; the graph
    then runs to its ``stop_time`` (t = 1 s + ``sim``), and its end is when the rotor's
    main thread stopped running (``/proc/PID/schedstat``, polled every ``poll`` s: the last
    poll over which it ran more than a fifth of the time, once it has been idle
    ``idle_after`` s); a transient-local reader then confirms that the last state is that
    of the stop time."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from sommer_twin.tools.launch import TwinProcesses, graph_environment

    if supervised and not _supports_supervised():
        return None, {}
    tmp = tempfile.mkdtemp(prefix="bench_graph_p_")
    node_parameters = {"voltage_profile": [0.0, 60.0], "real_time_factor": rtf, "stop_time": sim + 1.0}
    if supervised:
        node_parameters["supervised"] = True
    params = _params_file(Path(tmp) / "p.yaml", node_parameters)
    env = graph_environment(DOMAIN, True, tmp)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = Node("bench_probe", context=context)
    ex = EventsExecutor(context=context)
    ex.add_node(node)
    seen = {"first": None, "t_first": None, "last": None}

    def on_start(raw):
        if seen["first"] is None and _stamp_ns(raw) >= 1_000_000_000:
            seen["first"], seen["t_first"] = _stamp_ns(raw), time.perf_counter()

    def on_last(raw):
        seen["last"] = max(seen["last"] or 0, _stamp_ns(raw))

    volatile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    target = int(round((sim + 1.0) * 1e9))
    kwargs = {"supervised": True} if supervised else {}
    try:
        with TwinProcesses(params, env, **kwargs) as procs:
            pids = {n: p.pid for n, p in procs.procs.items()}
            rotor = pids["rotor_node"]
            end = time.monotonic() + wall_limit
            start = node.create_subscription(JointState, "rotor/state", on_start, volatile, raw=True)
            while seen["first"] is None and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.01)
            node.destroy_subscription(start)
            if seen["first"] is None:
                raise RuntimeError(f"the node processes did not reach t = 1 s in {wall_limit:g} s "
                                   f"(another graph on ROS_DOMAIN_ID {DOMAIN}? use --domain)")
            cpu0 = {n: _cpu_seconds(pid) for n, pid in pids.items()}
            ran, busy_until = _runtime_ns(rotor), time.perf_counter()
            while time.perf_counter() - busy_until < idle_after and time.monotonic() < end:
                time.sleep(poll)
                now, runtime = time.perf_counter(), _runtime_ns(rotor)
                if runtime - ran > 0.2e9 * poll:
                    busy_until = now
                ran = runtime
            cpu1 = {n: _cpu_seconds(pid) for n, pid in pids.items()}
            node.create_subscription(JointState, "rotor/state", on_last, latched, raw=True)
            confirm = time.monotonic() + 30.0
            while (seen["last"] or 0) < target and time.monotonic() < confirm:
                ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    if seen["last"] != target:
        last = "none" if seen["last"] is None else f"t = {seen['last'] * 1e-9:.3f} s"
        raise RuntimeError(f"the node processes went idle at {last}, not at their stop time {sim + 1.0:g} s "
                           f"(stalled, or {wall_limit:g} s were not enough)")
    wall = busy_until - seen["t_first"]
    simulated = (target - seen["first"]) * 1e-9
    cpu = {n: (cpu1[n] - cpu0[n]) / wall for n in pids}
    return simulated / wall, cpu


def _alternate(graphs, sim, segment, walls, spin, wall_limit) -> dict:
    """:func:`measure_paired_processes`' segments (fills ``walls``); CPU s per simulated s
    of each node process over the measured segments."""
    import signal

    rate = _exchange_rate()
    step = int(round(segment * rate))
    # both to t = 1 s side by side (start-up and plan tables excluded), then both stopped: a
    # graph stopped for the seconds the other takes to start can lose messages for good
    # (Fast DDS's shared-memory transport recreates the port of a process that does not
    # answer its health check while stopped; a motor/rotor pair then waited on each other)
    end = time.monotonic() + wall_limit
    while min(g["seen"] for g in graphs.values()) < rate:
        if time.monotonic() > end:
            raise RuntimeError("a graph did not reach t = 1 s (another graph on the domain? use --domain)")
        for g in graphs.values():
            g["executor"].spin_once(timeout_sec=0.002)
    for g in graphs.values():
        for pid in g["pids"]:
            os.kill(pid, signal.SIGSTOP)
    warm = 2  # pairs not measured: the first resume after a long stop is slow (DDS repairs)
    cpu0 = None
    for i in range(-warm, int(round(sim / segment))):
        if i == 0:
            cpu0 = {pid: _cpu_seconds(pid) for g in graphs.values() for pid in g["pids"]}
        for label in (("bare", "sup") if i % 2 == 0 else ("sup", "bare")):
            g = graphs[label]
            g["executor"].spin_once(timeout_sec=0.0)  # blocks that came after the stop
            start = g["seen"]
            g["target"] = start + step
            t0 = time.perf_counter()
            for pid in g["pids"]:
                os.kill(pid, signal.SIGCONT)
            spin(g, lambda: g["target"] is None, wall_limit)
            if i >= 0:
                walls[label].append((g["t_seen"] - t0, (g["seen"] - start) / rate))
    return {label: {n: (_cpu_seconds(pid) - cpu0[pid]) / sum(x for _, x in walls[label])
                    for n, pid in zip(g["names"], g["pids"])} for label, g in graphs.items()}


def measure_paired_processes(sim: float, segment: float = 0.5, wall_limit: float = 120.0) -> dict:
    """The supervised graph against the bare one as node processes, in alternating
    segments: both graphs started and run to t = 1 s side by side (two domains), then only
    one runs at a time -- the other's processes stopped (SIGSTOP) -- for ``segment`` s of
    simulated time each in turn, until each has run ``sim`` s more.  Both see the same machine, which a
    second apart it is, minutes apart not.  A graph's progress is read from its
    ``rotor/samples`` (50 blocks per simulated second, so the probe takes little CPU); it is
    stopped from the probe's callback as soon as a block reaches its segment's end.  A
    segment is well under the supervisor's pause threshold (0.5 s of wall time), so neither
    graph notices that it is paused.  Returns the ratio of the supervised graph's real-time
    factor to the bare one's over all segments and the median of the pairs' ratios."""
    import signal
    import statistics

    if not _supports_supervised():
        return {}  # a tree before the supervised set (and its rotor/samples)

    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from sommer_twin.interface import topics as itf
    from sommer_twin.interface.cdr import decode_float64_array
    from sommer_twin.interface.samples import SamplesCodec
    from sommer_twin.simulation.scenario import load_scenario
    from sommer_twin.tools.launch import TwinProcesses, graph_environment

    model = load_scenario("second_kind").model
    codec = SamplesCodec(len(model.spin_joints), len(model.whirl_names))
    graphs = {}
    for label, domain, supervised in (("bare", DOMAIN, False), ("sup", DOMAIN + 1, True)):
        tmp = tempfile.mkdtemp(prefix="bench_graph_pp_")
        node_parameters = {"voltage_profile": [0.0, 60.0], "real_time_factor": 0.0, "stop_time": 3.0 * sim + 10.0}
        if supervised:
            node_parameters["supervised"] = True
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        g = graphs[label] = {"params": _params_file(Path(tmp) / "p.yaml", node_parameters),
                             "env": graph_environment(domain, True, tmp), "context": context,
                             "seen": -1, "target": None, "t_seen": None, "pids": []}
        node = g["node"] = Node("bench_probe", context=context)

        def on_samples(raw, g=g):
            got = codec.last(decode_float64_array(raw)[1])
            k = got[0] if got is not None else -1
            if k > g["seen"]:
                g["seen"], g["t_seen"] = k, time.perf_counter()
                if g["target"] is not None and k >= g["target"]:
                    for pid in g["pids"]:
                        os.kill(pid, signal.SIGSTOP)
                    g["target"] = None

        node.create_subscription(Float64MultiArray, itf.ROTOR_SAMPLES.name, on_samples, 100, raw=True)
        g["executor"] = EventsExecutor(context=context)
        g["executor"].add_node(node)
    walls = {"bare": [], "sup": []}

    def spin(g, until, limit):
        end = time.monotonic() + limit
        while not until() and time.monotonic() < end:
            g["executor"].spin_once(timeout_sec=0.002)
        if not until():
            raise RuntimeError("a graph stopped advancing (another graph on the domain? use --domain)")

    try:
        with TwinProcesses(graphs["bare"]["params"], graphs["bare"]["env"]) as bare, \
                TwinProcesses(graphs["sup"]["params"], graphs["sup"]["env"], supervised=True) as sup:
            for label, procs in (("bare", bare), ("sup", sup)):
                graphs[label]["names"], graphs[label]["pids"] = list(procs.procs), [p.pid for p in procs.procs.values()]
            try:
                cpu = _alternate(graphs, sim, segment, walls, spin, wall_limit)
            finally:  # a stopped process would not end on the SIGTERM of the clean-up
                for g in graphs.values():
                    for pid in g["pids"]:
                        os.kill(pid, signal.SIGCONT)
    finally:
        for g in graphs.values():
            g["executor"].shutdown()
            g["node"].destroy_node()
            rclpy.shutdown(context=g["context"])
    rtf = {label: sum(s for _, s in w) / sum(t for t, _ in w) for label, w in walls.items()}
    pairs = [(ss / ts) / (sb / tb) for (tb, sb), (ts, ss) in zip(walls["bare"], walls["sup"])]
    return {"ratio": rtf["sup"] / rtf["bare"], "median": statistics.median(pairs), "rtf": rtf["bare"],
            "rtf_sup": rtf["sup"], "cpu": cpu}


def worker(kind: str, sim: float, domain: int) -> dict:
    global DOMAIN
    import sommer_twin

    DOMAIN = domain

    out = {"kind": kind, "module": str(Path(sommer_twin.__file__).resolve().parents[1]),
           "exchange_rate_hz": _exchange_rate()}
    if kind == "mono":
        out["rtf"], out["cpu_rtf"] = measure_mono(sim)
    elif kind == "loop":
        out["rtf"], out["cpu_rtf"] = measure_loop(sim)
    elif kind in ("one3", "one5"):
        out["rtf"], out["cpu_rtf"] = measure_one(sim, kind == "one5")
    elif kind in ("proc3", "proc5"):
        out["rtf"], cpu = measure_processes(sim, 0.0, kind == "proc5")
        # simulated s per CPU s of all node processes together (cpu: each one's share of the wall time)
        out["cpu_rtf"] = out["rtf"] / sum(cpu.values()) if out["rtf"] and cpu else None
    elif kind == "pair":
        out.update(measure_paired(sim))
    elif kind == "pairproc":
        out.update(measure_paired_processes(sim))
    elif kind in ("rt3", "rt5"):
        _, out["cpu"] = measure_processes(min(sim, 10.0), 1.0, kind == "rt5")
    else:
        raise SystemExit(f"unknown measurement {kind!r}")
    # a module the tree lacks may have come from another tree (an editable install's finder
    # serves any sommer_twin subpackage it knows): then the figure is not the tree's
    tree = Path(out["module"])
    foreign = sorted(name for name, module in list(sys.modules.items())
                     if name.split(".")[0] == "sommer_twin" and getattr(module, "__file__", None)
                     and not Path(module.__file__).resolve().is_relative_to(tree))
    if foreign:
        raise SystemExit(f"error: measuring {tree} imported {', '.join(foreign)} from another tree")
    return out


# -- the driver: fresh processes, trees alternating ------------------------------------------
def interpreter(tree: Path) -> str:
    own = tree / ".venv" / "bin" / "python"
    return str(own) if own.exists() else sys.executable


def run_worker(tree: Path, kind: str, sim: float, domain: int) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tree)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    env.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_graph_"))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    cmd = [interpreter(tree), str(Path(__file__).resolve()), "--worker", kind, "--sim", str(sim), "--tree", str(tree),
           "--domain", str(domain)]
    proc = subprocess.run(cmd, env=env, cwd=str(tree), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stdout.splitlines():
        if line.startswith(RESULT):
            got = json.loads(line[len(RESULT):])
            if Path(got["module"]) != tree.resolve():
                raise SystemExit(f"error: measuring {tree} imported sommer_twin from {got['module']}")
            return got
    raise SystemExit(f"error: {kind} in {tree} failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reference", type=Path, help="worktree of the reference commit")
    ap.add_argument("--repeat", type=int, default=3, help="measurements per figure and tree (best kept)")
    ap.add_argument("--sim", type=float, default=20.0, help="simulated seconds timed per graph run")
    ap.add_argument("--only", default="", help="comma-separated subset of " + ",".join(k for k, _ in FIGURES))
    ap.add_argument("--domain", type=int, default=DOMAIN, help=f"ROS_DOMAIN_ID of the graphs ({DOMAIN})")
    ap.add_argument("--cpu", action="store_true", help="also CPU per node process in real-time mode")
    ap.add_argument("--paired", action="store_true",
                    help="also the one-process supervised/bare ratio in alternating segments (see measure_paired)")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--tree", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        sys.path.insert(0, str(args.tree))
        print(RESULT + json.dumps(worker(args.worker, args.sim, args.domain)), flush=True)
        return
    trees = [("current", HERE)]
    if args.reference is not None:
        ref = args.reference.resolve()
        if not (ref / "sommer_twin" / "__init__.py").exists():
            raise SystemExit(f"error: {ref} is not a sommer_twin tree")
        trees.append(("reference", ref))
    kinds = [k for k, _ in FIGURES if not args.only or k in args.only.split(",")]
    best: dict = {}
    rates: dict = {}  # tree label -> its default exchange rate, Hz (as its worker reported it)
    # every repetition measures each figure once, so the figures a ratio compares (bare and
    # supervised, this tree and the reference) are minutes, not a quarter of an hour, apart
    for rep in range(args.repeat):
        for kind in kinds:
            order = trees if rep % 2 == 0 else trees[::-1]
            for label, tree in order:
                got = run_worker(tree, kind, args.sim, args.domain)
                rates[label] = got.get("exchange_rate_hz")
                for measure in ("rtf", "cpu_rtf"):
                    if got.get(measure) is not None:
                        best[label, kind, measure] = max(best.get((label, kind, measure), 0.0), got[measure])
                print(f"  {kind:5s} {label:9s} run {rep + 1}: {_fmt(got['rtf'])} wall, {_fmt(got.get('cpu_rtf'))} CPU",
                      file=sys.stderr, flush=True)
    print("Real-time factor, second kind at 60 V, each tree at its default rates, best of "
          f"{args.repeat}: simulated s per wall s, and per CPU s of the process(es) (the cost; a loaded machine "
          "stretches wall time far more than CPU time)")
    if len(trees) > 1:
        print(f"  reference: {trees[1][1]} ({_describe(trees[1][1])}), exchange {_rate(rates.get('reference'))}")
    print(f"  current  : {HERE} ({_describe(HERE)}), exchange {_rate(rates.get('current'))}")
    for measure, title in (("rtf", "per wall s"), ("cpu_rtf", "per CPU s")):
        head = f"  {title:42s} {'current':>9s}"
        if len(trees) > 1:
            head += f" {'reference':>10s} {'ratio':>7s}"
        print(head)
        for kind, label in FIGURES:
            if kind not in kinds:
                continue
            cur = best.get(("current", kind, measure))
            line = f"    {label:40s} {_fmt(cur):>9s}"
            if len(trees) > 1:
                ref = best.get(("reference", kind, measure))
                ratio = f"{cur / ref:.2f}" if cur and ref else "n/a"
                line += f" {_fmt(ref):>10s} {ratio:>7s}"
            print(line)
    # issue 18's measure: the supervised graph against the bare one, each tree in the same run
    pairs = [("one", "one3", "one5", "one process"), ("proc", "proc3", "proc5", "as processes")]
    for measure, title in (("rtf", "per wall s"), ("cpu_rtf", "per CPU s")):
        for _, bare, sup, where in pairs:
            if bare not in kinds or sup not in kinds:
                continue
            line = f"  supervised / bare, {where}, {title}:"
            for label, _ in trees:
                b, v = best.get((label, bare, measure)), best.get((label, sup, measure))
                line += f"  {label} {v / b:.2f}" if b and v else f"  {label} n/a"
            print(line)
    if args.paired:
        for kind, where in (("pair", "one process, in alternating 0.5 s segments"),
                            ("pairproc", "as processes, in alternating 0.5 s segments, the other graph stopped")):
            print(f"  supervised / bare, {where} ({args.sim:g} s each, {args.repeat} runs, the trees alternating):")
            got = {label: [] for label, _ in trees}
            for rep in range(args.repeat):
                for label, tree in (trees if rep % 2 == 0 else trees[::-1]):
                    run = run_worker(tree, kind, args.sim, args.domain)
                    if run.get("ratio"):
                        got[label].append(run)
            for label, _ in trees:
                if got[label]:
                    print(f"    {label:9s}: " + ", ".join(f"{g['ratio']:.3f} (pairs' median {g['median']:.3f}; "
                                                          f"{g['rtf']:.1f} x bare)" for g in got[label]))
                    cpu = got[label][-1].get("cpu", {}).get("sup")
                    if cpu:
                        print("      CPU s per simulated s, supervised graph (last run): "
                              + ", ".join(f"{n} {c:.3f}" for n, c in cpu.items()))
    if args.cpu:
        for label, tree in trees:
            for kind, name in (("rt3", "three nodes"), ("rt5", "five nodes")):
                cpu = run_worker(tree, kind, args.sim, args.domain).get("cpu") or {}
                if cpu:
                    print(f"  real-time mode (factor 1), {name}, {label}, CPU per node process:")
                    for node, frac in cpu.items():
                        print(f"    {node:16s}: {100 * frac:5.1f} % of one core")


def _rate(hz) -> str:
    return "?" if hz is None else f"{hz:g} Hz"


def _fmt(value) -> str:
    return "n/a" if value is None else f"{value:.1f} x"


def _describe(tree: Path) -> str:
    try:
        return subprocess.run(["git", "-C", str(tree), "log", "-1", "--format=%h %s"], capture_output=True,
                              text=True, check=True).stdout.strip()[:72]
    except (OSError, subprocess.CalledProcessError):
        return "not a git tree"


if __name__ == "__main__":
    main()
