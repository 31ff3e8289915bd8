"""The shared parameter declaration: ranges enforced at start and on set, old value kept."""

import math
import signal
import time

import pytest
import rclpy
from nodeproc import start
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.parameter import Parameter

from rlg_nodes.ros.ros_util import (
    StartupError,
    ThrottledLog,
    declare_parameters,
    make_executor,
    spin_guarded,
    unknown_parameters,
)
from rlg_sim.params.param_table import ParamDef

SPECS = [
    ParamDef("t", "rate_hz", 200.0, "publish rate", 1.0, 1000.0, dynamic=True),
    ParamDef("t", "mode", "hold", "fault action", choices=("hold", "relax"), dynamic=True),
    ParamDef("t", "count", 3, "retries", 0, 10, dynamic=True),
]


@pytest.fixture
def context():
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


def _node(context, overrides=()):
    return rclpy.node.Node("t", context=context, parameter_overrides=list(overrides))


def test_defaults_declared_and_returned(context):
    node = _node(context)
    values = declare_parameters(node, SPECS)
    assert values == {"rate_hz": 200.0, "mode": "hold", "count": 3}
    node.destroy_node()


@pytest.mark.parametrize(
    "override",
    [Parameter("rate_hz", value=5000.0), Parameter("mode", value="spin"),
     Parameter("rate_hz", value=math.nan), Parameter("count", value=11)],
)
def test_bad_start_value_names_parameter_and_range(context, override):
    node = _node(context, [override])
    with pytest.raises(StartupError, match=override.name):
        declare_parameters(node, SPECS)
    node.destroy_node()


def test_bad_runtime_value_refused_and_old_value_kept(context):
    node = _node(context)
    seen = []
    declare_parameters(node, SPECS, on_change=lambda u: seen.append(u) or None)
    result = node.set_parameters([Parameter("rate_hz", value=-1.0)])[0]
    assert not result.successful and "rate_hz" in result.reason
    assert node.get_parameter("rate_hz").value == 200.0
    result = node.set_parameters([Parameter("rate_hz", value=500.0)])[0]
    assert result.successful and node.get_parameter("rate_hz").value == 500.0
    assert seen == [{"rate_hz": 500.0}]
    node.destroy_node()


def test_on_change_can_refuse(context):
    node = _node(context)
    declare_parameters(node, SPECS, on_change=lambda u: "busy" if "mode" in u else None)
    result = node.set_parameters([Parameter("mode", value="relax")])[0]
    assert not result.successful and result.reason == "busy"
    assert node.get_parameter("mode").value == "hold"
    node.destroy_node()


class _Lines:
    """Collects what a logger would print."""

    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(text)


def test_throttled_log_once_per_period_per_key_and_counts_the_dropped():
    now = [100.0]
    out = _Lines()
    log = ThrottledLog(out, period_s=1.0, clock=lambda: now[0])
    assert log.warning("a", "first")
    for _ in range(5):
        now[0] += 0.1
        assert not log.warning("a", "again")
    assert log.warning("b", "other key")  # keys throttle independently
    now[0] = 101.0
    assert log.warning("a", "after the period")
    assert not log.warning("a", "dropped")
    assert out.lines == ["first", "other key",
                         "after the period (5 more since the last such warning)"]


def test_throttled_log_counts_each_reason_on_its_own():
    """Two kinds of bad input under one key: each kind has its own period and its own count,
    and a count is only ever attached to a line of the reason it counted."""
    now = [100.0]
    out = _Lines()
    log = ThrottledLog(out, period_s=1.0, clock=lambda: now[0])
    assert log.warning("refused", "bad stamp 1", reason="stamp_order")
    assert log.warning("refused", "NaN 1", reason="non_finite")  # not hidden by the stamp one
    for _ in range(19):
        now[0] += 0.01
        assert not log.warning("refused", "bad stamp", reason="stamp_order")
    for _ in range(3):
        assert not log.warning("refused", "NaN", reason="non_finite")
    now[0] = 101.0
    assert log.warning("refused", "NaN 2", reason="non_finite")
    assert log.warning("refused", "bad stamp 2", reason="stamp_order")
    assert not log.warning("refused", "bad stamp", reason="stamp_order")
    now[0] = 102.0
    assert log.warning("refused", "missing 1", reason="missing_joints")  # new: no count
    assert out.lines == [
        "bad stamp 1", "NaN 1",
        "NaN 2 (3 more for reason non_finite since the last such warning)",
        "bad stamp 2 (19 more for reason stamp_order since the last such warning)",
        "missing 1"]


