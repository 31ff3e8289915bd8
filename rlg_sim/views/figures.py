"""The paper's Figures 5-7 and the CSV time series of a landing.

One function per figure, each taking Traces (plain arrays), so the same code draws a simulated
run (`rlg sim --out`) and landings read back from bags or run directories (`rlg plot`).
write_csv writes a run's series as landing.csv, read_csv reads it back. matplotlib is imported
inside the functions (Agg backend) so importing this module stays cheap.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rlg_sim.model.plant_arrays import JOINT_NAMES, LEGS


@dataclass
class Trace:
    """One landing's signals for plotting, all sampled at the times t [s].

    roll [rad] (n,), leg_length [m] (n, 2) left/right, q [rad] (n, 4) and tau [N m] (n, 4)
    in JOINT_NAMES order, lc_active (n,) bool; touchdown_s the first contact time.
    What only a simulation knows, None where the landing does not have it (a prototype's
    bag): base_xy [m] (n, 2), the base's centre in the planar world (x right, y up); normal
    and friction [N] (n, 2) left/right, each foot's ground force in its ground frame
    (normal along the local ground normal, friction along the ground toward +x), as
    rlg_sim.model.contact computes them. `rlg animate` draws them; the figures do not use them.
    """

    label: str
    t: NDArray
    roll: NDArray
    leg_length: NDArray
    q: NDArray
    tau: NDArray
    lc_active: NDArray
    touchdown_s: float | None = None
    base_xy: NDArray | None = None
    normal: NDArray | None = None
    friction: NDArray | None = None


def trace_from_series(series: Mapping[str, NDArray], label: str, touchdown_s: float | None,
                      i: int = 0) -> Trace:
    """The Trace of batch entry i of a recorded run (rlg_sim.loop.landing, or read_csv)."""
    base = series.get("base")
    return Trace(
        label=label,
        t=series["t"],
        roll=series["roll"][:, i],
        leg_length=series["leg_length"][:, i],
        q=series["q"][:, i],
        tau=series["tau"][:, i],
        lc_active=series["lc_active"][:, i],
        touchdown_s=touchdown_s,
        base_xy=None if base is None else np.stack([base[:, i].real, base[:, i].imag], -1),
        normal=series["normal"][:, i] if "normal" in series else None,
        friction=series["friction"][:, i] if "friction" in series else None,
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


#: landing.csv's columns in file order: (column, series key, index or None). The index picks
#: the leg (LEGS order) or joint (JOINT_NAMES order) of a per-leg or per-joint series; the
#: base position, x + 1j y in the series, is two columns (index 0: x, 1: y). write_csv writes
#: them and read_csv reads them back, so the names exist once. effort is what the servos
#: report (tau, the joint torque, for the PID servos), duty their PWM duty.
CSV_COLUMNS: tuple[tuple[str, str, int | None], ...] = (
    ("t_s", "t", None),
    ("roll_rad", "roll", None),
    ("roll_measured_rad", "roll_measured", None),
    ("lc_active", "lc_active", None),
    ("height_change_m", "y_inc", None),
    ("base_x_m", "base", 0),
    ("base_y_m", "base", 1),
    ("thrust_n", "thrust", None),
    *((f"{leg}_{what}", key, j) for j, leg in enumerate(LEGS)
      for key, what in (("leg_length", "leg_length_m"), ("normal", "normal_force_n"),
                        ("friction", "friction_force_n"))),
    *((f"{name}_{what}", key, j) for j, name in enumerate(JOINT_NAMES)
      for key, what in (("q", "position_rad"), ("q_ref", "reference_rad"),
                        ("tau", "effort_nm"), ("effort", "reported_effort_nm"),
                        ("duty", "duty"))),
)

#: Series of CSV_COLUMNS that series (and CSVs) from before the servo models lack: written
#: when the series has them, read when the file has them.
CSV_OPTIONAL = frozenset({"effort", "duty"})


def _csv_column(series: Mapping[str, NDArray], key: str, j: int | None, i: int) -> NDArray:
    """One column of CSV_COLUMNS from batch entry i of the series."""
    if key == "t":  # the one series without a batch axis
        return series["t"]
    x = series[key][:, i]
    if key == "base":
        return x.real if j == 0 else x.imag
    return x if j is None else x[:, j]


def write_csv(series: Mapping[str, NDArray], path: Path, i: int = 0) -> Path:
    """Time series of batch entry i as CSV (CSV_COLUMNS), SI units and radians, one row per
    control step."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        cols = [c for c in CSV_COLUMNS if c[1] not in CSV_OPTIONAL or c[1] in series]
        w.writerow([name for name, _, _ in cols])
        data = np.column_stack([np.asarray(_csv_column(series, key, j, i), dtype=float)
                                for _, key, j in cols])
        w.writerows(np.round(data, 9).tolist())
    return path


def read_csv(path: Path) -> dict[str, NDArray]:
    """The series write_csv wrote to `path`, as one batch entry (batch axis of 1).

    "t" [s] (n,); the others (n, 1, ...) as rlg_sim.loop.landing records them: roll,
    roll_measured [rad], lc_active (bool), y_inc [m], base [m] (complex x + 1j y), thrust
    [N], leg_length [m], normal and friction [N] (n, 1, 2), q, q_ref [rad], tau and effort
    [N m] and duty (n, 1, 4); effort and duty only when the file has them (CSV_OPTIONAL).
    ValueError, naming the file, for a file that is not such a CSV.
    """
    with path.open(newline="") as fh:
        header = next(csv.reader(fh), [])
    where = {name: k for k, name in enumerate(header)}
    missing = [name for name, key, _ in CSV_COLUMNS
               if name not in where and key not in CSV_OPTIONAL]
    if missing:
        raise ValueError(f"{path}: not a landing CSV of `rlg sim --out`, it has no column "
                         f"{', '.join(missing[:3])}{' ...' if len(missing) > 3 else ''}")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:  # a short row, text in a number column
        raise ValueError(f"{path}: cannot read the rows: {exc}") from exc
    if data.size == 0:
        raise ValueError(f"{path}: no rows under the header, the run recorded nothing")
    if data.shape[1] != len(header):
        raise ValueError(f"{path}: rows of {data.shape[1]} values under {len(header)} columns")
    parts: dict[str, dict[int | None, NDArray]] = {}
    absent = {key for name, key, _ in CSV_COLUMNS if name not in where}  # optional ones only
    for name, key, j in CSV_COLUMNS:
        if key not in absent:
            parts.setdefault(key, {})[j] = data[:, where[name]]
    out: dict[str, NDArray] = {}
    for key, cols in parts.items():
        if key == "t":
            out[key] = cols[None]
        elif key == "base":
            out[key] = (cols[0] + 1j * cols[1])[:, None]
        elif None in cols:
            out[key] = cols[None][:, None]
        else:
            out[key] = np.column_stack([cols[j] for j in sorted(cols)])[:, None]
    out["lc_active"] = out["lc_active"] > 0.5
    return out
