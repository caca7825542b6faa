"""The car demo: simulated car, car interface and TEXPLORE agent as three nodes.

``ros2 launch car_interface car_demo.launch.py`` (arguments: ``episodes``, default 20;
``seed``, default 1; ``csv``, default empty: no file). The agent and the interface exit
after the episodes, the simulated car when the interface has gone, so the launch ends.
When the agent or the interface exits first (its episodes changed by ``ros2 param set``,
or an error), the launch shuts the others down rather than leave them waiting.
The agent is texplore with M5 trees, a history of 2 actions and real-time parallel UCT
answering each state at once (the car's interface keeps the 10 Hz clock).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: The demo's agent (the paper's section 5: M5 trees, k = 2; real-time planning at 10 Hz).
AGENT = {
    "agent": "texplore",
    "model": "m5tree",
    "history": 2,
    "planner": "paralleluct",
    "actrate": 10.0,
    "immediate": True,
    "bins": "12,120,4,10",
}


def generate_launch_description() -> LaunchDescription:
    """Return the three nodes with their parameters, ending with the agent or the interface."""
    episodes = LaunchConfiguration("episodes")
    seed = LaunchConfiguration("seed")
    csv = LaunchConfiguration("csv")
    interface = Node(
        package="car_interface",
        executable="car_interface",
        name="car_interface",
        output="screen",
        parameters=[{"episodes": episodes, "seed": seed, "csv": csv}],
    )
    agent = Node(
        package="rl_agent",
        executable="agent",
        name="rl_agent",
        output="screen",
        parameters=[{**AGENT, "seed": seed, "episodes": episodes}],
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument("episodes", default_value="20", description="episodes to run"),
            DeclareLaunchArgument("seed", default_value="1", description="random seed"),
            DeclareLaunchArgument(
                "csv", default_value="", description="per-episode CSV file (empty: none)"
            ),
            Node(
                package="car_interface",
                executable="sim_car",
                name="sim_car",
                output="screen",
                parameters=[{"exit_with_commander": True}],
            ),
            interface,
            agent,
        ]
        + [
            RegisterEventHandler(
                OnProcessExit(target_action=node, on_exit=[Shutdown(reason=f"{name} ended")])
            )
            for node, name in ((agent, "the agent node"), (interface, "the car interface"))
        ]
    )
