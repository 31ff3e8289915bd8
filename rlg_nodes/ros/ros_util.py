"""What every rlg node shares: the main() skeleton and validated parameter declarations.

Nodes declare their parameters through :func:`declare_parameters` from the parameter table
(rlg_nodes.ros.node_params.node_params: default, unit, description, range or choices, read-only
unless dynamic). A value out of range stops start-up with the parameter name and the allowed
range; at run time (`ros2 param set`) a bad value is refused with the same reason and the old
value stays; a read-only one is refused by ROS, a name the node does not declare is refused
naming it (and the closest declared name). An integer is taken for a float parameter, on the
command line, in a file and at run time.
"""

from __future__ import annotations

import difflib
import faulthandler
import gc
import math
import os
import signal
import sys
import tempfile
import time
import traceback
import weakref
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.context import Context
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    ShutdownException,
    SingleThreadedExecutor,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from rlg_nodes.ros.node_params import EXECUTOR, all_params
from rlg_nodes.ros.ros_args import logger_name, params_file_errors, rcl_init_error
from rlg_nodes.ros.stop_signals import StopRequest
from rlg_sim.params.param_table import ParamDef


class ThrottledLog:
    """Warnings at most once per `period_s` (wall clock) for each key and reason, cheap when
    dropped.

    rclpy's own ``throttle_duration_sec`` looks up the calling source line on every call,
    also when it drops the message: about 0.3 ms here, which a 500 Hz callback cannot afford.
    Here a dropped warning costs a dict lookup; the next one that passes for the same key and
    reason says how many were dropped since, and for which reason. Reasons must come from a
    small fixed set (a refusal's kind, not its text): each one is throttled on its own, so a
    stream of one kind of bad input neither hides another kind nor lends it its count.
    """

    def __init__(self, logger: Any, period_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._logger = logger
        self.period_s = period_s
        self._clock = clock
        self._next: dict[tuple[str, str | None], float] = {}
        self._dropped: dict[tuple[str, str | None], int] = {}

    def warning(self, key: str, message: str, reason: str | None = None) -> bool:
        """Log `message` unless (`key`, `reason`) was logged less than period_s ago; True if
        logged. reason: why, as a short fixed name (e.g. "stamp_order"); None: one per key."""
        slot = (key, reason)
        now = self._clock()
        if now < self._next.get(slot, -math.inf):
            self._dropped[slot] = self._dropped.get(slot, 0) + 1
            return False
        self._next[slot] = now + self.period_s
        dropped = self._dropped.pop(slot, 0)
        self._logger.warning(_with_dropped(message, dropped, reason))
        return True


def _with_dropped(message: str, dropped: int, reason: str | None) -> str:
    """`message` with the count of warnings of the same reason dropped before it."""
    if not dropped:
        return message
    which = "" if reason is None else f" for reason {reason}"
    return f"{message} ({dropped} more{which} since the last such warning)"


class StartupError(RuntimeError):
    """A node cannot start (bad parameter, missing hardware); the message says why."""


class UndeclaredParameterError(ParameterNotDeclaredException):
    """A set of a parameter the node does not declare, with a message that names it.

    rclpy 7.1.6 says "Invalid access to undeclared parameter(s): []": its check tests a
    generator with any(), which consumes the first undeclared name, then lists the rest.
    A subclass of rclpy's exception, so its SetParameters services still turn it into a
    refusal with this message as the reason, and local callers still catch what they did."""

    def __init__(self, name: str, node_name: str, declared: Sequence[str]) -> None:
        Exception.__init__(self, f"parameter {name!r} is not declared by {node_name}"
                           + did_you_mean(name, declared))
        self.parameters = [name]


def did_you_mean(key: str, names: Sequence[str]) -> str:
    """'; did you mean 'x'?' for the name in `names` closest to `key` (a typo), or ''."""
    close = difflib.get_close_matches(key, list(names), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def as_declared_type(param: Parameter, declared: int) -> Parameter:
    """`param` with integers widened to floats where the parameter is declared a double or a
    double array (rcl_interfaces ParameterType `declared`), otherwise `param` itself.

    `-p real_time_factor:=2`, `key: 2` in a file and `ros2 param set ... 2` all give an
    INTEGER, which rclpy refuses for a DOUBLE parameter. Any other mismatch (a bool or a
    string for a float) is left to rclpy's type check, which refuses it."""
    if param.type_ == Parameter.Type.INTEGER and declared == ParameterType.PARAMETER_DOUBLE:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    if (param.type_ == Parameter.Type.INTEGER_ARRAY
            and declared == ParameterType.PARAMETER_DOUBLE_ARRAY):
        return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in param.value])
    return param


