"""What a campaign's landings say: outcome probabilities with intervals, the inputs that drive
each failure, the spread of the metrics, and the worst landings to replay. ROS-free.

Drivers: for each failure outcome, the inputs ranked by a first-order sensitivity index,
the share of the outcome indicator's variance that the input explains alone: the correlation
ratio eta^2 = sum_b n_b (mean_b - mean)^2 / sum (y - mean)^2 over bins b of the input (up to
DRIVER_BINS equal-count bins of a number, each value of a choice), adjusted for the part a
meaningless input would explain by chance with that many bins ((bins - 1) / (n - 1)) and
floored at 0. It is model-free (a failure that needs an input in the middle of its range
counts as much as one at an end) and needs nothing but the samples. `direction` says whether
the failure grows (+1) or falls (-1) with a number, or neither on the whole (None).
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rlg_sim.loop.landing import OUTCOMES
from rlg_sim.studies.batch_inputs import entry_values
from rlg_sim.studies.campaign import CONFIDENCE, CampaignResult, wilson

#: Bins of a numeric input in the sensitivity index and the failure-probability figure.
DRIVER_BINS = 10
#: Landings listed as the worst cases.
WORST_CASES = 10
#: The outcome that is a success; every other is a failure (no_touchdown included).
SUCCESS = "levelled"


def probabilities(result: CampaignResult) -> dict[str, dict[str, float]]:
    """{outcome: {p, ci_low, ci_high, count}} for every outcome in OUTCOMES (Wilson)."""
    n = result.samples
    counts = np.bincount(result.data["outcome"], minlength=len(OUTCOMES))
    p, lo, hi = wilson(counts, n)
    return {name: {"p": float(p[i]), "ci_low": float(lo[i]), "ci_high": float(hi[i]),
                   "count": int(counts[i])} for i, name in enumerate(OUTCOMES)}


def bin_labels(x: NDArray, bins: int = DRIVER_BINS) -> tuple[NDArray, list[Any]]:
    """Each sample's bin (n,) and the bins' labels: one bin per value of a choice (or of a
    number with at most `bins` values), else `bins` equal-count bins labelled by their
    centre (the median of the values in it)."""
    x = np.asarray(x)
    values = np.unique(x)
    if x.dtype.kind not in "fiu" or len(values) <= bins:
        b = np.searchsorted(values, x)
        return b, values.tolist()
    order = np.argsort(x, kind="stable")
    b = np.empty(len(x), dtype=int)
    b[order] = np.arange(len(x)) * bins // len(x)
    return b, [float(np.median(x[b == k])) for k in range(bins)]


def _eta2(x: NDArray, y: NDArray, bins: int) -> tuple[float, int]:
    """The raw correlation ratio of y on x's bins, and the number of bins."""
    var = float(np.sum((y - y.mean()) ** 2))
    b, labels = bin_labels(x, bins)
    k = len(labels)
    if len(y) < 3 or var == 0.0 or k < 2:
        return 0.0, k
    nb = np.bincount(b, minlength=k).astype(float)
    mb = np.bincount(b, weights=y, minlength=k) / np.maximum(nb, 1.0)
    return float(np.sum(nb * (mb - y.mean()) ** 2)) / var, k


def sensitivity(x: NDArray, y: NDArray, bins: int = DRIVER_BINS) -> float:
    """The adjusted correlation ratio of indicator y (n,) on input x (n,), in [0, 1]."""
    y = np.asarray(y, dtype=float)
    eta2, k = _eta2(x, y, bins)
    chance = (k - 1) / (len(y) - 1) if len(y) > 1 else 1.0
    return max(0.0, (eta2 - chance) / (1.0 - chance)) if chance < 1 else 0.0


def direction(x: NDArray, y: NDArray, bins: int = DRIVER_BINS) -> int | None:
    """+1 when failure y grows with number x, -1 when it falls, None when it does neither
    on the whole (a choice; no effect; or both ends of the range failing): the sign of the
    rank correlation r, given only when r^2 is at least half of the correlation ratio (the
    monotonic part carries most of the effect)."""
    x = np.asarray(x)
    y = np.asarray(y, dtype=float)
    if x.dtype.kind not in "fiu" or np.all(y == y[0]):
        return None
    rx = np.argsort(np.argsort(x, kind="stable"), kind="stable").astype(float)
    r = float(np.corrcoef(rx, y)[0, 1])
    eta2, _ = _eta2(x, y, bins)
    if not math.isfinite(r) or r == 0 or r * r < 0.5 * eta2:
        return None
    return 1 if r > 0 else -1


def failure_indicators(result: CampaignResult) -> dict[str, NDArray]:
    """{failure outcome that occurred: indicator (n,)}, plus "failed" (any but levelled)."""
    names = result.outcome_names()
    out = {name: names == name for name in OUTCOMES
           if name != SUCCESS and np.any(names == name)}
    if out:
        out["failed"] = names != SUCCESS
    return out


def drivers(result: CampaignResult) -> dict[str, list[dict[str, Any]]]:
    """{failure: [{key, index, direction}, ...] ranked by index, most influential first}."""
    keys = [d.key for d in result.campaign.spec.varying]
    out = {}
    for name, y in failure_indicators(result).items():
        ranked = [{"key": k, "index": round(sensitivity(result.data[k], y), 4),
                   "direction": direction(result.data[k], y)} for k in keys]
        ranked.sort(key=lambda r: -r["index"])
        out[name] = ranked
    return out


