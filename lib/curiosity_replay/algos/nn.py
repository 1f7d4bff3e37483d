"""Stacked networks, the fused Adam optimiser, and the device and seeding helpers that SAC and the
curiosity ensemble share (SPEC §3.5, §3.10, §3.12).

:class:`StackedMLP` evaluates K independent MLPs with batched matrix products and back-propagates through
them by hand (:meth:`StackedMLP.backward`); :class:`FusedAdam` steps a parameter list with one fused kernel,
bit for bit ``torch.optim.Adam(fused=True)``. The learner (``algos.sac``) stacks its twin critics this way;
the curiosity ensemble (``algos.curiosity``) stacks its M members per head. Why the gradients are explicit
and the buffers reused is told in the ``algos.sac`` module docstring; ``tests/test_sac.py`` checks both
against autograd and ``torch.optim.Adam``.

Devices: :func:`parse_device` checks a device's spelling, :func:`resolve_device` that it exists, and
:func:`to_device` hands host arrays over (pinned, asynchronously, on an accelerator). Seeding:
:func:`torch_seed` turns an int or a SPEC §3.12 SeedSequence child into a ``torch.Generator`` seed.
"""

from __future__ import annotations

import copy
import itertools
import math
import os
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from curiosity_replay.validation import fail, is_int

#: Device types the learners run on (``"cuda"`` also as ``"cuda:N"``).
DEVICE_TYPES = ("cpu", "cuda")


# --------------------------------------------------------------------------------------------------
# Devices and seeds
# --------------------------------------------------------------------------------------------------


def parse_device(device: Any, name: str = "device") -> torch.device:
    """A ``torch.device`` of a supported type from a string such as ``"cpu"``, ``"cuda"`` or ``"cuda:1"``.

    Only the spelling is checked here; :func:`resolve_device` also checks that the device exists.

    Raises:
        ValueError: not a string, not a device, or a device type other than cpu and cuda.
    """
    if isinstance(device, torch.device):
        device = str(device)
    what = "a device name such as 'cpu', 'cuda' or 'cuda:0'"
    if not isinstance(device, str):
        fail(name, what, device)
    try:
        dev = torch.device(device)
    except RuntimeError:
        fail(name, what, device)
    if dev.type not in DEVICE_TYPES:
        fail(name, what, device, hint=f"device type {dev.type!r} is not supported")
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


def use_deterministic_algorithms() -> None:
    """Ask torch for deterministic kernels, process-wide (the same eager flag as
    ``torch.use_deterministic_algorithms(True)``).

    The public call also imports the inductor compiler to set its own flag, 2.5 s in every process that
    starts a run; the learner runs eagerly, so the eager flag is set directly, and inductor's too when
    the process has already imported it (a caller of ``torch.compile``).
    """
    torch._C._set_deterministic_algorithms(True, warn_only=False)
    inductor = sys.modules.get("torch._inductor.config")
    if inductor is not None:
        inductor.deterministic = True  # type: ignore[attr-defined]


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


def torch_seed(seed: int | np.random.SeedSequence) -> int:
    """The integer that seeds a ``torch.Generator``: ``seed`` itself, or a SeedSequence's first word.

    SPEC §3.12 seeds torch from ``children[0].generate_state(1)[0]``; passing that child here does the same.
    """
    if isinstance(seed, np.random.SeedSequence):
        return int(seed.generate_state(1)[0])
    if is_int(seed) and seed >= 0:
        return int(seed)
    fail("seed", "an integer >= 0 or a numpy SeedSequence", seed)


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

    #: Evaluate output layers of at most :data:`NARROW_OUTPUT` columns member by member
    #: (:func:`_narrow_product`) instead of with one ``bmm``. Off by default, since it changes the rounding
    #: of those layers; ``SACConfig(update="fast")`` and ``CuriosityEnsemble(fast=True)`` turn it on.
    narrow_products: bool = False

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
                if self.narrow_products and w.shape[2] <= NARROW_OUTPUT:
                    x = _narrow_product(x, w, out).add_(b)
                else:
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


def _narrow_product(x: Tensor, w: Tensor, out: Tensor) -> Tensor:
    """x·W per member for a narrow W, written into ``out``.

    MKL's batched product with one to a few output columns runs at a small fraction of its matrix-product
    rate (several times slower than the same arithmetic as one product per member); with one column, a
    product per member is a matrix-vector product, and with a few, the transposed product Wᵀ·xᵀ has the
    long dimension last. Each entry is the same length-fan_in dot product, summed in another order.

    Shape:
        x: (K, B, fan_in), possibly a stride-0 expansion of one shared input; w: (K, fan_in, fan_out);
        out: (K, B, fan_out)
    """
    for k in range(w.shape[0]):
        if w.shape[2] == 1:
            torch.mm(x[k], w[k], out=out[k])
        else:
            out[k].copy_(torch.mm(w[k].t().contiguous(), x[k].t()).t())  # a row-major Wᵀ: 2x faster
    return out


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
