"""The two kinds of file a configuration is read from: the paper's hyper-parameter tables and the profiles.

:data:`TABLE_ROWS` maps every row label of ``paper/hyperparams/*.toml`` to the :class:`RunConfig
<curiosity_replay.experiments.config.RunConfig>` field it sets (the one table between the two vocabularies);
:func:`_paper_layer` reads the (env, setting) section of its table through it. A profile overlay and the
overrides use the field names, the ``group.field`` keys and the SPEC §2 aliases of :data:`ALIASES`
(:func:`allowed_keys` lists them all); :func:`_profile_layers` and :func:`_flatten` read them. Every unknown
or missing key is a :class:`~curiosity_replay.experiments.config_fields.ConfigError` that names the file,
the key and the allowed keys.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

from curiosity_replay.experiments.config_fields import ConfigError
from curiosity_replay.tasks.schedules import (
    ENVS,
    HYPERPARAM_FILES,
    SETTINGS,
    SETTINGS_BY_ENV,
    schedule_rows,
)
from curiosity_replay.tasks.table_rows import TableError

__all__ = ["ALIASES", "TABLE_ROWS", "TableRow", "allowed_keys"]

# Keys an overlay / override may set: plain fields, group fields, scale keys.
_SCALAR_KEYS: tuple[str, ...] = (
    "buffer_size", "fifo_frac", "batch_size", "action_limit", "timeout_terminal", "warmup_steps",
    "eval_interval", "eval_episodes", "episode_steps", "max_subreservoirs", "schedule_variant", "sine_freq",
    "time_scale", "buffer_scale",
)
_GROUP_KEYS: dict[str, tuple[str, ...]] = {
    "sac": ("lr", "gamma", "tau", "hidden", "update"),
    "detector": ("n", "k", "m", "kind", "arl", "task_similarity"),
    "curiosity": ("members", "weights", "fifo_frac", "feed", "train_zero_weight_heads", "log_for_all"),
    "mtr": ("variant", "n_sub", "beta", "no_waste"),
}
#: The SPEC §2 flag names that profiles and overrides accept besides the RunConfig field names: exactly the
#: ones paper/DEVIATIONS.md documents as aliases (tests/test_config.py checks that each is named there).
ALIASES: dict[str, tuple[str, ...]] = {
    "curiosity_feed": ("curiosity", "feed"),
    "curiosity_fifo_frac": ("curiosity", "fifo_frac"),
    "n_cur_networks": ("curiosity", "members"),
    "cur_weights": ("curiosity", "weights"),
    "log_curiosity_for_all": ("curiosity", "log_for_all"),
    "mtr_variant": ("mtr", "variant"),
    "mtr_subbuffers": ("mtr", "n_sub"),
    "mtr_beta": ("mtr", "beta"),
    "mtr_no_waste": ("mtr", "no_waste"),
}

# Fields derived from the schedule: never set directly.
_DERIVED_KEYS: tuple[str, ...] = (
    "env", "setting", "profile", "total_steps", "test_values", "change_points", "values", "phases",
    "snapshot_times",
)


class TableRow(NamedTuple):
    """One row label of the hyper-parameter tables (``paper/hyperparams/*.toml``).

    Attributes:
        field: the RunConfig field the row sets (``("detector",)``: the triple n, k, m); ``None`` for the
            rows that are no field: the schedule rows, read by :mod:`curiosity_replay.tasks.schedules`, and
            ``base_algorithm``, checked.
        printed: the paper's Appendix B prints the row (the other rows are SPEC decisions the files add,
            each citing its SPEC row in a comment); shown by :func:`hyperparameter_table`.
    """

    field: tuple[str, ...] | None
    printed: bool


#: Every row label of the hyper-parameter tables, in the files' order, with the field it sets: the one
#: mapping between the tables' vocabulary and RunConfig's (profiles and overrides use field names).
TABLE_ROWS: dict[str, TableRow] = {
    # Appendix B's rows (Tables 2-4; the Meta-World file uses Table 2's layout).
    "max_steps_per_episode": TableRow(("episode_steps",), True),
    "environment_variable_changed": TableRow(None, True),
    "variable_changed_at": TableRow(None, True),
    "changed_variable_value": TableRow(None, True),
    "task_names": TableRow(None, True),
    "sine_freq": TableRow(("sine_freq",), True),
    "min_and_max_values": TableRow(None, True),
    "test_values": TableRow(None, True),
    "base_algorithm": TableRow(None, True),
    "batch_size": TableRow(("batch_size",), True),
    "fifo_fraction": TableRow(("fifo_frac",), True),
    "hidden_layer": TableRow(("sac", "hidden"), True),
    "total_no_steps": TableRow(None, True),
    "total_buffer_size": TableRow(("buffer_size",), True),
    "no_of_curiosity_networks": TableRow(("curiosity", "members"), True),
    "forward_inverse_reward_curiosity_weights": TableRow(("curiosity", "weights"), True),
    "n_k_m": TableRow(("detector",), True),  # Table 2
    "n_l_m": TableRow(("detector",), True),  # Tables 3 and 4 print "n, l, m": l is Table 2's k (SPEC §8.7)
    "as_run": TableRow(None, True),  # [<env>.as_run] of Table 4: the segments the authors ran (schedules)
    # What every run also needs but the paper does not print (SPEC §2, §3.10).
    "sac_lr": TableRow(("sac", "lr"), False),
    "sac_gamma": TableRow(("sac", "gamma"), False),
    "sac_tau": TableRow(("sac", "tau"), False),
    "action_limit": TableRow(("action_limit",), False),
    "warmup_steps": TableRow(("warmup_steps",), False),
    "eval_interval": TableRow(("eval_interval",), False),
    "eval_episodes": TableRow(("eval_episodes",), False),
    "timeout_terminal": TableRow(("timeout_terminal",), False),
    "curiosity_fifo_frac": TableRow(("curiosity", "fifo_frac"), False),
    "curiosity_feed": TableRow(("curiosity", "feed"), False),
    "train_zero_weight_heads": TableRow(("curiosity", "train_zero_weight_heads"), False),
    "log_curiosity_for_all": TableRow(("curiosity", "log_for_all"), False),
    "mtr_variant": TableRow(("mtr", "variant"), False),
    "mtr_subbuffers": TableRow(("mtr", "n_sub"), False),
    "mtr_beta": TableRow(("mtr", "beta"), False),
    "mtr_no_waste": TableRow(("mtr", "no_waste"), False),
    "schedule_variant": TableRow(("schedule_variant",), False),
}
#: The rows only some sections have (the rest of :data:`TABLE_ROWS` is in every section).
_SETTING_ROWS: dict[str, tuple[str, ...]] = {
    "prolonged": ("variable_changed_at", "changed_variable_value", "n_k_m"),
    "frequent": ("variable_changed_at", "changed_variable_value", "n_l_m", "as_run"),
    "sine": ("sine_freq", "min_and_max_values", "test_values", "n_l_m"),
}
_ENV_ROWS: dict[str, tuple[str, ...]] = {"metaworld": ("task_names",)}
#: The rows of a ``[<env>.as_run]`` table.
_AS_RUN_ROWS: tuple[str, ...] = ("variable_changed_at", "changed_variable_value")
#: The only base algorithm this project implements (Tables 2-4 print "SAC" for every run).
_BASE_ALGORITHM = "SAC"


def _load_toml(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None


def allowed_keys() -> tuple[str, ...]:
    """Every key a profile or ``overrides`` may set (fields, ``group.field``, SPEC aliases, scales)."""
    keys = [*_SCALAR_KEYS, *(f"{g}.{k}" for g, ks in _GROUP_KEYS.items() for k in ks), *ALIASES]
    return tuple(sorted(keys))


def _required_rows(env: str, setting: str) -> tuple[str, ...]:
    """The rows of the [env] section of the setting's table: every row of :data:`TABLE_ROWS` but the ones of
    other settings and envs, in :data:`TABLE_ROWS`' order."""
    special = {r for rows in (*_SETTING_ROWS.values(), *_ENV_ROWS.values()) for r in rows}
    own = {*_SETTING_ROWS[setting], *_ENV_ROWS.get(env, ())}
    return tuple(r for r in TABLE_ROWS if r not in special or r in own)


def _paper_layer(hyperparams: Path, env: str, setting: str) -> tuple[dict[tuple[str, ...], Any], str]:
    """The (env, setting) section of its hyper-parameter file in ``hyperparams`` as {config path: value}, checked."""
    fname = HYPERPARAM_FILES[(env, setting)]
    path = hyperparams / fname
    data = _load_toml(path)
    file_envs = [e for (e, s) in HYPERPARAM_FILES if HYPERPARAM_FILES[(e, s)] == fname]
    for key, sec in data.items():
        if key not in file_envs:
            raise ConfigError(f"{path}: unknown section or key {key!r}; this file has the sections "
                              f"{', '.join(f'[{e}]' for e in file_envs)}")
        if not isinstance(sec, dict):
            raise ConfigError(f"{path}: [{key}] must be a table")
        required = _required_rows(key, setting)
        for row in sec:
            if row not in required:
                raise ConfigError(f"{path}: unknown key {row!r} in [{key}]; allowed keys: {', '.join(required)}")
        for row in required:
            if row not in sec:
                raise ConfigError(f"{path}: missing key {row!r} in [{key}]; required keys: {', '.join(required)}")
    if env not in data:
        raise ConfigError(f"{path}: missing section [{env}]")
    sec = data[env]
    where = f"{path} [{env}]"

    out: dict[tuple[str, ...], Any] = {}
    for row in _required_rows(env, setting):
        field = TABLE_ROWS[row].field
        if field == ("detector",):
            nkm = sec[row]
            if not isinstance(nkm, list) or len(nkm) != 3:
                raise ConfigError(f"{where}: {row} must be a list [n, k, m]; got {nkm!r}")
            out[("detector", "n")], out[("detector", "k")], out[("detector", "m")] = nkm
        elif field is not None:
            out[field] = sec[row]

    if sec["base_algorithm"] != _BASE_ALGORITHM:
        raise ConfigError(f"{where}: base_algorithm = {sec['base_algorithm']!r}: this project implements "
                          f"{_BASE_ALGORITHM!r} only (paper §3.4)")
    if setting == "frequent":
        sub = sec["as_run"]
        at = f"{path} [{env}.as_run]"
        if not isinstance(sub, dict):
            raise ConfigError(f"{at}: must be a table")
        for row in sub:
            if row not in _AS_RUN_ROWS:
                raise ConfigError(f"{at}: unknown key {row!r}; allowed keys: {', '.join(_AS_RUN_ROWS)}")
        for row in _AS_RUN_ROWS:
            if row not in sub:
                raise ConfigError(f"{at}: missing key {row!r}; required keys: {', '.join(_AS_RUN_ROWS)}")
    # The schedule rows are the schedules module's to read and check (it caches them); reading them here
    # names a malformed row before the schedule is built.
    try:
        schedule_rows(env, setting)
    except TableError as e:
        raise ConfigError(str(e)) from None
    return out, where


# --------------------------------------------------------------------------------------------------
# Overlays
# --------------------------------------------------------------------------------------------------


def _key_error(source: str, key: str, section: str | None, extra: str = "") -> ConfigError:
    at = f" in [{section}]" if section else ""
    return ConfigError(f"{source}: unknown key {key!r}{at}; allowed keys: {', '.join(allowed_keys())}{extra}")


def _flatten(mapping: Mapping[str, Any], source: str, section: str | None, *, dotted: bool = False,
             extra: str = "") -> dict[tuple[str, ...], Any]:
    """Field keys of one overlay level -> {config path: value}; unknown keys raise with the allowed ones."""
    out: dict[tuple[str, ...], Any] = {}
    for key, value in mapping.items():
        if not isinstance(key, str):
            raise ConfigError(f"{source}: keys must be strings; got {key!r}")
        if dotted and "." in key:
            group, _, sub = key.partition(".")
            if group not in _GROUP_KEYS or sub not in _GROUP_KEYS[group]:
                raise _key_error(source, key, section, extra)
            out[(group, sub)] = value
        elif key in _GROUP_KEYS:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{source}: {key!r} must be a table of {', '.join(_GROUP_KEYS[key])}; got {value!r}")
            for sub, v in value.items():
                if sub not in _GROUP_KEYS[key]:
                    raise _key_error(source, f"{key}.{sub}", section, extra)
                out[(key, sub)] = v
        elif key in ALIASES:
            out[ALIASES[key]] = value
        elif key in _SCALAR_KEYS:
            out[(key,)] = value
        elif key in _DERIVED_KEYS:
            raise ConfigError(
                f"{source}: {key!r} cannot be set: env, setting and profile are arguments of load_config, and "
                "total_steps, change_points, values, phases, test_values and snapshot_times follow from the "
                "schedule (set time_scale, schedule_variant or sine_freq instead)"
            )
        else:
            raise _key_error(source, key, section, extra)
    return out


def _profile_layers(path: Path, env: str, setting: str) -> list[tuple[dict[tuple[str, ...], Any], str]]:
    """The levels of a profile file that apply to (env, setting), in order; the whole file is checked."""
    data = _load_toml(path)
    top: dict[str, Any] = {}
    env_level: dict[tuple[str, ...], Any] = {}
    setting_level: dict[tuple[str, ...], Any] = {}
    sections = " and sections " + ", ".join(f"[{e}]" for e in ENVS) + ", [<env>.<setting>]"
    for key, value in data.items():
        if key not in ENVS:
            top[key] = value
            continue
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: [{key}] must be a table")
        plain: dict[str, Any] = {}
        for sub, v in value.items():
            if sub in SETTINGS:
                if sub not in SETTINGS_BY_ENV[key]:
                    raise ConfigError(f"{path}: section [{key}.{sub}]: the paper did not run the {sub!r} setting "
                                      f"for {key!r}; {key} has: {', '.join(SETTINGS_BY_ENV[key])}")
                if not isinstance(v, dict):
                    raise ConfigError(f"{path}: [{key}.{sub}] must be a table")
                flat = _flatten(v, str(path), f"{key}.{sub}")
                if key == env and sub == setting:
                    setting_level = flat
            else:
                plain[sub] = v
        flat_env = _flatten(plain, str(path), key, extra=f" and sections [{key}.<setting>]")
        if key == env:
            env_level = flat_env
    flat_top = _flatten(top, str(path), None, extra=sections)
    return [(flat_top, str(path)), (env_level, f"{path} [{env}]"),
            (setting_level, f"{path} [{env}.{setting}]")]

