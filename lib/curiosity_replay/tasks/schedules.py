"""Task schedules of the three drift settings: env step -> task value and hidden task id.

The paper (paper §3.2, Appendix B Tables 2-4) changes one environment parameter over the stream: the
Pendulum length l, the Hopper / Walker2d "power" p, or (Meta-World) the task itself. The learner is never
told. This module turns each setting into a function of the env step t = 0 … T−1 (SPEC §3.0: the value
for step t is applied before step t is taken, so a change point c means that steps t ≥ c use the new
value):

* :class:`ProlongedSchedule`: three long tasks, no revisits (Table 2; SPEC §4.4, §2 j for Meta-World).
* :class:`FrequentSchedule`: a dominant task with short bursts of the other two (Table 4; SPEC §4.6).
  ``variant="table4"`` (default) is Table 4 with its duplicated 141 158 removed; ``variant="as_run"``
  is what the authors' code actually ran (SPEC §2 m).
* :class:`SineSchedule`: the parameter drifts at every step, value(t) = min + (sin(f·t)+1)/2·(max−min)
  with f = ``sine_freq`` = 1e-4 (Table 3 with the in-range formula; SPEC §2 l, §4.5). The hidden task id
  is the nearest of the three test values, exact ties to the lower index (SPEC §2 dd).

Every schedule offers the same face: ``value(step)``, ``task_id(step)`` (0-based; reports write "Task 1…3"
for 0…2), the vectorised ``values_array(steps)`` / ``task_ids(steps)``, ``change_points`` (including 0),
``values`` (one per segment), ``test_values`` (the three evaluation tasks), ``total_steps`` T,
``windows`` (every segment as [start, end)), ``phases`` (the windows of the paper's Tables 5-9 with
their task), and ``snapshot_times`` (SPEC §2 cc: every change point, T and every figure-caption time of
SPEC §5.3).

Time scaling. ``time_scale`` s ∈ (0, 1] multiplies T, every change point, every phase bound and every
snapshot time, each rounded half-up to an int (:func:`scale_time`, exact decimal arithmetic, so the same
s gives the same ints everywhere). Because every time is scaled by the same rule, phase bounds and
snapshot times that coincide with change points in the paper still coincide after scaling. The sine
frequency is divided by s, so a scaled sine run covers the same number of periods (≈ 2.39 for Pendulum,
≈ 6.37 for Hopper). A scale that makes two change points collide is an error.
"""

from __future__ import annotations

import bisect
import math
import numbers
from collections.abc import Sequence
from decimal import ROUND_HALF_UP, Decimal
from typing import Any, NamedTuple

import numpy as np

from curiosity_replay.validation import check_choice, check_real

__all__ = [
    "CAPTION_SNAPSHOT_TIMES",
    "DEFAULT_SINE_FREQ",
    "ENVS",
    "FREQUENT_PHASES",
    "FREQUENT_SEGMENTS",
    "METAWORLD_TASKS",
    "PARAM_NAMES",
    "PROLONGED_SEGMENTS",
    "SCHEDULE_VARIANTS",
    "SETTINGS",
    "SETTINGS_BY_ENV",
    "CONTROL_SETTINGS",
    "PROLONGED_CONTROL_SEGMENTS",
    "TEST_VALUES",
    "TOTAL_STEPS",
    "FrequentSchedule",
    "Phase",
    "ProlongedSchedule",
    "Schedule",
    "SineSchedule",
    "check_env_setting",
    "make_schedule",
    "nearest_task",
    "scale_time",
]

# --------------------------------------------------------------------------------------------------
# The paper's numbers
# --------------------------------------------------------------------------------------------------

#: Environments, in the paper's order (Meta-World last: it has no Appendix B table; SPEC §2 j).
ENVS: tuple[str, ...] = ("pendulum", "hopper", "walker2d", "metaworld")

#: The three drift settings of paper §3.2.
SETTINGS: tuple[str, ...] = ("prolonged", "frequent", "sine")

