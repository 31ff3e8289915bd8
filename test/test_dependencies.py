"""Every third-party import of rlg_sim and rlg_nodes is a dependency a colcon install on the
robot brings (a rosdep key in package.xml, or the README's pip line) and one the venv pins
(requirements.txt); and nothing is declared that nothing imports.

The imports are collected with ast from the source files (the standard library and the
package's own modules left out); the mapping below is the data that ties an import name to
its rosdep key, its pinned requirement and, where rosdep has no key, the README's pip line.
The rosdep keys were checked against rosdistro's rosdep/python.yaml (python3-numba resolves
on Debian and Ubuntu bionic/focal only, not on Jazzy's Ubuntu 24.04; there is no key for mcap,
rosbags or imageio-ffmpeg) and the ROS 2 Jazzy packages by name.
"""

from __future__ import annotations

import ast
import importlib.metadata as md
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rlg_sim", "rlg_nodes")


@dataclass(frozen=True)
class Dependency:
    """rosdep: the package.xml key (None: not resolvable by rosdep, then `readme_pip` is
    True: the README's pip line installs it); pip: the requirements.txt line that brings it
    into the venv (None: not in the venv, `why` says why)."""

    rosdep: str | None
    pip: str | None
    readme_pip: bool = False
    why: str = ""


#: import name -> how a colcon install and the venv get it.
DEPENDENCIES: dict[str, Dependency] = {
    "numpy": Dependency("python3-numpy", "numpy"),
    "yaml": Dependency("python3-yaml", "PyYAML"),
    "serial": Dependency("python3-serial", "pyserial"),
    "matplotlib": Dependency("python3-matplotlib", "matplotlib"),
    "smbus2": Dependency("python3-smbus2-pip", "smbus2"),
    "filterpy": Dependency("python3-filterpy-pip", "filterpy"),
    "scipy": Dependency("python3-scipy", "scipy"),
    "dynamixel_sdk": Dependency("dynamixel_sdk", "dynamixel-sdk"),
    "PIL": Dependency("python3-pil", "pillow"),
    "numba": Dependency(None, "numba", readme_pip=True),
    "imageio_ffmpeg": Dependency(None, "imageio-ffmpeg", readme_pip=True),
    "mcap": Dependency(None, "mcap", readme_pip=True),
    "rosbags": Dependency(None, "rosbags", readme_pip=True),
    "distributed": Dependency(None, "distributed", readme_pip=True),
    # ROS 2 packages: rosdep keys are their names; in the venv the pinned wheels bring them
    "rclpy": Dependency("rclpy", "ros-jazzy-rclpy"),
    "rcl_interfaces": Dependency("rcl_interfaces", "ros-jazzy-rclpy"),
    "lifecycle_msgs": Dependency("lifecycle_msgs", "ros-jazzy-rclpy"),
    "ament_index_python": Dependency("ament_index_python", "ros-jazzy-rclpy"),
    "rosgraph_msgs": Dependency("rosgraph_msgs", "ros-jazzy-rclpy"),
    "std_msgs": Dependency("std_msgs", "ros-jazzy-common-interfaces"),
    "std_srvs": Dependency("std_srvs", "ros-jazzy-common-interfaces"),
    "sensor_msgs": Dependency("sensor_msgs", "ros-jazzy-common-interfaces"),
    "geometry_msgs": Dependency("geometry_msgs", "ros-jazzy-common-interfaces"),
    "diagnostic_msgs": Dependency("diagnostic_msgs", "ros-jazzy-common-interfaces"),
    "visualization_msgs": Dependency("visualization_msgs", "ros-jazzy-common-interfaces"),
    "launch": Dependency("launch", None, why="only the `ros2 launch` files import it, on a "
                         "ROS 2 install; the venv runs `rlg launch`"),
    "launch_ros": Dependency("launch_ros", None, why="as launch"),
}

#: package.xml keys needed at run time without an import in the source (e.g. a message
#: package only resolved by name). None today: bag_recorder resolves the recorded types by
#: name, and each of their packages is also imported by the node that publishes it.
RUNTIME_ONLY: dict[str, str] = {}


