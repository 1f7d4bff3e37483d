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
  with f = ``sine_freq``, Table 3's factor by default (Table 3 with the in-range formula; SPEC §2 l, §4.5).
  The hidden task id is the nearest of the three test values, exact ties to the lower index (SPEC §2 dd).

Every schedule offers the same face: ``value(step)``, ``task_id(step)`` (0-based; reports write "Task 1…3"
for 0…2), the vectorised ``values_array(steps)`` / ``task_ids(steps)``, ``change_points`` (including 0),
``values`` (one per segment), ``test_values`` (the three evaluation tasks), ``total_steps`` T,
``windows`` (every segment as [start, end)), ``phases`` (the windows of the paper's Tables 5-9 with
their task), and ``snapshot_times`` (SPEC §2 cc: every change point, T and every figure-caption time of
SPEC §5.3).

Where the numbers live. Every number the hyper-parameter tables print (T, the change points and values,
the test tasks, the sine range and frequency, the changed variable, the Meta-World task names) is read from
``paper/hyperparams/*.toml`` (:data:`HYPERPARAM_FILES`; the directory is
:func:`curiosity_replay.paths.paper_dir`'s, so an installed wheel reads its packaged copy) and is written
nowhere else. :func:`schedule_rows` gives the rows of one (env, setting), read and checked by
:mod:`curiosity_replay.tasks.table_rows` and cached per version of the files. The module constants
(:data:`TOTAL_STEPS`, :data:`PROLONGED_SEGMENTS`, :data:`FREQUENT_SEGMENTS`, :data:`TEST_VALUES` …) are views
of the tables taken at import; a schedule reads the tables of the paper directory in force when it is built.
What no table prints stays in this module, each with its reason: the segments the results Tables 8/9 report
as phases, the figure-caption snapshot times and the detector controls of claim (g).

Time scaling. ``time_scale`` s ∈ (0, 1] multiplies T, every change point, every phase bound and every
snapshot time, each rounded half-up to an int (:func:`scale_time`, exact decimal arithmetic, so the same
s gives the same ints everywhere). Because every time is scaled by the same rule, phase bounds and
snapshot times that coincide with change points in the paper still coincide after scaling. The sine
frequency is divided by s, so a scaled sine run covers the same number of periods (≈ 2.39 for Pendulum,
≈ 6.37 for Hopper). A scale that makes two change points collide is an error.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Mapping, Sequence
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from curiosity_replay import paths
from curiosity_replay.tasks.table_rows import (
    _PARAM_SYMBOLS,
    ScheduleRows,
    TableError,
    _check_agreement,
    _load,
    _present,
    _read_section,
    _stamp,
)
from curiosity_replay.validation import check_choice, check_real, is_int, is_real

__all__ = [
    "CAPTION_SNAPSHOT_TIMES",
    "ENVS",
    "FREQUENT_PHASES",
    "FREQUENT_SEGMENTS",
    "HYPERPARAM_FILES",
    "METAWORLD_TASKS",
    "EPISODE_STEPS",
    "PARAM_NAMES",
    "PROLONGED_SEGMENTS",
    "RESULTS_TABLE_SEGMENTS",
    "SCHEDULE_VARIANTS",
    "SETTINGS",
    "SETTINGS_BY_ENV",
    "SINE_FREQS",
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
    "paper_tables",
    "scale_time",
    "schedule_rows",
]

# --------------------------------------------------------------------------------------------------
# Names
# --------------------------------------------------------------------------------------------------

#: Environments, in the paper's order (Meta-World last: it has no Appendix B table; SPEC §2 j).
ENVS: tuple[str, ...] = ("pendulum", "hopper", "walker2d", "metaworld")

#: The three drift settings of paper §3.2.
SETTINGS: tuple[str, ...] = ("prolonged", "frequent", "sine")

#: The hyper-parameter table of each (env, setting) the paper ran, under ``paper/hyperparams``: Appendix B
#: Table 2 (prolonged), Table 3 (sine), Table 4 (frequent), and the Meta-World assumptions of SPEC §2 j.
HYPERPARAM_FILES: dict[tuple[str, str], str] = {
    ("pendulum", "prolonged"): "table2_prolonged.toml",
    ("hopper", "prolonged"): "table2_prolonged.toml",
    ("walker2d", "prolonged"): "table2_prolonged.toml",
    ("metaworld", "prolonged"): "metaworld_prolonged.toml",
    ("pendulum", "sine"): "table3_sine.toml",
    ("hopper", "sine"): "table3_sine.toml",
    ("pendulum", "frequent"): "table4_frequent.toml",
    ("hopper", "frequent"): "table4_frequent.toml",
}

#: Which settings the paper ran per environment (SPEC §1, §4.7): those with a table.
SETTINGS_BY_ENV: dict[str, tuple[str, ...]] = {
    env: tuple(s for s in SETTINGS if (env, s) in HYPERPARAM_FILES) for env in ENVS
}

#: Variants of the schedules: ``table4`` (every setting), ``as_run`` (frequent; SPEC §2 m, §4.6), and the
#: two detector controls of the prolonged setting (claim (g); :data:`PROLONGED_CONTROL_SEGMENTS`).
SCHEDULE_VARIANTS: tuple[str, ...] = ("table4", "as_run", "stationary", "shifted", "first_task")
FREQUENT_VARIANTS: tuple[str, ...] = ("table4", "as_run")
PROLONGED_VARIANTS: tuple[str, ...] = ("table4", "stationary", "shifted", "first_task")

#: Setting names that select a control: ``--setting prolonged_stationary`` is the prolonged setting with
#: ``schedule_variant = "stationary"`` (its config says setting ``prolonged``; the variant is in the config
#: and so in the run id, while every existing setting keeps its config and run id).
CONTROL_SETTINGS: dict[str, tuple[str, str]] = {
    "prolonged_stationary": ("prolonged", "stationary"),
    "prolonged_shifted": ("prolonged", "shifted"),
    "prolonged_first": ("prolonged", "first_task"),
}


class Phase(NamedTuple):
    """One phase of a paper results table: env steps [start, end) during which task ``task`` ran.

    ``task`` is 0-based (the paper's "Task 1" is 0).
    """

    start: int
    end: int
    task: int


# --------------------------------------------------------------------------------------------------
# What no hyper-parameter table prints (each with its reason)
# --------------------------------------------------------------------------------------------------

#: The segments that the results Tables 8 (Pendulum) and 9 (Hopper) report as phases, frequent setting
#: (SPEC §4.6, §5.3), as 0-based segment numbers of the schedule: a results table is not a hyper-parameter
#: table, so its choice of segments lives here, while the bounds are the segments' own (table4_frequent.toml;
#: the as_run phases are the as_run segments, Table 9's printed windows for Hopper).
RESULTS_TABLE_SEGMENTS: dict[str, tuple[int, ...]] = {"pendulum": (3, 7, 10), "hopper": (1, 2, 9)}

#: Composition-snapshot times named in figure captions (SPEC §5.3): Figs. 10, 11, 15, 16 (prolonged) and
#: 18, 19 (frequent), keyed by (env, setting, variant). The sine figures (22-25) name none. They are what
#: the captions print (the figures, not Appendix B), so they stay here; each is a change point or T of its
#: schedule (tests/test_schedules.py checks it), and the as_run keys carry the as_run change points.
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

#: Controls for claim (g), "the detector finds the true boundaries": not settings of the paper, so
#: no table prints them; each is an edit of the env's prolonged table. ``stationary`` is the prolonged stream
#: with no change at all (its first task for the whole of T), so every detection on it is a false one;
#: ``shifted`` moves the first change point to the step given here (Table 2: 20 000) and keeps the others, so
#: a detector that follows the stream must move its first detection with it. Both keep T, so every other
#: quantity (N, k, evaluation cadence) is the prolonged setting's. Keyed by (env, variant) -> the moved first
#: change point in paper steps (``None``: no change point).
_CONTROLS: dict[tuple[str, str], int | None] = {
    ("pendulum", "stationary"): None,
    ("pendulum", "shifted"): 60_000,
}


# --------------------------------------------------------------------------------------------------
# Reading the tables
# --------------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def _read_tables(hdir: Path, stamps: tuple[tuple[str, tuple[int, int] | None], ...]
                 ) -> Mapping[tuple[str, str], ScheduleRows]:
    """Every (env, setting) section of the tables in ``hdir``, checked; cached per version of the files."""
    names = sorted(set(HYPERPARAM_FILES.values()))
    files = {name: _load(hdir / name, stamp, names) for name, stamp in stamps}
    out = {key: _read_section(hdir / name, files[name], *key) for key, name in HYPERPARAM_FILES.items()}
    _check_agreement(out, SETTINGS_BY_ENV, RESULTS_TABLE_SEGMENTS)
    return MappingProxyType(out)


def paper_tables() -> Mapping[tuple[str, str], ScheduleRows]:
    """The schedule rows of every (env, setting), read from the paper directory in force (cached).

    The files are read again only when one of them changes (its mtime or size).

    Raises:
        TableError: a file is missing or not TOML, or a schedule row is missing or malformed.
        FileNotFoundError: the paper directory does not exist (:func:`curiosity_replay.paths.paper_dir`).
    """
    hdir = paths.paper_dir() / "hyperparams"
    names = sorted(set(HYPERPARAM_FILES.values()))
    return _read_tables(hdir, tuple((name, _stamp(hdir / name)) for name in names))


def schedule_rows(env: str, setting: str) -> ScheduleRows:
    """The checked schedule rows of (env, setting) (see :class:`ScheduleRows`).

    Raises:
        ValueError: unknown env or setting, or one the paper did not run for that env.
        TableError: a schedule row of the tables is missing or malformed (the message names file and row).
    """
    check_env_setting(env, setting)
    return paper_tables()[(env, setting)]


def _frequent_phases(rows: ScheduleRows, variant: str) -> tuple[Phase, ...]:
    """The phases of Tables 8/9: the :data:`RESULTS_TABLE_SEGMENTS` of the variant's segments."""
    cps, values = rows.segments[variant]
    ends = cps[1:] + (rows.total_steps,)
    return tuple(Phase(cps[i], ends[i], rows.test_values.index(values[i])) for i in RESULTS_TABLE_SEGMENTS[rows.env])


def _control_segments(rows: ScheduleRows, variant: str) -> tuple[tuple[int, ...], tuple[Any, ...]]:
    """(change points, values) of a detector control (:data:`_CONTROLS`), from the prolonged table's rows."""
    cps, values = rows.segments["table4"]
    first = _CONTROLS[(rows.env, variant)]
    if first is None:
        return cps[:1], values[:1]
    if not cps[0] < first < (cps[2] if len(cps) > 2 else rows.total_steps):
        raise TableError(f"{rows.path} [{rows.env}]: the {variant!r} control moves the first change point to "
                         f"{first}, which must lie between 0 and the next change point of {list(cps)}")
    return (cps[0], first, *cps[2:]), values


# The tables as read at import: the module constants below are views of them (a schedule reads the tables
# again, from the cache, when it is built).
_AT_IMPORT = paper_tables()

#: T in env steps, warm-up included (row ``total_no_steps`` of Table 2 / the Meta-World table; SPEC §4.7
#: and SPEC §2 j). A schedule takes T from its own setting's table (Tables 3 and 4 print the same T).
TOTAL_STEPS: dict[str, int] = {env: _AT_IMPORT[(env, "prolonged")].total_steps for env in ENVS}

#: The episode time limit of each environment (row ``max_steps_per_episode``; every table of an env agrees).
EPISODE_STEPS: dict[str, int] = {env: _AT_IMPORT[(env, "prolonged")].episode_steps for env in ENVS}

#: The parameter each environment changes (row ``environment_variable_changed``).
PARAM_NAMES: dict[str, str] = {env: _AT_IMPORT[(env, "prolonged")].param_name for env in ENVS}

#: The three test (evaluation) tasks: minimum, middle and maximum of the range (SPEC §4.7); every table of
#: an env names the same three. Meta-World's values are task indices into :data:`METAWORLD_TASKS`.
TEST_VALUES: dict[str, tuple[float, ...]] = {env: _AT_IMPORT[(env, "prolonged")].test_values for env in ENVS}

#: Meta-World v3 tasks in schedule order (row ``task_names``; SPEC §2 j, §4.3; the paper used the v2 versions).
METAWORLD_TASKS: tuple[str, ...] = _present(_AT_IMPORT[("metaworld", "prolonged")].task_names)

#: Prolonged setting: (change points, values), Table 2 rows "Variable changed at" / "Changed variable
#: value" (SPEC §4.4); Meta-World from its assumptions table (SPEC §2 j).
PROLONGED_SEGMENTS: dict[str, tuple[tuple[int, ...], tuple[float, ...]]] = {
    env: _AT_IMPORT[(env, "prolonged")].segments["table4"] for env in ENVS
}

#: Frequent setting: (change points, values) per (env, variant). ``table4`` is Table 4 with the
#: duplicated Pendulum 141 158 removed; ``as_run`` is what the authors' code ran, ``[<env>.as_run]`` of
#: table4_frequent.toml: the first burst doubled, and Pendulum bursts one step short (SPEC §2 m, §4.6).
FREQUENT_SEGMENTS: dict[tuple[str, str], tuple[tuple[int, ...], tuple[float, ...]]] = {
    (env, variant): _AT_IMPORT[(env, "frequent")].segments[variant]
    for env in ENVS if "frequent" in SETTINGS_BY_ENV[env] for variant in FREQUENT_VARIANTS
}

#: Phases of Tables 8 (Pendulum) and 9 (Hopper), frequent setting (SPEC §4.6, §5.3): the segments
#: :data:`RESULTS_TABLE_SEGMENTS` of each variant.
FREQUENT_PHASES: dict[tuple[str, str], tuple[Phase, ...]] = {
    key: _frequent_phases(_AT_IMPORT[(key[0], "frequent")], key[1]) for key in FREQUENT_SEGMENTS
}

#: The sine factor f of Table 3 per env (row ``sine_freq``, the formula's "sin(t·10⁻⁴)"; SPEC §2 l).
SINE_FREQS: dict[str, float] = {
    env: _present(_AT_IMPORT[(env, "sine")].sine_freq) for env in ENVS if "sine" in SETTINGS_BY_ENV[env]
}

#: The detector controls of claim (g) as (change points, values) in paper steps, keyed by (env, variant):
#: edits of the prolonged table (see ``_CONTROLS``); time_scale applies as usual.
PROLONGED_CONTROL_SEGMENTS: dict[tuple[str, str], tuple[tuple[int, ...], tuple[float, ...]]] = {
    key: _control_segments(_AT_IMPORT[(key[0], "prolonged")], key[1]) for key in _CONTROLS
}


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
    if not is_int(t) or int(t) < 0:
        raise ValueError(f"t must be a non-negative integer; got {t!r}")
    if s == 1.0:
        return int(t)
    return int((Decimal(int(t)) * Decimal(repr(s))).quantize(Decimal(1), rounding=ROUND_HALF_UP))


def nearest_task(values: Any, test_values: Sequence[float]) -> np.ndarray:
    """Index of the nearest test value for each value; an exact tie goes to the lower index (SPEC §2 dd).
    A NaN or inf value is a ValueError (argmin would answer task 0 for it).

    Shape:
        values: any shape; returns int64 of the same shape.
    """
    v = np.asarray(values, dtype=np.float64)
    if not np.isfinite(v).all():
        raise ValueError(f"nearest_task: values must be finite task values; got {values!r}")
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
        # Every number of the schedule comes from its table (read now: a relocated paper directory applies).
        self._rows = schedule_rows(env, self.setting)
        self.total_steps: int = scale_time(self._rows.total_steps, self.time_scale)
        self.test_values: tuple[float, ...] = self._rows.test_values
        self.param_name: str = self._rows.param_name
        self._integer_values = self.param_name == "task"

    # -- validation ---------------------------------------------------------------------------------

    @property
    def dominant_task(self) -> int:
        """The most-exposed task id; only the piecewise schedules (prolonged, frequent) have one."""
        raise NotImplementedError(f"the {self.setting} schedule has no single most-exposed task")

    def _check_step(self, step: Any) -> int:
        if not is_int(step):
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
        if self._rows.task_names is not None:
            return self._rows.task_names
        sym = _PARAM_SYMBOLS[self.param_name]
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

    The segments are the rows ``variable_changed_at`` / ``changed_variable_value`` of Table 2
    (``table2_prolonged.toml``; Meta-World: ``metaworld_prolonged.toml``, SPEC §2 j): min → mid → max for
    Pendulum and Hopper, and for Walker2d, whose dominant task is the first; Meta-World reach →
    button-press-topdown → push (task indices 0 / 1 / 2). The phases of Tables 5-7 are these windows (not
    Table 5's caption, SPEC §8.3). The controls ``stationary`` and ``shifted`` (claim (g)) edit these rows;
    ``first_task`` keeps only the first row and ends T at the first change point: the profile sizing check
    (the first task alone, for its window), which tells whether a profile's first window is long enough
    for SAC to learn the first task (paper/DEVIATIONS.md).

    Args:
        env: any of :data:`ENVS`.
        variant: ``table4`` (the authors' code ran Table 2's change points; SPEC §2 n), a detector control
            (``stationary``, ``shifted``) or ``first_task``.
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
                "of claim (g), paper/REPRODUCTION.md)"
            )
        end = self._rows.total_steps
        if self.variant == "table4":
            cps, values = self._rows.segments["table4"]
        elif self.variant == "first_task":
            # The sizing check of a profile: the first task alone, for its window of the prolonged setting.
            table_cps, table_values = self._rows.segments["table4"]
            cps, values, end = table_cps[:1], table_values[:1], table_cps[1]
            self.total_steps = scale_time(end, self.time_scale)
        elif (env, self.variant) in _CONTROLS:
            cps, values = _control_segments(self._rows, self.variant)
        else:
            have = sorted({e for e, _ in _CONTROLS})
            raise ValueError(f"the {self.variant!r} control of the prolonged setting is defined for "
                             f"{', '.join(have)} only; got env {env!r}")
        phases = tuple(
            Phase(a, b, self.test_values.index(v))
            for a, b, v in zip(cps, cps[1:] + (end,), values, strict=True)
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
        cps, values = self._rows.segments[self.variant]
        self._init_segments(cps, values, _frequent_phases(self._rows, self.variant))


class SineSchedule(Schedule):
    """Every-timestep sine setting (Table 3 with the in-range formula; SPEC §2 l, §4.5).

    value(t) = min + (sin(f·t) + 1)/2 · (max − min), f = ``sine_freq`` / ``time_scale``. It starts at the
    midpoint of Table 3's ``min_and_max_values`` and stays inside [min, max] (the paper's printed formula
    min + sin(f·t)·(max − min) would leave the range). The hidden task id is the nearest of the three
    test values (Table 3's ``test_values``: min, mid, max), exact ties to the lower index (SPEC §2 dd).

    The schedule has no change points, windows or phases (empty tuples); ``snapshot_times`` is (0, T).

    Args:
        env: ``pendulum`` or ``hopper``.
        sine_freq: f in radians per paper-time step (``None``: Table 3's ``sine_freq`` row, the paper's
            factor; the authors' latest code used 4e-5 for Pendulum and 2e-5 for Hopper).
        time_scale: factor on T; the frequency is divided by it so the number of periods is unchanged.

    Raises:
        ValueError: an env without this setting, a non-positive or non-finite sine_freq, a bad time_scale.
    """

    setting = "sine"

    def __init__(self, env: str, sine_freq: float | None = None, *, variant: str = "table4",
                 time_scale: float = 1.0) -> None:
        super().__init__(env, variant=variant, time_scale=time_scale)
        table_freq, (lo, hi) = _present(self._rows.sine_freq), _present(self._rows.sine_range)
        if sine_freq is None:
            sine_freq = table_freq
        if self.variant != "table4":
            raise ValueError(
                f"schedule_variant={variant!r} exists only for the frequent setting; the sine setting has "
                "'table4' only (the code's other frequencies are selected with sine_freq, SPEC §2 l)"
            )
        if (
            not is_real(sine_freq)
            or not math.isfinite(float(sine_freq))
            or float(sine_freq) <= 0.0
        ):
            raise ValueError(f"sine_freq must be a finite real number > 0 (Table 3: {table_freq!r}); got {sine_freq!r}")
        self.sine_freq: float = float(sine_freq)
        #: Effective angular frequency per (scaled) env step.
        self.freq: float = self.sine_freq / self.time_scale
        self.min_value: float = lo
        self.max_value: float = hi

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
        sine_freq: sine setting only (``None`` = Table 3's ``sine_freq``); passing it for another setting is
            an error.
        time_scale: factor on every time, in (0, 1].

    Raises:
        ValueError: any invalid argument, with the allowed values.
    """
    check_env_setting(env, setting)
    if setting == "sine":
        return SineSchedule(env, sine_freq,
                            variant=schedule_variant, time_scale=time_scale)
    if sine_freq is not None:
        raise ValueError(f"sine_freq applies to the sine setting only; got sine_freq={sine_freq!r} for {setting!r}")
    if setting == "prolonged":
        return ProlongedSchedule(env, variant=schedule_variant, time_scale=time_scale)
    return FrequentSchedule(env, schedule_variant, time_scale=time_scale)
