"""Workspace tests: every test process gets its own ROS_DOMAIN_ID, discovery on localhost."""

import sys
from pathlib import Path

import pytest

from rl_common.testing import isolate_ros

WS_ROOT = Path(__file__).resolve().parents[1]
HELPERS = Path(__file__).resolve().parent / "helpers"

isolate_ros()


@pytest.fixture
def ws_root() -> Path:
    return WS_ROOT


@pytest.fixture
def python() -> str:
    return sys.executable