def third_party_imports() -> dict[str, set[str]]:
    """{top-level import name: files importing it} over rlg_sim and rlg_nodes."""
    own = set(PACKAGES)
    out: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in own:
                        out.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return out


def exec_depends() -> list[str]:
    root = ET.parse(ROOT / "package.xml").getroot()
    return [e.text.strip() for e in root.iter("exec_depend")]


def pinned() -> dict[str, str]:
    """requirements.txt: {normalised name: version} of its `name[extras]==version` lines."""
    out = {}
    for line in (ROOT / "requirements.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([A-Za-z0-9._-]+)(\[[^\]]*\])?==([^\s;]+)", line)
        assert m, f"requirements.txt: {line!r} is not pinned with =="
        out[_norm(m.group(1))] = m.group(3)
    return out


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _closure(dist: str) -> set[str]:
    """The installed distribution and every one it requires, recursively (normalised)."""
    seen: set[str] = set()
    todo = [dist]
    while todo:
        name = _norm(todo.pop())
        if name in seen:
            continue
        seen.add(name)
        try:
            reqs = md.requires(name) or []
        except md.PackageNotFoundError:
            continue
        todo += [re.match(r"[A-Za-z0-9._-]+", r).group(0) for r in reqs]
    return seen


def test_the_import_collector_sees_what_the_sources_import():
    found = third_party_imports()
    assert "rlg_nodes/drivers/dynamixel_bus.py" in found["dynamixel_sdk"]
    assert "rlg_nodes/bags/repairing.py" in found["mcap"]
    assert not {"os", "json", "rlg_sim", "rlg_nodes", "__future__"} & set(found)


def test_every_import_is_declared_for_rosdep_or_the_readme_pip_line():
    declared = set(exec_depends())
    readme = (ROOT / "README.md").read_text()
    versions = pinned()
    pip_lines = [line for line in readme.splitlines() if "pip install" in line]
    for name, files in sorted(third_party_imports().items()):
        assert name in DEPENDENCIES, f"{name} (imported by {sorted(files)}): add it to " \
            "package.xml (a rosdep key) and to DEPENDENCIES"
        dep = DEPENDENCIES[name]
        if dep.rosdep is not None:
            assert dep.rosdep in declared, f"{name}: package.xml lacks <exec_depend>" \
                f"{dep.rosdep}</exec_depend>"
        else:
            assert dep.readme_pip
            want = f"{dep.pip}=={versions[_norm(dep.pip)]}"
            assert any(want in line for line in pip_lines), \
                f"{name}: no rosdep key, so the README's pip line must install {want}"


def test_every_import_is_pinned_in_requirements_and_installed_from_it():
    versions = pinned()
    installed_by = md.packages_distributions()  # one pass over the venv (seconds)
    for name in sorted(third_party_imports()):
        dep = DEPENDENCIES[name]
        if dep.pip is None:
            assert dep.why, f"{name}: not in the venv, say why"
            continue
        assert _norm(dep.pip) in versions, f"{name}: requirements.txt lacks {dep.pip}=="
        # the pinned requirement is what brings the module into this venv
        providers = {_norm(d) for d in installed_by.get(name, [])}
        assert providers & _closure(dep.pip), \
            f"{name} is installed by {sorted(providers)}, not by {dep.pip}"
        assert md.version(dep.pip) == versions[_norm(dep.pip)]


def test_nothing_is_declared_that_nothing_needs():
    imported = set(third_party_imports())
    keys = {d.rosdep: name for name, d in DEPENDENCIES.items() if d.rosdep}
    for key in exec_depends():
        if key in RUNTIME_ONLY:
            continue
        assert key in keys, f"package.xml declares {key}: map it in DEPENDENCIES or drop it"
        assert keys[key] in imported, f"package.xml declares {key} but nothing imports " \
            f"{keys[key]}: drop it, or list it in RUNTIME_ONLY with the reason"
    assert len(exec_depends()) == len(set(exec_depends())), "a key declared twice"
    unused = set(DEPENDENCIES) - imported
    assert not unused, f"DEPENDENCIES maps {sorted(unused)}, which nothing imports"
