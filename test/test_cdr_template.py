"""CdrTemplate: the bytes it fills in decode to the message built with those values.

(Not compared byte for byte with serialize_message: CDR's alignment padding is whatever was in
rclpy's buffer, and differs between two serialisations of one message.)
"""

import numpy as np
import pytest
from geometry_msgs.msg import Point, TransformStamped
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from rlg_nodes.ros.cdr_template import CdrTemplate


def _markers(n_points: int):
    """A build function: two markers, one with a pose, one with points and a text."""
    a, b = Marker(ns="a", type=Marker.CUBE), Marker(ns="b", type=Marker.LINE_STRIP, id=1)
    a.header.frame_id = b.header.frame_id = "world"

    def build(floats, ints, text):
        p, o = a.pose.position, a.pose.orientation
        p.x, p.y, p.z, o.x, o.y, o.z, o.w = (float(v) for v in floats[:7])
        b.points = [Point(x=float(x), y=float(y), z=float(z))
                    for x, y, z in np.reshape(floats[7:], (n_points, 3))]
        for m, (sec, nsec) in zip((a, b), np.reshape(ints, (2, 2)), strict=True):
            m.header.stamp.sec, m.header.stamp.nanosec = int(sec), int(nsec)
        b.text = text
        return MarkerArray(markers=[a, b])
    return build


def test_filled_bytes_decode_to_the_built_message_for_random_values():
    rng = np.random.default_rng(7)
    build = _markers(5)
    template = CdrTemplate(build, 7 + 15, 4, len("roll +1.25 deg"))
    for _ in range(20):
        floats = rng.normal(0.0, 3.0, 22)
        floats[3] = 0.0  # a value that is also everywhere else in the message
        ints = np.array([rng.integers(0, 2**31 - 1), rng.integers(0, 10**9),
                         rng.integers(0, 2**31 - 1), rng.integers(0, 10**9)])
        text = f"roll {rng.uniform(-9, 9):+.2f} deg"
        data = template.fill(floats, ints, text)
        back = deserialize_message(data, MarkerArray)
        assert back == build(floats, ints, text)
        assert len(data) == len(serialize_message(back))
        assert back.markers[0].pose.position.x == floats[0]
        assert back.markers[1].points[4].z == floats[21] and back.markers[1].text == text
        assert back.markers[1].header.stamp.nanosec == ints[3]


def test_a_transform_template_and_the_checks_of_fill():
    msg = TransformStamped()
    msg.header.frame_id, msg.child_frame_id = "world", "base_link"

    def build(floats, ints, text):
        t, r = msg.transform.translation, msg.transform.rotation
        t.x, t.y, t.z, r.x, r.y, r.z, r.w = (float(v) for v in floats)
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(ints[0]), int(ints[1])
        return msg
    template = CdrTemplate(build, 7, 2)
    values = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.38268343, 0.92387953])
    back = deserialize_message(template.fill(values, (12, 345)), TransformStamped)
    assert back == build(values, (12, 345), "") and back.header.stamp.nanosec == 345
    with pytest.raises(ValueError, match="6 floats, 2 ints, 0 text bytes: expected 7, 2, 0"):
        template.fill(values[:6], (12, 345))


def test_a_value_written_twice_is_refused_when_the_template_is_built():
    msg = TransformStamped()

    def build(floats, ints, text):  # one float in two fields: no single offset for it
        msg.transform.translation.x = msg.transform.translation.y = float(floats[0])
        return msg
    with pytest.raises(ValueError, match="float 0: its sentinel is not unique"):
        CdrTemplate(build, 1)