#: Which settings the paper ran per environment (SPEC §1, §4.7).
SETTINGS_BY_ENV: dict[str, tuple[str, ...]] = {
    "pendulum": SETTINGS,
    "hopper": SETTINGS,
    "walker2d": ("prolonged",),
    "metaworld": ("prolonged",),
}

#: Variants of the schedules: ``table4`` (every setting), ``as_run`` (frequent; SPEC §2 m, §4.6), and the
#: two detector controls of the prolonged setting (issue 12; :data:`PROLONGED_CONTROL_SEGMENTS`).
SCHEDULE_VARIANTS: tuple[str, ...] = ("table4", "as_run", "stationary", "shifted")
FREQUENT_VARIANTS: tuple[str, ...] = ("table4", "as_run")
PROLONGED_VARIANTS: tuple[str, ...] = ("table4", "stationary", "shifted")

#: Controls for claim (g), "the detector finds the true boundaries" (issue 12): not settings of the paper.
#: ``stationary`` is the prolonged stream with no change at all (its first task for the whole of T), so
#: every detection on it is a false one; ``shifted`` moves the first change point from 20 000 to 60 000
#: and keeps the second (120 000), so a detector that follows the stream must move its first detection
#: with it. Both keep T, so every other quantity (N, k, evaluation cadence) is the prolonged setting's.
#: Keyed by (env, variant) -> (change points, values) in paper steps; time_scale applies as usual.
PROLONGED_CONTROL_SEGMENTS: dict[tuple[str, str], tuple[tuple[int, ...], tuple[float, ...]]] = {
    ("pendulum", "stationary"): ((0,), (1.0,)),
    ("pendulum", "shifted"): ((0, 60_000, 120_000), (1.0, 1.4, 1.8)),
}

#: Setting names that select a control: ``--setting prolonged_stationary`` is the prolonged setting with
#: ``schedule_variant = "stationary"`` (its config says setting ``prolonged``; the variant is in the config
#: and so in the run id, while every existing setting keeps its config and run id).
CONTROL_SETTINGS: dict[str, tuple[str, str]] = {
    "prolonged_stationary": ("prolonged", "stationary"),
    "prolonged_shifted": ("prolonged", "shifted"),
}

#: The paper's sine factor (Table 3 formula, "sin(t·10⁻⁴)"; SPEC §2 l).
DEFAULT_SINE_FREQ: float = 1e-4

#: The parameter each environment changes (Appendix B row "Environment variable changed").
PARAM_NAMES: dict[str, str] = {"pendulum": "length", "hopper": "power", "walker2d": "power", "metaworld": "task"}

#: The three test (evaluation) tasks: minimum, middle and maximum of the range (Appendix B; SPEC §4.7).
#: Meta-World's values are task indices into :data:`METAWORLD_TASKS`.
TEST_VALUES: dict[str, tuple[float, ...]] = {
    "pendulum": (1.0, 1.4, 1.8),
    "hopper": (0.75, 4.75, 8.75),
    "walker2d": (1.4, 7.4, 13.4),
    "metaworld": (0, 1, 2),
}

#: Meta-World v3 tasks in schedule order (SPEC §2 j, §4.3; the paper used the v2 versions).
METAWORLD_TASKS: tuple[str, ...] = ("reach-v3", "button-press-topdown-v3", "push-v3")

#: T in env steps, warm-up included (Tables 2-4 "Total no steps"; SPEC §4.7; Meta-World SPEC §2 j).
#: The sine and frequent settings use the same T as the prolonged one.
TOTAL_STEPS: dict[str, int] = {"pendulum": 150_000, "hopper": 400_000, "walker2d": 400_000, "metaworld": 200_000}

#: Prolonged setting: (change points, values), Table 2 rows "Variable changed at" / "Changed variable
#: value" (SPEC §4.4); Meta-World from Fig. 15's snapshot times (SPEC §2 j).
PROLONGED_SEGMENTS: dict[str, tuple[tuple[int, ...], tuple[float, ...]]] = {
    "pendulum": ((0, 20_000, 120_000), (1.0, 1.4, 1.8)),
    "hopper": ((0, 50_000, 350_000), (0.75, 4.75, 8.75)),
    "walker2d": ((0, 250_000, 350_000), (1.4, 7.4, 13.4)),
    "metaworld": ((0, 50_000, 150_000), (0, 1, 2)),
}

