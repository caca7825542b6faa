"""Launch files are checked without ROS 2's launch packages (not on this package index):
they run against a minimal stand-in that records what they declare."""

import importlib.util
import sys
import types
from configparser import ConfigParser
from pathlib import Path
from types import SimpleNamespace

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
    for name in ("DeclareLaunchArgument", "LogInfo", "OpaqueFunction", "RegisterEventHandler",
                 "Shutdown"):
        setattr(actions, name, recorder(name))
    handlers = types.ModuleType("launch.event_handlers")
    handlers.OnProcessExit = recorder("OnProcessExit")
    process_events = types.ModuleType("launch.events.process")
    process_events.ProcessExited = recorder("ProcessExited")
    substitutions = types.ModuleType("launch.substitutions")
    substitutions.LaunchConfiguration = Configuration
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = recorder("Node")
    return {
        "launch": launch, "launch.actions": actions, "launch.event_handlers": handlers,
        "launch.events": types.ModuleType("launch.events"), "launch.events.process": process_events,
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


def exits(actions, codes):
    """Run the exit handlers as the nodes exit in order with ``codes`` (executable: code).

    Returns what each exit did: (kind, message or reason) of the actions returned.
    """
    nodes = {e.kwargs["executable"]: e for e in actions if type(e).__name__ == "Node"}
    handlers = {h.args[0].kwargs["target_action"].kwargs["executable"]: h.args[0]
                for h in actions if type(h).__name__ == "RegisterEventHandler"}
    assert set(handlers) == set(nodes)  # every node's exit ends the launch
    done = []
    for i, (exe, code) in enumerate(codes.items()):
        event = SimpleNamespace(action=nodes[exe], returncode=code)
        returned = handlers[exe].kwargs["on_exit"](event, SimpleNamespace(is_shutdown=i > 0))
        done.append([(type(a).__name__, a.kwargs.get("msg", a.kwargs.get("reason")))
                     for a in returned])
    return done


LAUNCHES = {
    "env_agent": (WS_ROOT / "rl_env" / "launch" / "env_agent.launch.py",
                  {"env": "env node", "agent": "agent node"}, "env and agent"),
    "car_demo": (WS_ROOT / "car_interface" / "launch" / "car_demo.launch.py",
                 {"sim_car": "simulated car", "car_interface": "car interface",
                  "agent": "agent node"}, "car demo"),
}


@pytest.mark.parametrize("launch", LAUNCHES)
def test_launch_ends_when_any_node_exits_and_its_last_line_names_a_failed_node(
    monkeypatch, launch
):
    # ros2 launch returns 0 whatever its nodes did: the last line must tell
    path, names, title = LAUNCHES[launch]
    first, second, *others = names

    def run(codes):
        return exits(entities(load(path, monkeypatch).generate_launch_description()), codes)

    # the first to exit ends the launch; the others, stopped, exit with 0
    done = run(dict.fromkeys(names, 0))
    assert done[0] == [("Shutdown", f"the {names[first]} ended")]
    assert done[-1] == [("LogInfo", f"{title} done: every node exited with code 0")]
    # one fails (exit code 2), another is killed while the launch stops it (-9)
    done = run({second: 2, first: -9, **dict.fromkeys(others, 0)})
    assert done[0] == [("LogInfo", f"the {names[second]} failed (exit code 2)"),
                       ("Shutdown", f"the {names[second]} ended")]
    assert done[1][0] == ("LogInfo", f"the {names[first]} failed (exit code -9)")
    assert done[-1][-1] == ("LogInfo", f"{title} FAILED: the {names[second]} (exit code 2), "
                                       f"the {names[first]} (exit code -9)")