@pytest.mark.parametrize("kind", ["events", "single"])
def test_a_callback_that_raises_does_not_stop_the_node(context, kind):
    node = _node(context)
    calls = []

    def flaky():
        calls.append(len(calls))
        if len(calls) in (2, 3):
            raise ValueError("bad sample")

    node.create_timer(0.005, flaky)
    executor = make_executor(kind, context)
    executor.add_node(node)
    errors = spin_guarded(node, executor, until=lambda: len(calls) >= 10)
    assert errors == 2 and len(calls) >= 10  # it ran on after both errors
    executor.shutdown()
    node.destroy_node()


def test_spin_guarded_ends_when_the_context_shuts_down():
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = _node(ctx)
    node.create_timer(0.01, lambda: rclpy.shutdown(context=ctx))
    executor = make_executor("events", ctx)
    executor.add_node(node)
    assert spin_guarded(node, executor) == 0  # returned, without counting an error
    assert not ctx.ok()
    executor.shutdown()
    node.destroy_node()


def test_unknown_executor_is_refused():
    with pytest.raises(ValueError, match="events, single"):
        make_executor("multi")


def test_a_parameter_nothing_reads_is_named_with_the_closest_known_one(context):
    node = _node(context, [Parameter("rate_hzz", value=5.0), Parameter("port", value="/dev/x"),
                           Parameter("qos_overrides./clock.subscription.depth", value=1)])
    declare_parameters(node, SPECS)
    why = unknown_parameters(node)
    # port is servo_bridge's (a file's /** reaches every node); QoS overrides are ROS's own
    assert why is not None and "'rate_hzz'" in why and "did you mean 'rate_hz'" in why
    ok = _node(context, [Parameter("rate_hz", value=5.0),
                         Parameter("level_controller.kp_m_per_rad", value=0.1)])
    declare_parameters(ok, SPECS)
    assert unknown_parameters(ok) is None


