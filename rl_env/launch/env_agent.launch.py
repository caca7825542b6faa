"""Start an env node and an agent node (``ros2 launch rl_env env_agent.launch.py``).

Arguments: ``env`` (domain name, default taxi), ``agent`` (default random), ``seed``
(default 1), ``episodes`` and ``steps`` (the agent stops after this many episodes or
actions; default 0 = no limit), ``max_steps`` (actions per episode, given to both nodes;
default -1 = the experiment runner's cap of the domain: 1000, 100 for the car tasks, none
for lightworld and stocks). The launch ends when the agent node exits (its episodes or
steps done, or an error), so ``episodes:=3`` returns after three episodes.
"""

from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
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


def nodes(context: LaunchContext) -> list:
    """Return the two nodes and the handler that ends the launch with the agent."""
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
    done = RegisterEventHandler(
        OnProcessExit(target_action=agent, on_exit=[Shutdown(reason="the agent node ended")])
    )
    return [env, agent, done]


def generate_launch_description() -> LaunchDescription:
    """Return the arguments, then the nodes built from their values at launch time."""
    return LaunchDescription(
        [
            DeclareLaunchArgument(name, default_value=default, description=text)
            for name, (default, text) in ARGUMENTS.items()
        ]
        + [OpaqueFunction(function=nodes)]
    )
