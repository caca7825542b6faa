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


def recorder(kind):
    return type(kind, (Recorded,), {})


class Configuration(Recorded):
    """LaunchConfiguration: its value is the context's (the launch arguments)."""

    def perform(self, context):
        return context[self.args[0]]


def stand_in_modules():
    launch = types.ModuleType("launch")
    launch.LaunchDescription = recorder("LaunchDescription")
    launch.LaunchContext = dict
    actions = types.ModuleType("launch.actions")
    for name in ("DeclareLaunchArgument", "OpaqueFunction", "RegisterEventHandler", "Shutdown"):
        setattr(actions, name, recorder(name))
    handlers = types.ModuleType("launch.event_handlers")
    handlers.OnProcessExit = recorder("OnProcessExit")
    substitutions = types.ModuleType("launch.substitutions")
    substitutions.LaunchConfiguration = Configuration
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = recorder("Node")
    return {
        "launch": launch, "launch.actions": actions, "launch.event_handlers": handlers,
        "launch.substitutions": substitutions, "launch_ros": launch_ros,
        "launch_ros.actions": ros_actions,
    }


def load(path, monkeypatch):
    for name, module in stand_in_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def entities(description, **arguments):
    """Return the description's actions, opaque functions run with the arguments' values."""
    declared = [e for e in description.args[0] if type(e).__name__ == "DeclareLaunchArgument"]
    context = {e.args[0]: e.kwargs["default_value"] for e in declared} | arguments
    out = []
    for entity in description.args[0]:
        if type(entity).__name__ == "OpaqueFunction":
            out += entity.kwargs["function"](context)
        else:
            out.append(entity)
    return out


def console_scripts(package):
    cfg = ConfigParser()
    cfg.read(WS_ROOT / package / "setup.cfg")
    lines = cfg.get("options.entry_points", "console_scripts", fallback="").splitlines()
    return {line.split("=")[0].strip() for line in lines if "=" in line}


def test_there_are_launch_files():
    assert LAUNCH_FILES


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_declares_real_executables(path: Path, monkeypatch):
    description = load(path, monkeypatch).generate_launch_description()
    actions = entities(description)
    declared = {e.args[0] for e in actions if "default_value" in e.kwargs}
    nodes = [e for e in actions if "executable" in e.kwargs]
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


@pytest.mark.parametrize(
    "arguments,cap",
    [({}, 1000), ({"env": "car2to5"}, 100), ({"env": "lightworld"}, 0),
     ({"env": "car2to5", "max_steps": "20"}, 20)],
)
def test_env_agent_launch_gives_both_nodes_the_cap_and_ends_with_the_agent(
    monkeypatch, arguments, cap
):
    path = WS_ROOT / "rl_env" / "launch" / "env_agent.launch.py"
    description = load(path, monkeypatch).generate_launch_description()
    actions = entities(description, episodes="3", steps="500", **arguments)
    env, agent = (e for e in actions if type(e).__name__ == "Node")
    (env_params,), (agent_params,) = env.kwargs["parameters"], agent.kwargs["parameters"]
    assert env_params == {"env": arguments.get("env", "taxi"), "seed": 1, "max_steps": cap}
    assert agent_params == {"agent": "random", "seed": 1, "episodes": 3, "steps": 500,
                            "max_steps": cap}
    # the launch ends when the agent node exits
    (handler,) = (e for e in actions if type(e).__name__ == "RegisterEventHandler")
    (on_exit,) = handler.args
    assert on_exit.kwargs["target_action"] is agent
    assert [type(a).__name__ for a in on_exit.kwargs["on_exit"]] == ["Shutdown"]


def test_car_demo_launch_ends_when_the_agent_or_the_interface_exits(monkeypatch):
    # the agent's episodes can change at run time: the other nodes must not be left waiting
    path = WS_ROOT / "car_interface" / "launch" / "car_demo.launch.py"
    actions = entities(load(path, monkeypatch).generate_launch_description())
    nodes = {e.kwargs["executable"]: e for e in actions if type(e).__name__ == "Node"}
    handlers = [e.args[0] for e in actions if type(e).__name__ == "RegisterEventHandler"]
    targets = {h.kwargs["target_action"].kwargs["executable"]: h for h in handlers}
    assert set(targets) == {"agent", "car_interface"}
    for exe, on_exit in targets.items():
        assert on_exit.kwargs["target_action"] is nodes[exe]
        assert [type(a).__name__ for a in on_exit.kwargs["on_exit"]] == ["Shutdown"]
