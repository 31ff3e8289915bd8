"""Safety logic of the servo bridge, without ROS: commands in, goals out, faults latched.

The :class:`Supervisor` sits between joint commands (joint frame, rad) and the bus:
- a command with an unknown or repeated joint name, mismatched lengths, NaN/inf positions or a
  speed limit that is not a positive finite number is refused whole; nothing moves;
- positions outside the joint limits are clamped and reported;
- when no command arrives for ``command_timeout_s`` the watchdog freezes the targets at the
  present positions (the servos hold where they are);
- a joint that stays farther than ``tracking_tolerance_rad`` from its target for longer than
  the time to get there (at its speed limit) plus ``tracking_timeout_s`` is a tracking fault:
  the paper's "not fully extend/retract to the desired setpoint";
- overload or overheating error bits, and communication faults, are faults too.
A fault is latched until :meth:`Supervisor.clear_fault`. On a fault the gear is made safe per
``fault_action``: "relax" turns torque off, "hold" keeps torque on at the present positions;
in both cases commands are refused until the fault is cleared.
Times are seconds on one monotonic clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from . import ax18_table as t

FAULT_ACTIONS = ("relax", "hold")
#: Why a command was refused (CommandOutcome.kind): a short fixed name per kind, so a node
#: can throttle and count each kind on its own.
REFUSAL_KINDS = ("no_names", "position_count", "velocity_count", "unknown_joint",
                 "repeated_joint", "non_finite_position", "bad_speed_limit", "fault",
                 "torque_disabled")


@dataclass
class SafetyConfig:
    command_timeout_s: float = 0.5
    tracking_tolerance_rad: float = 0.1
    tracking_timeout_s: float = 1.0
    fault_action: str = "relax"

    def __post_init__(self) -> None:
        if self.fault_action not in FAULT_ACTIONS:
            raise ValueError(f"fault_action {self.fault_action!r}: expected relax or hold")


@dataclass(frozen=True)
class Fault:
    """kind: tracking, overload, overheating, comm; joint: the joint name ("" = bus)."""

    kind: str
    joint: str
    message: str


@dataclass(frozen=True)
class CommandOutcome:
    """accepted, or refused for `reason` (words) of `kind` (one of REFUSAL_KINDS)."""

    accepted: bool
    reason: str = ""
    kind: str = ""
    clamped: tuple[tuple[str, float, float], ...] = ()  # (joint, requested, applied) rad


@dataclass
class JointTarget:
    position_rad: float
    speed_limit_rad_s: float = math.inf  # inf = no limit
    set_at_s: float = 0.0
    travel_rad: float = 0.0


@dataclass
class Supervisor:
    joints: t.JointMap
    config: SafetyConfig = field(default_factory=SafetyConfig)

    def __post_init__(self) -> None:
        n = len(self.joints)
        self.targets: list[JointTarget | None] = [None] * n
        self.positions: list[float | None] = [None] * n
        self.torque_enabled = False
        self.fault: Fault | None = None
        self.last_command_s = -math.inf
        self.watchdog_tripped = False
        self.refused = 0
        self.clamped = 0
        self._out_since: list[float | None] = [None] * n

    # -- commands ------------------------------------------------------------------------------

    def command(self, names: Sequence[str], positions: Sequence[float],
                velocities: Sequence[float], now: float) -> CommandOutcome:
        """Validate and apply a joint command (joint frame; velocities = speed limits, rad/s)."""
        refusal = self._invalid(names, positions, velocities)
        if refusal is None and self.fault is not None:
            refusal = ("fault", f"fault active ({self.fault.kind}: {self.fault.message}); "
                       "clear it first")
        if refusal is None and not self.torque_enabled:
            refusal = ("torque_disabled", "torque is disabled; enable it first")
        if refusal is not None:
            self.refused += 1
            return CommandOutcome(False, refusal[1], kind=refusal[0])
        clamped = []
        for k, name in enumerate(names):
            j = self.joints.index[name]
            cal = self.joints.joints[j]
            want = float(positions[k])
            pos = cal.clamp(want)
            if pos != want:
                clamped.append((name, want, pos))
            speed = float(velocities[k]) if velocities else math.inf
            self._set_target(j, pos, speed, now)
        self.clamped += bool(clamped)
        self.last_command_s = now
        self.watchdog_tripped = False
        return CommandOutcome(True, clamped=tuple(clamped))

    def _invalid(self, names: Sequence[str], positions: Sequence[float],
                 velocities: Sequence[float]) -> tuple[str, str] | None:
        """(kind, why) of a malformed command, or None."""
        if not names:
            return "no_names", "no joint names"
        if len(positions) != len(names):
            return ("position_count",
                    f"{len(names)} names but {len(positions)} positions: expected one each")
        if velocities and len(velocities) != len(names):
            return ("velocity_count", f"{len(names)} names but {len(velocities)} velocities: "
                    "expected none or one speed limit per joint")
        unknown = [n for n in names if n not in self.joints.index]
        if unknown:
            return ("unknown_joint", f"unknown joint {unknown[0]!r}: expected one of "
                    f"{', '.join(self.joints.names)}")
        if len(set(names)) != len(names):
            return "repeated_joint", f"joint names repeated in {list(names)}"
        for n, p in zip(names, positions, strict=True):
            if not math.isfinite(p):
                return "non_finite_position", f"{n}: position {p!r} rad is not finite"
        for n, v in zip(names, velocities, strict=False):
            if not (math.isfinite(v) and v > 0.0):
                return ("bad_speed_limit", f"{n}: speed limit {v!r} rad/s: expected a positive "
                        "finite value (leave velocity empty for no limit)")
        return None

    def _set_target(self, j: int, pos: float, speed: float, now: float) -> None:
        old = self.targets[j]
        here = self.positions[j]
        start = here if here is not None else (old.position_rad if old else pos)
        moved = old is None or abs(old.position_rad - pos) > 1e-9 or old.speed_limit_rad_s != speed
        if moved:
            self.targets[j] = JointTarget(pos, speed, now, abs(pos - start))
            self._out_since[j] = None

    def hold_present(self, now: float) -> None:
        """Targets := present positions (no speed limit); joints without feedback keep theirs."""
        for j, pos in enumerate(self.positions):
            if pos is not None:
                self.targets[j] = JointTarget(pos, math.inf, now, 0.0)
                self._out_since[j] = None

    def set_torque(self, enabled: bool, now: float) -> str | None:
        """Torque on/off request; returns why it is refused, or None. Enabling holds the
        present positions (no jump to an old goal) and restarts the watchdog."""
        if enabled and self.fault is not None:
            return f"fault active ({self.fault.kind}); clear it first"
        if enabled:
            if any(p is None for p in self.positions):
                missing = [self.joints.names[j] for j, p in enumerate(self.positions)
                           if p is None]
                return f"no position feedback from {', '.join(missing)}"
            self.hold_present(now)
            self.last_command_s = now
        self.torque_enabled = enabled
        return None

    # -- feedback ------------------------------------------------------------------------------

    def update(self, positions: Sequence[float | None], errors: Sequence[Sequence[str]],
               now: float, comm_faulty: Sequence[str] = ()) -> Fault | None:
        """Feed one cycle of feedback (joint frame, None = no reply) and the decoded error bits
        per joint; returns a new fault, if one was raised this cycle."""
        self.positions = list(positions)
        if self.fault is not None:
            return None
        fault = None
        for j, errs in enumerate(errors):
            for kind in ("overload", "overheating"):
                if kind in errs:
                    fault = Fault(kind, self.joints.names[j],
                                  f"{self.joints.names[j]} reports {kind}")
        if fault is None and comm_faulty:
            fault = Fault("comm", comm_faulty[0],
                          "no reply from " + ", ".join(comm_faulty))
        if fault is None and self.torque_enabled:
            stale = now - self.last_command_s > self.config.command_timeout_s
            if stale and not self.watchdog_tripped:
                self.watchdog_tripped = True
                self.hold_present(now)
            fault = self._tracking(now)
        if fault is not None:
            self._raise(fault, now)
        return fault

    def _tracking(self, now: float) -> Fault | None:
        cfg = self.config
        for j, (target, pos) in enumerate(zip(self.targets, self.positions, strict=True)):
            if target is None or pos is None:
                continue
            err = abs(pos - target.position_rad)
            if err <= cfg.tracking_tolerance_rad:
                self._out_since[j] = None
                continue
            if self._out_since[j] is None:
                self._out_since[j] = now
            # the move itself may take a while at a speed limit: allow for it from the setpoint
            travel_s = (target.travel_rad / target.speed_limit_rad_s
                        if math.isfinite(target.speed_limit_rad_s) else 0.0)
            since = max(self._out_since[j], target.set_at_s + travel_s)
            if now - since > cfg.tracking_timeout_s:
                name = self.joints.names[j]
                return Fault("tracking", name,
                             f"{name} at {pos:+.3f} rad, {err:.3f} rad from its setpoint "
                             f"{target.position_rad:+.3f} rad for {now - since:.2f} s (tolerance "
                             f"{cfg.tracking_tolerance_rad:g} rad, {cfg.tracking_timeout_s:g} s)")
        return None

    def _raise(self, fault: Fault, now: float) -> None:
        self.fault = fault
        if self.config.fault_action == "relax":
            self.torque_enabled = False
        else:
            self.hold_present(now)

    def clear_fault(self, errors: Sequence[Sequence[str]], comm_faulty: Sequence[str],
                    now: float) -> str | None:
        """Clear a latched fault if its cause is gone; returns why not, or None."""
        if self.fault is None:
            return None
        for j, errs in enumerate(errors):
            bad = [e for e in errs if e in ("overload", "overheating")]
            if bad:
                return f"{self.joints.names[j]} still reports {', '.join(bad)}"
        if comm_faulty:
            return "still no reply from " + ", ".join(comm_faulty)
        self.fault = None
        self.hold_present(now)
        self.last_command_s = now
        self.watchdog_tripped = False
        return None

    # -- output --------------------------------------------------------------------------------

    def goals(self) -> dict[int, tuple[int, int]]:
        """{servo id: (goal ticks, moving speed register)} to write this cycle; empty while
        torque is off. Targets are clamped to the joint limits already."""
        if not self.torque_enabled:
            return {}
        out = {}
        for cal, target in zip(self.joints.joints, self.targets, strict=True):
            if target is None:
                continue
            out[cal.servo_id] = (cal.joint_to_ticks(target.position_rad),
                                 t.rad_s_to_speed(target.speed_limit_rad_s))
        return out
