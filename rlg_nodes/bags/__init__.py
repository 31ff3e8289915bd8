"""rosbag2 bags of landing tests, without ROS: writing, reading, comparing, repairing; and
the run directories `rlg plot` and `rlg compare` take beside bags.

A bag is a rosbag2 directory (``metadata.yaml`` version 9 plus one MCAP file, the layout ROS 2
Jazzy writes), written and read with the ``rosbags`` library; a bag whose writer died (no
``metadata.yaml``, no MCAP summary) is recovered with the ``mcap`` library's stream reader.
One module per job, their public names re-exported here:

- :mod:`.format`: what they share: :class:`BagError` (:class:`BagWriteError` when the
  filesystem refuses a write), :func:`mcap_path`, the type store.
- :mod:`.writing`: :class:`BagWriter`, rosbags' writer plus a :meth:`BagWriter.flush` that
  closes the pending MCAP chunk and syncs it to disk, so a killed recorder loses at most one
  flush period; :func:`qos_from_rclpy`.
- :mod:`.reading`: :func:`iter_messages`, :func:`bag_info`, and :func:`read_landing`, the
  signals of Figures 5-7 from a bag (roll, leg lengths through the forward kinematics, joint
  angles and efforts, level-controller trigger, touchdown).
- :mod:`.comparing`: :func:`to_trace`, and :func:`compare`, two landings aligned at
  touchdown, per signal RMS and peak difference, lag by cross-correlation and the settle time
  of each.
- :mod:`.runs`: :func:`load_traces`, the Traces of `rlg plot` / `rlg compare`'s inputs, each
  a bag or a run directory (`rlg sim --out`'s landing.csv, `rlg launch ... --out`'s bag/),
  told apart by :func:`classify`; :func:`default_labels`, :func:`given_labels`;
  :func:`load_landings`, the same with each input's parameters (`rlg animate`).
- :mod:`.repairing`: :func:`repair`, rewrite a valid bag from the complete chunks of a damaged
  one; :func:`scan_counts`.
- :mod:`.tf`: :class:`TfBuilder`, the bag's /tf (tf2_msgs/TFMessage, one per visualizer tick)
  from the gear_visualizer's gear/transforms.

Times are nanoseconds in the bag and seconds in the signals; angles are radians, lengths
metres, efforts N m.
"""

from .comparing import (
    SIGNALS,
    aligned,
    compare,
    lag_by_xcorr,
    settle_time,
    to_trace,
)
from .format import BagError, BagWriteError, mcap_path
from .reading import BagInfo, LandingSignals, bag_info, iter_messages, read_landing
from .repairing import RepairReport, repair, scan_counts
from .runs import (
    RUN_PARAMS,
    InputError,
    LandingInput,
    classify,
    default_labels,
    given_labels,
    load_landings,
    load_traces,
    read_input,
    read_run_csv,
    run_params_file,
)
from .tf import TF_TOPIC, TF_TYPE, TfBuilder
from .writing import MAX_CHUNK_BYTES, BagWriter, qos_from_rclpy

__all__ = [
    "MAX_CHUNK_BYTES",
    "RUN_PARAMS",
    "SIGNALS",
    "TF_TOPIC",
    "TF_TYPE",
    "BagError",
    "BagWriteError",
    "BagInfo",
    "BagWriter",
    "InputError",
    "LandingInput",
    "LandingSignals",
    "RepairReport",
    "TfBuilder",
    "aligned",
    "bag_info",
    "classify",
    "compare",
    "default_labels",
    "given_labels",
    "iter_messages",
    "lag_by_xcorr",
    "load_landings",
    "load_traces",
    "mcap_path",
    "qos_from_rclpy",
    "read_input",
    "read_landing",
    "read_run_csv",
    "repair",
    "run_params_file",
    "scan_counts",
    "settle_time",
    "to_trace",
]
