"""What every bag job shares: the bag's directory layout, the ROS 2 Jazzy type store, BagError.

A bag is a rosbag2 directory (``metadata.yaml`` version 9 plus one MCAP file, the layout ROS 2
Jazzy writes); message definitions and type hashes come from rosbags' Jazzy type store, built
once on first use.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


class BagError(RuntimeError):
    """A bag cannot be written, read or repaired; the message names the bag and the reason."""


class BagWriteError(BagError):
    """The filesystem refused a write (a full disk, say): nothing wrong with the bag itself."""


_TYPESTORE = None


def typestore() -> Any:
    """The ROS 2 Jazzy type store of rosbags (message definitions, CDR), built on first use."""
    from rosbags.typesys import Stores, get_typestore

    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def mcap_path(bag: Path) -> Path:
    """The MCAP file a rosbags writer creates in bag directory `bag`: ``bag/<name>.mcap``."""
    return bag / f"{bag.name}.mcap"
