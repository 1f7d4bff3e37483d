"""Bad input gets a clear ValueError naming the parameter, and the buffer stays usable and loses nothing."""

from __future__ import annotations

import copy
import re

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
        (dict(name="oracle", oracle_boundaries=[100, 100]),
         r"oracle_boundaries must be .*strictly increasing.*got \[100, 100\]; .*drop the repeated"),
        (dict(name="oracle", oracle_boundaries=[200, 100]),
         r"oracle_boundaries must be .*strictly increasing.*got \[200, 100\]; .*sort"),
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
        assert a == b or (a != a and b != b)  # a NaN scalar (e.g. a fresh detector's statistic) equals a NaN


NEEDS_CURIOSITY = [("hrbts", {}), ("hrbts", dict(detector_kind="logshift")), ("hcb", {}), ("hcb_ts", {}),
                   ("hcb_ts", dict(detector_kind="logshift"))]


@pytest.mark.parametrize("name, kw", NEEDS_CURIOSITY)
def test_negative_curiosity_is_refused_by_every_buffer_that_needs_curiosity(name, kw):
    # Accepted, it became a key that load_state_dict refuses (hcb, hcb_ts), or the log-shift detector raised on
    # it C_f adds later, from an unrelated add, with a storage slot lost (hrbts): a curiosity is >= 0, SPEC §3.5.
    buf = build(name, **kw)
    push_stream(buf, 0, 150, curiosity=random_curiosity)
    before = copy.deepcopy(buf.state_dict())
    with pytest.raises(ValueError, match=rf"curiosity must be >= 0 for buffer '{name}'.*got -0\.5"):
        buf.add(**GOOD, task=0, step=150, curiosity=-0.5)
    with pytest.raises(ValueError, match=rf"curiosity must be >= 0 for buffer '{name}'.*got -2\.0"):
        buf.add(np.zeros((3, 3)), np.zeros((3, 2)), np.zeros(3), np.zeros((3, 3)), np.zeros(3, bool), task=0,
                step=np.arange(150, 153), curiosity=np.array([1.0, -2.0, 0.0]))
    assert_same_state(before, buf.state_dict())
    buf.add(**GOOD, task=0, step=150, curiosity=0.0)  # zero is a curiosity
    push_stream(buf, 151, 200, curiosity=random_curiosity)  # past the front: every row reaches the detector
    fresh = build(name, **kw)
    fresh.load_state_dict(buf.state_dict())
    assert len(fresh) == len(buf)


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


def alternating(name="oracle", **kw):
    """95 sub-reservoirs (C_r = 95, cap 1 each, all still used): the task alternates over the first 95 offers;
    of the rows still in the front (95..99, tasks 0, 0, 1, 1, 1) the third is the next boundary."""
    buf = build(name, **kw)
    for t, task in enumerate([t % 2 for t in range(95)] + [0, 0, 1, 1, 1]):
        buf.add(**GOOD, task=task, step=t)
    assert buf.boundaries[-1][2] == 95 and len(buf) == 100
    return buf


def add_three(buf, start):
    buf.add(np.zeros((3, 3)), np.zeros((3, 2)), np.zeros(3), np.zeros((3, 3)), np.zeros(3, bool), task=0,
            step=np.arange(start, start + 3))


@pytest.mark.parametrize("batch", [False, True])
def test_a_boundary_beyond_the_reservoirs_capacity_raises_and_stores_nothing(batch):
    # Before, the 96th sub-reservoir left cap = 95 // 96 = 0: every later row was dropped, silently, forever.
    buf = alternating()
    if not batch:
        push_stream(buf, 100, 102)  # offers rows 95 and 96: no boundary
    before = copy.deepcopy(buf.state_dict())
    for _ in range(2):  # the same offer again raises again
        with pytest.raises(ValueError, match=r"long-term reservoir of 95 rows cannot hold 96 sub-reservoirs .*"
                                             r"larger buffer.*larger detector k.*fewer boundaries"):
            if batch:  # its third row offers row 97: the first two are not kept either
                add_three(buf, 100)
            else:
                push_stream(buf, 102, 103)
        assert_same_state(before, buf.state_dict())
    assert len(buf.sample(8)) == 8
    build("oracle").load_state_dict(buf.state_dict())