def _peer_call(context, node, srv_type, service: str, request):
    """Call one of `node`'s services from a second node in the same context."""
    peer = rclpy.node.Node("peer", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        client = peer.create_client(srv_type, service)
        deadline = time.monotonic() + 60.0
        while not client.service_is_ready() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        future = client.call_async(request)
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert future.done(), f"no answer from {service}"
        return future.result()
    finally:
        executor.shutdown()
        peer.destroy_node()


def _msg(name: str, value) -> ParameterMsg:
    return Parameter(name, value=value).to_parameter_msg()


def test_a_runtime_set_of_an_undeclared_name_is_refused_naming_it(context):
    node = _node(context)
    declare_parameters(node, SPECS)
    with pytest.raises(ParameterNotDeclaredException, match="'rate_hzz'.*did you mean 'rate_hz'"):
        node.set_parameters([Parameter("rate_hzz", value=5.0)])
    res = _peer_call(context, node, SetParameters, "t/set_parameters", SetParameters.Request(
        parameters=[_msg("rate_hzz", 5.0), _msg("xyzzy", 1)]))
    (typo, other) = res.results
    assert not typo.successful and "'rate_hzz'" in typo.reason and "'rate_hz'" in typo.reason
    assert not other.successful and "'xyzzy'" in other.reason and "did you mean" not in other.reason
    res = _peer_call(context, node, SetParametersAtomically, "t/set_parameters_atomically",
                     SetParametersAtomically.Request(parameters=[_msg("count", 4),
                                                                 _msg("mode_", "relax")]))
    assert not res.result.successful and "'mode_'" in res.result.reason
    assert node.get_parameter("count").value == 3, "atomic: nothing set"
    node.destroy_node()


FLOATS = [ParamDef("t", "rate_hz", 200.0, "publish rate", 1.0, 1000.0, dynamic=True),
          ParamDef("t", "offset_m", [0.0, 0.0], "offsets", length=2, dynamic=True),
          ParamDef("t", "count", 3, "retries", 0, 10, dynamic=True)]


def test_an_integer_given_for_a_float_is_taken_as_a_float(context):
    node = _node(context, [Parameter("rate_hz", value=2), Parameter("offset_m", value=[1, 2])])
    seen = []
    values = declare_parameters(node, FLOATS, on_change=lambda u: seen.append(u) or None)
    assert values == {"rate_hz": 2.0, "offset_m": [1.0, 2.0], "count": 3}
    assert type(values["rate_hz"]) is float
    assert node.get_parameter("rate_hz").type_ == Parameter.Type.DOUBLE
    assert node.get_parameter("offset_m").type_ == Parameter.Type.DOUBLE_ARRAY
    result = node.set_parameters([Parameter("rate_hz", value=5)])[0]
    assert result.successful and seen == [{"rate_hz": 5.0}] and type(seen[0]["rate_hz"]) is float
    res = _peer_call(context, node, SetParameters, "t/set_parameters", SetParameters.Request(
        parameters=[_msg("rate_hz", 7), _msg("offset_m", [3, 4])]))
    assert [r.successful for r in res.results] == [True, True], res.results
    assert node.get_parameter("rate_hz").value == 7.0
    assert node.get_parameter("rate_hz").type_ == Parameter.Type.DOUBLE
    assert list(node.get_parameter("offset_m").value) == [3.0, 4.0]
    result = node.set_parameters([Parameter("rate_hz", value=5000)])[0]
    assert not result.successful and "rate_hz" in result.reason, "the range still applies"
    node.destroy_node()


def test_integers_for_floats_from_the_command_line_and_a_file(tmp_path):
    """What rcl parses from `-p rate_hz:=2` and a file's `rate_hz: 2` (INTEGER values)."""
    params = tmp_path / "params.yaml"
    params.write_text("t:\n  ros__parameters:\n    offset_m: [1, 2]\n")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, args=["--ros-args", "-p", "rate_hz:=2", "--params-file", str(params)])
    try:
        node = _node(ctx)
        assert declare_parameters(node, FLOATS) == {
            "rate_hz": 2.0, "offset_m": [1.0, 2.0], "count": 3}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize("value", [True, "fast"])
def test_a_bool_or_a_string_for_a_float_is_still_refused(context, value):
    node = _node(context, [Parameter("rate_hz", value=value)])
    with pytest.raises(StartupError, match="rate_hz"):
        declare_parameters(node, FLOATS)
    node.destroy_node()
    node = _node(context)
    declare_parameters(node, FLOATS)
    result = node.set_parameters([Parameter("rate_hz", value=value)])[0]
    assert not result.successful and "type" in result.reason
    assert node.get_parameter("rate_hz").value == 200.0
    node.destroy_node()


def test_a_float_for_an_integer_is_still_refused(context):
    node = _node(context, [Parameter("count", value=3.0)])
    with pytest.raises(StartupError, match="count"):
        declare_parameters(node, FLOATS)
    node.destroy_node()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_the_spin_between_callbacks_without_a_traceback(ros_env, tmp_path,
                                                                       signum):
    """sim_plant as fast as it goes (real_time_factor 0: it is almost always inside its
    timer callback, publishing) stops cleanly on a signal: exit 0, nothing FATAL. With
    rclpy's own handlers the context went down under the callback and its next publish
    logged a FATAL traceback (about half of the stops at real time)."""
    proc = start("rlg_nodes.sim_plant", ros_env, tmp_path, "sim_plant",
                 overrides={"real_time_factor": 0.0})
    log = tmp_path / "sim_plant.log"
    deadline = time.monotonic() + 120.0
    while "ready" not in log.read_text() and time.monotonic() < deadline:
        assert proc.poll() is None, log.read_text()
        time.sleep(0.05)
    time.sleep(0.5)  # simulating flat out
    proc.send_signal(signum)
    assert proc.wait(60) == 0, log.read_text()
    text = log.read_text()
    assert "FATAL" not in text and "Traceback" not in text, text
