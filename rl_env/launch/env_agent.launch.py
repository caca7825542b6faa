"""Start an env node and an agent node (``ros2 launch rl_env env_agent.launch.py``).

Arguments: ``env`` (domain name, default taxi), ``agent`` (default random), ``seed``
(default 1), ``episodes`` (agent stops after this many; default 0 = run forever).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Return the env node and the agent node with their parameters."""
    env = LaunchConfiguration("env")
    agent = LaunchConfiguration("agent")
    seed = LaunchConfiguration("seed")
    episodes = LaunchConfiguration("episodes")
    return LaunchDescription(
        [
            DeclareLaunchArgument("env", default_value="taxi", description="domain name"),
            DeclareLaunchArgument("agent", default_value="random", description="agent name"),
            DeclareLaunchArgument("seed", default_value="1", description="random seed"),
            DeclareLaunchArgument(
                "episodes", default_value="0", description="episodes to run (0 = forever)"
            ),
            Node(
                package="rl_env",
                executable="env",
                name="rl_env",
                output="screen",
                parameters=[{"env": env, "seed": seed}],
            ),
            Node(
                package="rl_agent",
                executable="agent",
                name="rl_agent",
                output="screen",
                parameters=[{"agent": agent, "seed": seed, "episodes": episodes}],
            ),
        ]
    )