#: Nodes that have rlg's pre-set callback (rclpy concatenates what each pre-set callback
#: returns, so a second one would hand every parameter over twice).
_PRE_SET_NODES: weakref.WeakSet[Node] = weakref.WeakSet()


def _add_pre_set_callback(node: Node) -> None:
    """Before rclpy's own checks on a set (local or through the SetParameters services):
    refuse an undeclared name with a message naming it, widen integers for floats."""
    if node in _PRE_SET_NODES:
        return
    _PRE_SET_NODES.add(node)

    def _pre_set(changes: list[Parameter]) -> list[Parameter]:
        out = []
        for change in changes:
            if not node.has_parameter(change.name):
                raise UndeclaredParameterError(change.name, node.get_name(),
                                               node.get_parameters_by_prefix("").keys())
            out.append(as_declared_type(change, node.describe_parameter(change.name).type))
        return out

    node.add_pre_set_parameters_callback(_pre_set)


def descriptor(p: ParamDef) -> ParameterDescriptor:
    """The ROS descriptor of a table entry: description with unit, read-only unless dynamic,
    the allowed values in words, and the numeric range of a scalar with both ends finite
    (ROS ranges are closed: an open end is refused by the entry's own check on set)."""
    d = ParameterDescriptor(
        name=p.name,
        description=p.description,
        read_only=not p.dynamic,
        additional_constraints=p.allowed(),
    )
    if p.kind not in ("float", "int") or p.choices or not (
            math.isfinite(p.lo) and math.isfinite(p.hi)):
        return d
    if p.kind == "float":
        d.floating_point_range = [
            FloatingPointRange(from_value=float(p.lo), to_value=float(p.hi), step=0.0)]
    else:
        d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=1)]
    return d


def declare_parameters(
    node: Node,
    params: Sequence[ParamDef],
    on_change: Callable[[dict[str, Any]], str | None] | None = None,
) -> dict[str, Any]:
    """Declare and validate `params` on `node`; return {name: value}.

    Raises StartupError naming the parameter and its allowed range when a start-up value
    (default, --params-file or -p override) is invalid. Later changes are validated the same
    way; `on_change({name: value})` runs after validation and may refuse with a reason.
    An integer is taken for a float parameter (converted), at start-up and when set; a set of
    a name the node does not declare is refused naming it (UndeclaredParameterError).
    Not `dynamic_typing`: that would accept any type on set and keep the integer.
    """
    by_name = {p.name: p for p in params}
    values: dict[str, Any] = {}
    # rclpy keeps what the files and -p gave the node here (no public API)
    overrides = getattr(node, "_parameter_overrides", {})
    for p in params:
        given = overrides.get(p.name)
        try:
            widened = given if given is None else as_declared_type(
                given, Parameter.Type.from_parameter_value(p.default).value)
            if widened is not given:  # an integer for a float, which rclpy would refuse
                node.declare_parameter(p.name, widened.value, descriptor(p),
                                       ignore_override=True)
            else:  # rclpy applies the override and checks its type against the default's
                node.declare_parameter(p.name, p.default, descriptor(p))
        except Exception as exc:  # rclpy raises several types for a bad override
            raise StartupError(f"parameter {exc}; expected {p.allowed()}") from exc
        value = node.get_parameter(p.name).value
        why = p.error(value)
        if why:
            raise StartupError(f"parameter {why}")
        values[p.name] = value

    def _on_set(changes: list[Parameter]) -> SetParametersResult:
        update: dict[str, Any] = {}
        for change in changes:
            spec = by_name.get(change.name)
            if spec is None:
                continue
            why = spec.error(change.value)
            if why:
                return SetParametersResult(successful=False, reason=why)
            update[change.name] = change.value
        if update and on_change is not None:
            why = on_change(update)
            if why:
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    _add_pre_set_callback(node)
    node.add_on_set_parameters_callback(_on_set)
    return values




