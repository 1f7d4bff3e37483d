"""Soft Actor-Critic with automatic entropy tuning, as specified in SPEC §3.10.

Paper: Pathmanathan, Díaz-Rodríguez, Del Ser (2023), paper §3.4 (SAC, [256, 256], lr 3e-4, batch 512).

The paper's regime is small networks and one update per env step on a CPU, where a plain autograd
implementation spends about a third of its time outside the matrix products: building and walking the
graph, allocating a fresh tensor for every intermediate, broadcasting biases, Python around optimisers.
This learner therefore computes the gradients of the SPEC §3.10 losses *explicitly*:

* the twin critics Q1, Q2 (and their targets) are one :class:`~curiosity_replay.algos.nn.StackedMLP`
  (``algos.nn``, shared with the curiosity ensemble) whose layers are batched matrix products. Two
  critics with two Adam optimisers are mathematically the same as one stacked parameter with one Adam:
  Adam is element-wise, both critics step together with the same hyper-parameters, and L_Q1 + L_Q2
  gives each critic exactly the gradient of its own loss;
* :meth:`StackedMLP.backward` back-propagates through the ReLU layers by hand, in place, and only
  computes what is needed: the policy step asks the critics for dQ/da and never for weight gradients;
* the few element-wise derivatives (critic loss, the min of the twin critics, the tanh-squashed
  Gaussian, the temperature) are small pure functions next to the losses they differentiate;
* :class:`~curiosity_replay.algos.nn.FusedAdam` steps each optimiser with one fused kernel; the Polyak step is one
  ``torch._foreach_lerp_``; losses are returned as 0-d tensors (no host conversion in the hot path);
* every intermediate lives in per-module scratch buffers that are reused from update to update:
  with glibc's default allocator, freshly allocated activations were faulted in page by page on every
  update (a large share of the step time; the measurement is in ``benchmarks/README.md``).

``tests/test_sac.py`` checks every explicit gradient against autograd and the whole update against a
literal autograd transcription of SPEC §3.10 with two separate critics and four ``torch.optim.Adam``.
All randomness comes from the learner's own ``torch.Generator`` (no global RNG; SPEC §3.12).

Performance: ``python -m benchmarks learner`` measures env steps per second beside Stable-Baselines3's SAC
in the same run; the recorded results are in ``benchmarks/README.md``. The ratio depends on the CPU: where
matrix products are slow, both learners spend most of their time in the same products and our lower
overheads weigh less. Thread count: 2 threads are faster on an idle 2-core machine, but an OpenMP region
waits for a descheduled partner thread, so when several runs share the cores (a sweep, CI running tests in
parallel) use one thread per process (``SACConfig(num_threads=1)``).
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import Tensor, nn

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.buffers.storage import Batch
from curiosity_replay.algos.nn import FusedAdam, StackedMLP, parse_device, resolve_device, to_device, torch_seed
from curiosity_replay.validation import check_bool, check_choice, check_int, check_real, check_sequence

PRECISIONS = ("fp32", "bf16")
#: Forms of :meth:`SAC.update`: ``default`` (the numerics every shipped run has) and ``fast`` (the same
#: losses and steps, computed with fewer and faster products, so rounded differently).
UPDATES = ("default", "fast")
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
#: Added inside the log of the tanh Jacobian, SPEC §3.10 (as in the authors' code).
TANH_EPS = 1e-6


# --------------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SACConfig:
    """Hyper-parameters of :class:`SAC` (SPEC §3.10; paper §3.4 and Appendix B).

    Attributes:
        hidden: hidden layer widths of the policy trunk and of each critic (paper: [256, 256]).
        lr: Adam learning rate of the policy, both critics and log α.
        gamma: discount factor γ.
        tau: Polyak factor τ of the target critics, applied after every update.
        batch_size: batch size B the *caller* samples from its buffer (``update`` accepts any size).
        action_limit: scale of the tanh squashing; actions lie in ±action_limit in env units
            (SPEC §2 f: Pendulum ±1 by default, ``action_limit=2.0`` uses the full torque range).
        log_std_min, log_std_max: clamp of the policy's log σ.
        target_entropy: H̄ of the temperature loss; ``None`` means −act_dim.
        init_log_alpha: initial log α; α = exp(log α) is used from the very first update (SPEC §2 x).
        timeout_terminal: recorded for provenance only (SPEC §2 g). ``update`` masks the bootstrap with
            the batch's ``terminated`` field and nothing else; the *caller* stores
            ``terminated or truncated`` there when this flag is set.
        precision: ``"fp32"`` (default) or ``"bf16"`` (CPU autocast of the matrix products only; losses,
            log-probabilities, optimiser states and parameters stay float32). Autocast re-casts weights
            and activations for every product and cannot write into reused buffers, so on a CPU without
            bf16 units it is no faster (measurements: ``benchmarks/README.md``).
        num_threads: if set, ``torch.set_num_threads(num_threads)`` is called when the learner is built
            (a process-wide setting). ``None`` leaves torch's setting alone. See the module docstring
            for the measured 1-versus-2-thread trade-off.
        device: ``"cpu"`` (default) or ``"cuda"`` / ``"cuda:N"``: where parameters, optimiser states and
            the update run. Batches stay on the host and are handed over pinned (:func:`to_device`); the
            update never synchronises with the host (its losses are device tensors). Initial weights are
            drawn on the CPU from the seeded generator whatever the device, so a run starts from the same
            weights everywhere; only the sampling noise comes from a generator on the device. Not part of
            any run id: a device changes the arithmetic's rounding, not what a run is.
        update: ``"default"`` or ``"fast"``, the form of :meth:`SAC.update`. ``fast`` computes the same
            SPEC §3.10 update with the policy evaluated once on the stacked batch [s'; s] (both samples come
            from the policy before its step) and the narrow output layers as one product per member
            (:attr:`~curiosity_replay.algos.nn.StackedMLP.narrow_products`); its sums run in another order, so
            its bits differ from ``default``'s, which keeps the shipped runs' numerics.

    Raises:
        ValueError: a field is out of range; the message names the field and the allowed values.
    """

    hidden: tuple[int, ...] = (256, 256)
    lr: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005
    batch_size: int = 512
    action_limit: float = 1.0
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    target_entropy: float | None = None
    init_log_alpha: float = 0.0
    timeout_terminal: bool = False
    precision: str = "fp32"
    num_threads: int | None = None
    device: str = "cpu"
    update: str = "default"

    def __post_init__(self) -> None:
        name = "SACConfig.{}".format
        hidden = check_sequence(name("hidden"), self.hidden, min_length=1, hint="positive ints, e.g. (256, 256)")
        object.__setattr__(self, "hidden", tuple(check_int(name("hidden"), h, 1) for h in hidden))
        for field, low, high, low_open in (("lr", 0.0, math.inf, True), ("gamma", 0.0, 1.0, False),
                                           ("tau", 0.0, 1.0, True), ("action_limit", 0.0, math.inf, True),
                                           ("log_std_min", -math.inf, math.inf, False),
                                           ("log_std_max", -math.inf, math.inf, False),
                                           ("init_log_alpha", -math.inf, math.inf, False)):
            check_real(name(field), getattr(self, field), low, high, low_open=low_open)
        check_int(name("batch_size"), self.batch_size, 1)
        if not self.log_std_min < self.log_std_max:
            raise ValueError(
                f"SACConfig.log_std_min={self.log_std_min} must be < log_std_max={self.log_std_max}"
            )
        if self.target_entropy is not None:
            check_real(name("target_entropy"), self.target_entropy, hint="or None for -act_dim")
        check_bool(name("timeout_terminal"), self.timeout_terminal)
        check_choice(name("precision"), self.precision, PRECISIONS)
        if self.num_threads is not None:
            check_int(name("num_threads"), self.num_threads, 1, hint="or None to leave torch's setting alone")
        parse_device(self.device, name("device"))
        check_choice(name("update"), self.update, UPDATES)


# --------------------------------------------------------------------------------------------------
# Pure loss functions (SPEC §3.10 steps 1, 2, 5, 6) and their explicit derivatives
# --------------------------------------------------------------------------------------------------


def squashed_log_prob(noise: Tensor, log_std: Tensor, pre_tanh: Tensor, scale: float) -> Tensor:
    """log π(a|s) of a = scale·tanh(u), u = μ + σ·ε (SPEC §3.10).

    log π = Σ_d [log N(u_d; μ_d, σ_d) − log(scale·(1 − tanh²(u_d)) + 1e-6)], where the Gaussian term is
    written with ε = (u − μ)/σ, which is exact and avoids the round-off of recomputing (u − μ)/σ.

    Shape:
        noise, log_std, pre_tanh: (B, A); returns (B,)
    """
    gauss = -0.5 * noise.square() - log_std - _LOG_SQRT_2PI
    jacobian = torch.log(scale * (1.0 - torch.tanh(pre_tanh).square()) + TANH_EPS)
    return (gauss - jacobian).sum(dim=-1)


def critic_target(
    reward: Tensor, terminated: Tensor, next_q1: Tensor, next_q2: Tensor, next_log_prob: Tensor,
    alpha: Tensor | float, gamma: float,
) -> Tensor:
    """Soft Bellman target y = r + γ(1 − d)(min(Q̄1, Q̄2)(s', a') − α log π(a'|s')) (SPEC §3.10 step 1).

    Shape:
        every tensor argument: (B,); terminated is 0/1 (float or bool); returns (B,)
    """
    not_done = 1.0 - terminated.to(reward.dtype)
    soft_value = torch.minimum(next_q1, next_q2) - alpha * next_log_prob
    return reward + gamma * not_done * soft_value


def critic_loss(q: Tensor, target: Tensor) -> Tensor:
    """L_Q = 0.5·mean((Q(s, a) − y)²) over the batch, per critic (SPEC §3.10 step 2).

    Shape:
        q: (..., B) (e.g. (2, B) for the stacked twin critics); target: (B,); returns (...)
    """
    return 0.5 * (q - target).square().mean(dim=-1)


def critic_loss_grad(q: Tensor, target: Tensor) -> Tensor:
    """dL_Q/dQ = (Q − y)/B for each critic's own loss. Shape: q (..., B), target (B,) -> (..., B)."""
    return (q - target) / q.shape[-1]


