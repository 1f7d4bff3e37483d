"""The seven buffers as a Stable-Baselines3 replay buffer, with online curiosity (paper §2; SPEC §3.5).

Usage::

    from stable_baselines3 import SAC
    from curiosity_replay.integrations.sb3 import CuriosityReplayBuffer

    model = SAC("MlpPolicy", env, buffer_size=20_000, learning_starts=512,
                replay_buffer_class=CuriosityReplayBuffer,
                replay_buffer_kwargs=dict(kind="hrbts", paper=("pendulum", "prolonged")))

:class:`CuriosityReplayBuffer` subclasses SB3's ``ReplayBuffer`` (so SB3's ``issubclass`` checks pass and it
takes SB3's constructor arguments) but stores nothing in SB3's arrays: every transition goes into one
:func:`~curiosity_replay.algos.buffers.make_buffer` buffer of ``buffer_size`` rows in all. What SB3 hands to
``add`` is, per env step, in the order of the runner (``experiment.Experiment.step``):

1. scored by a :class:`~curiosity_replay.algos.curiosity.CuriosityEnsemble` with its current models (curiosity
   buffers only: ``hrbts``, ``hcb``, ``hcb_ts``),
2. stored with the hidden task id ``info["task_id"]`` and the global step (the adapter's count of
   transitions seen). An env that reports no ``task_id`` (not one of ours) stores task 0; only ``oracle``
   acts on the id, and then requires it, one for all the envs of an ``add`` (it splits its one stream at the
   task changes). A ``task_id`` must be an integer in [-1, 32767] (stored as int16), as the envs' ``set_task``
   takes it: -1 is the envs' "unknown task" (a value off the test values, e.g. ``set_task(1.2)`` on
   ``NonStationaryPendulum``): each distinct ``info["task_value"]`` of such a step gets an id of its own, the
   smallest from :data:`FIRST_UNKNOWN_TASK_ID` (3, after the test values' 0, 1, 2) that no reported id and no
   other unknown value holds, in order of first appearance (:attr:`CuriosityReplayBuffer.unknown_task_ids`;
   pickled, so a loaded buffer continues the numbering).
   An unknown task without a ``task_value``, or a reported id an unknown value already holds, raises a
   ``ValueError`` at ``add`` (pass ``task_id=`` to ``set_task`` / ``make_env``, or use the
   ``curiosity_replay/<Env>-<setting>-v0`` ids, which give every value an id),
3. pushed into the ensemble's FIFO by the ``curiosity_feed`` (:func:`~curiosity_replay.algos.curiosity.push_feed`),
4. once the buffer holds ``curiosity_start`` rows: one Adam step of every curiosity net (one per env step, as
   the runner pairs it with each SAC update).

Curiosity cost (the defaults are the paper's and give the runner's numbers): ``curiosity_train_every=k``
trains the nets at every k-th transition only, ``curiosity_updates`` Adam steps at once (default k: as
many steps as the paper's; 1: about 1/k of the training cost; :class:`~curiosity_replay.algos.curiosity.
TrainCadence`); ``curiosity=dict(device="cuda")`` (or ``"auto"``: SB3's device) moves the nets; and
``curiosity_batch_score=True`` scores the ``n_envs`` transitions of one vectorised step in one batch with
the models as they were before that step, instead of one by one, each after the previous one's update.

``terminated`` is ``done`` (booleans or 0 / 1) and not a time-limit truncation (``info["TimeLimit.truncated"]``) when
``handle_timeout_termination`` is on, as SB3's own buffer computes ``dones * (1 - timeouts)``. With
``n_envs`` > 1 the envs' transitions of one step are taken in env order, each a step of the stream.

Seeds: SB3 does not hand its seed to ``replay_buffer_class``, so without ``seed`` the adapter takes the seed
of the model that builds it (``SAC(..., seed=3)``), and derives the buffer's and the ensemble's streams from
it as from an explicit ``seed``.

Saving: SB3's ``save_replay_buffer`` pickles the object; pickling goes through the buffer's and the
ensemble's ``state_dict`` (storage, RNG, detector, networks, optimisers, curiosity FIFO, delay line), so a
``load_replay_buffer``-ed adapter continues, and samples, exactly as the saved one. It also keeps each env's
last ``info["schedule_step"]``, which :meth:`CuriosityReplayBuffer.resume_schedule` hands back to the
drifting envs of a resumed run.

SB3's ring attributes: ``full`` is True once ``buffer_size`` transitions were added (all envs together; MTR:
its ``max_size``) and stays True, as SB3's flag does once its ring has wrapped; ``pos`` raises
``AttributeError``, as the buffers keep rows by their policy, not at a ring index.

Logging: :class:`CuriosityLogCallback` writes the composition, boundaries, detector state and curiosity
statistics to SB3's logger every N steps.
"""

from __future__ import annotations

import inspect
import itertools
import math
from collections import deque
from typing import Any, Literal, overload

import numpy as np
import torch
from gymnasium import spaces

from curiosity_replay.extras import explain

try:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.type_aliases import ReplayBufferSamples
    from stable_baselines3.common.vec_env import VecEnv
except ModuleNotFoundError as err:  # Stable-Baselines3 is the extra "sb3"
    raise explain(err, "curiosity_replay.integrations.sb3 (the Stable-Baselines3 adapter)") from err

