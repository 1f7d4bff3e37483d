"""Bad input to the SB3 adapter is refused when it is given, and a refused ``add`` stores nothing."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch

from curiosity_replay.algos.buffers import BUFFER_NAMES, CURIOSITY_BUFFERS
from curiosity_replay.integrations.sb3 import CuriosityLogCallback, CuriosityReplayBuffer

OBS = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
ACT = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
DETECTOR = dict(n=50, k=200, m=3.0)
PLAIN_KINDS = [k for k in BUFFER_NAMES if k not in CURIOSITY_BUFFERS]


def _weights(buf: CuriosityReplayBuffer) -> torch.Tensor:
    assert buf.ensemble is not None
    return torch.cat([p.detach().flatten() for p in buf.ensemble.nets["inverse"].parameter_list()])


def _buffer(kind: str = "oracle", n_envs: int = 1, **kwargs) -> CuriosityReplayBuffer:
    return CuriosityReplayBuffer(1000, OBS, ACT, "cpu", n_envs=n_envs, kind=kind, **kwargs)


def _add(buf: CuriosityReplayBuffer, infos: list[dict], done=None) -> None:
    n = buf.n_envs
    o = np.zeros((n, 2), np.float32)
    buf.add(o, o, np.zeros((n, 1), np.float32), np.zeros(n), np.zeros(n) if done is None else done, infos)


def _refused(buf: CuriosityReplayBuffer, infos: list[dict], match: str, done=None) -> None:
    """``add`` raises ``match`` and stores no row, task id or schedule step of the step."""
    before = (buf.size(), buf.n_seen, dict(buf.unknown_task_ids), list(buf.schedule_steps))
    with pytest.raises(ValueError, match=match):
        _add(buf, infos, done)
    assert (buf.size(), buf.n_seen, buf.unknown_task_ids, buf.schedule_steps) == before


@pytest.mark.parametrize("task", [1.7, True, "2", 2.0, -2, np.float64(1.0)])
def test_a_task_id_that_is_no_integer_from_minus_1_is_refused(task):
    buf = _buffer(kind="hrb", n_envs=2)
    _refused(buf, [{"task_id": 0}, {"task_id": task}],
             r"info\['task_id'\] of env 1 must be an integer in \[-1, 32767\]; got ")


def test_integer_task_ids_of_any_integer_type_are_stored():
    buf = _buffer(kind="hrb", n_envs=2)
    _add(buf, [{"task_id": np.int64(2)}, {"task_id": -1, "task_value": 1.2}])
    assert sorted(buf.composition()) == [2, 3]


@pytest.mark.parametrize("step", [41.9, 41.0, "41", True, -1])
def test_a_schedule_step_that_is_no_integer_from_0_is_refused(step):
    buf = _buffer(kind="fifo", n_envs=2)
    _add(buf, [{"schedule_step": 7}, {"schedule_step": 7}])
    _refused(buf, [{"schedule_step": 8}, {"schedule_step": step}],
             r"info\['schedule_step'\] of env 1 must be an integer >= 0; got ")
    assert buf.schedule_steps == [7, 7]


@pytest.mark.parametrize("done", [np.array([0.3]), np.array([2]), np.array([np.nan]), np.array(["1"]),
                                  np.array([None])])
def test_a_done_that_is_no_boolean_or_0_1_is_refused(done):
    _refused(_buffer(kind="fifo"), [{}], r"done must be one boolean \(or 0 / 1\) per env; got ", done=done)


@pytest.mark.parametrize("done", [np.array([True]), np.array([1.0]), np.array([1], np.int8), [True]])
def test_boolean_and_0_1_dones_terminate(done):
    buf = _buffer(kind="fifo")
    _add(buf, [{}], done=done)
    assert buf.buffer.storage.terminated[:1].tolist() == [True]


@pytest.mark.parametrize("flag", [0.3, "no", "False", 2, -1, np.nan, None, np.array([True, False])])
def test_a_truncation_flag_that_is_no_boolean_or_0_1_is_refused(flag):
    _refused(_buffer(kind="fifo", n_envs=2), [{"TimeLimit.truncated": False}, {"TimeLimit.truncated": flag}],
             r"info\['TimeLimit.truncated'\] of env 1 must be a boolean \(or 0 / 1\); got ", done=np.ones(2))


@pytest.mark.parametrize("flag", [True, np.True_, 1, np.int8(1), 1.0, False, np.False_, 0, np.int64(0), 0.0])
def test_boolean_and_0_1_truncation_flags_cancel_the_termination(flag):
    buf = _buffer(kind="fifo", n_envs=2)
    _add(buf, [{}, {"TimeLimit.truncated": flag}], done=np.ones(2))
    assert buf.buffer.storage.terminated[:2].tolist() == [True, not flag]


def test_a_truncation_flag_is_not_read_without_handle_timeout_termination():
    buf = _buffer(kind="fifo", handle_timeout_termination=False)
    _add(buf, [{"TimeLimit.truncated": True}], done=np.ones(1))
    assert buf.buffer.storage.terminated[:1].tolist() == [True]


@pytest.mark.parametrize("value", ["1.2", True, np.True_, np.nan, np.inf, -np.inf, 1e39, [1.2]])
@pytest.mark.parametrize("task", [{"task_id": 0}, {}, {"task_id": -1}], ids=["known", "no_task_id", "unknown"])
def test_a_task_value_that_is_no_finite_real_number_is_refused(task, value):
    buf = _buffer(kind="hrb", n_envs=2)
    _refused(buf, [{"task_id": -1, "task_value": 1.5}, {**task, "task_value": value}],
             r"info\['task_value'\] of env 1 must be a finite number.*; got ")
    assert buf.unknown_task_ids == {}


@pytest.mark.parametrize("value", [1.2, np.float32(1.5), np.float64(-0.25), 2, np.int64(3)])
def test_real_task_values_are_stored(value):
    buf = _buffer(kind="hrb", n_envs=3)
    _add(buf, [{"task_id": 0, "task_value": value}, {"task_value": value}, {"task_id": -1, "task_value": value}])
    assert buf.buffer.storage.param[:3].tolist() == [np.float32(value)] * 3
    assert buf.unknown_task_ids == {float(value): 3}


@pytest.mark.parametrize("value", ["no", "False", 0, 0.0, 1, None, np.False_])
def test_optimize_memory_usage_must_be_a_bool(value):
    with pytest.raises(ValueError, match=rf"optimize_memory_usage must be true or false; got {value!r}; pass "
                                         r"optimize_memory_usage=False"):
        _buffer(kind="fifo", optimize_memory_usage=value)


def test_optimize_memory_usage_true_is_refused_and_false_is_taken():
    with pytest.raises(ValueError, match=r"optimize_memory_usage=True is not supported: the curiosity_replay "
                                         r"buffers store next_obs in every row"):
        _buffer(kind="fifo", optimize_memory_usage=True)
    assert _buffer(kind="fifo", optimize_memory_usage=False).optimize_memory_usage is False


@pytest.mark.parametrize("value", ["no", 0, 1, None])
def test_handle_timeout_termination_must_be_a_bool(value):
    with pytest.raises(ValueError, match=f"handle_timeout_termination must be true or false; got {value!r}"):
        _buffer(kind="fifo", handle_timeout_termination=value)


CURIOSITY_ARGS = [dict(curiosity=dict(lr=5.0)), dict(curiosity_feed="new"), dict(curiosity_fifo_frac=0.2),
                  dict(curiosity_start=7), dict(curiosity_train_every=4), dict(curiosity_updates=2),
                  dict(curiosity_batch_score=True)]


@pytest.mark.parametrize("kind", PLAIN_KINDS)
@pytest.mark.parametrize("kwargs", CURIOSITY_ARGS, ids=lambda kw: next(iter(kw)))
def test_curiosity_arguments_for_a_kind_without_an_ensemble_are_refused(kind, kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ValueError, match=rf"kind='{kind}' trains no curiosity ensemble, so {name} would have no "
                                         r"effect; only 'hrbts', 'hcb', 'hcb_ts' train one"):
        _buffer(kind=kind, **kwargs)


@pytest.mark.parametrize("kind", BUFFER_NAMES)
def test_the_curiosity_defaults_and_paper_work_for_every_kind(kind):
    extra = DETECTOR if kind in ("hrbts", "hcb_ts") else {}
    default = _buffer(kind=kind, **extra)
    explicit = _buffer(kind=kind, curiosity=None, curiosity_feed=None, curiosity_fifo_frac=None, curiosity_start=None,
                       curiosity_train_every=1, curiosity_updates=None, curiosity_batch_score=False, **extra)
    paper = _buffer(kind=kind, paper=("pendulum", "prolonged"))  # the table's curiosity settings are no user's
    assert (default.ensemble is not None) == (explicit.ensemble is not None) == (paper.ensemble is not None) \
        == (kind in CURIOSITY_BUFFERS) == default.buffer.needs_curiosity


def test_curiosity_arguments_act_on_the_curiosity_kinds():
    buf = _buffer(kind="hcb", curiosity=dict(batch_size=32, hidden=(8, 8)), curiosity_start=7, curiosity_feed="new")
    assert buf.curiosity_start == 7 and buf.curiosity_feed == "new"


def test_a_buffer_pickled_with_ignored_curiosity_arguments_still_loads():
    state = _buffer(kind="hrb").__getstate__()
    state["init"].update(curiosity=dict(lr=5.0), curiosity_start=7)  # accepted (and unused) before they were refused
    loaded = CuriosityReplayBuffer.__new__(CuriosityReplayBuffer)
    loaded.__setstate__(state)
    assert loaded.kind == "hrb" and loaded.ensemble is None
    assert pickle.loads(pickle.dumps(loaded)).kind == "hrb"


def test_an_oracle_refuses_envs_on_different_tasks_in_one_step():
    buf = _buffer(n_envs=2)
    for _ in range(30):
        _add(buf, [{"task_id": 0}, {"task_id": 0}])
    _refused(buf, [{"task_id": 0}, {"task_id": 1}],
             r"kind='oracle' got task ids \[0, 1\] from the 2 envs of one step.*splits its one stream at each task "
             r"change.*one task across the envs at a time, or use a detector-based kind such as 'hrbts'")
    _refused(buf, [{"task_id": -1, "task_value": 1.2}, {"task_id": 0}], "kind='oracle' got task ids")
    assert buf.unknown_task_ids == {}  # the refused step gave 1.2 no id
    for _ in range(60):  # all envs changing task together is one change (placed past the 50-row front FIFO)
        _add(buf, [{"task_id": 1}, {"task_id": 1}])
    assert sorted(buf.composition()) == [0, 1] and len(buf.boundaries) == 1


def _step(t: int, n: int = 3) -> dict:
    """Step ``t`` of ``n`` envs, distinct finite rows, as SB3 hands them to ``add``."""
    base = np.arange(n, dtype=np.float32)[:, None] / 10 + t / 100
    return dict(obs=np.tile(base, 2), next_obs=np.tile(base, 2) + 0.01, action=base.copy(), reward=base[:, 0].copy(),
                done=np.zeros(n), infos=[{} for _ in range(n)])


@pytest.mark.parametrize("kind", ["hrb", "hcb"])
@pytest.mark.parametrize(("field", "value"), [("next_obs", np.nan), ("obs", np.inf), ("action", np.nan),
                                              ("reward", -np.inf)])
def test_a_bad_row_of_a_later_env_stores_no_row_of_the_step(kind, field, value):
    # Stored env by env, env 0's row would be kept (and, for a curiosity kind, fed to the FIFO and trained on)
    # before env 2's row is found bad, and a retry would store it twice.
    extra = dict(curiosity=dict(batch_size=8, hidden=(8,))) if kind in CURIOSITY_BUFFERS else {}
    buf = _buffer(kind=kind, n_envs=3, **extra)
    for t in range(10):
        buf.add(**_step(t))
    before = pickle.loads(pickle.dumps(buf))
    bad = _step(10)
    bad[field] = bad[field].copy()
    bad[field][2] = value
    with pytest.raises(ValueError, match=rf"{field} of env 2 holds NaN or inf .*no row of the step is stored"):
        buf.add(**bad)
    assert (buf.size(), buf.n_seen, buf.buffer.n_added) == (before.size(), before.n_seen, before.buffer.n_added) == \
        (30, 30, 30)
    if buf.ensemble is not None:
        assert len(buf.ensemble) == len(before.ensemble) and len(buf.delay) == len(before.delay)
        assert torch.equal(_weights(buf), _weights(before))
    for clone in (buf, before):
        clone.add(**_step(11))
    assert torch.equal(buf.sample(16).observations, before.sample(16).observations)


def test_a_task_id_beyond_the_stored_range_in_a_later_env_stores_no_row():
    buf = _buffer(kind="hrb", n_envs=2)
    _refused(buf, [{"task_id": 0}, {"task_id": 40_000}], r"info\['task_id'\] of env 1 must be an integer in "
                                                        r"\[-1, 32767\]; got 40000")
    assert buf.size() == 0


def test_other_kinds_take_envs_on_different_tasks():
    buf = _buffer(kind="hrb", n_envs=2)
    _add(buf, [{"task_id": 0}, {"task_id": 1}])
    assert sorted(buf.composition()) == [0, 1]


@pytest.mark.parametrize(("kwargs", "match"), [
    (dict(exclude_fifo="no"), r"exclude_fifo must be true or false; got 'no'"),
    (dict(exclude_fifo=0), r"exclude_fifo must be true or false; got 0"),
    (dict(dump=None), r"dump must be true or false; got None"),
    (dict(prefix=3), r"prefix must be a string such as 'buffer/'; got 3"),
])
def test_the_log_callback_refuses_flags_that_are_no_bools(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CuriosityLogCallback(**kwargs)


def test_the_log_callback_takes_numpy_bools():
    callback = CuriosityLogCallback(exclude_fifo=np.False_, dump=np.True_)
    assert callback.exclude_fifo is False and callback.dump is True and callback.prefix == "buffer/"
