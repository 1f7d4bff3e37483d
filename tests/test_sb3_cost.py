"""The adapter's curiosity cost knobs: how often the ensemble trains, on which device, and batch scoring of
vectorised steps; the defaults reproduce the paper's per-transition loop exactly."""

from __future__ import annotations

import inspect
import math
import pickle
from collections import deque

import numpy as np
import pytest
import torch

import curiosity_replay.tasks.envs  # noqa: F401  (registers the ids in this interpreter)
from curiosity_replay.algos.buffers import make_buffer
from curiosity_replay.algos.curiosity import CuriosityEnsemble, push_feed
from curiosity_replay.integrations.sb3 import ADAPTER_PARAMS, BUFFER_PARAMS, CuriosityReplayBuffer
from tests.test_sb3 import DETECTOR, SMALL, _rollout, _space_pair

CURIOSITY = SMALL["curiosity"]


def _buffer(size: int = 400, n_envs: int = 1, **kwargs):
    obs_space, act_space = _space_pair()
    params = {**SMALL, **kwargs}
    return CuriosityReplayBuffer(size, obs_space, act_space, device="cpu", n_envs=n_envs, kind="hrbts", seed=0,
                                 **params)


def _count_updates(buf: CuriosityReplayBuffer) -> list[int]:
    """Counts every real ``ensemble.update()`` call (one element per call)."""
    calls: list[int] = []
    update = buf.ensemble.update

    def counted():
        calls.append(buf.n_seen)
        return update()

    buf.ensemble.update = counted  # type: ignore[method-assign]
    return calls


def _adam_steps(ens: CuriosityEnsemble) -> int:
    return int(ens.optimizers["inverse"].state_dict()["steps"][0])


def _transitions(steps: int, seed: int = 0):
    """The (obs, next_obs, action, reward, done, infos) tuples ``_rollout`` hands to ``add``."""
    seen: list[tuple] = []

    class Recorder:
        def add(self, *args):
            seen.append(tuple(np.copy(a) if isinstance(a, np.ndarray) else a for a in args))

    _rollout(Recorder(), steps, seed=seed)
    return seen


def test_default_is_the_paper_loop_bit_for_bit():
    """Score, store, feed the evicted row, then one update per transition once a batch is stored."""
    buf = _buffer()
    assert buf.curiosity_start == CURIOSITY["batch_size"]  # trains once a batch is stored, as the runner
    data = _transitions(150)
    for args in data:
        buf.add(*args)
    # The same loop written out against the library, as the runner runs it.
    ref = make_buffer("hrbts", capacity=400, obs_dim=3, act_dim=1, seed=0, **DETECTOR)
    ens = CuriosityEnsemble(3, 1, fifo_capacity=math.floor(400 * 0.34), seed=np.random.SeedSequence(0).spawn(1)[0],
                            **CURIOSITY)
    delay: deque = deque()
    for t, (obs, next_obs, action, reward, done, infos) in enumerate(data):
        o, o2, a, r = obs[0].astype(np.float32), next_obs[0].astype(np.float32), action[0], float(reward[0])
        cur = float(ens.score(o, a, np.float32(r), o2)[0])
        term = bool(done[0]) and not infos[0]["TimeLimit.truncated"]
        ref.add(o, a, r, o2, term, task=int(infos[0]["task_id"]), step=t, curiosity=cur,
                param=float(infos[0]["task_value"]))
        push_feed(ens, (o, a, r, o2), feed="evicted", front_capacity=ref.front_capacity, delay=delay)
        if len(ref) >= CURIOSITY["batch_size"]:
            ens.update()
    np.testing.assert_array_equal(buf.buffer.storage.curiosity, ref.storage.curiosity)
    for head in ("inverse",):
        for mine, theirs in zip(buf.ensemble.nets[head].parameter_list(), ens.nets[head].parameter_list()):
            assert torch.equal(mine, theirs)
    assert buf.cadence.n_updates == 150 - CURIOSITY["batch_size"] + 1 == _adam_steps(buf.ensemble)


@pytest.mark.parametrize(("every", "updates", "per_training"), [(4, None, 4), (16, 1, 1), (3, 2, 2)])
def test_train_every_k_adds_with_k_updates_or_fewer(every, updates, per_training):
    buf = _buffer(curiosity_train_every=every, curiosity_updates=updates)
    calls = _count_updates(buf)
    data = _transitions(200)
    for args in data:
        buf.add(*args)
    ticks = 200 - CURIOSITY["batch_size"] + 1  # transitions added once a batch is stored
    trainings = ticks // every
    assert len(calls) == trainings * per_training == buf.cadence.n_updates == _adam_steps(buf.ensemble)
    # The k updates of one training run back to back, after the k-th transition of its cycle.
    first = CURIOSITY["batch_size"] + every - 1
    assert calls == [t for t in range(first, 201, every) for _ in range(per_training)]
    assert buf.last_curiosity_losses and set(buf.last_curiosity_losses) == {"inverse_loss"}


