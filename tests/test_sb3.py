"""The buffers as a Stable-Baselines3 replay buffer (curiosity_replay.integrations.sb3)."""

from __future__ import annotations

import pickle
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import DummyVecEnv

import curiosity_replay.tasks.envs  # noqa: F401  (registers the ids in this interpreter)
from curiosity_replay.algos.buffers import BUFFER_NAMES, CURIOSITY_BUFFERS
from curiosity_replay.integrations.sb3 import CuriosityReplayBuffer

PENDULUM = "curiosity_replay/Pendulum-prolonged-v0"
#: The plain drifting Pendulum: a set_task value off the test values (1.0, 1.4, 1.8) reports task_id -1.
NONSTATIONARY = "curiosity_replay/NonStationaryPendulum-v0"
DETECTOR = dict(n=50, k=200, m=3.0)  # SB3 stores actions scaled to [-1, 1]: a quarter of Pendulum's squared error
SMALL = dict(curiosity=dict(batch_size=32, hidden=(32, 32)), **DETECTOR)
README = Path(__file__).resolve().parents[1] / "README.md"


def _space_pair():
    env = gym.make(PENDULUM)
    return env.observation_space, env.action_space


def _rollout(buf, steps: int, seed: int = 0, change: int | None = None, n_envs: int = 1):
    """Random-action transitions of the scheduled Pendulum, handed to ``buf.add`` in SB3's order."""
    kwargs = {} if change is None else dict(change_points=(0, change), values=(1.0, 1.8), total_steps=steps + 1)
    envs = [gym.make(PENDULUM, **kwargs) for _ in range(n_envs)]
    obs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)])
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        action = rng.uniform(-1, 1, (n_envs, 1)).astype(np.float32)
        out = [e.step(2 * a) for e, a in zip(envs, action)]
        next_obs = np.stack([o[0] for o in out])
        infos = [dict(o[4], **{"TimeLimit.truncated": bool(o[3] and not o[2])}) for o in out]
        done = np.array([o[2] or o[3] for o in out])
        buf.add(obs, next_obs, action, np.array([o[1] for o in out], np.float32), done, infos)
        obs = np.stack([e.reset()[0] if d else o for e, d, o in zip(envs, done, next_obs)])


def _same_samples(a: ReplayBufferSamples, b: ReplayBufferSamples) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b) if x is not None)


@pytest.mark.parametrize("kind", BUFFER_NAMES)
def test_every_buffer_is_an_sb3_replay_buffer(kind):
    assert issubclass(CuriosityReplayBuffer, ReplayBuffer)
    obs_space, act_space = _space_pair()
    buf = CuriosityReplayBuffer(300, obs_space, act_space, device="cpu", n_envs=1, optimize_memory_usage=False,
                                handle_timeout_termination=True, kind=kind,
                                **(SMALL if kind in CURIOSITY_BUFFERS else DETECTOR))  # no curiosity: refused there
    _rollout(buf, 400)
    assert buf.size() == len(buf.buffer) <= 300 and buf.size() >= 280  # MTR rounds its budget down
    batch = buf.sample(64)
    assert isinstance(batch, ReplayBufferSamples)
    assert batch.observations.shape == (64, 3) and batch.next_observations.shape == (64, 3)
    assert batch.actions.shape == (64, 1) and batch.rewards.shape == (64, 1) and batch.dones.shape == (64, 1)
    assert batch.observations.dtype == torch.float32 and batch.observations.device.type == "cpu"
    assert (buf.ensemble is not None) == (kind in ("hrbts", "hcb", "hcb_ts"))
    # SB3's pickle (save_replay_buffer) keeps buffer, RNG and ensemble: both continue identically.
    clone = pickle.loads(pickle.dumps(buf))
    assert _same_samples(buf.sample(64), clone.sample(64))
    _rollout(buf, 50, seed=7)
    _rollout(clone, 50, seed=7)
    assert _same_samples(buf.sample(64), clone.sample(64))
    if buf.ensemble is not None:
        np.testing.assert_array_equal(buf.buffer.storage.curiosity, clone.buffer.storage.curiosity)