_PENDULUM_FREQUENT_VALUES = (1.4, 1.0, 1.4, 1.8, 1.4, 1.0, 1.4, 1.0, 1.4, 1.8, 1.4, 1.8, 1.4)
_HOPPER_FREQUENT_VALUES = (4.75, 0.75, 4.75, 8.75, 4.75, 0.75, 4.75, 0.75, 4.75, 8.75, 4.75, 8.75, 4.75)

#: Frequent setting: (change points, values) per (env, variant). ``table4`` is Table 4 with the
#: duplicated Pendulum 141 158 removed (13 change points, 13 values); ``as_run`` is what the authors'
#: code ran: the first burst doubled, and Pendulum bursts one step short (SPEC §2 m, §4.6).
FREQUENT_SEGMENTS: dict[tuple[str, str], tuple[tuple[int, ...], tuple[float, ...]]] = {
    ("pendulum", "table4"): (
        (0, 32275, 37275, 56602, 61602, 81694, 86694, 105977, 110977, 118155, 123155, 141158, 146158),
        _PENDULUM_FREQUENT_VALUES,
    ),
    ("pendulum", "as_run"): (
        (0, 32275, 42274, 56602, 61601, 81694, 86693, 105977, 110976, 118155, 123154, 141158, 146157),
        _PENDULUM_FREQUENT_VALUES,
    ),
    ("hopper", "table4"): (
        (0, 86067, 98567, 150939, 163439, 217851, 230351, 282606, 295106, 315080, 327580, 376422, 388922),
        _HOPPER_FREQUENT_VALUES,
    ),
    ("hopper", "as_run"): (
        (0, 86067, 111067, 150939, 163439, 217851, 230351, 282606, 295106, 315080, 327580, 376422, 388922),
        _HOPPER_FREQUENT_VALUES,
    ),
}


class Phase(NamedTuple):
    """One phase of a paper results table: env steps [start, end) during which task ``task`` ran.

    ``task`` is 0-based (the paper's "Task 1" is 0).
    """

    start: int
    end: int
    task: int


#: Phases of Tables 8 (Pendulum) and 9 (Hopper), frequent setting (SPEC §4.6, §5.3). The as_run windows
#: are Table 9's printed ones for Hopper.
FREQUENT_PHASES: dict[tuple[str, str], tuple[Phase, ...]] = {
    ("pendulum", "table4"): (Phase(56602, 61602, 2), Phase(105977, 110977, 0), Phase(123155, 141158, 1)),
    ("pendulum", "as_run"): (Phase(56602, 61601, 2), Phase(105977, 110976, 0), Phase(123154, 141158, 1)),
    ("hopper", "table4"): (Phase(86067, 98567, 0), Phase(98567, 150939, 1), Phase(315080, 327580, 2)),
    ("hopper", "as_run"): (Phase(86067, 111067, 0), Phase(111067, 150939, 1), Phase(315080, 327580, 2)),
}

#: Composition-snapshot times named in figure captions (SPEC §5.3): Figs. 10, 11, 15, 16 (prolonged) and
#: 18, 19 (frequent), keyed by (env, setting, variant). The sine figures (22-25) name none.
CAPTION_SNAPSHOT_TIMES: dict[tuple[str, str, str], tuple[int, ...]] = {
    ("pendulum", "prolonged", "table4"): (20_000, 120_000, 150_000),  # Fig. 10
    ("hopper", "prolonged", "table4"): (50_000, 350_000, 400_000),  # Fig. 11
    ("walker2d", "prolonged", "table4"): (250_000, 350_000, 400_000),  # Fig. 16
    ("metaworld", "prolonged", "table4"): (50_000, 150_000, 200_000),  # Fig. 15
    ("pendulum", "frequent", "table4"): (81694, 110977, 146158),  # Fig. 18
    ("pendulum", "frequent", "as_run"): (81694, 110976, 146157),  # Fig. 18, as_run times
    ("hopper", "frequent", "table4"): (150939, 217851, 376422),  # Fig. 19
    ("hopper", "frequent", "as_run"): (150939, 217851, 376422),  # Fig. 19 (unchanged by as_run)
}

