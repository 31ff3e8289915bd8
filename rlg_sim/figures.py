"""The paper's Figures 5-7 and the CSV time series of a landing.

One function per figure, each taking plain arrays so the same code draws a simulated run
(`rlg sim --out`) and, later, landings read back from bags. matplotlib is imported inside
the functions (Agg backend) so importing this module stays cheap.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .plant import JOINT_NAMES, LEGS


@dataclass
class Trace:
    """One landing's signals for plotting, all sampled at the times t [s].

    roll [rad] (n,), leg_length [m] (n, 2) left/right, q [rad] (n, 4) and tau [N m] (n, 4)
    in JOINT_NAMES order, lc_active (n,) bool; touchdown_s the first contact time.
    """

    label: str
    t: NDArray
    roll: NDArray
    leg_length: NDArray
    q: NDArray
    tau: NDArray
    lc_active: NDArray
    touchdown_s: float | None = None


def trace_from_series(series: Mapping[str, NDArray], label: str, touchdown_s: float | None,
                      i: int = 0) -> Trace:
    """The Trace of batch entry i of a recorded run (rlg_sim.landing)."""
    return Trace(
        label=label,
        t=series["t"],
        roll=series["roll"][:, i],
        leg_length=series["leg_length"][:, i],
        q=series["q"][:, i],
        tau=series["tau"][:, i],
        lc_active=series["lc_active"][:, i],
        touchdown_s=touchdown_s,
    )


def _figure(rows: int, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.4 * rows), sharex=True, squeeze=False)
    fig.suptitle(title)
    return fig, axes[:, 0]


def _mark_touchdown(ax, traces: Sequence[Trace]) -> None:
    for k, tr in enumerate(traces):
        if tr.touchdown_s is not None and np.isfinite(tr.touchdown_s):
            ax.axvline(tr.touchdown_s, color=f"C{k}", linestyle=":", linewidth=1)


#: x-axis label of the figures; traces aligned at touchdown use TIME_FROM_TOUCHDOWN.
TIME_LABEL = "time [s]"
TIME_FROM_TOUCHDOWN = "time from touchdown [s]"


def _finish(fig, axes, path: Path, xlabel: str = TIME_LABEL) -> Path:
    axes[-1].set_xlabel(xlabel)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    fig.savefig(path)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def figure_inclination_and_legs(traces: Sequence[Trace], path: Path,
                                xlabel: str = TIME_LABEL) -> Path:
    """Figure 5: base inclination with the level-controller trigger, and each leg's length."""
    fig, axes = _figure(3, "Base inclination and vertical leg length (paper Fig. 5)")
    for k, tr in enumerate(traces):
        axes[0].plot(tr.t, np.degrees(tr.roll), color=f"C{k}", label=f"{tr.label} roll")
        axes[0].step(tr.t, tr.lc_active.astype(float), color=f"C{k}", linestyle="--",
                     linewidth=0.8, label=f"{tr.label} LC trigger (0/1)")
        for j in range(len(LEGS)):
            axes[1 + j].plot(tr.t, 1000 * tr.leg_length[:, j], color=f"C{k}", label=tr.label)
    axes[0].set_ylabel("inclination [deg]")
    axes[1].set_ylabel("left leg [mm]")
    axes[2].set_ylabel("right leg [mm]")
    for ax in axes:
        _mark_touchdown(ax, traces)
    return _finish(fig, axes, path, xlabel)


def _per_joint(traces: Sequence[Trace], path: Path, field: str, scale, unit: str,
               title: str, xlabel: str = TIME_LABEL) -> Path:
    fig, axes = _figure(4, title)
    for k, tr in enumerate(traces):
        data = getattr(tr, field)
        for j in range(len(JOINT_NAMES)):
            axes[j].plot(tr.t, scale(data[:, j]), color=f"C{k}", label=tr.label)
    for j, name in enumerate(JOINT_NAMES):
        axes[j].set_ylabel(f"{name} [{unit}]")
        _mark_touchdown(axes[j], traces)
    return _finish(fig, axes, path, xlabel)


def figure_joint_angles(traces: Sequence[Trace], path: Path,
                        xlabel: str = TIME_LABEL) -> Path:
    """Figure 6: the four joint angles."""
    return _per_joint(traces, path, "q", np.degrees, "deg", "Joint angles (paper Fig. 6)",
                      xlabel)


def figure_joint_torques(traces: Sequence[Trace], path: Path,
                         xlabel: str = TIME_LABEL) -> Path:
    """Figure 7: the four joint torques (servo efforts)."""
    return _per_joint(traces, path, "tau", lambda x: x, "N m", "Joint torques (paper Fig. 7)",
                      xlabel)


#: Figure formats write_figures accepts (matplotlib backends of the Agg canvas).
FIGURE_FORMATS = ("png", "svg")


def write_figures(traces: Sequence[Trace], out_dir: Path, fmt: str = "png",
                  xlabel: str = TIME_LABEL) -> list[Path]:
    """Figures 5-7 for the given traces (overlaid, one colour each) into out_dir.

    fmt is "png" or "svg"; xlabel names the time axis (TIME_FROM_TOUCHDOWN for traces
    aligned at touchdown). Returns the files written.
    """
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure format {fmt!r}: expected one of {', '.join(FIGURE_FORMATS)}")
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        figure_inclination_and_legs(traces, out_dir / f"fig5_inclination_legs.{fmt}", xlabel),
        figure_joint_angles(traces, out_dir / f"fig6_joint_angles.{fmt}", xlabel),
        figure_joint_torques(traces, out_dir / f"fig7_joint_torques.{fmt}", xlabel),
    ]


def write_csv(series: Mapping[str, NDArray], path: Path, i: int = 0) -> Path:
    """Time series of batch entry i as CSV, SI units and radians, one row per control step."""
    cols: list[tuple[str, NDArray]] = [
        ("t_s", series["t"]),
        ("roll_rad", series["roll"][:, i]),
        ("roll_measured_rad", series["roll_measured"][:, i]),
        ("lc_active", series["lc_active"][:, i].astype(int)),
        ("height_change_m", series["y_inc"][:, i]),
        ("base_x_m", series["base"][:, i].real),
        ("base_y_m", series["base"][:, i].imag),
        ("thrust_n", series["thrust"][:, i]),
    ]
    for j, leg in enumerate(LEGS):
        cols.append((f"{leg}_leg_length_m", series["leg_length"][:, i, j]))
        cols.append((f"{leg}_normal_force_n", series["normal"][:, i, j]))
        cols.append((f"{leg}_friction_force_n", series["friction"][:, i, j]))
    for j, name in enumerate(JOINT_NAMES):
        cols.append((f"{name}_position_rad", series["q"][:, i, j]))
        cols.append((f"{name}_reference_rad", series["q_ref"][:, i, j]))
        cols.append((f"{name}_effort_nm", series["tau"][:, i, j]))
        if "effort" in series:  # (series from before the servo models lack them)
            cols.append((f"{name}_reported_effort_nm", series["effort"][:, i, j]))
            cols.append((f"{name}_duty", series["duty"][:, i, j]))
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([name for name, _ in cols])
        data = np.column_stack([np.asarray(c, dtype=float) for _, c in cols])
        w.writerows(np.round(data, 9).tolist())
    return path
