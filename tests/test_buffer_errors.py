"""Bad input gets a clear ValueError naming the parameter, and the buffer stays usable and loses nothing."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from curiosity_replay.algos.buffers import BUFFER_NAMES, make_buffer
from helpers import push_stream, random_curiosity

DETECTOR = dict(n=20, k=50, m=1.5)


def build(name, capacity=100, **kw):
    params = {**DETECTOR, **kw} if name in ("hrbts", "hcb_ts") else kw
    return make_buffer(name, capacity, 3, 2, seed=0, **params)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(name="lifo"),
         r"buffer name must be one of 'fifo', 'hrb', 'mtr', 'hrbts', 'hcb', 'hcb_ts', 'oracle'; got 'lifo'"),
        (dict(name="fifo", capacity=0), r"capacity must be an integer >= 1; got 0"),
        (dict(name="hrb", capacity=-5), r"capacity must be an integer >= 1"),
        (dict(name="hrb", capacity=10.5), r"capacity must be an integer"),
        (dict(name="hrb", fifo_frac=0.0), r"fifo_frac must be a finite number in \(0.0, 1.0\); got 0.0; paper: 0.05"),
        (dict(name="hcb", fifo_frac=1.0), r"fifo_frac must be a finite number in \(0.0, 1.0\)"),
        (dict(name="hrbts", fifo_frac=-0.1, n=5, k=5, m=1.0), r"fifo_frac"),
        (dict(name="hrb", capacity=10), r"leaves a front of 0 .*\(raise capacity\)"),
        (dict(name="mtr", capacity=2, n_sub=3), r"capacity 2 is smaller than n_sub=3"),
        (dict(name="mtr", beta=1.5),
         r"beta \(promotion probability\) must be a finite number in \[0.0, 1.0\]; got 1.5"),
        (dict(name="mtr", mtr_variant="fast"), r"mtr_variant must be one of 'default', 'kaplanis'; got 'fast'"),
        (dict(name="hrbts"), r"needs the detector parameters n, k and m"),
        (dict(name="hcb_ts", n=0, k=5, m=1.0), r"\bn\b"),
        (dict(name="fifo", obs_dim=0), r"obs_dim must be an integer >= 1"),
        (dict(name="fifo", seed=-1), r"seed must be an integer >= 0"),
        (dict(name="oracle", oracle_boundaries=[-3]), r"oracle_boundaries must be a list of step indices"),
    ],
)
def test_bad_construction_parameters(kwargs, match):
    args = dict(capacity=100, obs_dim=3, act_dim=2, seed=0) | kwargs
    with pytest.raises(ValueError, match=match):
        make_buffer(**args)


def test_the_parameters_after_the_seed_are_keyword_only():
    # Positional, the 20 meant as MTR's n_sub would land in the fifo_frac that MTR ignores.
    with pytest.raises(TypeError, match="positional"):
        make_buffer("mtr", 100, 3, 2, 0, 20)  # type: ignore[misc]
    assert make_buffer("mtr", 100, 3, 2, 0, n_sub=20).config()["n_sub"] == 20


GOOD = dict(obs=np.zeros(3), action=np.zeros(2), reward=0.0, next_obs=np.zeros(3), terminated=False)

BAD_ADDS = [
    (dict(obs=np.zeros(4)), r"obs has shape \(4,\); expected \(3,\)"),
    (dict(obs=np.zeros((2, 2, 3))), r"obs has shape \(2, 2, 3\)"),
    (dict(action=np.zeros(3)), r"action has shape \(3,\); expected \(2,\)"),
    (dict(next_obs=np.zeros(2)), r"next_obs has shape"),
    (dict(obs=np.array(["a", "b", "c"])), r"obs has dtype <U1; expected a real numeric array"),
    (dict(action=np.zeros(2, complex)), r"action has dtype complex128"),
    (dict(obs=np.array([0.0, np.nan, 0.0])), r"obs holds NaN or inf"),
    (dict(reward=np.inf), r"reward is inf; it must be finite"),
    (dict(reward="1"), r"reward must be a real number"),
    (dict(reward=np.zeros(2)), r"reward has shape \(2,\); expected a scalar"),
    (dict(terminated=2), r"terminated must be a bool"),
    (dict(task=-1), r"task must be an integer id in \[0, 32767\]"),
    (dict(task=1.5), r"task must be an integer"),
    (dict(step=-4), r"step must be >= 0"),
    (dict(curiosity=np.nan), r"curiosity is nan; it must be finite \(pass curiosity=None"),
]


@pytest.mark.parametrize("name", BUFFER_NAMES)
@pytest.mark.parametrize("bad, match", BAD_ADDS)
def test_bad_add_raises_and_leaves_the_buffer_untouched(name, bad, match):
    buf = build(name)
    push_stream(buf, 0, 150, curiosity=random_curiosity)
    before = copy.deepcopy(buf.state_dict())
    fields = GOOD | dict(task=0, step=150, curiosity=1.0) | bad
    with pytest.raises(ValueError, match=match):
        buf.add(fields.pop("obs"), fields.pop("action"), fields.pop("reward"), fields.pop("next_obs"),
                fields.pop("terminated"), **fields)
    assert_same_state(before, buf.state_dict())
    push_stream(buf, 150, 160, curiosity=random_curiosity)  # still usable
    assert len(buf.sample(32)) == 32


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(obs=np.zeros((4, 3)), reward=np.zeros(5)), r"reward has shape \(5,\); expected a scalar or shape \(4,\)"),
        (dict(obs=np.zeros((4, 3)), action=np.zeros((3, 2))), r"action has shape \(3, 2\); expected \(4, 2\)"),
        (dict(obs=np.zeros((4, 3)), curiosity=np.array([1.0, np.nan, 1.0, 1.0])), r"curiosity must be finite"),
        (dict(obs=np.zeros((0, 3))), r"obs holds 0 transitions"),
    ],
)
def test_bad_batch_add_stores_nothing(bad, match):
    buf = build("hcb")
    push_stream(buf, 0, 150, curiosity=random_curiosity)
    before = copy.deepcopy(buf.state_dict())
    k = bad["obs"].shape[0]
    fields = dict(obs=np.zeros((k, 3)), action=np.zeros((k, 2)), reward=np.zeros(k), next_obs=np.zeros((k, 3)),
                  terminated=np.zeros(k, bool), task=0, step=np.arange(k), curiosity=np.ones(k)) | bad
    with pytest.raises(ValueError, match=match):
        buf.add(fields.pop("obs"), fields.pop("action"), fields.pop("reward"), fields.pop("next_obs"),
                fields.pop("terminated"), **fields)
    assert_same_state(before, buf.state_dict())


@pytest.mark.parametrize("name", ["hrbts", "hcb", "hcb_ts"])
def test_curiosity_buffers_require_curiosity(name):
    buf = build(name)
    with pytest.raises(ValueError, match=rf"buffer '{name}' orders or splits its data by curiosity"):
        buf.add(**GOOD, task=0, step=0)
    assert len(buf) == 0


@pytest.mark.parametrize("name", BUFFER_NAMES)
def test_sampling_more_than_stored_or_nothing(name):
    buf = build(name)
    with pytest.raises(ValueError, match=r"batch_size 1 is larger than the 0 transitions stored"):
        buf.sample(1)
    push_stream(buf, 0, 40, curiosity=random_curiosity)
    with pytest.raises(ValueError, match=r"batch_size 41 is larger than the 40 transitions stored"):
        buf.sample(41)
    with pytest.raises(ValueError, match=r"batch_size must be an integer >= 1; got 0"):
        buf.sample(0)
    assert len(buf.sample(40)) == 40


def test_state_dict_from_another_kind_or_configuration_is_refused():
    hrb, fifo = build("hrb"), build("fifo")
    push_stream(fifo, 0, 30)
    before = copy.deepcopy(hrb.state_dict())
    with pytest.raises(ValueError, match=r"state_dict is from a 'fifo' buffer but this buffer is 'hrb'"):
        hrb.load_state_dict(fifo.state_dict())
    with pytest.raises(ValueError, match=r"configuration differs .*capacity"):
        hrb.load_state_dict(build("hrb", capacity=200).state_dict())
    with pytest.raises(ValueError, match=r"configuration differs .*'n_sub'"):
        build("mtr").load_state_dict(build("mtr", n_sub=5).state_dict())
    with pytest.raises(ValueError, match=r"must be a dict produced by ReplayBuffer.state_dict"):
        hrb.load_state_dict({"foo": 1})
    assert_same_state(before, hrb.state_dict())


def assert_same_state(a, b):
    """Recursively equal (numpy arrays compared exactly, NaNs equal)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_same_state(a[key], b[key])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same_state(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b


@pytest.mark.parametrize("name", ["hcb", "hcb_ts"])
def test_negative_curiosity_is_refused_where_it_is_the_key(name):
    # Accepted, it became a key that load_state_dict refuses: the buffer's checkpoints could not be loaded.
    buf = build(name)
    push_stream(buf, 0, 150, curiosity=random_curiosity)
    before = copy.deepcopy(buf.state_dict())
    with pytest.raises(ValueError, match=rf"curiosity must be >= 0 for buffer '{name}'.*got -0\.5"):
        buf.add(**GOOD, task=0, step=150, curiosity=-0.5)
    with pytest.raises(ValueError, match=rf"curiosity must be >= 0 for buffer '{name}'.*got -2\.0"):
        buf.add(np.zeros((3, 3)), np.zeros((3, 2)), np.zeros(3), np.zeros((3, 3)), np.zeros(3, bool), task=0,
                step=np.arange(150, 153), curiosity=np.array([1.0, -2.0, 0.0]))
    assert_same_state(before, buf.state_dict())
    buf.add(**GOOD, task=0, step=150, curiosity=0.0)  # zero is a curiosity
    fresh = build(name)
    fresh.load_state_dict(buf.state_dict())
    assert len(fresh) == len(buf)


def test_negative_curiosity_still_feeds_the_detector_of_hrbts():
    # hrbts keys by uniform draws; its detector counts negative values (algos/detector.py), and its state loads.
    buf = build("hrbts")
    push_stream(buf, 0, 150, curiosity=lambda idx: -random_curiosity(idx))
    build("hrbts").load_state_dict(buf.state_dict())


@pytest.mark.parametrize(
    "slots, match",
    [
        (np.array([1.7]), r"slots must be a 1-d array of integer storage slots .*got dtype float64"),
        (np.array([[1]]), r"got dtype int64, shape \(1, 1\)"),
        (np.array([-1]), r"slots must lie in \[0, 100\), the storage slots; got \[-1\]"),
        ([3, 100], r"got \[100\]"),
    ],
)
def test_sample_info_refuses_slots_it_would_cast_or_wrap(slots, match):
    buf = build("fifo")
    push_stream(buf, 0, 100)  # full: before, slot -1 was read as the last slot and 1.7 as slot 1
    with pytest.raises(ValueError, match=match):
        buf.sample_info(slots)
    assert buf.sample_info([]).slot.shape == (0,)
    batch, info = buf.sample(8, with_info=True)
    np.testing.assert_array_equal(buf.sample_info(info.slot).step, info.step)
