"""Envelope heat maps and tables of a sweep (matplotlib, Agg; no display needed)."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from rlg_sim.loop.landing import OUTCOMES
from rlg_sim.studies.sweep import SLOPED_KINDS, SweepResult

#: One letter per failed outcome, drawn on its heat-map cell.
MARKS = {"no_touchdown": "N", "tipped_over": "T", "slid": "S", "out_of_reach": "R",
         "torque_saturated": "Q", "not_levelled": "L"}


def result_rows(result: SweepResult) -> list[dict[str, Any]]:
    """One flat dict per landing: condition, outcome and the main metrics (SI, degrees)."""
    rows = []
    for c, s in zip(result.conditions, result.summaries, strict=True):
        rows.append({
            **c, "outcome": s["outcome"], "touchdown_s": s["touchdown_s"],
            "first_contact": s["first_contact"], "level_settle_s": s["level_settle_s"],
            "final_roll_deg": s["final_roll_deg"], "max_abs_roll_deg": s["max_abs_roll_deg"],
            "peak_joint_torque_nm": s["peak_joint_torque_nm"],
            "torque_saturated_s": s["torque_saturated_s"],
            "reach_saturated_s": s["reach_saturated_s"],
            "left_height_change_m": s["leg_height_change_m"]["left"],
            "right_height_change_m": s["leg_height_change_m"]["right"],
            "left_slide_m": s["slide_path_m"]["left"], "right_slide_m": s["slide_path_m"]["right"],
        })
    return rows


def write_tables(result: SweepResult, doc: dict[str, Any], out: Path) -> list[Path]:
    """results.json (the whole `rlg sweep --json` object) and results.csv (one row a landing)."""
    out.mkdir(parents=True, exist_ok=True)
    js = out / "results.json"
    js.write_text(json.dumps(doc) + "\n")
    rows = result_rows(result)
    path = out / "results.csv"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return [js, path]


def write_heatmaps(result: SweepResult, out: Path) -> list[Path]:
    """Per terrain and friction: settle time and peak joint torque over slope x descent rate,
    one row per controller law, failed cells greyed and lettered with their outcome."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    axes = result.axes
    slopes, rates, laws = axes["slope_deg"], axes["descent_rate_m_s"], axes["controller"]
    names = result.outcome_names()
    index = {(c["controller"], c["terrain"], c["mu_static"], c["descent_rate_m_s"],
              c["slope_deg"]): i for i, c in enumerate(result.conditions)}
    files = []
    limit = result.params.joint_pid.max_torque
    for kind in axes["terrain"]:
        if kind not in SLOPED_KINDS:
            continue
        for mu in axes["mu_static"]:
            fig, grid = plt.subplots(len(laws), 2, figsize=(11, 3.2 * len(laws) + 0.6),
                                     squeeze=False, constrained_layout=True)
            for row, law in enumerate(laws):
                settle = np.full((len(rates), len(slopes)), np.nan)
                peak = np.full_like(settle, np.nan)
                marks = {}
                for a, r in enumerate(rates):
                    for b, s in enumerate(slopes):
                        i = index[(law, kind, mu, r, s)]
                        peak[a, b] = result.metrics["peak_joint_torque_nm"][i]
                        if names[i] == "levelled":
                            settle[a, b] = result.metrics["level_settle_s"][i]
                        else:
                            marks[(a, b)] = MARKS[names[i]]
                for col, (data, label, vmax) in enumerate(
                        ((settle, "level settle time after touchdown [s]", None),
                         (peak, "peak joint torque [N m]", limit))):
                    ax = grid[row, col]
                    ax.set_facecolor("0.8")
                    mesh = ax.pcolormesh(_edges(slopes), _edges(rates), data, shading="flat",
                                         cmap="viridis", vmin=0.0, vmax=vmax)
                    fig.colorbar(mesh, ax=ax, label=label)
                    for (a, b), m in marks.items():
                        ax.text(slopes[b], rates[a], m, ha="center", va="center",
                                fontsize=7, color="white" if col else "black")
                    ax.set_xlabel("slope [deg]")
                    ax.set_ylabel("descent rate [m/s]")
                    ax.set_title(f"{law}: {label.split(' [')[0]}")
            legend = ", ".join(f"{v} = {k.replace('_', ' ')}" for k, v in MARKS.items())
            fig.suptitle(f"landing envelope, terrain {kind}, mu_s {mu:g} (failed: {legend})",
                         fontsize=9)
            path = out / f"envelope_{kind}_mu{mu:g}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            files.append(path)
    return files


def _edges(values: list[float]) -> np.ndarray:
    """Cell edges around grid values (a single value gets a unit-wide cell)."""
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate(([2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]))


__all__ = ["MARKS", "OUTCOMES", "result_rows", "write_heatmaps", "write_tables"]
