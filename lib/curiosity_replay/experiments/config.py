"""Run configuration: the paper's hyper-parameter tables + a profile overlay -> a frozen, validated tree.

``load_config(env, setting, profile="paper", overrides=None)`` resolves, in this order (later wins):

1. ``paper/hyperparams/<table>.toml``, the section of ``env``: Appendix B Table 2 (prolonged), Table 3
   (sine), Table 4 (frequent), or the Meta-World assumptions of SPEC §2 j. Its keys are the paper's row
   labels, each mapped to its RunConfig field by
   :data:`~curiosity_replay.experiments.config_files.TABLE_ROWS` (the one table between the two
   vocabularies); its schedule rows (T, change points, values, test tasks, sine range) are read by
   :mod:`curiosity_replay.tasks.schedules`, the schedule's only source, and the other rows here.
2. ``paper/profiles/<profile>.toml`` (not for ``profile="paper"``): top-level keys, then the ``[<env>]``
   section, then the ``[<env>.<setting>]`` section.
3. ``overrides``: a dict with the same keys, nested (``{"detector": {"k": 100}}``) or dotted
   (``{"detector.k": 100}``).

Overlay and override keys are :class:`RunConfig` field names (``buffer_size``, ``eval_episodes``,
``detector.k``, ``curiosity.feed`` …), the SPEC §2 flag names that paper/DEVIATIONS.md documents as
aliases (``curiosity_feed``, ``n_cur_networks``, ``cur_weights``, ``mtr_variant`` …; exactly
:data:`~curiosity_replay.experiments.config_files.ALIASES`), and two scale keys:

* ``time_scale`` s ∈ (0, 1]: multiplies T, every change point, every phase bound and every snapshot
  time (rounded half-up, :func:`curiosity_replay.tasks.schedules.scale_time`), divides the sine frequency by s,
  and multiplies the detector's k.
* ``buffer_scale`` b ∈ (0, 1]: multiplies the buffer budget N (rounded half-up).

A field that a profile or the overrides set explicitly is final: it is not scaled again.

Why this preserves what the paper measures. The paper's quantities are ratios of times and sizes: the
share of each task's exposure (window lengths / T), what a buffer of N can hold of a stream of T steps
(N / T, C_f / burst length, the MTR timescales), and the detector's rule that a boundary needs more than
k quiet offers, so that bursts shorter than k cannot be closed again (SPEC §3.7). Scaling T, all windows
and k by s keeps every time ratio exactly (up to rounding); scaling N by b = s keeps the size/time
ratios too. The window n and the threshold factor m are not scaled: n sets the noise of the rolling std
and 1/m is a threshold on the curiosity's scale, neither a duration. Nor is the log-shift rule's
``detector.arl``, a false-alarm rate per offer that is the same for every environment and profile. What
scaling gives up is learning time per task, so absolute returns change (SPEC §4.7).

Errors are :class:`~curiosity_replay.experiments.config_fields.ConfigError` (a ``ValueError``): unknown
env / setting / profile, a setting the paper did not run for that env, an unknown or missing key (naming
the file, the key and the allowed keys), a wrong type or an out-of-range value (naming the field, its source
and the allowed values). The keys and the readers of the files are :mod:`~curiosity_replay.experiments.config_files`'s.

The paper directory is found by :func:`curiosity_replay.paths.paper_dir`: ``$CURIOSITY_REPLAY_PAPER_DIR``,
else the source checkout's ``paper/``, else the copy an installed wheel carries.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from curiosity_replay import paths
from curiosity_replay.algos.buffers import MTR_VARIANTS
from curiosity_replay.algos.curiosity import active_heads
from curiosity_replay.algos.sac import UPDATES as SAC_UPDATES
from curiosity_replay.algos.shift_detector import BLOCK as _LOGSHIFT_BLOCK
from curiosity_replay.algos.shift_detector import DEFAULT_ARL
from curiosity_replay.experiments.config_fields import (
    ConfigError,
    _bool,
    _check_exact_keys,
    _choice,
    _dotted,
    _frac_of,
    _int,
    _jsonable,
    _real,
    _scale_count,
    _seq,
    _set,
)
from curiosity_replay.experiments.config_files import (
    _GROUP_KEYS,
    TABLE_ROWS,
    _flatten,
    _load_toml,
    _paper_layer,
    _profile_layers,
    allowed_keys,
)
from curiosity_replay.tasks.schedules import (
    CONTROL_SETTINGS,
    ENVS,
    SCHEDULE_VARIANTS,
    SETTINGS,
    Phase,
    Schedule,
    check_env_setting,
    make_schedule,
    scale_time,
)

__all__ = [
    "CURIOSITY_FEEDS",
    "DETECTOR_KINDS",
    "PAPER_DIR_ENV",
    "PAPER_PROFILE",
    "CuriosityParams",
    "DetectorParams",
    "MTRParams",
    "RunConfig",
    "SACParams",
    "available_profiles",
    "hyperparameter_table",
    "load_config",
    "paper_dir",
]

#: Environment variable that relocates the ``paper/`` directory (hyperparams/ and profiles/).
PAPER_DIR_ENV = paths.PAPER_DIR_ENV

#: The profile without overlay: the paper's settings as printed (plus SPEC §2 decisions).
PAPER_PROFILE = "paper"

#: Feeds of the curiosity-training FIFO (SPEC §2 b).
CURIOSITY_FEEDS: tuple[str, ...] = ("evicted", "new")

_CURIOSITY_HEADS = ("w_fwd", "w_inv", "w_rew")

#: Group fields added after runs were shipped, with their defaults: :meth:`RunConfig.to_dict` leaves a field
#: out while it holds its default, so the config hash and the run id of every earlier run stay what they were.
_OPTIONAL_DEFAULTS: dict[str, dict[str, Any]] = {"sac": {"update": "default"},
                                                 "detector": {"kind": "snr", "arl": DEFAULT_ARL,
                                                              "task_similarity": False}}
#: The task separators HRBTS and hcb_ts can run: the paper's SNR rule and the scale-free log-shift rule.
DETECTOR_KINDS: tuple[str, ...] = ("snr", "logshift")


# --------------------------------------------------------------------------------------------------
# The dataclass tree
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SACParams:
    """SAC hyper-parameters (SPEC §3.10; paper §3.4, Appendix B "Hidden Layer").

    Attributes:
        lr: Adam learning rate of the policy, both critics and log α (3e-4).
        gamma: discount γ (0.99).
        tau: Polyak factor τ of the target critics (0.005).
        hidden: hidden widths of the policy trunk and each critic ([256, 256]).
        update: the form of the SAC update, ``default`` (the numerics of every shipped run) or ``fast``
            (``curiosity_replay.algos.sac.SACConfig.update``: the same update with fewer and faster
            products, rounded differently; it also makes the curiosity ensemble's narrow layers fast).
    """

    lr: float
    gamma: float
    tau: float
    hidden: tuple[int, ...]
    update: str = "default"

    def __post_init__(self) -> None:
        _set(self, "lr", _real(("sac", "lr"), self.lr, 0.0, math.inf, low_open=True, high_open=True))
        _set(self, "gamma", _real(("sac", "gamma"), self.gamma, 0.0, 1.0))
        _set(self, "tau", _real(("sac", "tau"), self.tau, 0.0, 1.0, low_open=True))
        hidden = _seq(("sac", "hidden"), self.hidden)
        if not hidden:
            raise ConfigError("sac.hidden must list at least one layer width", ("sac", "hidden"))
        _set(self, "hidden", tuple(_int(("sac", "hidden"), h, 1) for h in hidden))
        _set(self, "update", _choice(("sac", "update"), self.update, SAC_UPDATES))


@dataclass(frozen=True)
class DetectorParams:
    """Task-boundary detector: the SNR rule (paper Table 2 "n, k, m"; Tables 3/4 print "n, l, m"; SPEC §3.7)
    or the scale-free log-shift rule (:mod:`curiosity_replay.algos.shift_detector`).

    Attributes:
        n: window length (values).
        k: quiet-count threshold: a boundary needs more than k non-candidate offers before a candidate.
        m: SNR factor; for μ > 0 the candidate test is a rolling-std threshold σ > 1/m.
        kind: ``snr`` (the paper's rule, the default; n, k, m) or ``logshift`` (arl; n, k, m unused).
        arl: the log-shift rule's nominal in-control average run length in offers (its one setting);
            it can differ from its default only with ``kind = "logshift"``.
        task_similarity: beyond the paper (the second open problem of paper §5.1), with either kind: a task that
            comes back returns to its old sub-reservoir (:mod:`curiosity_replay.algos.task_similarity`).
    """

    n: int
    k: int
    m: float
    kind: str = "snr"
    arl: float = DEFAULT_ARL
    task_similarity: bool = False

    def __post_init__(self) -> None:
        _set(self, "n", _int(("detector", "n"), self.n, 1))
        _set(self, "k", _int(("detector", "k"), self.k, 0))
        _set(self, "m", _real(("detector", "m"), self.m, 0.0, math.inf, low_open=True, high_open=True))
        _set(self, "kind", _choice(("detector", "kind"), self.kind, DETECTOR_KINDS))
        _set(self, "task_similarity", _bool(("detector", "task_similarity"), self.task_similarity))
        _set(self, "arl", _real(("detector", "arl"), self.arl, 6.0 * _LOGSHIFT_BLOCK, math.inf, low_open=True,
                                high_open=True))
        if self.kind == "snr" and self.arl != DEFAULT_ARL:
            raise ConfigError(f"detector.arl = {self.arl:g} sets the log-shift rule, but detector.kind is 'snr': "
                              "set detector.kind = 'logshift' or drop detector.arl",
                              ("detector", "arl"), ("detector", "kind"))

    @property
    def std_threshold(self) -> float:
        """1/m: the rolling-std level above which a value is a candidate (SPEC §3.7)."""
        return 1.0 / self.m


@dataclass(frozen=True)
class CuriosityParams:
    """Curiosity ensemble and its training FIFO (Appendix B; SPEC §2 b, k, w, ee; §3.5).

    Attributes:
        members: M, the number of curiosity networks ("No of Curiosity Networks").
        weights: (w_fwd, w_inv, w_rew), "Forward, Inverse, Reward Curiosity weights".
        fifo_frac: curiosity-training FIFO size as a fraction of N (0.34; SPEC §2 w).
        feed: ``evicted`` (as run by the authors) or ``new`` (SPEC §2 b).
        train_zero_weight_heads: also train heads whose weight is 0 (the authors' code; SPEC §2 k).
        log_for_all: compute (never use) curiosity for FIFO / HRB / MTR too (SPEC §2 ee).
    """

    members: int
    weights: tuple[float, float, float]
    fifo_frac: float
    feed: str
    train_zero_weight_heads: bool
    log_for_all: bool

    def __post_init__(self) -> None:
        p = ("curiosity",)
        _set(self, "members", _int(p + ("members",), self.members, 1))
        w = _seq(p + ("weights",), self.weights, 3)
        weights = tuple(_real(p + ("weights",), x, 0.0, math.inf, high_open=True) for x in w)
        if not any(weights):
            raise ConfigError("curiosity.weights (w_fwd, w_inv, w_rew) must not all be 0", p + ("weights",))
        _set(self, "weights", weights)
        _set(self, "fifo_frac", _real(p + ("fifo_frac",), self.fifo_frac, 0.0, 1.0, low_open=True))
        _set(self, "feed", _choice(p + ("feed",), self.feed, CURIOSITY_FEEDS))
        _set(self, "train_zero_weight_heads", _bool(p + ("train_zero_weight_heads",), self.train_zero_weight_heads))
        _set(self, "log_for_all", _bool(p + ("log_for_all",), self.log_for_all))

    @property
    def w_fwd(self) -> float:
        """Weight of the forward-model error."""
        return self.weights[0]

    @property
    def w_inv(self) -> float:
        """Weight of the inverse-model error."""
        return self.weights[1]

    @property
    def w_rew(self) -> float:
        """Weight of the reward-model error."""
        return self.weights[2]

    @property
    def active_heads(self) -> tuple[str, ...]:
        """Heads that are trained and evaluated (non-zero weight, or all with train_zero_weight_heads)."""
        return active_heads(self.weights, self.train_zero_weight_heads, names=_CURIOSITY_HEADS)


@dataclass(frozen=True)
class MTRParams:
    """Multi-timescale replay (SPEC §2 o, §3.4).

    Attributes:
        variant: the preset the values came from: ``default`` (3, 0.5) or ``kaplanis`` (20, 0.85).
        n_sub: number of FIFO sub-buffers.
        beta: promotion probability β.
        no_waste: keep unpromoted items in an overflow FIFO.
    """

    variant: str
    n_sub: int
    beta: float
    no_waste: bool

    def __post_init__(self) -> None:
        _set(self, "variant", _choice(("mtr", "variant"), self.variant, MTR_VARIANTS))
        _set(self, "n_sub", _int(("mtr", "n_sub"), self.n_sub, 1))
        _set(self, "beta", _real(("mtr", "beta"), self.beta, 0.0, 1.0, low_open=True, high_open=True))
        _set(self, "no_waste", _bool(("mtr", "no_waste"), self.no_waste))


_GROUP_CLASSES: dict[str, type] = {
    "sac": SACParams, "detector": DetectorParams, "curiosity": CuriosityParams, "mtr": MTRParams,
}


@dataclass(frozen=True)
class RunConfig:
    """The resolved configuration of one (env, setting, profile); buffer and seed are chosen per run.

    Built by :func:`load_config`; every field is validated on construction (also by :meth:`from_dict`).

    Attributes:
        env, setting, profile: what was loaded.
        total_steps: T, env steps including warm-up ("Total no steps").
        episode_steps: episode time limit ("Max steps per episode").
        buffer_size: N, the total buffer budget ("Total Buffer size").
        fifo_frac: FIFO front fraction of N and of each batch ("FIFO fraction", 0.05).
        batch_size: B ("Batch size", 512).
        sac: :class:`SACParams`.
        action_limit: scale of the policy's tanh output (SPEC §2 f).
        timeout_terminal: truncation counts as terminal (SPEC §2 g).
        warmup_steps: env steps with uniform random actions (SPEC §2 r).
        eval_interval, eval_episodes: evaluation every ``eval_interval`` env steps (and at 0), with
            ``eval_episodes`` episodes per test task (SPEC §2 q).
        detector: :class:`DetectorParams` ("n, k, m").
        curiosity: :class:`CuriosityParams`.
        mtr: :class:`MTRParams`.
        max_subreservoirs: cap on HRBTS sub-reservoirs, ``None`` = unbounded (SPEC §2 y).
        schedule_variant: ``table4`` or (frequent) ``as_run`` (SPEC §2 m).
        sine_freq: sine frequency per paper-time step (sine setting; ``None`` otherwise; SPEC §2 l).
        time_scale, buffer_scale: the scales applied (1.0 = the paper's sizes).
        test_values: the three evaluation tasks.
        change_points, values: the schedule's segments (empty for the sine setting).
        phases: the results-table phases (start, end, task).
        snapshot_times: composition-snapshot times (SPEC §2 cc).
    """

    env: str
    setting: str
    profile: str
    total_steps: int
    episode_steps: int
    buffer_size: int
    fifo_frac: float
    batch_size: int
    sac: SACParams
    action_limit: float
    timeout_terminal: bool
    warmup_steps: int
    eval_interval: int
    eval_episodes: int
    detector: DetectorParams
    curiosity: CuriosityParams
    mtr: MTRParams
    max_subreservoirs: int | None
    schedule_variant: str
    sine_freq: float | None
    time_scale: float
    buffer_scale: float
    test_values: tuple[float, ...]
    change_points: tuple[int, ...]
    values: tuple[float, ...]
    phases: tuple[Phase, ...]
    snapshot_times: tuple[int, ...]

    def __post_init__(self) -> None:
        try:
            check_env_setting(self.env, self.setting)
        except ValueError as e:
            raise ConfigError(str(e), ("env",), ("setting",)) from None
        if not isinstance(self.profile, str) or not self.profile:
            raise ConfigError(f"profile must be a non-empty string; got {self.profile!r}", ("profile",))
        for name, cls in _GROUP_CLASSES.items():
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"{name} must be a {cls.__name__}; got {getattr(self, name)!r}", (name,))
        _set(self, "total_steps", _int(("total_steps",), self.total_steps, 1))
        _set(self, "episode_steps", _int(("episode_steps",), self.episode_steps, 1))
        _set(self, "buffer_size", _int(("buffer_size",), self.buffer_size, 1))
        _set(self, "fifo_frac", _real(("fifo_frac",), self.fifo_frac, 0.0, 1.0, low_open=True, high_open=True))
        _set(self, "batch_size", _int(("batch_size",), self.batch_size, 1))
        _set(self, "action_limit", _real(("action_limit",), self.action_limit, 0.0, math.inf, low_open=True,
                                         high_open=True))
        _set(self, "timeout_terminal", _bool(("timeout_terminal",), self.timeout_terminal))
        _set(self, "warmup_steps", _int(("warmup_steps",), self.warmup_steps, 0))
        _set(self, "eval_interval", _int(("eval_interval",), self.eval_interval, 1))
        _set(self, "eval_episodes", _int(("eval_episodes",), self.eval_episodes, 1))
        if self.max_subreservoirs is not None:
            _set(self, "max_subreservoirs", _int(("max_subreservoirs",), self.max_subreservoirs, 1))
        _set(self, "schedule_variant", _choice(("schedule_variant",), self.schedule_variant, SCHEDULE_VARIANTS))
        if self.sine_freq is not None:
            _set(self, "sine_freq", _real(("sine_freq",), self.sine_freq, 0.0, math.inf, low_open=True,
                                          high_open=True))
        _set(self, "time_scale", _real(("time_scale",), self.time_scale, 0.0, 1.0, low_open=True))
        _set(self, "buffer_scale", _real(("buffer_scale",), self.buffer_scale, 0.0, 1.0, low_open=True))
        if self.setting == "sine" and self.sine_freq is None:
            raise ConfigError("sine_freq must be set for the sine setting (paper: 1e-4)", ("sine_freq",))
        try:
            schedule = make_schedule(self.env, self.setting, schedule_variant=self.schedule_variant,
                                     sine_freq=self.sine_freq, time_scale=self.time_scale)
        except ValueError as e:
            raise ConfigError(str(e), ("schedule_variant",), ("sine_freq",), ("time_scale",)) from None
        _set(self, "_schedule", schedule)
        self._check_derived(schedule)
        self._check_sizes()

    def _check_derived(self, schedule: Schedule) -> None:
        _set(self, "test_values", tuple(_seq(("test_values",), self.test_values)))
        _set(self, "change_points", tuple(_seq(("change_points",), self.change_points)))
        _set(self, "values", tuple(_seq(("values",), self.values)))
        _set(self, "phases", tuple(Phase(*_seq(("phases",), p, 3)) for p in _seq(("phases",), self.phases)))
        _set(self, "snapshot_times", tuple(_seq(("snapshot_times",), self.snapshot_times)))
        expected = {
            "total_steps": schedule.total_steps, "test_values": schedule.test_values,
            "change_points": schedule.change_points, "values": schedule.values, "phases": schedule.phases,
            "snapshot_times": schedule.snapshot_times,
        }
        for name, want in expected.items():
            if getattr(self, name) != want:
                raise ConfigError(
                    f"{name}={getattr(self, name)!r} disagrees with the {self.env} {self.setting} schedule "
                    f"({want!r}); it is derived from schedule_variant / sine_freq / time_scale, not set directly",
                    (name,),
                )

    def _check_sizes(self) -> None:
        n, b = self.buffer_size, self.batch_size
        if self.front_size < 1 or self.long_term_size < 1:
            raise ConfigError(
                f"buffer_size={n} with fifo_frac={self.fifo_frac} gives a FIFO front of {self.front_size} and a "
                f"long-term part of {self.long_term_size} rows; both need >= 1 (raise buffer_size to at least "
                f"{math.ceil(1 / self.fifo_frac)})",
                ("buffer_size",), ("fifo_frac",),
            )
        if self.curiosity_fifo_size < 1:
            raise ConfigError(
                f"buffer_size={n} with curiosity.fifo_frac={self.curiosity.fifo_frac} gives an empty curiosity "
                "FIFO; raise buffer_size or curiosity.fifo_frac",
                ("buffer_size",), ("curiosity", "fifo_frac"),
            )
        if b > n:
            raise ConfigError(f"batch_size={b} exceeds buffer_size={n}: a batch must fit the buffer",
                              ("batch_size",), ("buffer_size",))
        if b > self.mtr_max_size:
            raise ConfigError(
                f"batch_size={b} exceeds MTR's capacity mtr.n_sub * (buffer_size // mtr.n_sub) = {self.mtr_max_size}; "
                "lower batch_size or mtr.n_sub, or raise buffer_size",
                ("batch_size",), ("buffer_size",), ("mtr", "n_sub"),
            )
        if self.warmup_steps > self.total_steps:
            raise ConfigError(f"warmup_steps={self.warmup_steps} exceeds total_steps={self.total_steps}",
                              ("warmup_steps",), ("time_scale",))
        if self.total_steps % self.eval_interval:
            t, e = self.total_steps, self.eval_interval
            below = next(d for d in range(min(e, t), 0, -1) if t % d == 0)
            above = next((d for d in range(e, t + 1) if t % d == 0), t)
            divisors = " or ".join(str(d) for d in sorted({below, above}))
            raise ConfigError(
                f"eval_interval={e} does not divide total_steps={t}; the last evaluation must fall on T "
                f"(SPEC §2 q): pick a divisor of total_steps, e.g. {divisors} (eval_interval is not "
                "scaled by time_scale)",
                ("eval_interval",), ("time_scale",),
            )
        if self.env == "metaworld":
            off = [c for c in self.change_points if c % self.episode_steps]
            if off:
                raise ConfigError(
                    f"Meta-World switches task at episode boundaries (SPEC §2 h, §4.3): change points {off} are "
                    f"not multiples of episode_steps={self.episode_steps}; adjust time_scale or episode_steps",
                    ("time_scale",), ("episode_steps",),
                )

    # -- derived quantities ----------------------------------------------------------------------

    @property
    def schedule(self) -> Schedule:
        """The task schedule (``value``, ``task_id``, ``change_points``, ``values``, ``test_values`` …)."""
        sched: Schedule = self.__dict__["_schedule"]
        return sched

    @property
    def front_size(self) -> int:
        """C_f = floor(fifo_frac · N), the FIFO front of the hybrids (SPEC §2, §3.0)."""
        return _frac_of(self.buffer_size, self.fifo_frac)

    @property
    def long_term_size(self) -> int:
        """C_r = N − C_f, the long-term part of the hybrids."""
        return self.buffer_size - self.front_size

    @property
    def curiosity_fifo_size(self) -> int:
        """Capacity of the curiosity-training FIFO, floor(curiosity.fifo_frac · N) (SPEC §2 w)."""
        return _frac_of(self.buffer_size, self.curiosity.fifo_frac)

    @property
    def batch_front_size(self) -> int:
        """b_f = floor(fifo_frac · B), the FIFO share of a hybrid batch (SPEC §3.3)."""
        return _frac_of(self.batch_size, self.fifo_frac)

    @property
    def mtr_max_size(self) -> int:
        """MTR's total capacity, n_sub · (N // n_sub) (SPEC §3.4)."""
        return self.mtr.n_sub * (self.buffer_size // self.mtr.n_sub)

    @property
    def eval_times(self) -> tuple[int, ...]:
        """Evaluation times 0, eval_interval, …, T (SPEC §2 q, §3.11)."""
        return tuple(range(0, self.total_steps + 1, self.eval_interval))

    @property
    def param_name(self) -> str:
        """The changed environment variable: ``length``, ``power`` or ``task``."""
        return self.schedule.param_name

    @property
    def task_names(self) -> tuple[str, ...]:
        """Names of the three test tasks."""
        return self.schedule.task_names

    def sac_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``curiosity_replay.algos.sac.SACConfig``."""
        return {
            "hidden": self.sac.hidden, "lr": self.sac.lr, "gamma": self.sac.gamma, "tau": self.sac.tau,
            "batch_size": self.batch_size, "action_limit": self.action_limit,
            "timeout_terminal": self.timeout_terminal, "update": self.sac.update,
        }

    def buffer_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``curiosity_replay.algos.buffers.make_buffer`` (besides name, dims and seed)."""
        return {
            "capacity": self.buffer_size, "fifo_frac": self.fifo_frac, "n_sub": self.mtr.n_sub,
            "beta": self.mtr.beta, "no_waste": self.mtr.no_waste, "n": self.detector.n, "k": self.detector.k,
            "m": self.detector.m, "max_subreservoirs": self.max_subreservoirs,
            "detector_kind": self.detector.kind, "arl": self.detector.arl,
            "task_similarity": self.detector.task_similarity,
        }

    # -- serialisation ---------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """Every field as JSON-ready data (nested dicts, lists; phases as [start, end, task]); the fields of
        :data:`_OPTIONAL_DEFAULTS` only where they differ from their defaults."""
        out: dict[str, Any] = _jsonable(dataclasses.asdict(self))
        for group, defaults in _OPTIONAL_DEFAULTS.items():
            for name, default in defaults.items():
                if out[group][name] == default:
                    del out[group][name]
        return out

    def config_hash(self) -> str:
        """First 16 hex digits of sha256 of the canonical JSON of :meth:`to_dict` (sorted keys, no spaces).

        Stable across processes and platforms (floats are written by their shortest repr); any change of
        any field changes it.
        """
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                          allow_nan=False)
        return hashlib.sha256(blob.encode("ascii")).hexdigest()[:16]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunConfig:
        """Rebuild (and re-validate) a config from :meth:`to_dict` output.

        Raises:
            ConfigError: unknown or missing keys, or any invalid value.
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"RunConfig.from_dict needs a mapping; got {type(data).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        _check_exact_keys(data, names, "RunConfig.from_dict")
        kwargs = dict(data)
        for group, gcls in _GROUP_CLASSES.items():
            sub = kwargs[group]
            if not isinstance(sub, Mapping):
                raise ConfigError(f"RunConfig.from_dict: {group} must be a mapping; got {sub!r}", (group,))
            _check_exact_keys(sub, _GROUP_KEYS[group], f"RunConfig.from_dict [{group}]",
                              optional=tuple(_OPTIONAL_DEFAULTS.get(group, ())))
            kwargs[group] = gcls(**sub)
        return cls(**kwargs)


# --------------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------------


def paper_dir() -> Path:
    """The ``paper/`` directory, as :func:`curiosity_replay.paths.paper_dir` finds it.

    Raises:
        ConfigError: the directory does not exist.
    """
    try:
        return paths.paper_dir()
    except FileNotFoundError as e:
        raise ConfigError(str(e)) from None


def available_profiles() -> tuple[str, ...]:
    """``paper`` and the stem of every ``paper/profiles/*.toml``."""
    pdir = paper_dir() / "profiles"
    stems = sorted(p.stem for p in pdir.glob("*.toml")) if pdir.is_dir() else []
    return (PAPER_PROFILE, *[s for s in stems if s != PAPER_PROFILE])


# --------------------------------------------------------------------------------------------------
# load_config
# --------------------------------------------------------------------------------------------------


def load_config(env: str, setting: str, profile: str = PAPER_PROFILE,
                overrides: Mapping[str, Any] | None = None) -> RunConfig:
    """Resolve the configuration of one (env, setting) under a profile and optional overrides.

    Args:
        env: ``pendulum``, ``hopper``, ``walker2d`` or ``metaworld``.
        setting: ``prolonged``, ``frequent`` or ``sine`` (what the paper ran for ``env``).
        profile: ``paper`` (no overlay) or the stem of a file in ``paper/profiles/`` (``quick``, ``smoke``).
        overrides: field keys -> values, applied last (see the module docstring for the keys).

    Returns:
        The frozen, validated :class:`RunConfig`.

    A control setting of :data:`curiosity_replay.tasks.schedules.CONTROL_SETTINGS` (``prolonged_stationary``,
    ``prolonged_shifted``, the detector controls of claim (g)) loads its base setting with its
    ``schedule_variant``: the config says setting ``prolonged`` and the variant, so the paper's settings keep
    their configs and run ids.

    Raises:
        ConfigError: (a ``ValueError``) with what is wrong and the allowed values.
    """
    if isinstance(setting, str) and setting in CONTROL_SETTINGS:
        setting, overrides = _control_overrides(setting, overrides)
    try:
        check_env_setting(env, setting)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if not isinstance(profile, str):
        raise ConfigError(f"profile must be a string, one of {', '.join(available_profiles())}; got {profile!r}")
    layers: list[tuple[dict[tuple[str, ...], Any], str]] = []
    if profile != PAPER_PROFILE:
        ppath = paper_dir() / "profiles" / f"{profile}.toml"
        if "/" in profile or "\\" in profile or not ppath.is_file():
            raise ConfigError(f"unknown profile {profile!r}; allowed: {', '.join(available_profiles())}")
        layers += _profile_layers(ppath, env, setting)
    if overrides is not None:
        if not isinstance(overrides, Mapping):
            raise ConfigError(f"overrides must be a dict of config keys; got {type(overrides).__name__}")
        if any(isinstance(k, str) and (k in ENVS or k in SETTINGS) for k in overrides):
            raise ConfigError("overrides apply to the (env, setting) being loaded; env / setting sections belong "
                              f"in a profile file; allowed keys: {', '.join(allowed_keys())}")
        layers.append((_flatten(overrides, "overrides", None, dotted=True), "overrides"))

    base, base_source = _paper_layer(paper_dir() / "hyperparams", env, setting)
    source: dict[tuple[str, ...], str] = dict.fromkeys(base, base_source)
    explicit: dict[tuple[str, ...], Any] = {}
    for flat, src in layers:
        for path, value in flat.items():
            explicit[path] = value
            source[path] = src
    values = {**base, **explicit}

    try:
        return _build(env, setting, profile, base, explicit, values)
    except ConfigError as e:
        # Name where the offending values came from: the overlays' values first, else the table's.
        involved = [p for p in e.paths if p in explicit] or [p for p in e.paths if p in source]
        origins = [f"{_dotted(p)} from {source[p]}" for p in involved]
        if not origins:
            raise
        raise ConfigError(f"{e} [{'; '.join(origins)}]", *e.paths) from None


def _control_overrides(setting: str, overrides: Mapping[str, Any] | None) -> tuple[str, dict[str, Any]]:
    """(base setting, overrides with the control's schedule_variant) of a control setting name."""
    base, variant = CONTROL_SETTINGS[setting]
    extra = dict(overrides or {})
    if extra.get("schedule_variant", variant) != variant:
        raise ConfigError(f"setting {setting!r} is the {base} setting with schedule_variant={variant!r}; "
                          f"overrides ask for schedule_variant={extra['schedule_variant']!r}: drop one of them")
    extra["schedule_variant"] = variant
    return base, extra


def _build(env: str, setting: str, profile: str, base: Mapping[tuple[str, ...], Any],
           explicit: Mapping[tuple[str, ...], Any], values: dict[tuple[str, ...], Any]) -> RunConfig:
    time_scale = values.pop(("time_scale",), 1.0)
    buffer_scale = values.pop(("buffer_scale",), 1.0)
    time_scale = _real(("time_scale",), time_scale, 0.0, 1.0, low_open=True)
    buffer_scale = _real(("buffer_scale",), buffer_scale, 0.0, 1.0, low_open=True)
    if ("buffer_size",) not in explicit:
        values[("buffer_size",)] = _scale_count(_int(("buffer_size",), base[("buffer_size",)], 1), buffer_scale)
    if ("detector", "k") not in explicit:
        values[("detector", "k")] = scale_time(_int(("detector", "k"), base[("detector", "k")], 0), time_scale)
    variant = values[("mtr", "variant")]
    if ("mtr", "variant") in explicit and variant in MTR_VARIANTS:
        for key, preset in MTR_VARIANTS[variant].items():
            if ("mtr", key) not in explicit:
                values[("mtr", key)] = preset

    groups: dict[str, Any] = {}
    for group, keys in _GROUP_KEYS.items():
        kwargs = {k: values[(group, k)] for k in keys if (group, k) in values}  # the rest: the defaults
        groups[group] = _GROUP_CLASSES[group](**kwargs)

    try:
        schedule = make_schedule(env, setting, schedule_variant=values[("schedule_variant",)],
                                 sine_freq=values.get(("sine_freq",)), time_scale=time_scale)
    except ValueError as e:
        raise ConfigError(str(e), ("schedule_variant",), ("sine_freq",), ("time_scale",)) from None
    return RunConfig(
        env=env,
        setting=setting,
        profile=profile,
        total_steps=schedule.total_steps,
        episode_steps=values[("episode_steps",)],
        buffer_size=values[("buffer_size",)],
        fifo_frac=values[("fifo_frac",)],
        batch_size=values[("batch_size",)],
        sac=groups["sac"],
        action_limit=values[("action_limit",)],
        timeout_terminal=values[("timeout_terminal",)],
        warmup_steps=values[("warmup_steps",)],
        eval_interval=values[("eval_interval",)],
        eval_episodes=values[("eval_episodes",)],
        detector=groups["detector"],
        curiosity=groups["curiosity"],
        mtr=groups["mtr"],
        max_subreservoirs=values.get(("max_subreservoirs",)),
        schedule_variant=values[("schedule_variant",)],
        sine_freq=values.get(("sine_freq",)),
        time_scale=time_scale,
        buffer_scale=buffer_scale,
        test_values=schedule.test_values,
        change_points=schedule.change_points,
        values=schedule.values,
        phases=schedule.phases,
        snapshot_times=schedule.snapshot_times,
    )


def hyperparameter_table(file_name: str) -> Any:
    """The rows of one Appendix B hyper-parameter file, as printed (Tables 2-4), for rendering.

    Reads ``paper/hyperparams/<file_name>`` and returns one row per (key, section) with columns
    ``row`` (the paper's row label in snake_case), ``section`` (``pendulum``, ``hopper``, ...,
    ``pendulum.as_run``), ``value`` (as a string) and ``printed`` (the row's :attr:`TableRow.printed`: False
    for the rows the paper does not print, which come from SPEC rows instead). Row order is the file's.

    Raises:
        ValueError: ``file_name`` is not one of the hyper-parameter files, or the file has a row label that
            :data:`TABLE_ROWS` does not know.
    """
    import pandas as pd  # here, not at the top: configs load without pandas

    files = sorted(p.name for p in (paper_dir() / "hyperparams").glob("*.toml"))
    if file_name not in files:
        raise ValueError(f"unknown hyper-parameter file {file_name!r}; allowed: {', '.join(files)}")
    path = paper_dir() / "hyperparams" / file_name
    rows = []

    def walk(mapping: Mapping[str, Any], prefix: str) -> None:
        for key, value in mapping.items():
            if prefix and key not in TABLE_ROWS:
                raise ConfigError(f"{path}: unknown key {key!r} in [{prefix}]; allowed keys: {', '.join(TABLE_ROWS)}")
            if isinstance(value, dict):
                walk(value, f"{prefix}.{key}" if prefix else key)
            else:
                rows.append({"row": key, "section": prefix, "value": _render_value(value),
                             "printed": TABLE_ROWS[key].printed})

    walk(_load_toml(path), "")
    return pd.DataFrame(rows, columns=["row", "section", "value", "printed"])


def _render_value(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_render_value(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    return f"{value:g}" if isinstance(value, float) else str(value)