def test_timeouts_are_not_terminal_unless_asked():
    obs_space, act_space = _space_pair()
    o, a = np.zeros((1, 3), np.float32), np.zeros((1, 1), np.float32)
    for handle, want in ((True, [False, True]), (False, [True, True])):
        buf = CuriosityReplayBuffer(100, obs_space, act_space, device="cpu", kind="fifo",
                                    handle_timeout_termination=handle)
        buf.add(o, o, a, np.zeros(1), np.array([True]), [{"TimeLimit.truncated": True}])
        buf.add(o, o, a, np.zeros(1), np.array([True]), [{"TimeLimit.truncated": False}])
        assert buf.buffer.storage.gather(np.arange(2)).terminated.tolist() == want


def test_task_and_step_come_from_info_and_the_adapter():
    obs_space, act_space = _space_pair()
    buf = CuriosityReplayBuffer(400, obs_space, act_space, device="cpu", kind="oracle")
    _rollout(buf, 300, change=120)
    store = buf.buffer.storage
    slots = np.concatenate(list(buf.buffer.part_slots().values()))
    order = np.argsort(store.step[slots])
    assert store.step[slots][order].tolist() == list(range(300))
    assert store.task[slots][order].tolist() == [0] * 120 + [2] * 180
    assert sorted(buf.buffer.composition()) == [0, 2]
    with pytest.raises(ValueError, match="info\\['task_id'\\]"):
        buf.add(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 1)), np.zeros(1), np.array([False]), [{}])


def _small_sac(env, kind: str = "hrb", buffer_size: int = 400, learning_starts: int = 50) -> SAC:
    return SAC("MlpPolicy", env, buffer_size=buffer_size, batch_size=32, learning_starts=learning_starts, seed=0,
               policy_kwargs=dict(net_arch=[16]), replay_buffer_class=CuriosityReplayBuffer,
               replay_buffer_kwargs=dict(kind=kind))


def _learn_tasks(model: SAC, values, steps: int = 40) -> None:
    """``steps`` SB3 training steps at each task value in turn, set on the model's (vectorised) env."""
    for value in values:
        model.get_env().env_method("set_task", value)
        model.learn(steps, reset_num_timesteps=False)


def _stored_task_by_value(buf: CuriosityReplayBuffer) -> dict[float, set[int]]:
    """``{task value: task ids stored with it}`` over every stored row."""
    slots = np.concatenate(list(buf.buffer.part_slots().values()))
    store = buf.buffer.storage
    out: dict[float, set[int]] = {}
    for value, task in zip(store.param[slots].tolist(), store.task[slots].tolist()):
        out.setdefault(round(value, 4), set()).add(task)
    return out


@pytest.mark.parametrize("kind", ["hrb", "oracle"])
def test_unknown_tasks_get_ids_of_their_own_through_sb3_training_and_reload(kind, tmp_path):
    # l = 1.2 and 1.6 are off the test values, so the env reports task_id -1 for both; stored as task 0 they
    # merged with l = 1.0 in composition(), the logs and sample info (and oracle refused them).
    model = _small_sac(gym.make(NONSTATIONARY, task_value=1.0), kind=kind)
    _learn_tasks(model, (1.0, 1.2, 1.4, 1.6, 1.2))
    rb = model.replay_buffer
    assert _stored_task_by_value(rb) == {1.0: {0}, 1.2: {3}, 1.4: {1}, 1.6: {4}}
    assert rb.composition() == pytest.approx({0: 0.2, 3: 0.4, 1: 0.2, 4: 0.2})
    _, info = rb.sample(200, with_info=True)
    assert set(info.task.tolist()) == {0, 1, 3, 4}
    assert rb.unknown_task_ids == {1.2: 3, 1.6: 4}
    # SB3's save / load keeps the numbering: a loaded buffer gives 1.6 its id again and 1.5 the next one.
    model.save_replay_buffer(tmp_path / "rb.pkl")
    again = _small_sac(gym.make(NONSTATIONARY, task_value=1.6), kind=kind)
    again.load_replay_buffer(tmp_path / "rb.pkl")
    _learn_tasks(again, (1.6, 1.5, 1.8), steps=20)
    assert _stored_task_by_value(again.replay_buffer) == {1.0: {0}, 1.2: {3}, 1.4: {1}, 1.6: {4}, 1.5: {5},
                                                          1.8: {2}}
    assert again.replay_buffer.unknown_task_ids == {1.2: 3, 1.6: 4, 1.5: 5}