_TASK_SYMBOLS = {"pendulum": "l", "hopper": "p", "walker2d": "p"}


# --------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------


def check_env_setting(env: Any, setting: Any) -> tuple[str, str]:
    """Validate an (env, setting) pair against what the paper ran.

    Raises:
        ValueError: unknown env, unknown setting, or a setting the paper did not run for that env; the
            message names the allowed values.
    """
    check_choice("env", env, ENVS)
    check_choice("setting", setting, SETTINGS)
    if setting not in SETTINGS_BY_ENV[env]:
        raise ValueError(
            f"the paper did not run the {setting!r} setting for {env!r}; {env} has: "
            f"{', '.join(SETTINGS_BY_ENV[env])}"
        )
    return env, setting


def _check_time_scale(time_scale: Any) -> float:
    return check_real("time_scale", time_scale, 0.0, 1.0, low_open=True, hint="1 = the paper's length")


def scale_time(t: int, time_scale: float) -> int:
    """``round(t · time_scale)`` with halves rounded up, in exact decimal arithmetic.

    The scale is read through its shortest repr (``0.1`` is exactly one tenth), so the result does not
    depend on binary floating-point error and every caller gets the same int for the same inputs.

    Raises:
        ValueError: t is not a non-negative int, or time_scale is not in (0, 1].
    """
    s = _check_time_scale(time_scale)
    if isinstance(t, bool) or not isinstance(t, numbers.Integral) or int(t) < 0:
        raise ValueError(f"t must be a non-negative integer; got {t!r}")
    if s == 1.0:
        return int(t)
    return int((Decimal(int(t)) * Decimal(repr(s))).quantize(Decimal(1), rounding=ROUND_HALF_UP))


def nearest_task(values: Any, test_values: Sequence[float]) -> np.ndarray:
    """Index of the nearest test value for each value; an exact tie goes to the lower index (SPEC §2 dd).

    Shape:
        values: any shape; returns int64 of the same shape.
    """
    v = np.asarray(values, dtype=np.float64)
    tv = np.asarray(test_values, dtype=np.float64)
    # argmin returns the first minimum, i.e. the lower index on an exact tie.
    return np.argmin(np.abs(v[..., None] - tv), axis=-1).astype(np.int64)


def _check_variant(variant: Any) -> str:
    return check_choice("schedule_variant", variant, SCHEDULE_VARIANTS)


# --------------------------------------------------------------------------------------------------
# Schedules
# --------------------------------------------------------------------------------------------------