def policy_loss(log_prob: Tensor, q1: Tensor, q2: Tensor, alpha: Tensor | float) -> Tensor:
    """L_π = mean(α log π(a|s) − min(Q1, Q2)(s, a)), a reparameterised, α constant (SPEC §3.10 step 6).

    Shape:
        log_prob, q1, q2: (B,); returns a scalar
    """
    return (alpha * log_prob - torch.minimum(q1, q2)).mean()


def policy_loss_q_grad(q1: Tensor, q2: Tensor) -> Tensor:
    """dL_π/dQ1 and dL_π/dQ2: −1/B on the smaller critic (a tie splits it in halves, as autograd does).

    Shape:
        q1, q2: (B,); returns (2, B)
    """
    share1 = (q1 < q2).to(q1.dtype) + 0.5 * (q1 == q2).to(q1.dtype)
    return torch.stack((share1, 1.0 - share1)).mul_(-1.0 / q1.shape[-1])


def alpha_loss(log_alpha: Tensor, log_prob: Tensor, target_entropy: float) -> Tensor:
    """L_α = −mean(log α · detach(log π + H̄)) (SPEC §3.10 step 5).

    Shape:
        log_alpha: () or (1,); log_prob: (B,); returns a scalar
    """
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean()


def alpha_loss_grad(log_prob: Tensor, target_entropy: float) -> Tensor:
    """dL_α/d log α = −mean(log π + H̄). Shape: log_prob (B,) -> (1,)."""
    return -(log_prob + target_entropy).mean().reshape(1)


