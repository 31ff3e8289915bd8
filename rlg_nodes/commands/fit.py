"""`rlg fit`: calibrate the model's parameters against recorded landings.

The command reads the landings (bags, `rlg sim --out` and `rlg launch ... --out` run
directories) as the prototype records them, calls rlg_sim.studies.fit.fit and writes what it found:
a table (or `--json`), and with `--out` the calibrated parameter file, fit.json and Figures
5-7 of each landing with the model before and after. ROS-free (bags are read with rosbags).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from .plot import INPUT_HELP

#: The topics a bag must have: what the prototype records (never sim/*); the roll may come
#: as imu/roll instead of imu/data.
NEEDED_TOPICS = ("joint_states", "imu/data", "touchdown")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fit", help="calibrate model parameters against recorded landings",
        description="Fit parameter-file keys so that the simulated landing matches recorded "
        "ones: the IMU's roll, the joint positions and the servos' efforts (what the "
        "prototype records; never sim/*), aligned at the detected touchdown and weighed by "
        "each signal's noise. Candidates run as one batch through the `rlg sim` loop on "
        "the true roll (scipy differential_evolution, vectorised, then least_squares).")
    p.add_argument("inputs", type=Path, nargs="+", metavar="DATA", help=INPUT_HELP)
    p.add_argument("--params", required=True, metavar="KEY[,KEY...]",
                   help="dotted keys to fit, e.g. ground.stiffness_n_m,ground.damping_n_s_m; "
                   "KEY=LO:HI sets the search bounds (default: around the initial value, "
                   "inside the parameter table's range)")
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file to start from (default: the package's)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write calibrated.yaml, fit.json and Figures 5-7 (before/after)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--window", default="-0.05:1.0", metavar="START:END",
                   help="the samples compared, in s from the detected touchdown "
                   "(default -0.05:1.0; a negative start as --window=-0.1:0.5)")
    p.add_argument("--seed", type=int, default=0, help="the search's random seed")
    p.add_argument("--maxiter", type=int, default=16,
                   help="generations of differential evolution (default 16)")
    p.add_argument("--imu-runs", type=int, default=3, metavar="N",
                   help="IMU chains (emulated MPU-6050 and filter in the loop, each its own "
                   "noise and sampling phase) the fit finishes on, as the recorded level "
                   "controller acted on the estimate (default 3; 0: the true roll only)")
    p.set_defaults(func=run)


def _bag_dir_readable(bag: Path, tmp: Path, notes: list[str]) -> Path:
    """The bag to read: `bag` itself, or, when it is truncated (its recorder died), a
    repaired copy of its readable part in tmp (the original is not touched)."""
    from rlg_nodes.bags import BagError, bag_info, repair

    try:
        bag_info(bag)
        return bag
    except BagError:
        pass
    mcaps = sorted(bag.glob("*.mcap"))
    if len(mcaps) != 1:
        raise BagError(f"{bag}: not a readable bag (expected one .mcap file, found "
                       f"{len(mcaps)})")
    copy = tmp / f"{len(list(tmp.iterdir()))}_{bag.name}"
    copy.mkdir()
    shutil.copy2(mcaps[0], copy / mcaps[0].name)
    try:
        report = repair(copy, keep_damaged=False)
    except BagError as exc:
        raise BagError(f"{bag}: truncated bag with nothing readable in it "
                       f"({str(exc).split(': ', 1)[-1]})") from None
    n = sum(report.counts.values())
    notes.append(f"{bag}: truncated bag, read as far as it is readable ({n} messages, "
                 f"{(report.end_ns - report.start_ns) * 1e-9:.2f} s)")
    return copy


def touchdown_detector_of(config: Path | None, params: Any) -> tuple[Any, tuple[int, ...], float]:
    """The detector read_recorded finds a landing's touchdown with: (params.touchdown, the
    watched joints, the baseline's time constant [s]) from `config`'s touchdown_detector
    section (the package's file when None), as the node runs it."""
    from rlg_nodes.ros.node_params import section_values

    td_node = section_values(config, "touchdown_detector")
    return (params.touchdown, (0, 1) if td_node["watch_knees"] else (0,),
            td_node["baseline_tau_s"])


def read_recorded(path: Path, label: str, leg: Any, tmp: Path, notes: list[str],
                  detector: tuple[Any, tuple[int, ...], float] | None = None):
    """One input as an rlg_sim.studies.fit.RecordedLanding: only what the prototype records.

    A bag: imu/data (or imu/roll), joint_states and touchdown (BagError naming the missing
    ones); a run directory of `rlg sim --out`: its measured roll (roll_measured_rad), joint
    positions and reported efforts, and its scenario from its params.yaml. BagError when it
    has no detected touchdown. detector: (TouchdownParams, watched joints, baseline time
    constant [s]) to find the touchdown again on the recorded efforts
    (rlg_sim.model.touchdown.first_touchdown), as the fit's model finds its own: a bag's
    `touchdown` message is timed by when it reached the recorder, which a loaded machine
    delays, and a run marks the period after the decision; the sample decided on is not.
    """
    from rlg_nodes.bags import BagError, bag_info, classify, read_landing
    from rlg_nodes.bags.comparing import aligned, to_trace
    from rlg_nodes.bags.reading import _suffix_match
    from rlg_nodes.bags.runs import read_run_csv, run_params_file
    from rlg_sim.params.params import load_params
    from rlg_sim.studies.fit import SCENARIO_KEYS, RecordedLanding, value_of

    landing = classify(path)
    scenario: dict[str, float] = {}
    own = run_params_file(landing)
    if own is not None:
        own_params = load_params(own)
        scenario = {k: float(value_of(own_params, k)) for k in SCENARIO_KEYS}
    if landing.kind == "sim_run":
        trace = read_run_csv(landing.source, label, roll_source="imu")
        no_td = f"{path}: no touchdown detected (the level controller never switched on)"
    else:
        bag = _bag_dir_readable(landing.source, tmp, notes)
        topics = bag_info(bag).topics
        have = [c for c in NEEDED_TOPICS if any(_suffix_match(t, c) for t in topics)]
        if "imu/data" not in have and any(_suffix_match(t, "imu/roll") for t in topics):
            have.append("imu/data")
        missing = [c for c in NEEDED_TOPICS if c not in have]
        if missing:
            raise BagError(f"{path}: the bag lacks {', '.join(missing)} (a fit needs "
                           f"{', '.join(NEEDED_TOPICS)}, imu/roll for imu/data)")
        trace = to_trace(read_landing(bag, leg=leg, roll_source="imu"), label, align=False)
        no_td = f"{path}: no touchdown in the bag (touchdown never true)"
    if detector is not None and trace.touchdown_s is not None:
        from rlg_sim.model.touchdown import first_touchdown

        # (a run marks the period its level controller switched on, one after the decision)
        again = first_touchdown(trace.t, trace.tau, *detector)
        if again is not None:
            trace.touchdown_s = again
    trace = aligned(trace, no_td)
    return RecordedLanding(label, trace.t, trace.roll, trace.q, trace.tau, scenario)


def _model_trace(params, values: dict[str, float], landing, label: str, sensor=None):
    """Trace of the model's landing (rlg sim's recorded loop, on `sensor`'s roll, as the
    fit finished, or None: on the true roll) with `values` and the landing's scenario,
    aligned at its detected touchdown; its roll is the one the controller saw, as a
    recording's; None if it never touches."""
    import numpy as np

    from rlg_sim.loop.landing import run_landing
    from rlg_sim.model.plant import Plant
    from rlg_sim.studies.fit import model_inputs, model_touchdown
    from rlg_sim.views.figures import trace_from_series

    own = {k: v for k, v in landing.scenario.items() if k not in values}
    prm, cond = model_inputs(params, {**own, **values})
    run = run_landing(prm, record=True, conditions=cond, roll_sensor=sensor)
    # aligned as the fit aligns it against this recording
    td = float(model_touchdown(Plant(prm, conditions=cond), run.series,
                               landing.sample_interval_s)[0])
    if not np.isfinite(td):
        return None
    series = dict(run.series)
    series["tau"] = series["effort"]
    series["roll"] = series["roll_measured"]
    tr = trace_from_series(series, label, td)
    tr.t = tr.t - td
    tr.touchdown_s = 0.0
    return tr


def _write_out(out: Path, result, params, config: Path, landings, traces, data_names,
               doc: dict, sensor=None) -> list[Path]:
    """calibrated.yaml (the file with the fitted values, each marked), fit.json and
    Figures 5-7 per landing (recorded, model before, model after; the model on a fresh
    sensor() roll when given, else on the true roll)."""
    from rlg_sim.params.config_edit import set_values
    from rlg_sim.params.param_table import MODEL
    from rlg_sim.params.params import load_params
    from rlg_sim.studies.batch_inputs import entry_values
    from rlg_sim.studies.fit import SERVO_SLOPES, file_value, value_of
    from rlg_sim.views.figures import TIME_FROM_TOUCHDOWN, write_figures

    out.mkdir(parents=True, exist_ok=True)
    fitted = doc["fitted"]
    section_of = {key: section for (section, key) in MODEL}
    text = config.read_text()
    note = f"fitted by rlg fit from {', '.join(data_names)}"
    by_section: dict[str, dict[str, float]] = {}
    for key, value in fitted.items():
        # (a compliance slope goes in as the register of its nearest step)
        held = file_value(key, value)
        by_section.setdefault(section_of[key], {})[key] = (
            held if isinstance(held, int) else float(f"{held:.6g}"))
    for section, values in by_section.items():
        text = set_values(text, section, values, note=note)
    # what the fitted values imply, as the model ran them (a static friction alone: the
    # dynamic one at the file's ratio), so that the file holds the landing that was fitted
    implied = entry_values(params, {k: [v] for k, v in fitted.items() if k not in SERVO_SLOPES})
    for key, value in implied.items():
        if key not in fitted and float(value[0]) != float(value_of(params, key)):
            text = set_values(text, section_of[key], {key: float(f"{float(value[0]):.6g}")},
                              note=f"implied by the fitted values ({note})")
    cal = out / "calibrated.yaml"
    cal.write_text(text)
    load_params(cal)  # the file loads as it is written
    (out / "fit.json").write_text(json.dumps(doc, indent=1) + "\n")
    files = [cal, out / "fit.json"]
    initial = doc["initial"]
    for k, (lnd, trace) in enumerate(zip(landings, traces, strict=True)):
        overlay = [trace]
        for name, values in (("model before", initial), ("model after", fitted)):
            tr = _model_trace(params, values, lnd, name,
                              None if sensor is None else sensor())
            if tr is not None:
                overlay.append(tr)
        where = out if len(landings) == 1 else out / f"{k + 1}_{lnd.label.replace('/', '_')}"
        files += write_figures(overlay, where, xlabel=TIME_FROM_TOUCHDOWN)
    return files


def _print_table(doc: dict, result) -> None:
    print(f"fitted {len(doc['fitted'])} key(s) on {doc['landings']} landing(s): "
          f"{doc['evaluations']} evaluations in {doc['wall_s']:.1f} s")
    w = max(len(k) for k in doc["fitted"])
    print(f"{'key':{w}s}  {'initial':>12s}  {'fitted':>12s}  uncertainty (1 sigma)")
    for key, value in doc["fitted"].items():
        u = doc["uncertainty"][key]
        unc = f"+- {u:.3g}" if doc["identifiable"][key] else "not identifiable"
        print(f"{key:{w}s}  {doc['initial'][key]:12.6g}  {value:12.6g}  {unc}")
    print(f"{'signal (RMS residual)':22s}  {'before':>10s}  {'after':>10s}")
    for name, before in doc["rms_before"].items():
        print(f"{name:22s}  {before:10.4g}  {doc['rms_after'][name]:10.4g}")


class _Progress:
    """rlg sweep's bar, labelled with the fit's stage."""

    def __init__(self) -> None:
        from .sweep import ProgressBar

        self.bar = ProgressBar(1, unit=None)

    def __call__(self, fraction: float, stage: str) -> None:
        self.bar(fraction)

    def close(self) -> None:
        self.bar.close()


def run(args: argparse.Namespace) -> int:
    from rlg_nodes.bags import BagError, default_labels
    from rlg_nodes.bags.runs import classify
    from rlg_nodes.ros.node_params import load_model_params
    from rlg_sim.params.config import ConfigError, default_config_path
    from rlg_sim.studies.fit import FitError, fit, parse_keys, parse_window

    def fail(msg: str) -> int:
        print(f"rlg fit: {msg}", file=sys.stderr)
        return 2

    try:
        params = load_model_params(args.config)
        keys = parse_keys([s for s in args.params.split(",") if s.strip()], params)
        window = parse_window(args.window)
        if args.maxiter < 1:
            raise FitError(f"--maxiter {args.maxiter}: expected at least 1")
        if args.imu_runs < 0:
            raise FitError(f"--imu-runs {args.imu_runs}: expected 0 or more")
        inputs = [classify(p) for p in args.inputs]
    except (ConfigError, FitError, BagError) as exc:
        return fail(str(exc))
    detector = touchdown_detector_of(args.config, params)
    labels = default_labels(inputs)
    notes: list[str] = []
    landings, traces_in, names = [], [], []
    with tempfile.TemporaryDirectory(prefix="rlg_fit_") as tmp:
        for path, label in zip(args.inputs, labels, strict=True):
            try:
                landings.append(read_recorded(path, label, params.leg, Path(tmp), notes,
                                              detector))
                names.append(str(path))
            except BagError as exc:
                if "no touchdown" in str(exc):
                    notes.append(f"left out {exc}")
                    continue
                return fail(str(exc))
    for n in notes:
        print(f"rlg fit: note: {n}", file=sys.stderr)
    if not landings:
        return fail("no landing with a detected touchdown to fit")
    from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config

    try:
        options = imu_options_from_config(None if args.config is None else str(args.config))
    except ConfigError as exc:
        return fail(str(exc))

    def imu_sensor(i: int, phase: float) -> ImuRollSensor:
        # the IMU chain the fit finishes on; its own noise seeds, not `rlg sim`'s default 0
        # (a run's recording would otherwise be replayed exactly)
        return ImuRollSensor(seed=1000 * (args.seed + 1) + i, phase=phase, **options)

    progress = _Progress()
    try:
        result = fit(landings, params, keys, window=window, seed=args.seed,
                     maxiter=args.maxiter, imu_sensor=imu_sensor if args.imu_runs else None,
                     imu_runs=args.imu_runs, progress=progress)
    except FitError as exc:
        return fail(str(exc))
    finally:
        progress.close()
    doc = result.as_json()
    if args.out is not None:
        from rlg_sim.views.figures import Trace

        full = {**doc, "data": names, "window_s": list(window),
                "noise_scales": result.problem.scales, "notes": notes,
                "roll_source_model": (f"true roll (compiled loop), then {args.imu_runs} IMU "
                                      "chains" if args.imu_runs else
                                      "true roll (compiled loop)"),
                "alignment_s": [float(a) for a in result.alignment_s]}
        for lnd in landings:
            traces_in.append(_recorded_trace(lnd, params, Trace))
        config = args.config if args.config is not None else default_config_path()
        try:
            files = _write_out(args.out, result, params, Path(config), landings, traces_in,
                               names, full, (lambda: imu_sensor(0, 0.0)) if args.imu_runs
                               else None)
        except (OSError, ConfigError) as exc:
            return fail(f"{args.out}: {exc}")
    if args.json:
        print(json.dumps(doc))
    else:
        _print_table(doc, result)
        for f in files if args.out is not None else []:
            print(f"wrote {f}")
    return 0


def _recorded_trace(lnd, params, trace_cls):
    """A RecordedLanding as a Trace for the figures (its leg lengths from its joints)."""
    import numpy as np

    from rlg_sim.loop.metrics import leg_vertical_length

    n = len(lnd.t)
    return trace_cls(label=f"{lnd.label} (recorded)", t=lnd.t, roll=lnd.roll,
                     leg_length=leg_vertical_length(lnd.q.reshape(n, 2, 2), params.leg),
                     q=lnd.q, tau=lnd.effort, lc_active=np.asarray(lnd.t >= 0),
                     touchdown_s=0.0)

