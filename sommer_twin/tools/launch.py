"""``sommer-twin up``: bring the node set up as separate processes (launch without
ros2launch, which is not on PyPI).

Writes one ROS 2 parameter file (scenario + ``--set`` overrides + node parameters) --
two with ``--plant-set``: the motor and rotor (the plant) get the overrides on top, the
detector and supervisor (the model) do not -- starts ``clock_node``, ``motor_node`` and
``rotor_node`` (and the supervision nodes) as child processes with
``--ros-args --params-file``, shows a one-line live status, and on Ctrl-C, SIGTERM,
the end of ``--duration`` or a child's exit stops every child (SIGINT, then SIGKILL
after a grace period) so that nothing is left behind.  Nothing is left behind when the
launcher is killed either: each child gets SIGTERM from the kernel when its launcher
dies (``PR_SET_PDEATHSIG``), and the parameter file is an anonymous in-memory file
(``memfd``) the children inherit, not a file on disk.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..interface import topics as itf
from ..interface.parameters import EXCHANGE_RATE
from ..interface.status import SupervisorKey
from ..ros.params import scenario_parameter_values, write_params_file
from .respawn import RespawnPolicy, Respawner

__all__ = ["TwinProcesses", "ParamsFile", "twin_node_parameters", "graph_environment", "twin_params_file",
           "running_twin", "check_domain_id", "up", "watch_children", "StatusMonitor", "PLANT_EXECUTABLES"]


def twin_params_file(path: Path, scenario: str, overrides=None, node_parameters: dict | None = None) -> Path:
    """Validate the scenario and write the one parameter file every node process reads."""
    return write_params_file(path, scenario_parameter_values(scenario, overrides, node_parameters))


class ParamsFile:
    """The node processes' parameter file, leaving nothing on disk however the launcher ends.

    On Linux an anonymous in-memory file (``memfd``): children inherit the descriptor
    (``pass_fds``) and read ``/proc/self/fd/N``; it disappears with the last process that
    holds it.  Elsewhere a temporary directory, removed by :meth:`close`.
    """

    def __init__(self, scenario: str, overrides=None, node_parameters: dict | None = None):
        self.fd = None
        self._tmp = None
        if hasattr(os, "memfd_create"):
            self.fd = os.memfd_create("sommer_twin_params", 0)  # no MFD_CLOEXEC: children inherit it
            os.set_inheritable(self.fd, True)
            self.path = twin_params_file(Path(f"/proc/self/fd/{self.fd}"), scenario, overrides, node_parameters)
        else:  # pragma: no cover - not Linux
            self._tmp = tempfile.TemporaryDirectory(prefix="sommer_twin_params_")
            self.path = twin_params_file(Path(self._tmp.name) / "params.yaml", scenario, overrides, node_parameters)

    @property
    def pass_fds(self) -> tuple:
        return () if self.fd is None else (self.fd,)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
        if self._tmp is not None:
            self._tmp.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def twin_node_parameters(real_time_factor: float = 1.0, exchange_rate_hz: float = EXCHANGE_RATE.default,
                         stop_time: float = 0.0,
                         voltage: float | None = None, supervised: bool = False, join: bool = False) -> dict:
    """The node parameters a started node set shares besides the scenario's (``up`` and
    ``launch/twin.launch.py``): pace (``real_time_factor``, simulated s per wall-clock s),
    ``exchange_rate_hz`` (Hz), ``stop_time`` (s of simulated time, 0 = forever), the initial
    voltage command (V, from t = 0; None: the scenario's ``input.command``), ``supervised`` lockstep of
    the motor, and ``join_wait`` 0 for a new graph (nothing to rejoin: start at once)."""
    params = {"real_time_factor": float(real_time_factor), "exchange_rate_hz": float(exchange_rate_hz),
              "stop_time": float(stop_time)}
    if not join:
        params["join_wait"] = 0.0
    if voltage is not None:
        params["voltage_profile"] = [0.0, float(voltage)]
    if supervised:
        params["supervised"] = True
    return params


def graph_environment(domain_id: int | None = None, localhost_only: bool = True, log_dir: str | None = None) -> dict:
    """Environment for the twin's processes: domain, discovery range, log directory."""
    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env.setdefault("ROS_DOMAIN_ID", "0")
    if localhost_only:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if log_dir:
        env["ROS_LOG_DIR"] = log_dir
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def _end_with_parent():
    """In a child, before exec: SIGTERM when the launcher dies, however it dies (Linux
    ``PR_SET_PDEATHSIG``; a launcher killed with SIGKILL cannot stop its children itself)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1
    except OSError:  # pragma: no cover - not Linux: the launcher's own cleanup still runs
        pass


def running_twin(ros, namespace: str = "", wait: float = 3.0) -> list[str]:
    """Names of the twin's nodes already on the graph of ``ros`` in ``namespace`` (waits up
    to ``wait`` s for discovery); empty when no twin runs there."""
    from rclpy.node import Node

    probe = ros.add(Node("sommer_twin_probe", context=ros.context))
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    ours = {n.executable for n in itf.GRAPH_NODES + itf.MACHINE_NODES}  # a recorder or bridge waiting is no twin
    topics = [f"{ns}/{t.name}" for t in itf.STATE_TOPICS]

    def found():
        return [name for name, node_ns in probe.get_node_names_and_namespaces()
                if name in ours and node_ns.rstrip("/") == ns]

    graph = {n.executable for n in itf.GRAPH_NODES}
    ros.spin_until(lambda: graph <= set(found()), wait)  # discovery: give every node its chance
    names = sorted(set(found()))
    if not names and any(probe.count_publishers(t) for t in topics):
        names = ["(unnamed publishers of the twin's state topics)"]
    ros.remove(probe)
    return names


#: the executables that are the machine (the plant): they read the plant's parameter file
PLANT_EXECUTABLES = ("motor_node", "rotor_node", "machine_node")
#: s a restarted motor or rotor node waits for its peer's history (the parameter's default)
JOIN_WAIT_DEFAULT = 5.0
#: s ``up --duration`` waits, once the rotor has reached the duration, for /clock to follow
CLOCK_CATCH_UP = 10.0


class TwinProcesses:
    """The node set as child processes; a context manager that always cleans up."""

    def __init__(self, params_file, env: dict, namespace: str = "", nodes=None, stdout=None, stderr=None,
                 supervised: bool = False, plant_params_file=None, remaps: dict | None = None):
        """``params_file``: a :class:`ParamsFile` or a path (the model's); ``plant_params_file``
        the same for the plant's nodes when the plant differs from the model; ``remaps``:
        executable -> ROS remappings (``from:=to``) of that node."""
        self.remaps = dict(remaps or {})
        self.pass_fds = tuple(getattr(params_file, "pass_fds", ())) + tuple(getattr(plant_params_file, "pass_fds", ()))
        self.params_file = Path(getattr(params_file, "path", params_file))
        self.plant_params_file = (None if plant_params_file is None
                                  else Path(getattr(plant_params_file, "path", plant_params_file)))
        self.env = env
        self.namespace = namespace
        self.specs = {n.executable: n for n in itf.NODES}
        default = itf.GRAPH_NODES + (itf.SUPERVISION_NODES if supervised else ())
        self.names = [n.executable for n in default] if nodes is None else list(nodes)
        self.procs: dict[str, subprocess.Popen] = {}
        self.stdout = stdout
        self.stderr = stderr

    def command(self, name: str) -> list[str]:
        params = self.plant_params_file if self.plant_params_file and name in PLANT_EXECUTABLES else self.params_file
        cmd = [sys.executable, "-m", self.specs[name].module, "--ros-args", "--params-file", str(params)]
        if self.namespace:
            cmd += ["-r", f"__ns:=/{self.namespace.strip('/')}"]
        for remap in self.remaps.get(name, ()):
            cmd += ["-r", remap]
        return cmd

    def start(self):
        for name in self.names:
            self._spawn(name, self.command(name))
        return self

    def _spawn(self, name: str, cmd: list) -> subprocess.Popen:
        self.procs[name] = subprocess.Popen(cmd, env=self.env, stdout=self.stdout, stderr=self.stderr,
                                            start_new_session=True, pass_fds=self.pass_fds,
                                            preexec_fn=_end_with_parent)
        return self.procs[name]

    def restart(self, name: str) -> subprocess.Popen:
        """Start ``name`` again (it exited): into the running twin, so the motor and rotor
        rejoin it from their peer (``join_wait`` back at its default) instead of starting a
        new run from t = 0."""
        cmd = self.command(name)
        if name in PLANT_EXECUTABLES:
            cmd += ["-p", f"join_wait:={JOIN_WAIT_DEFAULT}"]
        return self._spawn(name, cmd)

    def exited(self) -> dict:
        """Children that have exited, with their return codes."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self, grace: float = 5.0):
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace
        for p in self.procs.values():
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False


class StatusMonitor:
    """A small subscriber node that keeps the twin's latest values for a status line
    (with the detector's state and the supervisor's mode when they run)."""

    def __init__(self, context, namespace: str, supervised: bool = False, machine: bool = False, remaps=()):
        """``machine``: a free-running machine's topics (stamps on its own clock: the status
        line counts time from its first sample; no /clock to wait for); ``remaps``: ROS
        remappings of the topics (a rig's names)."""
        from rclpy.node import Node

        from ..interface.cdr import decode_joint_state
        from ..ros.topics import create_publisher, create_subscription

        self.decode = decode_joint_state
        cli = ["--ros-args", *[x for r in remaps for x in ("-r", r)]] if remaps else None
        self.node = Node("sommer_twin_status", context=context, namespace=namespace or None, cli_args=cli)
        self.machine = bool(machine)
        self._origin_ns = None
        self._speed_at: dict = {}  # joints in rotor/state -> where the speed shown is
        self.values = {"t": math.nan, "V": math.nan, "i": math.nan, "w": math.nan, "whirl": math.nan,
                       "capture": "-", "mode": "-"}
        self.supervised = supervised
        #: restarts by node, shown on the status line
        self.restarts: dict = {}
        self._diagnostics = create_publisher(self.node, itf.DIAGNOSTICS)
        #: s: the twin's /clock (it follows the rotor; at real-time factor 0 it may lag)
        self.clock = math.nan
        create_subscription(self.node, itf.CLOCK, self._clock, raw=True)
        create_subscription(self.node, itf.MOTOR_STATE, self._motor, raw=True)
        create_subscription(self.node, itf.ROTOR_STATE, self._rotor, raw=True)
        create_subscription(self.node, itf.ROTOR_WHIRL, self._whirl, raw=True)
        if supervised:
            create_subscription(self.node, itf.CAPTURE_STATUS, self._capture)
            create_subscription(self.node, itf.SUPERVISOR_STATUS, self._supervisor)

    def _clock(self, raw):
        from ..interface.cdr import decode_stamp_ns

        self.clock = decode_stamp_ns(raw) * 1e-9

    def _motor(self, raw):
        _, _, _, vel, eff = self.decode(raw)
        self.values["V"], self.values["i"] = eff[0], vel[0]

    def _rotor(self, raw):
        ns, _, _, vel, _ = self.decode(raw)
        if self.machine:  # a machine's clock: its time from the first sample
            if self._origin_ns is None:
                self._origin_ns = ns
            ns -= self._origin_ns
        self.values["t"], self.values["w"] = ns * 1e-9, vel[self._speed_index(raw, len(vel))]

    def _speed_index(self, raw, n: int) -> int:
        """Where the last spin joint's speed is in a rotor/state of ``n`` joints (the armature
        coupling's ``armature`` joint after them carries a current), read once per layout."""
        if n not in self._speed_at:
            from ..interface.cdr import joint_state_layout

            names = joint_state_layout(raw).names
            self._speed_at[n] = max((j for j, name in enumerate(names) if name != "armature"), default=n - 1)
        return self._speed_at[n]

    def _whirl(self, raw):
        from ..physics.structure import whirl_magnitude

        _, _, pos, _, _ = self.decode(raw)
        self.values["whirl"] = float(whirl_magnitude(pos))

    def _capture(self, msg):
        self.values["capture"] = msg.status[0].message if msg.status else "-"

    def _supervisor(self, msg):
        if msg.status:
            kv = {k.key: k.value for k in msg.status[0].values}
            goal = kv.get(SupervisorKey.GOAL, "")
            self.values["mode"] = (f"{kv.get(SupervisorKey.MODE, '-')} -> {goal} rad/s ({kv.get(SupervisorKey.OUTCOME, '')})"
                                   if goal not in ("", "nan") else f"{kv.get(SupervisorKey.MODE, '-')} (no target)")

    @property
    def started(self) -> bool:
        return not math.isnan(self.values["t"])

    @property
    def no_clock(self) -> bool:
        """No /clock to wait for (a machine that stamps with the system clock)."""
        return self.machine and math.isnan(self.clock)

    def report(self, level: int, text: str, node: str) -> None:
        """``text`` about child ``node`` on ``/diagnostics`` (stamped with the twin's present)."""
        from ..ros.diagnostics import diagnostic

        t = self.values["t"]
        stamp = int(round(t * 1e9)) if math.isfinite(t) else 0
        self._diagnostics.publish(diagnostic("sommer_twin_up", level, text, {"node": node,
                                             "restarts": self.restarts.get(node, 0)}, stamp))

    def line(self) -> str:
        v = self.values
        if not self.started:
            return "waiting for the twin's first state messages ..."
        text = (f"t {v['t']:9.3f} s | V {v['V']:8.2f} V | i {v['i']:7.3f} A | "
                f"omega {v['w']:8.3f} rad/s | whirl {v['whirl']:.4g}")
        if self.supervised:
            text += f" | {v['capture']} | supervisor {v['mode']}"
        if self.restarts:
            text += " | restarted " + ", ".join(f"{n} x{c}" for n, c in self.restarts.items())
        return text


def up(scenario: str, overrides=None, namespace: str = "", domain_id: int | None = None, localhost_only: bool = True,
       real_time_factor: float = 1.0, exchange_rate_hz: float = EXCHANGE_RATE.default, duration: float = 0.0,
       voltage: float | None = None, status: bool = True, out=sys.stdout, supervised: bool = False,
       join: bool = False, plant_overrides=None, respawn: bool = True, respawn_policy=None,
       extra_parameters: dict | None = None) -> int:
    """Run the twin until Ctrl-C / SIGTERM / ``duration`` (simulated s, 0 = forever).

    A node that crashes (non-zero exit, or a signal) is restarted and rejoins the twin
    (``respawn``; bounds and back-off: :class:`~sommer_twin.tools.respawn.RespawnPolicy`),
    each restart said on stdout, on the status line and on ``/diagnostics``; without
    ``respawn``, or once a node's restarts are used up, its crash stops the twin (exit 1).

    ``plant_overrides`` (KEY=VALUE on top of ``overrides``) make the motor and rotor -- the
    machine -- differ from the model the detector and supervisor are given.
    ``extra_parameters``: more node parameters every node gets (``state_rate_hz``,
    ``clock_rate_hz``, ``coupling``).

    Refuses (ParameterError) to start on a domain and namespace where a twin already
    runs, unless ``join``: then it starts only the nodes that twin lacks, which rejoin it.
    """
    from ..physics.parameter_set import ParameterError
    from ..ros.session import RosSession

    if not (math.isfinite(real_time_factor) and real_time_factor >= 0):
        raise ParameterError(f"--real-time-factor must be a finite number >= 0, got {real_time_factor!r}")
    env = graph_environment(domain_id, localhost_only)
    dom = check_domain_id(env["ROS_DOMAIN_ID"])
    node_params = twin_node_parameters(real_time_factor, exchange_rate_hz, duration, voltage, supervised, join)
    node_params.update(extra_parameters or {})
    plant_set = list(overrides or []) + list(plant_overrides or [])
    with ParamsFile(scenario, overrides, node_params) as params, \
            (ParamsFile(scenario, plant_set, node_params) if plant_overrides else _NoFile()) as plant_params:
        with RosSession(domain_id=dom) as ros:
            present = running_twin(ros, namespace)
            wanted = [n.executable for n in itf.GRAPH_NODES + (itf.SUPERVISION_NODES if supervised else ())]
            if present and not join:
                raise ParameterError(
                    f"a twin is already running on ROS_DOMAIN_ID={dom}, namespace '/{namespace.strip('/')}' "
                    f"({', '.join(present)}): pick another --domain-id (0-232) or --namespace, or --join to "
                    f"start only the nodes it lacks")
            names = [n for n in wanted if n not in present]
            print(f"sommer_twin up: scenario {scenario}, ROS_DOMAIN_ID={dom}, discovery "
                  f"{'LOCALHOST' if localhost_only else env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'default')}, "
                  f"namespace '/{namespace.strip('/')}', real-time factor {real_time_factor:g}, "
                  f"exchange {exchange_rate_hz:g} Hz"
                  f"{', supervised (capture_detector_node, supervisor_node)' if supervised else ''}"
                  f"{', plant ' + ' '.join(plant_overrides) if plant_overrides else ''}"
                  f"{', joining ' + ', '.join(present) if present else ''}; Ctrl-C to stop", file=out, flush=True)
            procs = TwinProcesses(params, env, namespace, nodes=names,
                                  plant_params_file=plant_params if plant_overrides else None)
            respawner = Respawner(respawn_policy or RespawnPolicy()) if respawn else None
            try:
                procs.start()
                for name in procs.procs:
                    if respawner is not None:
                        respawner.started(name, time.monotonic())
                print("sommer_twin up: " + (", ".join(f"{n} pid {p.pid}" for n, p in procs.procs.items())
                                            or "nothing to start"), file=out, flush=True)
                mon = StatusMonitor(ros.context, namespace, supervised)
                ros.add(mon.node)
                code, why = watch_children(ros, procs, mon, respawner, duration, status, out)
            finally:
                procs.stop()
    print(f"sommer_twin up: stopped ({why}); all node processes ended", file=out, flush=True)
    return code


def watch_children(ros, procs, mon, respawner, duration: float, status: bool, out) -> tuple[int, str]:
    """The launcher's loop: the status line, restarts of crashed children (``respawner``;
    None: a crash stops everything), the end of ``duration`` (s of the twin's time, 0 =
    none) or a stop request.  Returns (exit code, why it stopped)."""
    code, why = 0, None
    last = 0.0
    reached_at = None
    while not ros.stopped:
        ros.spin_once(0.05)
        dead = {n: c for n, c in procs.exited().items() if respawner is None or
                respawner.nodes.get(n) is None or respawner.nodes[n].due is None}
        if dead and respawner is not None:
            now = time.monotonic()
            for n, c in sorted(dead.items()):
                again, said = respawner.exited(n, c, now)
                if again:
                    print(f"\rsommer_twin up: {said}", file=out, flush=True)
                    mon.report(1, said, n)
            dead = {n: c for n, c in dead.items() if respawner.nodes[n].due is None}
        if dead:
            bad = {n: c for n, c in dead.items() if c != 0}
            if bad:
                why = "child exit " + ", ".join(f"{n}={c}" for n, c in bad.items())
                code = 1
            else:
                why = "finished"
            break
        for n in (respawner.due(time.monotonic()) if respawner is not None else ()):
            p = procs.restart(n)
            mon.restarts[n] = respawner.restarted(n, time.monotonic())
            said = f"restarted {n}, pid {p.pid} (restart {mon.restarts[n]} of at most " \
                   f"{respawner.policy.max_restarts}): it rejoins the running twin"
            print(f"\rsommer_twin up: {said}", file=out, flush=True)
            mon.report(1, said, n)
        if duration > 0 and mon.values["t"] >= duration - 1e-9:
            # the end of the run, once /clock has caught up with it (it follows the
            # rotor, one message per instant: a recorder takes every one)
            reached_at = reached_at or time.monotonic()
            if mon.clock >= duration - 1e-9 or mon.no_clock or time.monotonic() - reached_at > CLOCK_CATCH_UP:
                why = "duration reached"
                break
        now = time.monotonic()
        if status and now - last > 0.2:
            last = now
            print("\r" + mon.line(), end="", file=out, flush=True)
    why = why or ros.stop_reason
    if status:
        print("\r" + mon.line(), file=out, flush=True)
    return code, why


class _NoFile:
    """No second parameter file (the plant is the model)."""

    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def check_domain_id(value) -> int:
    """A ROS_DOMAIN_ID Fast DDS accepts (0-232, else its ports overflow), or a ParameterError."""
    from ..physics.parameter_set import ParameterError

    try:
        v = int(str(value).strip())
    except ValueError:
        raise ParameterError(f"ROS_DOMAIN_ID must be an integer in 0-232, got {value!r}") from None
    if not 0 <= v <= 232:
        raise ParameterError(f"ROS_DOMAIN_ID must be in 0-232 (Fast DDS port range), got {v}")
    return v
