"""Launch files are checked without ROS 2's launch packages (not on this package index):
they run against a minimal stand-in that records what they declare."""

import importlib.util
import sys
import types
from configparser import ConfigParser
from pathlib import Path

import pytest

from conftest import WS_ROOT

LAUNCH_FILES = sorted(WS_ROOT.glob("*/launch/*.launch.py"))


class Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def stand_in_modules():
    launch = types.ModuleType("launch")
    launch.LaunchDescription = Recorded
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = Recorded
    substitutions = types.ModuleType("launch.substitutions")
    substitutions.LaunchConfiguration = Recorded
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = Recorded
    return {
        "launch": launch, "launch.actions": actions, "launch.substitutions": substitutions,
        "launch_ros": launch_ros, "launch_ros.actions": ros_actions,
    }


def console_scripts(package):
    cfg = ConfigParser()
    cfg.read(WS_ROOT / package / "setup.cfg")
    lines = cfg.get("options.entry_points", "console_scripts", fallback="").splitlines()
    return {line.split("=")[0].strip() for line in lines if "=" in line}


def test_there_are_launch_files():
    assert LAUNCH_FILES


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_declares_real_executables(path: Path, monkeypatch):
    for name, module in stand_in_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    entities = description.args[0]
    declared = {e.args[0] for e in entities if "default_value" in e.kwargs}
    nodes = [e for e in entities if "executable" in e.kwargs]
    assert nodes
    for node in nodes:
        package, exe = node.kwargs["package"], node.kwargs["executable"]
        assert exe in console_scripts(package), f"{package} has no console script {exe}"
        for params in node.kwargs.get("parameters", []):
            for value in params.values():
                if isinstance(value, Recorded):
                    assert value.args[0] in declared, f"undeclared launch argument {value.args[0]}"
    # the launch file is installed with its package
    package_dir = path.parent.parent
    assert f"launch/{path.name}" in (package_dir / "setup.cfg").read_text()
