"""A managed node under test and a client node on one context, spun by one executor.

The client asks for lifecycle transitions through the node's services, as a manager (or
`ros2 lifecycle set`) would; the tests' rigs (test_lifecycle_*.py) add their own device.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

WAIT_S = 60.0


class LifecycleRig:
    """node_factory(context) builds the node (unconfigured); client_name names the client."""

    def __init__(self, ros_env: dict, node_factory: Callable[[Any], Any], client_name: str
                 ) -> None:
        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
        self.node = node_factory(self.ctx)
        self.node.start_up()  # autostart false: stays unconfigured
        name = self.node.get_name()
        self.client = Node(client_name, context=self.ctx)
        self.change = self.client.create_client(ChangeState, f"{name}/change_state")
        self.get = self.client.create_client(GetState, f"{name}/get_state")
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client)

    def spin_until(self, cond: Callable[[], Any], timeout_s: float = WAIT_S) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if cond():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return bool(cond())

    def call(self, client: Any, request: Any) -> Any:
        assert self.spin_until(client.service_is_ready), f"{client.srv_name} not available"
        future = client.call_async(request)
        assert self.spin_until(future.done), f"{client.srv_name}: no answer"
        return future.result()

    def ask(self, transition_id: int) -> bool:
        """A ChangeState request by id, as `ros2 lifecycle set` sends it; its success."""
        return self.call(self.change, ChangeState.Request(
            transition=Transition(id=transition_id))).success

    def state(self) -> str:
        return self.call(self.get, GetState.Request()).current_state.label

    def now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    @staticmethod
    def stamps_between(messages: list, lo_ns: int, hi_ns: int) -> list[int]:
        """Header stamps [ns] of messages strictly between lo_ns and hi_ns."""
        return [ns for ns in (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                              for m in messages) if lo_ns < ns < hi_ns]

    def close(self) -> None:
        self.executor.shutdown()
        self.client.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)
