"""One way to run rclpy here: a private context, an EventsExecutor, signals as a stop request.

Every executable (``node_main``) and every tool (``up``, ``voltage``, ``record``, the demo,
the in-process runners) goes through :class:`RosSession`:

* ``rclpy.init`` on a context of its own (optionally with ``--ros-args`` and a domain id),
  with rclpy's signal handlers off;
* SIGINT/SIGTERM (when ``handle_signals``) only complete :attr:`RosSession.stop`, a
  future the spin loops wait on, so no exception is thrown into a running callback and a
  node finishes its present exchange before it exits;
* the ``EventsExecutor`` (several times faster than ``SingleThreadedExecutor``).  Its
  ``spin()`` busy-waits and ignores shutdown in these wheels, so the loops
  spin on futures with a timeout instead;
* on exit: executor shutdown, every added node destroyed, the context shut down, the
  previous signal handlers restored.
"""
from __future__ import annotations

import signal
import sys
import time

__all__ = ["RosSession", "node_main", "lower_priority", "SHUTDOWN_LIMIT"]


class RosSession:
    """Context manager: ``with RosSession(domain_id=37) as ros: ros.add(node); ros.spin_until(...)``."""

    def __init__(self, domain_id: int | None = None, args=None, handle_signals: bool = True, private: bool = False,
                 deadline: float | None = None):
        self.domain_id = domain_id
        self.args = args
        self.handle_signals = handle_signals
        #: a private graph: the context's DDS participant ignores every other process
        #: (``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF`` for this context alone), so a batch run in one
        #: process (``sommer-twin supervise``, ``bags make``) neither sees nor disturbs any other
        #: graph on the host, whatever its domain, and any number can run at once
        self.private = bool(private)
        #: ``time.monotonic()`` by which the process must have exited (a short-lived tool's
        #: ``--timeout``): a teardown still running then -- Fast DDS can busy-wait for minutes
        #: deleting a participant -- ends the process with the tool's result (None: no limit)
        self.deadline = deadline
        self.context = None
        self.executor = None
        self.stop = None
        self.nodes: list = []
        self._previous: dict = {}
        #: a stop signal raises KeyboardInterrupt at once (set while a node is being built:
        #: a node that compiles or plans for seconds must still end within launch's window)
        self.interrupt_now = False
        #: s after a stop signal at which the process exits with :attr:`exit_code` however far
        #: its teardown has got (None: never; ``node_main`` sets it)
        self.exit_within = None
        self.exit_code = 0
        self.name = "sommer_twin"
        #: the process ends with this session: a SIGINT after it is ignored, not fatal
        self.ignore_after = False

    # -- lifetime ------------------------------------------------------------------------------
    def __enter__(self) -> "RosSession":
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.signals import SignalHandlerOptions
        from rclpy.task import Future

        self.context = rclpy.Context()
        with _discovery_range("OFF" if self.private else None):  # rcl reads it once, at init
            rclpy.init(args=self.args, context=self.context, domain_id=self.domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)
        self.stop = Future()
        if self.handle_signals:
            def request_stop(signum, frame):
                if not self.stop.done():
                    self.stop.set_result(signal.Signals(signum).name)
                    if self.exit_within is not None:  # from the signal on, whatever the teardown does
                        _exit_after(self.exit_within, lambda: self.exit_code, self.name)
                if self.interrupt_now:  # still building a node (compiling, planning): abandon it now
                    raise KeyboardInterrupt(signal.Signals(signum).name)

            self._previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        self.executor = EventsExecutor(context=self.context)
        return self

    def __exit__(self, *exc) -> bool:
        import rclpy

        if self.deadline is not None:
            code, message = _outcome(exc[1])
            _exit_after(max(0.5, self.deadline - time.monotonic()), lambda: code, "sommer_twin", message)
        try:
            if self.executor is not None:
                self.executor.shutdown(timeout_sec=1.0)
        finally:
            for node in reversed(self.nodes):
                try:
                    node.destroy_node()
                except Exception:  # pragma: no cover - best effort at teardown
                    pass
            self.nodes = []
            if self.context is not None and self.context.ok():
                rclpy.shutdown(context=self.context)
            for s, h in self._previous.items():
                # a process that ends with its session (node_main) ignores a repeated SIGINT from
                # here on: ``ros2 launch`` forwards the terminal's Ctrl-C a moment after the
                # terminal sent it to the whole group, and Python's own handler -- reset to
                # SIG_DFL as the interpreter finalizes -- would turn it into "process has died
                # [exit code -2]" (SIGTERM keeps its handler: launch's escalation still ends it)
                signal.signal(s, signal.SIG_IGN if self.ignore_after and s == signal.SIGINT else h)
            self._previous = {}
        return False

    # -- nodes ---------------------------------------------------------------------------------
    def add(self, node):
        """Spin ``node`` in this session (and destroy it at exit); returns it."""
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def remove(self, node) -> None:
        """Stop spinning and destroy ``node`` now (e.g. to report what it wrote)."""
        self.executor.remove_node(node)
        if node in self.nodes:
            self.nodes.remove(node)
        node.destroy_node()

    # -- spinning ------------------------------------------------------------------------------
    @property
    def ok(self) -> bool:
        return self.context is not None and self.context.ok()

    @property
    def stopped(self) -> bool:
        """A signal asked to stop (``stop_reason`` names it)."""
        return self.stop is not None and self.stop.done()

    @property
    def stop_reason(self) -> str | None:
        return self.stop.result() if self.stopped else None

    def spin_once(self, timeout: float = 0.05) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            self.executor.spin_once(timeout_sec=timeout)
        except ExternalShutdownException:  # pragma: no cover - context shut down meanwhile
            pass

    def spin_until(self, condition, timeout: float | None = None, poll: float = 0.05) -> bool:
        """Spin until ``condition()`` holds, a stop is requested or ``timeout`` s pass;
        returns ``condition()``."""
        end = None if timeout is None else time.monotonic() + timeout
        while not condition():
            if self.stopped or not self.ok or (end is not None and time.monotonic() >= end):
                return bool(condition())
            self.spin_once(poll if end is None else max(0.0, min(poll, end - time.monotonic())))
        return True

    def spin_until_future(self, future, timeout: float | None = None) -> None:
        """Spin until ``future`` is done, a stop is requested or ``timeout`` s pass."""
        from rclpy.executors import ExternalShutdownException

        end = None if timeout is None else time.monotonic() + timeout
        while not future.done() and not self.stopped and self.ok:
            left = 1.0 if end is None else end - time.monotonic()
            if left <= 0:
                return
            try:  # short waits: a future completed by a signal handler does not wake the executor
                self.executor.spin_until_future_complete(future, timeout_sec=min(0.25, left))
            except ExternalShutdownException:  # pragma: no cover
                return

    def spin_until_stopped(self) -> None:
        """Spin until a signal asks to stop (waking at least once a second)."""
        self.spin_until_future(self.stop)