class Schedule:
    """Common face of the three schedules (see the module docstring). Not built directly.

    Attributes:
        env: ``pendulum``, ``hopper``, ``walker2d`` or ``metaworld``.
        setting: ``prolonged``, ``frequent`` or ``sine``.
        variant: ``table4`` or ``as_run`` (the latter for the frequent setting only).
        time_scale: the factor applied to every time (1.0 = the paper's schedule).
        total_steps: T, the number of env steps (warm-up included).
        test_values: the three evaluation tasks (min, mid, max), in the env's units.
        param_name: ``length``, ``power`` or ``task``.
    """

    setting: str = ""

    def __init__(self, env: str, *, variant: str = "table4", time_scale: float = 1.0) -> None:
        self.env, _ = check_env_setting(env, self.setting)
        self.variant = _check_variant(variant)
        self.time_scale = _check_time_scale(time_scale)
        self.total_steps: int = scale_time(TOTAL_STEPS[env], self.time_scale)
        self.test_values: tuple[float, ...] = TEST_VALUES[env]
        self.param_name: str = PARAM_NAMES[env]
        self._integer_values = env == "metaworld"

    # -- validation ---------------------------------------------------------------------------------

    @property
    def dominant_task(self) -> int:
        """The most-exposed task id; only the piecewise schedules (prolonged, frequent) have one."""
        raise NotImplementedError(f"the {self.setting} schedule has no single most-exposed task")

    def _check_step(self, step: Any) -> int:
        if isinstance(step, bool) or not isinstance(step, numbers.Integral):
            # ValueError, not TypeError: every bad argument raises ValueError (one documented contract).
            raise ValueError(  # noqa: TRY004
                f"step must be an integer env step in [0, {self.total_steps}) (0 <= step < total_steps); "
                f"got {step!r} of type {type(step).__name__}"
            )
        s = int(step)
        if not 0 <= s < self.total_steps:
            raise ValueError(
                f"step {s} is outside [0, {self.total_steps}) (0 <= step < total_steps = {self.total_steps}) "
                f"of the {self.env} {self.setting} schedule"
            )
        return s

    def _check_steps(self, steps: Any) -> np.ndarray:
        arr = np.asarray(steps)
        if arr.size == 0:
            return arr.astype(np.int64)
        if arr.dtype.kind not in "iu":
            raise ValueError(
                f"steps must be an array of integer env steps in [0, {self.total_steps}); got dtype {arr.dtype}"
            )
        bad = (arr < 0) | (arr >= self.total_steps)
        if bad.any():
            first = arr[bad].flat[0]
            raise ValueError(
                f"steps contain {int(first)}, outside [0, {self.total_steps}) (0 <= step < total_steps = "
                f"{self.total_steps}) of the {self.env} {self.setting} schedule ({int(bad.sum())} bad entries)"
            )
        return arr.astype(np.int64, copy=False)

    # -- the face -----------------------------------------------------------------------------------

    def value(self, step: int) -> float:
        """The task value in force at env step ``step`` (the Meta-World task index is returned as an int).

        Raises:
            ValueError: step is not an int in [0, T).
        """
        raise NotImplementedError

    def task_id(self, step: int) -> int:
        """The hidden 0-based task id at env step ``step`` (index into ``test_values``).

        Raises:
            ValueError: step is not an int in [0, T).
        """
        raise NotImplementedError

    def values_array(self, steps: Any) -> np.ndarray:
        """Vectorised :meth:`value`.

        Shape:
            steps: any shape of ints; returns the same shape, float64 (int64 for Meta-World).
        """
        raise NotImplementedError

    def task_ids(self, steps: Any) -> np.ndarray:
        """Vectorised :meth:`task_id`.

        Shape:
            steps: any shape of ints; returns the same shape, int64.
        """
        raise NotImplementedError

    @property
    def change_points(self) -> tuple[int, ...]:
        """Start step of every segment, including 0 (empty for the sine setting, which changes every step)."""
        raise NotImplementedError

    @property
    def values(self) -> tuple[float, ...]:
        """Task value of every segment, aligned with :attr:`change_points`."""
        raise NotImplementedError

    @property
    def windows(self) -> tuple[tuple[int, int], ...]:
        """Every segment as [start, end), the last ending at T."""
        cps = self.change_points
        ends = cps[1:] + (self.total_steps,)
        return tuple(zip(cps, ends, strict=True))

    @property
    def phases(self) -> tuple[Phase, ...]:
        """The phase windows of the paper's results tables (Tables 5-9) for this schedule."""
        raise NotImplementedError

    @property
    def snapshot_times(self) -> tuple[int, ...]:
        """Composition-snapshot times (SPEC §2 cc): 0, every change point, T and the caption times."""
        caption = CAPTION_SNAPSHOT_TIMES.get((self.env, self.setting, self.variant), ())
        times = {0, self.total_steps, *self.change_points}
        times.update(scale_time(t, self.time_scale) for t in caption)
        return tuple(sorted(times))

    @property
    def task_names(self) -> tuple[str, ...]:
        """Human-readable names of the three test tasks (``l=1.0``; Meta-World: the v3 task names)."""
        if self.env == "metaworld":
            return METAWORLD_TASKS
        sym = _TASK_SYMBOLS[self.env]
        return tuple(f"{sym}={v}" for v in self.test_values)

    @property
    def exposure(self) -> tuple[int, ...]:
        """Env steps spent on each task id over the whole schedule."""
        counts = np.bincount(self.task_ids(np.arange(self.total_steps)), minlength=len(self.test_values))
        return tuple(int(c) for c in counts)

    def describe(self) -> dict[str, Any]:
        """Everything that defines this schedule, as JSON-ready data (used in the config hash)."""
        return {
            "kind": type(self).__name__,
            "env": self.env,
            "setting": self.setting,
            "variant": self.variant,
            "time_scale": self.time_scale,
            "total_steps": self.total_steps,
            "test_values": list(self.test_values),
            "change_points": list(self.change_points),
            "values": list(self.values),
            "phases": [list(p) for p in self.phases],
            "snapshot_times": list(self.snapshot_times),
        }

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(env={self.env!r}, variant={self.variant!r}, time_scale={self.time_scale!r}, "
            f"total_steps={self.total_steps})"
        )


