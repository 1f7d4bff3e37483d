"""Tests of the curiosity ensemble (SPEC §3.5): the curiosity formula by hand, the FIFO ring, which heads
train, loss values, state round-trips, and the rise of inverse-model curiosity at a Pendulum task change."""

from __future__ import annotations

from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest
import torch

from curiosity_replay.algos.curiosity import HEADS, CuriosityEnsemble, TrainCadence

S, A = 3, 1


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    # Small single-row scores are fastest on one thread, and one thread is robust to a shared machine.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def stream(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(n, S)).astype(np.float32), rng.uniform(-2, 2, (n, A)).astype(np.float32),
            rng.normal(size=n).astype(np.float32), rng.normal(size=(n, S)).astype(np.float32))


def params(ens: CuriosityEnsemble, head: str) -> list[torch.Tensor]:
    return [p.detach().clone() for p in ens.nets[head].parameters()]


# ------------------------------------------------------------------------------------------------
# Validation
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"members": 0}, "members"), ({"weights": (0, 1)}, "weights"), ({"weights": (0, -1, 0)}, "weights"),
        ({"weights": (0, 0, 0)}, "weights"), ({"weights": "abc"}, "weights"), ({"fifo_capacity": 0}, "fifo_capacity"),
        ({"batch_size": 1.5}, "batch_size"), ({"lr": 0.0}, "lr"), ({"hidden": ()}, "hidden"),
        ({"train_zero_weight_heads": "yes"}, "train_zero_weight_heads"), ({"seed": -1}, "seed"),
    ],
)
def test_constructor_rejects_bad_parameters(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        CuriosityEnsemble(S, A, **kwargs)  # type: ignore[arg-type]


def test_bad_shapes_and_empty_update_raise() -> None:
    ens = CuriosityEnsemble(S, A)
    with pytest.raises(RuntimeError, match="push"):
        ens.update()
    with pytest.raises(ValueError, match="action has shape"):
        ens.push(np.zeros(S), np.zeros(2), 0.0, np.zeros(S))
    with pytest.raises(ValueError, match="reward has shape"):
        ens.score(np.zeros((4, S)), np.zeros((4, A)), np.zeros(3), np.zeros((4, S)))
    with pytest.raises(ValueError, match="obs has shape"):
        ens.score(np.zeros(S + 1), np.zeros(A), 0.0, np.zeros(S))


# ------------------------------------------------------------------------------------------------
# Scoring
# ------------------------------------------------------------------------------------------------


def _mlp_numpy(ens: CuriosityEnsemble, head: str, member: int, x: np.ndarray) -> np.ndarray:
    net = ens.nets[head]
    h = x.astype(np.float64)
    for i, (w, b) in enumerate(zip(net.weights, net.biases)):
        h = h @ w[member].detach().double().numpy() + b[member].detach().double().numpy()
        h = np.maximum(h, 0) if i < len(net.weights) - 1 else h
    return h


def test_score_matches_the_formula_by_hand() -> None:
    weights = (0.5, 1.0, 2.0)
    ens = CuriosityEnsemble(S, A, members=2, weights=weights, hidden=(32, 32), seed=4)
    o, a, r, o2 = stream(7, seed=0)
    got = ens.score_details(o, a, r, o2)
    assert got.curiosity.shape == (7,) and got.curiosity.dtype == np.float64
    expected = np.zeros(7)
    for m in range(2):
        e_f = ((_mlp_numpy(ens, "forward", m, np.hstack([o, a])) - o2) ** 2).mean(-1)
        e_inv = ((_mlp_numpy(ens, "inverse", m, np.hstack([o, o2])) - a) ** 2).mean(-1)
        e_r = (_mlp_numpy(ens, "reward", m, np.hstack([o, a]))[:, 0] - r) ** 2
        np.testing.assert_allclose(got.errors["inverse"][m], e_inv, rtol=1e-4)
        expected += (weights[0] * e_f + weights[1] * e_inv + weights[2] * e_r) / 2
    np.testing.assert_allclose(got.curiosity, expected, rtol=1e-4)
    assert set(got.errors) == set(HEADS) and got.errors["forward"].shape == (2, 7)
    single = ens.score(o[0], a[0], r[0], o2[0])
    assert single.shape == (1,)
    np.testing.assert_allclose(single, expected[:1], rtol=1e-4)


def test_zero_weight_heads_are_neither_evaluated_nor_trained() -> None:
    ens = CuriosityEnsemble(S, A, members=2, weights=(0.0, 1.0, 0.0), hidden=(32, 32), batch_size=16)
    before = {h: params(ens, h) for h in HEADS}
    ens.push(*stream(100, seed=1))
    for _ in range(5):
        losses = ens.update()
    assert set(losses) == {"inverse_loss"} and losses["inverse_loss"].shape == (2,)
    for head in ("forward", "reward"):
        assert all(torch.equal(p, q) for p, q in zip(before[head], ens.nets[head].parameters()))
    assert not any(torch.equal(p, q) for p, q in zip(before["inverse"], ens.nets["inverse"].parameters()))
    assert set(ens.score_details(*stream(3, seed=2)).errors) == {"inverse"}


def test_train_zero_weight_heads_trains_all_but_scores_with_weights() -> None:
    ens = CuriosityEnsemble(S, A, weights=(0.0, 1.0, 0.0), hidden=(32, 32), batch_size=16,
                            train_zero_weight_heads=True)
    before = {h: params(ens, h) for h in HEADS}
    ens.push(*stream(100, seed=1))
    assert set(ens.update()) == {f"{h}_loss" for h in HEADS}
    for head in HEADS:
        assert not torch.equal(before[head][0], ens.nets[head].weights[0])
    details = ens.score_details(*stream(5, seed=3))
    assert set(details.errors) == set(HEADS)
    np.testing.assert_allclose(details.curiosity, details.errors["inverse"].mean(0))


# ------------------------------------------------------------------------------------------------
# FIFO and training
# ------------------------------------------------------------------------------------------------


def test_fifo_ring_keeps_the_newest_rows_and_batch_push_equals_single_pushes() -> None:
    o, a, r, o2 = stream(250, seed=0)
    one_by_one = CuriosityEnsemble(S, A, fifo_capacity=100, hidden=(8,))
    for i in range(250):
        one_by_one.push(o[i], a[i], r[i], o2[i])
    batched = CuriosityEnsemble(S, A, fifo_capacity=100, hidden=(8,))
    batched.push(o[:30], a[:30], r[:30], o2[:30])
    batched.push(o[30:], a[30:], r[30:], o2[30:])  # a push larger than the capacity
    for ens in (one_by_one, batched):
        assert len(ens) == 100
        assert ens._write == 50
        np.testing.assert_array_equal(np.sort(ens._reward), np.sort(r[150:]))
        np.testing.assert_array_equal(ens._obs[50], o[150])  # the oldest surviving row sits at the write slot
    np.testing.assert_array_equal(one_by_one._obs, batched._obs)


def test_update_loss_is_half_mse_on_a_batch_per_member() -> None:
    ens = CuriosityEnsemble(S, A, members=3, hidden=(32, 32), batch_size=64, seed=1)
    o, a, r, o2 = stream(500, seed=0)
    ens.push(o, a, r, o2)
    replay = np.random.default_rng()
    replay.bit_generator.state = ens.rng.bit_generator.state
    idx = replay.integers(0, len(ens), size=(3, 64))  # each member its own rows
    pred = ens.nets["inverse"](torch.from_numpy(np.concatenate([o[idx], o2[idx]], -1)))
    expected = 0.5 * ((pred - torch.from_numpy(a[idx])) ** 2).mean(dim=(1, 2))
    torch.testing.assert_close(ens.update()["inverse_loss"], expected.detach())
    assert len(set(map(tuple, idx))) == 3


def test_update_equals_autograd_adam_on_each_members_loss() -> None:
    ens = CuriosityEnsemble(S, A, members=2, weights=(1.0, 1.0, 0.0), hidden=(32, 32), batch_size=64, seed=2)
    o, a, r, o2 = stream(300, seed=4)
    ens.push(o, a, r, o2)
    ref = {h: [p.detach().clone().requires_grad_(True) for p in ens.nets[h].parameter_list()]
           for h in ("forward", "inverse")}
    opts = {h: torch.optim.Adam(ps, lr=3e-4) for h, ps in ref.items()}
    replay = np.random.default_rng()
    replay.bit_generator.state = ens.rng.bit_generator.state
    for _ in range(3):
        for head in ("forward", "inverse"):  # the order in which update() draws its batches
            idx = replay.integers(0, len(ens), size=(2, 64))
            x = np.concatenate([o[idx], a[idx]] if head == "forward" else [o[idx], o2[idx]], -1)
            target = torch.from_numpy(o2[idx] if head == "forward" else a[idx])
            h = torch.from_numpy(x)
            for i in range(3):
                h = torch.bmm(h, ref[head][2 * i]) + ref[head][2 * i + 1]
                h = torch.relu(h) if i < 2 else h
            loss = 0.5 * ((h - target) ** 2).mean(dim=(1, 2))
            opts[head].zero_grad()
            loss.sum().backward()
            opts[head].step()
        ens.update()
    for head in ("forward", "inverse"):
        for ours, theirs in zip(ens.nets[head].parameter_list(), ref[head]):
            torch.testing.assert_close(ours, theirs, rtol=1e-4, atol=1e-6)


def test_state_dict_round_trip_continues_bit_identically() -> None:
    ens = CuriosityEnsemble(S, A, members=2, hidden=(32, 32), batch_size=32, fifo_capacity=200, seed=0)
    data = stream(300, seed=5)
    ens.push(*(x[:150] for x in data))
    for _ in range(3):
        ens.update()
    state = ens.state_dict()
    other = CuriosityEnsemble(S, A, members=2, hidden=(32, 32), batch_size=32, fifo_capacity=200, seed=9)
    other.load_state_dict(state)
    for e in (ens, other):
        e.push(*(x[150:] for x in data))
    for _ in range(3):
        la, lb = ens.update(), other.update()
        assert torch.equal(la["inverse_loss"], lb["inverse_loss"])
    np.testing.assert_array_equal(ens.score(*stream(4, 6)), other.score(*stream(4, 6)))
    with pytest.raises(ValueError, match="members"):
        CuriosityEnsemble(S, A, members=3, hidden=(32, 32), fifo_capacity=200).load_state_dict(state)



def test_a_state_loads_only_into_an_ensemble_of_the_same_head_weights_and_training() -> None:
    """The same nets under other head weights score another curiosity: refused, naming the settings. A state
    saved before these settings were recorded (no "maths" entry) still loads."""
    saved = CuriosityEnsemble(S, A, weights=(1.0, 0.0, 0.0), lr=1e-2, hidden=(16,), fifo_capacity=10).state_dict()
    with pytest.raises(ValueError, match=r"with weights=\[1.0, 0.0, 0.0\], lr=0.01; this one has weights=\[0.0, 1.0"):
        CuriosityEnsemble(S, A, hidden=(16,), fifo_capacity=10).load_state_dict(saved)
    same = CuriosityEnsemble(S, A, weights=(1.0, 0.0, 0.0), lr=1e-2, hidden=(16,), fifo_capacity=10, seed=3)
    same.load_state_dict(saved)
    del saved["maths"]
    same.load_state_dict(saved)


def test_train_cadence_counts_updates_and_equals_direct_updates() -> None:
    data = stream(100, seed=3)
    direct = CuriosityEnsemble(S, A, hidden=(16, 16), batch_size=16, fifo_capacity=100, seed=0)
    paced = CuriosityEnsemble(S, A, hidden=(16, 16), batch_size=16, fifo_capacity=100, seed=0)
    direct.push(*data)
    paced.push(*data)
    # every=1 (the paper's): one update per tick, the same bits as calling update() directly.
    every_one = TrainCadence()
    for _ in range(5):
        la, lb = direct.update(), every_one.tick(paced)
        assert lb is not None and torch.equal(la["inverse_loss"], lb["inverse_loss"])
    assert every_one.n_updates == 5
    # every=4: nothing for three ticks, then four updates at once (or `updates` of them).
    for updates, per_training in ((None, 4), (1, 1)):
        cadence = TrainCadence(4, updates)
        results = [cadence.tick(paced) for _ in range(8)]
        assert [r is None for r in results] == [True, True, True, False] * 2
        assert cadence.n_updates == 2 * per_training and cadence.ticks == 8
    clone = TrainCadence(4, 1)
    clone.load_state_dict(cadence.state_dict())
    assert clone.state_dict() == {"ticks": 8, "n_updates": 2}
    for bad in ({"every": 0}, {"every": 2, "updates": 0}, {"every": 1.5}):
        with pytest.raises(ValueError, match="curiosity"):
            TrainCadence(**bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="cadence.ticks"):
        clone.load_state_dict({"ticks": -1, "n_updates": 0})
    assert clone.ticks == 8  # a rejected state leaves it as it was


def test_same_seed_same_models_and_batches() -> None:
    data = stream(200, seed=0)
    runs = []
    for _ in range(2):
        ens = CuriosityEnsemble(S, A, members=2, hidden=(32, 32), batch_size=32, seed=3)
        ens.push(*data)
        runs.append(torch.stack([ens.update()["inverse_loss"] for _ in range(3)]))
    assert torch.equal(runs[0], runs[1])


# ------------------------------------------------------------------------------------------------
# Curiosity at a task change (paper §2.2.1, Fig. 2)
# ------------------------------------------------------------------------------------------------


@pytest.mark.slow  # seconds of real training; make test runs it, make check does not
def test_inverse_curiosity_rises_at_a_pendulum_length_change_and_decays_after() -> None:
    """Pendulum-v1 with random torques; the length changes 1.0 -> 1.8 at step 1500 (SPEC §4.1).

    The inverse model (paper networks, one member, weights (0, 1, 0)) trains every step from a FIFO of 1000
    fed with every new transition. Measured (seed 0): mean curiosity ~0.004 in the 200 steps before the
    change, ~2 in the 200 after it, and ~0.004 again 1500 steps later once the FIFO holds only new-task data.
    """
    change, window, batch = 1500, 200, 256
    env = gym.make("Pendulum-v1")
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    ens = CuriosityEnsemble(S, A, members=1, weights=(0.0, 1.0, 0.0), fifo_capacity=1000, batch_size=batch, seed=0)
    total = change + 1500 + window
    cur = np.zeros(total)
    for t in range(total):
        if t == change:
            env.unwrapped.l = 1.8  # type: ignore[attr-defined]
        action = env.action_space.sample()
        next_obs, reward, terminated, truncated, _ = env.step(action)
        cur[t] = ens.score(obs, action, reward, next_obs)[0]
        ens.push(obs, action, reward, next_obs)
        if t >= batch:
            ens.update()
        obs = env.reset()[0] if terminated or truncated else next_obs
    before = cur[change - window : change].mean()
    after = cur[change : change + window].mean()
    late = cur[total - window :].mean()
    assert after > 20 * before, (before, after)
    assert late < after / 10, (after, late)
