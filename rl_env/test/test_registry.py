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


ORIGINAL_NAMES = ["taxi", "fuelworld", "mcar", "cartpole", "lightworld", "car2to7", "car7to2",
                  "carrandom", "fourrooms", "tworooms", "energy", "stocks"]


def test_all_twelve_original_names_are_registered():
    assert set(ORIGINAL_NAMES) <= set(ENVIRONMENTS)


def test_names_fix_their_options():
    assert make("car7to2", seed=0).sensation()[:2].tolist() == [2.0, 7.0]
    assert make("car2to5", seed=0).sensation()[:2].tolist() == [5.0, 2.0]
    assert "random_velocities" not in option_specs("car2to7")
    assert make("carrandom", seed=0).planner_bins == (12, 48, 4, 10)
    assert ENVIRONMENTS["car2to7"].max_steps == 100 and ENVIRONMENTS["taxi"].max_steps == 1000


def test_option_types_are_checked_for_every_domain():
    for name in ENVIRONMENTS:
        for option in option_specs(name).values():
            if option.type is bool:
                with pytest.raises(TypeError, match=option.name):
                    make(name, **{option.name: 1})
