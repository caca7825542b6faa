import signal

import pytest

from rl_common.ros import EXIT_USAGE, run_node


@pytest.fixture
def saved_handlers():
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    yield
    for sig, handler in saved.items():
        signal.signal(sig, handler)


def test_signals_stay_ignored_after_run_node(saved_handlers):
    # a SIGINT while the process exits (ros2 launch stopping a node that ends on its own)
    # must not kill it with -2
    def bad_node():
        raise ValueError("bad parameter")

    assert run_node(bad_node, lambda prog: "usage", ["node"]) == EXIT_USAGE
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
