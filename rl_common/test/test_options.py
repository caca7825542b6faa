import pytest

from rl_common.options import coerce, lookup, option_specs, validate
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
