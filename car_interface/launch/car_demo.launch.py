"""The car demo: simulated car, car interface and TEXPLORE agent as three nodes.

``ros2 launch car_interface car_demo.launch.py`` (arguments: ``episodes``, default 20;
``seed``, default 1; ``csv``, default empty: no file). The agent and the interface exit
after the episodes, the simulated car when the interface has gone, so the launch ends.
When any node exits first (the agent's episodes changed by ``ros2 param set``, or an
error), the launch shuts the others down rather than leave them waiting; the simulated
car still takes the interface's safe state (its ``stop_grace``). ``ros2 launch`` returns 0
all the same; the launch's last line tells: ``car demo done: every node exited with code
0``, or ``car demo FAILED: the car interface (exit code 2)``, after a line for each node
that failed.
The agent is texplore with M5 trees, a history of 2 actions and real-time parallel UCT
answering each state at once (the car's interface keeps the 10 Hz clock).
"""

from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.events.process import ProcessExited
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


def end_on_exit(title: str, nodes: list[tuple[Node, str]]) -> list[RegisterEventHandler]:
    """Return handlers that end the launch when any of ``nodes`` (node, name) exits.

    A node that exits with a code other than 0 gets a line; when the last one has exited,
    a final line says whether every node exited with code 0 or which failed (the same as
    rl_env's env_agent.launch.py: a launch file cannot import another package's).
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


def generate_launch_description() -> LaunchDescription:
    """Return the three nodes with their parameters, ending when one exits."""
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
    car = Node(
        package="car_interface",
        executable="sim_car",
        name="sim_car",
        output="screen",
        parameters=[{"exit_with_commander": True}],
    )
    named = [(car, "simulated car"), (interface, "car interface"), (agent, "agent node")]
    return LaunchDescription(
        [
            DeclareLaunchArgument("episodes", default_value="20", description="episodes to run"),
            DeclareLaunchArgument("seed", default_value="1", description="random seed"),
            DeclareLaunchArgument(
                "csv", default_value="", description="per-episode CSV file (empty: none)"
            ),
            car,
            interface,
            agent,
            *end_on_exit("car demo", named),
        ]
    )
