"""Package metadata: each package.xml parses, is format 3, and declares what the code imports;
algorithm modules import without rclpy."""

import ast
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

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
    "rclpy": "rclpy",
    **{p: p for p in ALL_PACKAGES},
}


def manifest(package):
    return ET.parse(WS_ROOT / package / "package.xml").getroot()


def imported_top_levels(package):
    names = set()
    for path in (WS_ROOT / package / package).rglob("*.py"):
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