class _PiecewiseSchedule(Schedule):
    """A schedule that is constant between change points (prolonged and frequent)."""

    def _init_segments(self, change_points: Sequence[int], values: Sequence[float],
                       phases: Sequence[Phase]) -> None:
        s = self.time_scale
        cps = tuple(scale_time(c, s) for c in change_points)
        for a, b, pa, pb in zip(cps, cps[1:], change_points, change_points[1:], strict=False):
            if b <= a:
                raise ValueError(
                    f"time_scale={s} maps the {self.env} {self.setting} change points {pa} and {pb} to steps "
                    f"{a} and {b}: segments must keep >= 1 step; use a larger time_scale"
                )
        if cps[-1] >= self.total_steps:
            raise ValueError(f"time_scale={s} leaves no step after the last change point; use a larger time_scale")
        self._cps = cps
        self._values = tuple(values)
        self._segment_tasks = tuple(self.test_values.index(v) for v in self._values)
        self._cps_arr = np.asarray(cps, dtype=np.int64)
        self._values_arr = np.asarray(self._values, dtype=np.int64 if self._integer_values else np.float64)
        self._tasks_arr = np.asarray(self._segment_tasks, dtype=np.int64)
        scaled = tuple(Phase(scale_time(p.start, s), scale_time(p.end, s), p.task) for p in phases)
        for p in scaled:
            if p.end <= p.start:
                raise ValueError(f"time_scale={s} collapses the phase {p} of the {self.env} {self.setting} schedule")
        self._phases = scaled

    def _segment(self, step: int) -> int:
        return bisect.bisect_right(self._cps, step) - 1

    def value(self, step: int) -> float:
        return self._values[self._segment(self._check_step(step))]

    def task_id(self, step: int) -> int:
        return self._segment_tasks[self._segment(self._check_step(step))]

    def values_array(self, steps: Any) -> np.ndarray:
        arr = self._check_steps(steps)
        return self._values_arr[np.searchsorted(self._cps_arr, arr, side="right") - 1]

    def task_ids(self, steps: Any) -> np.ndarray:
        arr = self._check_steps(steps)
        return self._tasks_arr[np.searchsorted(self._cps_arr, arr, side="right") - 1]

    @property
    def change_points(self) -> tuple[int, ...]:
        return self._cps

    @property
    def values(self) -> tuple[float, ...]:
        return self._values

    @property
    def segment_tasks(self) -> tuple[int, ...]:
        """Task id of every segment, aligned with :attr:`change_points`."""
        return self._segment_tasks

    @property
    def phases(self) -> tuple[Phase, ...]:
        return self._phases

    @property
    def dominant_task(self) -> int:
        """The most-exposed task id (SPEC §4.4 / §4.6: Task 2 = id 1, except Walker2d: id 0)."""
        exposure = [0] * len(self.test_values)
        for (a, b), task in zip(self.windows, self._segment_tasks, strict=True):
            exposure[task] += b - a
        return int(np.argmax(exposure))


