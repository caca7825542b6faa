"""Package metadata: each package.xml parses, is format 3, and declares what the code imports;
algorithm modules import without rclpy."""

import ast
import importlib.metadata
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest
from packaging.requirements import Requirement

from conftest import WS_ROOT

PYTHON_PACKAGES = ["rl_common", "rl_env", "rl_agent", "rl_experiment", "car_interface"]
ALL_PACKAGES = ["rl_msgs", *PYTHON_PACKAGES]
# import name -> package.xml key
ROS_KEYS = {
    "numpy": "python3-numpy",
    "numba": "python3-numba",
    "sklearn": "python3-sklearn",
    "gymnasium": "python3-gymnasium",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "scipy": "python3-scipy",
    "rclpy": "rclpy",
    "rcl_interfaces": "rcl_interfaces",
    "std_msgs": "std_msgs",
    "sensor_msgs": "sensor_msgs",
    "geometry_msgs": "geometry_msgs",
    **{p: p for p in ALL_PACKAGES},
}


def manifest(package):
    return ET.parse(WS_ROOT / package / "package.xml").getroot()


def imported_top_levels(package, folder=None):
    names = set()
    for path in (WS_ROOT / package / (folder or package)).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
    return names


def test_workspace_layout():
    expected = {*ALL_PACKAGES, "docs", "tests", "README.md", "colcon.meta"}
    assert expected <= {p.name for p in WS_ROOT.iterdir()}


@pytest.mark.parametrize("package", ALL_PACKAGES)
def test_manifest(package):
    root = manifest(package)
    assert root.get("format") == "3"
    assert root.findtext("name") == package
    assert root.findtext("version") and root.findtext("description")
    assert root.find("maintainer") is not None and root.findtext("license")
    build_type = root.find("export/build_type").text
    assert build_type == ("ament_cmake" if package == "rl_msgs" else "ament_python")


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_manifest_declares_imported_dependencies(package):
    root = manifest(package)
    declared = {e.text for tag in ("depend", "exec_depend") for e in root.findall(tag)}
    needed = {ROS_KEYS[name] for name in imported_top_levels(package) if name in ROS_KEYS}
    needed.discard(package)
    assert needed <= declared, f"{package}/package.xml lacks {sorted(needed - declared)}"
    assert (WS_ROOT / package / "resource" / package).is_file()
    if (WS_ROOT / package / "test").is_dir():
        for_tests = declared | {e.text for e in root.findall("test_depend")}
        needed = {ROS_KEYS[name] for name in imported_top_levels(package, "test")
                  if name in ROS_KEYS} - {package}
        assert needed <= for_tests, f"{package}/package.xml lacks {sorted(needed - for_tests)}"


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_algorithm_code_imports_without_ros(package):
    modules = [
        ".".join(path.relative_to(WS_ROOT / package).with_suffix("").parts)
        for path in (WS_ROOT / package / package).rglob("*.py")
        if "nodes" not in path.parts and path.name not in ("ros.py",)
    ]
    script = (
        "import importlib, sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('rclpy', 'rl_msgs'):\n"
        "            raise ImportError('ROS import: ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m.removesuffix('.__init__'))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def pinned(path):
    """Normalized names of the distributions pinned in a requirements file."""
    names = set()
    for line in (WS_ROOT / "requirements" / path).read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            assert "==" in line, f"{path}: {line!r} is not pinned"
            names.add(re.sub(r"[-_.]+", "-", line.split("==")[0]).lower())
    return names


def test_every_imported_distribution_is_pinned():
    """What the packages and their tests import is pinned itself, not only pulled in."""
    direct = pinned("direct.txt") | pinned("ray.txt")
    owners = importlib.metadata.packages_distributions()
    workspace = {*ALL_PACKAGES, "conftest"}
    for package in PYTHON_PACKAGES:
        imported = imported_top_levels(package)
        if (WS_ROOT / package / "test").is_dir():
            imported |= imported_top_levels(package, "test")
        for name in sorted(imported - workspace - set(sys.stdlib_module_names)):
            dists = {re.sub(r"[-_.]+", "-", d).lower() for d in owners.get(name, [])}
            assert dists, f"{package} imports {name}, which no installed distribution provides"
            # a ROS module may come from any of the pinned ros-* wheels
            if not any(d.startswith("ros-") for d in dists):
                assert dists & direct, f"{package} imports {name} ({dists}): pin it in direct.txt"


def test_locks_are_pinned_consistent_and_system_ros_has_no_ros_wheels():
    lock, ray, system = (dict(line.split("==") for line in
                              (WS_ROOT / "requirements" / name).read_text().splitlines()
                              if line and not line.startswith("#"))
                         for name in ("lock.txt", "lock-ray.txt", "system-ros.txt"))
    assert not set(lock) & set(ray), "lock-ray.txt repeats packages of lock.txt"
    assert pinned("direct.txt") <= {re.sub(r"[-_.]+", "-", n).lower() for n in lock}
    assert not [n for n in system if n.lower().startswith(("ros-", "colcon"))]
    assert system.pop("numpy") == "1.26.4"  # what apt's ROS message code is built against
    assert all(lock.get(name) == version for name, version in system.items()), system
    # every dependency of a package in system-ros.txt is in it too (from the installed
    # metadata, which is the lock's)
    names = {re.sub(r"[-_.]+", "-", n).lower() for n in [*system, "numpy"]}
    for name in list(names):
        for text in importlib.metadata.requires(name) or []:
            dep = Requirement(text)
            if dep.marker is None or dep.marker.evaluate({"extra": ""}):
                assert re.sub(r"[-_.]+", "-", dep.name).lower() in names, f"{name} needs {dep}"