class _discovery_range:
    """``with _discovery_range("OFF"):`` -- ``ROS_AUTOMATIC_DISCOVERY_RANGE`` set while a
    context initialises (rcl reads it then, for that context only), restored after."""

    KEY = "ROS_AUTOMATIC_DISCOVERY_RANGE"

    def __init__(self, value: str | None):
        self.value = value
        self.before = None

    def __enter__(self):
        import os

        if self.value is not None:
            self.before = os.environ.get(self.KEY)
            os.environ[self.KEY] = self.value
        return self

    def __exit__(self, *exc):
        import os

        if self.value is not None:
            if self.before is None:
                os.environ.pop(self.KEY, None)
            else:
                os.environ[self.KEY] = self.before
        return False


def _params_loader():
    """yaml's SafeLoader that also reads ``!!python/tuple`` as a list: launch_ros writes list
    parameters given as a dict that way, and rcl's own parser takes them as sequences."""
    import yaml

    class ParamsLoader(yaml.SafeLoader):
        pass

    ParamsLoader.add_constructor("tag:yaml.org,2002:python/tuple",
                                 lambda loader, node: loader.construct_sequence(node))
    return ParamsLoader


def _check_arguments(args) -> None:
    """What rclpy would take silently or with a traceback, as one ParameterError: a
    ``--params-file`` that is missing, not YAML or not a mapping, and a ROS_DOMAIN_ID
    outside Fast DDS's 0-232."""
    import os

    import yaml

    from ..physics.parameter_set import ParameterError

    _ParamsLoader = _params_loader()
    dom = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if dom:
        try:
            ok = 0 <= int(dom) <= 232
        except ValueError:
            ok = False
        if not ok:
            raise ParameterError(f"ROS_DOMAIN_ID must be an integer in 0-232 (Fast DDS port range), got {dom!r}")
    args = list(args or [])
    for i, a in enumerate(args):
        if a == "--params-file":
            if i + 1 >= len(args):
                raise ParameterError("--params-file needs a file name")
            path = args[i + 1]
            try:
                doc = yaml.load(open(path).read(), Loader=_ParamsLoader)
            except OSError as exc:
                raise ParameterError(f"--params-file {path}: {exc.strerror or exc}") from None
            except yaml.YAMLError as exc:
                raise ParameterError(f"--params-file {path}: not valid YAML ({str(exc).splitlines()[0]})") from None
            if not isinstance(doc, dict) or not all(isinstance(v, dict) and "ros__parameters" in v
                                                    for v in doc.values()):
                raise ParameterError(f"--params-file {path}: expected a mapping of node names to "
                                     "'ros__parameters:' sections (e.g. '/**: ros__parameters: ...')")


