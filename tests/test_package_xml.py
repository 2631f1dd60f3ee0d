"""package.xml of store_rig lists what src/ imports: every ROS package as an exec_depend, every
Python library by its rosdep key, or (no key exists) in requirements-pip-only.txt.

The imports are read with ``ast`` (top-level module of every absolute import, stdlib left out)
from the package (src/store_rig), the launch file and the CLI script, so adding an import
without declaring it, or leaving a dependency behind that nothing imports, fails here.
"""
from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
SOURCES = sorted((SRC / "store_rig").rglob("*.py")) + sorted((SRC / "launch").glob("*.py")) + [SRC / "bin" / "store-rig"]

#: Python module -> rosdep key (rosdistro rosdep/python.yaml: python3-* are distribution
#: packages; mcap-ros2-support and python3-rosbags-pip are pip keys; the mcap library comes
#: with mcap-ros2-support, and zstandard with mcap, which requires it)
ROSDEP_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
               "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm", "numba": "python3-numba",
               "mcap": "mcap-ros2-support", "mcap_ros2": "mcap-ros2-support", "zstandard": "mcap-ros2-support",
               "rosbags": "python3-rosbags-pip"}
#: Python module -> distribution in requirements-pip-only.txt (no rosdep key)
PIP_ONLY = {"distributed": "dask[distributed]", "pysindy": "pysindy", "foxglove": "foxglove-sdk"}
#: ROS packages imported but not in the PyPI wheels of this environment (the launch file's)
ROS_NOT_IN_WHEELS = {"launch", "launch_ros"}


def imports() -> dict[str, list[str]]:
    """Top-level module -> where it is imported (file:line), stdlib and store_rig left out."""
    out: dict[str, list[str]] = {}
    for path in SOURCES:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top != "store_rig":
                    out.setdefault(top, []).append(f"{path.relative_to(REPO)}:{node.lineno}")
    return out


def ros_packages() -> set[str]:
    """Packages of the ament index (the ROS wheels and the colcon install)."""
    from ament_index_python import get_resources

    return set(get_resources("packages")) | ROS_NOT_IN_WHEELS


def declared() -> dict[str, set[str]]:
    root = ET.parse(SRC / "package.xml").getroot()
    tags = {}
    for tag in ("depend", "exec_depend", "build_depend", "test_depend"):
        tags[tag] = {e.text.strip() for e in root.findall(tag)}
    return tags


def pins(path: Path) -> dict[str, str]:
    out = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            out[name.strip().lower()] = version.strip()
    return out


@pytest.fixture(scope="module")
def found():
    return imports(), ros_packages(), declared()


def test_every_import_is_declared(found):
    used, ros, tags = found
    run = tags["depend"] | tags["exec_depend"]
    pip_only = pins(REPO / "requirements-pip-only.txt")
    problems = []
    for mod, where in sorted(used.items()):
        if mod in ros:
            if mod not in run:
                problems.append(f"ROS package {mod} (imported at {where[0]}) is not an exec_depend")
        elif mod in ROSDEP_KEYS:
            if ROSDEP_KEYS[mod] not in run:
                problems.append(f"{mod} (imported at {where[0]}) needs exec_depend {ROSDEP_KEYS[mod]}")
        elif mod in PIP_ONLY:
            if PIP_ONLY[mod].lower() not in pip_only:
                problems.append(f"{mod} (imported at {where[0]}) is pip-only but not in requirements-pip-only.txt")
        else:
            problems.append(f"{mod} (imported at {where[0]}) is neither a ROS package nor a known Python "
                            "dependency: add its rosdep key to package.xml (and to ROSDEP_KEYS here), or "
                            "list it in requirements-pip-only.txt")
    assert not problems, "\n".join(problems)


def test_nothing_declared_that_is_not_imported(found):
    used, ros, tags = found
    keys_used = {ROSDEP_KEYS[m] for m in used if m in ROSDEP_KEYS}
    stale = sorted(d for d in tags["depend"] | tags["exec_depend"] if d not in used and d not in keys_used)
    assert not stale, f"declared in package.xml but imported nowhere in src/: {stale}"
    assert not tags["build_depend"], "an ament_python package builds nothing: no build_depend"
    assert tags["test_depend"] == {"python3-pytest"}


def test_pip_only_documented_and_pinned_as_in_requirements(found):
    text = (SRC / "package.xml").read_text(encoding="utf-8")
    comment = " ".join(re.findall(r"<!--(.*?)-->", text, re.S))
    assert "requirements-pip-only.txt" in comment
    pip_only = pins(REPO / "requirements-pip-only.txt")
    pinned = pins(REPO / "requirements.txt")
    for mod, dist in PIP_ONLY.items():
        assert mod in comment, f"package.xml does not document the pip-only {mod}"
        assert pip_only[dist.lower()] == pinned[dist.lower()], f"{dist}: requirements-pip-only.txt and requirements.txt differ"
    assert set(pip_only) == {d.lower() for d in PIP_ONLY.values()}
