"""Topic names and message types of the car's sensors and commands (shared by both nodes).

Sensor types: ``std_msgs/msg/Float32`` or ``std_msgs/msg/Float64`` (``data``), or, for the
velocity, ``geometry_msgs/msg/TwistStamped`` (``twist.linear.x``; its stamp is checked
for age too). Commands and the reset request are ``std_msgs/msg/Float32``.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Message types a sensor topic may have.
SCALAR_TYPES = ("std_msgs/msg/Float32", "std_msgs/msg/Float64")
VELOCITY_TYPES = (*SCALAR_TYPES, "geometry_msgs/msg/TwistStamped")


@dataclass(frozen=True, kw_only=True)
class CarTopics:
    """Where the car's sensors and commands are (node parameters of the same names).

    Args:
        velocity_topic: the car's velocity (m/s).
        velocity_type: its message type: std_msgs/msg/Float32, std_msgs/msg/Float64 or
            geometry_msgs/msg/TwistStamped (twist.linear.x).
        throttle_topic: the true throttle position (0-0.4).
        throttle_type: its message type: std_msgs/msg/Float32 or std_msgs/msg/Float64.
        brake_topic: the true brake position (0-1).
        brake_type: its message type: std_msgs/msg/Float32 or std_msgs/msg/Float64.
        throttle_cmd_topic: commanded throttle position (std_msgs/msg/Float32).
        brake_cmd_topic: commanded brake position (std_msgs/msg/Float32).
        reset_topic: the request to go back to the start velocity at the start of an
            episode (std_msgs/msg/Float32: the velocity); empty: none (someone else
            brings the car back).
    """

    velocity_topic: str = "car/velocity"
    velocity_type: str = "geometry_msgs/msg/TwistStamped"
    throttle_topic: str = "car/throttle"
    throttle_type: str = "std_msgs/msg/Float32"
    brake_topic: str = "car/brake"
    brake_type: str = "std_msgs/msg/Float32"
    throttle_cmd_topic: str = "car/throttle_cmd"
    brake_cmd_topic: str = "car/brake_cmd"
    reset_topic: str = "car/reset"

    def __post_init__(self) -> None:
        for name, valid in (("velocity_type", VELOCITY_TYPES), ("throttle_type", SCALAR_TYPES),
                            ("brake_type", SCALAR_TYPES)):
            if getattr(self, name) not in valid:
                raise ValueError(
                    f"{name} must be one of {', '.join(valid)}, got {getattr(self, name)!r}"
                )
        for name in ("velocity_topic", "throttle_topic", "brake_topic", "throttle_cmd_topic",
                     "brake_cmd_topic"):
            if not getattr(self, name):
                raise ValueError(f"{name} must not be empty")
