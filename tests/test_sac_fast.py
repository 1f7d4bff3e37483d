"""The ``fast`` form of the SAC update (``SACConfig(update="fast")``) and the curiosity ensemble's ``fast``
products: shapes, that they train, state round trips, agreement with the default form to rounding, and
that the default form and the run ids stay as they were."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from curiosity_replay.algos.buffers.storage import Batch
from curiosity_replay.algos.curiosity import CuriosityEnsemble
from curiosity_replay.algos.nn import StackedMLP
from curiosity_replay.algos.sac import SAC, SACConfig
from curiosity_replay.experiments.config import RunConfig, load_config

B = 64


def batch(rng: np.random.Generator, s: int, a: int) -> Batch:
    return Batch(rng.standard_normal((B, s)).astype(np.float32), rng.uniform(-1, 1, (B, a)).astype(np.float32),
                 rng.standard_normal(B).astype(np.float32), rng.standard_normal((B, s)).astype(np.float32),
                 rng.random(B) < 0.1)


def small(update: str, s: int, a: int) -> SAC:
    return SAC(s, a, SACConfig(hidden=(32, 32), batch_size=B, update=update), seed=3)


def test_config_rejects_unknown_update() -> None:
    with pytest.raises(ValueError, match="update"):
        SACConfig(update="compiled")


@pytest.mark.parametrize(("s", "a"), [(3, 1), (11, 3), (17, 6)])
def test_fast_update_matches_default_to_rounding(s: int, a: int) -> None:
    """Same initial weights, same noise (one draw of 2B rows is the two draws of B), same batches: the
    losses and weights agree to float32 rounding after a few updates."""
    agents = [small(u, s, a) for u in ("default", "fast")]
    rng = np.random.default_rng(0)
    for _ in range(5):
        b = batch(rng, s, a)
        losses = [agent.update(b) for agent in agents]
        assert set(losses[0]) == set(losses[1])
        for k in losses[0]:
            assert losses[1][k].shape == losses[0][k].shape == ()
            torch.testing.assert_close(losses[1][k], losses[0][k], rtol=1e-4, atol=1e-5)
    for p, q in zip(agents[0].policy.parameter_list() + agents[0].critic.parameter_list(),
                    agents[1].policy.parameter_list() + agents[1].critic.parameter_list(), strict=True):
        torch.testing.assert_close(q.detach(), p.detach(), rtol=1e-4, atol=1e-5)
    obs = np.ones((4, s), np.float32)
    assert agents[1].act(obs).shape == (4, a) and agents[1].act(obs[0]).shape == (a,)


def test_fast_update_trains_and_changes_every_parameter() -> None:
    agent = small("fast", 3, 1)
    before = [p.detach().clone() for p in agent.policy.parameter_list() + agent.critic.parameter_list()]
    rng = np.random.default_rng(1)
    for _ in range(3):
        info = agent.update(batch(rng, 3, 1))
        assert all(torch.isfinite(v) for v in info.values())
    after = agent.policy.parameter_list() + agent.critic.parameter_list()
    assert all(not torch.equal(b, p.detach()) for b, p in zip(before, after, strict=True))


def test_fast_state_dict_round_trip_continues_bit_identically() -> None:
    rng = np.random.default_rng(2)
    batches = [batch(rng, 11, 3) for _ in range(6)]
    a, b = small("fast", 11, 3), small("fast", 11, 3)
    for x in batches[:3]:
        a.update(x)
    b.load_state_dict(a.state_dict())
    for x in batches[3:]:
        la, lb = a.update(x), b.update(x)
        assert all(torch.equal(la[k], lb[k]) for k in la)
    assert all(torch.equal(p, q) for p, q in zip(a.critic.parameter_list(), b.critic.parameter_list(), strict=True))


def test_default_update_leaves_products_batched() -> None:
    """The default form never takes the narrow-product path, whose rounding differs."""
    agent = small("default", 3, 1)
    assert not any(net.narrow_products for net in (agent.policy, agent.critic, agent.critic_target))
    assert all(net.narrow_products for net in (lambda f: (f.policy, f.critic, f.critic_target))(small("fast", 3, 1)))
    assert StackedMLP.narrow_products is False
    ens = CuriosityEnsemble(3, 1, members=3, fifo_capacity=100, batch_size=16, hidden=(32, 32))
    assert not any(net.narrow_products for net in ens.nets.values())


def test_fast_curiosity_ensemble_agrees_with_default() -> None:
    ensembles = [CuriosityEnsemble(3, 1, members=3, weights=(1.0, 1.0, 1.0), fifo_capacity=200, batch_size=32,
                                   hidden=(32, 32), seed=5, fast=f) for f in (False, True)]
    rng = np.random.default_rng(3)
    for _ in range(40):
        o, a, r, n = rng.standard_normal(3), rng.uniform(-1, 1, 1), float(rng.standard_normal()), rng.standard_normal(3)
        scores = [e.score(o, a, r, n) for e in ensembles]
        assert scores[1].shape == (1,)
        np.testing.assert_allclose(scores[1], scores[0], rtol=1e-4, atol=1e-6)
        for e in ensembles:
            e.push(o, a, r, n)
            losses = e.update()
        assert losses["inverse_loss"].shape == (3,)


def test_update_field_keeps_run_ids_at_its_default() -> None:
    base = load_config("pendulum", "prolonged", profile="quick")
    fast = load_config("pendulum", "prolonged", profile="quick", overrides={"sac.update": "fast"})
    assert base.sac.update == "default" and "update" not in base.to_dict()["sac"]
    assert fast.config_hash() != base.config_hash() and fast.sac_kwargs()["update"] == "fast"
    assert RunConfig.from_dict(fast.to_dict()) == fast and RunConfig.from_dict(base.to_dict()) == base
