"""One closed-loop landing (or a batch of them): plant, joint PIDs, touchdown, level control.

run_landing drives rlg_sim.loop.stepper.LandingStepper over the scenario's control periods (default
1 ms): read the sensors (true roll, or an attitude estimator), then the stepper's `control`
(touchdown detection from the joint efforts, the level controller once touchdown is
detected, its foot targets turned into joint references) and `advance` (joint integrators,
thrust, `physics_substeps` physics steps, metrics). Metrics are computed on the fly for every
batch entry (rlg_sim.loop.metrics); the full time series is kept only when asked (`record=True`),
for plotting and CSV.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from numpy.typing import NDArray

from rlg_sim.loop.metrics import (  # noqa: F401 - re-exported: the landing's metrics API
    LEVEL_TOLERANCE_RAD,
    OUTCOMES,
    TOUCHDOWN_WINDOW_S,
    classify_outcome,
    json_number,
    summary_dict,
)
from rlg_sim.loop.stepper import LandingStepper, holding_torque  # noqa: F401 - re-exported
from rlg_sim.model.conditions import Conditions
from rlg_sim.model.plant import Plant
from rlg_sim.model.terrain import Terrain
from rlg_sim.params.params import Params

#: A roll sensor: (t [s], plant) -> measured roll [rad], shape (B,). A sensor may also
#: offer `roll_rate` (the gyro's rate [rad/s], (B,)); the pi_rate_load law then uses it.
#: One that samples (an IMU) and offers `next_sample_s` (the time [s] of its next sample,
#: holding its output until then) is called once per sample only, the periods between
#: compiled, and the level law answers each of its samples as the level_controller node
#: does (trigger imu): one step per sample, by the time since the sample before, its
#: references held until the next (LandingStepper.control's law_dt).
RollSensor = Callable[[float, Plant], NDArray]


class _SampleClock:
    """The law's time step at each period of a sampled sensor: when the period brought a
    new sample, the sensor's `period_s` (or, without one, the time [s] since its previous
    sample; the first: to its next), else 0 (control()'s law_dt); None for a sensor that
    gives a value every period."""

    def __init__(self, sensor: RollSensor | None) -> None:
        self.sampled = hasattr(sensor, "next_sample_s")
        self.sensor = sensor
        self.last: float | None = None

    def law_dt(self, t: float, next_before: float) -> float | None:
        if not self.sampled:
            return None
        nxt = self.sensor.next_sample_s
        if nxt == next_before:
            return 0.0
        step = nxt - t if self.last is None else t - self.last
        self.last = t
        return float(getattr(self.sensor, "period_s", step))


@dataclass
class LandingRun:
    """Outcome of run_landing: per-entry metrics, optional series, and the timing."""

    params: Params
    metrics: dict[str, NDArray]
    series: dict[str, NDArray] = field(default_factory=dict)
    wall_s: float = 0.0
    physics_steps: int = 0
    control_steps: int = 0

    def summary(self, i: int = 0) -> dict:
        """The JSON summary of batch entry i (the `rlg sim --json` object)."""
        m = {k: v[i] for k, v in self.metrics.items()}
        p = self.params
        return summary_dict(m, p, run={
            "sim_duration_s": json_number(self.control_steps * p.control_dt),
            "wall_s": round(self.wall_s, 4),
            "physics_steps": self.physics_steps,
            "physics_dt_s": p.physics_dt,
            "roll_source": "imu" if "roll_estimate_rms_error_rad" in m else "true",
            "control_rate_hz": p.control_rate_hz,
        })


def run_landing(
    params: Params,
    *,
    batch: int = 1,
    terrain: Terrain | None = None,
    roll_sensor: RollSensor | None = None,
    record: bool = True,
    duration_s: float | None = None,
    conditions: Conditions | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> LandingRun:
    """Simulate `batch` landings for `duration_s` (default: the scenario's) and measure them.

    conditions: per-entry descent rate, friction, level law and gains, wind (default: the
    parameter file's for every entry); terrain: per-entry ground. progress(k, n) is called
    about every 1 % of the n control periods.
    """
    duration = params.scenario.duration if duration_s is None else duration_s
    n_steps = int(round(duration / params.control_dt))
    stepper = LandingStepper(params, batch=batch, terrain=terrain, conditions=conditions,
                             record=n_steps if record else 0)
    plant = stepper.plant
    every = max(n_steps // 100, 1)
    started = time.perf_counter()
    if roll_sensor is None and not record:  # the sweep's case: compiled, no Python per period
        # In chunks only for progress reports: each call costs tens of microseconds to
        # enter (numba checks the types of every array of the loop's state).
        chunk = every if progress is not None else max(n_steps, 1)
        for k in range(0, n_steps, chunk):
            stepper.run(min(chunk, n_steps - k))
            if progress is not None:
                progress(stepper.k, n_steps)
    clock = _SampleClock(roll_sensor)
    if clock.sampled and not record:
        # An IMU: Python once per sample, the periods up to the next one compiled, on the
        # estimate it holds in between (as the sensor returns it every period).
        dt = params.control_dt
        while stepper.k < n_steps:
            t, before = stepper.t, roll_sensor.next_sample_s
            roll = roll_sensor(t, plant)
            held = 1
            while (stepper.k + held < n_steps
                   and (stepper.k + held) * dt + 1e-12 < roll_sensor.next_sample_s):
                held += 1
            stepper.run(held, roll, getattr(roll_sensor, "roll_rate", None),
                        law_dt=clock.law_dt(t, before))
            if progress is not None:
                progress(stepper.k, n_steps)
    for k in range(stepper.k, n_steps):
        law_dt = None
        if roll_sensor is None:
            roll = None
        else:
            t, before = stepper.t, getattr(roll_sensor, "next_sample_s", None)
            roll = roll_sensor(t, plant)
            law_dt = clock.law_dt(t, before)
        stepper.advance(stepper.control(roll, getattr(roll_sensor, "roll_rate", None),
                                        law_dt=law_dt))
        if progress is not None and (k + 1) % every == 0:
            progress(k + 1, n_steps)
    wall = time.perf_counter() - started
    return LandingRun(
        params=params,
        metrics=stepper.finish(),
        series=stepper.series(),
        wall_s=wall,
        physics_steps=n_steps * params.physics_substeps,
        control_steps=n_steps,
    )
