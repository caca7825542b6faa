"""accept_runtime_parameters on an in-process node: checked, applied, or refused whole."""

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from rl_common.options import OptionSpec
from rl_common.ros import RuntimeParameter, accept_runtime_parameters, declare_options
from rl_common.testing import isolate_ros

isolate_ros()  # read when rclpy starts its participant

RATE = OptionSpec("rate", float, 1.0)
PERIOD = OptionSpec("period", float, 0.5)


def positive(value: float) -> None:
    if not value > 0:
        raise ValueError(f"must be > 0, got {value}")


@pytest.fixture
def node():
    context = Context()
    rclpy.init(context=context)
    made = Node("runtime_parameters_test", context=context)
    yield made
    made.destroy_node()
    rclpy.try_shutdown(context=context)


def test_an_apply_that_raises_refuses_the_request_and_undoes_the_rest(node):
    applied = []

    def overflow(value: float) -> None:
        raise OverflowError("timer period too large")

    declare_options(node, {"rate": RATE, "period": PERIOD}, "the node", read_only=False)
    accept_runtime_parameters(node, {
        "rate": RuntimeParameter(RATE, positive, applied.append),
        "period": RuntimeParameter(PERIOD, positive, overflow),
    }, "the node")
    result = node.set_parameters_atomically(
        [Parameter("rate", value=2.0), Parameter("period", value=1e10)]
    )
    assert not result.successful
    assert result.reason == "period 10000000000.0 cannot be applied: timer period too large"
    assert applied == [2.0, 1.0]  # applied, then given its value back
    assert node.get_parameter("rate").value == 1.0
    assert node.set_parameters([Parameter("rate", value=3.0)])[0].successful
    assert applied[-1] == 3.0 and node.get_parameter("rate").value == 3.0


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_non_finite_float_is_refused_with_the_reason(node, value):
    applied = []
    declare_options(node, {"rate": RATE}, "the node", read_only=False)
    accept_runtime_parameters(
        node, {"rate": RuntimeParameter(RATE, positive, applied.append)}, "the node"
    )
    (result,) = node.set_parameters([Parameter("rate", value=value)])
    assert not result.successful
    assert result.reason == f"option 'rate' of the node must be finite, got {value!r}"
    assert applied == [] and node.get_parameter("rate").value == 1.0