class ProlongedSchedule(_PiecewiseSchedule):
    """Prolonged setting: three tasks in sequence, no revisits (Table 2; SPEC §4.4, §2 j, §2 n).

    Pendulum l = 1.0 / 1.4 / 1.8 on [0, 20k) / [20k, 120k) / [120k, 150k); Hopper p = 0.75 / 4.75 / 8.75
    on [0, 50k) / [50k, 350k) / [350k, 400k); Walker2d p = 1.4 / 7.4 / 13.4 on [0, 250k) / [250k, 350k) /
    [350k, 400k); Meta-World reach → button-press-topdown → push (values 0 / 1 / 2) on [0, 50k) /
    [50k, 150k) / [150k, 200k). The phases of Tables 5-7 are these windows (not Table 5's caption, SPEC §8.3).

    Args:
        env: any of :data:`ENVS`.
        variant: only ``table4`` (the authors' code ran Table 2's change points; SPEC §2 n).
        time_scale: factor on every time (see the module docstring).

    Raises:
        ValueError: unknown env, a variant other than ``table4``, or a bad time_scale.
    """

    setting = "prolonged"

    def __init__(self, env: str, *, variant: str = "table4", time_scale: float = 1.0) -> None:
        super().__init__(env, variant=variant, time_scale=time_scale)
        if self.variant not in PROLONGED_VARIANTS:
            raise ValueError(
                f"schedule_variant={variant!r} is not a variant of the prolonged setting (as_run exists only for "
                f"the frequent setting); the prolonged setting has {', '.join(PROLONGED_VARIANTS)} (the authors' "
                "code ran Table 2's change points, SPEC §2 n; stationary and shifted are the detector controls "
                "of issue 12)"
            )
        if self.variant == "table4":
            cps, values = PROLONGED_SEGMENTS[env]
        elif (env, self.variant) in PROLONGED_CONTROL_SEGMENTS:
            cps, values = PROLONGED_CONTROL_SEGMENTS[(env, self.variant)]
        else:
            have = sorted({e for e, _ in PROLONGED_CONTROL_SEGMENTS})
            raise ValueError(f"the {self.variant!r} control of the prolonged setting is defined for "
                             f"{', '.join(have)} only; got env {env!r}")
        phases = tuple(
            Phase(a, b, TEST_VALUES[env].index(v))
            for a, b, v in zip(cps, cps[1:] + (TOTAL_STEPS[env],), values, strict=True)
        )
        self._init_segments(cps, values, phases)


class FrequentSchedule(_PiecewiseSchedule):
    """Frequent short-lived setting: a dominant task with bursts of the others (Table 4; SPEC §4.6).

    Args:
        env: ``pendulum`` or ``hopper``.
        variant: ``table4`` (default; Table 4 with the duplicated 141 158 removed) or ``as_run`` (the
            segments the authors' code ran: first burst doubled, Pendulum bursts one step short; SPEC §2 m).
        time_scale: factor on every time (see the module docstring).

    Raises:
        ValueError: an env without this setting, unknown variant, or a bad time_scale.
    """

    setting = "frequent"

    def __init__(self, env: str, variant: str = "table4", *, time_scale: float = 1.0) -> None:
        super().__init__(env, variant=variant, time_scale=time_scale)
        if self.variant not in FREQUENT_VARIANTS:
            raise ValueError(f"schedule_variant={variant!r} does not exist for the frequent setting; it has "
                             f"{', '.join(FREQUENT_VARIANTS)} (SPEC §2 m)")
        cps, values = FREQUENT_SEGMENTS[(env, self.variant)]
        self._init_segments(cps, values, FREQUENT_PHASES[(env, self.variant)])


