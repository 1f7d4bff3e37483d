"""The one training loop (``experiments.loop.TrainLoop``): what drives it, and its timing hook.

A run, the learning check and the learner benchmark all step the same :class:`TrainLoop`; timing a step
through its ``timer`` hook charges every part and changes no number. Tiny networks and batches keep each
test to a second or two.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from curiosity_replay.algos.buffers import make_buffer
from curiosity_replay.algos.curiosity import CuriosityEnsemble
from curiosity_replay.algos.sac import SAC, SACConfig
from curiosity_replay.experiments import learning
from curiosity_replay.experiments.loop import PARTS, SAC_LOG_EVERY, LoopSettings, PartTimer, TrainLoop
from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.runner import Experiment, RunLogs, RunSpec
from curiosity_replay.tasks.envs import make_env

WARMUP, BATCH = 40, 16


def tiny_loop(seed: int = 0, curiosity: bool = True) -> TrainLoop:
    """Pendulum at length 1.2, a FIFO of 200, SAC [16, 16] and (optionally) a 2-member ensemble."""
    env = make_env("pendulum", 1.2, seed=seed)
    sac = SAC(3, 1, SACConfig(hidden=(16, 16), batch_size=BATCH), seed=np.random.SeedSequence(seed))
    buffer = make_buffer("fifo", 200, 3, 1, seed=seed)
    ensemble = (CuriosityEnsemble(3, 1, members=2, fifo_capacity=64, batch_size=BATCH, hidden=(16, 16), seed=seed)
                if curiosity else None)
    settings = LoopSettings(warmup_steps=WARMUP, batch_size=BATCH, episode_steps=50)
    return TrainLoop(env, sac, buffer, np.random.default_rng(seed), settings, RunLogs(), ensemble=ensemble)


def test_a_timed_loop_trains_bit_identically_and_charges_every_part() -> None:
    plain, timed = tiny_loop(), tiny_loop()
    for _ in range(WARMUP):
        plain.step()
        timed.step()
    timed.timer = timer = PartTimer()
    for _ in range(60):
        plain.step()
        timed.step()
    assert set(timer.seconds) == set(PARTS) and all(v > 0 for v in timer.seconds.values()), timer.seconds
    for part in ("policy", "critic"):
        a, b = plain.agent.state_dict()[part], timed.agent.state_dict()[part]
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    np.testing.assert_array_equal(plain.buffer.sample(BATCH).obs, timed.buffer.sample(BATCH).obs)
    assert np.array_equal(np.stack(plain.logs.curiosity), np.stack(timed.logs.curiosity))
    assert plain.n_updates == timed.n_updates == 100 - BATCH + 1  # updates start at the first full batch


def test_a_stationary_loop_stores_task_0_and_the_envs_own_value() -> None:
    loop = tiny_loop(curiosity=False)
    for _ in range(120):
        loop.step()
    batch, info = loop.buffer.sample(32, with_info=True)
    assert set(info.task.tolist()) == {0} and np.allclose(info.param, 1.2)
    assert [row[0] for row in loop.logs.episodes] == [50, 100] and loop.t == 120
    assert loop.logs.curiosity == [] and loop.logs.sac == []  # no ensemble; fewer than SAC_LOG_EVERY updates
    assert SAC_LOG_EVERY > loop.n_updates


def test_the_run_and_the_learning_check_step_the_same_loop(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    exp = Experiment(RunSpec("pendulum", "prolonged", "hcb", 0, "smoke"), ResultsStore(tmp_path))
    assert isinstance(exp.loop, TrainLoop) and exp.loop.ensemble is exp.ensemble and exp.loop.buffer is exp.buffer
    exp.step()
    assert exp.t == exp.loop.t == 1 and exp.logs is exp.loop.logs and len(exp.logs.curiosity) == 1
    steps: list[int] = []
    original = TrainLoop.step

    def counted(self: TrainLoop) -> bool:
        steps.append(self.t)
        return original(self)

    monkeypatch.setattr(TrainLoop, "step", counted)
    learning.learn_pendulum(0, total_steps=30, eval_every=30, eval_episodes=1, threads=1)
    assert steps == list(range(30))


def test_the_curiosity_thread_trains_bit_identically_to_the_serial_loop() -> None:
    serial, threaded = tiny_loop(), tiny_loop()
    threaded = TrainLoop(threaded.env, threaded.agent, threaded.buffer, threaded.action_rng, threaded.settings,
                         RunLogs(), ensemble=threaded.ensemble, curiosity_thread=True)
    for _ in range(WARMUP + 60):
        serial.step()
        threaded.step()
    threaded.close()
    threaded.step()  # after close the ensemble steps serially
    serial.step()
    for part in ("policy", "critic"):
        a, b = serial.agent.state_dict()[part], threaded.agent.state_dict()[part]
        assert all(torch.equal(a[k], b[k]) for k in a)
    for head, net in serial.ensemble.nets.items():  # type: ignore[union-attr]
        other = threaded.ensemble.nets[head]  # type: ignore[union-attr]
        assert all(torch.equal(p, q) for p, q in zip(net.parameters(), other.parameters(), strict=True))
    assert np.array_equal(np.stack(serial.logs.curiosity), np.stack(threaded.logs.curiosity))


def test_the_curiosity_thread_passes_the_ensembles_error_on_and_refuses_a_non_bool() -> None:
    loop = tiny_loop()
    loop = TrainLoop(loop.env, loop.agent, loop.buffer, loop.action_rng, loop.settings, RunLogs(),
                     ensemble=loop.ensemble, curiosity_thread=True)

    def broken() -> None:
        raise RuntimeError("ensemble failed")

    loop.ensemble.update = broken  # type: ignore[method-assign, union-attr]
    with pytest.raises(RuntimeError, match="ensemble failed"):
        for _ in range(WARMUP + 1):
            loop.step()
    loop.close()
    with pytest.raises(ValueError, match="curiosity_thread"):
        TrainLoop(loop.env, loop.agent, loop.buffer, loop.action_rng, loop.settings, RunLogs(), curiosity_thread=1)
