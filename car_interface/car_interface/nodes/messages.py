"""The car's message types: reading a sensor value (and stamp) and building a message."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import TwistStamped
from std_msgs.msg import Float32, Float64


def _stamp_seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _twist(value: float, stamp: Time) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.twist.linear.x = float(value)
    return msg


#: type name -> (message class, read: msg -> (value, stamp in s or None),
#: build: (value, stamp) -> msg)
SENSOR_MESSAGES: dict[str, tuple[type, Callable[[Any], tuple[float, float | None]],
                                 Callable[[float, Time], Any]]] = {
    "std_msgs/msg/Float32": (Float32, lambda m: (m.data, None), lambda v, _: Float32(data=v)),
    "std_msgs/msg/Float64": (Float64, lambda m: (m.data, None), lambda v, _: Float64(data=v)),
    "geometry_msgs/msg/TwistStamped": (
        TwistStamped,
        lambda m: (m.twist.linear.x, _stamp_seconds(m.header.stamp)),
        _twist,
    ),
}
