import pytest

from rl_agent.registry import AGENTS, agent_options
from rl_env.registry import ENVIRONMENTS
from rl_env.registry import option_specs as env_options
from rl_experiment.catalog import options
from rl_experiment.cli import build_parser
from rl_experiment.config import parse_seeds, resolve

# Every flag of the release's runner (rl.cc), by its original name.
ORIGINAL_FLAGS = (
    "agent env nepisodes seed gamma discountfactor epsilon alpha initialvalue lambda actrate "
    "m model planner explore combo nmodels reltrans abstrans history nstates k v b n filename "
    "deterministic stochastic delay lag nolag highvar nsectors nstocks prints"
).split()
OURS = "rollouts bins seeds workers backend config out plot".split()


def parser_flags():
    return {s for action in build_parser()._actions for s in action.option_strings}


def test_every_original_flag_and_ours_exists():
    missing = {f"--{name}" for name in ORIGINAL_FLAGS + OURS} - parser_flags()
    assert not missing


def test_catalog_is_every_registry_option_with_help():
    expected = {n for a in AGENTS for n in agent_options(a)}
    expected |= {n for e in ENVIRONMENTS for n in env_options(e)}
    assert set(options()) == expected - {"seed"}
    for option in options().values():
        assert option.help and (option.agents or option.envs), option.name


@pytest.mark.parametrize("name", sorted(options()))
def test_every_option_flag_parses_to_its_typed_value(name):
    option = options()[name]
    parser = build_parser()
    if option.type is bool:
        assert getattr(parser.parse_args([f"--{name}"]), name) is True
        assert getattr(parser.parse_args([f"--{option.negation}"]), name) is False
    else:
        value = {int: "3", float: "0.25", str: "abc"}[option.type]
        assert getattr(parser.parse_args([f"--{name}", value]), name) == option.type(value)


def test_aliases_and_last_flag_wins():
    args = build_parser().parse_args(["--b", "0.5", "--discountfactor", "0.9", "--seed", "4"])
    assert (args.v, args.gamma, args.seeds) == (0.5, 0.9, (4,))
    args = build_parser().parse_args(["--reltrans", "--abstrans", "--seeds", "1-3", "--seed", "7"])
    assert (args.reltrans, args.seeds) == (False, (7,))


def test_resolve_routes_options_and_fills_defaults():
    config = resolve("texplore", "fuelworld", {"rollouts": 5, "highvar": True, "gamma": 1})
    assert config.agent_options["rollouts"] == 5
    assert config.agent_options["gamma"] == 1.0 and isinstance(config.agent_options["gamma"], float)
    assert config.agent_options["nmodels"] == 5  # the texplore preset
    assert config.env_options == {"highvar": True, "stochastic": True}
    assert "seed" not in config.agent_options and "seed" not in config.env_options


def test_resolve_rejects_an_option_neither_takes_and_lists_what_they_take():
    with pytest.raises(ValueError) as info:
        resolve("qlearner", "taxi", {"model": "m5tree"})
    message = str(info.value)
    assert "'qlearner'" in message and "'taxi'" in message
    assert "--alpha" in message and "--stochastic/--deterministic" in message
    with pytest.raises(ValueError, match="lag"):
        resolve("qlearner", "taxi", {"lag": True})


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"agent": "nope"}, "unknown agent 'nope'; valid names:"),
        ({"env": "nope"}, "unknown environment 'nope'"),
        ({"options": {"alpha": "high"}}, "must be float"),
        ({"options": {"seed": 3}}, "--seed or --seeds"),
        ({"nepisodes": 0}, "nepisodes"),
        ({"seeds": ()}, "seeds"),
    ],
)
def test_resolve_errors(kwargs, match):
    args = {"agent": "qlearner", "env": "taxi", "options": {}, **kwargs}
    with pytest.raises((ValueError, TypeError), match=match):
        resolve(args.pop("agent"), args.pop("env"), args.pop("options"), **args)


def test_options_hash_ignores_seeds_and_episodes_only():
    base = resolve("qlearner", "taxi", {})
    assert resolve("qlearner", "taxi", {}, seeds=(5, 6), nepisodes=3).options_hash == \
        base.options_hash
    assert resolve("qlearner", "taxi", {"alpha": 0.5}).options_hash != base.options_hash
    assert resolve("qlearner", "taxi", {"stochastic": False}).options_hash != base.options_hash


def test_parse_seeds():
    assert parse_seeds("1-3") == (1, 2, 3)
    assert parse_seeds("1,3,5-7") == (1, 3, 5, 6, 7)
    assert parse_seeds(" 0 ") == (0,)
    for bad in ("", "a", "3-1", "1,1", "-1", "1-2-3", "1,,2"):
        with pytest.raises(ValueError):
            parse_seeds(bad)
