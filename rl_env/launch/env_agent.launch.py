"""Start an env node and an agent node (``ros2 launch rl_env env_agent.launch.py``).

Arguments: ``env`` (domain name, default taxi), ``agent`` (default random), ``seed``
(default 1), ``episodes`` and ``steps`` (the agent stops after this many episodes or
actions; default 0 = no limit), ``max_steps`` (actions per episode, given to both nodes;
default -1 = the experiment runner's cap of the domain: 1000, 100 for the car tasks, none
for lightworld and stocks). The launch ends when a node exits: the agent node when its
episodes or steps are done (``episodes:=3`` returns after three episodes), or either node
on an error. ``ros2 launch`` returns 0 all the same; the launch's last line tells: ``env and
agent done: every node exited with code 0``, or ``env and agent FAILED: the env node
(exit code 1)``, after a line for each node that failed.
"""

from launch import LaunchContext, LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
    Shutdown,
)
from launch.event_handlers import OnProcessExit
from launch.events.process import ProcessExited
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    "env": ("taxi", "domain name"),
    "agent": ("random", "agent name"),
    "seed": ("1", "random seed"),
    "episodes": ("0", "episodes to run (0 = no limit)"),
    "steps": ("0", "actions to run in all (0 = no limit)"),
    "max_steps": ("-1", "actions per episode (-1 = the runner's cap of the domain, 0 = none)"),
}


def episode_cap(env: str, max_steps: int) -> int:
    """Return the cap both nodes get: ``max_steps``, or the runner's cap of ``env`` for -1."""
    if max_steps != -1:
        return max_steps
    from rl_env.registry import spec  # at launch time, from the installed package

    entry = spec(env)
    return 0 if entry.stepwise else entry.max_steps


def end_on_exit(title: str, nodes: list[tuple[Node, str]]) -> list[RegisterEventHandler]:
    """Return handlers that end the launch when any of ``nodes`` (node, name) exits.

    A node that exits with a code other than 0 gets a line; when the last one has exited,
    a final line says whether every node exited with code 0 or which failed.
    """
    codes: dict[str, int] = {}

    def on_exit(event: ProcessExited, context: LaunchContext) -> list:
        name = next(n for node, n in nodes if node is event.action)
        codes[name] = event.returncode
        actions = []
        if event.returncode:
            actions.append(LogInfo(msg=f"the {name} failed (exit code {event.returncode})"))
        if not context.is_shutdown:
            actions.append(Shutdown(reason=f"the {name} ended"))
        if len(codes) == len(nodes):
            failed = [f"the {n} (exit code {code})" for n, code in codes.items() if code]
            actions.append(LogInfo(msg=f"{title} FAILED: {', '.join(failed)}" if failed
                                   else f"{title} done: every node exited with code 0"))
        return actions

    return [RegisterEventHandler(OnProcessExit(target_action=node, on_exit=on_exit))
            for node, _ in nodes]


def nodes(context: LaunchContext) -> list:
    """Return the two nodes and the handlers that end the launch when one exits."""
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    cap = episode_cap(value["env"], int(value["max_steps"]))
    seed = int(value["seed"])
    env = Node(
        package="rl_env",
        executable="env",
        name="rl_env",
        output="screen",
        parameters=[{"env": value["env"], "seed": seed, "max_steps": cap}],
    )
    agent = Node(
        package="rl_agent",
        executable="agent",
        name="rl_agent",
        output="screen",
        parameters=[{
            "agent": value["agent"], "seed": seed, "episodes": int(value["episodes"]),
            "steps": int(value["steps"]), "max_steps": cap,
        }],
    )
    return [env, agent,
            *end_on_exit("env and agent", [(env, "env node"), (agent, "agent node")])]


def generate_launch_description() -> LaunchDescription:
    """Return the arguments, then the nodes built from their values at launch time."""
    return LaunchDescription(
        [
            DeclareLaunchArgument(name, default_value=default, description=text)
            for name, (default, text) in ARGUMENTS.items()
        ]
        + [OpaqueFunction(function=nodes)]
    )
