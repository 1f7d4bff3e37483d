"""Reading one section of a hyper-parameter table: the schedule rows of one (env, setting), checked.

:func:`_read_section` turns a section of ``paper/hyperparams/*.toml`` into :class:`ScheduleRows` and raises
:class:`TableError`, naming the file, the section and the row, for a row that is missing or malformed;
:func:`_load` and :func:`_stamp` read a file and the version a cached read belongs to. Which files exist and
which files exist is :mod:`curiosity_replay.tasks.schedules`' to say; :func:`_check_agreement` checks
that their sections agree with each other.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple, TypeVar

from curiosity_replay import paths
from curiosity_replay.validation import is_int, is_real

__all__ = ["ScheduleRows", "TableError"]

_T = TypeVar("_T")

#: The symbol of each changed variable in the task names (``l=1.0``, ``p=0.75``): the paper's notation of
#: the formulas (Table 3), not a row. ``task`` (Meta-World) names its tasks by the table's ``task_names``.
_PARAM_SYMBOLS: dict[str, str] = {"length": "l", "power": "p"}
_PARAM_NAMES_KNOWN: tuple[str, ...] = (*_PARAM_SYMBOLS, "task")


class TableError(ValueError):
    """A schedule row of a hyper-parameter table is missing or malformed; the message names the file, the
    section and the row, and says what the row must hold."""


class ScheduleRows(NamedTuple):
    """The schedule rows of one (env, setting) section of its hyper-parameter table, checked.

    Attributes:
        env, setting: the section and the setting of its file.
        path: the TOML file read.
        total_steps: row ``total_no_steps``, T in env steps (warm-up included).
        param_name: row ``environment_variable_changed``: ``length``, ``power`` or ``task``.
        test_values: the three test tasks, ascending (min, mid, max; SPEC §4.7): Table 3's ``test_values``
            row, else the distinct values of ``changed_variable_value``.
        segments: variant -> (change points, values), from ``variable_changed_at`` / ``changed_variable_value``:
            ``table4`` (the section's rows) and, for the frequent setting, ``as_run`` (``[<env>.as_run]``);
            empty for the sine setting. Values are floats, Meta-World's task indices ints.
        sine_freq: row ``sine_freq`` (sine setting; else ``None``).
        sine_range: row ``min_and_max_values`` as (min, max) (sine setting; else ``None``).
        task_names: row ``task_names`` (Meta-World; else ``None``).
        episode_steps: row ``max_steps_per_episode``, the episode time limit in env steps.
    """

    env: str
    setting: str
    path: Path
    total_steps: int
    param_name: str
    test_values: tuple[Any, ...]
    segments: Mapping[str, tuple[tuple[int, ...], tuple[Any, ...]]]
    sine_freq: float | None
    sine_range: tuple[float, float] | None
    task_names: tuple[str, ...] | None
    episode_steps: int


def _is_finite_real(x: Any) -> bool:
    """A finite real number (Python or numpy, not a bool): :func:`~curiosity_replay.validation.is_real`, finite."""
    return is_real(x) and math.isfinite(x)


def _row(table: Mapping[str, Any], row: str, where: str) -> Any:
    if row not in table:
        raise TableError(f"{where}: missing row {row!r}; the schedule of this section is read from it")
    return table[row]


def _bad(where: str, row: str, value: Any, must: str) -> TableError:
    return TableError(f"{where}: {row} = {value!r}: {must}")


def _reals(table: Mapping[str, Any], row: str, where: str) -> tuple[float, ...]:
    value = _row(table, row, where)
    if not isinstance(value, list) or not value or not all(_is_finite_real(v) for v in value):
        raise _bad(where, row, value, "must be a non-empty list of finite numbers")
    return tuple(float(v) for v in value)


def _segments(table: Mapping[str, Any], where: str, total: int,
              task_indices: bool) -> tuple[tuple[int, ...], tuple[Any, ...]]:
    """(change points, values) of rows ``variable_changed_at`` / ``changed_variable_value``, checked."""
    cps = _row(table, "variable_changed_at", where)
    if (not isinstance(cps, list) or not cps or not all(is_int(c) for c in cps) or cps[0] != 0
            or any(b <= a for a, b in zip(cps, cps[1:], strict=False)) or cps[-1] >= total):
        raise _bad(where, "variable_changed_at", cps, f"must be strictly increasing integer env steps starting at 0, "
                   f"each below total_no_steps = {total}")
    values = _row(table, "changed_variable_value", where)
    if task_indices:
        ok = isinstance(values, list) and all(is_int(v) for v in values)
        vals: tuple[Any, ...] = tuple(int(v) for v in values) if ok else ()
        must = "must be a list of integer task indices into task_names, one per change point"
    else:
        ok = isinstance(values, list) and all(_is_finite_real(v) for v in values)
        vals = tuple(float(v) for v in values) if ok else ()
        must = "must be a list of finite numbers, one per change point"
    if not ok or len(vals) != len(cps):
        raise _bad(where, "changed_variable_value", values, f"{must} (variable_changed_at has {len(cps)})")
    return tuple(int(c) for c in cps), vals


def _sine_rows(sec: Mapping[str, Any], where: str) -> tuple[float, tuple[float, float], tuple[float, ...]]:
    """(sine_freq, (min, max), test values) of a Table 3 section, checked."""
    freq = _row(sec, "sine_freq", where)
    if not _is_finite_real(freq) or freq <= 0:
        raise _bad(where, "sine_freq", freq, "must be a finite number > 0 (radians per env step)")
    rng = _reals(sec, "min_and_max_values", where)
    if len(rng) != 2 or not rng[0] < rng[1]:
        raise _bad(where, "min_and_max_values", sec["min_and_max_values"], "must be [min, max] with min < max")
    tests = _reals(sec, "test_values", where)
    if len(tests) != 3 or not tests[0] < tests[1] < tests[2] or (tests[0], tests[2]) != rng:
        raise _bad(where, "test_values", sec["test_values"], f"must be [min, mid, max] of min_and_max_values = "
                   f"{list(rng)} (min < mid < max)")
    return float(freq), (rng[0], rng[1]), tests


def _read_section(path: Path, data: Mapping[str, Any], env: str, setting: str) -> ScheduleRows:
    """The schedule rows of section ``[env]`` of ``data`` (read from ``path``), checked."""
    where = f"{path} [{env}]"
    sec = data.get(env)
    if not isinstance(sec, dict):
        raise TableError(f"{path}: missing section [{env}] (the {env} {setting} schedule is read from it)")
    param = _row(sec, "environment_variable_changed", where)
    if param not in _PARAM_NAMES_KNOWN:
        raise _bad(where, "environment_variable_changed", param,
                   f"must be one of {', '.join(_PARAM_NAMES_KNOWN)} (what this project's environments change)")
    total = _row(sec, "total_no_steps", where)
    if not is_int(total) or total < 1:
        raise _bad(where, "total_no_steps", total, "must be an integer number of env steps >= 1")
    total = int(total)
    freq = rng = None
    segments: dict[str, tuple[tuple[int, ...], tuple[Any, ...]]] = {}
    if setting == "sine":
        freq, rng, tests = _sine_rows(sec, where)
    else:
        segments["table4"] = _segments(sec, where, total, param == "task")
        tests = tuple(sorted(set(segments["table4"][1])))
        if setting == "frequent":
            sub = _row(sec, "as_run", where)
            if not isinstance(sub, dict):
                raise _bad(where, "as_run", sub, f"must be a table [{env}.as_run] of the segments the authors ran")
            segments["as_run"] = _segments(sub, f"{path} [{env}.as_run]", total, param == "task")
            if set(segments["as_run"][1]) != set(tests):
                raise TableError(f"{path} [{env}.as_run]: changed_variable_value visits "
                                 f"{sorted(set(segments['as_run'][1]))}, [{env}] visits {list(tests)}: both "
                                 "variants must visit the same three tasks")
    if len(tests) != 3:
        raise TableError(f"{where}: the schedule visits {len(tests)} distinct values {list(tests)}; the paper's "
                         "settings have three test tasks (min, mid, max; SPEC §4.7)")
    names = _task_names(sec, where, param, tests)
    episode = _row(sec, "max_steps_per_episode", where)
    if not is_int(episode) or episode < 1:
        raise _bad(where, "max_steps_per_episode", episode, "must be an integer number of env steps >= 1")
    episode = int(episode)
    return ScheduleRows(env, setting, path, total, param, tests, MappingProxyType(segments), freq, rng, names,
                        episode)


def _task_names(sec: Mapping[str, Any], where: str, param: str, tests: tuple[Any, ...]) -> tuple[str, ...] | None:
    if param != "task":
        return None
    names = _row(sec, "task_names", where)
    if (not isinstance(names, list) or not all(isinstance(n, str) and n for n in names)
            or tuple(range(len(names))) != tests):
        raise _bad(where, "task_names", names, f"must list one task name per task index {list(tests)}")
    return tuple(names)


def _load(path: Path, stamp: tuple[int, int] | None, names: Sequence[str]) -> dict[str, Any]:
    """The TOML of ``path`` (``stamp`` ``None``: it is missing); ``names``: every table file, for the message."""
    if stamp is None:
        raise TableError(f"{path}: file not found; the schedules are read from paper/hyperparams/ "
                         f"({', '.join(names)}); set {paths.PAPER_DIR_ENV} "
                         "(or pass --paper-dir) to a directory that has them")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise TableError(f"{path}: not valid TOML ({e})") from None


def _stamp(path: Path) -> tuple[int, int] | None:
    """(mtime in ns, size) of a file, or None when it is missing: the version a cached read belongs to."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return st.st_mtime_ns, st.st_size


def _check_agreement(out: Mapping[tuple[str, str], ScheduleRows], settings_by_env: Mapping[str, Sequence[str]],
                     results_segments: Mapping[str, tuple[int, ...]]) -> None:
    """The sections of ``out`` agree: every table of an env names the same tasks, and each frequent section has
    the segments the results tables report as phases (``results_segments``)."""
    for env, settings in settings_by_env.items():
        first, *others = (out[(env, s)] for s in settings)
        for rows in others:
            for what in ("param_name", "test_values", "episode_steps"):
                if getattr(rows, what) != getattr(first, what):
                    raise TableError(
                        f"{rows.path} [{env}] and {first.path} [{env}] disagree on the {what.replace('_', ' ')} "
                        f"({getattr(rows, what)!r} vs {getattr(first, what)!r}): every table of an env describes "
                        "the same three tasks (the environments map a value to its task id through them)"
                    )
    for env, segs in results_segments.items():
        for variant, (cps, _) in out[(env, "frequent")].segments.items():
            if max(segs) >= len(cps):
                raise TableError(f"{out[(env, 'frequent')].path}: the {variant} segments of [{env}] are "
                                 f"{len(cps)}; the results tables report segments {segs} as phases")


def _present(value: _T | None) -> _T:
    """``value``, which the section's setting guarantees (the sine rows of Table 3, Meta-World's task names)."""
    if value is None:
        raise AssertionError("a row that _read_section requires for this setting was not read")
    return value
