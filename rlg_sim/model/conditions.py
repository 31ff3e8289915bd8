"""Per-landing conditions of a batch: the values a sweep varies, one entry per landing.

Everything here has shape (B,) and broadcasts over the plant's and the controllers' batch
axis inside the compiled kernels. `Conditions.from_params` repeats the parameter file's values
(what `rlg sim` runs); a sweep overwrites some fields entry by entry. The terrain is per entry
too, but lives in rlg_sim.model.terrain.Terrain.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from rlg_sim.model.ax18a_registers import effective_slope
from rlg_sim.params.config import LEVEL_LAWS
from rlg_sim.params.params import Params


@dataclass
class Conditions:
    """Per-entry values, each (B,).

    descent_rate [m/s, positive down]; mu_s, mu_d: friction coefficients of the ground;
    ground_k [N/m], ground_b [N s/m]: the ground's normal spring and damper (per entry, so
    that a fit, rlg_sim.studies.fit, can try many grounds in one batch);
    law: index into rlg_sim.params.config.LEVEL_LAWS; level_kp [m/rad], level_ki [m/(rad s)],
    rate_gain [m/(rad/s)], load_gain [m/(N m)] as the law uses them (zero for the plain PI),
    load_filter_s [s]; wind_force [N, +x], wind_moment [N m, clockwise], gust_force,
    gust_moment (peaks of the (1 - cos) gust), gust_start [s], gust_duration [s];
    slope_cw, slope_ccw [ticks]: the AX-18A servos' compliance slopes as they act (the
    effective step of the register, rlg_sim.model.ax18a.effective_slope), each entry's four
    servos alike (used with servo.model ax18a only).
    """

    descent_rate: NDArray
    mu_s: NDArray
    mu_d: NDArray
    ground_k: NDArray
    ground_b: NDArray
    law: NDArray
    level_kp: NDArray
    level_ki: NDArray
    rate_gain: NDArray
    load_gain: NDArray
    load_filter_s: NDArray
    wind_force: NDArray
    wind_moment: NDArray
    gust_force: NDArray
    gust_moment: NDArray
    gust_start: NDArray
    gust_duration: NDArray
    slope_cw: NDArray
    slope_ccw: NDArray

    @property
    def batch(self) -> int:
        return self.descent_rate.shape[0]

    @classmethod
    def from_params(cls, params: Params, batch: int = 1) -> Conditions:
        """The parameter file's conditions, repeated for `batch` entries."""
        lv, w, g = params.level, params.wind, params.ground

        def rep(x: float) -> NDArray:
            return np.full(batch, float(x))

        return cls(
            descent_rate=rep(params.scenario.descent_rate),
            mu_s=rep(g.mu_s),
            mu_d=rep(g.mu_d),
            ground_k=rep(g.k),
            ground_b=rep(g.b),
            law=np.full(batch, LEVEL_LAWS.index(lv.law), dtype=np.int64),
            level_kp=rep(lv.kp),
            level_ki=rep(lv.ki),
            rate_gain=rep(lv.effective_rate_gain),
            load_gain=rep(lv.effective_load_gain),
            load_filter_s=rep(lv.load_filter_s),
            wind_force=rep(w.force),
            wind_moment=rep(w.moment),
            gust_force=rep(w.gust_force),
            gust_moment=rep(w.gust_moment),
            gust_start=rep(w.gust_start),
            gust_duration=rep(w.gust_duration),
            slope_cw=rep(effective_slope(params.servo.cw_compliance_slope)),
            slope_ccw=rep(effective_slope(params.servo.ccw_compliance_slope)),
        )

    def set_law(self, index: NDArray | slice, law: str, params: Params) -> None:
        """Give entries `index` the level law `law` with the file's gains."""
        if law not in LEVEL_LAWS:
            raise ValueError(f"level law {law!r}: expected one of {', '.join(LEVEL_LAWS)}")
        on = law == "pi_rate_load"
        self.law[index] = LEVEL_LAWS.index(law)
        self.rate_gain[index] = params.level.rate_gain if on else 0.0
        self.load_gain[index] = params.level.load_gain if on else 0.0

    def take(self, idx: NDArray | slice) -> Conditions:
        """The entries idx, as new Conditions."""
        return Conditions(**{f.name: np.ascontiguousarray(getattr(self, f.name)[idx])
                             for f in fields(self)})

    @classmethod
    def concat(cls, parts: list[Conditions]) -> Conditions:
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                      for f in fields(cls)})

    def validate(self) -> None:
        """Raise ValueError naming a field with the wrong shape or an impossible value."""
        b = self.batch
        for f in fields(self):
            a = getattr(self, f.name)
            if a.shape != (b,):
                raise ValueError(f"conditions.{f.name} has shape {a.shape}, expected ({b},)")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"conditions.{f.name}: expected finite values")
        if np.any(self.mu_d > self.mu_s) or np.any(self.mu_d < 0):
            raise ValueError("conditions: expected 0 <= mu_d <= mu_s for every entry")
        if np.any(self.ground_k <= 0) or np.any(self.ground_b < 0):
            raise ValueError("conditions: expected ground_k > 0 N/m and ground_b >= 0 N s/m")
        if np.any(self.gust_duration <= 0):
            raise ValueError("conditions.gust_duration: expected > 0 s")
        if np.any(self.slope_cw <= 0) or np.any(self.slope_ccw <= 0):
            raise ValueError("conditions.slope_cw, slope_ccw: expected > 0 ticks")
        if np.any(self.descent_rate < 0):
            raise ValueError("conditions.descent_rate: expected >= 0 m/s (positive down)")
