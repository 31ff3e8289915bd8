"""Sphinx configuration of rlg's documentation (MyST Markdown pages).

Build: .venv/bin/python -m sphinx -W --keep-going -b html doc OUT (.ci/test runs it). The
reference pages are generated from the code by _ext/rlg_docs.py: the parameter tables from
rlg_sim.params.param_table and rlg_nodes.ros.node_params, the topic table from
rlg_nodes.ros.topics.TOPICS, and one API page per module of rlg_sim and rlg_nodes.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parent
ROOT = DOC.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOC / "_ext"))
# Importing the nodes' modules starts no ROS, but rclpy's bootstrap needs the venv as its
# ament prefix; keep DDS on this machine as the test command does.
os.environ.setdefault("AMENT_PREFIX_PATH", str(Path(sys.prefix)))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

project = "rlg"
author = "rlg contributors"
copyright = "rlg contributors"

extensions = ["myst_parser", "sphinx.ext.autodoc", "rlg_docs"]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build", "_ext", ".gitignore"]
myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3

autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_member_order = "bysource"
# Signatures as written: the annotations stay text, they are not resolved into links.
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
autodoc_typehints_format = "short"
# the numpy aliases as the source writes them, not expanded into their unions
autodoc_type_aliases = {name: name for name in (
    "ArrayLike", "NDArray", "npt.ArrayLike", "npt.NDArray", "np.ndarray")}

# Keys, paths and '' stay as written (no curly quotes, no ellipsis characters).
smartquotes = False

html_theme = "alabaster"
html_title = "rlg: robotic helicopter landing gear"