class PolicySample(NamedTuple):
    """A reparameterised policy sample and what its backward pass needs (SPEC §3.10).

    Shape:
        action, noise, std, tanh, raw_log_std: (B, A); log_prob: (B,); cache: the trunk's layer inputs
    """

    action: Tensor
    log_prob: Tensor
    noise: Tensor
    std: Tensor
    tanh: Tensor
    raw_log_std: Tensor
    cache: list[Tensor]


def policy_head_grad(
    action_grad: Tensor, log_prob_grad: Tensor | float, sample: PolicySample, scale: float,
    log_std_min: float, log_std_max: float,
) -> Tensor:
    """Gradient with respect to the policy's raw outputs (μ, unclamped log σ) of a loss that depends on
    a = scale·tanh(μ + σε) with gradient ``action_grad`` and on log π(a|s) with weight ``log_prob_grad``.

    With t = tanh(u) and J = log(scale·(1 − t²) + 1e-6) (SPEC §3.10):
    dL/du = dL/da · scale(1 − t²) + c · 2·scale·t(1 − t²)/(scale(1 − t²) + 1e-6), where c = dL/d log π;
    dL/dμ = dL/du; dL/d log σ = dL/du · σε − c, passed only where the clamp of log σ is inactive.

    Shape:
        action_grad: (B, A); returns (B, 2A) = [dL/dμ, dL/d raw log σ]
    """
    t = sample.tanh
    one_minus_t2 = 1.0 - t * t
    jac = scale * one_minus_t2
    grad_u = action_grad * jac + log_prob_grad * (2.0 * scale) * t * one_minus_t2 / (jac + TANH_EPS)
    grad_log_std = grad_u * sample.std * sample.noise - log_prob_grad
    inside = (sample.raw_log_std >= log_std_min) & (sample.raw_log_std <= log_std_max)
    return torch.cat((grad_u, grad_log_std * inside), dim=-1)