def _quantiles(x: NDArray) -> dict[str, float | None]:
    x = x[np.isfinite(x)]
    if not len(x):
        return {"n": 0, "p05": None, "median": None, "p95": None, "max": None}
    q = np.quantile(x, [0.05, 0.5, 0.95])
    return {"n": int(len(x)), "p05": float(q[0]), "median": float(q[1]), "p95": float(q[2]),
            "max": float(x.max())}


def distributions(result: CampaignResult) -> dict[str, dict[str, float | None]]:
    """Spread of the settle time [s] (levelled landings), the largest |roll| [deg] and the
    peak joint torque [N m] (landings that touched down): n, 5 %, median, 95 %, max."""
    d, names = result.data, result.outcome_names()
    touched = names != "no_touchdown"
    return {
        "level_settle_s": _quantiles(d["level_settle_s"][names == SUCCESS]),
        "max_abs_roll_deg": _quantiles(np.degrees(d["max_abs_roll_rad"][touched])),
        "peak_joint_torque_nm": _quantiles(d["peak_joint_torque_nm"][touched]),
    }


def replay_command(result: CampaignResult, i: int, config: str | None) -> str:
    """The `rlg sim` command that lands sample row i again, alone (on the true roll)."""
    c = result.campaign
    parts = ["rlg", "sim", "--true-roll"]
    if config:
        parts += ["--config", config]
    parts += ["--duration", repr(c.duration_s)]
    row = {d.key: result.data[d.key][i:i + 1] for d in c.spec.varying}
    # with what the values imply (the dynamic friction of a sampled static one)
    row = {k: v[0].item() for k, v in entry_values(c.params, row).items()}
    for key, value in {**c.fixed, **row}.items():
        parts += ["--set", f"{key}={value!r}" if isinstance(value, float) else f"{key}={value}"]
    return " ".join(shlex.quote(p) for p in parts)


def worst_cases(result: CampaignResult, config: str | None = None,
                count: int = WORST_CASES) -> list[dict[str, Any]]:
    """The worst landings: failures first (in OUTCOMES' order, tip-over before slid...),
    then by largest |roll|; each with its inputs and the command that replays it."""
    d = result.data
    roll = np.nan_to_num(d["max_abs_roll_rad"], nan=0.0)
    severity = np.where(result.outcome_names() == SUCCESS, len(OUTCOMES), d["outcome"])
    order = np.lexsort((-roll, severity))[:count]
    keys = [dist.key for dist in result.campaign.spec.varying]
    return [{"sample": int(d["index"][i]), "outcome": OUTCOMES[int(d["outcome"][i])],
             "max_abs_roll_deg": round(math.degrees(roll[i]), 3),
             "inputs": {k: d[k][i].item() for k in keys},
             "replay": replay_command(result, int(i), config)} for i in order]


def failure_curves(result: CampaignResult, key: str) -> dict[str, Any]:
    """P(failure) per bin of input `key`: {"labels", "n", and per failure name (p, lo, hi)}."""
    b, labels = bin_labels(result.data[key])
    nb = np.bincount(b, minlength=len(labels))
    out: dict[str, Any] = {"labels": labels, "n": nb.tolist(), "curves": {}}
    for name, y in failure_indicators(result).items():
        k = np.bincount(b, weights=y.astype(float), minlength=len(labels))
        p, lo, hi = zip(*(tuple(float(v) for v in wilson(kk, int(n)))
                          for kk, n in zip(k, nb, strict=True)), strict=True)
        out["curves"][name] = {"p": list(p), "ci_low": list(lo), "ci_high": list(hi)}
    return out


def report(result: CampaignResult, config: str | None = None) -> dict[str, Any]:
    """The campaign's JSON report (what `rlg campaign --json` prints)."""
    c = result.campaign
    return {
        "samples": result.samples,
        "samples_asked": c.samples,
        "seed": c.seed,
        "method": c.method,
        "duration_s": c.duration_s,
        "confidence": CONFIDENCE,
        "probabilities": probabilities(result),
        "drivers": drivers(result),
        "distributions": distributions(result),
        "worst_cases": worst_cases(result, config),
        "inputs": {d.key: d.describe() for d in c.spec.distributions},
        "stopped_early": result.stopped_early,
        "chunks_run": result.chunks_run,
        "chunks_loaded": result.chunks_loaded,
        "ran_on": result.where,
        "wall_s": round(result.wall_s, 3),
        "landings_run": result.landings_run,
        "landings_per_s": round(result.landings_run / result.wall_s, 1)
        if result.wall_s > 0 and result.landings_run else None,
    }


def samples_table(result: CampaignResult) -> tuple[list[str], Sequence[Sequence[Any]]]:
    """Header and rows of samples.csv: index, the inputs, the outcome and the metrics."""
    d = result.data
    keys = [dist.key for dist in result.campaign.spec.varying]
    header = ["index", *keys, "outcome", "touchdown_s", "level_settle_s", "max_abs_roll_rad",
              "peak_joint_torque_nm"]
    names = result.outcome_names()
    cols = [d["index"], *(d[k] for k in keys), names, d["touchdown_s"], d["level_settle_s"],
            d["max_abs_roll_rad"], d["peak_joint_torque_nm"]]
    return header, list(zip(*(c.tolist() for c in cols), strict=True))
