"""A campaign's figures and tables: failure probability against each input, the spread of
the metrics, samples.csv and report.json.

One panel per varying input: the probability of each failure outcome (and of any failure)
in each bin of the input (rlg_sim.studies.campaign_stats.failure_curves: up to 10 equal-count bins
of a number, one per value of a choice), with its Wilson interval as error bars.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from rlg_sim.studies.campaign import CampaignResult
from rlg_sim.studies.campaign_stats import failure_curves, samples_table


def write_failure_figure(result: CampaignResult, path: Path) -> Path:
    """failure_vs_inputs.png: P(failure) per bin of every varying input."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [d.key for d in result.campaign.spec.varying]
    cols = min(3, len(keys))
    rows = math.ceil(len(keys) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax in axes.flat[len(keys):]:
        ax.set_visible(False)
    for ax, key in zip(axes.flat, keys, strict=False):
        fc = failure_curves(result, key)
        labels = fc["labels"]
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in labels)
        x = labels if numeric else list(range(len(labels)))
        for name, cur in fc["curves"].items():
            lo = [p - a for p, a in zip(cur["p"], cur["ci_low"], strict=True)]
            hi = [b - p for p, b in zip(cur["p"], cur["ci_high"], strict=True)]
            style = dict(color="black", lw=2.0) if name == "failed" else dict(lw=1.0)
            ax.errorbar(x, cur["p"], yerr=[lo, hi], marker="o", ms=3, capsize=2,
                        label="any failure" if name == "failed" else name, **style)
        if not numeric:
            ax.set_xticks(x, [str(v) for v in labels])
        ax.set_xlabel(key)
        ax.set_ylabel("probability")
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{result.samples} landings: failure probability per input bin "
                 "(95 % Wilson intervals)", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    handles, names = axes.flat[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, names, loc="lower center", ncol=min(len(names), 5), fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_distribution_figure(result: CampaignResult, path: Path) -> Path:
    """distributions.png: histograms of the settle time [s] (levelled landings), the largest
    |roll| [deg] and the peak joint torque [N m] (landings that touched down), each with its
    median and 95th percentile marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    d, names = result.data, result.outcome_names()
    touched = names != "no_touchdown"
    panels = (("settle time after touchdown [s] (levelled)",
               d["level_settle_s"][names == "levelled"]),
              ("largest |roll| [deg]", np.degrees(d["max_abs_roll_rad"][touched])),
              ("peak joint torque [N m]", d["peak_joint_torque_nm"][touched]))
    fig, axes = plt.subplots(1, 3, figsize=(12.6, 3.4))
    for ax, (label, x) in zip(axes, panels, strict=True):
        x = x[np.isfinite(x)]
        if len(x):
            # the bulk, not the tail: a tipped gear's 200 degrees would squash the rest
            hi = float(np.quantile(x, 0.995))
            ax.hist(np.minimum(x, hi), bins=40, range=(float(x.min()), hi or 1.0),
                    color="0.6")
            for q, style in ((0.5, "-"), (0.95, "--")):
                ax.axvline(float(np.quantile(x, q)), color="black", ls=style, lw=1,
                           label=f"{int(q * 100)} %: {np.quantile(x, q):.3g}")
            ax.legend(fontsize=8)
        ax.set_xlabel(label)
        ax.set_ylabel("landings")
    fig.suptitle(f"{result.samples} landings: spread of the metrics (values beyond the "
                 "99.5th percentile in the last bin)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_outputs(result: CampaignResult, report: dict[str, Any], out_dir: Path) -> list[Path]:
    """samples.csv, report.json, failure_vs_inputs.png and distributions.png in out_dir; the
    paths written."""
    header, rows = samples_table(result)
    samples = out_dir / "samples.csv"
    with samples.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    rep = out_dir / "report.json"
    rep.write_text(json.dumps(report, indent=1) + "\n")
    return [samples, rep, write_failure_figure(result, out_dir / "failure_vs_inputs.png"),
            write_distribution_figure(result, out_dir / "distributions.png")]