def test_unknown_task_ids_avoid_the_reported_ones_and_refuse_a_clash():
    model = _small_sac(gym.make(NONSTATIONARY, task_value=1.1, task_id=3))
    model.learn(20)  # 1.1 is reported as task 3 ...
    _learn_tasks(model, (1.2,), steps=20)  # ... so the unknown 1.2 takes 4
    assert _stored_task_by_value(model.replay_buffer) == {1.1: {3}, 1.2: {4}}
    assert model.replay_buffer.unknown_task_ids == {1.2: 4}
    model.get_env().env_method("set_task", 1.3, task_id=4)  # 4 is 1.2's: the rows of the two would merge
    with pytest.raises(ValueError, match=r"info\['task_id'\] is 4, the id this buffer gave the unknown task "
                                         r"task_value=1.2 .*pass task_id= to set_task"):
        model.learn(20, reset_num_timesteps=False)
    assert model.replay_buffer.size() == 40


def test_a_refused_step_keeps_no_task_id_of_its_other_envs():
    obs_space, act_space = _space_pair()
    buf = CuriosityReplayBuffer(100, obs_space, act_space, device="cpu", kind="hrb", n_envs=2)
    o, a = np.zeros((2, 3), np.float32), np.zeros((2, 1), np.float32)
    step = [{"task_id": -1, "task_value": 1.2}, {"task_id": -1}]  # env 1's unknown task has no value
    with pytest.raises(ValueError, match="no 'task_value'"):
        buf.add(o, o, a, np.zeros(2), np.zeros(2, bool), step)
    assert buf.size() == 0 and buf.unknown_task_ids == {}  # 1.2 took no id: the step was not stored
    buf.add(o, o, a, np.zeros(2), np.zeros(2, bool), [{"task_id": 3}, {"task_id": -1, "task_value": 1.6}])
    assert buf.unknown_task_ids == {1.6: 4}


class _UnknownTaskEnv(gym.Wrapper):
    """Pendulum-v1 whose info says "unknown task" (task_id -1) and carries no task value to tell tasks apart."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, dict(info, task_id=-1)


def test_an_unknown_task_without_a_task_value_is_a_clear_error_and_a_missing_id_is_task_0():
    model = _small_sac(_UnknownTaskEnv(gym.make("Pendulum-v1")))
    with pytest.raises(ValueError, match=r"info\['task_id'\] is -1 \(the env does not know this task\) and info "
                                         r"has no 'task_value'.*pass task_id= to set_task / make_env, or use the "
                                         r"curiosity_replay/<Env>-<setting>-v0 ids"):
        model.learn(10)
    assert model.replay_buffer.size() == 0
    plain = _small_sac(gym.make("Pendulum-v1"))  # an env that reports no task id: task 0, as documented
    plain.learn(10)
    assert plain.replay_buffer.composition() == {0: 1.0} and plain.replay_buffer.unknown_task_ids == {}


def test_full_is_the_stored_budget_and_pos_is_no_ring_index(tmp_path):
    venv = DummyVecEnv([lambda: gym.make(PENDULUM)] * 2)
    model = _small_sac(venv, buffer_size=100, learning_starts=40)
    model.learn(40)  # 20 vectorised steps of 2 envs: 40 rows of the 100
    rb = model.replay_buffer
    assert rb.size() == 40 and not rb.full
    model.learn(80, reset_num_timesteps=False)  # 120 transitions for a budget of 100 rows (all envs together)
    assert rb.size() == 100 and rb.n_seen == 120 and rb.full
    with pytest.raises(AttributeError, match=r"no ring position 'pos'.*use size\(\)"):
        _ = rb.pos
    with pytest.raises(AttributeError, match="full is read-only"):
        rb.full = True
    model.save_replay_buffer(tmp_path / "rb.pkl")
    model.load_replay_buffer(tmp_path / "rb.pkl")
    assert model.replay_buffer.full
    model.learn(20)  # a fresh learn() (reset_num_timesteps=True) reads no ring attribute of the buffer
    assert model.replay_buffer.full and model.replay_buffer.n_seen == 140
    model.replay_buffer.reset()
    assert not model.replay_buffer.full and model.replay_buffer.size() == 0


class _MatrixActionEnv(gym.Env):
    """A task whose actions form a 2 x 2 Box (SB3 flattens them to 4 in its buffer)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2, 2), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self._obs = self.np_random.uniform(-1, 1, 3).astype(np.float32)
        return self._obs, {}

    def step(self, action):
        self._obs = np.clip(self._obs + 0.1 * action.sum(axis=1).mean(), -1, 1).astype(np.float32)
        return self._obs, -float(np.square(action).sum()), False, False, {}


