"""The one family of argument checks (curiosity_replay.validation) and the facts it replaced twice over."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from curiosity_replay.algos.curiosity import HEADS, CuriosityEnsemble, active_heads
from curiosity_replay.experiments.config import CuriosityParams, load_config
from curiosity_replay.experiments.config_fields import ConfigError
from curiosity_replay.validation import check_bool, check_choice, check_flag, check_int, check_real, check_sequence


@pytest.mark.parametrize(("call", "message"), [
    (lambda: check_int("capacity", 0, 1), "capacity must be an integer >= 1; got 0"),
    (lambda: check_int("n", 7, 0, 5), "n must be an integer in [0, 5]; got 7"),
    (lambda: check_int("n", 7, None, 5), "n must be an integer <= 5; got 7"),
    (lambda: check_int("n", True), "n must be an integer; got True"),
    (lambda: check_int("n", 2.0, 1), "n must be an integer >= 1; got 2.0"),
    (lambda: check_real("tau", 0, 0.0, 1.0, low_open=True), "tau must be a finite number in (0.0, 1.0]; got 0"),
    (lambda: check_real("b", 1.0, 0.0, 1.0, high_open=True), "b must be a finite number in [0.0, 1.0); got 1.0"),
    (lambda: check_real("m", 0.0, 0.0, low_open=True), "m must be a finite number > 0.0; got 0.0"),
    (lambda: check_real("w", -1, 0.0), "w must be a finite number >= 0.0; got -1"),
    (lambda: check_real("x", math.nan), "x must be a finite number; got nan"),
    (lambda: check_real("x", "1.5"), "x must be a finite number; got '1.5'"),
    (lambda: check_real("x", False), "x must be a finite number; got False"),
    (lambda: check_bool("flag", 1), "flag must be true or false; got 1"),
    (lambda: check_bool("flag", np.True_), "flag must be true or false; got np.True_"),
    (lambda: check_flag("flag", "no"), "flag must be true or false; got 'no'"),
    (lambda: check_choice("feed", "old", ("evicted", "new")), "feed must be one of 'evicted', 'new'; got 'old'"),
    (lambda: check_sequence("h", 256), "h must be a list; got 256"),
    (lambda: check_sequence("h", "ab"), "h must be a list; got 'ab'"),
    (lambda: check_sequence("w", [0, 1], 3), "w must be a list of 3 entries (it has 2); got [0, 1]"),
    (lambda: check_sequence("h", (), min_length=1), "h must be a list of at least 1 entry; got ()"),
    (lambda: check_int("t", -1, 0, hint="-1 = unknown"), "t must be an integer >= 0; got -1; -1 = unknown"),
])
def test_one_message_format(call, message):
    with pytest.raises(ValueError) as info:
        call()
    assert str(info.value) == message


def test_values_come_back_normalised():
    assert check_int("n", np.int64(3), 1) == 3 and type(check_int("n", np.int64(3), 1)) is int
    assert check_real("x", 1) == 1.0 and type(check_real("x", np.float32(0.5))) is float
    assert check_real("x", 1.0, 0.0, 1.0) == 1.0  # closed bounds include the ends
    assert check_sequence("h", [1, 2]) == (1, 2)
    assert check_choice("c", "a", ["a"]) == "a" and check_bool("b", False) is False
    assert check_flag("b", np.True_) is True and check_flag("b", np.False_) is False and check_flag("b", True) is True


def test_a_given_error_class_carries_the_field():
    def error(message: str) -> ConfigError:
        return ConfigError(message, ("sac", "lr"))

    with pytest.raises(ConfigError) as info:
        check_real("sac.lr", -1.0, 0.0, low_open=True, error=error)
    assert info.value.paths == (("sac", "lr"),) and isinstance(info.value, ValueError)
    assert str(info.value) == "sac.lr must be a finite number > 0.0; got -1.0"


def test_config_field_checks_keep_raising_config_error_with_the_path():
    with pytest.raises(ConfigError) as info:
        load_config("pendulum", "prolonged", overrides={"detector.n": 0})
    assert ("detector", "n") in info.value.paths


@pytest.mark.parametrize(("weights", "train_all"),
                         list(itertools.product(itertools.product((0.0, 0.5, 1.0), repeat=3), (False, True))))
def test_config_and_ensemble_agree_on_the_active_heads(weights, train_all):
    """One rule (algos.curiosity.active_heads) for both; config names the heads by their weight fields."""
    if not any(weights):  # both refuse all-zero weights
        with pytest.raises(ValueError, match="must not all be 0"):
            CuriosityEnsemble(3, 1, weights=weights)
        return
    params = CuriosityParams(1, weights, 0.34, "evicted", train_all, False)
    ensemble = CuriosityEnsemble(3, 1, weights=weights, train_zero_weight_heads=train_all, hidden=(4,),
                                 fifo_capacity=8, batch_size=2)
    by_field = dict(zip(("w_fwd", "w_inv", "w_rew"), HEADS, strict=True))
    assert tuple(by_field[h] for h in params.active_heads) == ensemble.active_heads
    assert ensemble.active_heads == active_heads(weights, train_all)
    assert ensemble.active_heads == tuple(h for h, w in zip(HEADS, weights, strict=True) if w != 0 or train_all)