from curiosity_replay.algos.buffers import (
    BUFFER_NAMES,
    CURIOSITY_BUFFERS,
    MultiTimescaleBuffer,
    SampleInfo,
    make_buffer,
)
from curiosity_replay.algos.buffers.storage import Batch
from curiosity_replay.algos.curiosity import CURIOSITY_FEEDS, CuriosityEnsemble, TrainCadence, push_feed
from curiosity_replay.algos.detector import SNRDetector
from curiosity_replay.algos.shift_detector import LogShiftDetector
from curiosity_replay.experiments.config import load_config
from curiosity_replay.integrations.sb3_rows import (
    check_finite,
    check_one_task,
    done_flags,
    env_rows,
    per_env,
    read_schedule_step,
    read_task_value,
    read_truncated,
)
from curiosity_replay.tasks.schedules import TEST_VALUES
from curiosity_replay.validation import check_bool, check_choice, check_flag, check_int, check_real, fail

__all__ = ["CuriosityLogCallback", "CuriosityReplayBuffer"]

#: make_buffer's parameters that replay_buffer_kwargs may set (capacity, dims and seed come from SB3 / ``seed``).
BUFFER_PARAMS = tuple(p for p in inspect.signature(make_buffer).parameters
                      if p not in ("name", "capacity", "obs_dim", "act_dim", "seed"))
#: CuriosityEnsemble parameters that ``curiosity=dict(...)`` may set (dims, FIFO size and seed are derived;
#: ``device="auto"`` is SB3's device).
ENSEMBLE_PARAMS = ("members", "weights", "batch_size", "lr", "hidden", "train_zero_weight_heads", "device", "fast")
#: The paper's curiosity-FIFO fraction of N (SPEC §2 w: N·34 // 100).
CURIOSITY_FIFO_FRAC = 0.34
_STATE_VERSION = 1
#: The curiosity arguments as ``_init_args`` holds their defaults; another value for a kind outside
#: :data:`CURIOSITY_BUFFERS` would be ignored, so it is refused.
_CURIOSITY_DEFAULTS: dict[str, Any] = {
    "curiosity": {}, "curiosity_feed": None, "curiosity_fifo_frac": None, "curiosity_start": None,
    "curiosity_train_every": 1, "curiosity_updates": None, "curiosity_batch_score": False}
#: The adapter's own keyword arguments (the rest of ``replay_buffer_kwargs`` are :data:`BUFFER_PARAMS`).
ADAPTER_PARAMS = ("kind", "seed", "paper", "curiosity", "curiosity_feed", "curiosity_fifo_frac", "curiosity_start",
                  "curiosity_train_every", "curiosity_updates", "curiosity_batch_score")
#: Frames above ``__init__`` searched for the SB3 model that builds the buffer (SB3 calls the class from
#: ``OffPolicyAlgorithm._setup_model``; subclasses of the adapter add a frame each).
_MODEL_SEARCH_DEPTH = 8
#: The first id the adapter gives a task the env reports as unknown (``info["task_id"] < 0``): the envs give
#: their test values the ids 0, 1, 2, so unknown values start after them.
FIRST_UNKNOWN_TASK_ID = max(len(values) for values in TEST_VALUES.values())
#: The largest task id the buffers store (their ``task`` field is int16).
TASK_ID_MAX = int(np.iinfo(np.int16).max)
_UNKNOWN_TASK_FIX = ("pass task_id= to set_task / make_env, or use the curiosity_replay/<Env>-<setting>-v0 ids, "
                     "which give every value an id")
_NO_RING = ("CuriosityReplayBuffer has no ring position 'pos': its buffers keep rows by policy, not at a ring "
            "index; use size() for the rows stored and full for 'has been filled'")


def _model_seed() -> tuple[bool, int | None]:
    """``(found, seed)`` of the SB3 model whose ``_setup_model`` is building this buffer.

    SB3 does not pass its seed to ``replay_buffer_class``; it calls ``set_random_seed(model.seed)`` and then
    builds the buffer from a method of the model, so the model is ``self`` of a calling frame.
    """
    frame = inspect.currentframe()
    try:
        frame = frame.f_back.f_back if frame is not None and frame.f_back is not None else None
        for _ in range(_MODEL_SEARCH_DEPTH):
            if frame is None:
                break
            owner = frame.f_locals.get("self")
            if isinstance(owner, BaseAlgorithm):
                seed = owner.seed
                return True, None if seed is None else int(seed)
            frame = frame.f_back
        return False, None
    finally:
        del frame


def _resolve_seed(seed: int | None) -> int:
    """The buffer's seed: ``seed`` if given, else the building SB3 model's seed, else 0.

    An SB3 model built with ``seed=None`` is not reproducible, so neither is its buffer: it then takes a
    fresh seed from the OS (recorded, so a pickled buffer rebuilds with it).
    """
    if seed is not None:
        return check_int("seed", seed, 0, hint="or leave it out to take the SB3 model's seed")
    found, model_seed = _model_seed()
    if not found:
        return 0
    if model_seed is None:
        return int(np.random.SeedSequence().generate_state(1, dtype=np.uint32)[0])
    return model_seed


def _box_dim(space: Any, what: str) -> int:
    if not isinstance(space, spaces.Box) or space.shape is None:
        raise ValueError(f"CuriosityReplayBuffer needs a Box {what} space (the buffers store flat float32 rows); "
                         f"got {space!r}")
    return int(np.prod(space.shape))


def _paper_defaults(paper: Any) -> tuple[dict[str, Any], dict[str, Any], str, float]:
    """Buffer and curiosity parameters of the paper's Appendix B for ``paper = (env, setting)``."""
    if not (isinstance(paper, (tuple, list)) and len(paper) == 2):
        raise ValueError(f"paper must be (env, setting), e.g. ('pendulum', 'prolonged'); got {paper!r}")
    cfg = load_config(str(paper[0]), str(paper[1]), "paper")
    buf = cfg.buffer_kwargs()
    buf.pop("capacity")  # SB3's buffer_size is the budget
    cur = cfg.curiosity
    ens = {"members": cur.members, "weights": tuple(cur.weights), "batch_size": cfg.batch_size,
           "train_zero_weight_heads": cur.train_zero_weight_heads}
    return buf, ens, cur.feed, cur.fifo_frac


