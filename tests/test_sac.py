"""Tests of the SAC learner (SPEC §3.10): loss functions against hand computations, the update against a
literal two-critic reference, action limits, bit-for-bit determinism and state round-trips."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
from collections.abc import Iterator

import numpy as np
import pytest
import torch
from scipy.stats import norm

from curiosity_replay.algos.buffers.storage import Batch
from curiosity_replay.algos.nn import FusedAdam, StackedMLP
from curiosity_replay.algos.sac import (
    SAC,
    PolicySample,
    SACConfig,
    alpha_loss,
    alpha_loss_grad,
    critic_loss,
    critic_loss_grad,
    critic_target,
    policy_head_grad,
    policy_loss,
    policy_loss_q_grad,
    squashed_log_prob,
    update_flops,
)

S, A = 3, 1


def make_batches(n: int, size: int, seed: int, obs_dim: int = S, act_dim: int = A, limit: float = 1.0) -> list[Batch]:
    """Synthetic batches from a seeded generator (values in Pendulum-like ranges)."""
    rng = np.random.default_rng(seed)
    return [
        Batch(
            obs=rng.uniform(-1, 1, (size, obs_dim)).astype(np.float32),
            action=rng.uniform(-limit, limit, (size, act_dim)).astype(np.float32),
            reward=rng.uniform(-16, 0, size).astype(np.float32),
            next_obs=rng.uniform(-1, 1, (size, obs_dim)).astype(np.float32),
            terminated=rng.random(size) < 0.1,
        )
        for _ in range(n)
    ]


@pytest.fixture
def deterministic() -> Iterator[None]:
    """Deterministic algorithms on one thread (SPEC §3.12's CPU bit-for-bit condition).

    One thread also keeps the 2000-update test fast when another process shares the two cores: a
    two-thread OpenMP region waits for its descheduled partner on every operation.
    """
    previous, threads = torch.are_deterministic_algorithms_enabled(), torch.get_num_threads()
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(1)
    yield
    torch.use_deterministic_algorithms(previous)
    torch.set_num_threads(threads)


# ------------------------------------------------------------------------------------------------
# Configuration
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [
        ("hidden", ()), ("hidden", (256, 0)), ("lr", 0.0), ("lr", float("nan")), ("gamma", 1.5),
        ("tau", 0.0), ("tau", 1.1), ("batch_size", 0), ("batch_size", 2.5), ("action_limit", -1.0),
        ("log_std_min", 3.0), ("target_entropy", float("inf")), ("timeout_terminal", 1),
        ("precision", "fp16"), ("num_threads", 0),
    ],
)
def test_config_rejects_bad_values_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        SACConfig(**{field: value})  # type: ignore[arg-type]


def test_config_defaults_are_the_papers() -> None:
    cfg = SACConfig(hidden=[256, 256])  # type: ignore[arg-type]
    assert cfg.hidden == (256, 256)
    assert (cfg.lr, cfg.gamma, cfg.tau, cfg.batch_size) == (3e-4, 0.99, 0.005, 512)
    assert (cfg.action_limit, cfg.log_std_min, cfg.log_std_max, cfg.init_log_alpha) == (1.0, -20.0, 2.0, 0.0)
    assert cfg.precision == "fp32" and cfg.target_entropy is None
    assert SAC(S, A, cfg).target_entropy == -1.0


# ------------------------------------------------------------------------------------------------
# Pure loss functions vs. hand computations
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_squashed_log_prob_matches_gaussian_density_and_tanh_jacobian(scale: float) -> None:
    rng = np.random.default_rng(0)
    mean = rng.normal(0, 1.5, (6, 2))
    log_std = rng.uniform(-2, 1, (6, 2))
    eps = rng.normal(size=(6, 2))
    u = mean + np.exp(log_std) * eps
    expected = (norm.logpdf(u, mean, np.exp(log_std)) - np.log(scale * (1 - np.tanh(u) ** 2) + 1e-6)).sum(-1)
    got = squashed_log_prob(torch.tensor(eps), torch.tensor(log_std), torch.tensor(u), scale)
    np.testing.assert_allclose(got.numpy(), expected, rtol=1e-10, atol=1e-10)


def test_critic_target_by_hand() -> None:
    r = torch.tensor([1.0, -2.0, 0.5])
    d = torch.tensor([False, True, False])
    q1, q2 = torch.tensor([3.0, 5.0, -1.0]), torch.tensor([4.0, 1.0, -2.0])
    logp = torch.tensor([0.5, 0.1, -1.0])
    y = critic_target(r, d, q1, q2, logp, alpha=0.2, gamma=0.9)
    # y = r + 0.9 * (1 - d) * (min(q1, q2) - 0.2 * logp)
    expected = [1 + 0.9 * (3 - 0.1), -2.0, 0.5 + 0.9 * (-2 + 0.2)]
    np.testing.assert_allclose(y.numpy(), expected, rtol=1e-6)


def test_critic_loss_is_half_mse_per_critic() -> None:
    q = torch.tensor([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])
    y = torch.tensor([1.0, 0.0, 5.0])
    np.testing.assert_allclose(critic_loss(q, y).numpy(), [0.5 * (0 + 4 + 4) / 3, 0.5 * (1 + 0 + 25) / 3])


def test_policy_loss_by_hand() -> None:
    logp = torch.tensor([1.0, -1.0])
    q1, q2 = torch.tensor([2.0, 3.0]), torch.tensor([1.0, 4.0])
    assert policy_loss(logp, q1, q2, alpha=0.5).item() == pytest.approx(((0.5 - 1) + (-0.5 - 3)) / 2)


def test_alpha_loss_value_and_gradient() -> None:
    log_alpha = torch.tensor([0.3], requires_grad=True)
    logp = torch.tensor([-0.5, 1.5], requires_grad=True)
    loss = alpha_loss(log_alpha, logp, target_entropy=-1.0)
    assert loss.item() == pytest.approx(-0.3 * ((-0.5 - 1) + (1.5 - 1)) / 2)
    loss.backward()
    assert log_alpha.grad is not None and log_alpha.grad.item() == pytest.approx(-((-1.5) + 0.5) / 2)
    assert logp.grad is None  # log π is detached in L_alpha


# ------------------------------------------------------------------------------------------------
# Networks and acting
# ------------------------------------------------------------------------------------------------


def test_initialisation_xavier_zero_bias_and_hard_target_copy() -> None:
    sac = SAC(S, A, seed=3)
    for net in (sac.policy, sac.critic):
        for i, (w, b) in enumerate(zip(net.weights, net.biases)):
            # The policy's mean and log-std heads are separate Xavier layers of fan-out A each.
            fan_out = A if net is sac.policy and i == len(net.weights) - 1 else w.shape[2]
            bound = math.sqrt(6.0 / (w.shape[1] + fan_out))
            assert w.abs().max() <= bound and w.abs().max() > 0.9 * bound
            assert torch.count_nonzero(b) == 0
    for p, t in zip(sac.critic.parameters(), sac.critic_target.parameters()):
        assert torch.equal(p, t) and p.data_ptr() != t.data_ptr()
    assert not torch.equal(sac.critic.weights[1][0], sac.critic.weights[1][1])  # Q1 and Q2 independent


@pytest.mark.parametrize("limit", [1.0, 2.0])
def test_act_shapes_and_limits(limit: float) -> None:
    sac = SAC(S, A, SACConfig(action_limit=limit), seed=0)
    rng = np.random.default_rng(1)
    obs = rng.normal(0, 100, (256, S)).astype(np.float32)  # large inputs saturate tanh
    for det in (False, True):
        one = sac.act(obs[0], deterministic=det)
        many = sac.act(obs, deterministic=det)
        assert one.shape == (A,) and many.shape == (256, A)
        assert many.dtype == np.float32
        assert np.all(np.abs(many) <= limit)
    assert np.abs(sac.act(obs, deterministic=True)).max() > 0.5 * limit
    np.testing.assert_array_equal(sac.act(obs, deterministic=True), sac.act(obs, deterministic=True))
    assert not np.array_equal(sac.act(obs), sac.act(obs))
    with pytest.raises(ValueError, match="obs has shape"):
        sac.act(np.zeros(S + 1))


def test_deterministic_action_is_scaled_tanh_of_mean() -> None:
    sac = SAC(S, A, SACConfig(action_limit=2.0), seed=0)
    obs = np.random.default_rng(0).normal(size=(5, S)).astype(np.float32)
    mean = sac.policy(torch.from_numpy(obs))[0][:, :A]
    np.testing.assert_allclose(sac.act(obs, deterministic=True), 2.0 * torch.tanh(mean).detach().numpy(), rtol=1e-6)


# Output widths 1 (outer-product input gradient, in-place (gᵀa) weight gradient), 2 and 12 (narrow:
# transposed product copied back) and 40 (the plain aᵀg product), see nn._weight_grad.
@pytest.mark.parametrize("out_dim", [1, 2, 12, 40])
@pytest.mark.parametrize("shared_input", [True, False])
def test_stacked_mlp_backward_matches_autograd(shared_input: bool, out_dim: int) -> None:
    gen = torch.Generator().manual_seed(0)
    net = StackedMLP(4, (32, 32), out_dim, 2, gen)
    x = torch.randn(16, 4, generator=gen) if shared_input else torch.randn(2, 16, 4, generator=gen)
    x.requires_grad_(True)
    grad_out = torch.randn(2, 16, out_dim, generator=gen)
    (net(x) * grad_out).sum().backward()
    out, cache = net.forward_cached(x.detach())
    torch.testing.assert_close(out, net(x).detach())
    grads, grad_x = net.backward(cache, grad_out, weight_grads=True, input_grad=True)
    assert grads is not None and grad_x is not None
    for g, p in zip(grads, net.parameter_list()):
        torch.testing.assert_close(g, p.grad)
    torch.testing.assert_close(grad_x.sum(0) if shared_input else grad_x, x.grad)
    # The policy step asks for dQ/da only: no weight gradients are computed.
    none, grad_x2 = net.backward(cache, grad_out, weight_grads=False, input_grad=True)
    assert none is None and torch.equal(grad_x2, grad_x)


def test_cached_parameter_views_follow_the_module() -> None:
    gen = torch.Generator().manual_seed(0)
    net = StackedMLP(3, (8,), 2, 2, gen)
    views = net.parameter_list(detach=True)
    with torch.no_grad():
        net.weights[0].add_(1.0)  # in place, as the optimisers and load_state_dict change parameters
    assert torch.equal(views[0], net.weights[0].detach())
    clone = copy.deepcopy(net)  # the target critics: a copy must see its own parameters, not the original's
    with torch.no_grad():
        clone.weights[0].zero_()
    assert torch.equal(clone.parameter_list(detach=True)[0], torch.zeros_like(net.weights[0]))
    assert not torch.equal(net.parameter_list(detach=True)[0], clone.weights[0].detach())
    net.double()  # replaces the parameters: the cache must not hand out the old float32 views
    assert all(v.dtype == torch.float64 for v in net.parameter_list(detach=True))


def test_fused_adam_state_round_trip_and_mismatched_step_counts() -> None:
    gen = torch.Generator().manual_seed(0)
    params = [torch.randn(3, 5, generator=gen), torch.randn(7, generator=gen)]
    opt = FusedAdam(params, lr=3e-4)
    for _ in range(3):
        opt.step([torch.randn(p.shape, generator=gen) for p in params])
    state = opt.state_dict()
    assert [float(s) for s in state["steps"]] == [3.0, 3.0]
    fresh = FusedAdam([p.clone() for p in params], lr=3e-4)
    fresh.load_state_dict(state)
    assert [float(s) for s in fresh.steps] == [3.0, 3.0]
    state["steps"][1] = torch.tensor(2.0)
    with pytest.raises(ValueError, match="different step counts"):
        fresh.load_state_dict(state)


def test_fused_adam_equals_torch_adam_bit_for_bit() -> None:
    gen = torch.Generator().manual_seed(0)
    ours = [torch.randn(3, 5, generator=gen), torch.randn(7, generator=gen)]
    theirs = [nn_param(p) for p in ours]
    opt_ours = FusedAdam(ours, lr=3e-4)
    opt_theirs = torch.optim.Adam(theirs, lr=3e-4, fused=True)
    for _ in range(5):
        grads = [torch.randn(p.shape, generator=gen) for p in ours]
        opt_ours.step(grads)
        for p, g in zip(theirs, grads):
            p.grad = g.clone()
        opt_theirs.step()
    for a, b in zip(ours, theirs):
        assert torch.equal(a, b.detach())


def nn_param(t: torch.Tensor) -> torch.nn.Parameter:
    return torch.nn.Parameter(t.detach().clone())


def test_explicit_loss_gradients_match_autograd() -> None:
    gen = torch.Generator().manual_seed(1)
    q = torch.randn(2, 9, generator=gen, requires_grad=True)
    y = torch.randn(9, generator=gen)
    critic_loss(q, y).sum().backward()
    torch.testing.assert_close(critic_loss_grad(q.detach(), y), q.grad)

    q1 = torch.tensor([1.0, 2.0, 3.0, -1.0], requires_grad=True)
    q2 = torch.tensor([2.0, 2.0, 1.0, -5.0], requires_grad=True)  # includes a tie
    logp = torch.randn(4, generator=gen)
    policy_loss(logp, q1, q2, alpha=0.3).backward()
    torch.testing.assert_close(policy_loss_q_grad(q1.detach(), q2.detach()), torch.stack((q1.grad, q2.grad)))

    log_alpha = torch.tensor([0.2], requires_grad=True)
    alpha_loss(log_alpha, logp, -1.0).backward()
    torch.testing.assert_close(alpha_loss_grad(logp, -1.0), log_alpha.grad)


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_policy_head_grad_matches_autograd(scale: float) -> None:
    gen = torch.Generator().manual_seed(2)
    b, a = 64, 2
    mean = (2 * torch.randn(b, a, generator=gen)).requires_grad_(True)
    raw = (8 * torch.randn(b, a, generator=gen)).requires_grad_(True)  # some beyond the clamp [-20, 2]
    raw.data[0, 0] = 2.0  # exactly at the clamp bound: the gradient passes (as torch.clamp's)
    noise = torch.randn(b, a, generator=gen)
    log_std = raw.clamp(-20, 2)
    std = log_std.exp()
    u = mean + std * noise
    action = scale * torch.tanh(u)
    logp = squashed_log_prob(noise, log_std, u, scale)
    action_grad = torch.randn(b, a, generator=gen)
    c = 0.37
    ((action * action_grad).sum() + c * logp.sum()).backward()
    sample = PolicySample(action.detach(), logp.detach(), noise, std.detach(), torch.tanh(u).detach(), raw.detach(), [])
    got = policy_head_grad(action_grad, c, sample, scale, -20.0, 2.0)
    torch.testing.assert_close(got, torch.cat((mean.grad, raw.grad), dim=-1), rtol=1e-4, atol=1e-5)


def test_stochastic_act_is_a_reparameterised_policy_sample() -> None:
    sac = SAC(S, A, SACConfig(action_limit=2.0), seed=0)
    obs = np.random.default_rng(0).normal(size=(6, S)).astype(np.float32)
    state = sac.generator.get_state()
    acted = sac.act(obs)
    sac.generator.set_state(state)
    with torch.no_grad():
        sample = sac._sample(torch.from_numpy(obs))
    np.testing.assert_array_equal(acted, sample.action.numpy())


def test_stacked_mlp_members_equal_separate_mlps() -> None:
    gen = torch.Generator().manual_seed(0)
    net = StackedMLP(4, (16, 16), 2, 3, gen)
    x = torch.randn(5, 4)
    out = net(x)
    for k in range(3):
        h = x
        for i, (w, b) in enumerate(zip(net.weights, net.biases)):
            h = h @ w[k] + b[k]
            h = torch.relu(h) if i < 2 else h
        torch.testing.assert_close(out[k], h)


# ------------------------------------------------------------------------------------------------
# The update against a literal reference of SPEC §3.10 (two critics, four Adams)
# ------------------------------------------------------------------------------------------------


class ReferenceSAC:
    """SPEC §3.10 steps 1-7 written out with two separate critics and separate Adam optimisers."""

    def __init__(self, sac: SAC) -> None:
        def mlp(net: StackedMLP, k: int) -> list[torch.Tensor]:
            return [p[k].detach().clone().requires_grad_(True) for p in net.parameter_list()]

        self.pi = mlp(sac.policy, 0)
        self.q = [mlp(sac.critic, 0), mlp(sac.critic, 1)]
        self.qt = [[p.detach().clone() for p in self.q[0]], [p.detach().clone() for p in self.q[1]]]
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.opts = [torch.optim.Adam(ps, lr=3e-4) for ps in (self.pi, self.q[0], self.q[1], [self.log_alpha])]
        self.gen = torch.Generator()
        self.gen.set_state(sac.generator.get_state())
        self.scale, self.cfg = sac.scale, sac.config

    @staticmethod
    def forward(params: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
        n = len(params) // 2
        for i in range(n):
            x = x @ params[2 * i] + params[2 * i + 1]
            x = torch.relu(x) if i < n - 1 else x
        return x

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.forward(self.pi, obs).split(A, dim=-1)
        log_std = log_std.clamp(-20, 2)
        std = log_std.exp()
        u = mean + std * torch.randn(mean.shape, generator=self.gen)
        dist = torch.distributions.Normal(mean, std)
        logp = (dist.log_prob(u) - torch.log(self.scale * (1 - torch.tanh(u) ** 2) + 1e-6)).sum(-1)
        return self.scale * torch.tanh(u), logp

    def update(self, b: Batch) -> None:
        o, a, r = torch.from_numpy(b.obs), torch.from_numpy(b.action), torch.from_numpy(b.reward)
        o2, d = torch.from_numpy(b.next_obs), torch.from_numpy(b.terminated).float()
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            a2, logp2 = self.sample(o2)
            x2 = torch.cat((o2, a2), -1)
            qmin = torch.min(self.forward(self.qt[0], x2), self.forward(self.qt[1], x2)).squeeze(-1)
            y = r + self.cfg.gamma * (1 - d) * (qmin - alpha * logp2)
        x = torch.cat((o, a), -1)
        for j in range(2):
            loss = 0.5 * ((self.forward(self.q[j], x).squeeze(-1) - y) ** 2).mean()
            self.opts[1 + j].zero_grad()
            loss.backward()
            self.opts[1 + j].step()
        a1, logp1 = self.sample(o)
        la = -(self.log_alpha * (logp1 + (-A)).detach()).mean()
        self.opts[3].zero_grad()
        la.backward()
        self.opts[3].step()
        alpha = self.log_alpha.exp().detach()
        x1 = torch.cat((o, a1), -1)
        q1, q2 = (self.forward(self.q[j], x1).squeeze(-1) for j in range(2))
        lp = (alpha * logp1 - torch.min(q1, q2)).mean()
        self.opts[0].zero_grad()
        lp.backward()
        self.opts[0].step()
        with torch.no_grad():
            for j in range(2):
                for pt, p in zip(self.qt[j], self.q[j]):
                    pt.copy_(self.cfg.tau * p + (1 - self.cfg.tau) * pt)


@pytest.mark.parametrize("limit", [1.0, 2.0])
def test_update_matches_literal_reference(limit: float) -> None:
    sac = SAC(S, A, SACConfig(action_limit=limit), seed=5)
    ref = ReferenceSAC(sac)
    for b in make_batches(5, 128, seed=1, limit=limit):
        info = sac.update(b)
        ref.update(b)
    tol = {"rtol": 2e-4, "atol": 2e-5}
    for ours, theirs in zip(sac.policy.parameter_list(), ref.pi):
        torch.testing.assert_close(ours[0], theirs, **tol)
    for j in range(2):
        for ours, theirs in zip(sac.critic.parameter_list(), ref.q[j]):
            torch.testing.assert_close(ours[j], theirs, **tol)
        for ours, theirs in zip(sac.critic_target.parameter_list(), ref.qt[j]):
            torch.testing.assert_close(ours[j], theirs, **tol)
    torch.testing.assert_close(sac.log_alpha, ref.log_alpha, **tol)
    assert float(info["alpha"]) == pytest.approx(math.exp(sac.log_alpha.item()))


def test_first_update_uses_alpha_one_and_returns_lazy_tensors() -> None:
    sac = SAC(S, A, seed=0)
    info = sac.update(make_batches(1, 64, seed=0)[0])
    assert set(info) == {"q1_loss", "q2_loss", "pi_loss", "alpha_loss", "alpha", "mean_q"}
    assert all(isinstance(v, torch.Tensor) and v.dim() == 0 and not v.requires_grad for v in info.values())
    # One Adam step of lr 3e-4 from log alpha = 0 moves alpha by about lr (SPEC §2 x: alpha = 1 at first).
    assert abs(float(info["alpha"]) - 1.0) == pytest.approx(3e-4, rel=0.01)


def test_update_flops_counts_sixteen_hidden_products() -> None:
    # 16 products of a 512x256x256 hidden layer dominate one update (see update_flops' docstring).
    big = 2 * 512 * 256 * 256
    assert 16 * big < update_flops(3, 1, (256, 256), 512) < 17 * big


# ------------------------------------------------------------------------------------------------
# Determinism and state round-trips (SPEC §3.12)
# ------------------------------------------------------------------------------------------------


def _run(seed: int, batches: list[Batch], n: int) -> tuple[SAC, torch.Tensor]:
    sac = SAC(S, A, seed=seed)
    losses = []
    for i in range(n):
        info = sac.update(batches[i % len(batches)])
        losses.append(torch.stack([info[k] for k in ("q1_loss", "q2_loss", "pi_loss", "alpha_loss")]))
    return sac, torch.stack(losses)


def _params(sac: SAC) -> list[torch.Tensor]:
    return [*sac.policy.parameters(), *sac.critic.parameters(), *sac.critic_target.parameters(), sac.log_alpha]


@pytest.mark.slow  # seconds of real training; make test runs it, make check does not
def test_same_seed_is_bit_identical_after_2000_updates(deterministic: None) -> None:
    batches = make_batches(50, 64, seed=0)
    sac_a, losses_a = _run(7, batches, 2000)
    sac_b, losses_b = _run(7, batches, 2000)
    assert torch.equal(losses_a, losses_b)
    assert all(torch.equal(p, q) for p, q in zip(_params(sac_a), _params(sac_b)))
    obs = np.random.default_rng(0).normal(size=(4, S)).astype(np.float32)
    np.testing.assert_array_equal(sac_a.act(obs), sac_b.act(obs))
    _, losses_c = _run(8, batches, 20)
    assert not torch.equal(losses_a[:20], losses_c)


def test_state_dict_round_trip_continues_bit_identically(deterministic: None) -> None:
    batches = make_batches(10, 64, seed=2)
    sac, _ = _run(1, batches, 30)
    state = sac.state_dict()
    saved = copy.deepcopy(state)
    cont_a = [sac.update(b) for b in batches]
    cont_a.append({"act": torch.from_numpy(sac.act(np.zeros(S, np.float32)))})
    # The saved state is a copy: continuing did not change it.
    for k in ("policy", "critic", "critic_target"):
        assert all(torch.equal(state[k][n], saved[k][n]) for n in state[k])

    other = SAC(S, A, seed=99)
    other.load_state_dict(state)
    cont_b = [other.update(b) for b in batches]
    cont_b.append({"act": torch.from_numpy(other.act(np.zeros(S, np.float32)))})
    for da, db in zip(cont_a, cont_b):
        assert all(torch.equal(da[k], db[k]) for k in da)
    assert all(torch.equal(p, q) for p, q in zip(_params(sac), _params(other)))


def test_load_state_dict_rejects_other_dimensions() -> None:
    with pytest.raises(ValueError, match="obs_dim"):
        SAC(4, A).load_state_dict(SAC(S, A).state_dict())
    with pytest.raises(ValueError, match="hidden"):
        SAC(S, A, SACConfig(hidden=(64, 64))).load_state_dict(SAC(S, A).state_dict())


def test_load_state_dict_rejects_a_state_of_other_maths_and_accepts_other_threads_or_device() -> None:
    """The same weights under another action_limit act at another torque: a mismatch is refused, naming it."""
    saved = SAC(S, A, SACConfig(action_limit=2.0, gamma=0.9), seed=0).state_dict()
    mismatch = r"with gamma=0.9, action_limit=2.0; this SAC has gamma=0.99, action_limit=1.0"
    with pytest.raises(ValueError, match=mismatch):
        SAC(S, A, seed=1).load_state_dict(saved)
    rebuilt = SAC(S, A, SACConfig(**saved["config"]), seed=1)
    rebuilt.load_state_dict(saved)
    other_form = SAC(S, A, SACConfig(action_limit=2.0, gamma=0.9, num_threads=1, update="fast", batch_size=64))
    other_form.load_state_dict(saved)
    obs = np.zeros(S, np.float32)
    assert np.array_equal(rebuilt.act(obs, True), other_form.act(obs, True))


def test_bf16_precision_runs_and_stays_close_to_fp32() -> None:
    batches = make_batches(3, 128, seed=0)
    fp32, bf16 = SAC(S, A, seed=0), SAC(S, A, SACConfig(precision="bf16"), seed=0)
    for b in batches:
        i32, i16 = fp32.update(b), bf16.update(b)
    assert all(p.dtype == torch.float32 for p in bf16.policy.parameters())
    assert float(i16["q1_loss"]) == pytest.approx(float(i32["q1_loss"]), rel=0.05)


def test_deterministic_algorithms_are_on_without_importing_the_compiler() -> None:
    """The runner's switch sets torch's eager flag (not warn-only) in a fresh interpreter and leaves the
    inductor compiler unimported (its import costs seconds per run process)."""
    code = ("import sys, torch\n"
            "from curiosity_replay.algos.nn import use_deterministic_algorithms\n"
            "use_deterministic_algorithms()\n"
            "print(torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled(),"
            " 'torch._inductor' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "False", "False"]
