"""Config: every (env, setting, profile) loads; SPEC §4.7 values; hash stability; overlays; every error path."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from curiosity_replay.algos.buffers import BUFFER_NAMES, make_buffer
from curiosity_replay.experiments import config_files as C
from curiosity_replay.experiments.config import (
    PAPER_DIR_ENV,
    RunConfig,
    available_profiles,
    hyperparameter_table,
    load_config,
    paper_dir,
)
from curiosity_replay.experiments.config_fields import ConfigError
from curiosity_replay.experiments.config_files import ALIASES, TABLE_ROWS, allowed_keys
from curiosity_replay.tasks.schedules import ENVS, SETTINGS_BY_ENV, scale_time
from helpers import push_stream

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "paper"
COMBOS = [(e, s) for e in ENVS for s in SETTINGS_BY_ENV[e]]
PROFILES = ("paper", "quick", "smoke")

# SPEC §4.7 (N, C_f, C_r, curiosity FIFO, MTR sub-buffer, (n, k, m), 1/m, episode length, T, test values)
SPEC_4_7 = {
    "pendulum": (20000, 1000, 19000, 6800, 6666, (600, 8000, 1.5), 0.667, 200, 150000, (1.0, 1.4, 1.8)),
    "hopper": (50000, 2500, 47500, 17000, 16666, (500, 30000, 2.5), 0.4, 1000, 400000, (0.75, 4.75, 8.75)),
    "walker2d": (100000, 5000, 95000, 34000, 33333, (2000, 30000, 0.2), 5.0, 1000, 400000, (1.4, 7.4, 13.4)),
    "metaworld": (50000, 2500, 47500, 17000, 16666, (500, 30000, 2.5), 0.4, 500, 200000, (0, 1, 2)),
}
# Tables 2-4 "No of Curiosity Networks" and weights (Meta-World assumed as Hopper, SPEC §2 j)
CURIOSITY = {
    ("pendulum", "prolonged"): (3, (0, 1, 0)), ("hopper", "prolonged"): (3, (0, 1, 0)),
    ("walker2d", "prolonged"): (1, (0, 1, 0.05)), ("metaworld", "prolonged"): (3, (0, 1, 0)),
    ("pendulum", "sine"): (1, (0, 1, 0)), ("hopper", "sine"): (1, (0, 1, 0)),
    ("pendulum", "frequent"): (1, (0, 1, 0)), ("hopper", "frequent"): (1, (0, 1, 0)),
}


@pytest.fixture
def paper_copy(tmp_path, monkeypatch):
    """A writable copy of paper/ selected through $CURIOSITY_REPLAY_PAPER_DIR."""
    dst = tmp_path / "paper"
    shutil.copytree(PAPER / "hyperparams", dst / "hyperparams")
    shutil.copytree(PAPER / "profiles", dst / "profiles")
    monkeypatch.setenv(PAPER_DIR_ENV, str(dst))
    return dst


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))


# ---------------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize(("env", "setting"), COMBOS)
def test_every_run_the_paper_made_loads_under_every_profile(env, setting, profile):
    cfg = load_config(env, setting, profile)
    assert (cfg.env, cfg.setting, cfg.profile) == (env, setting, profile)
    sched = cfg.schedule
    assert sched.total_steps == cfg.total_steps
    assert sched.change_points == cfg.change_points and sched.values == cfg.values
    assert sched.test_values == cfg.test_values and sched.snapshot_times == cfg.snapshot_times
    assert sched.value(0) == (cfg.values[0] if cfg.values else cfg.test_values[1])
    assert 0 <= sched.task_id(cfg.total_steps - 1) <= 2
    assert cfg.eval_times[0] == 0 and cfg.eval_times[-1] == cfg.total_steps
    assert 1 <= cfg.front_size and cfg.batch_size <= cfg.buffer_size
    assert len(cfg.config_hash()) == 16 and int(cfg.config_hash(), 16) >= 0


def test_available_profiles():
    assert available_profiles() == ("paper", "quick", "smoke")


@pytest.mark.parametrize("env", ENVS)
def test_paper_values_of_spec_4_7(env):
    n, cf, cr, cur_fifo, mtr_sub, nkm, thr, ep, total, tests = SPEC_4_7[env]
    for setting in SETTINGS_BY_ENV[env]:
        cfg = load_config(env, setting)
        assert cfg.buffer_size == n and cfg.front_size == cf and cfg.long_term_size == cr
        assert cfg.curiosity_fifo_size == cur_fifo
        assert cfg.buffer_size // cfg.mtr.n_sub == mtr_sub and cfg.mtr_max_size == 3 * mtr_sub
        assert (cfg.detector.n, cfg.detector.k, cfg.detector.m) == nkm
        assert cfg.detector.std_threshold == pytest.approx(thr, abs=5e-4)
        assert cfg.episode_steps == ep and cfg.total_steps == total and cfg.test_values == tests
        members, weights = CURIOSITY[(env, setting)]
        assert cfg.curiosity.members == members and cfg.curiosity.weights == weights
        assert (cfg.curiosity.w_fwd, cfg.curiosity.w_inv, cfg.curiosity.w_rew) == weights
        assert len(cfg.eval_times) == {"pendulum": 76, "hopper": 201, "walker2d": 201, "metaworld": 101}[env]


@pytest.mark.parametrize(("env", "setting"), COMBOS)
def test_common_paper_settings(env, setting):
    cfg = load_config(env, setting)
    assert cfg.batch_size == 512 and cfg.batch_front_size == 25 and cfg.fifo_frac == 0.05
    assert cfg.sac == type(cfg.sac)(lr=3e-4, gamma=0.99, tau=0.005, hidden=(256, 256))
    assert cfg.action_limit == 1.0 and cfg.timeout_terminal is False
    assert cfg.warmup_steps == 1024 and cfg.eval_interval == 2000 and cfg.eval_episodes == 10
    assert cfg.curiosity.fifo_frac == 0.34 and cfg.curiosity.feed == "evicted"
    assert cfg.curiosity.train_zero_weight_heads is False and cfg.curiosity.log_for_all is False
    assert cfg.curiosity.active_heads == (("w_inv", "w_rew") if env == "walker2d" else ("w_inv",))
    assert (cfg.mtr.variant, cfg.mtr.n_sub, cfg.mtr.beta, cfg.mtr.no_waste) == ("default", 3, 0.5, True)
    assert cfg.schedule_variant == "table4" and cfg.max_subreservoirs is None
    assert cfg.sine_freq == (1e-4 if setting == "sine" else None)
    assert cfg.time_scale == 1.0 and cfg.buffer_scale == 1.0
    assert cfg.snapshot_times == cfg.schedule.snapshot_times and cfg.phases == cfg.schedule.phases


def test_hyperparam_files_mirror_the_printed_rows():
    t2 = tomllib.loads((PAPER / "hyperparams" / "table2_prolonged.toml").read_text())
    assert [t2[e]["n_k_m"] for e in ("pendulum", "hopper", "walker2d")] == [
        [600, 8000, 1.5], [500, 30000, 2.5], [2000, 30000, 0.2]]
    assert [t2[e]["total_buffer_size"] for e in ("pendulum", "hopper", "walker2d")] == [20000, 50000, 100000]
    assert [t2[e]["no_of_curiosity_networks"] for e in ("pendulum", "hopper", "walker2d")] == [3, 3, 1]
    assert t2["walker2d"]["forward_inverse_reward_curiosity_weights"] == [0, 1, 0.05]
    t3 = tomllib.loads((PAPER / "hyperparams" / "table3_sine.toml").read_text())
    assert t3["pendulum"]["min_and_max_values"] == [1.0, 1.8] and t3["hopper"]["min_and_max_values"] == [0.75, 8.75]
    assert t3["pendulum"]["n_l_m"] == [600, 8000, 1.5] and t3["hopper"]["sine_freq"] == 1e-4
    t4_text = (PAPER / "hyperparams" / "table4_frequent.toml").read_text()
    # the print's duplicated 141 158 is kept in a comment next to the corrected row, with its SPEC row
    assert "141158, 141158, 146158]" in t4_text and "SPEC §2 m" in t4_text
    t4 = tomllib.loads(t4_text)
    assert t4["hopper"]["as_run"]["variable_changed_at"][2] == 111067
    for name in ("table2_prolonged", "table3_sine", "table4_frequent", "metaworld_prolonged"):
        assert (PAPER / "hyperparams" / f"{name}.toml").is_file()
    mw = (PAPER / "hyperparams" / "metaworld_prolonged.toml").read_text()
    assert mw.count("assumed") >= 5 and "SPEC §2 j" in mw


# ---------------------------------------------------------------------------------------------------
# Hash, serialisation, immutability
# ---------------------------------------------------------------------------------------------------


def _canonical_hash(d):
    return hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


def test_hash_is_sha256_of_the_canonical_json():
    cfg = load_config("hopper", "frequent")
    assert cfg.config_hash() == _canonical_hash(cfg.to_dict())


def test_hash_is_stable_across_fresh_processes():
    code = (
        "from curiosity_replay.experiments.config import load_config\n"
        "from curiosity_replay.tasks.schedules import ENVS, SETTINGS_BY_ENV\n"
        "for p in ('paper', 'quick', 'smoke'):\n"
        "    for e in ENVS:\n"
        "        for s in SETTINGS_BY_ENV[e]:\n"
        "            print(load_config(e, s, p, {'curiosity_feed': 'new', 'sac.lr': 1e-3}).config_hash())\n"
    )
    outs = []
    for seed in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": seed}
        run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                             timeout=120)
        outs.append(run.stdout.split())
    here = [load_config(e, s, p, {"curiosity_feed": "new", "sac.lr": 1e-3}).config_hash()
            for p in PROFILES for e in ENVS for s in SETTINGS_BY_ENV[e]]
    assert outs[0] == outs[1] == here
    assert len(set(here)) == len(here)  # every (profile, env, setting) differs


ONE_FIELD_CHANGES = [
    {"buffer_size": 20001}, {"fifo_frac": 0.1}, {"batch_size": 256}, {"action_limit": 2.0},
    {"timeout_terminal": True}, {"warmup_steps": 512}, {"eval_interval": 1000}, {"eval_episodes": 9},
    {"episode_steps": 100}, {"max_subreservoirs": 4}, {"schedule_variant": "as_run"},
    {"time_scale": 0.5, "eval_interval": 2500},
    {"buffer_scale": 0.5}, {"sac.lr": 1e-3}, {"sac.gamma": 0.98}, {"sac.tau": 0.01}, {"sac.hidden": [64, 64]},
    {"detector.n": 601}, {"detector.k": 8001}, {"detector.m": 1.6}, {"curiosity.members": 2},
    {"curiosity.weights": [0, 1, 0.1]}, {"curiosity.fifo_frac": 0.15}, {"curiosity.feed": "new"},
    {"curiosity.train_zero_weight_heads": True}, {"curiosity.log_for_all": True}, {"mtr.variant": "kaplanis"},
    {"mtr.n_sub": 5}, {"mtr.beta": 0.6}, {"mtr.no_waste": False},
]


def test_hash_changes_with_every_field():
    base = load_config("pendulum", "frequent")
    hashes = {base.config_hash()}
    touched = set()
    for change in ONE_FIELD_CHANGES:
        cfg = load_config("pendulum", "frequent", overrides=change)
        assert cfg != base
        hashes.add(cfg.config_hash())
        d0, d1 = base.to_dict(), cfg.to_dict()
        touched |= {k for k in d0 if d0[k] != d1[k]}
    hashes.add(load_config("pendulum", "sine").config_hash())
    hashes.add(load_config("pendulum", "sine", overrides={"sine_freq": 4e-5}).config_hash())
    hashes.add(load_config("pendulum", "frequent", "quick").config_hash())
    assert len(hashes) == len(ONE_FIELD_CHANGES) + 4
    # every field was changed except the identity ones and what only they change (sine_freq: see above)
    fields = {f.name for f in dataclasses.fields(RunConfig)}
    assert fields - touched == {"env", "setting", "profile", "sine_freq", "test_values", "values"}


def test_to_dict_is_json_and_round_trips():
    for env, setting in COMBOS:
        cfg = load_config(env, setting, "smoke", {"max_subreservoirs": 3})
        d = cfg.to_dict()
        assert json.loads(json.dumps(d)) == d
        assert set(d) == {f.name for f in dataclasses.fields(RunConfig)}
        back = RunConfig.from_dict(json.loads(json.dumps(d)))
        assert back == cfg and back.config_hash() == cfg.config_hash()
        assert back.schedule.change_points == cfg.schedule.change_points


def test_from_dict_rejects_bad_input():
    d = load_config("pendulum", "prolonged").to_dict()
    with pytest.raises(ValueError, match="unknown key 'extra'; allowed keys: env, setting"):
        RunConfig.from_dict({**d, "extra": 1})
    with pytest.raises(ValueError, match="missing key 'total_steps'"):
        RunConfig.from_dict({k: v for k, v in d.items() if k != "total_steps"})
    with pytest.raises(ValueError, match="unknown key 'q'"):
        RunConfig.from_dict({**d, "detector": {**d["detector"], "q": 1}})
    with pytest.raises(ValueError, match="total_steps=1000 disagrees with the pendulum prolonged schedule"):
        RunConfig.from_dict({**d, "total_steps": 1000})
    with pytest.raises(ValueError, match="change_points"):
        RunConfig.from_dict({**d, "change_points": [0, 20001, 120000]})


def test_config_is_frozen_and_hashable():
    cfg = load_config("hopper", "sine")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.buffer_size = 1  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.detector.k = 1  # type: ignore[misc]
    assert hash(cfg) == hash(load_config("hopper", "sine"))
    assert cfg == load_config("hopper", "sine")


# ---------------------------------------------------------------------------------------------------
# Overlays and overrides
# ---------------------------------------------------------------------------------------------------


def test_spec_flag_aliases_nested_and_dotted_overrides_agree():
    a = load_config("pendulum", "prolonged", overrides={"curiosity_feed": "new", "n_cur_networks": 1,
                                                         "cur_weights": [0, 1, 0], "mtr_no_waste": False})
    b = load_config("pendulum", "prolonged", overrides={"curiosity": {"feed": "new", "members": 1,
                                                                      "weights": [0, 1, 0]},
                                                        "mtr": {"no_waste": False}})
    c = load_config("pendulum", "prolonged", overrides={"curiosity.feed": "new", "curiosity.members": 1,
                                                        "curiosity.weights": [0, 1, 0], "mtr.no_waste": False})
    assert a == b == c
    assert a.curiosity.members == 1 and a.curiosity.feed == "new" and a.mtr.no_waste is False


def test_mtr_variant_selects_its_preset_and_explicit_values_win():
    k = load_config("hopper", "prolonged", overrides={"mtr_variant": "kaplanis"})
    assert (k.mtr.variant, k.mtr.n_sub, k.mtr.beta) == ("kaplanis", 20, 0.85)
    k5 = load_config("hopper", "prolonged", overrides={"mtr_variant": "kaplanis", "mtr_subbuffers": 5})
    assert (k5.mtr.n_sub, k5.mtr.beta) == (5, 0.85)


def test_every_alias_is_documented_and_names_its_field():
    """No alias beyond what paper/DEVIATIONS.md documents; each sets the same field as its field name."""
    deviations = (PAPER / "DEVIATIONS.md").read_text()
    values = {"feed": "new", "fifo_frac": 0.3, "members": 2, "weights": [0, 1, 0.5], "log_for_all": True,
              "variant": "kaplanis", "n_sub": 4, "beta": 0.7, "no_waste": False}
    for alias, field in ALIASES.items():
        assert f"`{alias}`" in deviations, f"alias {alias!r} is not documented in paper/DEVIATIONS.md"
        value = values[field[-1]]
        by_alias = load_config("hopper", "prolonged", overrides={alias: value})
        assert by_alias == load_config("hopper", "prolonged", overrides={".".join(field): value}), alias
    # a row label of the tables is not an override key unless DEVIATIONS.md documents it as an alias
    with pytest.raises(ValueError, match="unknown key 'train_zero_weight_heads'"):
        load_config("hopper", "prolonged", overrides={"train_zero_weight_heads": True})
    assert load_config("hopper", "prolonged", overrides={"curiosity.train_zero_weight_heads": True}).curiosity \
        .train_zero_weight_heads


def test_table_rows_is_the_one_map_from_row_labels_to_fields():
    seen: set[str] = set()
    for f in sorted((PAPER / "hyperparams").glob("*.toml")):
        for sec in tomllib.loads(f.read_text()).values():
            seen |= set(sec) | {k for v in sec.values() if isinstance(v, dict) for k in v}
    assert seen == set(TABLE_ROWS)
    fields = {(k,) for k in C._SCALAR_KEYS} | {(g, k) for g, ks in C._GROUP_KEYS.items() for k in ks}
    for row, spec in TABLE_ROWS.items():
        assert spec.field is None or spec.field == ("detector",) or spec.field in fields, row
    # every field a table sets is set by one row per section (n, k, m by one triple row)
    for env, setting in COMBOS:
        mapped = [TABLE_ROWS[r].field for r in C._required_rows(env, setting) if TABLE_ROWS[r].field]
        assert len(mapped) == len(set(mapped)), (env, setting)


def test_hyperparameter_table_reads_no_data_from_comments(paper_copy):
    before = hyperparameter_table("table4_frequent.toml")
    path = paper_copy / "hyperparams" / "table4_frequent.toml"
    path.write_text("\n".join(line for line in path.read_text().splitlines() if not line.lstrip().startswith("#")))
    after = hyperparameter_table("table4_frequent.toml")
    assert after.equals(before)
    assert set(after[~after["printed"]]["row"]) == {r for r, spec in TABLE_ROWS.items() if not spec.printed}
    edit(path, "batch_size = 512", "batch_size = 512\nbatch_sise = 512")
    with pytest.raises(ValueError, match=r"unknown key 'batch_sise' in \[pendulum\]"):
        hyperparameter_table("table4_frequent.toml")


def test_time_scale_scales_schedule_and_k_and_buffer_scale_scales_n():
    paper = load_config("hopper", "frequent")
    cfg = load_config("hopper", "frequent", overrides={"time_scale": 0.2, "buffer_scale": 0.2, "eval_interval": 4000})
    assert cfg.total_steps == 80_000
    assert cfg.change_points == tuple(scale_time(c, 0.2) for c in paper.change_points)
    assert cfg.snapshot_times == tuple(scale_time(c, 0.2) for c in paper.snapshot_times)
    assert cfg.phases == tuple((scale_time(a, 0.2), scale_time(b, 0.2), t) for a, b, t in paper.phases)
    assert cfg.detector.k == 6000 and cfg.detector.n == 500 and cfg.detector.m == 2.5
    assert cfg.buffer_size == 10_000 and cfg.front_size == 500
    # the paper's ratios survive: N / T, k / burst length, exposure shares
    assert cfg.buffer_size / cfg.total_steps == paper.buffer_size / paper.total_steps
    assert cfg.detector.k / 2500 == paper.detector.k / 12500
    assert np.allclose(np.array(cfg.schedule.exposure) / cfg.total_steps,
                       np.array(paper.schedule.exposure) / paper.total_steps, atol=1e-4)
    sine = load_config("pendulum", "sine", overrides={"time_scale": 0.5, "eval_interval": 2500})
    assert sine.schedule.freq == pytest.approx(2e-4) and sine.sine_freq == 1e-4


def test_explicit_fields_are_not_scaled():
    cfg = load_config("pendulum", "prolonged", overrides={"time_scale": 0.5, "buffer_scale": 0.5,
                                                          "buffer_size": 4000, "detector.k": 123,
                                                          "eval_interval": 2500})
    assert cfg.buffer_size == 4000 and cfg.detector.k == 123 and cfg.total_steps == 75_000


def test_quick_profile_says_what_it_cuts_and_keeps_windows_proportional():
    text = (PAPER / "profiles" / "quick.toml").read_text()
    assert "sizing runs" in text and "What it cuts" in text  # Hopper's, Walker2d's and Meta-World's scale is checked
    for env, setting in COMBOS:
        paper, quick = load_config(env, setting), load_config(env, setting, "quick")
        s = quick.time_scale
        assert quick.eval_episodes == 3
        assert quick.eval_interval == (1500 if env == "pendulum" else 5000)
        assert quick.change_points == tuple(scale_time(c, s) for c in paper.change_points)
        assert quick.buffer_size == scale_time(paper.buffer_size, s)  # buffer_scale == time_scale
        assert quick.detector.k == scale_time(paper.detector.k, s)
        assert quick.detector.n == paper.detector.n and quick.detector.m == paper.detector.m
        assert quick.batch_size == 512 and quick.sac == paper.sac
        if env == "pendulum":  # the authors' code ran 1 curiosity network (SPEC §2 k)
            assert quick.curiosity.members == 1 and quick.curiosity.weights == paper.curiosity.weights
        else:
            assert quick.curiosity == paper.curiosity
        assert s == {"pendulum": 0.3, "metaworld": 0.9, "walker2d": 1.0}.get(env, 0.5)  # the sizing runs
        if env == "pendulum" and setting == "prolonged":
            assert (quick.total_steps, quick.buffer_size, quick.change_points) == (45_000, 6_000, (0, 6_000, 36_000))


@pytest.mark.parametrize(("env", "setting"), COMBOS)
def test_smoke_profile_is_tiny_and_every_buffer_fits(env, setting):
    cfg = load_config(env, setting, "smoke")
    assert 300 <= cfg.total_steps <= 2000
    assert 1 <= cfg.eval_episodes <= 2
    assert cfg.front_size >= 1 and cfg.long_term_size >= cfg.batch_size
    assert cfg.batch_size <= cfg.buffer_size and cfg.batch_size <= cfg.mtr_max_size
    assert cfg.batch_front_size >= 1 and cfg.curiosity_fifo_size >= 1
    assert cfg.batch_size < cfg.total_steps and cfg.warmup_steps < cfg.total_steps  # updates and policy steps happen
    assert cfg.buffer_size < cfg.total_steps  # evictions happen
    assert cfg.total_steps - cfg.batch_size >= 1000  # >= 1 row of SAC diagnostics (every 1000 updates, SPEC §5.1)
    assert cfg.detector.n < cfg.total_steps - cfg.front_size  # the detector is tested
    widths = [b - a for a, b in cfg.schedule.windows]
    assert not widths or min(widths) >= 30  # bursts of 37-40 steps, the last dominant segment 31 / 33
    assert len(cfg.eval_times) >= 3
    # every buffer builds with these sizes and serves a full batch once the stream has filled it
    for name in BUFFER_NAMES:
        extra = {"oracle_boundaries": list(cfg.change_points[1:])} if name == "oracle" else {}
        buf = make_buffer(name, obs_dim=3, act_dim=1, seed=0, **cfg.buffer_kwargs(), **extra)
        push_stream(buf, 0, min(cfg.total_steps, 2 * cfg.buffer_size), chunk=100,
                    task_of=lambda i: cfg.schedule.task_ids(i),
                    curiosity=lambda i: np.abs(np.sin(i.astype(float))))
        assert len(buf.sample(cfg.batch_size).obs) == cfg.batch_size


def test_sac_kwargs_build_the_learner_config():
    pytest.importorskip("torch")
    from curiosity_replay.algos.sac import SACConfig

    cfg = load_config("pendulum", "prolonged", overrides={"action_limit": 2.0, "timeout_terminal": True})
    sc = SACConfig(**cfg.sac_kwargs())
    assert (sc.action_limit, sc.timeout_terminal, sc.hidden, sc.batch_size) == (2.0, True, (256, 256), 512)


def test_paper_dir_can_be_relocated(paper_copy):
    assert paper_dir() == paper_copy
    edit(paper_copy / "hyperparams" / "table2_prolonged.toml", "eval_episodes = 10", "eval_episodes = 7")
    assert load_config("pendulum", "prolonged").eval_episodes == 7
    assert load_config("hopper", "prolonged").eval_episodes == 10  # only the first section was edited


# ---------------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------------


def test_unknown_names_list_the_allowed_values():
    with pytest.raises(ValueError, match="env must be one of 'pendulum', 'hopper', 'walker2d', 'metaworld'; got 'ant'"):
        load_config("ant", "prolonged")
    with pytest.raises(ValueError, match="setting must be one of 'prolonged', 'frequent', 'sine'; got 'burst'"):
        load_config("pendulum", "burst")
    with pytest.raises(ValueError, match="unknown profile 'fast'; allowed: paper, quick, smoke"):
        load_config("pendulum", "prolonged", "fast")
    with pytest.raises(ValueError, match="unknown profile"):
        load_config("pendulum", "prolonged", "../paper/profiles/smoke")
    with pytest.raises(ValueError, match="profile must be a string"):
        load_config("pendulum", "prolonged", 3)  # type: ignore[arg-type]


@pytest.mark.parametrize(("env", "setting"), [("walker2d", "frequent"), ("walker2d", "sine"),
                                              ("metaworld", "frequent"), ("metaworld", "sine")])
def test_settings_the_paper_did_not_run(env, setting):
    with pytest.raises(ValueError, match=f"did not run the '{setting}' setting for '{env}'; {env} has: prolonged"):
        load_config(env, setting)


def test_unknown_override_key_names_the_key_and_the_allowed_keys():
    for key in ("bogus", "detector.q", "sac.lr2"):
        with pytest.raises(ConfigError) as e:
            load_config("pendulum", "prolonged", overrides={key: 1})
        msg = str(e.value)
        assert msg.startswith("overrides:") and repr(key) in msg and "allowed keys:" in msg
        assert "detector.k" in msg and "curiosity_feed" in msg
    with pytest.raises(ValueError, match=r"unknown key 'detector\.q'"):
        load_config("pendulum", "prolonged", overrides={"detector": {"q": 1}})
    assert "time_scale" in allowed_keys() and "mtr_subbuffers" in allowed_keys()


@pytest.mark.parametrize("key", ["total_steps", "change_points", "snapshot_times", "env", "profile"])
def test_derived_fields_cannot_be_overridden(key):
    with pytest.raises(ValueError, match=f"'{key}' cannot be set.*time_scale"):
        load_config("pendulum", "prolonged", overrides={key: 1})


def test_override_structure_errors():
    with pytest.raises(ValueError, match="overrides must be a dict"):
        load_config("pendulum", "prolonged", overrides=[("batch_size", 1)])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="env / setting sections belong in a profile file"):
        load_config("pendulum", "prolonged", overrides={"pendulum": {"batch_size": 64}})
    with pytest.raises(ValueError, match="'sac' must be a table of lr, gamma, tau, hidden"):
        load_config("pendulum", "prolonged", overrides={"sac": 3})


WRONG = [
    ({"batch_size": "512"}, r"batch_size must be an integer >= 1; got '512' \[batch_size from overrides\]"),
    ({"batch_size": True}, r"batch_size must be an integer >= 1; got True"),
    ({"batch_size": 512.0}, r"batch_size must be an integer >= 1; got 512.0"),
    ({"eval_episodes": 0}, r"eval_episodes must be an integer >= 1"),
    ({"fifo_frac": 1.0}, r"fifo_frac must be a finite number in \(0.0, 1.0\)"),
    ({"action_limit": -1}, r"action_limit must be a finite number"),
    ({"timeout_terminal": "no"}, r"timeout_terminal must be true or false"),
    ({"max_subreservoirs": 0}, r"max_subreservoirs must be an integer >= 1"),
    ({"sac.gamma": 1.5}, r"sac.gamma must be a finite number in \[0.0, 1.0\]"),
    ({"sac.hidden": []}, r"sac.hidden must list at least one layer"),
    ({"sac.hidden": 256}, r"sac.hidden must be a list"),
    ({"detector.m": 0}, r"detector.m must be a finite number"),
    ({"detector.n": 2.5}, r"detector.n must be an integer >= 1"),
    ({"curiosity.weights": [0, 1]}, r"curiosity.weights must be a list of 3 entries \(it has 2\); got \[0, 1\]"),
    ({"curiosity.weights": [0, 0, 0]}, r"must not all be 0"),
    ({"curiosity.feed": "old"}, r"curiosity.feed must be one of 'evicted', 'new'; got 'old'"),
    ({"mtr.variant": "x"}, r"mtr.variant must be one of 'default', 'kaplanis'"),
    ({"mtr.beta": 1.0}, r"mtr.beta must be a finite number in \(0.0, 1.0\)"),
    ({"schedule_variant": "table5"}, r"schedule_variant must be one of 'table4', 'as_run'.*; got 'table5'"),
    ({"schedule_variant": "as_run"}, r"exists only for the frequent setting"),
    ({"sine_freq": 4e-5}, r"sine_freq applies to the sine setting only.*\[sine_freq from overrides\]"),
    ({"time_scale": 0}, r"time_scale must be a finite number in \(0.0, 1.0\]; got 0 \[time_scale from overrides\]"),
    ({"time_scale": 2.0}, r"time_scale must be a finite number in \(0.0, 1.0\]"),
    ({"buffer_scale": "half"}, r"buffer_scale must be a finite number"),
    ({"time_scale": 1e-5}, r"maps the pendulum prolonged change points 0 and 20000 to steps 0 and 0"),
    ({"time_scale": 1e-4}, r"warmup_steps=1024 exceeds total_steps=15"),
    ({"batch_size": 40000}, r"batch_size=40000 exceeds buffer_size=20000.*\[batch_size from overrides\]"),
    ({"buffer_size": 10, "batch_size": 5}, r"FIFO front of 0 .* at least 20"),
    ({"buffer_size": 600, "mtr.n_sub": 400}, r"exceeds MTR's capacity"),
    ({"eval_interval": 7}, r"eval_interval=7 does not divide total_steps=150000.*e.g. 6 or 8"),
    ({"time_scale": 0.5}, r"eval_interval=2000 does not divide total_steps=75000.*e.g. 1875 or 2500"),
    ({"eval_interval": 200000}, r"eval_interval=200000 does not divide total_steps=150000;.*e.g. 150000 \("),
    ({"warmup_steps": 150001}, r"warmup_steps=150001 exceeds total_steps=150000"),
]


@pytest.mark.parametrize(("override", "pattern"), WRONG)
def test_wrong_values_raise_with_the_field_its_source_and_the_allowed_values(override, pattern):
    with pytest.raises(ValueError, match=pattern):
        load_config("pendulum", "prolonged", overrides=override)


def test_sine_setting_needs_a_valid_frequency():
    with pytest.raises(ValueError, match=r"sine_freq must be a finite real number > 0 \(Table 3: 0.0001\); got -1.0"):
        load_config("hopper", "sine", overrides={"sine_freq": -1.0})
    with pytest.raises(ValueError, match="sine_freq must be set for the sine setting"):
        load_config("hopper", "sine", overrides={"sine_freq": None})


def test_metaworld_change_points_must_fall_on_episode_boundaries():
    with pytest.raises(ValueError, match=r"change points \[15050, 45150\] are not multiples of episode_steps=500"):
        load_config("metaworld", "prolonged", overrides={"time_scale": 0.301, "eval_interval": 301 * 4})
    assert load_config("metaworld", "prolonged", overrides={"time_scale": 0.3, "eval_interval": 3000}).change_points \
        == (0, 15000, 45000)


def test_unknown_key_in_a_hyperparam_file_names_file_key_and_allowed(paper_copy):
    path = paper_copy / "hyperparams" / "table4_frequent.toml"
    edit(path, "batch_size = 512", "batch_size = 512\nbatch_sise = 512")
    with pytest.raises(ValueError) as e:
        load_config("hopper", "frequent")  # the typo is in [pendulum]: the whole file is checked
    msg = str(e.value)
    assert str(path) in msg and "'batch_sise'" in msg and "[pendulum]" in msg
    assert "allowed keys:" in msg and "batch_size" in msg and "n_l_m" in msg


def test_missing_key_in_a_hyperparam_file(paper_copy):
    path = paper_copy / "hyperparams" / "table2_prolonged.toml"
    edit(path, "total_buffer_size = 100000\n", "")
    with pytest.raises(ValueError, match=r"table2_prolonged.toml: missing key 'total_buffer_size' in \[walker2d\]"):
        load_config("pendulum", "prolonged")


def test_unknown_section_and_bad_rows_in_a_hyperparam_file(paper_copy):
    path = paper_copy / "hyperparams" / "table3_sine.toml"
    path.write_text(path.read_text() + "\n[walker2d]\nbatch_size = 1\n")
    with pytest.raises(ValueError,
                       match=r"table3_sine.toml: unknown section or key 'walker2d'.*\[pendulum\], \[hopper\]"):
        load_config("pendulum", "sine")


@pytest.mark.parametrize(("file", "old", "new", "pattern"), [
    # the schedule rows are read (and checked) by curiosity_replay.tasks.schedules; its message reaches here
    ("table4_frequent.toml", "118155, 123155, 141158, 146158]", "118155, 123155, 141158, 141158, 146158]",
     r"table4_frequent.toml \[pendulum\]: variable_changed_at = .*must be strictly increasing"),
    ("table4_frequent.toml", "0, 86067, 111067,", "0, 86067, 1110670,", r"\[hopper.as_run\]: variable_changed_at"),
    ("table2_prolonged.toml", "total_no_steps = 150000", "total_no_steps = 30000",
     r"\[pendulum\]: variable_changed_at = \[0, 20000, 120000\]: .* below total_no_steps = 30000"),
    ("table3_sine.toml", "min_and_max_values = [1.0, 1.8]", "min_and_max_values = [1.8, 1.0]",
     r"min_and_max_values = \[1.8, 1.0\]: must be \[min, max\]"),
    ("metaworld_prolonged.toml", '"reach-v3", ', "", r"task_names = .*one task name per task index"),
    ("table2_prolonged.toml", 'base_algorithm = "SAC"', 'base_algorithm = "TD3"',
     r"\[pendulum\]: base_algorithm = 'TD3': this project implements 'SAC' only"),
    ("table2_prolonged.toml", "n_k_m = [600, 8000, 1.5]", "n_k_m = [600, 8000]", r"n_k_m must be a list \[n, k, m\]"),
    ("table2_prolonged.toml", "batch_size = 512", 'batch_size = "512"',
     r"batch_size must be an integer >= 1; got '512' \[batch_size from .*table2_prolonged.toml \[pendulum\]\]"),
    ("table2_prolonged.toml", "batch_size = 512", "batch_size = = 512", r"table2_prolonged.toml: not valid TOML"),
])
def test_hyperparam_file_errors_name_the_file(paper_copy, file, old, new, pattern):
    path = paper_copy / "hyperparams" / file
    edit(path, old, new)
    env, setting = {"table4_frequent.toml": ("pendulum", "frequent"), "table3_sine.toml": ("pendulum", "sine"),
                    "metaworld_prolonged.toml": ("metaworld", "prolonged")}.get(file, ("pendulum", "prolonged"))
    if "hopper.as_run" in pattern:
        env = "hopper"
    with pytest.raises(ValueError, match=pattern):
        load_config(env, setting)


def test_the_tables_schedule_rows_are_the_runs_schedule(paper_copy):
    """One home: editing a schedule row of a table changes the run's schedule, config and run id."""
    before = {key: load_config(*key).config_hash() for key in (("hopper", "frequent"), ("metaworld", "prolonged"))}
    edit(paper_copy / "hyperparams" / "table4_frequent.toml", "0, 86067, 111067,", "0, 86067, 111068,")
    edit(paper_copy / "hyperparams" / "metaworld_prolonged.toml", '"reach-v3"', '"reach-v2"')
    assert load_config("hopper", "frequent", overrides={"schedule_variant": "as_run"}).change_points[2] == 111068
    assert load_config("hopper", "frequent").config_hash() == before[("hopper", "frequent")]  # table4 untouched
    mw = load_config("metaworld", "prolonged")
    assert mw.task_names[0] == "reach-v2" and mw.config_hash() == before[("metaworld", "prolonged")]
    edit(paper_copy / "hyperparams" / "metaworld_prolonged.toml", "[0, 50000, 150000]", "[0, 60000, 150000]")
    mw = load_config("metaworld", "prolonged")
    assert mw.change_points == (0, 60000, 150000) and mw.config_hash() != before[("metaworld", "prolonged")]


