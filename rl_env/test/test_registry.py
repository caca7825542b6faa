import pytest

from rl_env import ENVIRONMENTS, make, option_specs


def test_every_registered_name_builds_with_defaults():
    for name in ENVIRONMENTS:
        env = make(name, seed=1)
        assert env.sensation().shape == env.min_state.shape


def test_options_come_from_the_constructor():
    specs = option_specs("taxi")
    assert specs["stochastic"].type is bool and specs["stochastic"].default is True
    assert specs["seed"].optional


def test_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match="unknown environment 'cab'; valid names: .*taxi"):
        make("cab")


def test_unknown_option_lists_valid_options():
    with pytest.raises(ValueError, match="valid options: seed, stochastic"):
        make("taxi", delay=2)


def test_wrong_option_type():
    with pytest.raises(TypeError, match="must be bool"):
        make("taxi", stochastic="yes")