# --------------------------------------------------------------------------------------------------
# The learner
# --------------------------------------------------------------------------------------------------


class SAC:
    """Soft Actor-Critic with twin critics, target critics and automatic temperature (SPEC §3.10).

    Args:
        obs_dim: S.
        act_dim: A.
        config: hyper-parameters (paper defaults).
        seed: seeds the learner's own ``torch.Generator`` (initial weights and all sampling noise); an
            int, or a SeedSequence child as in SPEC §3.12.

    Shape:
        act: obs (S,) -> (A,), or (n, S) -> (n, A), float32 in env units within ±action_limit
        update: a :class:`Batch` of any size B; its actions are env-unit actions a = scale·tanh(u),
            which the critics take as they are
    """

    def __init__(
        self, obs_dim: int, act_dim: int, config: SACConfig | None = None,
        seed: int | np.random.SeedSequence = 0,
    ) -> None:
        self.obs_dim = check_int("obs_dim", obs_dim, 1)
        self.act_dim = check_int("act_dim", act_dim, 1)
        self.config = config if config is not None else SACConfig()
        if self.config.num_threads is not None:
            torch.set_num_threads(self.config.num_threads)
        cfg = self.config
        self.scale = float(cfg.action_limit)
        self.target_entropy = float(-act_dim if cfg.target_entropy is None else cfg.target_entropy)
        self.device = resolve_device(cfg.device, "SACConfig.device")
        self.generator = torch.Generator().manual_seed(torch_seed(seed))
        # Initial weights come from the CPU generator on every device; the sampling noise from one on the
        # device (the same generator on the CPU), so acting and updating never touch the host.
        self.noise_generator = self.generator
        if self.device.type != "cpu":
            self.noise_generator = torch.Generator(device=self.device).manual_seed(torch_seed(seed))

        self.policy = StackedMLP(obs_dim, cfg.hidden, 2 * act_dim, 1, self.generator, out_groups=(act_dim, act_dim))
        self.critic = StackedMLP(obs_dim + act_dim, cfg.hidden, 1, 2, self.generator)
        self.policy.to(self.device)  # in place: the Parameter objects stay, their data move
        self.critic.to(self.device)
        self.critic_target = copy.deepcopy(self.critic)  # hard copy at initialisation (SPEC §3.10)
        self.critic_target.requires_grad_(False)
        # The target critics run (step 1) strictly before the critics (steps 2, 6): one set of buffers.
        self.critic_target.workspace = self.critic.workspace
        self.log_alpha = nn.Parameter(torch.full((1,), float(cfg.init_log_alpha), device=self.device))

        self.policy_opt = FusedAdam(self.policy.parameter_list(), lr=cfg.lr)
        # One Adam over the stacked (Q1, Q2) parameters == one Adam per critic (element-wise update).
        self.critic_opt = FusedAdam(self.critic.parameter_list(), lr=cfg.lr)
        self.alpha_opt = FusedAdam([self.log_alpha], lr=cfg.lr)
        self._critic_params = self.critic.parameter_list(detach=True)
        self._target_params = self.critic_target.parameter_list(detach=True)
        if cfg.update == "fast":
            for net in (self.policy, self.critic, self.critic_target):
                net.narrow_products = True

    # ----------------------------------------------------------------------------------------------
    @property
    def alpha(self) -> Tensor:
        """The current temperature α = exp(log α) as a detached 0-d tensor."""
        return self.log_alpha.detach().exp()[0]

    @contextlib.contextmanager
    def _numerics(self) -> Iterator[None]:
        """No autograd (gradients are explicit); bf16 autocast of the matrix products if configured."""
        with torch.no_grad(), torch.autocast(self.device.type, dtype=torch.bfloat16,
                                             enabled=self.config.precision == "bf16"):
            yield

    def _policy_head(self, obs: Tensor) -> tuple[Tensor, Tensor, list[Tensor]]:
        """Raw policy outputs μ and unclamped log σ (views of the policy's scratch), and the trunk cache.

        Shape:
            obs (B, S) -> (B, A), (B, A)
        """
        out, cache = self.policy.forward_cached(obs)
        mean, raw_log_std = out[0].float().split(self.act_dim, dim=-1)
        return mean, raw_log_std, cache

    def _sample(self, obs: Tensor) -> PolicySample:
        """Reparameterised a = scale·tanh(μ + σε) with ε from the learner's generator (SPEC §3.10)."""
        mean, raw_log_std, cache = self._policy_head(obs)
        log_std = raw_log_std.clamp(self.config.log_std_min, self.config.log_std_max)
        noise = torch.randn(mean.shape, generator=self.noise_generator, device=self.device)
        std = log_std.exp()
        pre_tanh = mean + std * noise
        tanh = torch.tanh(pre_tanh)
        log_prob = squashed_log_prob(noise, log_std, pre_tanh, self.scale)
        return PolicySample(self.scale * tanh, log_prob, noise, std, tanh, raw_log_std, cache)

    # ----------------------------------------------------------------------------------------------
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Action(s) in env units: scale·tanh(μ) if deterministic, else a sample of the policy.

        Shape:
            obs (S,) -> (A,); obs (n, S) -> (n, A); float32 within ±action_limit
        """
        obs_np = np.asarray(obs, dtype=np.float32)
        if not np.isfinite(obs_np).all():  # a NaN observation would give a NaN action without a word
            raise ValueError("obs holds NaN or inf; SAC acts on finite observations only")
        x = torch.as_tensor(obs_np)
        if x.dim() not in (1, 2) or x.shape[-1] != self.obs_dim:
            raise ValueError(f"obs has shape {tuple(x.shape)}; expected ({self.obs_dim},) or (n, {self.obs_dim})")
        if self.device.type != "cpu":
            x = x.to(self.device)
        single = x.dim() == 1
        with self._numerics():
            xb = x.unsqueeze(0) if single else x
            mean, raw_log_std, _ = self._policy_head(xb)
            if deterministic:
                action = self.scale * torch.tanh(mean)
            else:  # as _sample, without the log-probability acting does not need
                std = raw_log_std.clamp(self.config.log_std_min, self.config.log_std_max).exp()
                noise = torch.randn(mean.shape, generator=self.noise_generator, device=self.device)
                action = self.scale * torch.tanh(mean + std * noise)
        out = action.numpy() if self.device.type == "cpu" else action.cpu().numpy()  # the env needs it now
        return out[0] if single else out

    def update(self, batch: Batch) -> dict[str, Tensor]:
        """One SAC update on ``batch``, in the order of SPEC §3.10 steps 1, 2, 4, 5, 6, 7.

        Step 3 (curiosity) belongs to the caller. The bootstrap mask is the batch's ``terminated``
        field (SPEC §2 g; the caller stores terminated ∨ truncated there under ``timeout_terminal``).

        On an accelerator the batch (host arrays) is pinned and copied asynchronously, and nothing in the
        update waits for the device: no ``.item()``, no host branch on a tensor.

        Returns:
            Detached 0-d tensors on the learner's device (``float()`` them when logging, which is when a
            GPU run synchronises): q1_loss, q2_loss, pi_loss, alpha_loss, alpha (after this update's
            temperature step), mean_q (mean of Q1 and Q2 before the critic step).
        """
        _check_finite_batch(batch)  # before anything is modified: one NaN would poison every weight for good
        if self.config.update == "fast":
            return self._update_fast(batch)
        cfg, dev = self.config, self.device
        obs = to_device(batch.obs, dev, torch.float32)
        action = to_device(batch.action, dev, torch.float32)
        reward = to_device(batch.reward, dev, torch.float32)
        next_obs = to_device(batch.next_obs, dev, torch.float32)
        terminated = to_device(batch.terminated, dev)
        with self._numerics():
            # 1. Target with the current temperature, policy and target critics.
            alpha = self.log_alpha.exp()
            nxt = self._sample(next_obs)
            next_q_out, _ = self.critic_target.forward_cached(torch.cat((next_obs, nxt.action), dim=-1))
            next_q = next_q_out.float().squeeze(-1)
            y = critic_target(reward, terminated, next_q[0], next_q[1], nxt.log_prob, alpha, cfg.gamma)

            # 2. Both critics, one Adam step each (stacked: each critic gets its own loss's gradient).
            q_out, cache = self.critic.forward_cached(torch.cat((obs, action), dim=-1))
            q = q_out.float().squeeze(-1)
            q_losses = critic_loss(q, y)
            mean_q = q.mean()
            grads, _ = self.critic.backward(cache, critic_loss_grad(q, y).unsqueeze(-1))
            self.critic_opt.step(grads)  # type: ignore[arg-type]

            # 4. Fresh reparameterised action from the (not yet updated) policy.
            cur = self._sample(obs)

            # 5. Temperature step; alpha = exp(log alpha) afterwards.
            a_loss = alpha_loss(self.log_alpha, cur.log_prob, self.target_entropy)
            self.alpha_opt.step([alpha_loss_grad(cur.log_prob, self.target_entropy)])
            alpha = self.log_alpha.exp()

            # 6. Policy step, alpha constant, through the *updated* critics (input gradient only).
            q_pi_out, cache = self.critic.forward_cached(torch.cat((obs, cur.action), dim=-1))
            q_pi = q_pi_out.float().squeeze(-1)
            pi_loss = policy_loss(cur.log_prob, q_pi[0], q_pi[1], alpha)
            _, grad_x = self.critic.backward(cache, policy_loss_q_grad(q_pi[0], q_pi[1]).unsqueeze(-1),
                                             weight_grads=False, input_grad=True)
            grad_action = grad_x.sum(dim=0)[:, self.obs_dim :].float()  # type: ignore[union-attr]
            head = policy_head_grad(grad_action, alpha / obs.shape[0], cur, self.scale, cfg.log_std_min,
                                    cfg.log_std_max)
            grads, _ = self.policy.backward(cur.cache, head.unsqueeze(0))
            self.policy_opt.step(grads)  # type: ignore[arg-type]

            # 7. Polyak averaging: Q̄ <- τQ + (1−τ)Q̄.
            torch._foreach_lerp_(self._target_params, self._critic_params, cfg.tau)

        return {
            "q1_loss": q_losses[0],
            "q2_loss": q_losses[1],
            "pi_loss": pi_loss,
            "alpha_loss": a_loss,
            "alpha": alpha[0],
            "mean_q": mean_q,
        }

    def _update_fast(self, batch: Batch) -> dict[str, Tensor]:
        """:meth:`update` in the ``fast`` form (:class:`SACConfig`): the same steps and losses.

        Steps 1 and 4 sample the policy before its step (6), so one forward pass on the stacked batch
        [s'; s] gives both samples, and one noise draw of 2B rows their noise (the first B for s'); the
        policy's backward pass runs on the rows of s alone (views of that forward's cache).
        """
        cfg, dev = self.config, self.device
        obs = to_device(batch.obs, dev, torch.float32)
        action = to_device(batch.action, dev, torch.float32)
        reward = to_device(batch.reward, dev, torch.float32)
        next_obs = to_device(batch.next_obs, dev, torch.float32)
        terminated = to_device(batch.terminated, dev)
        n = obs.shape[0]
        with self._numerics():
            both = self._sample(torch.cat((next_obs, obs)))  # (2B, ·): rows [0, B) s', [B, 2B) s
            nxt_action, cur_action = both.action[:n], both.action[n:]
            nxt_log_prob, cur_log_prob = both.log_prob[:n], both.log_prob[n:]
            cur = PolicySample(cur_action, cur_log_prob, both.noise[n:], both.std[n:], both.tanh[n:],
                               both.raw_log_std[n:], [c[:, n:] for c in both.cache])

            # 1. Target with the current temperature, policy and target critics.
            alpha = self.log_alpha.exp()
            next_q_out, _ = self.critic_target.forward_cached(torch.cat((next_obs, nxt_action), dim=-1))
            next_q = next_q_out.float().squeeze(-1)
            y = critic_target(reward, terminated, next_q[0], next_q[1], nxt_log_prob, alpha, cfg.gamma)

            # 2. Both critics, one Adam step each.
            q_out, cache = self.critic.forward_cached(torch.cat((obs, action), dim=-1))
            q = q_out.float().squeeze(-1)
            q_losses = critic_loss(q, y)
            mean_q = q.mean()
            grads, _ = self.critic.backward(cache, critic_loss_grad(q, y).unsqueeze(-1))
            self.critic_opt.step(grads)  # type: ignore[arg-type]

            # 5. Temperature step on the sample of step 4 (drawn above).
            a_loss = alpha_loss(self.log_alpha, cur_log_prob, self.target_entropy)
            self.alpha_opt.step([alpha_loss_grad(cur_log_prob, self.target_entropy)])
            alpha = self.log_alpha.exp()

            # 6. Policy step through the updated critics (input gradient only).
            q_pi_out, cache = self.critic.forward_cached(torch.cat((obs, cur_action), dim=-1))
            q_pi = q_pi_out.float().squeeze(-1)
            pi_loss = policy_loss(cur_log_prob, q_pi[0], q_pi[1], alpha)
            _, grad_x = self.critic.backward(cache, policy_loss_q_grad(q_pi[0], q_pi[1]).unsqueeze(-1),
                                             weight_grads=False, input_grad=True)
            grad_action = grad_x.sum(dim=0)[:, self.obs_dim :].float()  # type: ignore[union-attr]
            head = policy_head_grad(grad_action, alpha / n, cur, self.scale, cfg.log_std_min, cfg.log_std_max)
            grads, _ = self.policy.backward(cur.cache, head.unsqueeze(0))
            self.policy_opt.step(grads)  # type: ignore[arg-type]

            # 7. Polyak averaging.
            torch._foreach_lerp_(self._target_params, self._critic_params, cfg.tau)

        return {"q1_loss": q_losses[0], "q2_loss": q_losses[1], "pi_loss": pi_loss, "alpha_loss": a_loss,
                "alpha": alpha[0], "mean_q": mean_q}

    # ----------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically: weights, targets, log α, optimisers, RNG.

        The returned tensors are copies; later updates do not change a saved state.
        """
        state = {
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "config": asdict(self.config),
            "policy": self.policy.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach(),
            "policy_opt": self.policy_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(),
            "generator": self.generator.get_state(),
        }
        if self.noise_generator is not self.generator:  # an accelerator's own noise stream
            state["noise_generator"] = self.noise_generator.get_state()
        return copy.deepcopy(state)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` (same obs_dim, act_dim and :data:`MATHS_FIELDS` of the config).

        Raises:
            ValueError: the saved learner has other dimensions or another :data:`MATHS_FIELDS` setting
                (hidden, lr, gamma, tau, action_limit, ...), or any entry has the wrong type, shape or
                dtype, a non-finite weight or moment, or unequal Adam step counts. Checked whole before
                anything is assigned, so a rejected state leaves the learner untouched.
        """
        sc.check_keys("agent", state, ("obs_dim", "act_dim", "config"))
        if not isinstance(state["config"], dict) or "hidden" not in state["config"]:
            raise ValueError("state entry 'agent.config' must be a dict with 'hidden'")
        if (state["obs_dim"], state["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError(
                f"state_dict is for obs_dim={state['obs_dim']}, act_dim={state['act_dim']}; this SAC has "
                f"obs_dim={self.obs_dim}, act_dim={self.act_dim}"
            )
        _check_same_maths(state["config"], self.config)
        # noise_generator is optional: a state saved on the CPU has none (it is restored only when present).
        mine = {k: v for k, v in self.state_dict().items()
                if k != "config" and (k != "noise_generator" or k in state)}
        sc.check_like("agent", {k: state.get(k) for k in mine}, mine)
        for name in ("policy_opt", "critic_opt", "alpha_opt"):
            steps = state[name]["steps"]
            if any(not torch.equal(s, steps[0]) for s in steps):
                raise ValueError(f"state entry 'agent.{name}.steps' holds different step counts; this optimiser "
                                 "steps all parameters together")
        # In place, so the optimisers' and the Polyak step's references stay valid.
        self.policy.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.policy_opt.load_state_dict(state["policy_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])
        self.generator.set_state(state["generator"])
        if self.noise_generator is not self.generator and "noise_generator" in state:
            self.noise_generator.set_state(state["noise_generator"])


#: The SACConfig fields that define what an update computes: a state loads only into a learner with the same.
#: The others may differ (threads, device, precision, the update's form, the caller's batch size, the initial
#: log α that the state's log α replaces, the provenance-only timeout flag).
MATHS_FIELDS = ("hidden", "lr", "gamma", "tau", "action_limit", "log_std_min", "log_std_max", "target_entropy")


def _check_same_maths(saved: dict[str, Any], config: SACConfig) -> None:
    """Raise ValueError naming every :data:`MATHS_FIELDS` entry where ``saved`` (a state's config) and
    ``config`` differ; fields a saved config lacks are not compared."""
    def norm(value: Any) -> Any:
        return tuple(value) if isinstance(value, (list, tuple)) else value

    differ = [(f, norm(saved[f]), norm(getattr(config, f))) for f in MATHS_FIELDS
              if f in saved and norm(saved[f]) != norm(getattr(config, f))]
    if differ:
        theirs = ", ".join(f"{f}={a!r}" for f, a, _ in differ)
        mine = ", ".join(f"{f}={b!r}" for f, _, b in differ)
        raise ValueError(f"state_dict was saved by a SAC with {theirs}; this SAC has {mine}: build it with "
                         "SACConfig(**state['config']) or a config that matches in these fields")


def _check_finite_batch(batch: Batch) -> None:
    """Raise ValueError if a float field of ``batch`` holds NaN or inf (host-side numpy / torch check)."""
    for name in ("obs", "action", "reward", "next_obs"):
        value = getattr(batch, name)
        finite = bool(torch.isfinite(value).all()) if isinstance(value, Tensor) else bool(np.isfinite(value).all())
        if not finite:
            raise ValueError(f"batch.{name} holds NaN or inf; SAC.update needs finite batches (nothing was updated)")


def update_flops(obs_dim: int, act_dim: int, hidden: Sequence[int], batch_size: int) -> int:
    """Matrix-product FLOPs of one :meth:`SAC.update`, counted analytically (2 per multiply-add).

    A linear layer of fan-in i, fan-out o on B rows costs 2Bio forward, 2Bio for the input gradient and
    2Bio for the weight gradient. Counted: step 1 (policy on s', two target critics, forward only);
    step 2 (two critics forward, weight gradients everywhere, input gradients above the first layer);
    step 4 (policy forward); step 6 (two critics forward and input gradients of every layer, no weight
    gradients; policy weight gradients everywhere, input gradients above the first layer).
    """
    def layers(i: int, o: int) -> list[tuple[int, int]]:
        w = [i, *hidden, o]
        return list(itertools.pairwise(w))

    def fwd(ls: list[tuple[int, int]]) -> int:
        return sum(2 * batch_size * i * o for i, o in ls)

    pol = layers(obs_dim, 2 * act_dim)
    cri = layers(obs_dim + act_dim, 1)
    total = fwd(pol) + 2 * fwd(cri)                       # 1
    total += 2 * (fwd(cri) + fwd(cri) + fwd(cri[1:]))     # 2
    total += fwd(pol)                                     # 4
    total += 2 * (fwd(cri) + fwd(cri))                    # 6: critics forward + input gradients
    total += fwd(pol) + fwd(pol[1:])                      # 6: policy weight + input gradients
    return total
