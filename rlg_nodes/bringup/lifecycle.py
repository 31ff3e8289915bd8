"""`rlg launch hardware`'s managed bring-up: the lifecycle hardware nodes stepped in order.

The hardware profile's managed nodes (rlg_nodes.ros.launch_profiles.MANAGED, imu_node then
servo_bridge) start with ``autostart:=false``, unconfigured. Through their lifecycle services
(``<node>/change_state``, ``<node>/get_state``; lifecycle_msgs) this configures and activates
each in turn, printing one line per transition on stdout (wall time, node, transition, result,
how long it took, the state it left the node in), and at the end (Ctrl-C, or after the
duration) deactivates and cleans them up in reverse order. A failed transition stops the
bring-up: the nodes already up are taken down the same way, so they are left safe (the
servos as their `deactivate_action` says, every device closed).
"""

from __future__ import annotations

import datetime
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rlg_nodes.ros.node_processes import exit_report, start_nodes, stop_nodes

#: Each transition's wait for its answer [s]: configure pings and sets every servo, and a
#: loaded machine can hold a process for seconds.
ANSWER_S = 60.0
#: The wait for a node's lifecycle services to appear [s] (start-up, imports, discovery).
SERVICES_S = 120.0


class BringUpError(RuntimeError):
    """A transition failed or got no answer; the message names the node, the transition and
    why (the node's own log line when it wrote one)."""


class InterruptedBringUpError(BringUpError):
    """Ctrl-C (or SIGTERM) came while waiting for a node: the bring-up stops there."""