def make_executor(kind: str, context: Context | None = None) -> Executor:
    """The executor named by the `executor` parameter ("events" or "single")."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        # It enables faulthandler on sys.stderr, which fails where stderr is captured into a
        # Python object (pytest's capsys): hand it the process's real stderr then.
        try:
            sys.stderr.fileno()
        except (AttributeError, OSError, ValueError):
            captured, sys.stderr = sys.stderr, sys.__stderr__
            try:
                return EventsExecutor(context=context)
            finally:
                sys.stderr = captured
        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor {kind!r}: expected {EXECUTOR.allowed()}")


def spin_guarded(node: Node, executor: Executor,
                 until: Callable[[], bool] | None = None) -> int:
    """Spin `executor` until shutdown (or until `until()` is true); return the callback errors.

    A callback that raises is logged with its traceback (at most every 5 s per place) and the
    node spins on: one bad message or fault must not take the gear's node down. An error
    while the context shuts down ends the spin quietly (a callback cut short by Ctrl-C).
    Spins with spin_once: rclpy 7.1.6's EventsExecutor.spin() does not run callbacks.
    """
    log = ThrottledLog(node.get_logger(), period_s=5.0)
    errors = 0
    while node.context.ok() and not (until is not None and until()):
        try:
            executor.spin_once(timeout_sec=0.1 if until is not None else 1.0)
        except (KeyboardInterrupt, ExternalShutdownException, ShutdownException):
            break
        except Exception as exc:
            if not node.context.ok():
                break
            errors += 1
            where = traceback.extract_tb(exc.__traceback__)[-1]
            log.warning(f"{type(exc).__name__} {where.filename}:{where.lineno}",
                        f"a callback raised {type(exc).__name__}: {exc}; the node runs on\n"
                        + "".join(traceback.format_exception(exc)).rstrip())
    return errors


def unknown_parameters(node: Node) -> str | None:
    """Why the parameters given to `node` (files, -p) hold a key nothing reads, or None.

    A key is known when this node declares it, when another node of the suite does (a file's
    `/**` section reaches every node), or when ROS itself reads it (qos_overrides.*). The
    message names the key and the closest one this node declares."""
    # rclpy keeps what the files and -p gave the node here, declared or not (no public API)
    given = sorted(getattr(node, "_parameter_overrides", {}))
    known = set(node._parameters) | {key for (_, key) in all_params()}
    for key in given:
        if key in known or key.startswith("qos_overrides."):
            continue
        return (f"unknown parameter {key!r}: {node.get_name()} does not declare it and no "
                f"node of the suite reads it{did_you_mean(key, list(node._parameters))}")
    return None


#: The signal on which a node writes all its threads' stacks to stderr (run_node).
DUMP_STACKS_SIGNAL = signal.SIGUSR1

#: The environment variable that gives a launched node its launcher's process id.
LAUNCHER_PID_ENV = "RLG_LAUNCHER_PID"


def exit_with_launcher(env: dict[str, str] | None = None) -> bool:
    """Ask the kernel for a SIGTERM when the launcher that started this process dies (Linux
    PR_SET_PDEATHSIG), if `rlg launch` started it (RLG_LAUNCHER_PID in the environment).
    StopRequest turns that SIGTERM into a clean stop. False when the launcher is already
    gone (this process was orphaned before it could ask)."""
    value = (os.environ if env is None else env).get(LAUNCHER_PID_ENV)
    if not value or not sys.platform.startswith("linux"):
        return True
    import ctypes

    pr_set_pdeathsig = 1
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)
    return os.getppid() == int(value)


def _init_holding_stderr(args: list[str] | None) -> None:
    """rclpy.init(args), with what rcl writes to fd 2 meanwhile held back: passed on when it
    succeeds, dropped when it raises (rcl logs its own line about the failure, and the caller
    says it all in one)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable fd 2: nothing to hold back
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        return
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except _rclpy.RCLError:
            held.truncate(0)  # rcl's own line about it: the caller says it all in one
            raise
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            held.seek(0)
            text = held.read()
            if text:  # anything else (warnings of a good start) is passed on
                os.write(2, text)