def test_a_matrix_action_space_samples_like_sb3s_buffer_and_trains_sac():
    # SB3's buffer stores (size, n_envs, action_dim) and samples actions as (B, action_dim); the critic's th.cat
    # of observations and actions cannot take (B, 2, 2).
    env = _MatrixActionEnv()
    ours = CuriosityReplayBuffer(100, env.observation_space, env.action_space, "cpu", kind="fifo")
    sb3 = ReplayBuffer(100, env.observation_space, env.action_space, "cpu")
    for buf in (ours, sb3):
        for _ in range(10):
            buf.add(np.zeros((1, 3)), np.zeros((1, 3)), np.ones((1, 2, 2)), np.zeros(1), np.zeros(1), [{}])
    got, want = ours.sample(4), sb3.sample(4)
    shapes = [[None if x is None else tuple(x.shape) for x in samples] for samples in (got, want)]
    assert shapes[0] == shapes[1] and tuple(got.actions.shape) == (4, 4)
    model = SAC("MlpPolicy", env, buffer_size=300, batch_size=32, learning_starts=50, seed=0,
                policy_kwargs=dict(net_arch=[16]), replay_buffer_class=CuriosityReplayBuffer,
                replay_buffer_kwargs=dict(kind="hcb", curiosity=dict(batch_size=32, hidden=(16,))))
    model.learn(300)
    rb = model.replay_buffer
    assert rb.n_seen == 300 and rb.size() == 300 and rb.sample(32).actions.shape == (32, 4)
    assert model._n_updates == 250  # one SAC update per step from learning_starts on


def test_a_wrongly_shaped_step_is_refused_with_the_expected_and_received_shapes():
    obs_space, act_space = _space_pair()
    buf = CuriosityReplayBuffer(100, obs_space, act_space, device="cpu", n_envs=2, kind="fifo")
    o, a = np.zeros((2, 3), np.float32), np.zeros((2, 1), np.float32)
    for bad, match in ((dict(obs=o.T), r"obs has shape \(3, 2\); expected \(2, 3\)"),
                       (dict(next_obs=np.zeros((2, 4))), r"next_obs has shape \(2, 4\); expected \(2, 3\)"),
                       (dict(action=np.zeros(3)), r"action has shape \(3,\); expected \(2, 1\)"),
                       (dict(reward=np.zeros(3)), r"reward has shape \(3,\); expected \(2,\)"),
                       (dict(done=np.zeros((1, 3))), r"done has shape \(1, 3\); expected \(2,\)")):
        step = dict(obs=o, next_obs=o, action=a, reward=np.zeros(2), done=np.zeros(2), infos=[{}, {}]) | bad
        with pytest.raises(ValueError, match=match):
            buf.add(**step)
    assert buf.size() == 0 and buf.n_seen == 0
    buf.add(o, o, a, np.zeros((2, 1)), np.zeros(2), [{}, {}])  # SB3's flat (n_envs, dim) rows and (n, 1) rewards
    assert buf.size() == 2


