"""A message serialised once and republished with new numbers, without rclpy's conversion.

rclpy converts a Python message to its C form on every publish, field by field: for the
visualizer's MarkerArray (eleven markers, ~200 points) that costs more than building it, and
on the project's 2-core machine those conversions raised the control loop's p99 latency by
about half (README, the visualizer's table). A message whose layout does not change (the same
markers, the same number of points, the same text length) has the same serialised bytes
except at its numbers: CdrTemplate serialises it once with a unique sentinel in each field
that changes, finds each sentinel's byte offset, and from then on writes the new values at
those offsets and hands the bytes to `Publisher.publish`, which publishes bytes as they are.
ROS-free apart from rclpy's serialiser, which it calls once.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from rclpy.serialization import serialize_message

#: Sentinels: float64 bit patterns near the largest finite double, int32 values near 2^30.5
#: (both far from anything a gear's message holds), one per changing field.
_FLOAT_SENTINEL_BITS = 0x7FE5_A5A5_0000_0000
_INT_SENTINEL = 0x5A5A_0000
_TEXT_SENTINEL = "~^"  # one character per build


class CdrTemplate:
    """The serialised form of the message `build(floats, ints, text)` returns, for any values.

    build sets `floats` (float64 fields), `ints` (int32 or uint32 fields, e.g. a stamp's sec
    and nanosec) and `text` (one string field, of `text_bytes` UTF-8 bytes) on the message,
    each value in exactly one field, and returns it; everything else must not depend on them.
    fill(floats, ints, text) then gives that message serialised (as serialize_message would,
    but for the alignment padding, which CDR leaves as it finds it). Raises ValueError when
    a sentinel is not found exactly once (a value that is not
    written as is, or a layout that depends on the values).
    """

    def __init__(self, build: Callable[[NDArray, NDArray, str], Any], n_floats: int,
                 n_ints: int = 0, text_bytes: int = 0) -> None:
        # Built twice, with two sets of sentinels: a field is where both sets put theirs. The
        # alignment padding holds whatever the serialiser's buffer held before, which may be
        # an earlier template's sentinels, but never one of this build's second set.
        builds = []
        for base in range(2):
            floats = (np.uint64(_FLOAT_SENTINEL_BITS + (base << 24))
                      + np.arange(n_floats, dtype=np.uint64)).view(np.float64)
            ints = _INT_SENTINEL + (base << 20) + np.arange(n_ints, dtype=np.int64)
            text = _TEXT_SENTINEL[base] * text_bytes
            data = serialize_message(build(floats, ints, text))
            if data[:2] != b"\x00\x01":  # CDR, little endian (what the offsets assume)
                raise ValueError(f"encapsulation {data[:2].hex()}: expected little-endian CDR")
            builds.append((data, [v.tobytes() for v in floats],
                           [int(v).to_bytes(4, "little") for v in ints], text.encode()))
        (a, fa, ia, ta), (b, fb, ib, tb) = builds
        if len(a) != len(b):
            raise ValueError("the serialised length depends on the values: expected a layout "
                             "that does not")
        self._data = a
        self.n_floats, self.n_ints, self.text_bytes = n_floats, n_ints, text_bytes
        f_off = [_find_once(a, b, x, y, f"float {k}")
                 for k, (x, y) in enumerate(zip(fa, fb, strict=True))]
        i_off = [_find_once(a, b, x, y, f"int {k}")
                 for k, (x, y) in enumerate(zip(ia, ib, strict=True))]
        self._f_idx = (np.array(f_off, dtype=np.intp)[:, None] + np.arange(8)).ravel()
        self._i_idx = (np.array(i_off, dtype=np.intp)[:, None] + np.arange(4)).ravel()
        self._t_off = _find_once(a, b, ta, tb, "text") if text_bytes else 0

    def fill(self, floats: ArrayLike, ints: ArrayLike = (), text: str = "") -> bytes:
        """The serialised message with these values: floats (n_floats,), ints (n_ints,) and a
        text of text_bytes UTF-8 bytes."""
        f = np.ascontiguousarray(floats, dtype="<f8")
        i = np.asarray(ints, dtype=np.int64)
        t = text.encode()
        if f.shape != (self.n_floats,) or i.shape != (self.n_ints,) or len(t) != self.text_bytes:
            raise ValueError(f"{f.shape[0] if f.ndim == 1 else f.shape} floats, {i.size} ints, "
                             f"{len(t)} text bytes: expected {self.n_floats}, {self.n_ints}, "
                             f"{self.text_bytes}")
        buf = bytearray(self._data)
        view = np.frombuffer(buf, dtype=np.uint8)
        view[self._f_idx] = f.view(np.uint8)
        view[self._i_idx] = i.astype("<u4").view(np.uint8)
        if t:
            buf[self._t_off:self._t_off + len(t)] = t
        return bytes(buf)


def _find_once(a: bytes, b: bytes, x: bytes, y: bytes, what: str) -> int:
    """The one offset where `a` holds x and `b` holds y."""
    found, at = [], a.find(x)
    while at >= 0:
        if b[at:at + len(y)] == y:
            found.append(at)
        at = a.find(x, at + 1)
    if len(found) != 1:
        raise ValueError(f"{what}: its sentinel is {'missing' if not found else 'not unique'} "
                         "in the serialised message (a value not written as given, or a "
                         "layout that depends on the values)")
    return found[0]