def _with_paper(paper: dict[str, Any], given: dict[str, Any]) -> dict[str, Any]:
    """The buffer parameters: the ``given`` ones win over the ``paper`` ones. An explicit ``mtr_variant``
    brings its own n_sub and beta, so the paper's (3, 0.5; SPEC §2 o) are dropped; an explicit n_sub or beta
    still wins over the variant's (:func:`~curiosity_replay.algos.buffers.make_buffer`)."""
    if "mtr_variant" in given:
        paper = {name: value for name, value in paper.items() if name not in ("n_sub", "beta")}
    return {**paper, **given}


def _check_detector_params(kind: str, params: dict[str, Any]) -> None:
    """Refuse an SNR-rule kind without its n, k and m, naming the ways to give them through SB3 (the buffer's
    own message names make_buffer's arguments, which SB3 users do not call)."""
    if kind not in ("hrbts", "hcb_ts") or params.get("detector_kind", "snr") != "snr":
        return
    if all(params.get(name) is not None for name in ("n", "k", "m")):
        return
    default = " (the default kind)" if kind == "hrbts" else ""
    got = ", ".join(f"{name}={params.get(name)!r}" for name in ("n", "k", "m"))
    raise ValueError(f"kind={kind!r}{default} needs the detector parameters n, k and m; got {got}. Pass them in "
                     f"replay_buffer_kwargs, e.g. replay_buffer_kwargs=dict(kind={kind!r}, n=600, k=8000, m=1.5) "
                     "(paper Table 2, Pendulum), take the paper's with replay_buffer_kwargs=dict(kind=..., "
                     "paper=('pendulum', 'prolonged')), use detector_kind='logshift' (no n, k, m), or a kind "
                     "without a detector such as 'hrb'")


def _check_curiosity_used(kind: str, args: dict[str, Any]) -> None:
    """Refuse a curiosity argument other than its default for a kind without an ensemble (it would be ignored)."""
    if kind in CURIOSITY_BUFFERS:
        return
    given = [name for name, default in _CURIOSITY_DEFAULTS.items() if args[name] != default]
    if given:
        raise ValueError(f"kind={kind!r} trains no curiosity ensemble, so {', '.join(given)} would have no effect; "
                         f"only {', '.join(map(repr, CURIOSITY_BUFFERS))} train one: choose one of them, or leave "
                         "the curiosity arguments out")


