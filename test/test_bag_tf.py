"""rlg_nodes.bags.TfBuilder: the visualizer's TransformStamped stream becomes one
tf2_msgs/TFMessage per tick, every transform kept, in order."""

from __future__ import annotations

from rlg_nodes.bags import TF_TYPE, TfBuilder
from rlg_nodes.bags.format import typestore
from rlg_sim.views.scene import FRAME_PARENTS

STORE = typestore()
T = STORE.types


def _transform(child: str, tick: int) -> bytes:
    stamp = T["builtin_interfaces/msg/Time"](sec=tick, nanosec=0)
    msg = T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=FRAME_PARENTS[child]),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=0.1 * tick, y=0.0, z=1.0),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
    return bytes(STORE.serialize_cdr(msg, "geometry_msgs/msg/TransformStamped"))


def _decode(data: bytes) -> list[tuple[str, int, float]]:
    tf = STORE.deserialize_cdr(data, TF_TYPE)
    return [(t.child_frame_id, t.header.stamp.sec, t.transform.translation.x)
            for t in tf.transforms]


def test_one_tf_message_per_tick_complete_as_its_last_transform_arrives():
    builder = TfBuilder()
    frames = list(FRAME_PARENTS)
    out: list[tuple[int, bytes]] = []  # (index of the transform that completed it, message)
    k = 0
    for tick in range(4):
        for child in frames:
            out += [(k, m) for m in builder.add(_transform(child, tick))]
            k += 1
    out += [(k, m) for m in builder.flush()]
    ticks = [_decode(m) for _, m in out]
    assert len(ticks) == 4
    for tick, got in enumerate(ticks):
        assert got == [(c, tick, 0.1 * tick) for c in frames]
    # the first tick ends with the second's first transform; later ones with their own last
    assert [i for i, _ in out[1:]] == [2 * len(frames) - 1, 3 * len(frames) - 1,
                                       4 * len(frames) - 1]
    assert builder.tick_frames == frozenset(frames) and builder.flush() == []


def test_a_lost_transform_merges_two_ticks_and_loses_nothing_else():
    builder = TfBuilder()
    frames = list(FRAME_PARENTS)
    sent = [(c, 0) for c in frames] + [(c, 1) for c in frames if c != "left_foot"] \
        + [(c, 2) for c in frames]
    messages = [m for c, tick in sent for m in builder.add(_transform(c, tick))]
    messages += builder.flush()
    got = [entry for m in messages for entry in _decode(m)]
    assert [(c, t) for c, t, _ in got] == sent  # every transform once, in order
    # each TFMessage holds each frame at most once
    for m in messages:
        children = [c for c, _, _ in _decode(m)]
        assert len(children) == len(set(children))


def test_a_recorder_that_joins_mid_tick_still_cuts_whole_ticks():
    builder = TfBuilder()
    frames = list(FRAME_PARENTS)
    tail = frames[5:]  # the end of tick 0: the recorder joined there
    messages = [m for c in tail for m in builder.add(_transform(c, 0))]
    for tick in (1, 2, 3):
        for child in frames:
            done = builder.add(_transform(child, tick))
            messages += done
            if child == frames[-1] and tick > 1:  # from the second whole tick: at its last
                assert done and _decode(done[-1])[0][1] == tick
    assert builder.flush() == []
    got = [[(c, t) for c, t, _ in _decode(m)] for m in messages]
    assert got == [[(c, 0) for c in tail]] + [[(c, t) for c in frames] for t in (1, 2, 3)]
    assert builder.tick_frames == frozenset(frames)