@pytest.mark.parametrize(("text", "pattern"), [
    ("eval_epsiodes = 1\n", r"bad.toml: unknown key 'eval_epsiodes'; allowed keys: .*sections \[pendulum\]"),
    ("[hopper]\ndetector.q = 1\n", r"bad.toml: unknown key 'detector.q' in \[hopper\]"),
    ("[hopper.sine]\nbogus = 1\n", r"bad.toml: unknown key 'bogus' in \[hopper.sine\]"),
    ("[walker2d.sine]\neval_episodes = 1\n", r"\[walker2d.sine\]: the paper did not run the 'sine' setting"),
    ("total_steps = 10\n", r"bad.toml: 'total_steps' cannot be set"),
    ("[mujoco]\neval_episodes = 1\n", r"bad.toml: unknown key 'mujoco'"),
    ("batch_size = 0\n", r"batch_size must be an integer >= 1; got 0 \[batch_size from .*bad.toml\]"),
    ("[pendulum]\neval_interval = 7\n", r"eval_interval=7 does not divide .*bad.toml \[pendulum\]"),
])
def test_profile_errors_name_the_file_and_key(paper_copy, text, pattern):
    (paper_copy / "profiles" / "bad.toml").write_text(text)
    assert "bad" in available_profiles()
    with pytest.raises(ValueError, match=pattern):
        load_config("pendulum", "prolonged", "bad")


def test_profile_levels_apply_in_order(paper_copy):
    (paper_copy / "profiles" / "lv.toml").write_text(
        "eval_episodes = 1\nwarmup_steps = 10\n[pendulum]\neval_episodes = 2\n[pendulum.sine]\neval_episodes = 3\n")
    assert load_config("pendulum", "prolonged", "lv").eval_episodes == 2
    assert load_config("pendulum", "sine", "lv").eval_episodes == 3
    assert load_config("hopper", "sine", "lv").eval_episodes == 1
    assert load_config("pendulum", "sine", "lv", {"eval_episodes": 4}).eval_episodes == 4
    assert load_config("hopper", "sine", "lv").warmup_steps == 10


def test_missing_paper_dir(monkeypatch, tmp_path):
    monkeypatch.setenv(PAPER_DIR_ENV, str(tmp_path / "nowhere"))
    with pytest.raises(ValueError, match=f"does not exist; set {PAPER_DIR_ENV}"):
        load_config("pendulum", "prolonged")
