"""What a node accepts from a topic before it acts on it: stamps and joint values. ROS-free.

A node refuses a message (and keeps running) when acting on it would be wrong:
- a stamp too far ahead of the node's clock: one such message would otherwise become "the
  previous stamp" and lock out every valid message after it;
- a stamp older than the data's shelf life (a command older than the command timeout);
- a stamp not after the last accepted one, where order matters (a filter's time step);
- joint names that repeat or miss a joint, and values no servo can report.
Each check returns None or a :class:`Refusal` whose `reason` is a short key (for counters
and per-reason throttling) and whose `message` says what was wrong and what was expected.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple


class Refusal(NamedTuple):
    """Why a message was refused: a counter key and a sentence for the log."""

    reason: str
    message: str


def stamp_seconds(sec: int, nanosec: int) -> float:
    """builtin_interfaces/Time fields -> seconds."""
    return sec + 1e-9 * nanosec


class StampGate:
    """The stamps a node acts on, against its own clock `now` [s] (sim or wall time).

    max_lead_s: a stamp more than this ahead of `now` is refused ("stamp_future").
    max_age_s: a stamp more than this behind `now` is refused ("stamp_stale"); None: any age.
    order: "after" refuses a stamp not after the last accepted one, "not_before" one before
    it ("stamp_order"); None: no order. Only :meth:`accept` moves the last stamp, so a refused
    message never decides what comes next.
    """

    def __init__(self, max_lead_s: float, max_age_s: float | None = None,
                 order: str | None = "after") -> None:
        if order not in (None, "after", "not_before"):
            raise ValueError(f"order {order!r}: expected None, 'after' or 'not_before'")
        self.max_lead_s = max_lead_s
        self.max_age_s = max_age_s
        self.order = order
        self.last: float | None = None

    def check(self, stamp: float, now: float) -> Refusal | None:
        """Whether a message stamped `stamp` [s] may be acted on at `now` [s]."""
        if not math.isfinite(stamp):
            return Refusal("stamp_future", f"stamp {stamp!r} is not a time")
        if stamp > now + self.max_lead_s:
            return Refusal("stamp_future", f"stamp {stamp:.6f} s is {stamp - now:.3f} s ahead "
                           f"of this node's clock ({now:.6f} s): expected at most "
                           f"{self.max_lead_s:g} s ahead")
        if self.max_age_s is not None and now - stamp > self.max_age_s:
            return Refusal("stamp_stale", f"stamp {stamp:.6f} s is {now - stamp:.3f} s old: "
                           f"expected at most {self.max_age_s:g} s (this node's clock "
                           f"{now:.6f} s)")
        last = self.last
        if last is not None and (stamp <= last if self.order == "after" else
                                 stamp < last if self.order == "not_before" else False):
            word = "after" if self.order == "after" else "at or after"
            return Refusal("stamp_order", f"stamp {stamp:.6f} s: expected {word} the previous "
                           f"accepted {last:.6f} s")
        return None

    def accept(self, stamp: float) -> None:
        """The message stamped `stamp` [s] was acted on."""
        self.last = stamp

    def reset(self) -> None:
        """Forget the last stamp (a new landing)."""
        self.last = None


def joint_index(names: Sequence[str], expected: Sequence[str]) -> dict[str, int] | Refusal:
    """Position of each expected joint in `names`; a Refusal when a name repeats
    ("duplicate_joints") or an expected joint is missing ("missing_joints")."""
    index: dict[str, int] = {}
    repeated = []
    for i, name in enumerate(names):
        if name in index and name not in repeated:
            repeated.append(name)
        index.setdefault(name, i)
    if repeated:
        return Refusal("duplicate_joints", f"joint names {list(names)} repeat {repeated}: "
                       "expected each joint once")
    missing = [n for n in expected if n not in index]
    if missing:
        return Refusal("missing_joints", f"missing joints {missing}: expected "
                       f"{list(expected)}")
    return index


def within(values: Sequence[float], bound: float, what: str, unit: str,
           reason: str) -> Refusal | None:
    """A Refusal (`reason`) unless every value is finite and |value| <= bound."""
    bad = [v for v in values if not (math.isfinite(v) and abs(v) <= bound)]
    if bad:
        return Refusal(reason, f"{what} {list(values)} {unit}: {bad} outside what a servo "
                       f"reports (finite, within +-{bound:.4g} {unit})")
    return None


def unit_quaternion(values: Sequence[float], what: str = "orientation",
                    tolerance: float = 0.01) -> Refusal | None:
    """A Refusal unless `values` (x, y, z, w) are finite ("orientation_non_finite") and of
    norm 1 within `tolerance` ("orientation_norm"): an orientation to take a roll from."""
    if not all(math.isfinite(v) for v in values):
        return Refusal("orientation_non_finite", f"{what} {tuple(values)} is not finite")
    norm = math.sqrt(sum(v * v for v in values))
    if abs(norm - 1.0) > tolerance:
        return Refusal("orientation_norm", f"{what} norm {norm:.4f}: expected a unit quaternion")
    return None
