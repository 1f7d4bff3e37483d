"""Prediction-error curiosity: an ensemble of forward, inverse and reward models (SPEC §3.5).

Paper §2.2.1 and Fig. 1: the curiosity of a transition (s, a, r, s') is the error of models trained on
recent experience. A forward model F(s, a) -> s', an inverse model G(s, s') -> a (linear output, predicting
the *executed* action, SPEC §2 aa) and a reward model H(s, a) -> r are combined with the weights
(w_f, w_inv, w_r) of Appendix B (Pendulum and Hopper: (0, 1, 0), SPEC §2 k). The models see raw
observations (no encoder, no normalisation, SPEC §2 aa).

The M members of one head share a :class:`~curiosity_replay.algos.nn.StackedMLP`, so a score or a training
step over all members is one batched matrix product per layer, and gradients are computed explicitly
(:meth:`~curiosity_replay.algos.nn.StackedMLP.backward`) as in the SAC learner. Each head has one
:class:`~curiosity_replay.algos.nn.FusedAdam` over its stacked members' parameters, which is exactly one Adam
per (member, head) network: Adam is element-wise and every member steps together with the same
hyper-parameters.

The training data come from the ensemble's own curiosity FIFO (a ring of ``fifo_capacity`` rows, SPEC §2 w:
N·34 // 100). *What* is pushed is the caller's choice, the ``curiosity_feed`` of SPEC §2 b:

* ``"evicted"`` (default of the project, as the authors ran it): each step push the transition that the
  main buffer's 5 % FIFO front evicted on that step, or the new transition while the front is not full
  yet (the first C_f transitions therefore enter twice: once now, once on eviction; the models lag the
  stream by C_f steps);
* ``"new"``: push the new transition every step.

Cost: scoring and training every step is most of a curiosity buffer's cost. What a caller can lower,
without changing the paper's default: how often the nets train (:class:`TrainCadence`: every k
transitions, k Adam steps at once or one), where they live (``device``), and how many transitions one
score evaluates (:meth:`CuriosityEnsemble.score` takes a batch: one product per layer for k rows).
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.nn import FusedAdam, StackedMLP, resolve_device, to_device, torch_seed
from curiosity_replay.validation import check_bool, check_choice, check_int, check_real, check_sequence

#: Head names in the order of the weights tuple (w_f, w_inv, w_r) of SPEC §3.5.
HEADS = ("forward", "inverse", "reward")
CURIOSITY_FEEDS = ("evicted", "new")


@dataclass(frozen=True)
class CuriosityScore:
    """Curiosity of k transitions and the per-member, per-head errors behind it (SPEC §5.1 item 5).

    Attributes:
        curiosity: (1/M) Σ_i Σ_h w_h e_h[i] per transition.
        errors: head name -> per-member squared error (mean over output dims); only evaluated heads.

    Shape:
        curiosity: (k,) float64
        errors[head]: (M, k) float64
    """

    curiosity: np.ndarray
    errors: dict[str, np.ndarray]


class CuriosityEnsemble:
    """M members of forward / inverse / reward prediction models and their curiosity FIFO (SPEC §3.5).

    Args:
        obs_dim: S.
        act_dim: A.
        members: M (Appendix B, Table 2: Pendulum and Hopper 3, Walker2d 1; Tables 3/4: 1).
        weights: (w_f, w_inv, w_r), each >= 0, at least one > 0.
        fifo_capacity: rows of the curiosity FIFO (SPEC §2 w: N·34 // 100; 6800 for Pendulum's N = 20 000).
        batch_size: rows each (member, head) draws per training step (paper: 512).
        lr: Adam learning rate (3e-4).
        hidden: hidden widths of every model ([256, 256]).
        train_zero_weight_heads: also train and evaluate heads whose weight is 0 (SPEC §2 k; the
            authors' code trains all heads). They never contribute to the curiosity value.
        seed: an int or a SeedSequence (SPEC §3.12: the "curiosity batches" child). It seeds the
            initial weights (a torch Generator) and the batch indices (a numpy Generator).
        device: ``"cpu"`` (default) or ``"cuda"`` / ``"cuda:N"``: where the models and their optimisers
            live. The curiosity FIFO and the batch indices stay on the host (the same draws on every
            device); each training batch is gathered there and handed over pinned. Initial weights are
            drawn on the CPU, so they are the same on every device. :meth:`update` never waits for the
            device; :meth:`score_details` returns host arrays, so it does (the buffer needs the value now).
        fast: evaluate the one-column output layers (inverse and reward heads of 1-D actions) member by
            member (:attr:`~curiosity_replay.algos.nn.StackedMLP.narrow_products`), several times faster on
            MKL than a batched product of one column; rounded differently, so off by default
            (``SACConfig(update="fast")`` runs turn it on).

    Raises:
        ValueError: a parameter is out of range; the message names it and the allowed values.

    Shape:
        score / score_details / push: obs, next_obs (S,) or (k, S); action (A,) or (k, A); reward () or (k,)
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        members: int = 1,
        weights: Sequence[float] = (0.0, 1.0, 0.0),
        fifo_capacity: int = 6800,
        batch_size: int = 512,
        lr: float = 3e-4,
        hidden: Sequence[int] = (256, 256),
        train_zero_weight_heads: bool = False,
        seed: int | np.random.SeedSequence = 0,
        device: str = "cpu",
        fast: bool = False,
    ) -> None:
        self.device = resolve_device(device, "CuriosityEnsemble device")
        self.weights = _validate(obs_dim, act_dim, members, weights, fifo_capacity, batch_size, lr, hidden,
                                 train_zero_weight_heads)
        self.obs_dim, self.act_dim, self.members = int(obs_dim), int(act_dim), int(members)
        self.fifo_capacity, self.batch_size, self.lr = int(fifo_capacity), int(batch_size), float(lr)
        self.hidden = tuple(int(h) for h in hidden)
        self.train_zero_weight_heads = train_zero_weight_heads
        #: Heads that are trained and evaluated (weight > 0, or all with train_zero_weight_heads).
        self.active_heads = active_heads(self.weights, train_zero_weight_heads)

        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(torch_seed(seed))
        init_ss, batch_ss = ss.spawn(2)
        gen = torch.Generator().manual_seed(torch_seed(init_ss))
        s, a = self.obs_dim, self.act_dim
        dims = {"forward": (s + a, s), "inverse": (2 * s, a), "reward": (s + a, 1)}
        # All three heads always exist (so the weights drawn for one head do not depend on the others'
        # weights); only the active ones are ever evaluated or stepped.
        self.nets = {h: StackedMLP(i, self.hidden, o, self.members, gen).to(self.device) for h, (i, o) in dims.items()}
        for net in self.nets.values():
            net.narrow_products = bool(check_bool("CuriosityEnsemble fast", fast))
        shared: dict[tuple[Any, ...], Tensor] = {}
        for net in self.nets.values():  # heads run one after another: one set of scratch buffers
            net.workspace = shared
        self.optimizers = {h: FusedAdam(net.parameter_list(), lr=self.lr) for h, net in self.nets.items()}
        self.rng = np.random.default_rng(batch_ss)

        cap = self.fifo_capacity
        self._obs = np.zeros((cap, s), np.float32)
        self._action = np.zeros((cap, a), np.float32)
        self._reward = np.zeros(cap, np.float32)
        self._next_obs = np.zeros((cap, s), np.float32)
        self._write = 0
        self._size = 0

    # ----------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        """Rows currently held by the curiosity FIFO."""
        return self._size

    def push(self, obs: Any, action: Any, reward: Any, next_obs: Any) -> None:
        """Append one transition or a batch of k to the curiosity FIFO, overwriting the oldest rows.

        Which transition to push is the caller's ``curiosity_feed`` decision (module docstring, SPEC §2 b).
        """
        o, act, r, o2 = self._rows(obs, action, reward, next_obs)
        k, cap = len(r), self.fifo_capacity
        if k >= cap:  # only the newest `cap` rows survive; keep the ring order consistent
            o, act, r, o2 = o[-cap:], act[-cap:], r[-cap:], o2[-cap:]
            self._write = (self._write + k - cap) % cap
            k = cap
        slots = (self._write + np.arange(k)) % cap
        self._obs[slots], self._action[slots], self._reward[slots], self._next_obs[slots] = o, act, r, o2
        self._write = int((self._write + k) % cap)
        self._size = min(self._size + k, cap)

    def score(self, obs: Any, action: Any, reward: Any, next_obs: Any) -> np.ndarray:
        """Curiosity of each transition with the current models, no gradient (SPEC §3.5).

        Shape:
            returns (k,) float64 (k = 1 for a single transition)
        """
        return self.score_details(obs, action, reward, next_obs).curiosity

    def score_details(self, obs: Any, action: Any, reward: Any, next_obs: Any) -> CuriosityScore:
        """Curiosity plus every evaluated member's and head's error, for the per-step trace (SPEC §5.1).

        e_f = mean_dims (F(s,a) − s')², e_inv = mean_dims (G(s,s') − a)², e_r = (H(s,a) − r)²;
        cur = (1/M) Σ_i (w_f e_f[i] + w_inv e_inv[i] + w_r e_r[i]).
        """
        o, act, r, o2 = (to_device(x, self.device) for x in self._rows(obs, action, reward, next_obs))
        errors: dict[str, np.ndarray] = {}
        cur = torch.zeros(len(r), dtype=torch.float64)
        with torch.no_grad():
            for head in self.active_heads:
                inputs, target = self._head_io(head, o, act, r, o2)
                pred, _ = self.nets[head].forward_cached(inputs)
                err = (pred - target).square().mean(dim=-1).double()  # (M, k)
                if self.device.type != "cpu":
                    err = err.cpu()
                errors[head] = err.numpy()
                cur += self.weights[HEADS.index(head)] * err.mean(dim=0)
        return CuriosityScore(curiosity=cur.numpy(), errors=errors)

    def update(self) -> dict[str, Tensor]:
        """One Adam step per active (member, head), each on its own batch from the curiosity FIFO.

        Loss 0.5·mean((prediction − target)²) over the batch and the output dims (SPEC §3.5). Each
        member and head draws ``batch_size`` rows uniformly with replacement.

        Returns:
            ``"<head>_loss"`` -> detached (M,) tensor of the members' losses before the step, on the
            ensemble's device.

        Raises:
            RuntimeError: the curiosity FIFO is empty.
        """
        if self._size == 0:
            raise RuntimeError("CuriosityEnsemble.update() needs at least one pushed transition; call push() first")
        losses: dict[str, Tensor] = {}
        with torch.no_grad():
            for head in self.active_heads:
                idx = self.rng.integers(0, self._size, size=(self.members, self.batch_size))
                o, act, r, o2 = (to_device(x[idx], self.device)
                                 for x in (self._obs, self._action, self._reward, self._next_obs))
                inputs, target = self._head_io(head, o, act, r, o2)
                pred, cache = self.nets[head].forward_cached(inputs)
                diff = pred - target  # (M, B, out)
                losses[f"{head}_loss"] = 0.5 * diff.square().mean(dim=(-2, -1))  # (M,)
                # d/dpred of 0.5·mean(diff²) is diff / (B·out); members' parameters are disjoint, so each
                # member's gradient is that of its own loss.
                grads, _ = self.nets[head].backward(cache, diff.div_(diff.shape[1] * diff.shape[2]))
                self.optimizers[head].step(grads)  # type: ignore[arg-type]
        return losses

    # ----------------------------------------------------------------------------------------------
    @staticmethod
    def _head_io(head: str, o: Tensor, act: Tensor, r: Tensor, o2: Tensor) -> tuple[Tensor, Tensor]:
        """Input and target of a head. Shape: leading dims (...,) kept; target (..., out)."""
        if head == "forward":
            return torch.cat((o, act), dim=-1), o2
        if head == "inverse":
            return torch.cat((o, o2), dim=-1), act
        return torch.cat((o, act), dim=-1), r.unsqueeze(-1)

    def _rows(self, obs: Any, action: Any, reward: Any, next_obs: Any) -> tuple[np.ndarray, ...]:
        """Validate one transition or k of them; return contiguous float32 (k, ·) arrays.

        Raises:
            ValueError: a field has the wrong shape (the message names it and the expected shape), holds
                something other than real numbers (None, a string), or holds a NaN or inf (or a value beyond
                float32): a NaN score would reach the buffer's priorities, a NaN row would train the nets on it.
        """
        o = _real_array("obs", obs)
        if o.ndim not in (1, 2) or o.shape[-1] != self.obs_dim or (o.ndim == 2 and o.shape[0] == 0):
            raise ValueError(f"obs has shape {o.shape}; expected ({self.obs_dim},) or (k, {self.obs_dim}), k >= 1")
        single = o.ndim == 1
        k = 1 if single else o.shape[0]
        lead: tuple[int, ...] = () if single else (k,)
        expected = {"obs": lead + (self.obs_dim,), "action": lead + (self.act_dim,), "reward": lead,
                    "next_obs": lead + (self.obs_dim,)}
        out = []
        for name, value in (("obs", o), ("action", action), ("reward", reward), ("next_obs", next_obs)):
            arr = _real_array(name, value)
            if arr.shape != expected[name]:
                raise ValueError(f"{name} has shape {arr.shape}; expected {expected[name]} to match obs {o.shape}")
            out.append(np.ascontiguousarray(arr.reshape((k, -1) if name != "reward" else (k,))))
        # One float64 sum per field is non-finite iff an element is (finite float32 values cannot overflow it).
        for name, arr in zip(("obs", "action", "reward", "next_obs"), out, strict=True):
            if not math.isfinite(float(arr.sum(dtype=np.float64))):
                raise ValueError(f"{name} holds NaN or inf (or values beyond float32); every value must be finite, so "
                                 "nothing is scored or pushed")
        return tuple(out)

    # ----------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Weights, optimiser states, the curiosity FIFO and the batch RNG (copies)."""
        state = {
            "obs_dim": self.obs_dim, "act_dim": self.act_dim, "members": self.members,
            "hidden": self.hidden, "fifo_capacity": self.fifo_capacity, "maths": self._maths(),
            "nets": {h: net.state_dict() for h, net in self.nets.items()},
            "optimizers": {h: opt.state_dict() for h, opt in self.optimizers.items()},
            "fifo": {"obs": self._obs, "action": self._action, "reward": self._reward,
                     "next_obs": self._next_obs, "write": self._write, "size": self._size},
            "rng": self.rng.bit_generator.state,
        }
        return copy.deepcopy(state)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` of an ensemble with the same shape parameters.

        Raises:
            ValueError: the saved ensemble has other dimensions, member count, widths or FIFO capacity.
        """
        sc.check_keys("ensemble", state, ("obs_dim", "act_dim", "members", "hidden", "fifo_capacity"))
        for key in ("obs_dim", "act_dim", "members", "hidden", "fifo_capacity"):
            saved, mine = state[key], getattr(self, key)
            if (tuple(saved) if key == "hidden" and isinstance(saved, (list, tuple)) else saved) != mine:
                raise ValueError(f"state_dict has {key}={saved!r}; this CuriosityEnsemble has {key}={mine!r}")
        self._check_maths(state.get("maths"))
        # Whole state checked before anything is assigned (a rejected state leaves the ensemble untouched).
        # States saved before "maths" was recorded hold none; they are checked without it.
        sc.check_like("ensemble", state, {k: v for k, v in self.state_dict().items()
                                          if k != "rng" and (k != "maths" or k in state)})
        sc.check_bit_generator_state("ensemble.rng", state["rng"])
        fifo = state["fifo"]
        sc.check_int("ensemble.fifo.size", fifo["size"], 0, self.fifo_capacity)
        sc.check_int("ensemble.fifo.write", fifo["write"], 0, self.fifo_capacity - 1)
        if fifo["size"] < self.fifo_capacity and fifo["write"] != fifo["size"]:  # what push() keeps while filling
            raise ValueError(f"state entries 'ensemble.fifo.write' ({fifo['write']}) and 'ensemble.fifo.size' "
                             f"({fifo['size']}) disagree: until the FIFO is full the next write is at its size")
        for h in self.nets:
            steps = state["optimizers"][h]["steps"]
            if any(not torch.equal(s, steps[0]) for s in steps):
                raise ValueError(f"state entry 'ensemble.optimizers.{h}.steps' holds different step counts")
        for h, net in self.nets.items():
            net.load_state_dict(state["nets"][h])
            self.optimizers[h].load_state_dict(state["optimizers"][h])
        fifo = state["fifo"]
        self._obs[...], self._action[...] = fifo["obs"], fifo["action"]
        self._reward[...], self._next_obs[...] = fifo["reward"], fifo["next_obs"]
        self._write, self._size = int(fifo["write"]), int(fifo["size"])
        self.rng.bit_generator.state = copy.deepcopy(state["rng"])


    def _maths(self) -> dict[str, Any]:
        """What a score and an update compute beyond the shapes: head weights, learning rate, batch size."""
        return {"weights": list(self.weights), "lr": self.lr, "batch_size": self.batch_size,
                "train_zero_weight_heads": self.train_zero_weight_heads}

    def _check_maths(self, saved: Any) -> None:
        """Raise ValueError naming every setting where a state's ``maths`` differs from this ensemble's
        (the same weights under other head weights score another curiosity); None: not recorded."""
        if saved is None:
            return
        mine = self._maths()
        sc.check_keys("ensemble.maths", saved, tuple(mine))
        differ = [k for k in mine if (list(saved[k]) if k == "weights" else saved[k]) != mine[k]]
        if differ:
            raise ValueError("state_dict was saved by a CuriosityEnsemble with "
                             + ", ".join(f"{k}={saved[k]!r}" for k in differ) + "; this one has "
                             + ", ".join(f"{k}={mine[k]!r}" for k in differ)
                             + ": build it with the saved settings to continue")


class TrainCadence:
    """When a :class:`CuriosityEnsemble` trains, counted in the transitions it is told about (its cost knob).

    The paper trains every curiosity net once per env step (``every=1``, the default, which is exactly
    one :meth:`CuriosityEnsemble.update` per :meth:`tick`). ``every=k`` trains at every k-th tick only, and
    then runs ``updates`` Adam steps back to back: by default k of them, so the ensemble takes as many
    steps as the paper's, in bursts on a FIFO that moved k rows between them (the cost of an update stays
    the same: this saves only the per-step overheads); ``updates=1`` takes one, so training costs about
    1/k of the paper's. The scores between two trainings come from the same models.

    Args:
        every: ticks per training (>= 1).
        updates: Adam steps per training (>= 1); ``None``: ``every``.

    Raises:
        ValueError: ``every`` or ``updates`` below 1 or not an int.
    """

    def __init__(self, every: int = 1, updates: int | None = None) -> None:
        self.every = check_int("curiosity train_every", every, 1, hint="1 trains at every transition, as the paper")
        self.updates = self.every if updates is None else check_int(
            "curiosity updates", updates, 1, hint="Adam steps per training; leave it out for as many as train_every")
        #: Ticks counted so far.
        self.ticks = 0
        #: Adam steps taken by :meth:`tick` so far (each active head and member steps in each).
        self.n_updates = 0

    def tick(self, ensemble: CuriosityEnsemble) -> dict[str, Tensor] | None:
        """Count one transition and train ``ensemble`` if it is due; the losses of its last update, else None."""
        self.ticks += 1
        if self.ticks % self.every:
            return None
        losses: dict[str, Tensor] = {}
        for _ in range(self.updates):
            losses = ensemble.update()
        self.n_updates += self.updates
        return losses

    def state_dict(self) -> dict[str, int]:
        """The counters (the settings are the constructor's)."""
        return {"ticks": self.ticks, "n_updates": self.n_updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`.

        Raises:
            ValueError: a counter is missing, negative or not an int.
        """
        sc.check_keys("cadence", state, ("ticks", "n_updates"))
        ticks = sc.check_int("cadence.ticks", state["ticks"], 0)
        self.n_updates = sc.check_int("cadence.n_updates", state["n_updates"], 0)
        self.ticks = ticks

    def __repr__(self) -> str:
        return f"TrainCadence(every={self.every}, updates={self.updates}, ticks={self.ticks})"


def push_feed(ensemble: CuriosityEnsemble, transition: tuple[np.ndarray, np.ndarray, float, np.ndarray], *,
              feed: str, front_capacity: int, delay: deque) -> None:
    """Push one step's ``curiosity_feed`` transition into the ensemble's FIFO (SPEC §2 b).

    ``"evicted"`` with a front: ``delay`` is a delay line as long as the main buffer's FIFO front
    (``front_capacity`` rows), so its head is what the front just evicted; until the front is full the new
    transition itself is pushed. ``"new"`` (or a buffer without a front): the new transition. Shared by the
    runner (``experiment.Experiment``) and the Stable-Baselines3 adapter, so both feed the models alike.

    Shape:
        transition: (obs (S,), action (A,), reward, next_obs (S,)), float32 arrays

    Raises:
        ValueError: a ``feed`` other than ``"evicted"`` / ``"new"`` (a typo would feed as ``"new"``), or a
            ``front_capacity`` that is not an int >= 0 (a float or a negative one would set another delay), or
            (``"evicted"`` with a front) a ``delay`` with a ``maxlen`` or more than ``front_capacity`` rows.
    """
    check_choice("curiosity_feed", feed, CURIOSITY_FEEDS, hint="SPEC §2 b")
    check_int("front_capacity", front_capacity, 0, hint="rows of the main buffer's FIFO front; 0 if it has none")
    pushed = transition
    if feed == "evicted" and front_capacity:
        # A bounded deque drops what the front evicts before it is read (every push would be the new row); a
        # longer one (another front's) delays by more than the front.
        if delay.maxlen is not None or len(delay) > front_capacity:
            raise ValueError(f"delay must be an unbounded deque of at most front_capacity={front_capacity} rows; got "
                             f"one of {len(delay)} rows with maxlen={delay.maxlen}; pass deque() and keep it")
        delay.append(transition)
        if len(delay) > front_capacity:
            pushed = delay.popleft()  # what the main front FIFO just evicted
    obs, action, reward, next_obs = pushed
    ensemble.push(obs[None], action[None], np.array([reward], np.float32), next_obs[None])


def active_heads(weights: Sequence[float], train_zero_weight_heads: bool,
                 names: Sequence[str] = HEADS) -> tuple[str, ...]:
    """The heads that are trained and evaluated: those of weight > 0, or all of them with
    ``train_zero_weight_heads`` (SPEC §2 k). Shared by the ensemble and ``experiments.config``
    (``CuriosityParams.active_heads``, which names the heads by their weight fields via ``names``).

    Shape:
        weights: (3,) as (w_f, w_inv, w_r), each >= 0; names: (3,) in the same order
    """
    return tuple(h for h, w in zip(names, weights, strict=True) if w > 0 or train_zero_weight_heads)


def _real_array(name: str, value: Any) -> np.ndarray:
    """``value`` as a float32 array, converted as ``np.asarray(value, dtype=np.float32)`` does; ValueError for
    anything but real numbers (None would become NaN, a string would be parsed, a complex number lose its
    imaginary part)."""
    kind = value.dtype.kind if isinstance(value, (np.ndarray, np.generic)) else np.asarray(value).dtype.kind
    if kind not in "biuf":
        raise ValueError(f"{name} must hold real numbers; got {value!r}")
    return np.asarray(value, dtype=np.float32)


def _validate(
    obs_dim: Any, act_dim: Any, members: Any, weights: Any, fifo_capacity: Any, batch_size: Any, lr: Any,
    hidden: Any, train_zero_weight_heads: Any,
) -> tuple[float, float, float]:
    """Check the constructor arguments; return the weights as floats."""
    name = "CuriosityEnsemble {}".format
    for field, value in (("obs_dim", obs_dim), ("act_dim", act_dim), ("members", members),
                         ("fifo_capacity", fifo_capacity), ("batch_size", batch_size)):
        check_int(name(field), value, 1)
    hint = "expected three numbers (w_f, w_inv, w_r) >= 0, at least one > 0, e.g. (0, 1, 0) (Pendulum/Hopper)"
    w = tuple(check_real(name(f"weights[{i}]"), x, 0.0, hint=hint)
              for i, x in enumerate(check_sequence(name("weights"), weights, 3, hint=hint)))
    if not any(x > 0 for x in w):
        raise ValueError(f"{name('weights')} must not all be 0; got {weights!r}; {hint}")
    check_real(name("lr"), lr, 0.0, low_open=True)
    for h in check_sequence(name("hidden"), hidden, min_length=1, hint="positive ints, e.g. (256, 256)"):
        check_int(name("hidden"), h, 1)
    check_bool(name("train_zero_weight_heads"), train_zero_weight_heads)
    return w  # type: ignore[return-value]
