"""The drifting tasks as Gymnasium envs: a paper schedule (or an explicit one) driving a non-stationary env.

:class:`ScheduledEnv` wraps one :class:`~curiosity_replay.tasks.envs.NonStationaryEnv` of
:func:`~curiosity_replay.tasks.envs.make_env` and sets the task of its schedule before every env step, so
one Gymnasium id (:data:`~curiosity_replay.tasks.envs.SCHEDULED_IDS`, registered by
:func:`~curiosity_replay.tasks.envs.register_envs`) is a whole task stream of the paper (paper §3.2, §4.1).
:class:`ExplicitSchedule` is a piecewise-constant stream from explicit change points, for tests and custom
streams. The families and their registration stay in ``envs``; this module holds what turns a family into
a stream.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec

from curiosity_replay.tasks.envs import (
    SCHEDULED_IDS,
    TEST_VALUE_RTOL,
    NonStationaryMetaWorld,
    check_env_name,
    check_reset_seed,
    check_task_value,
    make_env,
    metaworld_task_seed,
)
from curiosity_replay.tasks.schedules import TEST_VALUES, TOTAL_STEPS, make_schedule, nearest_task
from curiosity_replay.validation import check_choice, check_int, check_sequence

__all__ = ["NEAREST_TEST_VALUE", "ExplicitSchedule", "ScheduledEnv", "explicit_task_ids", "make_registered"]

#: ``task_ids`` rule of :class:`ExplicitSchedule`: the nearest of the env's test values (SPEC §2 dd).
NEAREST_TEST_VALUE = "nearest"


def _is_test_value(value: float, test_values: tuple[Any, ...]) -> bool:
    return any(math.isclose(value, float(v), rel_tol=TEST_VALUE_RTOL, abs_tol=0.0) for v in test_values)


def explicit_task_ids(env: str, values: tuple[Any, ...], task_ids: Any = None) -> tuple[int, ...]:
    """The hidden task id of every segment of an explicit schedule (validated ``values``, one per segment).

    Args:
        env: one of :data:`ENV_NAMES`.
        values: the segments' task values, already checked by :func:`check_task_value`.
        task_ids: ``None`` (default): every distinct value has an id of its own: its index among the env's
            test values (:data:`TEST_VALUES`) when every value is one of them, so a stream of the paper's
            tasks reports the paper's ids, else its index among the schedule's distinct values in order of
            first appearance (``values=(1.0, 1.1, 1.0, 1.2)`` gives 0, 1, 0, 2). A list of one int >= 0 per
            segment, or a mapping {value: id} that covers every value, names them explicitly.
            ``"nearest"``: the nearest test value (SPEC §2 dd), so always 0, 1 or 2.

    Raises:
        ValueError: a ``task_ids`` of the wrong length, a negative or non-int id, or a mapping that misses
            a value; the message says what to pass.
    """
    tests = TEST_VALUES[env]
    floats = [float(v) for v in values]
    if task_ids is None:
        if all(_is_test_value(v, tests) for v in floats):
            return tuple(next(i for i, t in enumerate(tests) if _is_test_value(v, (t,))) for v in floats)
        distinct: list[float] = []
        for v in floats:
            if v not in distinct:
                distinct.append(v)
        return tuple(distinct.index(v) for v in floats)
    if isinstance(task_ids, str):
        check_choice("task_ids", task_ids, (NEAREST_TEST_VALUE,),
                     hint="or a list of one id per change point, or a mapping {value: id}")
        return tuple(int(t) for t in nearest_task(np.asarray(floats, np.float64), tests))
    hint = "task ids are ints >= 0, e.g. task_ids=(0, 1, 0) or task_ids={1.0: 0, 1.1: 1}"
    if isinstance(task_ids, Mapping):
        by_value = {float(check_task_value(env, k)): v for k, v in task_ids.items()}
        missing = sorted({v for v in floats if v not in by_value})
        if missing:
            raise ValueError(f"task_ids maps {sorted(by_value)} but the schedule's values also hold {missing}; "
                             "give every value an id")
        ids = [by_value[v] for v in floats]
    else:
        ids = list(check_sequence("task_ids", task_ids, len(values), hint=f"one per change point; {hint}"))
    return tuple(check_int(f"task_ids[{i}]", t, 0, hint=hint) for i, t in enumerate(ids))


def _change_points(change_points: Any) -> tuple[int, ...]:
    """``change_points`` as a tuple of ints >= 0 (order is checked by the caller); numpy ints pass.

    Refused, not truncated: ``int(400.9)`` would move a change point without a word.
    """
    hint = "env steps, e.g. change_points=(0, 3000)"
    points = check_sequence("change_points", change_points, hint=hint)
    return tuple(check_int(f"change_points[{i}]", c, 0, hint=hint) for i, c in enumerate(points))


class ExplicitSchedule:
    """A piecewise-constant schedule from explicit change points (for tests and custom streams).

    Args:
        env: one of :data:`ENV_NAMES`.
        change_points: increasing env steps, the first 0; value i is in force on [c_i, c_{i+1}).
        values: one task value per change point, each checked here (:func:`check_task_value`), so a bad
            value fails when the env is built and not when its change point arrives.
        total_steps: length T of the stream (default: the paper's T of ``env``).
        task_ids: the hidden task id of every segment (:func:`explicit_task_ids`): by default every
            distinct value has an id of its own, the paper's ids where every value is a test value.

    Raises:
        ValueError: change points that are not ints (a float such as 400.9 is refused, not truncated) or not
            strictly increasing from 0, a value count that differs from theirs, a value the env refuses, a
            ``total_steps`` that is not an int or is <= the last change point, or bad ``task_ids``.
    """

    def __init__(self, env: str, change_points: Any, values: Any, total_steps: int | None = None,
                 task_ids: Any = None) -> None:
        self.env = check_env_name(env)
        cps = _change_points(change_points)
        vals = tuple(values)
        if not cps or cps[0] != 0 or any(b <= a for a, b in zip(cps, cps[1:])) or len(vals) != len(cps):
            raise ValueError(
                f"change_points must be strictly increasing env steps starting at 0, with one value each; got "
                f"change_points={change_points!r}, values={values!r} (e.g. change_points=(0, 3000), values=(1.0, 1.8))"
            )
        canonical = []  # as the env takes them (float; Meta-World int), so value() answers what the env runs
        for i, v in enumerate(vals):
            try:
                canonical.append(check_task_value(env, v))
            except ValueError as err:
                raise ValueError(f"values[{i}] (in force from env step {cps[i]}): {err}; pass one valid task value "
                                 "per change point") from None
        vals = tuple(canonical)
        self.total_steps = int(TOTAL_STEPS[env]) if total_steps is None else check_int(
            "total_steps", total_steps, 1, hint="the stream's length T in env steps")
        if self.total_steps <= cps[-1]:
            raise ValueError(f"total_steps={self.total_steps} must exceed the last change point {cps[-1]}")
        self.change_points, self.values = cps, vals
        self.test_values = TEST_VALUES[env]
        self._tasks = explicit_task_ids(env, vals, task_ids)

    @property
    def segment_tasks(self) -> tuple[int, ...]:
        """Task id of every segment, aligned with :attr:`change_points`."""
        return self._tasks

    def _segment(self, step: Any) -> int:
        # Checked as the paper schedules check it: a negative step would otherwise index the last segment, and
        # one at or past T (or a float) would be answered as if it were in range.
        s = check_int("step", step, 0, self.total_steps - 1,
                      hint=f"an env step of the explicit schedule, 0 <= step < total_steps = {self.total_steps}")
        return bisect.bisect_right(self.change_points, s) - 1

    def value(self, step: int) -> Any:
        """The task value in force at env step ``step``.

        Raises:
            ValueError: step is not an int in [0, total_steps).
        """
        return self.values[self._segment(step)]

    def task_id(self, step: int) -> int:
        """The hidden task id at env step ``step``.

        Raises:
            ValueError: step is not an int in [0, total_steps).
        """
        return self._tasks[self._segment(step)]


class ScheduledEnv(gym.Wrapper):
    """A drifting task as one Gymnasium env: the (env, setting) schedule advances with the env steps taken.

    The wrapper counts every ``step()`` over all episodes (a ``reset()`` without a seed does not rewind the
    stream; a seeded one starts it again at its start step, 0 unless ``start_step`` or :meth:`resume_at`
    moved it, so that a seeded env is deterministic) and,
    before env step t, sets the task value of the schedule at t (SPEC §3.0; the runner's
    ``Experiment._apply_schedule`` does the same). Past the schedule's T the last task stays. ``info``
    of every ``reset`` and ``step`` carries the hidden ``task_id`` and ``task_value`` (SPEC §2 t) and the
    ``schedule_step`` t. Meta-World switches task at the next reset (SPEC §2 h), as in the runner.
    Episodes have the family's fixed length (:data:`~curiosity_replay.tasks.envs.EPISODE_STEPS`), which
    ``gymnasium.make(..., max_episode_steps=N)`` can shorten but not lengthen (see
    :func:`~curiosity_replay.tasks.envs.register_envs`).

    Args:
        env: ``pendulum``, ``hopper``, ``walker2d`` or ``metaworld``.
        setting: ``prolonged``, ``frequent`` or ``sine`` (Walker2d and Meta-World: prolonged only).
        profile: take the schedule from this profile's configuration (``quick``, ``smoke``, ``paper``;
            ``config.load_config``). Default ``None``: the paper's schedule (Appendix B, time scale 1).
        time_scale: scale every time of the paper's schedule by this factor in (0, 1] (schedules.py).
        change_points, values: an explicit piecewise schedule instead (:class:`ExplicitSchedule`), e.g.
            an early change for a test; ``total_steps`` optionally sets its T. Every value is checked here.
        task_ids: with ``change_points``: the hidden task id of every segment, a list of one id per change
            point or a mapping {value: id}; default: every distinct value an id of its own (the paper's ids
            where every value is one of the paper's test values; :func:`explicit_task_ids`).
        start_step: the schedule step the stream starts at (and a seeded ``reset`` starts it again at), to
            continue a run where it stopped; default 0. :meth:`resume_at` moves it later.
        schedule_variant, sine_freq: shape the paper's schedule
            (:func:`~curiosity_replay.tasks.schedules.make_schedule`), e.g. ``schedule_variant="stationary"``
            for a detector control of claim (g). With ``profile`` they override the profile's values
            (``load_config`` overrides). Default ``None``: the paper's (``table4``, Table 3's ``sine_freq``)
            or the profile's. An explicit schedule (``change_points``) has neither: giving them with it is an
            error.
        seed, render_mode: passed to :func:`make_env`.

    Raises:
        ValueError: an (env, setting) the paper did not run, or conflicting / invalid schedule arguments.
    """

    def __init__(self, env: str = "pendulum", setting: str = "prolonged", *, profile: str | None = None,
                 time_scale: float | None = None, change_points: Any = None, values: Any = None,
                 total_steps: int | None = None, schedule_variant: str | None = None, sine_freq: float | None = None,
                 seed: int | None = None, render_mode: str | None = None, task_ids: Any = None,
                 start_step: int = 0) -> None:
        self._init_kwargs = {k: v for k, v in locals().items() if k not in ("self", "__class__")}
        if task_ids is not None and change_points is None:
            raise ValueError("task_ids names the segments of an explicit schedule: pass it with change_points and "
                             "values (the paper's schedules keep the paper's task ids)")
        self.schedule = _scheduled_schedule(env, setting, profile, time_scale, change_points, values, total_steps,
                                            schedule_variant, sine_freq, task_ids)
        self.env_name, self.setting = env, setting
        self._start = check_int("start_step", start_step, 0, hint="the schedule step to start the stream at")
        first = self._clamped(self._start)
        inner = make_env(env, self.schedule.value(first), seed=seed, task_id=self.schedule.task_id(first),
                         render_mode=render_mode)
        super().__init__(inner)
        self._t = self._start

    @property
    def schedule_step(self) -> int:
        """The schedule step of the next ``step()``: env steps taken since the start step, plus it."""
        return self._t

    @property
    def start_step(self) -> int:
        """Where the stream starts, and where a seeded ``reset`` starts it again."""
        return self._start

    def resume_at(self, step: int) -> None:
        """Continue the stream at schedule step ``step`` (a resumed run: where the saved one stopped).

        ``step`` also becomes the start step, so the seeded ``reset`` that SB3's ``learn`` makes after a
        ``load`` keeps it. The task of ``step`` applies at once (Meta-World: at the next ``reset``).
        """
        self._start = self._t = check_int("step", step, 0, hint="a schedule step, e.g. info['schedule_step']")
        self._apply()

    def _clamped(self, t: int) -> int:
        return min(t, self.schedule.total_steps - 1)

    @property
    def spec(self) -> EnvSpec:  # type: ignore[override]
        """The registered spec of this env, with the constructor arguments as kwargs."""
        return EnvSpec(id=SCHEDULED_IDS[(self.env_name, self.setting)], entry_point=f"{__name__}:ScheduledEnv",
                       max_episode_steps=None, order_enforce=False, disable_env_checker=True,
                       kwargs=dict(self._init_kwargs))

    def _apply(self) -> None:
        t = self._clamped(self._t)
        task = self.schedule.value(t), self.schedule.task_id(t)
        # A new task id of the same value is a new task too (a schedule may name one anew).
        if task != self.env.pending_task:  # type: ignore[attr-defined]
            self.env.set_task(task[0], task_id=task[1])  # type: ignore[attr-defined]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode; a ``seed`` also restarts the stream at :attr:`start_step` (Gymnasium: a seeded reset
        fixes everything that follows), a reset without one continues it (what SB3 and the runner do between
        episodes).

        Raises:
            ValueError: a ``seed`` that is not an int >= 0 (a bool or a float is refused, not truncated);
                neither the stream nor the env changes.
        """
        seed = check_reset_seed(seed)
        if seed is not None:
            self._t = self._start
            if self.env_name == "metaworld":
                self._reseed_metaworld(seed)
        self._apply()
        obs, info = self.env.reset(seed=seed, options=options)
        info["schedule_step"] = self._t
        return obs, info

    def _reseed_metaworld(self, seed: int) -> None:
        """Meta-World ignores reset(seed) (SPEC §3.12): reseed every task env built so far as construction would,
        and build the later ones from ``seed`` as well.

        ``gymnasium.make("Meta-World/MT1", seed=s)`` seeds the Sawyer env (``unwrapped.seed(s)``), whose
        ``np_random`` also drives the task-variation draw; the variation list itself stays the one of the
        construction seed. Rebuilding instead would cost seconds per seeded reset.
        """
        inner = self.env
        assert isinstance(inner, NonStationaryMetaWorld)
        inner._mw_seed = seed  # the task envs built later too, or the stream would depend on what came before
        for index, task_env in inner._task_envs.items():
            task_env.unwrapped.seed(metaworld_task_seed(seed, index))  # type: ignore[attr-defined]
        inner.action_space.seed(seed)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        self._apply()
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._t += 1
        info["schedule_step"] = self._t
        return obs, reward, terminated, truncated, info


