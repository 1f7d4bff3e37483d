"""Soft Actor-Critic with automatic entropy tuning, as specified in SPEC §3.10.

Paper: Pathmanathan, Díaz-Rodríguez, Del Ser (2023), paper §3.4 (SAC, [256, 256], lr 3e-4, batch 512).

The paper's regime is small networks and one update per env step on a CPU, where a plain autograd
implementation spends about a third of its time outside the matrix products: building and walking the
graph, allocating a fresh tensor for every intermediate, broadcasting biases, Python around optimisers.
This learner therefore computes the gradients of the SPEC §3.10 losses *explicitly*:

* the twin critics Q1, Q2 (and their targets) are one :class:`StackedMLP` whose layers are batched
  matrix products. Two critics with two Adam optimisers are mathematically the same as one stacked
  parameter with one Adam: Adam is element-wise, both critics step together with the same
  hyper-parameters, and L_Q1 + L_Q2 gives each critic exactly the gradient of its own loss;
* :meth:`StackedMLP.backward` back-propagates through the ReLU layers by hand, in place, and only
  computes what is needed: the policy step asks the critics for dQ/da and never for weight gradients;
* the few element-wise derivatives (critic loss, the min of the twin critics, the tanh-squashed
  Gaussian, the temperature) are small pure functions next to the losses they differentiate;
* :class:`FusedAdam` steps each optimiser with one fused kernel; the Polyak step is one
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
import os
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import Tensor, nn

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.buffers.storage import Batch

PRECISIONS = ("fp32", "bf16")
#: Device types the learners run on (``"cuda"`` also as ``"cuda:N"``).
DEVICE_TYPES = ("cpu", "cuda")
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
            log-probabilities, optimiser states and parameters stay float32). Measured on Pendulum with
            ``action_limit=2``: bf16 reached −250 after 5 000 and 3 000 steps (seeds 0, 1; fp32: 4 000 and
            3 000), but ran about 10 % *slower* than fp32 on the development CPU, because autocast
            re-casts weights and activations for every product and cannot write into reused buffers.
        num_threads: if set, ``torch.set_num_threads(num_threads)`` is called when the learner is built
            (a process-wide setting). ``None`` leaves torch's setting alone. See the module docstring
            for the measured 1-versus-2-thread trade-off.
        device: ``"cpu"`` (default) or ``"cuda"`` / ``"cuda:N"``: where parameters, optimiser states and
            the update run. Batches stay on the host and are handed over pinned (:func:`to_device`); the
            update never synchronises with the host (its losses are device tensors). Initial weights are
            drawn on the CPU from the seeded generator whatever the device, so a run starts from the same
            weights everywhere; only the sampling noise comes from a generator on the device. Not part of
            any run id: a device changes the arithmetic's rounding, not what a run is.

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

    def __post_init__(self) -> None:
        hidden = tuple(self.hidden) if isinstance(self.hidden, Sequence) else self.hidden
        if not isinstance(hidden, tuple) or not hidden or not all(_is_pos_int(h) for h in hidden):
            raise ValueError(f"SACConfig.hidden={self.hidden!r}: expected a non-empty sequence of positive ints")
        object.__setattr__(self, "hidden", tuple(int(h) for h in hidden))
        _check_range("lr", self.lr, 0.0, math.inf, low_open=True)
        _check_range("gamma", self.gamma, 0.0, 1.0)
        _check_range("tau", self.tau, 0.0, 1.0, low_open=True)
        if not _is_pos_int(self.batch_size):
            raise ValueError(f"SACConfig.batch_size={self.batch_size!r}: expected a positive int")
        _check_range("action_limit", self.action_limit, 0.0, math.inf, low_open=True)
        _check_range("log_std_min", self.log_std_min, -math.inf, math.inf)
        _check_range("log_std_max", self.log_std_max, -math.inf, math.inf)
        if not self.log_std_min < self.log_std_max:
            raise ValueError(
                f"SACConfig.log_std_min={self.log_std_min} must be < log_std_max={self.log_std_max}"
            )
        if self.target_entropy is not None:
            _check_range("target_entropy", self.target_entropy, -math.inf, math.inf)
        _check_range("init_log_alpha", self.init_log_alpha, -math.inf, math.inf)
        if not isinstance(self.timeout_terminal, bool):
            raise ValueError(  # noqa: TRY004 (a bad config value; the project raises ValueError for those)
                f"SACConfig.timeout_terminal={self.timeout_terminal!r}: expected True or False"
            )
        if self.precision not in PRECISIONS:
            raise ValueError(f"SACConfig.precision={self.precision!r}: allowed values are {PRECISIONS}")
        if self.num_threads is not None and not _is_pos_int(self.num_threads):
            raise ValueError(f"SACConfig.num_threads={self.num_threads!r}: expected None or a positive int")
        parse_device(self.device, "SACConfig.device")


def parse_device(device: Any, name: str = "device") -> torch.device:
    """A ``torch.device`` of a supported type from a string such as ``"cpu"``, ``"cuda"`` or ``"cuda:1"``.

    Only the spelling is checked here; :func:`resolve_device` also checks that the device exists.

    Raises:
        ValueError: not a string, not a device, or a device type other than cpu and cuda.
    """
    if isinstance(device, torch.device):
        device = str(device)
    if not isinstance(device, str):
        raise ValueError(f"{name}={device!r}: expected a string such as 'cpu', 'cuda' or 'cuda:0'")  # noqa: TRY004
    try:
        dev = torch.device(device)
    except RuntimeError:
        raise ValueError(f"{name}={device!r} is not a device name; use 'cpu', 'cuda' or 'cuda:N'") from None
    if dev.type not in DEVICE_TYPES:
        raise ValueError(f"{name}={device!r}: device type {dev.type!r} is not supported; use 'cpu' or 'cuda'")
    return dev


def resolve_device(device: Any, name: str = "device") -> torch.device:
    """:func:`parse_device`, then check that the device is there (CUDA built in, a GPU visible).

    For CUDA it also sets ``CUBLAS_WORKSPACE_CONFIG=:4096:8`` unless already set: the runner asks for
    deterministic algorithms, and cuBLAS refuses them without a fixed workspace (it must be set before
    the first cuBLAS call of the process, so it is set here, before any tensor is on the device).

    Raises:
        ValueError: a bad spelling, or CUDA asked for where torch cannot use it (the message says why).
    """
    dev = parse_device(device, name)
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            built = torch.version.cuda
            why = (f"this torch ({torch.__version__}) was built without CUDA" if built is None
                   else f"torch {torch.__version__} (CUDA {built}) sees no GPU")
            raise ValueError(f"{name}={device!r}, but {why}; run on a machine with an NVIDIA GPU and a CUDA "
                             "build of torch, or use device 'cpu' (--device cpu)")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"{name}={device!r}, but only {torch.cuda.device_count()} CUDA device(s) are visible")
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    return dev


def to_device(array: Any, device: torch.device, dtype: torch.dtype | None = None) -> Tensor:
    """A host array as a tensor on ``device``: zero-copy on the CPU; pinned, then copied asynchronously
    (``non_blocking``) to an accelerator, so the host never waits for the transfer.

    Shape: as ``array``.
    """
    tensor = torch.as_tensor(array, dtype=dtype)
    if device.type == "cpu":
        return tensor
    return _pinned(tensor).to(device, non_blocking=True)


def _pinned(tensor: Tensor) -> Tensor:
    """Page-locked copy of a host tensor (only ever called for an accelerator; tests patch it)."""
    return tensor.pin_memory()


def _is_pos_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool) and bool(value > 0)


def _check_range(name: str, value: Any, low: float, high: float, low_open: bool = False) -> None:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if ok:
        v = float(value)
        ok = math.isfinite(v) and (v > low if low_open else v >= low) and v <= high
    if not ok:
        lo = "(" if low_open else "["
        raise ValueError(f"SACConfig.{name}={value!r}: expected a finite number in {lo}{low}, {high}]")


def torch_seed(seed: int | np.random.SeedSequence) -> int:
    """The integer that seeds a ``torch.Generator``: ``seed`` itself, or a SeedSequence's first word.

    SPEC §3.12 seeds torch from ``children[0].generate_state(1)[0]``; passing that child here does the same.
    """
    if isinstance(seed, np.random.SeedSequence):
        return int(seed.generate_state(1)[0])
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
        return int(seed)
    raise ValueError(f"seed={seed!r}: expected a non-negative int or a numpy SeedSequence")


# --------------------------------------------------------------------------------------------------
# Networks
# --------------------------------------------------------------------------------------------------


class StackedMLP(nn.Module):
    """K independent MLPs of the same shape, evaluated together with batched matrix products.

    Member k computes ``x -> relu(x W1[k] + b1[k]) -> ... -> x Wn[k] + bn[k]`` (ReLU hidden layers, linear
    output). Weights are Xavier-uniform and biases zero (SPEC §3.5, §3.10); every member draws its own
    weights, so K stacked members are K ordinary MLPs whose products share one ``bmm`` call.

    Two ways to differentiate: :meth:`forward` is an ordinary autograd function; :meth:`forward_cached`
    plus :meth:`backward` is the explicit, allocation-light path the learners use.

    Args:
        in_dim: input width.
        hidden: hidden widths.
        out_dim: output width.
        members: K.
        generator: the torch generator that draws the initial weights.
        out_groups: optional split of the output layer into heads that are each initialised as their own
            Xavier-uniform linear layer (the policy's separate μ and log σ heads); must sum to out_dim.

    Shape:
        weights[i]: (K, fan_in, fan_out); biases[i]: (K, 1, fan_out)
        input: (B, in_dim) shared by all members, or (K, B, in_dim) one input per member
        output: (K, B, out_dim)
    """

    def __init__(
        self,
        in_dim: int,
        hidden: Sequence[int],
        out_dim: int,
        members: int,
        generator: torch.Generator,
        out_groups: Sequence[int] | None = None,
    ) -> None:
        super().__init__()
        widths = [in_dim, *hidden, out_dim]
        self.members = members
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(widths):
            self.weights.append(nn.Parameter(torch.empty(members, fan_in, fan_out)))
            self.biases.append(nn.Parameter(torch.zeros(members, 1, fan_out)))
        groups = list(out_groups) if out_groups is not None else [out_dim]
        if sum(groups) != out_dim:
            raise ValueError(f"out_groups={groups} must sum to out_dim={out_dim}")
        with torch.no_grad():
            for w in list(self.weights)[:-1]:
                _xavier_uniform_(w, generator)
            start = 0
            for g in groups:
                _xavier_uniform_(self.weights[-1][:, :, start : start + g], generator)
                start += g

    def parameter_list(self, detach: bool = False) -> list[Tensor]:
        """Weights and biases interleaved by layer (w1, b1, w2, b2, ...); detached views if asked.

        The detached views are built once and cached: indexing an ``nn.ParameterList`` costs Python
        time on every call (about 1.5 ms per SAC update before the cache). They stay valid because
        parameters are only ever changed in place (optimisers, Polyak step, ``load_state_dict``);
        :meth:`_apply` (``.to()``, ``.float()``, ...) drops the cache.
        """
        if detach:
            cached = self.__dict__.get("_detached")
            if cached is None:
                cached = self.__dict__["_detached"] = [p.detach() for p in self.parameter_list()]
            return list(cached)
        params: list[Tensor] = []
        for w, b in zip(self.weights, self.biases):
            params.extend((w, b))
        return params

    def _apply(self, fn: Any, *args: Any, **kwargs: Any) -> StackedMLP:
        self.__dict__.pop("_detached", None)  # parameters may be replaced: rebuild the views lazily
        return super()._apply(fn, *args, **kwargs)

    def forward(self, x: Tensor, detach_params: bool = False) -> Tensor:
        """Evaluate all K members (differentiable by autograd).

        Args:
            x: (B, in_dim) for one input shared by every member, or (K, B, in_dim).
            detach_params: use detached weights (autograd then computes input gradients only).

        Shape:
            returns (K, B, out_dim)
        """
        return self._run(x, self.parameter_list(detach=detach_params), None)

    def forward_cached(self, x: Tensor) -> tuple[Tensor, list[Tensor]]:
        """Evaluate without autograd into reusable buffers, keeping each layer's input for :meth:`backward`.

        The output and the cache live in this module's scratch buffers (shared with modules given the
        same :attr:`workspace`): they stay valid until the next ``forward_cached`` with the same shapes,
        and :meth:`backward` consumes the cache. Reused buffers stay warm in cache and never fault in
        fresh pages, which matters on machines with little memory bandwidth.

        Shape:
            x: (B, in_dim) or (K, B, in_dim); returns (K, B, out_dim) and n_layers inputs (K, B, fan_in)
        """
        cache: list[Tensor] = []
        with torch.no_grad():
            out = self._run(x, self.parameter_list(detach=True), cache, scratch=self._scratch_ok())
        return out, cache

    @property
    def workspace(self) -> dict[tuple[Any, ...], Tensor]:
        """Scratch buffers by (kind, layer, shape). Assign one dict to modules whose calls never overlap."""
        return self.__dict__.setdefault("_workspace", {})

    @workspace.setter
    def workspace(self, value: dict[tuple[Any, ...], Tensor]) -> None:
        self.__dict__["_workspace"] = value

    def _buffer(self, kind: str, layer: int, shape: tuple[int, ...], dtype: torch.dtype) -> Tensor:
        key = (kind, layer, shape, dtype)
        buf = self.workspace.get(key)
        if buf is None:
            buf = self.workspace[key] = torch.empty(shape, dtype=dtype, device=self.weights[0].device)
        return buf

    def __deepcopy__(self, memo: dict[int, Any]) -> StackedMLP:
        """A copy with its own, empty scratch buffers (the target critics are a deep copy of the critics)."""
        clone = self.__class__.__new__(self.__class__)
        memo[id(self)] = clone
        for k, v in self.__dict__.items():
            if k not in ("_workspace", "_detached"):  # scratch and cached views belong to the original
                clone.__dict__[k] = copy.deepcopy(v, memo)
        return clone

    @staticmethod
    def _scratch_ok() -> bool:
        # Under bf16 autocast the products allocate their bf16 outputs themselves (out= is not autocast).
        return not (torch.is_autocast_enabled("cpu") or torch.is_autocast_enabled("cuda"))

    def _run(self, x: Tensor, params: list[Tensor], cache: list[Tensor] | None, scratch: bool = False) -> Tensor:
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self.members, -1, -1)
        n_layers = len(params) // 2
        for i in range(n_layers):
            if cache is not None:
                cache.append(x)
            w, b = params[2 * i], params[2 * i + 1]
            # Bias added in place on the fresh product (baddbmm would first copy the broadcast bias into
            # a cold output buffer), then ReLU in place: no backward needs the pre-activation.
            if scratch:
                out = self._buffer("out", i, (w.shape[0], x.shape[1], w.shape[2]), x.dtype)
                x = torch.bmm(x, w, out=out).add_(b)
            else:
                x = torch.bmm(x, w).add_(b)
            if i < n_layers - 1:
                x = x.relu_()
        return x

    def backward(
        self, cache: list[Tensor], grad_out: Tensor, weight_grads: bool = True, input_grad: bool = False,
    ) -> tuple[list[Tensor] | None, Tensor | None]:
        """Back-propagate ``grad_out`` = dL/d(output) through the layers of a :meth:`forward_cached` call.

        The ReLU derivative is applied in place, and products nobody needs are skipped: no weight
        gradients if ``weight_grads`` is False, nothing below the first layer's weights unless
        ``input_grad``. Weight and bias gradients come back in float32, in scratch buffers valid until
        the next ``backward``; the cache is consumed (its buffers hold later layers' gradients).

        Returns:
            (gradients in :meth:`parameter_list` order or None, dL/dx per member or None).

        Shape:
            grad_out: (K, B, out_dim); dL/dx: (K, B, in_dim), sum over K for a shared input
        """
        weights = self.parameter_list(detach=True)[::2]
        scratch = self._scratch_ok()
        grads: list[Tensor] = []
        grad = grad_out
        for i in reversed(range(len(weights))):
            a, w = cache[i], weights[i]
            if weight_grads:
                if scratch:
                    db = self._buffer("db", i, (w.shape[0], 1, w.shape[2]), torch.float32)
                    dw = self._buffer("dw", i, tuple(w.shape), torch.float32)
                    grads += [torch.sum(grad, dim=1, keepdim=True, out=db), _weight_grad(a, grad, dw)]
                else:
                    grads += [grad.sum(dim=1, keepdim=True, dtype=torch.float32),
                              torch.bmm(a.transpose(1, 2), grad).float()]
            if i == 0 and not input_grad:
                break
            shape = (w.shape[0], grad.shape[1], w.shape[1])
            if scratch:
                # The output of layer i (cache[i + 1]) is dead once its mask and weight gradient are used:
                # its buffer takes this layer's input gradient when the shapes agree.
                spare = cache[i + 1] if i + 1 < len(cache) and tuple(cache[i + 1].shape) == shape else None
                out = spare if spare is not None else self._buffer("dx", i, shape, grad.dtype)
                if grad.shape[-1] == 1:  # a product over a length-1 dimension is an outer product
                    grad = torch.mul(grad, w.transpose(1, 2), out=out)
                else:
                    grad = torch.bmm(grad, w.transpose(1, 2), out=out)
            else:
                grad = torch.bmm(grad, w.transpose(1, 2))
            if i > 0:  # ReLU of the layer below: zero where its output was 0, in place
                torch.ops.aten.threshold_backward.grad_input(grad, a, 0.0, grad_input=grad)
        return (grads[::-1] if weight_grads else None), (grad if input_grad else None)


#: Output widths up to which :func:`_weight_grad` computes (gᵀa)ᵀ instead of aᵀg.
NARROW_OUTPUT = 16


def _weight_grad(a: Tensor, grad: Tensor, out: Tensor) -> Tensor:
    """dL/dW = aᵀ·grad per member, written into ``out``.

    For a narrow output layer (the critics' Q, the policy's μ and log σ) the transposed product gradᵀ·a
    is two to three times faster on MKL than aᵀ·grad, whose output has a single column, and gives the
    same bits (each entry is the same length-B dot product; ``tests/test_sac.py`` checks both claims'
    consequence, the update against autograd). With one output column the two layouts are the same
    memory, so the result is written straight into ``out``; otherwise it is transposed into it.

    Shape:
        a: (K, B, fan_in); grad: (K, B, fan_out); out: (K, fan_in, fan_out)
    """
    fan_out = grad.shape[-1]
    if fan_out == 1:
        torch.bmm(grad.transpose(1, 2), a, out=out.view(out.shape[0], 1, out.shape[1]))
        return out
    if fan_out <= NARROW_OUTPUT:
        return out.copy_(torch.bmm(grad.transpose(1, 2), a).transpose(1, 2))
    return torch.bmm(a.transpose(1, 2), grad, out=out)


def _xavier_uniform_(weight: Tensor, generator: torch.Generator) -> None:
    """Xavier/Glorot uniform on a (K, fan_in, fan_out) view, one independent draw per member."""
    fan_in, fan_out = weight.shape[-2], weight.shape[-1]
    bound = math.sqrt(6.0 / (fan_in + fan_out))
    weight.uniform_(-bound, bound, generator=generator)


class FusedAdam:
    """Adam (Kingma & Ba; PyTorch's non-decoupled form, no weight decay, no amsgrad) over a parameter list,
    stepped with explicit gradients by one fused kernel.

    The update is exactly ``torch.optim.Adam(params, lr, betas, eps, fused=True).step()`` with ``p.grad``
    set to the given gradients (``tests/test_sac.py`` checks this bit for bit), without the per-call
    machinery of ``torch.optim.Optimizer``.

    Shape:
        step(grads): one gradient per parameter, same shapes
    """

    def __init__(self, params: Sequence[Tensor], lr: float, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8) -> None:
        self.params = [p.detach() for p in params]
        self.lr, self.betas, self.eps = lr, betas, eps
        self.exp_avg = [torch.zeros_like(p) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p) for p in self.params]
        # A float32 step counter per parameter, as torch.optim.Adam keeps them for its fused kernel. All
        # parameters step together, so one tensor serves them all: one increment per step, not one per
        # parameter (the kernel only reads the counters).
        self._step = torch.zeros((), dtype=torch.float32, device=self.params[0].device)
        self.steps = [self._step] * len(self.params)

    def step(self, grads: Sequence[Tensor]) -> None:
        """One Adam step of every parameter with the given gradients (same order and shapes)."""
        self._step.add_(1)  # as torch.optim.Adam does before its fused kernel
        torch._fused_adam_(
            self.params, list(grads), self.exp_avg, self.exp_avg_sq, [], self.steps, lr=self.lr,
            beta1=self.betas[0], beta2=self.betas[1], weight_decay=0.0, eps=self.eps, amsgrad=False,
            maximize=False,
        )

    def state_dict(self) -> dict[str, Any]:
        """Copies of the moment estimates and step counters, and the hyper-parameters."""
        return {"exp_avg": [t.clone() for t in self.exp_avg], "exp_avg_sq": [t.clone() for t in self.exp_avg_sq],
                "steps": [t.clone() for t in self.steps], "lr": self.lr, "betas": self.betas, "eps": self.eps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Copy a :meth:`state_dict` into this optimiser's buffers (in place).

        Raises:
            ValueError: the saved state is for other parameter shapes.
        """
        for name in ("exp_avg", "exp_avg_sq", "steps"):
            saved = state[name]
            mine = getattr(self, name)
            if len(saved) != len(mine) or any(s.shape != m.shape for s, m in zip(saved, mine)):
                raise ValueError(f"optimiser state {name!r} does not match this learner's parameter shapes")
        if any(not torch.equal(s, state["steps"][0]) for s in state["steps"]):
            raise ValueError("optimiser state 'steps' holds different step counts; this optimiser steps all "
                             "parameters together")
        for name in ("exp_avg", "exp_avg_sq"):
            for m, s in zip(getattr(self, name), state[name]):
                m.copy_(s)
        self._step.copy_(state["steps"][0])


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
        if not (_is_pos_int(obs_dim) and _is_pos_int(act_dim)):
            raise ValueError(f"obs_dim={obs_dim!r} and act_dim={act_dim!r} must be positive ints")
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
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
        """Restore a :meth:`state_dict` (same obs_dim, act_dim and network widths).

        Raises:
            ValueError: the saved learner has other dimensions, or any entry has the wrong type, shape or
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
        if tuple(state["config"]["hidden"]) != self.config.hidden:
            raise ValueError(
                f"state_dict has hidden={tuple(state['config']['hidden'])}; this SAC has {self.config.hidden}"
            )
        # config is compared above (hidden); other settings such as num_threads may differ between learners.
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