def test_forced_boundaries_beyond_the_reservoirs_capacity_raise():
    # A list longer than C_r is fine until its boundaries fire: only the 96th sub-reservoir is refused.
    buf = build("oracle", oracle_boundaries=list(range(1, 400)))
    push_stream(buf, 0, 100)
    with pytest.raises(ValueError, match=r"reservoir of 95 rows cannot hold 96 sub-reservoirs"):
        push_stream(buf, 100, 101)
    assert len(buf.boundaries) == 94 and buf.n_added == 100


def test_boundaries_ignored_at_max_subreservoirs_do_not_raise():
    buf = alternating(max_subreservoirs=95)
    add_three(buf, 100)
    assert len(buf.boundaries) == 94 and len(buf) == 100


@pytest.mark.parametrize("kw", [dict(record_trace=True), dict(task_similarity=True)])
def test_a_detected_boundary_beyond_the_reservoirs_capacity_leaves_the_detector_as_it_was(kw):
    # C_r = 38; the SNR rule fires at every spike of 100 (every 6th offer), until the 39th sub-reservoir.
    buf = make_buffer("hrbts", 40, 3, 2, seed=0, n=3, k=1, m=1.0, **kw)
    spikes = lambda idx: np.where(idx % 6 == 5, 100.0, 1.0 + 0.01 * (idx % 3))  # noqa: E731
    with pytest.raises(ValueError, match=r"reservoir of 38 rows cannot hold 39 sub-reservoirs"):
        push_stream(buf, 0, 1000, curiosity=spikes)
    stopped = buf.n_added
    before = copy.deepcopy(buf.state_dict())
    with pytest.raises(ValueError, match=r"the boundary found at step 227 would open sub-reservoir 39"):
        push_stream(buf, stopped, stopped + 1, curiosity=spikes)
    assert_same_state(before, buf.state_dict())
    make_buffer("hrbts", 40, 3, 2, seed=0, n=3, k=1, m=1.0, **kw).load_state_dict(buf.state_dict())


@pytest.mark.parametrize(
    "field, dtype, value",
    [
        ("rows", np.float64, 1e39),  # cast to float32 on loading: inf
        ("param", np.float64, 1e39),  # inf
        ("step", np.uint64, 2**63 + 5),  # wraps to a negative int64
        ("task", np.int64, 1),
        ("curiosity", np.float32, 0.5),  # narrower: refused too, a state holds exactly what the storage writes
        ("free", np.int32, None),
    ],
)
def test_a_storage_state_of_other_dtypes_is_refused(field, dtype, value):
    buf = build("fifo")
    push_stream(buf, 0, 50)
    state = copy.deepcopy(buf.state_dict())
    expected = state["storage"][field].dtype
    state["storage"][field] = state["storage"][field].astype(dtype)
    if value is not None:
        state["storage"][field].flat[1] = value
    fresh = build("fifo")
    before = copy.deepcopy(fresh.state_dict())
    with pytest.raises(ValueError, match=rf"state entry 'storage.{field}' has dtype {np.dtype(dtype)}; "
                                         rf"expected {expected}, the dtype the storage writes"):
        fresh.load_state_dict(state)
    assert_same_state(before, fresh.state_dict())


def filled(name, **kw):
    buf = build(name, **kw)
    push_stream(buf, 0, 150, task_of=lambda idx: idx // 60, curiosity=random_curiosity)
    return buf


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda b: b.sample(4, with_info="no"), "with_info"),  # before: a (batch, info) tuple
        (lambda b: b.sample(4, with_info=1), "with_info"),
        (lambda b: b.sample(4, with_info=None), "with_info"),
        (lambda b: b.composition(exclude_fifo="no"), "exclude_fifo"),  # before: the front left out
        (lambda b: b.composition_counts(exclude_fifo=0), "exclude_fifo"),
    ],
)
def test_non_bool_flags_of_sample_and_composition_are_refused(call, name):
    buf = filled("hrb")
    before = copy.deepcopy(buf.state_dict())
    with pytest.raises(ValueError, match=rf"^{name} must be true or false; got "):
        call(buf)
    assert_same_state(before, buf.state_dict())  # nothing drawn