@pytest.mark.parametrize("kind, kwargs", [("mtr", {}), ("oracle", {}), ("hrb", {})])
def test_full_latches_once_the_buffer_has_been_filled_as_sb3s_flag_does(kind, kwargs):
    # MTR holds n_sub * (N // n_sub) = 99 rows of 100, and an oracle boundary leaves C_r // 2 * 2 < C_r: a flag
    # read off the rows held would never turn True for MTR, and would fall back to False at the boundary.
    obs_space, act_space = _space_pair()
    buf = CuriosityReplayBuffer(100, obs_space, act_space, device="cpu", kind=kind, **kwargs)
    full_at = buf.buffer.max_size if kind == "mtr" else 100
    flags = []
    for t in range(400):
        buf.add(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 1)), np.zeros(1), np.zeros(1),
                [{"task_id": int(t >= 200)}])
        flags.append(buf.full)
    assert flags == [False] * (full_at - 1) + [True] * (400 - full_at + 1)
    assert pickle.loads(pickle.dumps(buf)).full
    buf.reset()
    assert not buf.full


def test_vectorised_envs_store_every_env_in_order():
    obs_space, act_space = _space_pair()
    buf = CuriosityReplayBuffer(600, obs_space, act_space, device="cpu", n_envs=3, kind="hrbts", **SMALL)
    _rollout(buf, 100, n_envs=3)
    assert buf.size() == 300 and buf.n_seen == 300
    with pytest.raises(ValueError, match="one info dict per env"):
        buf.add(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 1)), np.zeros(3), np.zeros(3, bool), [{}])


def test_sample_before_a_full_batch_draws_from_what_is_stored():
    obs_space, act_space = _space_pair()
    buf = CuriosityReplayBuffer(1000, obs_space, act_space, device="cpu", kind="hrb")
    _rollout(buf, 30)
    batch = buf.sample(256)  # SB3 trains from learning_starts (100 by default) with batches of 256
    assert batch.observations.shape == (256, 3)
    stored = buf.buffer.storage.gather(np.concatenate(list(buf.buffer.part_slots().values()))).obs
    assert {tuple(r) for r in batch.observations.numpy()} <= {tuple(r) for r in stored}


def test_bad_arguments_are_clear_errors():
    obs_space, act_space = _space_pair()
    with pytest.raises(ValueError, match="optimize_memory_usage=False"):
        CuriosityReplayBuffer(100, obs_space, act_space, optimize_memory_usage=True, kind="fifo")
    with pytest.raises(ValueError, match="unknown replay_buffer_kwargs \\['window'\\]"):
        CuriosityReplayBuffer(100, obs_space, act_space, kind="hrbts", window=3)
    with pytest.raises(ValueError, match="kind must be one of 'fifo', .*; got 'lifo'"):
        CuriosityReplayBuffer(100, obs_space, act_space, kind="lifo")
    with pytest.raises(ValueError, match=r"kind='hrbts' \(the default kind\) needs the detector parameters n, k "
                                         r"and m; got n=None.*replay_buffer_kwargs=dict\(kind='hrbts', n=600, "
                                         r"k=8000, m=1.5\).*paper=\('pendulum', 'prolonged'\)"):
        CuriosityReplayBuffer(100, obs_space, act_space)
    with pytest.raises(ValueError, match=r"kind='hcb_ts' needs the detector parameters n, k and m; got .*m=None"):
        CuriosityReplayBuffer(100, obs_space, act_space, kind="hcb_ts", n=10, k=20)
    with pytest.raises(ValueError, match="Box observation"):
        CuriosityReplayBuffer(100, gym.spaces.Dict({"x": obs_space}), act_space, kind="fifo")


