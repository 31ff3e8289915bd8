"""What the hardware nodes (imu_node, servo_bridge) share as ROS 2 lifecycle nodes.

States and what a hardware node does in each (lifecycle_msgs' primary states):
- unconfigured: parameters declared and checked; the device is closed.
- inactive (after configure): the device is open and checked; nothing is published and no
  command is taken.
- active (after activate): publishing; the servos take commands.
- finalized (after shutdown): the device closed, the gear left safe.

:class:`ManagedNode` adds to rclpy's LifecycleNode:
- transitions asked in a state that has no such transition are refused with a log line and
  the node runs on: rclpy 7.1.6 raises out of the executor for a ChangeState request with
  an id the current state does not offer (and ``trigger_activate()`` raises RCLError when
  unconfigured);
- a transition callback that raises is logged with its traceback (rclpy turns it into ERROR
  silently) and then handled as ERROR: ``on_error`` leaves the device safe and closed;
- :meth:`ManagedNode.start_up` walks the node to active when its ``autostart`` parameter is
  true (``ros2 run rlg servo_bridge`` stays one command), and raises StartupError with the
  reason when a step fails, so the node exits with status 2 as before.
"""

from __future__ import annotations

import functools
import time
import traceback
from collections.abc import Callable
from typing import Any

from lifecycle_msgs.msg import Transition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from rlg_nodes.ros.ros_util import StartupError

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR

#: The transitions a user or a manager asks for, by label (lifecycle_msgs/Transition ids;
#: "shutdown" is one of three ids, picked by the current state).
TRANSITIONS = {
    "configure": Transition.TRANSITION_CONFIGURE,
    "cleanup": Transition.TRANSITION_CLEANUP,
    "activate": Transition.TRANSITION_ACTIVATE,
    "deactivate": Transition.TRANSITION_DEACTIVATE,
}


def transition_callback(name: str) -> Callable[[Callable[..., TransitionCallbackReturn]],
                                               Callable[..., TransitionCallbackReturn]]:
    """Decorate a node's on_<name> callback: an exception is logged with its traceback and
    returned as ERROR (rclpy would return ERROR without a word), and the outcome is timed and
    kept for :meth:`ManagedNode.start_up` and the log."""

    def wrap(fn: Callable[..., TransitionCallbackReturn]
             ) -> Callable[..., TransitionCallbackReturn]:
        @functools.wraps(fn)
        def run(self: ManagedNode, state: LifecycleState) -> TransitionCallbackReturn:
            start = time.monotonic()
            if name != "error":  # on_error runs after a failure: keep its reason
                self.transition_error = ""
            try:
                result = fn(self, state)
            except Exception as exc:  # noqa: BLE001 - any failure of the device code
                self.transition_error = f"{name} raised {type(exc).__name__}: {exc}"
                self.get_logger().error(
                    self.transition_error + "\n" + "".join(traceback.format_exception(exc)))
                result = ERROR
            took_ms = 1e3 * (time.monotonic() - start)
            if result == SUCCESS:
                self.get_logger().info(f"{name}: done in {took_ms:.0f} ms")
            return result
        return run
    return wrap


class ManagedNode(LifecycleNode):
    """A LifecycleNode whose transitions are refused cleanly in the wrong state.

    Subclasses implement on_configure / on_activate / on_deactivate / on_cleanup /
    on_shutdown / on_error (decorated with :func:`transition_callback`), set
    ``transition_error`` to the reason and the fix when they return FAILURE, and call
    ``super().on_activate(state)`` / ``super().on_deactivate(state)`` so their lifecycle
    publishers follow. ``self.p["autostart"]`` is read by :meth:`start_up`.
    """

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        #: Why the last transition failed, with the fix ("" after a success).
        self.transition_error = ""
        self.p: dict[str, Any] = {}
        # The change_state service's callback (rclpy keeps it on the Service object; no
        # public API): refuse what the current state does not offer instead of raising.
        service = getattr(self, "_service_change_state", None)
        if service is not None:
            service.callback = self._guarded_change_state(service.callback)

    def failed(self, transition: str, why: str,
               undo: Callable[[], Any] | None = None) -> TransitionCallbackReturn:
        """End a transition as failed: keep and log the reason (with its fix), run `undo`
        (close what the transition had opened, torque off...), return FAILURE."""
        self.transition_error = why
        self.get_logger().error(f"{transition} failed: {why}")
        if undo is not None:
            undo()
        return FAILURE

    # -- state ---------------------------------------------------------------------------------

    @property
    def state_label(self) -> str:
        """The current state's label: unconfigured, inactive, active, finalized, or a
        transition state while a callback runs."""
        return self._state_machine.current_state[1]

    def _available(self) -> dict[int, str]:
        """{transition id: label} of the transitions the current state offers."""
        return {t[0]: t[1] for t in self._state_machine.available_transitions}

    def _refusal(self, transition_id: int | None, label: str) -> str | None:
        """Why a transition (by id, or by label when id is None) cannot run now, or None."""
        offered = self._available()
        if transition_id is None:
            if label in offered.values():
                return None
        elif transition_id in offered:
            return None
        asked = label or f"transition id {transition_id}"
        return (f"{asked} refused in state {self.state_label}: expected one of "
                + (", ".join(sorted(set(offered.values()))) or "none (finalized)"))

    def _guarded_change_state(self, original: Callable[[Any, Any], Any]
                              ) -> Callable[[Any, Any], Any]:
        def change_state(request: Any, response: Any) -> Any:
            label = request.transition.label
            why = self._refusal(None if label else request.transition.id, label)
            if why is not None:
                self.get_logger().warning(f"change_state: {why}")
                response.success = False
                return response
            return original(request, response)
        return change_state

    def transition(self, name: str) -> bool:
        """Run the transition `name` (configure, activate, deactivate, cleanup, shutdown)
        from here; True if it succeeded. A transition the current state does not offer is
        refused with a warning; the node stays where it is."""
        if name == "shutdown":
            why = self._refusal(None, "shutdown")
            trigger = self.trigger_shutdown
        elif name in TRANSITIONS:
            why = self._refusal(TRANSITIONS[name], name)
            trigger = getattr(self, f"trigger_{name}")
        else:
            raise ValueError(f"transition {name!r}: expected one of "
                             + ", ".join([*TRANSITIONS, "shutdown"]))
        if why is not None:
            self.get_logger().warning(why)
            return False
        try:
            return trigger() == SUCCESS
        except _rclpy.RCLError as exc:  # the state machine refused after all
            self.get_logger().warning(f"{name} refused in state {self.state_label}: {exc}")
            return False

    def start_up(self) -> None:
        """With ``autostart`` true: configure, then activate; StartupError with the reason
        when either fails (the device is left closed, or safe). Otherwise stay unconfigured
        for a lifecycle manager."""
        if not self.p.get("autostart", True):
            self.get_logger().info("autostart false: unconfigured, waiting for configure "
                                   "and activate (lifecycle services)")
            return
        for step in ("configure", "activate"):
            if not self.transition(step):
                raise StartupError(f"{step} failed: "
                                   f"{self.transition_error or 'see the log above'}")
