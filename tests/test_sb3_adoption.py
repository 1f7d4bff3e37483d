"""The SB3 adapter as a researcher adopts it: seeds from the model, resumed schedules, sample info, logging."""

from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure

import curiosity_replay.tasks.envs  # noqa: F401  (registers the ids in this interpreter)
from curiosity_replay.algos.buffers import CURIOSITY_BUFFERS
from curiosity_replay.integrations.sb3 import CuriosityLogCallback, CuriosityReplayBuffer

PENDULUM = "curiosity_replay/Pendulum-prolonged-v0"
SMALL = dict(curiosity=dict(batch_size=32, hidden=(16, 16)), n=50, k=200, m=3.0)


def _small(kind: str) -> dict:
    """SMALL, less the curiosity settings for a kind without an ensemble (the adapter refuses them there)."""
    return SMALL if kind in CURIOSITY_BUFFERS else {k: v for k, v in SMALL.items() if k != "curiosity"}


def _transitions(steps: int, seed: int = 0):
    """The same random-action Pendulum transitions for every buffer, in SB3's ``add`` order."""
    env = gym.make(PENDULUM, change_points=(0, steps // 2), values=(1.0, 1.8), total_steps=steps + 1)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        action = rng.uniform(-1, 1, (1, 1)).astype(np.float32)
        nxt, reward, term, trunc, info = env.step(2 * action[0])
        info = dict(info, **{"TimeLimit.truncated": bool(trunc and not term)})
        out.append((obs[None], nxt[None], action, np.array([reward], np.float32), np.array([term or trunc]), [info]))
        obs = env.reset()[0] if term or trunc else nxt
    return out


def _model(model_seed: int | None, kind: str = "hcb", **kwargs) -> SAC:
    return SAC("MlpPolicy", gym.make(PENDULUM), buffer_size=300, batch_size=32, learning_starts=50, seed=model_seed,
               policy_kwargs=dict(net_arch=[16]), replay_buffer_class=CuriosityReplayBuffer,
               replay_buffer_kwargs=dict(kind=kind, **_small(kind), **kwargs))


def _weights(buf: CuriosityReplayBuffer) -> torch.Tensor:
    assert buf.ensemble is not None
    return torch.cat([p.detach().flatten() for p in buf.ensemble.nets["inverse"].parameter_list()])


def _draws(buf: CuriosityReplayBuffer, data) -> torch.Tensor:
    for step in data:
        buf.add(*step)
    return torch.cat([buf.sample(32).observations for _ in range(3)])


def test_the_model_seed_reaches_the_buffer_and_the_curiosity_ensemble():
    data = _transitions(80)
    seeds = (("a", 1), ("a_again", 1), ("b", 2))
    bufs = {name: _model(seed, curiosity_start=10**6).replay_buffer for name, seed in seeds}
    assert [b.seed for b in bufs.values()] == [1, 1, 2]
    assert torch.equal(_weights(bufs["a"]), _weights(bufs["a_again"]))
    assert not torch.equal(_weights(bufs["a"]), _weights(bufs["b"]))
    draws = {name: _draws(buf, data) for name, buf in bufs.items()}
    assert torch.equal(draws["a"], draws["a_again"])
    assert not torch.equal(draws["a"], draws["b"])


def test_an_explicit_seed_wins_and_a_buffer_built_outside_sb3_keeps_seed_0():
    assert _model(2, seed=7).replay_buffer.seed == 7
    env = gym.make(PENDULUM)
    assert CuriosityReplayBuffer(100, env.observation_space, env.action_space, kind="fifo").seed == 0
    unseeded = [_model(None, kind="fifo").replay_buffer.seed for _ in range(2)]
    assert unseeded[0] != unseeded[1]  # an unseeded SB3 model is not reproducible, nor is its buffer
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        CuriosityReplayBuffer(100, env.observation_space, env.action_space, kind="fifo", seed=-1)


def test_a_pickled_buffer_keeps_the_model_seed(tmp_path):
    model = _model(5, kind="hrb")
    model.learn(80)
    model.save_replay_buffer(tmp_path / "rb.pkl")
    other = _model(9, kind="hrb")
    other.load_replay_buffer(tmp_path / "rb.pkl")
    assert other.replay_buffer.seed == 5
    assert torch.equal(model.replay_buffer.sample(32).observations, other.replay_buffer.sample(32).observations)


def _resume_env():
    return gym.make(PENDULUM, change_points=(0, 150), values=(1.0, 1.8), total_steps=400)


def test_a_loaded_run_continues_the_drift_where_the_saved_one_stopped(tmp_path):
    model = SAC("MlpPolicy", _resume_env(), buffer_size=400, batch_size=32, learning_starts=50, seed=0,
                policy_kwargs=dict(net_arch=[16]), replay_buffer_class=CuriosityReplayBuffer,
                replay_buffer_kwargs=dict(kind="oracle"))
    model.learn(100)  # still on the first task: the change comes at step 150
    assert model.get_env().get_attr("schedule_step") == [100]
    model.save(tmp_path / "sac")
    model.save_replay_buffer(tmp_path / "rb.pkl")

    loaded = SAC.load(tmp_path / "sac", env=_resume_env())
    loaded.load_replay_buffer(tmp_path / "rb.pkl")
    assert loaded.replay_buffer.resume_schedule(loaded.get_env()) == [100]
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.get_env().get_attr("schedule_step") == [200]
    store = loaded.replay_buffer.buffer.storage
    slots = np.concatenate(list(loaded.replay_buffer.buffer.part_slots().values()))
    order = np.argsort(store.step[slots])
    # the stream as one run: steps 0..199 in order, the change at schedule step 150 (task 0 -> 2)
    assert store.step[slots][order].tolist() == list(range(200))
    assert store.task[slots][order].tolist() == [0] * 150 + [2] * 50
    assert loaded.replay_buffer.boundaries and loaded.replay_buffer.composition() == {0: 0.75, 2: 0.25}


def test_resume_schedule_needs_a_drifting_env():
    env = gym.make(PENDULUM)
    buf = CuriosityReplayBuffer(100, env.observation_space, env.action_space, kind="fifo")
    o = np.zeros((1, 3), np.float32)
    buf.add(o, o, np.zeros((1, 1), np.float32), np.zeros(1), np.array([False]), [{}])
    with pytest.raises(ValueError, match="saw no info\\['schedule_step'\\]"):
        buf.resume_schedule(env)


@pytest.mark.parametrize("kind", ["fifo", "mtr", "hrb", "hcb", "oracle"])
def test_every_buffer_reports_boundaries_and_samples_with_info(kind):
    env = gym.make(PENDULUM)
    bufs = [CuriosityReplayBuffer(200, env.observation_space, env.action_space, kind=kind, **_small(kind))
            for _ in range(2)]
    data = _transitions(120)
    for buf in bufs:
        for step in data:
            buf.add(*step)
    a, b = bufs
    assert a.boundaries == a.buffer.boundaries and bool(a.boundaries) == (kind == "oracle")
    assert a.composition() == a.buffer.composition() and set(a.composition()) == {0, 2}
    assert a.composition_by_part() == a.buffer.composition_by_part()
    for size in (64, 150):  # a part-wise batch, and the uniform one while fewer than a batch are stored
        plain = a.sample(size)
        samples, info = b.sample(size, with_info=True)
        assert torch.equal(plain.observations, samples.observations)  # the same draws with and without info
        store = b.buffer.storage
        assert len(info) == size and set(info.part) <= set(b.buffer.part_slots())
        np.testing.assert_array_equal(store.gather(info.slot).obs, samples.observations.numpy())
        assert info.task.tolist() == [0 if s < 60 else 2 for s in info.step]  # the change comes at step 60
    assert torch.equal(a.sample(32).observations, b.sample(32).observations)  # the RNGs stayed in step


def test_the_callback_writes_the_buffer_state_to_sb3s_logger(tmp_path):
    env = gym.make(PENDULUM, change_points=(0, 150), values=(1.0, 1.8), total_steps=300)
    model = SAC("MlpPolicy", env, buffer_size=300, batch_size=32, learning_starts=50, seed=0,
                policy_kwargs=dict(net_arch=[16]), replay_buffer_class=CuriosityReplayBuffer,
                replay_buffer_kwargs=dict(kind="hrbts", curiosity=dict(batch_size=32, hidden=(16, 16)),
                                          n=20, k=40, m=3.0))
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = CuriosityLogCallback(every=100)
    model.learn(250, callback=callback)
    with open(tmp_path / "progress.csv") as f:
        rows = [r for r in csv.DictReader(f) if r.get("buffer/size")]
    assert [int(float(r["buffer/n_seen"])) for r in rows] == [100, 200, 250] and callback.records == 3
    last = rows[-1]
    assert float(last["buffer/size"]) == 250 and float(last["buffer/boundaries"]) == len(model.replay_buffer.boundaries)
    shares = {k: float(v) for k, v in last.items() if k.startswith("buffer/composition/") and v}
    assert shares.keys() == {"buffer/composition/task0", "buffer/composition/task2"}
    assert abs(sum(shares.values()) - 1.0) < 1e-9
    assert float(last["buffer/part/fifo/task2"]) > 0 and float(last["buffer/detector/n_seen"]) > 0
    assert float(last["buffer/curiosity/mean"]) > 0 and float(last["buffer/curiosity/inverse_loss"]) > 0
    with pytest.raises(TypeError, match="replay_buffer_class=CuriosityReplayBuffer"):
        SAC("MlpPolicy", env, buffer_size=100, seed=0).learn(10, callback=CuriosityLogCallback(every=5))


def test_the_callback_logs_the_log_shift_detectors_state(tmp_path):
    # The log-shift rule has no mean, std, snr or quiet count; reading them would end learn() at the first record.
    env = gym.make(PENDULUM, change_points=(0, 150), values=(1.0, 1.8), total_steps=300)
    model = SAC("MlpPolicy", env, buffer_size=300, batch_size=32, learning_starts=50, seed=0,
                policy_kwargs=dict(net_arch=[16]), replay_buffer_class=CuriosityReplayBuffer,
                replay_buffer_kwargs=dict(kind="hrbts", detector_kind="logshift",
                                          curiosity=dict(batch_size=32, hidden=(16, 16))))
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = CuriosityLogCallback(every=100)
    model.learn(250, callback=callback)
    with open(tmp_path / "progress.csv") as f:
        rows = [r for r in csv.DictReader(f) if r.get("buffer/size")]
    assert callback.records == 3 and [int(float(r["buffer/n_seen"])) for r in rows] == [100, 200, 250]
    last = {k: v for k, v in rows[-1].items() if k.startswith("buffer/detector/") and v}
    assert last.keys() == {f"buffer/detector/{name}" for name in ("baseline", "scale", "z", "n_seen")}
    det = model.replay_buffer.buffer.detector
    assert float(last["buffer/detector/n_seen"]) == det.n_seen > 0
    assert float(last["buffer/detector/scale"]) == pytest.approx(det.scale)