def _scheduled_schedule(env: str, setting: str, profile: str | None, time_scale: float | None, change_points: Any,
                        values: Any, total_steps: int | None, variant: str | None, sine_freq: float | None,
                        task_ids: Any = None) -> Any:
    """The schedule a :class:`ScheduledEnv` follows (see its Args)."""
    if (env, setting) not in SCHEDULED_IDS:
        allowed = ", ".join(f"{e}/{s}" for e, s in SCHEDULED_IDS)
        raise ValueError(f"no drifting task for env={env!r}, setting={setting!r}; the paper ran: {allowed}")
    chosen = [name for name, v in (("profile", profile), ("time_scale", time_scale),
                                   ("change_points", change_points)) if v is not None]
    if len(chosen) > 1:
        raise ValueError(f"give at most one of profile, time_scale, change_points; got {', '.join(chosen)}")
    if (change_points is None) != (values is None):
        raise ValueError("change_points and values go together: pass both (one value per change point) or neither")
    if total_steps is not None and change_points is None:
        raise ValueError("total_steps applies to an explicit schedule (change_points, values) only")
    # None = not given: the paper's (or the profile's) value; a given one must reach the schedule or fail.
    shaping = {k: v for k, v in (("schedule_variant", variant), ("sine_freq", sine_freq)) if v is not None}
    if change_points is not None:
        if shaping:
            given = ", ".join(f"{k}={v!r}" for k, v in shaping.items())
            raise ValueError("schedule_variant / sine_freq shape the paper's schedule; an explicit schedule "
                             f"(change_points, values) has neither: drop them (got {given})")
        return ExplicitSchedule(env, change_points, values, total_steps, task_ids)
    if profile is not None:
        from curiosity_replay.experiments.config import load_config  # config imports this package's schedules only

        return load_config(env, setting, profile, shaping or None).schedule
    return make_schedule(env, setting, schedule_variant="table4" if variant is None else variant, sine_freq=sine_freq,
                         time_scale=1.0 if time_scale is None else time_scale)


def make_registered(id_env: str, id_setting: str, **kwargs: Any) -> ScheduledEnv:
    """The entry point of each id of :data:`~curiosity_replay.tasks.envs.SCHEDULED_IDS`: a
    :class:`ScheduledEnv` of the id's (env, setting), ``kwargs`` its other arguments.

    Gymnasium merges the caller's kwargs over the registered ones, so with ``env`` and ``setting``
    registered as plain kwargs ``gymnasium.make("curiosity_replay/Pendulum-prolonged-v0", env="hopper")``
    built Hopper under the Pendulum id; the id's pair is registered under names of its own instead.

    Raises:
        ValueError: ``env`` or ``setting`` given, and not the id's.
    """
    for name, fixed in (("env", id_env), ("setting", id_setting)):
        if kwargs.get(name, fixed) != fixed:
            raise ValueError(f"{SCHEDULED_IDS[(id_env, id_setting)]} is {name}={fixed!r}; got {name}="
                             f"{kwargs[name]!r}: make the id of that drifting task (SCHEDULED_IDS) or ScheduledEnv("
                             f"env=..., setting=...)")
        kwargs.pop(name, None)
    return ScheduledEnv(id_env, id_setting, **kwargs)