@pytest.mark.parametrize("name", BUFFER_NAMES)
@pytest.mark.parametrize("flag", ["record_trace", "no_waste", "task_similarity"])
@pytest.mark.parametrize("value", [1, "no", None])
def test_non_bool_flags_of_make_buffer_are_refused_by_every_buffer(name, flag, value):
    # Before, record_trace=1 built a buffer (and "no" turned the trace on); the buffers that ignore a flag
    # refuse a bad one too: one parameter set builds every buffer.
    with pytest.raises(ValueError, match=rf"^{flag} must be true or false; got {value!r}"):
        build(name, **{flag: value})


def test_numpy_bools_still_work_as_flags():
    buf = filled("hrb")
    batch, info = buf.sample(4, with_info=np.True_)
    assert len(info) == 4 and not isinstance(buf.sample(4, with_info=np.False_), tuple)
    assert buf.composition(exclude_fifo=np.True_) == buf.composition(exclude_fifo=True)
    assert buf.composition_counts(np.False_) == buf.composition_counts(False)
    assert build("hrbts", record_trace=np.True_).detector.record_trace is True


def _heap(state):
    return state["policy"]["long"]["heap"]


def _sub(state):
    return state["policy"]["long"]["subs"][0]


@pytest.mark.parametrize(
    "name, kw, where, path, field, dtype, value",
    [
        # float128 keys overflow float64 to an inf key on loading (curiosity keys have no upper bound)
        ("hcb", {}, _heap, "policy.long.heap", "keys", np.longdouble, np.longdouble(10) ** 400),
        ("hcb", {}, _heap, "policy.long.heap", "keys", np.float32, None),
        # uint64 arrivals beyond int64 wrap when the heap is saved again
        ("hrb", {}, _heap, "policy.long.heap", "arrivals", np.uint64, 2**63 + 5),
        ("hrb", {}, _heap, "policy.long.heap", "slots", np.int32, None),
        ("hrb", {}, _heap, "policy.long.heap", "members", np.uint64, None),
        ("hrbts", {}, _sub, "policy.long.subs[0]", "keys", np.longdouble, None),
        ("hcb_ts", {}, _sub, "policy.long.subs[0]", "arrivals", np.uint64, None),
        ("hrb", {}, lambda s: s["policy"]["front"], "policy.front", "slots", np.int32, None),
        ("mtr", {}, lambda s: s["policy"]["parts"][1], "policy.parts[1]", "slots", np.uint64, None),
        ("hrb", {}, lambda s: s, "", "arrival", np.uint64, None),
        ("oracle", {}, lambda s: s["policy"]["long"], "policy.long", "residual", np.int32, None),
        ("oracle", {}, lambda s: s["policy"]["long"], "policy.long", "boundary_log", np.uint64, None),
        ("hrbts", dict(record_trace=True), lambda s: s["policy"]["long"], "policy.long", "offered_steps",
         np.uint64, None),
    ],
)
def test_a_policy_state_of_other_dtypes_is_refused(name, kw, where, path, field, dtype, value):
    state = copy.deepcopy(filled(name, **kw).state_dict())
    part = where(state)
    expected = part[field].dtype
    assert part[field].size, "the test needs a non-empty array"
    part[field] = part[field].astype(dtype)
    if value is not None:
        part[field].flat[-1] = value  # the last heap entry: a leaf, so the heap order still holds
    fresh = build(name, **kw)
    before = copy.deepcopy(fresh.state_dict())
    entry = f"{path}.{field}" if path else field
    with pytest.raises(ValueError, match=rf"state entry '{re.escape(entry)}' has dtype {np.dtype(dtype)}; "
                                         rf"expected {expected}, the dtype the buffer writes"):
        fresh.load_state_dict(state)
    assert_same_state(before, fresh.state_dict())


def test_n_added_beyond_int64_is_refused():
    # the arrival counter stamps n_added into an int64 array: a larger one would fail at the next add
    state = copy.deepcopy(filled("hrb").state_dict())
    state["n_added"] = 2**63
    with pytest.raises(ValueError, match=r"state entry 'n_added' must be an integer in \[0, 9223372036854775807\]"):
        build("hrb").load_state_dict(state)
