"""The landings `rlg plot` and `rlg compare` take: bags and run directories, read as Traces.

An input is one of three kinds (:func:`classify`):

- ``"bag"``: a rosbag2 directory (``metadata.yaml`` or an ``.mcap`` file), read by
  :func:`.reading.read_landing`;
- ``"sim_run"``: an ``rlg sim --out`` directory, its ``landing.csv`` read by
  :func:`rlg_sim.views.figures.read_csv` (:func:`read_run_csv`);
- ``"launch_run"``: an ``rlg launch ... --out`` directory, its bag ``bag/`` read as a bag.

Both readers end in the same Trace, aligned by the same :func:`.comparing.aligned` at the
detected touchdown: in a bag the first true ``touchdown`` (the detector's decision), in a
run the end of the first period the level controller is on (it switches on in the period
the detector fires), so a run and a bag of the same landing line up at the same event.
:func:`default_labels` names the inputs for legends and verdicts. Times in seconds, angles
radians, lengths metres, efforts N m. No ROS here: bags are read with rosbags.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rlg_sim.params.params import Params
from rlg_sim.views.figures import Trace, read_csv, trace_from_series

from .comparing import aligned, to_trace
from .format import BagError
from .reading import read_landing

#: The file an `rlg sim --out` run directory holds its series in, and the bag directory an
#: `rlg launch ... --out` one records into.
RUN_CSV = "landing.csv"
RUN_BAG = "bag"

#: What an input may be, said in the error for one that is none of them.
EXPECTED = ("expected a bag directory (metadata.yaml and an .mcap file) or a run directory "
            f"holding {RUN_CSV} (rlg sim --out) or {RUN_BAG}/ (rlg launch ... --out)")

#: Which column of landing.csv is the roll, per roll source: the true roll (what sim/roll
#: carries in a bag) or the controller's estimate (what imu/data carries).
_RUN_ROLL = {"auto": "roll", "sim": "roll", "imu": "roll_measured"}


class InputError(BagError):
    """An input of `rlg plot` / `rlg compare` is no landing, or a run directory cannot be
    read; the message (one line) names the path and what was expected."""


@dataclass(frozen=True)
class LandingInput:
    """One input, classified: the path given, its kind ("bag", "sim_run", "launch_run"), the
    bag directory or landing.csv to read, and the directory its default label is named
    after (the run directory for a run or a bag called `bag` inside one, else the bag)."""

    path: Path
    kind: str
    source: Path
    named_after: Path


def classify(path: Path) -> LandingInput:
    """What the directory at `path` holds; InputError when none of the three kinds.

    A directory with a bag's own files is a bag even when it has other files too; a run
    directory is recognised by landing.csv first, then by bag/.
    """
    path = Path(path)
    if not path.is_dir():
        why = "a file" if path.exists() else "does not exist"
        raise InputError(f"{path}: not a bag directory or run directory ({why}); {EXPECTED}")
    if (path / "metadata.yaml").exists() or any(path.glob("*.mcap")):
        # A torn bag (no metadata.yaml) is still a bag: read_landing says how to repair it.
        named_after = path.parent if path.name == RUN_BAG else path
        return LandingInput(path, "bag", path, named_after)
    if (path / RUN_CSV).is_file():
        return LandingInput(path, "sim_run", path / RUN_CSV, path)
    if (path / RUN_BAG).is_dir():
        return LandingInput(path, "launch_run", path / RUN_BAG, path)
    raise InputError(f"{path}: not a bag directory or run directory (no metadata.yaml, "
                     f"{RUN_CSV} or {RUN_BAG}/ in it); {EXPECTED}")


#: The parameter file a run directory keeps of the gear and scenario it ran (written by
#: `rlg sim --out`, rlg_sim.params.params.save_params); runs from before it have none.
RUN_PARAMS = "params.yaml"


def run_params_file(landing: LandingInput) -> Path | None:
    """The run's own parameter file (RUN_PARAMS in its run directory), None when the input
    has none (a bag given on its own, a run from before the file, a prototype's bag)."""
    if landing.kind == "bag" and landing.named_after == landing.path:
        return None
    path = landing.named_after / RUN_PARAMS
    return path if path.is_file() else None


def read_run_csv(csv_path: Path, label: str, roll_source: str = "auto") -> Trace:
    """The Trace of an `rlg sim --out` run from its landing.csv, on the run's clock [s].

    roll_source: "sim" or "auto" the true roll, "imu" the controller's estimate (as
    read_landing takes them from a bag). The efforts [N m] are what the servos report (the
    CSV's reported effort; its joint torque in a CSV from before the servo models), as in a
    bag's joint_states. The leg lengths are the run's own (its
    rlg_sim.loop.metrics.leg_vertical_length, written to the CSV with the run's leg), so they do
    not depend on the parameter file given to `rlg plot`. touchdown_s is the detected
    touchdown: the end of the first control period with the level controller on (None
    when it never switched on).
    """
    try:
        series = read_csv(Path(csv_path))
    except ValueError as exc:  # its message names the file and what is wrong with it
        raise InputError(str(exc)) from exc
    except OSError as exc:
        raise InputError(f"{csv_path}: cannot read: {exc.strerror or exc}") from exc
    try:
        series["roll"] = series[_RUN_ROLL[roll_source]]
    except KeyError:
        raise InputError(f"roll source {roll_source!r}: expected auto, sim or imu") from None
    # The efforts a bag holds are what the servos report (joint_states), so a run's are too
    # where it has them (the AX-18A's load register; the PID servos report tau itself).
    series["tau"] = series.get("effort", series["tau"])
    on = np.flatnonzero(series["lc_active"][:, 0])
    touchdown_s = float(series["t"][on[0]]) if len(on) else None
    return trace_from_series(series, label, touchdown_s)


def read_input(landing: LandingInput, label: str, *, align: bool = True, leg=None,
               roll_source: str = "auto") -> Trace:
    """The Trace of one classified input; aligned at the detected touchdown (t = 0) when
    `align`. leg: the LegParams for a bag's forward kinematics (a run has its own)."""
    if landing.kind == "sim_run":
        trace = read_run_csv(landing.source, label, roll_source)
        if not align:
            return trace
        return aligned(trace, f"{landing.source}: the level controller never switched on "
                       "in the run (no touchdown detected)")
    return to_trace(read_landing(landing.source, leg=leg, roll_source=roll_source), label,
                    align=align)


def default_labels(inputs: Sequence[LandingInput]) -> list[str]:
    """Legend labels: the name of each input's `named_after` directory, distinct.

    Two runs `runs/A/bag` and `runs/B/bag` are A and B, not bag and bag. Where names still
    coincide, those inputs are named by more of their path ("x/A", "y/A") until they differ;
    the same directory given twice is numbered ("A", "A (2)").
    """
    parts = [i.named_after.resolve().parts for i in inputs]
    depth = [1] * len(inputs)

    def name(k: int) -> str:
        return Path(*parts[k][-depth[k]:]).as_posix()

    grew = True
    while grew:
        grew = False
        names = [name(k) for k in range(len(inputs))]
        for k, n in enumerate(names):
            # only against a different directory: the same one twice never comes apart
            clash = any(names[m] == n and parts[m] != parts[k] for m in range(len(inputs)))
            if clash and depth[k] < len(parts[k]):
                depth[k] += 1
                grew = True
    names = [name(k) for k in range(len(inputs))]
    seen: Counter[str] = Counter()
    out = []
    for n in names:
        seen[n] += 1
        out.append(n if seen[n] == 1 else f"{n} ({seen[n]})")
    return out


def given_labels(label: Sequence[str] | None, labels: str | None, n: int) -> list[str] | None:
    """The labels given on the command line for n inputs, or None for the defaults.

    label: one per --label (in input order); labels: the comma-separated --labels. Either,
    not both, and exactly n of them: InputError saying the counts otherwise.
    """
    if label and labels is not None:
        raise InputError("--label and --labels both given: use one of them")
    if label:
        given, how = list(label), "--label given"
    elif labels is not None:
        given, how = labels.split(","), "--labels has"
    else:
        return None
    if len(given) != n:
        raise InputError(f"{how} {len(given)} label{'s' if len(given) != 1 else ''} for "
                         f"{n} input{'s' if n != 1 else ''}: give one per input, in order")
    return given


def load_landings(paths: Sequence[Path], labels: Sequence[str] | None = None, *,
                  align: bool = True, roll_source: str = "auto", config: Path | None = None,
                  own_params: bool = True) -> list[tuple[Trace, Params]]:
    """Each input's Trace with the parameters it is drawn with (`rlg animate`: the gear's
    geometry and its terrain): the run's own file (run_params_file) when `own_params` and
    the run has one, else `config` (default: the package's). A bag's leg lengths for the
    forward kinematics are those parameters' too. Otherwise as load_traces.
    """
    from rlg_sim.params.params import load_params

    inputs = [classify(p) for p in paths]
    names = list(labels) if labels is not None else default_labels(inputs)
    given = load_params(config)  # loaded even when every run has its own: a bad --config is refused
    out = []
    for landing, name in zip(inputs, names, strict=True):
        own = run_params_file(landing) if own_params else None
        params = given if own is None else load_params(own)
        out.append((read_input(landing, name, align=align, leg=params.leg,
                               roll_source=roll_source), params))
    return out


def load_traces(paths: Sequence[Path], labels: Sequence[str] | None = None, *,
                align: bool = True, roll_source: str = "auto",
                config: Path | None = None) -> list[Trace]:
    """The Traces of `rlg plot` / `rlg compare`'s inputs, each a bag or a run directory.

    labels: one per input, or None for default_labels. Every input is classified before
    any is read, so a bad path is refused at once. config: the parameter file with the leg
    lengths for bags (default: the package's). BagError (InputError included) names an
    input that cannot be read.
    """
    return [trace for trace, _ in load_landings(paths, labels, align=align,
                                                roll_source=roll_source, config=config,
                                                own_params=False)]