def test_paper_defaults_come_from_appendix_b():
    obs_space, act_space = _space_pair()
    buf = CuriosityReplayBuffer(20_000, obs_space, act_space, kind="hrbts", paper=("pendulum", "prolonged"))
    det = buf.buffer.detector
    assert (det.n, det.k, det.m) == (600, 8000, 1.5)
    assert buf.ensemble.members == 3 and buf.ensemble.fifo_capacity == 6800 and buf.curiosity_feed == "evicted"
    assert buf.ensemble.weights == (0.0, 1.0, 0.0)


def test_an_explicit_mtr_variant_wins_over_paper():
    # The paper's table holds MTR's n_sub=3, beta=0.5; buffer parameters win over paper, mtr_variant included.
    obs_space, act_space = _space_pair()
    paper = ("pendulum", "prolonged")
    kaplanis = CuriosityReplayBuffer(20_000, obs_space, act_space, kind="mtr", mtr_variant="kaplanis", paper=paper)
    assert (kaplanis.buffer.n_sub, kaplanis.buffer.beta) == (20, 0.85)
    own = CuriosityReplayBuffer(20_000, obs_space, act_space, kind="mtr", mtr_variant="kaplanis", n_sub=5, paper=paper)
    assert (own.buffer.n_sub, own.buffer.beta) == (5, 0.85)  # an explicit n_sub wins over the variant's
    plain = CuriosityReplayBuffer(20_000, obs_space, act_space, kind="mtr", paper=paper)
    assert (plain.buffer.n_sub, plain.buffer.beta) == (3, 0.5)
    again = pickle.loads(pickle.dumps(kaplanis))
    assert (again.buffer.n_sub, again.buffer.beta) == (20, 0.85)


@pytest.mark.slow
def test_sb3_sac_with_hrbts_detects_the_change_and_round_trips(tmp_path):
    change, total = 1000, 2000
    env = gym.make(PENDULUM, change_points=(0, change), values=(1.0, 1.8), total_steps=total)
    model = SAC("MlpPolicy", env, buffer_size=1000, batch_size=64, learning_starts=200, seed=0,
                policy_kwargs=dict(net_arch=[64, 64]), replay_buffer_class=CuriosityReplayBuffer,
                replay_buffer_kwargs=dict(kind="hrbts", record_trace=True, curiosity=dict(batch_size=64,
                                          hidden=(64, 64)), **DETECTOR))
    model.learn(total)
    rb = model.replay_buffer
    assert isinstance(rb, CuriosityReplayBuffer) and rb.size() == 1000 and rb.n_seen == total
    fired = [step for _, step, _ in rb.buffer.boundaries]
    assert fired and all(step >= change for step in fired), f"boundaries at steps {fired}, change at {change}"
    comp = rb.buffer.composition(exclude_fifo=True)
    assert set(comp) == {0, 2} and min(comp.values()) > 0.2, comp
    model.save_replay_buffer(tmp_path / "rb.pkl")
    again = SAC("MlpPolicy", env, buffer_size=1000, seed=1)
    again.load_replay_buffer(tmp_path / "rb.pkl")
    loaded = again.replay_buffer
    assert isinstance(loaded, CuriosityReplayBuffer) and loaded.size() == 1000
    assert loaded.buffer.boundaries == rb.buffer.boundaries
    assert _same_samples(rb.sample(64), loaded.sample(64))


def readme_example() -> str:
    text = README.read_text()
    section = text.split("## Use the buffers in Stable-Baselines3", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "the section holds one complete example"
    return blocks[0]


@pytest.mark.slow
def test_readme_example_runs_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(readme_example(), "README.md", "exec"), {"__name__": "__readme__"})


def test_vec_env_smoke_with_sb3():
    venv = DummyVecEnv([lambda: gym.make(PENDULUM)] * 2)
    model = SAC("MlpPolicy", venv, buffer_size=400, batch_size=32, learning_starts=50, seed=0,
                policy_kwargs=dict(net_arch=[16]), replay_buffer_class=CuriosityReplayBuffer,
                replay_buffer_kwargs=dict(kind="hcb", curiosity=dict(batch_size=32, hidden=(16,))))
    model.learn(120)
    assert model.replay_buffer.size() == 120 and model.replay_buffer.n_seen == 120
