import numpy as np
import pytest

from rl_common import make_rng


def test_same_seed_same_stream():
    assert np.array_equal(make_rng(5).random(10), make_rng(5).random(10))
    assert not np.array_equal(make_rng(5).random(10), make_rng(6).random(10))


def test_generator_is_shared_not_copied():
    rng = np.random.default_rng(1)
    assert make_rng(rng) is rng


@pytest.mark.parametrize("bad", [1.5, True, "3", [1]])
def test_bad_seed_type(bad):
    with pytest.raises(TypeError, match="seed must be"):
        make_rng(bad)


def test_negative_seed():
    with pytest.raises(ValueError, match=">= 0"):
        make_rng(-1)
