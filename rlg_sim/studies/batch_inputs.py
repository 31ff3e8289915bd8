"""Parameter-file keys that vary entry by entry within one batch, and the batch they build.

One batch runs one plant (one set of the model's constants: masses, links, servo model...),
but some of a landing's conditions are per-entry arrays (rlg_sim.model.conditions.Conditions and
the per-entry terrain, rlg_sim.model.terrain.Terrain). :data:`PER_ENTRY_KEYS` names the
parameter-file keys behind them; :func:`batch_inputs` turns per-entry values of those keys
into the (Terrain, Conditions) of a batch. `rlg sweep`, `rlg fit` and `rlg campaign` all build
their batches here, so a key means the same thing in each. ROS-free.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from rlg_sim.model.conditions import Conditions
from rlg_sim.model.terrain import Terrain, terrain_from_params
from rlg_sim.params.config import LEVEL_LAWS, TERRAIN_KINDS
from rlg_sim.params.params import Params

#: Terrain kinds on which terrain.slope_rad applies (the others have their own geometry).
SLOPED_KINDS = ("slope", "rough", "deck")

#: Numeric keys held per entry in Conditions: key -> Conditions field.
CONDITION_FIELDS: dict[str, str] = {
    "scenario.descent_rate_m_s": "descent_rate",
    "ground.stiffness_n_m": "ground_k",
    "ground.damping_n_s_m": "ground_b",
    "ground.mu_static": "mu_s",
    "ground.mu_dynamic": "mu_d",
    "level_controller.kp_m_per_rad": "level_kp",
    "level_controller.ki_m_per_rad_s": "level_ki",
    "level_controller.load_filter_s": "load_filter_s",
    "wind.force_n": "wind_force",
    "wind.moment_nm": "wind_moment",
    "wind.gust_force_n": "gust_force",
    "wind.gust_moment_nm": "gust_moment",
    "wind.gust_start_s": "gust_start",
    "wind.gust_duration_s": "gust_duration",
}

#: Every key a batch can vary entry by entry: the Conditions fields, the slope (per-entry
#: terrain, on SLOPED_KINDS), the terrain kind and the level law (both strings).
PER_ENTRY_KEYS: tuple[str, ...] = (*CONDITION_FIELDS, "terrain.slope_rad", "terrain.kind",
                                   "level_controller.law")


def mu_dynamic(mu_s_file: float, mu_d_file: float, mu_s: float) -> float:
    """Dynamic coefficient for a static one, at the file's ratio (the file's own pair kept)."""
    return mu_d_file if mu_s == mu_s_file else mu_s * (mu_d_file / mu_s_file)


def entry_values(params: Params, values: Mapping[str, Sequence | NDArray]
                 ) -> dict[str, NDArray]:
    """values with what they imply made explicit: a static friction given without the dynamic
    one brings the dynamic one at the file's ratio (as `rlg sweep` does), and a dynamic
    coefficient above the static one is lowered to it (a sampled or fitted pair stays
    physical). These are the values a batch runs: `rlg sim --set` of them lands an entry
    alone."""
    out = {k: np.asarray(v) for k, v in values.items()}
    g = params.ground
    if "ground.mu_static" in out or "ground.mu_dynamic" in out:
        n = len(next(iter(out.values())))
        mu_s = np.asarray(out.get("ground.mu_static", np.full(n, g.mu_s)), dtype=float)
        if "ground.mu_dynamic" in out:
            mu_d = np.asarray(out["ground.mu_dynamic"], dtype=float)
        else:
            mu_d = np.array([mu_dynamic(g.mu_s, g.mu_d, m) for m in mu_s.tolist()])
        out["ground.mu_dynamic"] = np.minimum(mu_d, mu_s)
    return out


def batch_inputs(params: Params, values: Mapping[str, Sequence | NDArray],
                 batch: int | None = None) -> tuple[Terrain, Conditions]:
    """The terrain and conditions of a batch whose entry b has values[key][b] for each key.

    values: per-entry values (B,) of PER_ENTRY_KEYS; the keys not given keep `params`'
    value; the friction pair as entry_values makes it. A slope of NaN means the file's; the
    slope applies to SLOPED_KINDS only. batch: B when `values` is empty.
    Raises ValueError naming a key that cannot vary per entry or a bad value.
    """
    unknown = [k for k in values if k not in PER_ENTRY_KEYS]
    if unknown:
        raise ValueError(f"{unknown[0]!r} cannot vary within one batch; the keys that can: "
                         + ", ".join(PER_ENTRY_KEYS))
    if batch is None:
        if not values:
            raise ValueError("batch_inputs: give batch when no values vary")
        batch = len(next(iter(values.values())))
    b = int(batch)
    values = entry_values(params, values)
    cond = Conditions.from_params(params, b)
    for key, name in CONDITION_FIELDS.items():
        if key in values:
            getattr(cond, name)[:] = np.asarray(values[key], dtype=float)
    if "level_controller.law" in values:
        laws = np.asarray(values["level_controller.law"])
        for law in dict.fromkeys(laws.tolist()):
            if law not in LEVEL_LAWS:
                raise ValueError(f"level_controller.law {law!r}: expected one of "
                                 + ", ".join(LEVEL_LAWS))
            cond.set_law(laws == law, law, params)
    kinds = np.asarray(values.get("terrain.kind", [params.terrain.kind] * b))
    slopes = None
    if "terrain.slope_rad" in values:
        slopes = np.asarray(values["terrain.slope_rad"], dtype=float).copy()
        slopes[np.isnan(slopes)] = params.terrain.slope
        if not any(k in SLOPED_KINDS for k in kinds.tolist()):
            raise ValueError(f"terrain.slope_rad: terrain.kind {params.terrain.kind!r} has no "
                             f"slope (expected one of {', '.join(SLOPED_KINDS)})")
    parts, order = [], []
    for kind in dict.fromkeys(kinds.tolist()):
        if kind not in TERRAIN_KINDS:
            raise ValueError(f"terrain.kind {kind!r}: expected one of {', '.join(TERRAIN_KINDS)}")
        idx = np.flatnonzero(kinds == kind)
        slope = slopes[idx] if slopes is not None and kind in SLOPED_KINDS else None
        parts.append(terrain_from_params(replace(params.terrain, kind=kind), len(idx),
                                         slope=slope))
        order.append(idx)
    if len(parts) == 1:
        return parts[0], cond
    inverse = np.empty(b, dtype=int)
    inverse[np.concatenate(order)] = np.arange(b)
    return Terrain.concat(parts).take(inverse), cond


def slope_values_deg(slopes_deg: Sequence[float | None]) -> NDArray:
    """Per-entry slopes [rad] from degrees, None (the file's) as NaN."""
    return np.array([math.nan if s is None else math.radians(s) for s in slopes_deg])