class SineSchedule(Schedule):
    """Every-timestep sine setting (Table 3 with the in-range formula; SPEC §2 l, §4.5).

    value(t) = min + (sin(f·t) + 1)/2 · (max − min), f = ``sine_freq`` / ``time_scale``. It starts at the
    midpoint (Pendulum 1.4, Hopper 4.75) and stays inside [min, max] (the paper's printed formula
    min + sin(1e-4·t)·(max − min) would leave the range). The hidden task id is the nearest of the three
    test values (min, mid, max), exact ties to the lower index (SPEC §2 dd).

    The schedule has no change points, windows or phases (empty tuples); ``snapshot_times`` is (0, T).

    Args:
        env: ``pendulum`` or ``hopper``.
        sine_freq: f in radians per paper-time step (default 1e-4, the paper's factor; the authors' latest
            code used 4e-5 for Pendulum and 2e-5 for Hopper).
        time_scale: factor on T; the frequency is divided by it so the number of periods is unchanged.

    Raises:
        ValueError: an env without this setting, a non-positive or non-finite sine_freq, a bad time_scale.
    """

    setting = "sine"

    def __init__(self, env: str, sine_freq: float = DEFAULT_SINE_FREQ, *, variant: str = "table4",
                 time_scale: float = 1.0) -> None:
        super().__init__(env, variant=variant, time_scale=time_scale)
        if self.variant != "table4":
            raise ValueError(
                f"schedule_variant={variant!r} exists only for the frequent setting; the sine setting has "
                "'table4' only (the code's other frequencies are selected with sine_freq, SPEC §2 l)"
            )
        if (
            isinstance(sine_freq, bool)
            or not isinstance(sine_freq, numbers.Real)
            or not math.isfinite(float(sine_freq))
            or float(sine_freq) <= 0.0
        ):
            raise ValueError(f"sine_freq must be a finite real number > 0 (paper: 1e-4); got {sine_freq!r}")
        self.sine_freq: float = float(sine_freq)
        #: Effective angular frequency per (scaled) env step.
        self.freq: float = self.sine_freq / self.time_scale
        self.min_value: float = float(self.test_values[0])
        self.max_value: float = float(self.test_values[-1])

    def _values(self, arr: np.ndarray) -> np.ndarray:
        return self.min_value + (np.sin(self.freq * arr.astype(np.float64)) + 1.0) / 2.0 * (
            self.max_value - self.min_value
        )

    # The scalar versions run the vectorised code on a one-element array so that both agree bit for bit.
    def value(self, step: int) -> float:
        return float(self._values(np.array([self._check_step(step)], dtype=np.int64))[0])

    def task_id(self, step: int) -> int:
        return int(self.task_ids(np.array([self._check_step(step)], dtype=np.int64))[0])

    def values_array(self, steps: Any) -> np.ndarray:
        return self._values(self._check_steps(steps))

    def task_ids(self, steps: Any) -> np.ndarray:
        return nearest_task(self.values_array(steps), self.test_values)

    @property
    def change_points(self) -> tuple[int, ...]:
        return ()

    @property
    def values(self) -> tuple[float, ...]:
        return ()

    @property
    def windows(self) -> tuple[tuple[int, int], ...]:
        return ()

    @property
    def phases(self) -> tuple[Phase, ...]:
        return ()

    @property
    def period(self) -> float:
        """Steps per period, 2π / f (≈ 62 832 at f = 1e-4)."""
        return 2.0 * math.pi / self.freq

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "sine_freq": self.sine_freq, "freq": self.freq,
                "range": [self.min_value, self.max_value]}


def make_schedule(env: str, setting: str, *, schedule_variant: str = "table4", sine_freq: float | None = None,
                  time_scale: float = 1.0) -> Schedule:
    """Build the schedule of (env, setting).

    Args:
        env: any of :data:`ENVS`.
        setting: any of :data:`SETTINGS` that the paper ran for ``env`` (:data:`SETTINGS_BY_ENV`).
        schedule_variant: ``table4`` or (frequent only) ``as_run``.
        sine_freq: sine setting only (``None`` = 1e-4); passing it for another setting is an error.
        time_scale: factor on every time, in (0, 1].

    Raises:
        ValueError: any invalid argument, with the allowed values.
    """
    check_env_setting(env, setting)
    if setting == "sine":
        return SineSchedule(env, DEFAULT_SINE_FREQ if sine_freq is None else sine_freq,
                            variant=schedule_variant, time_scale=time_scale)
    if sine_freq is not None:
        raise ValueError(f"sine_freq applies to the sine setting only; got sine_freq={sine_freq!r} for {setting!r}")
    if setting == "prolonged":
        return ProlongedSchedule(env, variant=schedule_variant, time_scale=time_scale)
    return FrequentSchedule(env, schedule_variant, time_scale=time_scale)