def test_no_training_between_two_trainings_scores_with_the_same_models():
    buf = _buffer(curiosity_train_every=16, curiosity_updates=1)
    data = _transitions(60)
    for args in data[:40]:  # training starts at 32: trained at 47, not before
        buf.add(*args)
    probe = (np.zeros(3, np.float32), np.zeros(1, np.float32), np.float32(0), np.ones(3, np.float32))
    before = buf.ensemble.score(*probe)
    for args in data[40:46]:
        buf.add(*args)
    np.testing.assert_array_equal(buf.ensemble.score(*probe), before)
    buf.add(*data[46])  # the 16th transition since training started at 32
    assert not np.array_equal(buf.ensemble.score(*probe), before)


def test_cadence_survives_the_pickle_of_save_replay_buffer():
    buf = _buffer(curiosity_train_every=5, curiosity_updates=1)
    data = _transitions(120)
    for args in data[:70]:
        buf.add(*args)
    clone = pickle.loads(pickle.dumps(buf))
    assert clone.cadence.ticks == buf.cadence.ticks and clone.cadence.every == 5
    for args in data[70:]:
        buf.add(*args)
        clone.add(*args)
    np.testing.assert_array_equal(buf.buffer.storage.curiosity, clone.buffer.storage.curiosity)
    assert clone.cadence.n_updates == buf.cadence.n_updates == _adam_steps(clone.ensemble)


def test_the_ensemble_lives_on_the_device_asked_for():
    for device in ("cpu", "auto"):  # auto: SB3's device, here the buffer's "cpu"
        buf = _buffer(curiosity=dict(CURIOSITY, device=device))
        assert buf.ensemble.device == torch.device("cpu")
        assert all(p.device.type == "cpu" for net in buf.ensemble.nets.values() for p in net.parameter_list())
        for args in _transitions(40):
            buf.add(*args)
        assert all(loss.device.type == "cpu" for loss in buf.last_curiosity_losses.values())
    with pytest.raises(ValueError, match="device"):
        _buffer(curiosity=dict(CURIOSITY, device="tpu"))


def test_batch_scoring_equals_row_scoring_while_nothing_trains_in_the_step():
    # curiosity_start beyond the rollout: no update, so every row of a step sees the same models either way.
    rows = _buffer(600, n_envs=3, curiosity_start=10_000)
    batch = _buffer(600, n_envs=3, curiosity_start=10_000, curiosity_batch_score=True)
    _rollout(rows, 60, n_envs=3)
    _rollout(batch, 60, n_envs=3)
    a, b = rows.buffer.storage, batch.buffer.storage
    np.testing.assert_allclose(b.curiosity, a.curiosity, rtol=1e-6, atol=0)  # one product of 3 rows vs 3 of one
    np.testing.assert_array_equal(b.obs, a.obs)
    np.testing.assert_array_equal(b.step, a.step)


def test_batch_scoring_keeps_the_training_schedule_and_one_env_is_unchanged():
    rows, batch = _buffer(600, n_envs=3), _buffer(600, n_envs=3, curiosity_batch_score=True)
    _rollout(rows, 40, n_envs=3)
    _rollout(batch, 40, n_envs=3)
    assert batch.cadence.n_updates == rows.cadence.n_updates == 120 - CURIOSITY["batch_size"] + 1
    # With one env there is no batch: the flag changes nothing, bit for bit.
    one, flagged = _buffer(), _buffer(curiosity_batch_score=True)
    _rollout(one, 80)
    _rollout(flagged, 80)
    np.testing.assert_array_equal(one.buffer.storage.curiosity, flagged.buffer.storage.curiosity)


def test_bad_cost_arguments_are_clear_errors():
    with pytest.raises(ValueError, match="curiosity train_every"):
        _buffer(curiosity_train_every=0)
    with pytest.raises(ValueError, match="curiosity updates"):
        _buffer(curiosity_train_every=4, curiosity_updates=0)
    with pytest.raises(ValueError, match="curiosity_batch_score"):
        _buffer(curiosity_batch_score="yes")
    with pytest.raises(ValueError, match="curiosity_train_every"):  # the error lists the adapter's parameters
        _buffer(train_every=4)


def test_adapter_params_are_the_constructors_keywords():
    sig = inspect.signature(CuriosityReplayBuffer.__init__).parameters
    assert set(ADAPTER_PARAMS) == {n for n, p in sig.items() if p.kind is p.KEYWORD_ONLY}
    assert not set(ADAPTER_PARAMS) & set(BUFFER_PARAMS)