def run_node(make_node: Callable[[], Node], args: list[str] | None = None,
             name: str | None = None) -> int:
    """init, build the node, spin; on Ctrl-C / SIGTERM (StopRequest) destroy the node and
    shut down, after the callback in hand.

    A parameter file that is missing, unreadable or not valid YAML, or that rcl cannot parse,
    stops the node before it starts: one line naming the file and why, status 2. A node whose
    construction raises StartupError, or that was given a parameter no node of the suite
    reads (a typo), or whose `start_up()` (a lifecycle hardware node's configure and
    activate, rlg_nodes.ros.managed_node) raises StartupError, logs the reason and exits with
    status 2. Those lines are logged under the
    node's name (`name`, after any `__node`/`__ns` remap; default: the executable's name).
    Nodes that own hardware close it in their destroy_node(). The node's `executor`
    parameter picks the executor; a callback that raises does not stop it (spin_guarded).
    """
    argv = list(sys.argv if args is None else args)
    log = rclpy.logging.get_logger(logger_name(argv, name or Path(sys.argv[0]).stem))
    problems = params_file_errors(argv)
    if problems:  # rcl would end in a traceback about the first of them
        log.fatal(f"cannot start: {'; '.join(problems)}")
        return 2
    stop = StopRequest().install()
    # SIGUSR1 writes every thread's Python stack to stderr (the node's log under rlg
    # launch), also while the main thread is stuck in C: stop_nodes asks for it before it
    # SIGKILLs a node that did not stop, so the log says where it hung.
    faulthandler.register(DUMP_STACKS_SIGNAL, all_threads=True)
    if not exit_with_launcher():
        stop.requested = True  # the launcher is gone already: start nothing
    try:
        _init_holding_stderr(args)
    except _rclpy.RCLError as exc:  # what only rcl finds (a list of mixed types, a bad -p)
        stop.restore()
        log.fatal(f"cannot start: {rcl_init_error(str(exc))}")
        return 2
    node: Node | None = None
    executor: Executor | None = None
    status = 0
    try:
        node = make_node()
        kind = declare_parameters(node, [EXECUTOR])[EXECUTOR.name]
        why = unknown_parameters(node)
        if why:  # a typo in the file would otherwise be ignored silently
            raise StartupError(why)
        # A lifecycle hardware node (rlg_nodes.ros.managed_node) opens its device only now, once
        # its parameters have all been checked: to active with autostart, else unconfigured.
        start_up = getattr(node, "start_up", None)
        if start_up is not None:
            start_up()
        executor = make_executor(kind, node.context)
        executor.add_node(node)
        # Also warms rclpy's logging path: its first call scans every loaded module (tens of
        # ms), which would otherwise land in the first callback that logs, at touchdown.
        # `rlg launch` reads this line as "started" (commands.launch.READY_MARK).
        node.get_logger().info(f"ready ({kind} executor)")
        # Everything built so far lives as long as the node: keep it out of the collector's
        # scans, which otherwise stall a 500 Hz loop for milliseconds now and then.
        gc.freeze()
        if not stop.requested:  # (a signal during start-up: stop without spinning)
            spin_guarded(node, executor, until=lambda: stop.requested)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        (node.get_logger() if node is not None else log).fatal(f"cannot start: {exc}")
        status = 2
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    return status
