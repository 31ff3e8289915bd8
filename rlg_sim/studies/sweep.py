"""The landing envelope: every combination of conditions as one batch through the plant.

A sweep is the Cartesian product of slopes, descent rates, friction coefficients, terrain
kinds and level-controller laws. All its landings run together through run_landing (the same
plant, controllers and metrics as `rlg sim`, on the true roll: no IMU emulation), split into
one contiguous chunk per worker process. Each landing keeps its condition, its outcome
(rlg_sim.loop.landing.OUTCOMES) and the metrics of `rlg sim --json`. ROS-free.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rlg_sim.loop.landing import OUTCOMES, LandingRun, run_landing
from rlg_sim.model.conditions import Conditions
from rlg_sim.model.terrain import Terrain
from rlg_sim.params.config import LEVEL_LAWS, TERRAIN_KINDS
from rlg_sim.params.params import Params
from rlg_sim.studies.batch_inputs import SLOPED_KINDS, batch_inputs, mu_dynamic, slope_values_deg


@dataclass(frozen=True)
class SweepSpec:
    """The axes of a sweep; None means "the parameter file's value".

    slopes_deg [deg], descent_rates [m/s], frictions (static coefficient; the dynamic one
    keeps the file's mu_d / mu_s ratio), terrains (terrain.kind), laws (level law),
    duration_s [s] of each landing.
    """

    slopes_deg: Sequence[float] | None = None
    descent_rates: Sequence[float] | None = None
    frictions: Sequence[float] | None = None
    terrains: Sequence[str] | None = None
    laws: Sequence[str] | None = None
    duration_s: float | None = None


@dataclass
class SweepResult:
    """conditions: one dict per landing; metrics: run_landing's per-entry arrays, (N, ...)."""

    params: Params
    conditions: list[dict[str, Any]]
    metrics: dict[str, NDArray]
    summaries: list[dict[str, Any]]
    wall_s: float
    physics_steps_each: int
    workers: int
    duration_s: float
    axes: dict[str, list] = field(default_factory=dict)

    @property
    def landings(self) -> int:
        return len(self.conditions)

    @property
    def physics_steps_total(self) -> int:
        return self.landings * self.physics_steps_each

    def outcome_names(self) -> list[str]:
        return [OUTCOMES[int(o)] for o in self.metrics["outcome"]]


def expand_grid(params: Params, spec: SweepSpec) -> tuple[list[dict[str, Any]], dict[str, list]]:
    """The landings of a sweep, slope varying fastest: [{law, terrain, friction, descent_rate_m_s,
    slope_deg}], and the axes. Raises ValueError naming a bad axis value."""
    g, tp = params.ground, params.terrain
    # Numeric axes sorted and without repeats (the heat maps need monotonic axes).
    slopes = ([math.degrees(tp.slope)] if spec.slopes_deg is None
              else sorted(set(map(float, spec.slopes_deg))))
    rates = ([params.scenario.descent_rate] if spec.descent_rates is None
             else sorted(set(map(float, spec.descent_rates))))
    frictions = [g.mu_s] if spec.frictions is None else sorted(set(map(float, spec.frictions)))
    terrains = [tp.kind] if spec.terrains is None else list(dict.fromkeys(spec.terrains))
    laws = [params.level.law] if spec.laws is None else list(dict.fromkeys(spec.laws))
    for s in slopes:
        if not -60.0 < s < 60.0:
            raise ValueError(f"slope {s!r} deg: expected inside (-60, 60) degrees")
    for r in rates:
        if not 0.0 <= r <= 20.0:
            raise ValueError(f"descent rate {r!r} m/s: expected in [0, 20] m/s")
    for mu in frictions:
        if not 0.0 < mu <= 10.0:
            raise ValueError(f"friction coefficient {mu!r}: expected in (0, 10]")
    for k in terrains:
        if k not in TERRAIN_KINDS:
            raise ValueError(f"terrain {k!r}: expected one of {', '.join(TERRAIN_KINDS)}")
    for law in laws:
        if law not in LEVEL_LAWS:
            raise ValueError(f"controller {law!r}: expected one of {', '.join(LEVEL_LAWS)}")
    grid = []
    for law in laws:
        for kind in terrains:
            for mu in frictions:
                for rate in rates:
                    for s in (slopes if kind in SLOPED_KINDS else [None]):
                        grid.append({"controller": law, "terrain": kind, "mu_static": mu,
                                     "descent_rate_m_s": rate, "slope_deg": s})
    axes = {"controller": laws, "terrain": terrains, "mu_static": frictions,
            "descent_rate_m_s": rates, "slope_deg": slopes}
    return grid, axes


def overrides_for(params: Params, cond: dict[str, Any]) -> dict[str, Any]:
    """The parameter overrides that make `rlg sim` / run_landing run one sweep entry."""
    g = params.ground
    out: dict[str, Any] = {
        "terrain.kind": cond["terrain"],
        "scenario.descent_rate_m_s": cond["descent_rate_m_s"],
        "level_controller.law": cond["controller"],
        "ground.mu_static": cond["mu_static"],
        "ground.mu_dynamic": mu_dynamic(g.mu_s, g.mu_d, cond["mu_static"]),
    }
    if cond["slope_deg"] is not None:
        out["terrain.slope_rad"] = math.radians(cond["slope_deg"])
    return out


def build_batch(params: Params, grid: list[dict[str, Any]]) -> tuple[Terrain, Conditions]:
    """Per-entry terrain and conditions of the landings in `grid` (rlg_sim.studies.batch_inputs)."""
    return batch_inputs(params, {
        "scenario.descent_rate_m_s": [c["descent_rate_m_s"] for c in grid],
        "ground.mu_static": [c["mu_static"] for c in grid],
        "level_controller.law": [c["controller"] for c in grid],
        "terrain.kind": [c["terrain"] for c in grid],
        "terrain.slope_rad": slope_values_deg([c["slope_deg"] for c in grid]),
    })


def _entry_summary(run: LandingRun, i: int) -> dict[str, Any]:
    s = run.summary(i)
    s.pop("wall_s", None)  # the batch's, not this landing's
    return s


def _run_chunk(params: Params, grid: list[dict[str, Any]], duration_s: float | None,
               worker: int, queue: Any) -> tuple[dict[str, NDArray], list[dict], int]:
    """Run one worker's landings; report progress as (worker, done, total) on queue."""
    terrain, cond = build_batch(params, grid)

    def progress(k: int, n: int) -> None:
        if queue is not None:
            queue.put((worker, k, n))

    run = run_landing(params, batch=len(grid), terrain=terrain, conditions=cond, record=False,
                      duration_s=duration_s, progress=progress)
    return run.metrics, [_entry_summary(run, i) for i in range(len(grid))], run.physics_steps


class _ProgressToQueue:
    def __init__(self, queue: Any) -> None:
        self.queue = queue

    def put(self, item: tuple[int, int, int]) -> None:
        self.queue.put(("progress", *item))


def _worker(params: Params, grid: list[dict[str, Any]], duration_s: float | None, worker: int,
            queue: Any) -> None:
    """Worker process body: its chunk's results (or the error) go back on the queue."""
    import traceback

    try:
        queue.put(("result", worker, _run_chunk(params, grid, duration_s, worker,
                                                _ProgressToQueue(queue))))
    except BaseException:  # noqa: BLE001 - report anything to the parent, which raises it
        queue.put(("error", worker, traceback.format_exc()))


def run_sweep(params: Params, spec: SweepSpec, *, workers: int = 1,
              progress: Callable[[float], None] | None = None) -> SweepResult:
    """Run every landing of `spec`; workers > 1 splits the batch over processes.

    progress(fraction) is called from this process as the landings advance.
    """
    grid, axes = expand_grid(params, spec)
    if not grid:
        raise ValueError("the sweep has no landings: every axis needs at least one value")
    workers = max(1, min(int(workers), len(grid)))
    duration = params.scenario.duration if spec.duration_s is None else spec.duration_s
    if not duration > 0:
        raise ValueError(f"duration {duration!r} s: expected > 0")
    chunks = [c.tolist() for c in np.array_split(np.arange(len(grid)), workers)]
    started = time.perf_counter()
    if workers == 1:
        def local(_w: int, k: int, n: int) -> None:
            if progress is not None:
                progress(k / n)

        class _Q:
            def put(self, item: tuple[int, int, int]) -> None:
                local(*item)

        results = [_run_chunk(params, grid, spec.duration_s, 0, _Q())]
    else:
        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
        queue = ctx.Queue()
        procs = [ctx.Process(target=_worker, args=(params, [grid[i] for i in idx],
                                                   spec.duration_s, w, queue), daemon=True)
                 for w, idx in enumerate(chunks)]
        for proc in procs:
            proc.start()
        done = [0.0] * workers
        sizes = [len(c) for c in chunks]
        got: dict[int, Any] = {}
        try:
            while len(got) < workers:
                try:
                    item = queue.get(timeout=1.0)
                except Exception:  # noqa: BLE001 - queue.Empty: check the workers are alive
                    dead = [w for w, proc in enumerate(procs)
                            if w not in got and not proc.is_alive()]
                    if dead:
                        raise RuntimeError(f"sweep worker {dead[0]} died (exit code "
                                           f"{procs[dead[0]].exitcode})") from None
                    continue
                if item[0] == "progress":
                    _, w, k, n = item
                    done[w] = k / n
                    if progress is not None:
                        progress(sum(d * sz for d, sz in zip(done, sizes, strict=True)) / len(grid))
                elif item[0] == "error":
                    raise RuntimeError(f"sweep worker {item[1]} failed:\n{item[2]}")
                else:
                    got[item[1]] = item[2]
        finally:
            for proc in procs:
                proc.join(timeout=5.0)
                if proc.is_alive():
                    proc.terminate()
        results = [got[w] for w in range(workers)]
    wall = time.perf_counter() - started
    metrics = {key: np.concatenate([r[0][key] for r in results]) for key in results[0][0]}
    summaries = [s for r in results for s in r[1]]
    return SweepResult(params=params, conditions=grid, metrics=metrics, summaries=summaries,
                       wall_s=wall, physics_steps_each=results[0][2], workers=workers,
                       duration_s=duration, axes=axes)


def envelope_report(result: SweepResult, reference_rate: float | None = None,
                    reference_slope_deg: float = 12.0) -> dict[str, Any]:
    """Per controller law (and terrain, friction): what it lands, side by side.

    largest_slope_deg: the largest grid slope up to which every slope levels at the
    reference descent rate (the grid's value closest to the file's, 0.5 m/s); largest
    descent_rate: the same over descent rates at the slope closest to reference_slope_deg.
    Also the count per outcome, median settle time and worst peak torque of the levelled ones.
    """
    rate_ref = result.params.scenario.descent_rate if reference_rate is None else reference_rate
    rates = result.axes["descent_rate_m_s"]
    slopes = result.axes["slope_deg"]
    rate_at = min(rates, key=lambda r: abs(r - rate_ref))
    slope_at = min(slopes, key=lambda s: abs(s - reference_slope_deg))
    names = result.outcome_names()
    out: dict[str, Any] = {"reference_descent_rate_m_s": rate_at, "reference_slope_deg": slope_at,
                           "groups": []}
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(result.conditions):
        groups.setdefault((c["controller"], c["terrain"], c["mu_static"]), []).append(i)
    for (law, kind, mu), idx in groups.items():
        ok = {i for i in idx if names[i] == "levelled"}

        def largest(axis_values: list[float], pick: Callable[[dict, float], bool],
                    members: list[int] = idx, levelled: set[int] = ok) -> float | None:
            best = None
            for v in sorted(v for v in axis_values if v >= 0):
                # A landing that never touched down within the duration says nothing.
                hit = [i for i in members if pick(result.conditions[i], v)
                       and names[i] != "no_touchdown"]
                if not hit:
                    continue
                if not all(i in levelled for i in hit):
                    break
                best = v
            return best

        settle = [result.metrics["level_settle_s"][i] for i in ok]
        peak = [result.metrics["peak_joint_torque_nm"][i] for i in ok]
        counts = {name: sum(1 for i in idx if names[i] == name) for name in OUTCOMES}
        sloped = kind in SLOPED_KINDS
        out["groups"].append({
            "controller": law, "terrain": kind, "mu_static": mu, "landings": len(idx),
            "outcomes": {k: v for k, v in counts.items() if v},
            "largest_slope_deg": largest(slopes, lambda c, v: c["slope_deg"] == v
                                         and c["descent_rate_m_s"] == rate_at)
            if sloped else None,
            "largest_descent_rate_m_s": largest(rates, lambda c, v: c["descent_rate_m_s"] == v
                                                and (c["slope_deg"] is None
                                                     or c["slope_deg"] == slope_at)),
            "median_settle_s": round(float(np.median(settle)), 4) if settle else None,
            "max_peak_torque_nm": round(float(np.max(peak)), 4) if peak else None,
        })
    return out