class LifecycleClient:
    """Calls the lifecycle services of the managed nodes from a monitor node of this process.

    node: an rclpy node; executor: the executor spinning it (spun here while waiting);
    procs: {node name: its process} (a node that exits ends a wait at once);
    log_dir: where each node's log is (NAME.log), for the reason of a failed transition;
    interrupted: polled while waiting; True ends the wait with InterruptedBringUpError.
    """

    def __init__(self, node: Any, executor: Any, procs: dict[str, subprocess.Popen],
                 log_dir: Path, out: Any = None,
                 interrupted: Callable[[], bool] = lambda: False) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState

        self.node, self.executor, self.procs, self.log_dir = node, executor, procs, log_dir
        self.out = out if out is not None else sys.stdout
        self.interrupted = interrupted
        self._change = {n: node.create_client(ChangeState, f"{n}/change_state") for n in procs}
        self._get = {n: node.create_client(GetState, f"{n}/get_state") for n in procs}

    def _spin_until(self, done: Any, timeout_s: float, name: str) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if done():
                return True
            if self.procs[name].poll() is not None:
                return bool(done())
            if self.interrupted():
                raise InterruptedBringUpError(f"{name}: interrupted while waiting")
            self.executor.spin_once(timeout_sec=0.05)
        return bool(done())

    def wait_for_services(self, name: str, timeout_s: float = SERVICES_S) -> None:
        """Until `name`'s lifecycle services answer; BringUpError if it exits or they do not
        appear within timeout_s."""
        ready = self._spin_until(lambda: self._change[name].service_is_ready()
                                 and self._get[name].service_is_ready(), timeout_s, name)
        if not ready:
            code = self.procs[name].poll()
            raise BringUpError(f"{name}: " + (f"exited with {code} before its lifecycle "
                                              f"services came up: {self._last_error(name)}"
                                              if code is not None else
                                              f"no lifecycle services within {timeout_s:g} s"))

    def state(self, name: str) -> str:
        """The node's state label (unconfigured, inactive, active, ...), "unknown" if it
        does not answer."""
        from lifecycle_msgs.srv import GetState

        future = self._get[name].call_async(GetState.Request())
        if not self._spin_until(future.done, ANSWER_S, name) or future.result() is None:
            return "unknown"
        return future.result().current_state.label

    def change(self, name: str, transition: str) -> bool:
        """Ask `name` for `transition` (a lifecycle_msgs/Transition label), print the report
        line; True if it succeeded. BringUpError when there is no answer."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        started = time.monotonic()
        at = datetime.datetime.now().strftime("%H:%M:%S.%f")[:-3]
        future = self._change[name].call_async(
            ChangeState.Request(transition=Transition(label=transition)))
        answered = self._spin_until(future.done, ANSWER_S, name) and future.result() is not None
        took_ms = 1e3 * (time.monotonic() - started)
        if not answered:
            code = self.procs[name].poll()
            print(f"[{at}] {name} {transition}: no answer after {took_ms:.0f} ms", file=self.out,
                  flush=True)
            raise BringUpError(f"{name} {transition}: no answer" + (
                f" (exited with {code}: {self._last_error(name)})" if code is not None else
                f" within {ANSWER_S:g} s"))
        ok = bool(future.result().success)
        state = self.state(name)
        why = "" if ok else f": {self._last_error(name, transition)}"
        print(f"[{at}] {name} {transition}: {'ok' if ok else 'FAILED'} in {took_ms:.0f} ms, "
              f"now {state}{why}", file=self.out, flush=True)
        return ok

    def _last_error(self, name: str, transition: str | None = None) -> str:
        """The node's newest log line that says why `transition` failed (any [ERROR] or
        [FATAL] line when None), "" when there is none."""
        try:
            lines = (self.log_dir / f"{name}.log").read_text(errors="replace").splitlines()
        except OSError:
            return ""
        marks = (f"{transition} failed", f"{transition} refused") if transition else (
            "[ERROR]", "[FATAL]")
        hits = [line.strip() for line in lines if any(m in line for m in marks)]
        return hits[-1] if hits else ""


def bring_up(client: LifecycleClient, names: tuple[str, ...], touched: list[str]) -> None:
    """Configure then activate each node of `names` in order, adding each to `touched` as
    it is asked its first transition. Raises BringUpError at the first transition that
    fails; the caller takes the touched ones down (take_down)."""
    for name in names:
        client.wait_for_services(name)
        touched.append(name)
        for transition in ("configure", "activate"):
            if not client.change(name, transition):
                raise BringUpError(f"{name} {transition} failed: "
                                   f"{client._last_error(name, transition) or 'see its log'}")


def take_down(client: LifecycleClient, touched: list[str]) -> bool:
    """Deactivate and clean up the nodes in reverse order, each from the state it is in;
    True if every transition succeeded. A node that has exited is skipped."""
    ok = True
    for name in reversed(touched):
        if client.procs[name].poll() is not None:
            continue
        try:
            state = client.state(name)
            if state == "active":
                ok &= client.change(name, "deactivate")
                state = client.state(name)
            if state == "inactive":
                ok &= client.change(name, "cleanup")
        except BringUpError as exc:
            print(f"rlg launch: {exc}", file=sys.stderr)
            ok = False
    return ok


def run_hardware(params_file: Path, log_dir: Path, record: Path | None = None,
                 duration_s: float | None = None, visualizer: bool = True) -> int:
    """`rlg launch hardware`: start the profile (with gear_visualizer unless `visualizer`
    is False), bring the managed nodes up in order, run until Ctrl-C (or `duration_s` wall
    seconds), take them down in reverse order, stop every node. 0 when every step
    succeeded and no node failed, 1 otherwise."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from rlg_nodes.ros import launch_profiles as lp
    from rlg_nodes.ros.ros_util import make_executor
    from rlg_nodes.ros.stop_signals import StopRequest

    managed = lp.MANAGED
    procs = start_nodes("hardware", params_file, log_dir, record=record,
                        extra={n: lp.override(n, "autostart", False) for n in managed},
                        visualizer=visualizer)
    lp.apply_discovery_range("hardware")  # the manager below is a participant too
    # The first Ctrl-C (or SIGTERM) only sets stop.requested, which the loops below poll
    # between spins: a KeyboardInterrupt raised inside rclpy's executor could leave it
    # unable to take the answers the take-down needs. A second one interrupts (below).
    stop = StopRequest().install()
    context = rclpy.context.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("launch_manager", context=context)
    executor = make_executor("single", context)
    executor.add_node(node)
    taking_down = []
    client = LifecycleClient(node, executor, {n: procs[n] for n in managed}, log_dir,
                             interrupted=lambda: stop.requested and not taking_down)
    touched: list[str] = []
    status = 0
    try:
        try:
            bring_up(client, managed, touched)
            print(f"rlg launch: hardware up ({', '.join(managed)} active); "
                  + ("Ctrl-C to stop" if duration_s is None else f"stopping in {duration_s:g} s"),
                  file=sys.stderr, flush=True)
            end = time.monotonic() + (duration_s if duration_s is not None else float("inf"))
            while (time.monotonic() < end and not stop.requested
                   and all(p.poll() is None for p in procs.values())):
                executor.spin_once(timeout_sec=0.2)
        except InterruptedBringUpError:
            pass  # Ctrl-C during the bring-up: take down what is up
        except BringUpError as exc:
            print(f"rlg launch: bring-up stopped: {exc}", file=sys.stderr, flush=True)
            status = 1
        taking_down.append(True)
        if not take_down(client, touched):
            status = 1
    except KeyboardInterrupt:  # a second Ctrl-C: stop the nodes without the lifecycle
        status = 1
    finally:
        stop.restore()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        codes = stop_nodes(procs)
    print(f"rlg launch: exit codes {codes}", file=sys.stderr)
    failed = {name: code for name, code in codes.items() if code not in (0, -2)}
    for line in exit_report(failed, log_dir):  # say why, in the node's own words
        print(f"rlg launch: {line}", file=sys.stderr)
    return 1 if failed else status