def node_main(node_class, args=None, errors=None, after=None) -> int:
    """``main()`` of every executable: build the node, spin until Ctrl-C/SIGTERM, clean up.

    ``--help`` (before any ``--ros-args``) prints the executable's topics, parameters and
    an example (:func:`~sommer_twin.interface.parameters.help_text`) and returns 0.

    Bad input -- a parameter file that is missing or not a mapping, a parameter of the
    wrong type or out of range, an out-of-range ROS_DOMAIN_ID -- prints one ``error: ...``
    line and returns 2 (``errors``: more exception types to treat so).  A node with a
    ``drain(session)`` method runs it between the stop request and the shutdown (the
    recorder takes what DDS already delivered); a node whose ``finished`` turns true ends
    the spin itself; ``after(node)`` runs once the node is destroyed and may return the
    exit code.  Otherwise returns the node's ``exit_code`` (0 unless its simulation
    stopped on an error).
    """
    from rclpy._rclpy_pybind11 import RCLError

    from ..physics.parameter_set import ParameterError

    errors = (ParameterError, ValueError, TypeError) + tuple(errors or ())
    argv = args if args is not None else sys.argv
    plain = list(argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:])
    if "--help" in plain or "-h" in plain:
        from ..interface.parameters import help_text

        print(help_text(node_class.EXECUTABLE))
        return 0
    try:
        _check_arguments(argv)
        session = RosSession(args=argv)
        session.ignore_after = True
        session.__enter__()
    except (ParameterError, RCLError) as exc:
        print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    with _Closing(session) as ros:
        ros.interrupt_now = True
        ros.name = node_class.EXECUTABLE
        try:
            node = node_class(context=ros.context)
        except KeyboardInterrupt:  # Ctrl-C / SIGTERM while it was still being built
            return 0
        except errors as exc:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            print(f"error: {text}", file=sys.stderr)
            return 2
        finally:
            ros.interrupt_now = False
        if ros.stopped:  # a stop that came as the node was finished
            node.destroy_node()
            return 0
        if not hasattr(node, "drain"):  # a recorder finishes its bag instead (it drains)
            ros.exit_within = SHUTDOWN_LIMIT
        ros.add(node)
        if hasattr(node, "on_exit_request"):  # a node that decides it cannot run ends the spin
            node.on_exit_request = lambda reason: ros.stop.done() or ros.stop.set_result(reason)
        lower_priority(getattr(node, "process_niceness", 0))
        if hasattr(node, "finished"):
            ros.spin_until(lambda: node.finished, poll=0.2)
        else:
            ros.spin_until_stopped()
        drain = getattr(node, "drain", None)
        if drain is not None and ros.ok:
            drain(ros)
        code = ros.exit_code = getattr(node, "exit_code", 0)
        ros.remove(node)
        if after is not None:
            result = after(node)
            if result is not None:
                code = result
    return code


#: s a node may take to shut down after a stop request before it exits regardless: ``ros2
#: launch`` escalates to SIGTERM 5 s after its SIGINT (a recorder, which must finish its bag,
#: is exempt: it drains instead)
SHUTDOWN_LIMIT = 4.0


def _outcome(exc) -> tuple[int, str]:
    """(exit status, the line to print) of a tool leaving its session with ``exc`` (None: done)."""
    from ..physics.parameter_set import ParameterError

    if exc is None:
        return 0, ""
    if isinstance(exc, ParameterError):
        return 2, f"error: {exc}"
    if isinstance(exc, KeyboardInterrupt):
        return 130, ""
    return 1, f"error: {type(exc).__name__}: {exc}"


def _exit_after(seconds: float, code, name: str, message: str = "") -> None:
    """Exit the process with ``code()`` if it is still shutting down ``seconds`` s from now
    (a daemon thread: a teardown that finishes in time ends the process first); ``message``
    is printed first (what the caller would have printed)."""
    import os
    import threading

    def hard_exit():
        if message:
            print(message, file=sys.stderr, flush=True)
        print(f"{name}: shutdown took longer than {seconds:g} s (a callback or the middleware's teardown): "
              "exiting now", file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(int(code()))

    timer = threading.Timer(seconds, hard_exit)
    timer.daemon = True
    timer.start()


def lower_priority(niceness: int) -> None:
    """Raise this process's niceness to ``niceness`` (never lower it), on every thread: Linux
    keeps a niceness per thread, and rclpy's DDS threads exist by the time a node does."""
    import os

    if niceness <= 0 or not hasattr(os, "setpriority"):
        return
    try:
        threads = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        threads = [0]
    for tid in threads:
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) < niceness:
                os.setpriority(os.PRIO_PROCESS, tid, niceness)
        except OSError:  # a thread that has ended meanwhile
            pass


class _Closing:
    """``with`` for an already entered session."""

    def __init__(self, session):
        self.session = session

    def __enter__(self):
        return self.session

    def __exit__(self, *exc):
        return self.session.__exit__(*exc)
