import pytest

from rl_common.options import (
    coerce,
    describe,
    describe_shared,
    format_value,
    lookup,
    option_specs,
    validate,
)
from rl_common.seeding import SeedLike


class Thing:
    def __init__(self, desc, *, flag: bool = True, count: int = 3, rate: float = 0.5,
                 name: str = "x", limit: int | None = None, seed: SeedLike = None):
        pass


def test_option_specs_from_signature():
    specs = option_specs(Thing)
    assert list(specs) == ["flag", "count", "rate", "name", "limit", "seed"]
    assert specs["flag"].type is bool and specs["flag"].default is True
    assert specs["rate"].type is float
    assert specs["limit"].type is int and specs["limit"].optional
    assert specs["seed"].type is int and specs["seed"].optional
    assert "count" not in option_specs(Thing, exclude={"count"})


def test_validate_accepts_and_converts():
    out = validate(option_specs(Thing), {"rate": 1, "limit": None, "seed": 4}, "thing")
    assert out == {"rate": 1.0, "limit": None, "seed": 4}
    assert type(out["rate"]) is float


@pytest.mark.parametrize(
    "options,error,match",
    [
        ({"nope": 1}, ValueError, "unknown option.*valid options: count, flag"),
        ({"flag": 1}, TypeError, "'flag' of thing must be bool"),
        ({"count": 2.0}, TypeError, "must be int"),
        ({"count": True}, TypeError, "must be int"),
        ({"rate": "fast"}, TypeError, "must be float"),
        ({"count": None}, TypeError, "must be int"),
        ({"rate": float("nan")}, ValueError, "'rate' of thing must be finite, got nan"),
        ({"rate": float("inf")}, ValueError, "'rate' of thing must be finite, got inf"),
        ({"rate": -float("inf")}, ValueError, "must be finite, got -inf"),
    ],
)
def test_validate_rejects(options, error, match):
    with pytest.raises(error, match=match):
        validate(option_specs(Thing), options, "thing")


def test_lookup_lists_valid_names():
    assert lookup({"a": 1}, "a", "agent") == 1
    with pytest.raises(ValueError, match="unknown agent 'b'; valid names: a, c"):
        lookup({"c": 2, "a": 1}, "b", "agent")


def test_coerce_keeps_strings():
    assert coerce(option_specs(Thing)["name"], "y", "thing") == "y"


class Documented:
    """A component.

    Args:
        desc: not an option.
        flag: turns the thing on, over
            two lines with ``literal`` text.
        rate: how fast.
    """

    def __init__(self, desc, *, flag: bool = True, rate: float = 0.5):
        pass


class Other:
    """Another.

    Args:
        rate: the other's rate.
    """

    def __init__(self, desc, *, rate: float = 0.5):
        pass


def test_help_comes_from_the_args_section():
    specs = option_specs(Documented)
    assert specs["flag"].help == "turns the thing on, over two lines with literal text."
    assert specs["rate"].help == "how fast."
    assert option_specs(Thing)["count"].help == ""


def test_describe_and_format_value():
    specs = option_specs(Documented)
    assert describe(specs["flag"]) == "flag (bool, default true): turns the thing on, over " \
        "two lines with literal text."
    assert [format_value(v) for v in (False, 3, 0.5, "", "x", None)] == \
        ["false", "3", "0.5", "''", "x", "none"]


def test_describe_shared_groups_owners_by_help_and_default():
    owners = {"a": option_specs(Documented), "b": option_specs(Other)}
    entries = describe_shared(owners, "thing")
    assert entries == [
        "flag (bool): turns the thing on, over two lines with literal text. "
        "[default true for a]",
        "rate (float): a: how fast; b: the other's rate. [default 0.5 (every thing)]",
    ]
