"""What every rlg node shares: the main() skeleton and validated parameter declarations.

Nodes declare their parameters through :func:`declare_parameters` with a :class:`Param` each
(default, unit in the name, description, range or choices, optional extra check). A value out
of range stops start-up with the parameter name and the allowed range; at run time
(`ros2 param set`) a bad value is refused with the same reason and the old value stays.
"""

from __future__ import annotations

import gc
import math
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.context import Context
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    ShutdownException,
    SingleThreadedExecutor,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from rlg_sim.config import EXECUTORS


class ThrottledLog:
    """Warnings at most once per `period_s` (wall clock) for each key, cheap when dropped.

    rclpy's own ``throttle_duration_sec`` looks up the calling source line on every call,
    also when it drops the message: about 0.3 ms here, which a 500 Hz callback cannot afford.
    Here a dropped warning costs a dict lookup; the next one that passes says how many were
    dropped since.
    """

    def __init__(self, logger: Any, period_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._logger = logger
        self.period_s = period_s
        self._clock = clock
        self._next: dict[str, float] = {}
        self._dropped: dict[str, int] = {}

    def warning(self, key: str, message: str) -> bool:
        """Log `message` unless `key` was logged less than period_s ago; True if logged."""
        now = self._clock()
        if now < self._next.get(key, -math.inf):
            self._dropped[key] = self._dropped.get(key, 0) + 1
            return False
        self._next[key] = now + self.period_s
        dropped = self._dropped.pop(key, 0)
        self._logger.warning(message if not dropped else
                             f"{message} ({dropped} more since the last such warning)")
        return True


class StartupError(RuntimeError):
    """A node cannot start (bad parameter, missing hardware); the message says why."""


@dataclass(frozen=True)
class Param:
    """One node parameter: name, default (its type is the parameter's type) and constraints.

    lo/hi bound numbers (inclusive); choices bound strings; check(value) returns an error
    message or None for anything the range cannot express. dynamic=False makes it read-only.
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()
    check: Callable[[Any], str | None] | None = None
    dynamic: bool = True

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.lo is not None or self.hi is not None:
            lo = "-inf" if self.lo is None else f"{self.lo:g}"
            hi = "inf" if self.hi is None else f"{self.hi:g}"
            return f"a finite value in [{lo}, {hi}]"
        return f"a {type(self.default).__name__}"

    def error(self, value: Any) -> str | None:
        """Why `value` is not acceptable, or None."""
        values = value if isinstance(value, list | tuple) else [value]
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                return f"{self.name} = {value!r}: expected {self.allowed()}"
            numeric = isinstance(v, int | float) and not isinstance(v, bool)
            below = numeric and self.lo is not None and v < self.lo
            above = numeric and self.hi is not None and v > self.hi
            if below or above:
                return f"{self.name} = {value!r}: out of range, expected {self.allowed()}"
            if self.choices and v not in self.choices:
                return f"{self.name} = {value!r}: expected {self.allowed()}"
        if self.check is not None:
            why = self.check(value)
            if why:
                return f"{self.name} = {value!r}: {why}"
        return None

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(
            name=self.name,
            description=self.description,
            read_only=not self.dynamic,
            additional_constraints=self.allowed(),
        )
        scalar = self.default
        if isinstance(scalar, bool):
            return d
        if isinstance(scalar, float) and (self.lo is not None and self.hi is not None):
            d.floating_point_range = [
                FloatingPointRange(from_value=float(self.lo), to_value=float(self.hi), step=0.0)
            ]
        elif isinstance(scalar, int) and (self.lo is not None and self.hi is not None):
            d.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi), step=1)]
        return d


def declare_parameters(
    node: Node,
    params: Sequence[Param],
    on_change: Callable[[dict[str, Any]], str | None] | None = None,
) -> dict[str, Any]:
    """Declare and validate `params` on `node`; return {name: value}.

    Raises StartupError naming the parameter and its allowed range when a start-up value
    (default, --params-file or -p override) is invalid. Later changes are validated the same
    way; `on_change({name: value})` runs after validation and may refuse with a reason.
    """
    by_name = {p.name: p for p in params}
    values: dict[str, Any] = {}
    for p in params:
        try:
            node.declare_parameter(p.name, p.default, p.descriptor())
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

    node.add_on_set_parameters_callback(_on_set)
    return values


#: Every node's `executor` parameter (declared by run_node).
EXECUTOR = Param(
    "executor", "events", "callback dispatch: events (rclpy's EventsExecutor: no wait set "
    "rebuilt per wake-up; at 500 Hz about half the CPU and a third of the loop latency) or "
    "single (rclpy's SingleThreadedExecutor)", choices=EXECUTORS, dynamic=False)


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


def run_node(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """init, build the node, spin; on Ctrl-C / SIGTERM destroy the node and shut down.

    A node whose construction raises StartupError logs the reason and exits with status 2.
    Nodes that own hardware close it in their destroy_node(). The node's `executor`
    parameter picks the executor; a callback that raises does not stop it (spin_guarded).
    """
    rclpy.init(args=args)
    node: Node | None = None
    executor: Executor | None = None
    status = 0
    try:
        node = make_node()
        kind = declare_parameters(node, [EXECUTOR])[EXECUTOR.name]
        executor = make_executor(kind, node.context)
        executor.add_node(node)
        # Also warms rclpy's logging path: its first call scans every loaded module (tens of
        # ms), which would otherwise land in the first callback that logs, at touchdown.
        node.get_logger().info(f"ready ({kind} executor)")
        # Everything built so far lives as long as the node: keep it out of the collector's
        # scans, which otherwise stall a 500 Hz loop for milliseconds now and then.
        gc.freeze()
        spin_guarded(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        rclpy.logging.get_logger("rlg").fatal(f"cannot start: {exc}")
        status = 2
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status