class CuriosityReplayBuffer(ReplayBuffer):
    """Any of the seven buffers (``kind``) behind SB3's ``ReplayBuffer`` face.

    Args:
        buffer_size: total budget N (SB3's ``buffer_size``; not divided by ``n_envs``).
        observation_space, action_space: Box spaces (flattened).
        device: where ``sample`` puts its tensors (SB3 sets it).
        n_envs: parallel envs; their transitions are stored in env order.
        optimize_memory_usage: must be False (the buffers store ``next_obs`` in every row).
        handle_timeout_termination: a time-limit truncation is not terminal (SB3's default, True).
        kind: one of :data:`~curiosity_replay.algos.buffers.BUFFER_NAMES`.
        seed: seeds the buffer (``make_buffer(seed=seed)``) and, through a child SeedSequence, the ensemble.
            Default: the seed of the SB3 model that builds the buffer (``SAC(..., seed=3)`` gives 3; a model
            with ``seed=None`` gives a fresh OS seed), or 0 for a buffer built outside SB3.
        paper: ``(env, setting)``: take every default (detector n, k, m, fifo_frac, MTR, curiosity members,
            weights, feed, FIFO fraction) from the paper's Appendix B table of that pair.
        curiosity: CuriosityEnsemble overrides (:data:`ENSEMBLE_PARAMS`); default members 1, weights
            (0, 1, 0) (inverse model only, Pendulum / Hopper), batch 512, lr 3e-4, [256, 256], device
            ``"cpu"`` (``"auto"``: SB3's ``device``; ``"cuda"``).
        curiosity_feed: ``evicted`` (as the authors ran it) or ``new`` (SPEC §2 b).
        curiosity_fifo_frac: curiosity-FIFO rows as a fraction of N (0.34; SPEC §2 w).
        curiosity_start: train the ensemble once the buffer holds this many rows (default: its batch size,
            as the runner starts updates once the buffer holds a batch).
        curiosity_train_every: train the nets at every this many transitions from ``curiosity_start`` on
            (default 1, the paper's).
        curiosity_updates: Adam steps per training (default: ``curiosity_train_every``, as many as the paper's;
            1: the cheapest).
        curiosity_batch_score: score the ``n_envs`` transitions of one ``add`` in one batch with the models
            of before it (default False: one by one, each after the previous one's update, as a stream).
        **buffer_params: :func:`~curiosity_replay.algos.buffers.make_buffer` parameters (:data:`BUFFER_PARAMS`),
            e.g. ``n=600, k=8000, m=1.5``; they win over ``paper``. An explicit ``mtr_variant`` brings its own
            n_sub and beta (the paper's 3 and 0.5 give way), and an explicit n_sub or beta wins over both.

    Attributes:
        full: True once as many transitions were added as the buffer holds at most (``buffer_size``; MTR: its
            ``max_size``), then until ``reset()``, as SB3's flag (read-only).
        pos: not kept: reading it raises ``AttributeError`` (the buffers have no ring index; use ``size()``).
        unknown_task_ids: ``{task_value: id}`` of the tasks the env reported as unknown (module docstring).

    Raises:
        ValueError: an unknown kind or parameter, non-Box spaces, ``optimize_memory_usage=True``, a
            ``handle_timeout_termination`` that is not a bool, a curiosity argument (``curiosity*``) other than
            its default for a kind outside :data:`CURIOSITY_BUFFERS`, or a buffer parameter the buffer rejects;
            the message names the allowed values.
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Space,
                 device: torch.device | str = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True, *, kind: str = "hrbts", seed: int | None = None,
                 paper: tuple[str, str] | None = None, curiosity: dict[str, Any] | None = None,
                 curiosity_feed: str | None = None, curiosity_fifo_frac: float | None = None,
                 curiosity_start: int | None = None, curiosity_train_every: int = 1,
                 curiosity_updates: int | None = None, curiosity_batch_score: bool = False,
                 **buffer_params: Any) -> None:
        seed = _resolve_seed(seed)
        self._init_args = {
            "buffer_size": buffer_size, "observation_space": observation_space, "action_space": action_space,
            "device": str(device), "n_envs": n_envs, "optimize_memory_usage": optimize_memory_usage,
            "handle_timeout_termination": handle_timeout_termination, "kind": kind, "seed": seed, "paper": paper,
            "curiosity": dict(curiosity or {}), "curiosity_feed": curiosity_feed,
            "curiosity_fifo_frac": curiosity_fifo_frac, "curiosity_start": curiosity_start,
            "curiosity_train_every": curiosity_train_every, "curiosity_updates": curiosity_updates,
            "curiosity_batch_score": curiosity_batch_score, **buffer_params,
        }
        check_choice("kind", kind, BUFFER_NAMES)
        # A bool only: truthiness would take "no" for True and 0.0 or None for SB3's False.
        if check_bool("optimize_memory_usage", optimize_memory_usage, hint="pass optimize_memory_usage=False "
                      "(SB3's default; the curiosity_replay buffers store next_obs in every row)"):
            raise ValueError("optimize_memory_usage=True is not supported: the curiosity_replay buffers store "
                             "next_obs in every row; pass optimize_memory_usage=False (SB3's default)")
        unknown = sorted(set(buffer_params) - set(BUFFER_PARAMS))
        if unknown:
            raise ValueError(f"unknown replay_buffer_kwargs {unknown}; buffer parameters: {', '.join(BUFFER_PARAMS)}; "
                             f"adapter parameters: {', '.join(ADAPTER_PARAMS)}")
        bad = sorted(set(curiosity or {}) - set(ENSEMBLE_PARAMS))
        if bad:
            raise ValueError(f"unknown curiosity parameters {bad}; allowed: {', '.join(ENSEMBLE_PARAMS)}")
        _check_curiosity_used(kind, self._init_args)
        # BaseBuffer only: SB3's ReplayBuffer.__init__ would allocate arrays that are never used.
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.optimize_memory_usage = False
        self.handle_timeout_termination = check_bool("handle_timeout_termination", handle_timeout_termination,
                                                     hint="True: a time-limit truncation is not terminal (SB3's)")
        self.kind, self.seed = kind, int(seed)
        self.obs_dim = _box_dim(observation_space, "observation")
        self.act_dim = _box_dim(action_space, "action")
        buf_defaults, ens_defaults, feed, fifo_frac = ({}, {}, "evicted", CURIOSITY_FIFO_FRAC) if paper is None \
            else _paper_defaults(paper)
        self._buffer_params = _with_paper(buf_defaults, buffer_params)
        _check_detector_params(kind, self._buffer_params)
        self._ensemble_params = {**ens_defaults, **(curiosity or {})}
        self.curiosity_feed = check_choice("curiosity_feed", feed if curiosity_feed is None else curiosity_feed,
                                           CURIOSITY_FEEDS)
        self.curiosity_fifo_frac = check_real("curiosity_fifo_frac",
                                              fifo_frac if curiosity_fifo_frac is None else curiosity_fifo_frac,
                                              0.0, 1.0, low_open=True, hint="paper: 0.34")
        self._curiosity_start = curiosity_start
        TrainCadence(curiosity_train_every, curiosity_updates)  # checked now, not at the first training
        self._cadence_args = (curiosity_train_every, curiosity_updates)
        self.curiosity_batch_score = check_bool("curiosity_batch_score", curiosity_batch_score)
        self._build()

    # ------------------------------------------------------------------------------------ construction
    def _build(self) -> None:
        """A fresh buffer, ensemble and delay line (construction and :meth:`reset`)."""
        self.buffer = make_buffer(self.kind, capacity=self.buffer_size, obs_dim=self.obs_dim, act_dim=self.act_dim,
                                  seed=self.seed, **self._buffer_params)
        self.front_capacity = int(getattr(self.buffer, "front_capacity", 0))
        #: Transitions added at which :attr:`full` turns True: MTR holds at most n_sub·(N // n_sub) rows.
        self._full_at = self.buffer.max_size if isinstance(self.buffer, MultiTimescaleBuffer) else self.buffer_size
        self.ensemble: CuriosityEnsemble | None = None
        if self.buffer.needs_curiosity:
            fifo = max(1, math.floor(self.buffer_size * self.curiosity_fifo_frac))
            ens_seed = np.random.SeedSequence(self.seed).spawn(1)[0]
            params = dict(self._ensemble_params)
            if params.get("device") == "auto":
                params["device"] = str(self.device)
            self.ensemble = CuriosityEnsemble(self.obs_dim, self.act_dim, fifo_capacity=fifo, seed=ens_seed,
                                              **params)
        #: When the ensemble trains (``curiosity_train_every``, ``curiosity_updates``).
        self.cadence = TrainCadence(*self._cadence_args)
        start = self._curiosity_start
        # `is not None`: an ensemble with an empty FIFO is falsy (len 0), which made the default 1, not a batch.
        default_start = self.ensemble.batch_size if self.ensemble is not None else 1
        self.curiosity_start = default_start if start is None else check_int(
            "curiosity_start", start, 0, hint="rows stored before the ensemble trains; default its batch size")
        self.delay: deque[tuple[np.ndarray, np.ndarray, float, np.ndarray]] = deque()
        self.n_seen = 0  # transitions added so far = the global step of the next one
        #: The curiosity of the last transition added, and the losses of the ensemble's last update (for logging).
        self.last_curiosity: float | None = None
        self.last_curiosity_losses: dict[str, torch.Tensor] = {}
        #: Per env: the last ``info["schedule_step"]`` seen (the drifting env's next step), or None.
        self.schedule_steps: list[int | None] = [None] * self.n_envs
        #: The ids given to unknown tasks by task value, and the ids the env reported (which they must avoid).
        self.unknown_task_ids: dict[float, int] = {}
        self._reported_task_ids: set[int] = set()

    def reset(self) -> None:
        """Empty the buffer and start the curiosity models afresh."""
        super().reset()
        self._build()

    # -------------------------------------------------------------------------------------------- add
    def size(self) -> int:
        """Transitions stored: at most ``buffer_size``, or buffer_size + probe_length() while an HRBTS /
        hcb_ts with ``task_similarity`` holds a probe in its spare slots."""
        return len(self.buffer)

    @property
    def full(self) -> bool:
        """True once as many transitions were added (all envs together) as the buffer holds at most
        (``buffer_size``; MTR: its ``max_size``), and from then on until :meth:`reset`, as SB3's flag is set once
        its ring has wrapped. ``size()`` may still fall below that later (a task boundary's cap C_r // T)."""
        return self.n_seen >= self._full_at

    @full.setter
    def full(self, value: bool) -> None:
        # BaseBuffer.__init__ and reset() assign False; the transitions added decide, so that write is moot.
        if value is not False:
            raise AttributeError("CuriosityReplayBuffer.full is read-only: it is True once the transitions added "
                                 f"reach the buffer's capacity; got full = {value!r}")

    @property
    def pos(self) -> int:
        """Not kept: raises ``AttributeError`` (SB3's next ring index has no meaning here; use ``size()``)."""
        raise AttributeError(_NO_RING)

    @pos.setter
    def pos(self, value: int) -> None:
        # BaseBuffer.__init__ and reset() assign 0; any other write would be a ring index the buffer does not have.
        if value != 0 or isinstance(value, bool):
            raise AttributeError(_NO_RING)

    def _task(self, info: dict[str, Any], env: int, value: float | None) -> int:
        """The id env ``env``'s row is stored with (module docstring, point 2); ``value``: its checked
        ``info["task_value"]`` (:func:`_task_value`)."""
        task = info.get("task_id")
        if task is None:
            if self.kind == "oracle":
                raise ValueError("kind='oracle' splits its reservoir at the true task changes, so the env must report "
                                 "info['task_id'] (an int >= 0; the curiosity_replay/... Gymnasium ids do); "
                                 f"got info keys {sorted(info)} from env {env}")
            return 0
        # An int only: int() would merge 1.7 or True into task 1, and a wrong id misplaces the oracle's boundaries.
        # Bounded by the int16 storage, here, before any row of the step is stored.
        tid = check_int(f"info['task_id'] of env {env}", task, -1, TASK_ID_MAX,
                        hint="ids 0, 1, ... name the tasks, -1 an unknown one (set_task's task_id)")
        if tid < 0:
            return self._unknown_task(info, value)
        if tid not in self._reported_task_ids:
            self._claim_reported(tid)
        return tid

    def _claim_reported(self, tid: int) -> None:
        """Record a reported id, refusing one an unknown task already holds (its rows would merge)."""
        owner = next((v for v, i in self.unknown_task_ids.items() if i == tid), None)
        if owner is not None:
            raise ValueError(f"info['task_id'] is {tid}, the id this buffer gave the unknown task task_value={owner} "
                             "(reported with a negative task_id), so the two would be stored as one; "
                             f"{_UNKNOWN_TASK_FIX}")
        self._reported_task_ids.add(tid)

    def _unknown_task(self, info: dict[str, Any], value: float | None) -> int:
        """The id of an unknown task (``task_id`` < 0): one per distinct ``task_value``, first come first served."""
        if value is None:
            raise ValueError(f"info['task_id'] is {info['task_id']} (the env does not know this task) and info has no "
                             f"'task_value' to tell unknown tasks apart, so they would be stored as one; "
                             f"{_UNKNOWN_TASK_FIX}")
        tid = self.unknown_task_ids.get(value)
        if tid is None:
            taken = self._reported_task_ids | set(self.unknown_task_ids.values())
            tid = next(i for i in itertools.count(FIRST_UNKNOWN_TASK_ID) if i not in taken)
            self.unknown_task_ids[value] = tid
        return tid

    def _step_tasks(self, infos: list[dict[str, Any]], values: list[float | None]) -> list[int]:
        """The task id of each env's row, before anything is stored: a bad task id stores no row and leaves
        the ids (:attr:`unknown_task_ids`, the reported ones) as they were before the step."""
        unknown, reported = dict(self.unknown_task_ids), set(self._reported_task_ids)
        try:
            tasks = [self._task(info, i, value) for i, (info, value) in enumerate(zip(infos, values))]
            if self.kind == "oracle":
                check_one_task(tasks)
            return tasks
        except ValueError:
            self.unknown_task_ids, self._reported_task_ids = unknown, reported
            raise

    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray, reward: np.ndarray, done: np.ndarray,
            infos: list[dict[str, Any]]) -> None:
        """Store one vectorised env step: ``n_envs`` transitions, in env order (SB3's argument order).

        Shape:
            obs, next_obs: (n_envs, *obs_shape) or (n_envs, obs_dim); action: (n_envs, *act_shape) or
            (n_envs, action_dim); reward, done: n_envs values, e.g. (n_envs,) (n_envs = 1 also takes a single
            env's unbatched row)

        Raises:
            ValueError: an array of another shape (the message gives the expected one), a NaN or inf (or a value
                beyond float32) in any env's obs, next_obs, action or reward, not one info per env, a ``done``
                that is not a boolean or 0 / 1, an ``info["task_id"]`` that is not an integer in [-1, 32767], an
                ``info["schedule_step"]`` that is not an integer >= 0, an ``info["TimeLimit.truncated"]`` that is
                not a boolean or 0 / 1 (read only with ``handle_timeout_termination``), an ``info["task_value"]``
                that is not a finite real number (None: no value), an unknown task (``task_id`` -1) without a
                ``task_value``, a reported ``task_id`` that an unknown task already holds, or (``oracle``) envs
                on different tasks; no row of the step is stored then, and no task id or schedule step of it is
                kept.
        """
        n = self.n_envs
        if len(infos) != n:
            raise ValueError(f"add() got {len(infos)} infos for n_envs={n}; pass one info dict per env")
        o = env_rows("obs", obs, n, self.obs_shape, self.obs_dim)
        o2 = env_rows("next_obs", next_obs, n, self.obs_shape, self.obs_dim)
        act = env_rows("action", action, n, tuple(self.action_space.shape or ()), self.act_dim)
        rew = per_env("reward", np.asarray(reward, np.float32), n)
        if n > 1:  # one row is checked whole by the buffer before it stores it; n rows are stored one by one
            check_finite({"obs": o, "next_obs": o2, "action": act, "reward": rew})
        terminated = done_flags(done, n)
        if self.handle_timeout_termination:
            terminated = terminated & ~np.array([read_truncated(info, i) for i, info in enumerate(infos)])
        schedule = [read_schedule_step(info, i) for i, info in enumerate(infos)]
        params = [read_task_value(info, i) for i, info in enumerate(infos)]
        tasks = self._step_tasks(infos, params)
        # One batch of n rows through the nets instead of n single rows (curiosity_batch_score).
        scores = self.ensemble.score(o, act, rew, o2) if self.ensemble is not None and self.curiosity_batch_score \
            and n > 1 else None
        if scores is not None and not np.isfinite(scores).all():
            raise ValueError(f"the curiosity ensemble scored env {int(np.flatnonzero(~np.isfinite(scores))[0])}'s "
                             "transition as NaN or inf; no row of the step is stored (the nets have diverged: "
                             "lower curiosity=dict(lr=...) or rescale the observations)")
        for i in range(n):
            self._add_one((o[i], act[i], float(rew[i]), o2[i]), bool(terminated[i]), params[i], tasks[i],
                          None if scores is None else float(scores[i]))
            if schedule[i] is not None:
                self.schedule_steps[i] = schedule[i]

    def _add_one(self, transition: tuple[np.ndarray, np.ndarray, float, np.ndarray], terminated: bool,
                 param: float | None, task: int, cur: float | None = None) -> None:
        """Score (unless ``cur`` is the row's batch score), store, feed and train for one transition."""
        obs, action, reward, next_obs = transition
        if self.ensemble is not None:
            if cur is None:
                cur = float(self.ensemble.score(obs, action, np.float32(reward), next_obs)[0])
            self.last_curiosity = cur
        self.buffer.add(obs, action, reward, next_obs, terminated, task=task, step=self.n_seen,
                        curiosity=cur, param=param)
        self.n_seen += 1
        if self.ensemble is not None:
            push_feed(self.ensemble, transition, feed=self.curiosity_feed, front_capacity=self.front_capacity,
                      delay=self.delay)
            if len(self.buffer) >= self.curiosity_start:
                losses = self.cadence.tick(self.ensemble)
                if losses is not None:
                    self.last_curiosity_losses = losses

    # ----------------------------------------------------------------------------------------- sample
    @overload
    def sample(self, batch_size: int, env: Any = None, *, with_info: Literal[False] = False) -> ReplayBufferSamples:
        ...

    @overload
    def sample(self, batch_size: int, env: Any = None, *,
               with_info: Literal[True]) -> tuple[ReplayBufferSamples, SampleInfo]: ...

    def sample(self, batch_size: int, env: Any = None, *,
               with_info: bool = False) -> ReplayBufferSamples | tuple[ReplayBufferSamples, SampleInfo]:
        """``batch_size`` transitions as SB3 tensors on :attr:`device` (rewards / dones of shape (B, 1)).

        Drawn by the buffer's own policy and RNG. While it holds fewer than ``batch_size`` rows (SB3 starts
        training after ``learning_starts`` steps), rows are drawn uniformly with replacement from all stored
        ones, as SB3's buffer does; the buffers' part-wise split needs at least a batch. ``with_info=True``
        also returns the :class:`~curiosity_replay.algos.buffers.SampleInfo` of the rows (slot, part, task
        id, step, ...), with the same draws.
        """
        n = len(self.buffer)
        if n == 0:
            raise ValueError("sample() on an empty CuriosityReplayBuffer; add transitions first (learning_starts >= 1)")
        if batch_size <= n:
            batch, info = self.buffer.sample(batch_size, with_info=True) if with_info \
                else (self.buffer.sample(batch_size), None)
        else:
            slots = np.concatenate(list(self.buffer.part_slots().values()))
            drawn = slots[self.buffer.rng.integers(0, n, size=batch_size)]
            batch = self.buffer.storage.gather(drawn)
            info = self.buffer.sample_info(drawn) if with_info else None
        samples = self._to_samples(batch, env)
        return (samples, info) if info is not None else samples

    # ------------------------------------------------------------------------------------ composition
    def composition(self, exclude_fifo: bool = False) -> dict[int, float]:
        """``{task id: share}`` of the stored transitions (the buffer's ``composition``)."""
        return self.buffer.composition(exclude_fifo)

    def composition_by_part(self) -> dict[str, dict[int, int]]:
        """Counts per task id inside each part of the buffer (``part_slots``' names)."""
        return self.buffer.composition_by_part()

    @property
    def boundaries(self) -> list[tuple[int, int, int]]:
        """The buffer's placed task boundaries (offer index, step, sub-reservoirs after); [] where it places
        none."""
        return self.buffer.boundaries

    def _to_samples(self, batch: Batch, env: Any) -> ReplayBufferSamples:
        """``batch`` as SB3's samples: observations (B, *obs_shape), actions (B, action_dim) flat as SB3's
        ``ReplayBuffer._get_samples`` gives them (its policies concatenate them with the observations),
        rewards and dones (B, 1)."""
        shape = self.obs_shape
        data: list[np.ndarray] = [
            np.asarray(self._normalize_obs(batch.obs.reshape(-1, *shape), env)),
            batch.action.reshape(-1, self.act_dim),
            np.asarray(self._normalize_obs(batch.next_obs.reshape(-1, *shape), env)),
            batch.terminated.astype(np.float32).reshape(-1, 1),
            self._normalize_reward(batch.reward.reshape(-1, 1), env),
        ]
        return ReplayBufferSamples(*[self.to_torch(x) for x in data])

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> ReplayBufferSamples:
        raise NotImplementedError("CuriosityReplayBuffer draws its batches with its buffer's policy; call sample()")

    # ------------------------------------------------------------------------------------------ state
    def __getstate__(self) -> dict[str, Any]:
        """What SB3's ``save_replay_buffer`` pickles: construction arguments and every state_dict."""
        return {
            "version": _STATE_VERSION, "init": {**self._init_args, "device": str(self.device)},
            "buffer": self.buffer.state_dict(),
            "ensemble": None if self.ensemble is None else self.ensemble.state_dict(),
            "delay": list(self.delay), "n_seen": self.n_seen, "schedule_steps": list(self.schedule_steps),
            "cadence": self.cadence.state_dict(),
            "unknown_task_ids": dict(self.unknown_task_ids), "reported_task_ids": sorted(self._reported_task_ids),
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        if state.get("version") != _STATE_VERSION:
            raise ValueError(f"saved CuriosityReplayBuffer has state version {state.get('version')!r}; this code reads "
                             f"version {_STATE_VERSION}")
        init = dict(state["init"])
        if init["kind"] not in CURIOSITY_BUFFERS:  # saved before such ignored curiosity arguments were refused
            init.update(_CURIOSITY_DEFAULTS)
        self.__init__(init.pop("buffer_size"), init.pop("observation_space"), init.pop("action_space"),  # type: ignore[misc]
                      **init)
        self.buffer.load_state_dict(state["buffer"])
        if self.ensemble is not None:
            self.ensemble.load_state_dict(state["ensemble"])
        self.delay = deque(state["delay"])
        self.n_seen = int(state["n_seen"])
        # Buffers saved before the schedule steps were recorded load with none.
        self.schedule_steps = list(state.get("schedule_steps", [None] * self.n_envs))
        if "cadence" in state:  # buffers saved before the cadence existed trained at every transition
            self.cadence.load_state_dict(state["cadence"])
        # Buffers saved before unknown tasks had ids of their own stored them as task 0, and give none.
        self.unknown_task_ids = {float(v): int(i) for v, i in state.get("unknown_task_ids", {}).items()}
        self._reported_task_ids = {int(i) for i in state.get("reported_task_ids", ())}

    # ----------------------------------------------------------------------------------------- resume
    def resume_schedule(self, env: Any) -> list[int | None]:
        """Move every drifting env of ``env`` to the schedule step the buffer saw last, so a resumed run
        continues the drift where the saved one stopped.

        Call it after ``load_replay_buffer`` and before ``learn(..., reset_num_timesteps=False)``::

            model = SAC.load("sac", env=env)
            model.load_replay_buffer("rb.pkl")
            model.replay_buffer.resume_schedule(model.get_env())

        Args:
            env: the model's VecEnv (``model.get_env()``, ``n_envs`` envs in the buffer's order) or one
                Gymnasium env; each must hold a :class:`~curiosity_replay.tasks.scheduled.ScheduledEnv` (the
                ``curiosity_replay/...`` ids), reached through its wrappers.

        Returns:
            The schedule step set on each env (None where the saved run's env reported none).

        Raises:
            ValueError: the buffer saw no ``info["schedule_step"]`` (its envs do not drift), or ``env`` has
                another number of envs than the buffer.
        """
        steps = list(self.schedule_steps)
        if all(s is None for s in steps):
            raise ValueError("this buffer saw no info['schedule_step'], so there is no schedule to resume; the "
                             "curiosity_replay/... Gymnasium ids report it (or pass start_step= to the env)")
        if isinstance(env, VecEnv):
            if env.num_envs != self.n_envs:
                raise ValueError(f"env has {env.num_envs} envs and the buffer {self.n_envs}; pass the VecEnv the "
                                 "buffer was filled from")
            for i, step in enumerate(steps):
                if step is not None:
                    env.env_method("resume_at", step, indices=[i])
        else:
            if self.n_envs != 1:
                raise ValueError(f"the buffer was filled from {self.n_envs} envs; pass the VecEnv (model.get_env())")
            env.get_wrapper_attr("resume_at")(steps[0])
        return steps

    def __repr__(self) -> str:
        return f"CuriosityReplayBuffer(kind={self.kind!r}, {self.buffer!r}, n_envs={self.n_envs})"


class CuriosityLogCallback(BaseCallback):
    """Records the buffer's state to SB3's logger (so to TensorBoard, CSV or stdout) every ``every`` steps.

    Usage: ``model.learn(n, callback=CuriosityLogCallback(every=1000))`` with a model whose
    ``replay_buffer_class`` is :class:`CuriosityReplayBuffer`. Keys, under ``prefix`` (``buffer/``):

    * ``size``, ``n_seen``: stored transitions and transitions added;
    * ``composition/task<i>``: share of task i (the long-term part only with ``exclude_fifo``);
      ``part/<part>/task<i>``: count of task i in each part (``composition_by_part``);
    * ``boundaries``, ``last_boundary_step``: placed task boundaries, and the step of the newest;
    * ``detector/{mean,std,snr,candidate,quiet_count,n_seen}``: the SNR detector's state (hrbts, hcb_ts), or
      ``detector/{baseline,scale,z,n_seen}`` with ``detector_kind="logshift"`` (NaN until its first block);
    * ``curiosity/{last,mean,std,max}``: the newest curiosity and the stored rows' curiosity, and
      ``curiosity/<head>_loss``: the ensemble's last training loss, mean over members (curiosity buffers).

    Args:
        every: record every this many env steps (``model.num_timesteps``; checked at the end of each
            rollout, every ``train_freq`` steps), and at the end of training.
        exclude_fifo: composition of the long-term part only, as the paper's figures (default True).
        dump: write a logger row at each record (default True), so the rows are every ``every`` steps;
            False leaves the values for SB3's own next dump (every ``log_interval`` episodes).
        prefix: key prefix.

    Raises:
        ValueError: ``every`` not an integer >= 1, ``exclude_fifo`` or ``dump`` not a bool, ``prefix`` not a string.
        TypeError: at the start of training, when the model's buffer is not a :class:`CuriosityReplayBuffer`.
    """

    def __init__(self, every: int = 1000, *, exclude_fifo: bool = True, dump: bool = True, prefix: str = "buffer/",
                 verbose: int = 0) -> None:
        super().__init__(verbose)
        self.every = check_int("every", every, 1, hint="env steps between records, e.g. 1000")
        # Bools only: bool("no") would record the long-term part alone, or dump every record.
        self.exclude_fifo, self.dump = check_flag("exclude_fifo", exclude_fifo), check_flag("dump", dump)
        if not isinstance(prefix, str):
            fail("prefix", "a string such as 'buffer/'", prefix)
        self.prefix = prefix
        self._next = 0
        self.records = 0

    def _on_training_start(self) -> None:
        buf = getattr(self.model, "replay_buffer", None)
        if not isinstance(buf, CuriosityReplayBuffer):
            raise TypeError("CuriosityLogCallback logs a CuriosityReplayBuffer; build the model with "
                            f"replay_buffer_class=CuriosityReplayBuffer (its buffer is {type(buf).__name__})")
        self._next = self.num_timesteps + self.every

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        # SB3 calls on_step before it stores the step's transition; at the rollout's end it is stored.
        if self.num_timesteps >= self._next:
            self.record()
            self._next = self.num_timesteps + self.every

    def _on_training_end(self) -> None:
        self.record()

    def record(self) -> None:
        """Record (and with ``dump``, write) the buffer's state now."""
        buf = getattr(self.model, "replay_buffer", None)
        assert isinstance(buf, CuriosityReplayBuffer)  # checked at the start of training
        values = buffer_log_values(buf, self.exclude_fifo)
        for key, value in values.items():
            self.logger.record(self.prefix + key, value)
        if self.dump:
            self.logger.dump(self.num_timesteps)
        self.records += 1


def _detector_log_values(detector: SNRDetector | LogShiftDetector | None) -> dict[str, float]:
    """The state of the buffer's detector under ``detector/`` (none without one: fifo, hrb, mtr, hcb, oracle)."""
    if detector is None:
        return {}
    # The two rules keep different statistics (SPEC §3.7; the log-shift module's baseline, scale, z).
    names = ("mean", "std", "snr", "quiet_count", "candidate") if isinstance(detector, SNRDetector) \
        else ("baseline", "scale", "z")
    return {f"detector/{name}": float(getattr(detector, name)) for name in (*names, "n_seen")}


def buffer_log_values(buf: CuriosityReplayBuffer, exclude_fifo: bool = True) -> dict[str, float]:
    """What :class:`CuriosityLogCallback` records, as ``{key: value}`` (keys without the prefix)."""
    inner = buf.buffer
    out: dict[str, float] = {"size": float(len(inner)), "n_seen": float(buf.n_seen)}
    for task, share in sorted(inner.composition(exclude_fifo).items()):
        out[f"composition/task{task}"] = share
    for part, counts in inner.composition_by_part().items():
        for task, count in sorted(counts.items()):
            out[f"part/{part}/task{task}"] = float(count)
    bounds = inner.boundaries
    out["boundaries"] = float(len(bounds))
    if bounds:
        out["last_boundary_step"] = float(bounds[-1][1])
    out.update(_detector_log_values(getattr(inner, "detector", None)))
    if buf.ensemble is not None:
        slots = np.concatenate(list(inner.part_slots().values()))
        stored = inner.storage.curiosity[slots]
        stored = stored[np.isfinite(stored)]
        if buf.last_curiosity is not None:
            out["curiosity/last"] = buf.last_curiosity
        if stored.size:
            out["curiosity/mean"], out["curiosity/std"] = float(stored.mean()), float(stored.std())
            out["curiosity/max"] = float(stored.max())
        for name, loss in buf.last_curiosity_losses.items():
            out[f"curiosity/{name}"] = float(loss.mean())
    return out
