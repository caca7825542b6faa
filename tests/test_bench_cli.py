"""The benchmarks' command lines: every flag explained, seeds given as experiment takes them."""

import importlib.util

import pytest

from conftest import WS_ROOT


def bench(name):
    spec = importlib.util.spec_from_file_location(name, WS_ROOT / "tests" / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_sample_efficiency_flags_have_help_and_seeds_are_a_list():
    parser = bench("sample_efficiency").build_parser()
    for action in parser._actions:
        assert action.help, f"{action.option_strings} has no help"
    assert parser.parse_args(["--seeds", "1-3,7"]).seeds == (1, 2, 3, 7)
    assert parser.parse_args([]).seeds == (0, 1, 2, 3, 4)
    with pytest.raises(SystemExit):
        parser.parse_args(["--seeds", "3-1"])
